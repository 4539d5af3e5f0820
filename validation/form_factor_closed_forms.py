"""Closed-form form factors between the faces of a cube (reference values for the validation case).

Both formulas are from Howell, *A Catalog of Radiation Heat Transfer Configuration Factors*
(3rd ed., 2010; http://www.thermalradiation.net/): C-11 (identical, parallel, directly opposed
rectangles) and C-14 (two rectangles at 90 degrees sharing an edge).  For the unit cube they give
0.199825 (opposite faces) and 0.200044 (adjacent faces); 0.199825 + 4 x 0.200044 = 1 (closure)
to 1e-6, which the test of this module checks.
"""

from __future__ import annotations

import math

__all__ = ["parallel_rectangles", "perpendicular_rectangles", "cube_face_factors"]


def parallel_rectangles(a: float, b: float, c: float) -> float:
    """F between identical, parallel, directly opposed a x b rectangles a distance c apart (C-11).

    Parameters
    ----------
    a, b : float
        Rectangle sides, m.
    c : float
        Distance between the planes, m.

    Returns
    -------
    float
        Dimensionless.
    """
    X, Y = a / c, b / c
    x1, y1 = math.sqrt(1 + X * X), math.sqrt(1 + Y * Y)
    return 2.0 / (math.pi * X * Y) * (
        math.log(math.sqrt((1 + X * X) * (1 + Y * Y) / (1 + X * X + Y * Y)))
        + X * y1 * math.atan(X / y1) + Y * x1 * math.atan(Y / x1) - X * math.atan(X) - Y * math.atan(Y))


def perpendicular_rectangles(l: float, w: float, h: float) -> float:
    """F from a w x l rectangle to an h x l rectangle at 90 degrees sharing the edge l (C-14).

    Parameters
    ----------
    l : float
        Length of the common edge, m.
    w : float
        Width of the emitting rectangle, m.
    h : float
        Height of the receiving rectangle, m.

    Returns
    -------
    float
        Dimensionless.
    """
    H, W = h / l, w / l
    HW2 = H * H + W * W
    s = math.sqrt(HW2)
    log_term = (math.log((1 + W * W) * (1 + H * H) / (1 + HW2))
                + W * W * math.log(W * W * (1 + HW2) / ((1 + W * W) * HW2))
                + H * H * math.log(H * H * (1 + HW2) / ((1 + H * H) * HW2)))
    return 1.0 / (math.pi * W) * (W * math.atan(1 / W) + H * math.atan(1 / H) - s * math.atan(1 / s)
                                  + 0.25 * log_term)


def cube_face_factors() -> dict[str, float]:
    """Face-to-face form factors of a cube (any size): itself, the opposite face, an adjacent face."""
    return {"self": 0.0, "opposite": parallel_rectangles(1.0, 1.0, 1.0),
            "adjacent": perpendicular_rectangles(1.0, 1.0, 1.0)}
