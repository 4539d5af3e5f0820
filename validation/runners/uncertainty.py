"""Runners of the three emcee uncertainty checks on the Cornell box: measured-input uncertainty
(prior predictive), calibration on the Mitsuba table, and simulation-based calibration.

The engine is :mod:`luxsim.calibration`; these runners build its inputs from the case and turn
its output into report rows, checks, metrics and plots.
"""

from __future__ import annotations

import json
import time

import numpy as np

from luxsim.calibration.mcmc import ChainResult
from luxsim.calibration.model import ParameterModel
from luxsim.calibration.posterior import calibrate
from luxsim.calibration.predictor import Predictor
from luxsim.calibration.priors import Parameter, Prior
from luxsim.calibration.propagation import input_uncertainty_check
from luxsim.calibration.sbc import sbc_check
from luxsim.calibration.throughput import evals_per_second
from luxsim.report import svgplot
from luxsim.report.records import CaseResult, Check, Row

from ..context import Context
from ..case_files import read_json, resolve
from .reference import check_points, cornell_reference

__all__ = ["run_uncertainty_input", "run_uncertainty_calibration", "run_uncertainty_sbc"]


def _cornell_predictor(case: dict, st: dict, ctx: Context) -> tuple[Predictor, np.ndarray, list[dict], dict]:
    """(predictor, sel, values, meta) for the Cornell uncertainty checks, cached per suite."""
    values, meta = cornell_reference(case)
    key = ("predictor", json.dumps(st["nominal"], sort_keys=True), json.dumps(st["mcmc"], sort_keys=True),
           st.get("seed", 1), st.get("mcmc_seed", 2))
    if key not in ctx.cache:
        nom = ctx.prepare(case, st["nominal"], st.get("seed", 1))
        fast = ctx.prepare(case, st["mcmc"], st.get("mcmc_seed", 2))
        pred = Predictor(fast, nom, tol=float(st.get("mcmc_tol", 1e-6)))
        sel = check_points(nom, case, values)
        ctx.cache[key] = (pred, sel)
    pred, sel = ctx.cache[key]
    if "evals_per_s" not in ctx.cache:
        ctx.cache["evals_per_s"] = evals_per_second(pred.fast, n=int(st.get("bench_n", 30)),
                                                    repeats=int(st.get("bench_repeats", 5)))
    return pred, sel, values, meta


def _chain_checks(ch: ChainResult, name: str, acc_band: tuple[float, float] = (0.1, 0.9)) -> list[Check]:
    """Convergence (N >= tau_factor tau) and acceptance-fraction checks of a chain."""
    s = ch.summary()
    return [Check(f"{name}: chain length >= {s['required_chain_length_over_tau']:g} tau",
                  f"N = {s['n_steps']}, tau_max = {s['tau_max_steps']:.1f}, N/tau = {s['chain_length_over_tau']:.1f}",
                  f">= {s['required_chain_length_over_tau']:g}", bool(s["converged"])),
            Check(f"{name}: acceptance fraction", f"mean {s['acceptance_mean']:.3f} (min {s['acceptance_min']:.3f})",
                  f"mean in [{acc_band[0]}, {acc_band[1]}]", acc_band[0] <= s["acceptance_mean"] <= acc_band[1])]


def _chain_plots(ch: ChainResult, title: str) -> list[tuple[str, str]]:
    """Trace and autocorrelation plots of a chain."""
    hist = ch.tau_history
    out = [(f"{title}: chain traces (4 walkers)", svgplot.trace_plot(ch.chain, ch.names, title=title + " traces"))]
    if hist:
        out.append((f"{title}: integrated autocorrelation time estimate vs chain length (dashed: N/50)",
                    svgplot.autocorr_plot([h[0] for h in hist], [h[1] for h in hist], ch.names,
                                          factor=ch.tau_factor, title=title + " autocorrelation")))
    return out


