"""Posterior of model parameters given observed illuminances (emcee), with the chi-square and the
posterior predictive p-value: the engine of ``luxsim calibrate`` and of the Cornell calibration check."""

from __future__ import annotations

import numpy as np

from .mcmc import percentiles, run_emcee
from .model import ParameterModel
from .pool import WalkerPool, one_blas_thread
from .predictor import Predictor

__all__ = ["calibrate", "LogPosterior"]


class LogPosterior:
    """log posterior of theta up to a constant, with the predicted illuminance as emcee's blob.

    Likelihood: independent normal errors ``(observed - E(theta)[sel]) / sigma``.  A deterministic
    function of theta (the prior, the model's inputs and one radiosity re-solve: no random
    numbers, no state carried between calls), so the chain does not depend on where it is
    evaluated (:mod:`luxsim.calibration.pool`).

    Parameters
    ----------
    predictor : Predictor
    model : ParameterModel
    sel : ndarray of int
        Sensor indices observed.
    observed_lux, sigma_lux : ndarray (n,)
        Observations and their standard deviations, lx.
    """

    def __init__(self, predictor: Predictor, model: ParameterModel, sel: np.ndarray, observed_lux: np.ndarray,
                 sigma_lux: np.ndarray) -> None:
        self.predictor = predictor
        self.model = model
        self.sel = np.asarray(sel)
        self.y = np.asarray(observed_lux, dtype=np.float64)
        self.sg = np.asarray(sigma_lux, dtype=np.float64)
        self._nan_blob = np.full(predictor.n_sensors, np.nan)

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """``(log p, E)``: the log posterior (-inf outside the prior or the model) and E (S,), lx."""
        lp = self.model.log_prior(theta)
        if not np.isfinite(lp):
            return -np.inf, self._nan_blob
        R, f, ok = self.model.inputs(theta)
        if not ok:
            return -np.inf, self._nan_blob
        E = self.predictor(R, f)
        return lp - 0.5 * float(np.sum(((self.y - E[self.sel]) / self.sg) ** 2)), E

    def counters(self) -> tuple[int, float]:
        """The predictor's evaluations so far and their time, s."""
        return self.predictor.n_evaluations, self.predictor.eval_time_s

    def for_workers(self) -> "LogPosterior":
        """The same function with :meth:`Predictor.for_workers`: what a Dask worker is sent."""
        return LogPosterior(self.predictor.for_workers(), self.model, self.sel, self.y, self.sg)


def calibrate(predictor: Predictor, model: ParameterModel, sel: np.ndarray, observed_lux: np.ndarray,
              sigma_lux: np.ndarray, *, seed: int, n_walkers: int | None = None, tau_factor: float = 50.0,
              max_steps: int = 50_000, max_time_s: float | None = None, p_threshold: float = 0.05,
              n_ppc: int = 2000, client=None) -> dict:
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
    client : distributed.Client, optional
        Evaluate the chain's log posterior on this cluster (:class:`~luxsim.calibration.pool.WalkerPool`:
        the predictor is scattered once, the walkers mapped in one chunk per worker); the chain is
        the serial chain, bit for bit.  The walkers' starting points are computed here.

    Returns
    -------
    dict
        ``chain``, ``posterior`` (per-parameter percentiles), ``predictive`` (every sensor),
        ``chi2_min``, ``dof``, ``p_chi2``, ``p_ppc``, ``verdict``, ``pool`` (the pool's
        :meth:`~luxsim.calibration.pool.WalkerPool.summary`, or None when serial).
    """
    from scipy import stats

    y = np.asarray(observed_lux, dtype=np.float64)
    sg = np.asarray(sigma_lux, dtype=np.float64)
    log_prob = LogPosterior(predictor, model, sel, y, sg)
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
    pool = None if client is None else WalkerPool(client, log_prob, shipped=log_prob.for_workers())
    with one_blas_thread():  # as on the workers: the same bits wherever the chain is evaluated
        chain = run_emcee(log_prob, p0, seed=seed, names=model.names, tau_factor=tau_factor, max_steps=max_steps,
                          max_time_s=max_time_s, min_steps=300, check_every=50, pool=pool)
    if pool is not None:
        predictor.n_evaluations += pool.n_evaluations
        predictor.eval_time_s += pool.eval_time_s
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
            "residual_z_at_best": resid[best], "best_theta": th[best],
            "pool": None if pool is None else pool.summary()}
