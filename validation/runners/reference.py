"""Runner of the reference-point cases (Cornell box against the independent Mitsuba 3 reference),
and the reference and check-point helpers the Cornell uncertainty runners share."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from luxsim.errors import InputError
from luxsim.report import svgplot
from luxsim.report.records import CaseResult, Row

from ..context import Context
from .common import grid_slice, relative_tolerance, rows_check

if TYPE_CHECKING:
    from luxsim.prepared import PreparedScene

__all__ = ["run_reference_points", "cornell_reference", "check_points"]


def cornell_reference(case: dict) -> tuple[list[dict], dict]:
    """The reference values of a Cornell case and the reference file's metadata.

    Parameters
    ----------
    case : dict

    Returns
    -------
    values : list of dict
        Per check point: ``label``, ``value`` (lx), ``sigma`` (lx), ``position_m``, ...
    meta : dict
        ``metadata`` of the reference file (renderer, samples, date, ...).

    Raises
    ------
    FileNotFoundError
        The reference file is missing (it is produced separately).
    """
    ref = case["reference"]
    if "missing" in ref or "values" not in ref:
        raise FileNotFoundError(f"reference not available: {ref.get('missing', ref.get('file'))} "
                                "(the Mitsuba 3 reference is produced separately)")
    meta = {}
    path = ref.get("file_resolved")
    if path:
        meta = json.loads(Path(path).read_text()).get("metadata", {})
    return ref["values"], meta


def check_points(prep: PreparedScene, case: dict, values: list[dict]) -> np.ndarray:
    """Sensor indices of the case's check-point grid, which must hold the reference's points.

    Parameters
    ----------
    prep : luxsim.pipeline.PreparedScene
    case : dict
    values : list of dict
        Reference values with ``position_m`` (m).

    Returns
    -------
    ndarray of int

    Raises
    ------
    InputError
        The grid's points differ from the reference's by more than 2 um.
    """
    sl = grid_slice(prep, case["grid"])
    pts = np.concatenate([g.points_m for g in prep.grids])[sl]
    pos = np.array([v["position_m"] for v in values], float)
    if pos.shape != pts.shape or not np.allclose(pos, pts, atol=2e-6, rtol=0):
        raise InputError(case["grid"], "the scene's check points differ from the reference's (rebuild the scenes "
                         "with validation/build_scenes.py after the reference changes)")
    return np.arange(sl.start, sl.stop)


def run_reference_points(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Illuminance at check points against an independent computed reference (Cornell vs Mitsuba).

    Parameters
    ----------
    case : dict
        ``grid`` (the check-point grid), ``reference`` (materialised from the Mitsuba file:
        ``value`` and ``sigma`` lx, ``position_m``, optionally ``E_direct_lux``), ``tolerance``.
    st : dict
        Settings for the suite: ``quality``, ``seed``.
    ctx : Context
        The prepared scene is cached in ``ctx.cache`` for the uncertainty checks.

    Returns
    -------
    CaseResult
        One row per check point with z-scores and the direct/indirect split; the status is set
        by the dispatcher.
    """
    values, meta = cornell_reference(case)
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    sel = check_points(prep, case, values)
    ev = prep.evaluate(form_factor_error=True)
    E, sg = ev.illuminance_lux[sel], ev.sigma_lux[sel]
    Ed = ev.sensor_direct_lux.sum(axis=1)[sel]
    tol = relative_tolerance(case)
    rows = []
    for v, e, s, d in zip(values, E, sg, Ed):
        err = float(e / v["value"] - 1)
        z = (e - v["value"]) / math.hypot(s, v.get("sigma", 0.0)) if (s or v.get("sigma")) else 0.0
        extra = {"z": z, "surface": v.get("surface")}
        if "E_direct_lux" in v:
            extra.update(direct_luxsim_lux=float(d), direct_reference_lux=v["E_direct_lux"],
                         direct_diff_of_total_rel=float((d - v["E_direct_lux"]) / v["value"]),
                         indirect_diff_of_total_rel=float(((e - d) - (v["value"] - v["E_direct_lux"])) / v["value"]))
        rows.append(Row(v["label"], v["value"], float(e), err, tol, bool(abs(err) <= tol),
                        reference_sigma=v.get("sigma"), luxsim_sigma=float(s), extra=extra))
    ctx.cache[("nominal_prep", case["id"])] = prep
    rel_lo = [r.error_rel - 1.96 * r.luxsim_sigma / r.reference for r in rows]
    rel_hi = [r.error_rel + 1.96 * r.luxsim_sigma / r.reference for r in rows]
    plots = [("luxsim / Mitsuba - 1 at every check point, with luxsim's 95 % Monte Carlo interval (green: tolerance)",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], rel_lo, rel_hi, tolerance=tol,
                                 title=case["id"])),
             ("predicted against reference (log axes), error bars 1.96 sigma",
              svgplot.scatter_plot([r.reference for r in rows], [r.luxsim for r in rows],
                                   [1.96 * r.luxsim_sigma for r in rows], [1.96 * (r.reference_sigma or 0) for r in rows],
                                   title="luxsim vs Mitsuba 3", xlabel="Mitsuba 3 (lx)", ylabel="luxsim (lx)"))]
    failing = [r.label for r in rows if not r.passed]
    metrics = {"max_abs_error_rel": max(abs(r.error_rel) for r in rows), "patches": prep.patches.n,
               "failing_points": failing, "timings_s": prep.timings_s,
               "reference_metadata": {k: meta.get(k) for k in ("what", "mitsuba_version", "spp_per_point", "batches",
                                                              "date_utc", "command", "wall_time_s") if k in meta}}
    return CaseResult(case, "", rows, [rows_check(rows, f"every check point within {100 * tol:g} %")], metrics, plots)