def run_uncertainty_input(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Measured-input uncertainty (prior predictive) at the Cornell check points.

    ``case["uncertainty_file"]`` holds the assumed input uncertainty.  Settings: ``nominal`` and
    ``mcmc`` (qualities of the two preparations), ``seed``, ``mcmc_seed``, ``n_samples`` (samples
    propagated), ``chain_seed``, ``tau_factor``.  One row per check point with its 68/95 %
    intervals (lx); passes when Mitsuba lies inside every total 95 % interval and the prior chain
    converged.
    """
    pred, sel, values, meta = _cornell_predictor(case, st, ctx)
    unc = read_json(resolve(case, case["uncertainty_file"]), case["id"])
    ref = np.array([v["value"] for v in values])
    rs = np.array([v.get("sigma", 0.0) for v in values])
    t0 = pred.n_evaluations
    out = input_uncertainty_check(pred, pred.fast.scene, unc, sel, ref, rs, n_samples=int(st["n_samples"]),
                                  seed=int(st.get("chain_seed", 11)), tau_factor=float(st.get("tau_factor", 50)))
    iv, ivt = out["intervals"], out["intervals_total"]
    rows = []
    for i, v in enumerate(values):
        inside = bool(out["inside95"][i])
        rows.append(Row(v["label"], float(ref[i]), float(pred.nominal_lux[sel][i]),
                        float(pred.nominal_lux[sel][i] / ref[i] - 1), None, inside, reference_sigma=float(rs[i]),
                        luxsim_sigma=float(out["luxsim_sigma_lux"][i]),
                        extra={"p2.5": iv["p2.5"][i], "p16": iv["p16"][i], "p50": iv["p50"][i], "p84": iv["p84"][i],
                               "p97.5": iv["p97.5"][i], "width68_rel": out["width68_rel"][i],
                               "width95_rel": out["width95_rel"][i],
                               "total_p2.5": ivt["p2.5"][i], "total_p97.5": ivt["p97.5"][i],
                               "width95_total_rel": out["width95_total_rel"][i],
                               "inside95_input_only": bool(out["inside95_input_only"][i])}))
    ch = out["chain"]
    checks = [Check("Mitsuba reference inside the 95 % interval (input uncertainty + luxsim and reference Monte Carlo "
                    "error) at every check point", f"{int(out['inside95'].sum())}/{len(rows)}",
                    "all", bool(out["inside95"].all()))] + _chain_checks(ch, "prior chain")
    n_eval = pred.n_evaluations - t0
    metrics = {"chain": ch.summary(), "n_propagated": out["n_propagated"], "evaluations": n_eval,
               "propagation_time_s": out["propagation_time_s"],
               "evals_per_s_in_check": n_eval / out["propagation_time_s"] if out["propagation_time_s"] else None,
               "evals_per_s_benchmark": ctx.cache.get("evals_per_s"),
               "width95_rel_median": float(np.median(out["width95_rel"])),
               "width95_rel_min": float(np.min(out["width95_rel"])), "width95_rel_max": float(np.max(out["width95_rel"])),
               "width95_total_rel_median": float(np.median(out["width95_total_rel"])),
               "inside95_input_only": f"{int(out['inside95_input_only'].sum())}/{len(rows)}",
               "parameters": out["model"].describe(),
               "fidelity": {"mcmc": st["mcmc"], "nominal": st["nominal"],
                            "note": "E(theta) = direct_nominal * flux + indirect_nominal(theta0) * indirect_mcmc(theta) "
                                    "/ indirect_mcmc(theta0) (see luxsim/calibration/predictor.py)"}}
    cs = ch.summary()
    metrics["summary"] = (f"prior chain: {cs['n_walkers']} walkers x {cs['n_steps']} steps, tau_max {cs['tau_max_steps']:.1f} "
                          f"(N/tau {cs['chain_length_over_tau']:.0f}), acceptance {cs['acceptance_mean']:.2f}; "
                          f"{out['n_propagated']} samples propagated ({metrics['evals_per_s_in_check']:.0f} evals/s); "
                          f"95 % interval width {100 * metrics['width95_rel_median']:.1f} % median "
                          f"({100 * metrics['width95_rel_min']:.1f} .. {100 * metrics['width95_rel_max']:.1f} %); "
                          f"Mitsuba inside at {int(out['inside95'].sum())}/{len(rows)} points")
    pick = [k for k, n in enumerate(ch.names) if n.endswith(":c0") or n == "flux"][:5]
    lo = (iv["p2.5"] - pred.nominal_lux[sel]) / ref
    hi = (iv["p97.5"] - pred.nominal_lux[sel]) / ref
    e = pred.nominal_lux[sel] / ref - 1
    plots = [("luxsim (nominal) / Mitsuba - 1 with the 95 % input-uncertainty interval (bars) and the total interval "
              "incl. Monte Carlo errors (grey boxes)",
              svgplot.error_plot([r.label for r in rows], e, e + lo, e + hi,
                                 band=((ivt["p2.5"] - ref) / ref, (ivt["p97.5"] - ref) / ref), title=case["id"])),
             ("prior samples of the overall reflectance scales (c0) and the flux scale (pairs)",
              svgplot.corner_plot(ch.samples()[:, pick], [ch.names[k] for k in pick], bins=16, title="prior samples"))]
    plots += _chain_plots(ch, "prior chain")
    return CaseResult(case, "", rows, checks, metrics, plots)


def _calibration_model(case: dict, st: dict, pred: Predictor) -> ParameterModel:
    """Global flux scale (log-uniform prior) and the case's reflectance scales (normal priors)."""
    unc = read_json(resolve(case, case["uncertainty_file"]), case["id"])
    scene = pred.fast.scene
    names = [m.name for m in scene.materials]
    lo, hi = st.get("flux_prior", [0.1, 10.0])
    params = [Parameter("flux", "flux_scale", Prior("loguniform", float(lo), float(hi)), 1.0,
                        tuple(range(len(scene.luminaires))), description="global luminous flux scale (unknown)")]
    s = float(unc["reflectance"]["scale_prior_for_calibration"]["sigma_relative"])
    for m in st["materials"]:
        k = names.index(m)
        params.append(Parameter(m.rsplit("/", 1)[-1], "reflectance_scale", Prior("normal", 1.0, s, lower=0.0), 1.0, (k,),
                                description=f"reflectance scale of {m}"))
    return ParameterModel(params, pred.fast.reflectance_81, len(scene.luminaires))


def _observation_sigma(st: dict, pred: Predictor, sel: np.ndarray, values: list[dict]) -> np.ndarray:
    """Per check point: sqrt(reference stderr^2 + (model discrepancy E)^2 + luxsim MC sigma^2), lx."""
    ref = np.array([v["value"] for v in values])
    rs = np.array([v.get("sigma", 0.0) for v in values])
    return np.sqrt(rs ** 2 + (float(st["model_discrepancy_rel"]) * ref) ** 2 + pred.nominal_sigma_lux[sel] ** 2)


def run_uncertainty_calibration(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Calibrate flux and reflectance scales on the Mitsuba table; chi-square and predictive p-value.

    Settings: as :func:`run_uncertainty_input` for the predictor, plus ``flux_prior`` (log-uniform
    bounds of the global flux scale), ``materials`` (whose reflectance scales are free),
    ``model_discrepancy_rel``, ``n_walkers``, ``p_threshold``.  One row per check point (observed
    against the posterior predictive median, lx).
    """
    pred, sel, values, meta = _cornell_predictor(case, st, ctx)
    model = _calibration_model(case, st, pred)
    y = np.array([v["value"] for v in values])
    sg = _observation_sigma(st, pred, sel, values)
    t0, e0 = time.perf_counter(), pred.n_evaluations
    out = calibrate(pred, model, sel, y, sg, seed=int(st.get("chain_seed", 12)), n_walkers=st.get("n_walkers"),
                    tau_factor=float(st.get("tau_factor", 50)), p_threshold=float(st.get("p_threshold", 0.05)))
    dt, n_eval = time.perf_counter() - t0, pred.n_evaluations - e0
    ch = out["chain"]
    pp, po = out["predictive"], out["predictive_observed"]
    rows = []
    for i, v in enumerate(values):
        med = float(pp["p50"][sel][i])
        z = float(out["residual_z_at_best"][i])
        rows.append(Row(v["label"], float(y[i]), med, med / y[i] - 1, None, None, reference_sigma=float(sg[i]),
                        extra={"observed_sigma_lux": sg[i], "pred_p2.5": pp["p2.5"][sel][i],
                               "pred_p97.5": pp["p97.5"][sel][i], "pred_obs_p2.5": po["p2.5"][i],
                               "pred_obs_p97.5": po["p97.5"][i], "z_at_best": -z}))
    post_rows = []
    for name, q in out["posterior"].items():
        post_rows.append({"parameter": name, **q})
    checks = [Check("posterior predictive p-value (chi-square discrepancy)", f"{out['p_ppc']:.3f}",
                    f">= {out['p_threshold']:g} (verdict: {out['verdict']})", out["p_ppc"] >= out["p_threshold"])]
    checks += _chain_checks(ch, "posterior chain")
    metrics = {"verdict": out["verdict"], "chi2_min": out["chi2_min"], "dof": out["dof"], "p_chi2": out["p_chi2"],
               "p_ppc": out["p_ppc"], "posterior": post_rows, "chain": ch.summary(), "evaluations": n_eval,
               "wall_time_s": dt, "evals_per_s_in_chain": n_eval / dt if dt > 0 else None,
               "evals_per_s_benchmark": ctx.cache.get("evals_per_s"),
               "observation_sigma": {"model_discrepancy_rel": st["model_discrepancy_rel"],
                                     "note": "sigma^2 = Mitsuba stderr^2 + (model discrepancy * E)^2 + luxsim MC sigma^2"},
               "parameters": model.describe()}
    cs = ch.summary()
    post_txt = ", ".join(f"{r['parameter']} {r['p50']:.4f} [{r['p2.5']:.4f}, {r['p97.5']:.4f}]" for r in post_rows)
    metrics["summary"] = (f"posterior chain: {cs['n_walkers']} walkers x {cs['n_steps']} steps, tau_max "
                          f"{cs['tau_max_steps']:.1f} (N/tau {cs['chain_length_over_tau']:.0f}), acceptance "
                          f"{cs['acceptance_mean']:.2f}, {n_eval} evaluations at {n_eval / dt:.0f}/s; {post_txt}; "
                          f"chi2 {out['chi2_min']:.1f} / {out['dof']} dof (p {out['p_chi2']:.3f}), predictive p "
                          f"{out['p_ppc']:.3f}: {out['verdict']}"
                          + ("; chi2 far below its dof: the stated sigma (model discrepancy) is conservative"
                             if out["chi2_min"] < 0.25 * out["dof"] else ""))
    e = pp["p50"][sel] / y - 1
    plots = [("posterior predictive median / observed - 1, with the 95 % predictive interval including observation noise",
              svgplot.error_plot([r.label for r in rows], e, po["p2.5"] / y - 1, po["p97.5"] / y - 1, title=case["id"])),
             ("posterior (pairwise 2-D histograms); red: nominal", svgplot.corner_plot(ch.samples(), ch.names,
                                                                                      truths=model.nominal,
                                                                                      title="posterior"))]
    plots += _chain_plots(ch, "posterior chain")
    return CaseResult(case, "", rows, checks, metrics, plots)


def run_uncertainty_sbc(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Simulation-based calibration: coverage of central intervals over repeated synthetic trials.

    Settings: as :func:`run_uncertainty_calibration` for the model, plus ``n_trials``, ``level``
    (central interval probability) and ``coverage_band`` (accepted pooled coverage).  One row per
    parameter and a pooled row, as fractions.
    """
    pred, sel, values, meta = _cornell_predictor(case, st, ctx)
    model = _calibration_model(case, st, pred)
    sg = _observation_sigma(st, pred, sel, values)
    out = sbc_check(pred, model, sel, sg, n_trials=int(st["n_trials"]), seed=int(st.get("chain_seed", 13)),
                    level=float(st.get("level", 0.9)), tau_factor=float(st.get("tau_factor", 50)),
                    n_walkers=int(st.get("n_walkers", 16)))
    lo, hi = st["coverage_band"]
    rows = [Row(f"coverage of {name}", out["level"], float(c), float(c - out["level"]), None, None, unit="fraction")
            for name, c in out["coverage_per_parameter"].items()]
    rows.append(Row("coverage, pooled", out["level"], out["coverage"], out["coverage"] - out["level"], None,
                    bool(lo <= out["coverage"] <= hi), unit="fraction"))
    lt = out["length_over_tau"]
    checks = [Check(f"pooled {100 * out['level']:g} % interval coverage over {out['n_trials']} trials x "
                    f"{model.ndim} parameters", f"{100 * out['coverage']:.1f} %",
                    f"in [{100 * lo:g} %, {100 * hi:g} %]", lo <= out["coverage"] <= hi),
              Check("every trial's chain >= 50 tau", f"min N/tau = {lt.min():.1f}", ">= 50",
                    bool(lt.min() >= float(st.get("tau_factor", 50)))),
              Check("acceptance fraction (all trials)", f"{out['acceptance'].min():.3f} .. {out['acceptance'].max():.3f}",
                    "in [0.1, 0.9]", bool(out["acceptance"].min() >= 0.1 and out["acceptance"].max() <= 0.9))]
    metrics = {"coverage": out["coverage"], "coverage_per_parameter": out["coverage_per_parameter"],
               "n_trials": out["n_trials"], "level": out["level"], "coverage_band": [lo, hi],
               "tau_max_median": float(np.median(out["tau_max"])), "tau_max_max": float(np.max(out["tau_max"])),
               "length_over_tau_min": float(lt.min()), "acceptance_min": float(out["acceptance"].min()),
               "acceptance_max": float(out["acceptance"].max()),
               "surrogate": "linear in the reflectance scales (central finite differences of the two-fidelity "
                            "predictor: 2 evaluate() calls per parameter), exact product in the global flux scale",
               "surrogate_max_error_in_sigma": out["surrogate_max_error_sigma"], "wall_time_s": out["wall_time_s"],
               "rank_histogram": np.histogram(out["ranks"].ravel(), bins=10, range=(0, out["rank_draws"] + 1))[0].tolist()}
    metrics["summary"] = (f"{out['n_trials']} trials: pooled {100 * out['level']:g} % coverage {100 * out['coverage']:.1f} % ("
                          + ", ".join(f"{k} {100 * v:.0f} %" for k, v in out["coverage_per_parameter"].items())
                          + f"); tau_max median {metrics['tau_max_median']:.1f}, min N/tau {lt.min():.1f}, acceptance "
                          f"{out['acceptance'].min():.2f}..{out['acceptance'].max():.2f}; surrogate error <= "
                          f"{out['surrogate_max_error_sigma']:.2f} sigma")
    plots = [("SBC ranks of the true value among 99 posterior draws, all parameters (flat = calibrated)",
              svgplot.histogram(out["ranks"].ravel(), bins=10, range_=(0, out["rank_draws"] + 1),
                                title="SBC rank histogram", xlabel="rank",
                                expected=out["ranks"].size / 10))]
    return CaseResult(case, "", rows, checks, metrics, plots)
