"""Simulation-based calibration (SBC) of the posterior machinery, on a linear surrogate of the
predictor (so that a hundred chains are affordable)."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from .mcmc import run_emcee
from .model import ParameterModel
from .predictor import Predictor

__all__ = ["linear_surrogate", "sbc_check"]


def linear_surrogate(predictor: Predictor, model: ParameterModel,
                     steps: np.ndarray | None = None) -> tuple[Callable[[np.ndarray], np.ndarray], dict]:
    """First-order surrogate of ``E(theta)`` around the nominal parameters, from the predictor.

    A global flux factor (a ``flux_scale`` on every luminaire) enters exactly as a product
    (illuminance is linear in flux); every other parameter is linearised by central finite
    differences (two ``evaluate`` calls per parameter).

    Parameters
    ----------
    predictor : Predictor
    model : ParameterModel
    steps : ndarray (d,), optional
        Finite-difference half-steps per parameter (default: half the prior's standard deviation
        for normal priors, 0.01 otherwise), in the parameters' units.

    Returns
    -------
    f : callable
        ``theta (n, d) -> E (n, S)``, lx.
    info : dict
        ``g0`` (S,, lx), ``J`` (S, d', lx per unit parameter), ``steps``, ``n_evaluations``,
        ``global`` and ``linear`` (parameter indices).
    """
    th0 = model.nominal
    glob = [k for k, p in enumerate(model.params)
            if p.kind == "flux_scale" and len(p.targets) == model.n_luminaires]
    lin = [k for k in range(model.ndim) if k not in glob]
    if steps is None:
        steps = np.array([0.5 * (p.prior.b if p.prior.kind == "normal" else 0.01) for p in model.params])

    def ev(th):
        R, f, _ = model.inputs(th)
        return predictor(np.clip(R, 0, 1), f)

    g0 = ev(th0)
    J = np.zeros((len(g0), len(lin)))
    for c, k in enumerate(lin):  # one column per parameter
        e = np.zeros(model.ndim)
        e[k] = steps[k]
        J[:, c] = (ev(th0 + e) - ev(th0 - e)) / (2 * steps[k])

    def f(theta):
        t = np.atleast_2d(theta)
        scale = np.prod(t[:, glob] / th0[glob], axis=1) if glob else np.ones(len(t))
        return scale[:, None] * (g0[None] + (t[:, lin] - th0[lin]) @ J.T)

    return f, {"g0": g0, "J": J, "steps": steps, "n_evaluations": 1 + 2 * len(lin), "global": glob, "linear": lin}


def sbc_check(predictor: Predictor, model: ParameterModel, sel: np.ndarray, sigma_lux: np.ndarray, *,
              n_trials: int, seed: int, level: float = 0.9, tau_factor: float = 50.0, n_walkers: int = 16,
              max_steps: int = 20_000, n_validate: int = 5) -> dict:
    """Simulation-based calibration of the posterior machinery on a linear surrogate.

    Each trial draws ``theta_true`` from the prior, synthesises observations
    ``y = f(theta_true)[sel] + N(0, sigma)`` with the surrogate ``f`` (:func:`linear_surrogate`),
    samples the posterior with emcee (same likelihood and priors as :func:`calibrate`, run until
    ``tau_factor`` autocorrelation times) and records whether the central ``level`` interval of
    each parameter covers the truth, and the truth's rank among posterior draws.

    Parameters
    ----------
    predictor, model : Predictor, ParameterModel
        The surrogate is built from these; its priors are the trials' priors.
    sel : ndarray of int
        Sensors that the synthetic observations are taken at.
    sigma_lux : ndarray (n,)
        Standard deviation of the synthetic observations, lx.
    n_trials : int
    seed : int
    level : float
        Central interval probability whose coverage is recorded.
    tau_factor : float
        Each chain runs to this many autocorrelation times.
    n_walkers, max_steps : int
    n_validate : int
        Prior draws on which the surrogate is compared with the real predictor.

    Returns
    -------
    dict
        ``coverage`` (pooled over parameters and trials), ``coverage_per_parameter``, ``ranks``,
        per-trial convergence (``tau_max``, ``length_over_tau``, ``acceptance``), surrogate
        validation error, timings.
    """
    f, info = linear_surrogate(predictor, model)
    rng = np.random.default_rng(seed)
    # how good is the surrogate?  a few prior draws through the real predictor (error in sigma units)
    checks = model.sample_prior(rng, n_validate)
    checks[:, info["global"]] = model.nominal[info["global"]]  # exact in the global flux: judge the rest
    err = []
    for th in checks:
        R, fl, _ = model.inputs(th)
        Ereal = predictor(np.clip(R, 0, 1), fl)[sel]
        err.append(np.max(np.abs(f(th)[0][sel] - Ereal) / sigma_lux))
    sg = np.asarray(sigma_lux, dtype=np.float64)
    lo_q, hi_q = 50 * (1 - level), 50 * (1 + level)
    covered, ranks, taus, lengths, acc = [], [], [], [], []
    t0 = time.perf_counter()
    L = 99
    for t in range(n_trials):  # loop over trials
        truth = model.sample_prior(rng, 1)[0]
        y = f(truth)[0][sel] + rng.standard_normal(len(sel)) * sg

        def lp(theta, y=y):
            prior = model.log_prior(theta)
            ok = np.isfinite(prior)
            out = np.full(len(theta), -np.inf)
            if ok.any():
                E = f(theta[ok])[:, sel]
                out[ok] = prior[ok] - 0.5 * np.sum(((y[None] - E) / sg[None]) ** 2, axis=1)
            return out

        p0 = model.sample_prior(rng, n_walkers)
        glob = info["global"]
        for k in glob:  # start the broad global scale near its least-squares value
            th = p0.copy()
            th[:, k] = model.params[k].nominal
            g = f(th)[:, sel]
            p0[:, k] = np.sum(y * g / sg ** 2, axis=1) / np.sum(g * g / sg ** 2, axis=1) * \
                (1 + 0.005 * rng.standard_normal(n_walkers))
            pr = model.params[k].prior
            if pr.kind != "normal":
                p0[:, k] = np.clip(p0[:, k], pr.a * 1.001, pr.b * 0.999)
        ch = run_emcee(lp, p0, seed=seed * 1000 + t, names=model.names, tau_factor=tau_factor, vectorize=True,
                       min_steps=300, max_steps=max_steps)
        post = ch.samples()
        lo, hi = np.percentile(post, [lo_q, hi_q], axis=0)
        covered.append((truth >= lo) & (truth <= hi))
        draw = post[np.linspace(0, len(post) - 1, L).astype(int)]
        ranks.append(np.sum(draw < truth[None], axis=0))
        taus.append(ch.tau_max)
        lengths.append(ch.n_steps / ch.tau_max)
        acc.append(float(np.mean(ch.acceptance)))
    cov = np.asarray(covered)
    return {"coverage": float(cov.mean()), "coverage_per_parameter": dict(zip(model.names, cov.mean(axis=0).tolist())),
            "n_trials": n_trials, "level": level, "ranks": np.asarray(ranks), "rank_draws": L,
            "tau_max": np.asarray(taus), "length_over_tau": np.asarray(lengths), "acceptance": np.asarray(acc),
            "surrogate_max_error_sigma": float(max(err)) if err else float("nan"),
            "surrogate": {k: info[k] for k in ("n_evaluations",)}, "wall_time_s": time.perf_counter() - t0,
            "model": model}
