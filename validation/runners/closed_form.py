"""Runners of the closed-form cases: point illuminance (CIE 171 5.2, 5.3), area-averaged
inter-reflection (CIE 171 5.8), the white furnace and the lumen round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from luxsim.errors import InputError
from luxsim.report import svgplot
from luxsim.report.records import CaseResult, Check, Row

from ..context import Context
from ..case_files import resolve
from .common import grid_slice, relative_tolerance, rows_check

__all__ = ["run_point_illuminance", "run_interreflection_average", "run_furnace", "run_lumen_round_trip"]


def _points_match(prep, sl: slice, positions: list, where: str) -> None:
    """The scene's grid must hold exactly the reference's points (same order), within 10 um."""
    if not positions:
        return
    grid_pts = np.concatenate([g.points_m for g in prep.grids])[sl]
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape != grid_pts.shape or not np.allclose(pos, grid_pts, atol=1e-5, rtol=0):
        raise InputError(where, "the scene's grid points do not match the reference points "
                         "(rebuild the scenes with validation/build_scenes.py)")


def run_point_illuminance(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Illuminance at the grid's points against reference values (CIE 171 5.2, 5.3).

    Parameters
    ----------
    case : dict
        ``grid`` (sensor grid path) and ``reference.values`` (``value`` lx, optional ``published``
        lx and ``position`` m), ``tolerance.relative``.
    st : dict
        Settings for the suite: ``quality`` ({preset, overrides}), ``seed``.
    ctx : Context

    Returns
    -------
    CaseResult
        One row per point, luxsim's 1-sigma from its 95 % interval; the status is set by
        :func:`luxsim_validation.runners.run_case`.
    """
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    sl = grid_slice(prep, case["grid"])
    ref = case["reference"]["values"]
    _points_match(prep, sl, [v["position"] for v in ref if "position" in v], case["grid"])
    ev = prep.evaluate(form_factor_error=True)
    E = ev.illuminance_lux[sl]
    ci = ev.ci95_lux[sl]
    tol = relative_tolerance(case)
    rows = []
    for v, e, c in zip(ref, E, ci):
        err = e / v["value"] - 1
        extra = {}
        if "published" in v:
            extra = {"published_lux": v["published"], "error_vs_published_rel": e / v["published"] - 1,
                     "published_vs_exact_rel": v["published"] / v["value"] - 1}
        if "position" in v:
            extra["position_m"] = v["position"]
        rows.append(Row(v["label"], v["value"], float(e), float(err), tol, bool(abs(err) <= tol),
                        luxsim_sigma=float(c / 1.96), extra=extra))
    plots = [("luxsim vs the closed form, relative error per point (green band: tolerance)",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], tolerance=tol,
                                 title=case["id"]))]
    if any("published_lux" in r.extra for r in rows):
        plots.append(("the published table (as transcribed) against the closed form, for information",
                      svgplot.error_plot([r.label for r in rows], [r.extra["published_vs_exact_rel"] for r in rows],
                                         tolerance=tol, title="published table / closed form - 1")))
    m = {"max_abs_error_rel": max(abs(r.error_rel) for r in rows), "patches": prep.patches.n,
         "timings_s": prep.timings_s}
    return CaseResult(case, "", rows, [rows_check(rows, f"every point within {100 * tol:g} %")], m, plots)


