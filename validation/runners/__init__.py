"""The case runners, one per case ``kind``, and :func:`run_case` which dispatches on :data:`RUNNERS`.

A runner takes ``(case, settings for the suite, Context)`` and returns a :class:`CaseResult`
without a status; :func:`run_case` sets the status from the checks and turns an exception into
status ``error``.  The order of :data:`RUNNERS` is the order in which a suite runs the kinds.
"""

from __future__ import annotations

import copy
import time
import traceback
from typing import Callable

from luxsim.report.records import CaseResult

from ..context import Context, case_settings
from .closed_form import run_furnace, run_interreflection_average, run_lumen_round_trip, run_point_illuminance
from .form_factors import run_form_factor_aggregates
from .reference import run_reference_points
from .uncertainty import run_uncertainty_calibration, run_uncertainty_input, run_uncertainty_sbc

__all__ = ["RUNNERS", "run_case"]


RUNNERS: dict[str, Callable[[dict, dict, Context], CaseResult]] = {
    "point_illuminance": run_point_illuminance,
    "interreflection_average": run_interreflection_average,
    "furnace": run_furnace,
    "form_factor_aggregates": run_form_factor_aggregates,
    "lumen_round_trip": run_lumen_round_trip,
    "reference_points": run_reference_points,
    "uncertainty_input": run_uncertainty_input,
    "uncertainty_calibration": run_uncertainty_calibration,
    "uncertainty_sbc": run_uncertainty_sbc,
}


def run_case(case: dict, ctx: Context) -> CaseResult:
    """Run one case; a runner exception becomes status ``error`` (a failure), never a crash.

    Parameters
    ----------
    case : dict
        A loaded case (:func:`luxsim_validation.loading.load_cases`).
    ctx : Context
        The suite run's shared state.

    Returns
    -------
    CaseResult
        Status ``pass`` (every check passed), ``fail`` or ``error``; wall time in s.
    """
    t = time.perf_counter()
    st = copy.deepcopy(case_settings(case, ctx.suite))
    try:
        res = RUNNERS[case["kind"]](case, st, ctx)
        res.status = "pass" if all(c.passed for c in res.checks) and res.checks else "fail"
        if res.status == "fail":
            res.message = res.failure_message()
    except Exception as exc:  # noqa: BLE001 - reported as a failed case with its traceback
        res = CaseResult(case, "error", message=f"{type(exc).__name__}: {exc}",
                         metrics={"traceback": traceback.format_exc(limit=6)})
    res.wall_time_s = time.perf_counter() - t
    res.settings = st
    return res
