"""``luxsim calibrate``: commissioning from measured illuminances, end to end.

The stage declares what is uncertain (:mod:`luxsim.usd.calibration_attrs`,
:mod:`luxsim.calibration.stage`).  The readings (:mod:`luxsim.calibration.measurements`) become an
extra sensor grid (``/luxsim/Measurements``) appended to the Scene read from the stage; the scene
is prepared once at ``quality`` (nominal) and once at ``mcmc_quality`` (fast response, anchored to
the nominal solution: see :mod:`luxsim.calibration.predictor`), and emcee samples the posterior
(:mod:`luxsim.calibration.posterior`).  Output: the posterior of every parameter, posterior
predictive illuminance with 68/95 % intervals on every grid, chi-square, the posterior predictive
p-value and a verdict (consistent when p >= the threshold), as report.json, report.html,
junit.xml and predictive.csv.
"""

from __future__ import annotations

import contextlib
import csv
import io
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..dask_client import dask_client
from ..errors import InputError

from ..report import svgplot
from ..report.document import build_report, check_out_dir, write_reports
from ..report.records import CaseResult, Check, Row
from .mcmc import ChainResult
from .measurements import Readings, read_measurements
from .model import ParameterModel
from .posterior import calibrate
from .predictor import Predictor
from .stage import stage_parameters

__all__ = ["run_calibration", "predictive_csv", "MEASUREMENT_GRID"]

MEASUREMENT_GRID = "/luxsim/Measurements"
_PERCENTILE_KEYS = ("p2.5", "p16", "p50", "p84", "p97.5")


