"""The log-log chart's y = x line (luxsim.plot_png.loglog_chart, ``diagonal_label``): drawn where
error equals interval, so a point above it is visibly outside."""

from __future__ import annotations

import numpy as np

from luxsim.plot_png import ChartPoint, loglog_chart


def test_diagonal_runs_from_corner_to_corner_on_equal_axes():
    pts = [ChartPoint(1e-4, 1e-1, ""), ChartPoint(1e-2, 1e-3, "")]  # off the diagonal, x and y ranges unequal
    img = loglog_chart(pts, title="t", xlabel="x", ylabel="y", width=800, height=520, diagonal_label="")
    red = (img[..., 0] > 0.6) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)  # the line's colour (0.8, 0.15, 0.15)
    rows, cols = np.nonzero(red)
    left, right, top, bottom = 90, 800 - 40, 60, 520 - 80  # the plot box of loglog_chart
    # equal log ranges on both axes: y = x is the box's diagonal from lower left to upper right
    expected_row = bottom - (cols - left) * (bottom - top) / (right - left)
    assert len(cols) > 300
    assert np.mean(np.abs(rows - expected_row) <= 3) > 0.97
    assert cols.min() < left + 20 and cols.max() > right - 20  # across the whole plot
