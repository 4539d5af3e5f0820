"""Helpers shared by the case runners: a grid's sensor slice, a case's tolerance, the rows verdict."""

from __future__ import annotations

from typing import TYPE_CHECKING

from luxsim.errors import InputError
from luxsim.report.records import Check, Row

if TYPE_CHECKING:
    from luxsim.prepared import PreparedScene

__all__ = ["grid_slice", "relative_tolerance", "rows_check"]


def grid_slice(prep: PreparedScene, path: str) -> slice:
    """The sensors of grid ``path`` in the prepared scene's sensor order.

    Parameters
    ----------
    prep : luxsim.pipeline.PreparedScene
    path : str
        Sensor grid prim path.

    Returns
    -------
    slice

    Raises
    ------
    InputError
        No such grid.
    """
    start = 0
    for g in prep.grids:
        if g.path == path:
            return slice(start, start + g.n_points)
        start += g.n_points
    raise InputError(path, f"no such sensor grid in the scene (grids: {[g.path for g in prep.grids]})")


def relative_tolerance(case: dict) -> float:
    """The case's relative tolerance (``tolerance.relative``, dimensionless).

    Parameters
    ----------
    case : dict

    Returns
    -------
    float
    """
    return float(case["tolerance"]["relative"])


def rows_check(rows: list[Row], what: str) -> Check:
    """One check: every row with a verdict is within its tolerance.

    Parameters
    ----------
    rows : list of Row
    what : str
        The check's name.

    Returns
    -------
    Check
        Its value names how many rows passed and the largest relative error.
    """
    bad = [r for r in rows if r.passed is False]
    worst = max((abs(r.error_rel) for r in rows if r.passed is not None), default=0.0)
    return Check(what, f"{len(rows) - len(bad)}/{len(rows)} within tolerance; max |error| {100 * worst:.3f} %",
                 "every row within its tolerance", not bad)
