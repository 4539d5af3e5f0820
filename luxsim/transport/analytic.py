"""Closed-form point-to-polygon configuration factors (Lambert's contour integral).

For a receiving point x with unit normal n and a planar polygon of uniform luminance L (cd/m^2)
wholly above x's tangent plane, the illuminance is

    E = (L / 2) * sum_k beta_k * (n . u_k)        (Lambert 1760; e.g. Howell's catalogue C-11)

with r_k = v_k - x, beta_k the angle between r_k and r_{k+1}, and u_k the unit normal of the plane
through x, v_k and v_{k+1}, signs fixed by the polygon's winding.  The polygon is clipped against
x's tangent plane first, so partly hidden emitters are exact too.  ``E / (pi L)`` is the
differential-area-to-polygon form factor.
"""

from __future__ import annotations

import numpy as np

__all__ = ["triangle_irradiance_factor", "unclipped_polygon_factor", "point_to_polygon_form_factor"]


def _clip_above(tri: np.ndarray, x: np.ndarray, n: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Clip triangles (P, 3, 3) to the half-space n.(v - x) > eps; returns (P, 6, 3) + valid (P, 6)."""
    d = np.einsum("pkc,pc->pk", tri - x[:, None], n)
    above = d > eps
    nxt = [1, 2, 0]
    v_next = tri[:, nxt]
    d_next = d[:, nxt]
    cross = above != above[:, nxt]
    t = np.divide(d, d - d_next, out=np.zeros_like(d), where=cross)
    inter = tri + t[..., None] * (v_next - tri)
    buf = np.empty((len(tri), 6, 3))
    buf[:, 0::2] = tri
    buf[:, 1::2] = inter
    valid = np.empty((len(tri), 6), dtype=bool)
    valid[:, 0::2] = above
    valid[:, 1::2] = cross
    # compact the valid vertices to the front, keeping their cyclic order; pad with the first
    order = np.argsort(~valid, axis=1, kind="stable")
    buf = np.take_along_axis(buf, order[..., None], axis=1)
    count = valid.sum(axis=1)
    pad = np.arange(6)[None] >= count[:, None]
    buf = np.where(pad[..., None], buf[:, :1], buf)
    return buf, count


def unclipped_polygon_factor(points_m: np.ndarray, normals: np.ndarray, polygons_m: np.ndarray) -> np.ndarray:
    """Lambert's contour integral for planar convex polygons wholly above each receiver's plane.

    The same sum as :func:`triangle_irradiance_factor` without the horizon clip (V edges, no
    sorting, components written out): valid where no corner is below the receiver's tangent
    plane (corners *in* the plane only add edges along the horizon, which the sum handles as
    they are).  For a triangle it is the clipped path's sum without its zero-length padding
    edges.

    Parameters
    ----------
    points_m : ndarray (P, 3)
        Receiving points, metres.
    normals : ndarray (P, 3)
        Unit receiver normals.
    polygons_m : ndarray (P, V, 3)
        Planar convex polygons (a triangle, a parallelogram), corners counter-clockwise about
        their emitting normal, metres.

    Returns
    -------
    ndarray (P,)
        E / L in sr; zero where the receiver is behind the polygon's front side.
    """
    x = np.asarray(points_m, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    poly = np.asarray(polygons_m, dtype=np.float64)
    V = poly.shape[1]
    e1 = poly[:, 1] - poly[:, 0]
    e2 = poly[:, 2] - poly[:, 0]
    m = np.cross(e1, e2)
    front = np.einsum("pc,pc->p", x - poly[:, 0], m) > 0.0
    r = poly - x[:, None]
    rn = r[:, (np.arange(V) + 1) % V]
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    sx, sy, sz = rn[..., 0], rn[..., 1], rn[..., 2]
    cx = ry * sz - rz * sy
    cy = rz * sx - rx * sz
    cz = rx * sy - ry * sx
    cn = np.sqrt(cx * cx + cy * cy + cz * cz)
    beta = np.arctan2(cn, rx * sx + ry * sy + rz * sz)
    cdn = cx * n[:, 0:1] + cy * n[:, 1:2] + cz * n[:, 2:3]
    u_dot_n = np.divide(cdn, cn, out=np.zeros_like(cn), where=cn > 0)
    g = -0.5 * np.sum(beta * u_dot_n, axis=1)
    return np.where(front, np.maximum(g, 0.0), 0.0)


def corners_above(points_m: np.ndarray, normals: np.ndarray, polygons_m: np.ndarray, eps_m: float = 0.0) -> np.ndarray:
    """Whether every corner of each polygon (P, V, 3) lies above the receiver's plane by more
    than ``eps_m`` (P,): those rows need no horizon clip (:func:`unclipped_polygon_factor`)."""
    d = np.einsum("pkc,pc->pk", polygons_m - points_m[:, None], normals)
    return (d > eps_m).all(axis=1)


def triangle_irradiance_factor(points_m: np.ndarray, normals: np.ndarray, triangles_m: np.ndarray,
                               eps_m: float = 0.0) -> np.ndarray:
    """Unoccluded irradiance per unit luminance, pi * F(dA -> triangle), for paired rows.

    Parameters
    ----------
    points_m : ndarray (P, 3)
        Receiving points, metres.
    normals : ndarray (P, 3)
        Unit receiver normals.
    triangles_m : ndarray (P, 3, 3)
        Emitting triangles, corners counter-clockwise about their emitting normal, metres.
        Row p of each array belongs together (broadcast beforehand).
    eps_m : float
        Points closer than this to the receiver plane count as below it, metres.

    Returns
    -------
    ndarray (P,)
        E / L in sr (lux per cd/m^2); zero where the receiver is behind the emitter's front
        side or the triangle is below the receiver's horizon.
    """
    x = np.asarray(points_m, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    tri = np.asarray(triangles_m, dtype=np.float64)
    up = corners_above(x, n, tri, eps_m)
    if up.all():  # nothing to clip (the common case: an emitter above its receivers)
        return unclipped_polygon_factor(x, n, tri)
    if up.any():
        out = np.empty(len(x))
        out[up] = unclipped_polygon_factor(x[up], n[up], tri[up])
        out[~up] = _clipped_triangle_factor(x[~up], n[~up], tri[~up], eps_m)
        return out
    return _clipped_triangle_factor(x, n, tri, eps_m)


def _clipped_triangle_factor(x: np.ndarray, n: np.ndarray, tri: np.ndarray, eps_m: float) -> np.ndarray:
    """:func:`triangle_irradiance_factor` for rows with a corner below the horizon: clip, then sum."""
    m = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    front = np.einsum("pc,pc->p", x - tri[:, 0], m) > 0.0
    poly, count = _clip_above(tri, x, n, eps_m)
    r = poly - x[:, None]
    r_next = np.roll(r, -1, axis=1)
    c = np.cross(r, r_next)
    cn = np.linalg.norm(c, axis=2)
    # beta = atan2(|r x r'|, r . r') is accurate for small and for obtuse angles alike
    beta = np.arctan2(cn, np.einsum("pkc,pkc->pk", r, r_next))
    u_dot_n = np.divide(np.einsum("pkc,pc->pk", c, n), cn, out=np.zeros_like(cn), where=cn > 0)
    g = -0.5 * np.sum(beta * u_dot_n, axis=1)
    g = np.where(front & (count >= 3), g, 0.0)
    return np.maximum(g, 0.0)


def point_to_polygon_form_factor(point_m, normal, polygon_m) -> float:
    """Form factor from a differential area to a planar convex polygon (fan-triangulated).

    Parameters
    ----------
    point_m : array (3,)
    normal : array (3,)
        Unit normal of the differential area.
    polygon_m : array (V, 3)
        Polygon corners, counter-clockwise about the normal facing the point.

    Returns
    -------
    float
        F(dA -> polygon), dimensionless.
    """
    poly = np.asarray(polygon_m, dtype=np.float64)
    tris = np.stack([np.repeat(poly[:1], len(poly) - 2, 0), poly[1:-1], poly[2:]], axis=1)
    p = np.repeat(np.asarray(point_m, float)[None], len(tris), 0)
    nn = np.repeat(np.asarray(normal, float)[None], len(tris), 0)
    return float(triangle_irradiance_factor(p, nn, tris).sum() / np.pi)
