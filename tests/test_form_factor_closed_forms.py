"""The closed-form face factors the form-factor validation case compares against."""

import math

import pytest

from luxsim_validation.form_factor_closed_forms import (cube_face_factors, parallel_rectangles,
                                                        perpendicular_rectangles)


def test_cube_faces_close_and_match_the_catalogue():
    f = cube_face_factors()
    assert f["opposite"] + 4 * f["adjacent"] == pytest.approx(1.0, abs=1e-6)  # closure
    assert f["opposite"] == pytest.approx(0.19982, abs=5e-6)   # Howell C-11 table, X = Y = 1
    assert f["adjacent"] == pytest.approx(0.20004, abs=5e-6)   # Howell C-14 table, H = W = 1


def test_limits():
    """Far apart: F -> A / (pi c^2); very close: F -> 1.  Perpendicular strips: reciprocity."""
    a, c = 0.01, 10.0
    assert parallel_rectangles(a, a, c) == pytest.approx(a * a / (math.pi * c * c), rel=1e-3)
    assert parallel_rectangles(100.0, 100.0, 0.01) == pytest.approx(1.0, abs=1e-3)
    l, w, h = 2.0, 1.0, 3.0
    assert w * perpendicular_rectangles(l, w, h) == pytest.approx(h * perpendicular_rectangles(l, h, w), rel=1e-12)
