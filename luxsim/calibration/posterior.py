"""Posterior of model parameters given observed illuminances (emcee), with the chi-square and the
posterior predictive p-value: the engine of ``luxsim calibrate`` and of the Cornell calibration check."""

from __future__ import annotations

import numpy as np

from .mcmc import percentiles, run_emcee
from .model import ParameterModel
from .predictor import Predictor

__all__ = ["calibrate"]


def calibrate(predictor: Predictor, model: ParameterModel, sel: np.ndarray, observed_lux: np.ndarray,
              sigma_lux: np.ndarray, *, seed: int, n_walkers: int | None = None, tau_factor: float = 50.0,
              max_steps: int = 50_000, max_time_s: float | None = None, p_threshold: float = 0.05,
              n_ppc: int = 2000) -> dict:
    """Posterior of the model parameters given observed illuminances (emcee).

    Likelihood: independent normal errors ``(observed - E(theta)[sel]) / sigma``.  The posterior
    predictive p-value is ``P(T(y_rep, theta) >= T(y, theta))`` with ``T`` the chi-square
    discrepancy, over posterior draws of theta and replicated data ``y_rep ~ N(E(theta), sigma)``.

    Parameters
    ----------
    predictor : Predictor
    model : ParameterModel
    sel : ndarray of int
        Sensor indices observed.
    observed_lux, sigma_lux : ndarray (n,)
        Observations and their standard deviations, lx.
    seed : int
    n_walkers : int, optional
        emcee walkers (default ``max(12, 2 d + 4)``).
    tau_factor : float
        Run the chain to this many integrated autocorrelation times.
    max_steps : int
    max_time_s : float, optional
        Stop the chain after this wall time, s.
    p_threshold : float
        Verdict "consistent" when the predictive p-value is at least this.
    n_ppc : int
        Posterior draws used for the predictive distributions and the p-value.

    Returns
    -------
    dict
        ``chain``, ``posterior`` (per-parameter percentiles), ``predictive`` (every sensor),
        ``chi2_min``, ``dof``, ``p_chi2``, ``p_ppc``, ``verdict``.
    """
    from scipy import stats

    y = np.asarray(observed_lux, dtype=np.float64)
    sg = np.asarray(sigma_lux, dtype=np.float64)
    S = predictor.n_sensors
    nan_blob = np.full(S, np.nan)

    def log_prob(theta):
        lp = model.log_prior(theta)
        if not np.isfinite(lp):
            return -np.inf, nan_blob
        R, f, ok = model.inputs(theta)
        if not ok:
            return -np.inf, nan_blob
        E = predictor(R, f)
        return lp - 0.5 * float(np.sum(((y - E[sel]) / sg) ** 2)), E

    rng = np.random.default_rng(seed)
    nw = n_walkers or max(12, 2 * model.ndim + 4)
    p0 = model.sample_prior(rng, nw)
    # a global flux factor with a broad prior: start each walker at the least-squares scale
    glob = [k for k, p in enumerate(model.params)
            if p.kind == "flux_scale" and len(p.targets) == model.n_luminaires and p.prior.kind != "normal"]
    for k in glob:
        for w in range(nw):
            th = p0[w].copy()
            th[k] = 1.0
            R, f, _ = model.inputs(th)
            g = predictor(np.clip(R, 0, 1), f)[sel]
            p0[w, k] = float(np.sum(y * g / sg ** 2) / np.sum(g * g / sg ** 2)) * (1 + 0.005 * rng.standard_normal())
        pr = model.params[k].prior
        p0[:, k] = np.clip(p0[:, k], pr.a * 1.001, pr.b * 0.999)
    chain = run_emcee(log_prob, p0, seed=seed, names=model.names, tau_factor=tau_factor, max_steps=max_steps,
                      max_time_s=max_time_s, min_steps=300, check_every=50)
    th = chain.samples()
    E = chain.sample_blobs()
    lpost = chain.sample_log_prob()
    good = np.all(np.isfinite(E), axis=1)
    th, E, lpost = th[good], E[good], lpost[good]
    if len(th) > n_ppc:
        idx = np.linspace(0, len(th) - 1, n_ppc).astype(int)
        th, E, lpost = th[idx], E[idx], lpost[idx]
    resid = (y[None] - E[:, sel]) / sg[None]
    T_obs = np.sum(resid ** 2, axis=1)
    y_rep = E[:, sel] + rng.standard_normal(E[:, sel].shape) * sg[None]
    T_rep = np.sum(((y_rep - E[:, sel]) / sg[None]) ** 2, axis=1)
    p_ppc = float(np.mean(T_rep >= T_obs))
    best = int(np.argmin(T_obs))
    chi2_min = float(T_obs[best])
    dof = max(len(y) - model.ndim, 1)
    p_chi2 = float(stats.chi2.sf(chi2_min, dof))
    post = {p.name: {k: float(v) for k, v in percentiles(th[:, i]).items()} for i, p in enumerate(model.params)}
    pred = percentiles(E)
    pred_obs = percentiles(y_rep)
    return {"model": model, "chain": chain, "samples": th, "E_samples": E, "posterior": post,
            "predictive": pred, "predictive_observed": pred_obs, "chi2_min": chi2_min, "dof": dof,
            "p_chi2": p_chi2, "p_ppc": p_ppc, "p_threshold": p_threshold,
            "verdict": "consistent" if p_ppc >= p_threshold else "inconsistent",
            "residual_z_at_best": resid[best], "best_theta": th[best]}
