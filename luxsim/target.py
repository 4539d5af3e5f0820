"""``--target-error``: solve, refine where the widest interval says it pays, repeat.

The policy (which knob shrinks which part of ci95, by how much) is
:func:`luxsim.quality.refine_quality`; this module only runs the loop around a solve it is given,
keeps the time budget and records every step in ``Results.target``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from .errors import InputError, MemoryLimitError
from .quality import Quality, part_costs, refine_quality
from .regather import only_gather_changed
from .results import worst_interval
from .stat_intervals import worst_grid_stat_interval

if TYPE_CHECKING:
    from .results import Results

__all__ = ["solve_to_target", "TARGET_ON"]


#: What ``--target-error`` applies to: every sensor, or each grid's E_avg and E_min.
TARGET_ON = ("sensors", "grid-stats")


def solve_to_target(solve_once: Callable[[Quality], "Results"], q: Quality, target_error: float,
                    max_time_s: float | None, report: Callable[[str, float], None],
                    target_on: str = "sensors") -> "Results":
    """Solve, then refine where the widest interval says it pays, until the target is met.

    Parameters
    ----------
    solve_once : callable(Quality) -> Results
        One complete solve at fixed settings (the pipeline's).
    q : Quality
        Where to start.
    target_error : float
        Relative 95 % half-width wanted at every sensor, in (0, 1).
    max_time_s : float or None
        Wall-time budget, s.
    report : callable(str, float)
        Progress: the current worst interval.
    target_on : {"sensors", "grid-stats"}
        ``sensors``: every sensor's interval must meet the target; ``grid-stats``: each grid's
        E_avg and E_min intervals (:mod:`luxsim.stat_intervals`), which needs far fewer rays on
        a large grid.

    Returns
    -------
    Results
        Of the last solve, with ``target`` recording every step (and a warning when not met).

    Raises
    ------
    InputError
        ``target_error`` outside (0, 1), a ``max_time_s`` that is not a positive time, or an
        unknown ``target_on``.
    """
    if target_on not in TARGET_ON:
        raise InputError("--target-on", f"must be one of {', '.join(TARGET_ON)}, got {target_on!r}")
    worst_of = worst_interval if target_on == "sensors" else worst_grid_stat_interval
    if not (math.isfinite(target_error) and 0 < target_error < 1):
        raise InputError("--target-error", f"must be a relative half-width in (0, 1), got {target_error}")
    if max_time_s is not None and not (math.isfinite(max_time_s) and max_time_s > 0):
        raise InputError("--max-time", f"must be a time in seconds > 0, got {max_time_s}")
    t_start = time.perf_counter()
    steps: list[dict] = []
    stage_cost: dict[str, float] = {}  # latest non-zero time of each stage (a reused stage's 0 is not its cost)
    q_last: Quality | None = None
    last_res = None  # the last step that was solved
    while True:
        t0 = time.perf_counter()
        try:
            res = solve_once(q)
        except MemoryLimitError as err:  # the guard refuses a refined step before allocating:
            if not steps:  # stop with the last step's result
                raise
            reason = f"the next step would not fit in memory ({err.what.split(';')[0]})"
            steps[-1]["refused"] = err.what
            res, worst, where, met = last_res, steps[-1]["worst_ci95_rel"], steps[-1]["worst_sensor"], False
            break
        last_res = res
        took = time.perf_counter() - t0
        # from here on the gather's rays are the number cast, exactly (a x4 step is then x4 rays)
        q = dataclasses.replace(q, gather_rays=int(res.quality.get("gather_rays", q.gather_rays)), gather_ray_share=0.0)
        worst, parts, where = worst_of(res.grids)
        met = worst <= target_error
        steps.append({"quality": q.to_dict(), "patches": res.patches["count"], "time_s": round(took, 3),
                      "worst_ci95_rel": worst, "worst_sensor": where, "parts_rel": parts,
                      "timings_s": res.timings_s,
                      "reused_geometry": q_last is not None and only_gather_changed(q_last, q)})
        stage_cost |= {k: v for k, v in res.timings_s.items() if v > 0}
        report(f"target {target_error:.2%}: worst interval {worst:.3%} at {where}", min(0.95, target_error / max(worst, 1e-300)))
        if met:
            reason = "target met"
            break
        q_next, changes = refine_quality(q, parts, target_error, res.quality["patch_edge_used_m"],
                                         part_costs(stage_cost))
        if not changes:
            reason = "nothing left to refine"
            break
        elapsed = time.perf_counter() - t_start
        factor = 1.0
        for knob, (old, new) in changes.items():  # cost ~ rays, or ~ 1 / edge^2 for the mesh
            factor = max(factor, (old / new) ** 2 if knob == "patch_edge_m" else new / old)
        if only_gather_changed(q, q_next):  # the next step re-casts the gather rays only
            factor *= part_costs(stage_cost)["gather"] / max(took, 1e-9)
        if max_time_s is not None and elapsed + took * factor > max_time_s:
            reason = f"the next step (~{took * factor:.0f} s) would exceed --max-time {max_time_s:g} s"
            break
        steps[-1]["refined"] = {k: {"from": a, "to": b} for k, (a, b) in changes.items()}
        q_last, q = q, q_next
    report("done", 1.0)
    res.target = {"target_error_rel": target_error, "target_on": target_on, "achieved_rel": worst, "met": met, "stopped_because": reason,
                  "max_time_s": max_time_s, "total_time_s": round(time.perf_counter() - t_start, 3),
                  "steps": steps}
    if not met:
        res.warnings.append(f"--target-error {target_error:.3%} not met: worst interval {worst:.3%} at {where} "
                            f"({reason})")
    return res