def run_calibration(scene_path: str, measurements: str, out_dir: str, *, quality: str = "standard",
                    mcmc_quality: str = "draft", seed: int = 0, model_discrepancy_rel: float = 0.02,
                    p_threshold: float = 0.05, n_walkers: int | None = None, tau_factor: float = 50.0,
                    max_time_s: float = 900.0, scheduler: str | None = None, n_workers: int | None = None,
                    log: Callable[[str], None] = print) -> int:
    """Calibrate a stage's declared uncertain parameters on measured illuminances.

    Parameters
    ----------
    scene_path : str
        USD stage.
    measurements : str
        CSV of readings (:mod:`luxsim.calibration.measurements`).
    out_dir : str
        Report folder (report.json, report.html, junit.xml, predictive.csv).
    quality, mcmc_quality : str
        Nominal preset (predictions) and the preset whose re-solves the chain uses.
    seed : int
    model_discrepancy_rel : float
        Relative 1-sigma of luxsim's modelling error added in quadrature to every reading's sigma
        (default 2 %: numerical error at the standard preset and the modelling of a real room;
        state your own).
    p_threshold : float
        Verdict "consistent" when the posterior predictive p-value >= this.
    n_walkers : int, optional
        emcee walkers (default ``max(12, 2 d + 4)``).
    tau_factor : float
        Run the chain to this many integrated autocorrelation times.
    max_time_s : float
        Stop the chain after this wall time, s.
    scheduler : str, optional
        Evaluate the chain's likelihood on the workers of this running Dask scheduler
        (``tcp://host:8786``).
    n_workers : int, optional
        Evaluate it on a ``LocalCluster`` of this many workers started for the run.  Neither
        given: in this process.  The chain is the same bit for bit wherever it is evaluated
        (:mod:`luxsim.calibration.pool`); report.json records where (``executor``).
    log : callable(str)
        Progress and summary lines (default: print).

    Returns
    -------
    int
        0 consistent and converged, 1 otherwise.

    Raises
    ------
    InputError
        Bad stage, CSV or attributes; ``n_workers`` < 1 or given with ``scheduler``; the
        scheduler unreachable (names the address).
    """
    from ..pipeline import prepare
    from ..scene import SensorGrid
    from ..usd.read import read_stage

    if n_workers is not None and scheduler is not None:
        raise InputError("--workers", "sizes a LocalCluster: not with --scheduler (the chain uses that scheduler's "
                                      "workers)")
    if n_workers is not None and n_workers < 1:
        raise InputError("--workers", f"must be >= 1, got {n_workers}")
    t0 = time.perf_counter()
    readings: Readings = read_measurements(measurements)
    check_out_dir(out_dir)
    scene = read_stage(scene_path)
    params, flux_base, notes = stage_parameters(str(scene_path), scene)
    scene.grids = list(scene.grids) + [SensorGrid(MEASUREMENT_GRID, readings.points_m, readings.normals)]
    log(f"luxsim calibrate: {len(readings)} readings, {len(params)} uncertain parameter(s): "
        + ", ".join(p.name for p in params))
    with _chain_client(scheduler, n_workers) as (client, executor):  # before the solves: a bad address fails fast
        if client is not None:
            log(f"luxsim calibrate: the chain's likelihood on {executor['scheduler']} ({executor['workers']} workers)")
        nominal = prepare(scene, quality, seed=seed)
        fast = nominal if mcmc_quality == quality else prepare(scene, mcmc_quality, seed=seed + 1)
        pred = Predictor(fast, None if fast is nominal else nominal)
        model = ParameterModel(params, fast.reflectance_81, len(scene.luminaires), flux_base=flux_base)
        grid_slices = _grid_slices(nominal.grids)
        msl = next(s_ for p_, s_, _ in grid_slices if p_ == MEASUREMENT_GRID)
        sel = np.arange(msl.start, msl.stop)
        sg = np.sqrt(readings.sigma_lux ** 2 + (model_discrepancy_rel * readings.E_lux) ** 2 + pred.nominal_sigma_lux[sel] ** 2)
        out = calibrate(pred, model, sel, readings.E_lux, sg, seed=seed, n_walkers=n_walkers, tau_factor=tau_factor,
                        max_time_s=max_time_s, p_threshold=p_threshold, client=client)
    ch = out["chain"]
    executor = {**executor, **(out["pool"] or {})}
    pp, po = out["predictive"], out["predictive_observed"]
    rows = _reading_rows(readings, pp, po, sel, sg)
    post = _posterior_table(model, out["posterior"])
    grids = [{"path": path, "points_m": g.points_m.tolist(), "normals": g.normals.tolist(),
              "nominal_lux": pred.nominal_lux[sl].tolist(),
              **{f"posterior_{k}_lux": v[sl].tolist() for k, v in pp.items()}} for path, sl, g in grid_slices]
    s = ch.summary()
    checks = _checks(out, s, p_threshold, tau_factor)
    case = {"id": "calibration", "title": f"calibration of {Path(scene_path).name} on {Path(measurements).name}",
            "kind": "calibration", "scene": str(scene_path),
            "compares_against": {"type": "measurement", "label": f"illuminance readings ({Path(measurements).name})",
                                 "source": str(measurements), "provenance": "supplied by the user"},
            "tolerance": {"description": f"posterior predictive p-value >= {p_threshold:g}; chain >= {tau_factor:g} tau"},
            "rationale": f"sigma^2 = meter sigma^2 + ({model_discrepancy_rel:g} E)^2 (stated model discrepancy) + "
                         f"luxsim Monte Carlo sigma^2; nominal preset {quality}, chain preset {mcmc_quality}",
            "suites": []}
    metrics = {"verdict": out["verdict"], "chi2_min": out["chi2_min"], "dof": out["dof"], "p_chi2": out["p_chi2"],
               "p_ppc": out["p_ppc"], "posterior": post, "chain": s, "notes": notes,
               "evaluations": pred.n_evaluations, "executor": executor,
               "evals_per_s_in_chain": pred.n_evaluations / pred.eval_time_s if pred.eval_time_s else None}
    plots = _plots(readings, pp["p50"][sel], po, ch, model.nominal, tau_factor)
    res = CaseResult(case, "pass" if all(c.passed for c in checks) else "fail", rows, checks, metrics, plots,
                     wall_time_s=time.perf_counter() - t0,
                     settings={"quality": quality, "mcmc_quality": mcmc_quality, "seed": seed,
                               "model_discrepancy_rel": model_discrepancy_rel})
    if res.status == "fail":
        res.message = res.failure_message()
    report = build_report([res], kind="calibration", suite=None, wall_time_s=time.perf_counter() - t0,
                          extra={"calibration": {"verdict": out["verdict"], "p_ppc": out["p_ppc"],
                                                 "chi2_min": out["chi2_min"], "dof": out["dof"],
                                                 "posterior": post, "executor": executor, "grids": grids}})
    paths = write_reports(report, out_dir, {"calibration": plots}, extra=lambda s, run_id: {
        "predictive": s.add_text("predictive.csv", predictive_csv(grid_slices, pred.nominal_lux, pp, run_id))})
    for p in post:
        d = p["display"]
        log(f"  {p['parameter']:24s} posterior median {d['p50']:.5g}  95 % [{d['p2.5']:.5g}, {d['p97.5']:.5g}]"
            f"  (nominal {p['nominal'] * p['display_factor']:.5g})")
    log(f"chi2 = {out['chi2_min']:.2f} for {out['dof']} dof (p = {out['p_chi2']:.3f}); posterior predictive "
        f"p = {out['p_ppc']:.3f}: {out['verdict'].upper()}; chain {s['n_steps']} steps x {s['n_walkers']} walkers, "
        f"tau_max {s['tau_max_steps']:.1f} ({'converged' if s['converged'] else 'NOT converged'}), "
        f"acceptance {s['acceptance_mean']:.2f}")
    log("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if res.status == "pass" else 1


def _chain_client(scheduler: str | None, n_workers: int | None):
    """``(client, executor)`` for the chain: a Dask client (:func:`luxsim.dask_client.dask_client`), or
    ``(None, {"scheduler": "serial"})`` when neither a scheduler nor workers are given."""
    if scheduler is None and n_workers is None:
        return contextlib.nullcontext((None, {"scheduler": "serial"}))
    return dask_client(scheduler, n_workers or 1, serial_hint="(or leave out --scheduler and --workers)")


def _grid_slices(grids: list) -> list[tuple[str, slice, object]]:
    """(path, sensor slice, grid) per sensor grid, in the prepared scene's sensor order."""
    out, start = [], 0
    for g in grids:
        out.append((g.path, slice(start, start + g.n_points), g))
        start += g.n_points
    return out


def _reading_rows(readings: Readings, pp: dict, po: dict, sel: np.ndarray, sg: np.ndarray) -> list[Row]:
    """One report row per reading: the reading against the posterior predictive median."""
    rows = []
    for i, lab in enumerate(readings.labels):
        med = float(pp["p50"][sel][i])
        rows.append(Row(lab, float(readings.E_lux[i]), med, med / readings.E_lux[i] - 1 if readings.E_lux[i] else 0.0,
                        None, None, reference_sigma=float(sg[i]),
                        extra={"line": readings.lines[i], "meter_sigma_lux": float(readings.sigma_lux[i]),
                               "sigma_from": readings.sigma_source[i], "pred_p2.5": pp["p2.5"][sel][i],
                               "pred_p97.5": pp["p97.5"][sel][i], "pred_obs_p2.5": po["p2.5"][i],
                               "pred_obs_p97.5": po["p97.5"][i]}))
    return rows


def _posterior_table(model: ParameterModel, posterior: dict) -> list[dict]:
    """Per parameter: its prior, nominal value and posterior percentiles (also times its display factor)."""
    post = []
    for p in model.params:
        q = posterior[p.name]
        post.append({"parameter": p.name, "description": p.description, "prior": p.prior.to_dict(),
                     "nominal": p.nominal, "display_factor": p.display_factor,
                     **{k2: v for k2, v in q.items()},
                     "display": {k2: v * p.display_factor for k2, v in q.items()}})
    return post


def _checks(out: dict, s: dict, p_threshold: float, tau_factor: float) -> list[Check]:
    """The verdict (predictive p-value) and the chain's convergence and acceptance."""
    return [Check("posterior predictive p-value (chi-square discrepancy)", f"{out['p_ppc']:.3f}",
                  f">= {p_threshold:g} (verdict: {out['verdict']})", out["p_ppc"] >= p_threshold),
            Check(f"chain length >= {tau_factor:g} tau", f"N = {s['n_steps']}, tau_max = {s['tau_max_steps']:.1f}",
                  f">= {tau_factor:g} tau", s["converged"]),
            Check("acceptance fraction", f"{s['acceptance_mean']:.3f}", "in [0.1, 0.9]",
                  0.1 <= s["acceptance_mean"] <= 0.9)]


def _plots(readings: Readings, median_lux: np.ndarray, po: dict, ch: ChainResult, nominal: np.ndarray,
           tau_factor: float) -> list[tuple[str, str]]:
    """Readings against the predictive interval, the posterior corner plot, traces, autocorrelation."""
    e = median_lux / np.where(readings.E_lux > 0, readings.E_lux, 1) - 1
    y = np.where(readings.E_lux > 0, readings.E_lux, 1)
    plots = [("posterior predictive / reading - 1 with the 95 % predictive interval including meter noise",
              svgplot.error_plot(readings.labels, e, po["p2.5"] / y - 1, po["p97.5"] / y - 1, title="readings")),
             ("posterior (pairwise); red: nominal", svgplot.corner_plot(ch.samples(), ch.names, truths=nominal,
                                                                         title="posterior")),
             ("chain traces", svgplot.trace_plot(ch.chain, ch.names, title="traces"))]
    if ch.tau_history:
        plots.append(("autocorrelation time vs chain length", svgplot.autocorr_plot(
            [h[0] for h in ch.tau_history], [h[1] for h in ch.tau_history], ch.names, factor=tau_factor)))
    return plots


def predictive_csv(grid_slices: list[tuple[str, slice, object]], nominal_lux: np.ndarray, pp: dict,
                   run_id: str = "") -> str:
    """``predictive.csv``: per sensor of every grid, the nominal and posterior predictive illuminance.

    Parameters
    ----------
    grid_slices : list of (str, slice, SensorGrid)
        Grid path, its sensors' slice in the prepared scene's order, the grid (``points_m`` in m).
    nominal_lux : ndarray (S,)
        Illuminance at the nominal parameters, lx.
    pp : dict
        Posterior predictive percentiles ``p2.5`` ... ``p97.5``, each ndarray (S,), lx.
    run_id : str
        The output set's run id (last column ``run_id``, as in ``sensors.csv``).

    Returns
    -------
    str
        CSV text with a header row.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["grid", "x_m", "y_m", "z_m", "E_nominal_lux", "E_p2.5_lux", "E_p16_lux", "E_p50_lux", "E_p84_lux",
                "E_p97.5_lux", "run_id"])
    for path, sl, g in grid_slices:
        for i, pt in zip(range(sl.start, sl.stop), g.points_m):
            w.writerow([path, *(f"{c:.6f}" for c in pt), f"{nominal_lux[i]:.6g}",
                        *(f"{pp[k][i]:.6g}" for k in _PERCENTILE_KEYS), run_id])
    return buf.getvalue()