def run_interreflection_average(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Area-averaged inter-reflected illuminance over all surfaces vs rho Phi / (S_T (1 - rho)).

    ``case["reference"]["values"]``: per reflectance ``rho`` the exact average, lx.  Settings:
    ``quality``, ``seed``, ``tol`` (solver residual) and ``surfaces_crosscheck`` (default true: also
    compare with ``Results.surfaces`` of a full solve).  One row per reflectance.
    """
    import luxsim
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    A = prep.patches.areas_m2
    K = prep.spectral.K
    nmat = len(prep.scene.materials)
    tol = relative_tolerance(case)
    rows = []
    for v in case["reference"]["values"]:
        rho = float(v.get("rho", v["label"].split("=")[-1]))
        ev = prep.evaluate(material_rho=np.full((nmat, K), rho), tol=st.get("tol"))
        reflected_in = (prep.form_factors.matrix @ ev.solution.radiosity).sum(axis=1)  # incident - direct
        avg = float(np.sum(A * reflected_in) / A.sum())
        err = avg / v["value"] - 1
        extra = {"rho": rho, "solver": ev.solution.method, "iterations": ev.solution.iterations,
                 "residual": ev.solution.residual}
        if "published" in v:
            extra.update(published_lux=v["published"], error_vs_published_rel=avg / v["published"] - 1)
        rows.append(Row(v["label"], v["value"], avg, err, tol, bool(abs(err) <= tol), extra=extra))
    checks = [rows_check(rows, f"every rho within {100 * tol:g} %")]
    metrics = {"max_abs_error_rel": max(abs(r.error_rel) for r in rows), "patches": prep.patches.n,
               "form_factor_escape_fraction": prep.form_factors.escape_fraction}
    if st.get("surfaces_crosscheck", True):
        # the same number from the public results (Results.surfaces) of luxsim.solve at the
        # scene's own reflectance: ties the formula above to what `luxsim solve` reports
        q = st["quality"]
        res = luxsim.solve(str(resolve(case, case["scene"])), q["preset"], seed=st.get("seed", 1),
                           **q.get("overrides", {}))
        s = res.surfaces
        a = np.array([x["area_m2"] for x in s])
        ind = np.array([x["illuminance_avg_lux"] - x["illuminance_direct_avg_lux"] for x in s])
        from_results = float(np.sum(a * ind) / a.sum())
        rho0 = float(prep.scene.materials[0].reflectance)
        ev = prep.evaluate()
        mine = float(np.sum(A * (prep.form_factors.matrix @ ev.solution.radiosity).sum(axis=1)) / A.sum())
        d = abs(from_results / mine - 1) if mine else 0.0
        metrics["surfaces_crosscheck"] = {"rho": rho0, "from_results_surfaces_lux": from_results,
                                          "from_prepared_scene_lux": mine, "rel_diff": d,
                                          "surfaces": [x["path"] for x in s]}
        checks.append(Check("Results.surfaces gives the same average as the PreparedScene (same seed)",
                            f"{d:.2e}", "<= 1e-9 relative", d <= 1e-9))
    plots = [("area-averaged indirect illuminance, luxsim / exact - 1 per reflectance",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], tolerance=tol, title=case["id"]))]
    return CaseResult(case, "", rows, checks, metrics, plots)


def run_furnace(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Closed box, every wall emitting M: sensors and patches must show M / (1 - rho).

    ``case["reference"]``: ``exitance_lm_m2`` (M) and the list ``rho``.  Settings: ``quality``,
    ``seed``, ``tol`` (default 1e-10), ``solver``.  Two rows per reflectance: the worst sensor (lx)
    and the worst patch exitance (lm/m^2).
    """
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    M = float(case["reference"]["exitance_lm_m2"])
    K = prep.spectral.K
    nmat = len(prep.scene.materials)
    nf = prep.patches.n_front
    tol = relative_tolerance(case)
    rows = []
    for rho in case["reference"]["rho"]:
        exact = M / (1 - rho)
        ev = prep.evaluate(material_rho=np.full((nmat, K), float(rho)), tol=st.get("tol", 1e-10),
                           solver=st.get("solver"))
        E = ev.illuminance_lux
        B = ev.solution.radiosity[:nf].sum(axis=1) + M
        for what, vals in (("sensors", E), ("patch exitance", B)):
            k = int(np.argmax(np.abs(vals / exact - 1)))
            err = float(vals[k] / exact - 1)
            rows.append(Row(f"rho={rho:g} {what} (worst of {len(vals)})", exact, float(vals[k]), err, tol,
                            bool(abs(err) <= tol), unit="lx" if what == "sensors" else "lm/m^2",
                            extra={"rho": rho, "mean": float(vals.mean()), "solver": ev.solution.method,
                                   "iterations": ev.solution.iterations, "residual": ev.solution.residual}))
    plots = [("worst relative error per reflectance (sensors and patches)",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], tolerance=tol, title=case["id"]))]
    return CaseResult(case, "", rows, [rows_check(rows, f"every sensor and patch within {100 * tol:g} %")],
                      {"patches": prep.patches.n, "max_abs_error_rel": max(abs(r.error_rel) for r in rows)}, plots)


def run_lumen_round_trip(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Flux received by a closed black box = the flux each photometric file states.

    ``case["reference"]["values"]``: per photometric ``file`` an optional stated ``value``, lm
    (default: the file's own).  Settings: ``quality``, ``seed``.  One row per luminaire, in lm.
    """
    from luxsim.photometry import read_photometry
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    A = prep.patches.areas_m2
    got = (prep.patch_direct_lux * A[:, None]).sum(axis=0)
    tol = relative_tolerance(case)
    by_file = {Path(v["file"]).name: v for v in case["reference"]["values"]}
    rows = []
    for j, lum in enumerate(prep.scene.luminaires):
        src = Path(getattr(lum.distribution, "source", "") or "").name
        if src not in by_file:
            raise InputError(lum.path, f"photometric file {src!r} is not listed in the case's reference")
        v = by_file[src]
        web = read_photometry(resolve(case, v["file"]))
        stated = web.stated_flux_lm if web.stated_flux_lm is not None else web.lamp_flux_lm
        if v.get("value") is not None:
            stated = float(v["value"])
        err = float(got[j] / stated - 1)
        rows.append(Row(src, float(stated), float(got[j]), err, tol, bool(abs(err) <= tol), unit="lm",
                        extra={"luminaire": lum.path, "emitted_by_reader_lm": lum.flux_lm,
                               "table_integral_vs_stated_rel": web.flux_lm / stated - 1}))
    plots = [("received / stated flux - 1 per file",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], tolerance=tol, title=case["id"]))]
    return CaseResult(case, "", rows, [rows_check(rows, f"every file within {100 * tol:g} %")],
                      {"patches": prep.patches.n}, plots)
