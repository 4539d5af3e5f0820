"""Generic emcee runs: run until the chain is a set number of autocorrelation times long, and the
chain with its convergence diagnostics (:class:`ChainResult`)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

__all__ = ["ChainResult", "run_emcee", "percentiles"]


@dataclass
class ChainResult:
    """An emcee run and its convergence diagnostics.

    Attributes
    ----------
    chain : ndarray (n_steps, n_walkers, d)
    log_prob : ndarray (n_steps, n_walkers)
    blobs : ndarray (n_steps, n_walkers, S) or None
        Per-sample predictions returned by the log-probability function.
    tau : ndarray (d,)
        Integrated autocorrelation time per parameter, steps (``get_autocorr_time(quiet=True)``).
    tau_history : list of (int, list of float)
        (chain length, tau estimates) at each check.
    acceptance : ndarray (n_walkers,)
    burn, thin : int
        Steps discarded at the start and thinning of the returned samples.
    tau_factor : float
        Required chain length in units of tau_max.
    converged : bool
        ``n_steps >= tau_factor * max(tau)``.
    wall_time_s : float
    names : list of str
    """

    chain: np.ndarray
    log_prob: np.ndarray
    blobs: np.ndarray | None
    tau: np.ndarray
    tau_history: list
    acceptance: np.ndarray
    burn: int
    thin: int
    tau_factor: float
    wall_time_s: float
    names: list = field(default_factory=list)

    @property
    def n_steps(self) -> int:
        """Chain length, steps."""
        return int(self.chain.shape[0])

    @property
    def n_walkers(self) -> int:
        """Number of walkers."""
        return int(self.chain.shape[1])

    @property
    def tau_max(self) -> float:
        """Largest integrated autocorrelation time, steps."""
        return float(np.max(self.tau)) if self.tau.size else 0.0

    @property
    def converged(self) -> bool:
        """``n_steps >= tau_factor * tau_max`` with every tau finite."""
        return bool(np.all(np.isfinite(self.tau)) and self.n_steps >= self.tau_factor * self.tau_max)

    def samples(self) -> np.ndarray:
        """Post-burn-in, thinned samples, flattened.

        Returns
        -------
        ndarray (n, d)
        """
        return self.chain[self.burn::self.thin].reshape(-1, self.chain.shape[2])

    def sample_blobs(self) -> np.ndarray | None:
        """The blobs of :meth:`samples` (same burn-in and thinning), flattened.

        Returns
        -------
        ndarray (n, S) or None
            None when the log-probability function returned no blobs.
        """
        if self.blobs is None:
            return None
        b = self.blobs[self.burn::self.thin]
        return b.reshape(-1, *b.shape[2:])

    def sample_log_prob(self) -> np.ndarray:
        """The log probability of :meth:`samples`.

        Returns
        -------
        ndarray (n,)
        """
        return self.log_prob[self.burn::self.thin].reshape(-1)

    def summary(self) -> dict:
        """Convergence numbers for the report.

        Returns
        -------
        dict
            Walkers, steps, tau per parameter (steps), chain length over tau, acceptance,
            burn-in, thinning, effective samples, wall time (s).
        """
        n_eff = self.n_steps * self.n_walkers / self.tau_max if self.tau_max > 0 else float("nan")
        return {"n_walkers": self.n_walkers, "n_steps": self.n_steps, "ndim": int(self.chain.shape[2]),
                "tau_steps": {n: float(t) for n, t in zip(self.names, self.tau)},
                "tau_max_steps": self.tau_max,
                "chain_length_over_tau": self.n_steps / self.tau_max if self.tau_max > 0 else float("inf"),
                "required_chain_length_over_tau": self.tau_factor,
                "converged": self.converged,
                "acceptance_mean": float(np.mean(self.acceptance)),
                "acceptance_min": float(np.min(self.acceptance)),
                "acceptance_max": float(np.max(self.acceptance)),
                "burn_in_steps": self.burn, "thin": self.thin,
                "n_samples_kept": int(len(self.samples())),
                "effective_samples": n_eff,
                "wall_time_s": self.wall_time_s}


def _moves():
    import emcee
    return [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)]


def run_emcee(log_prob: Callable, p0: np.ndarray, *, seed: int, names: Sequence[str], tau_factor: float = 50.0,
              min_steps: int = 200, max_steps: int = 50_000, check_every: int = 100, vectorize: bool = False,
              max_time_s: float | None = None, burn_factor: float = 3.0, pool=None) -> ChainResult:
    """Run emcee until the chain is ``tau_factor`` integrated autocorrelation times long.

    Parameters
    ----------
    log_prob : callable
        ``theta (d,) -> log p`` or ``-> (log p, blob)``; with ``vectorize`` ``(n, d) -> (n,)``.
    p0 : ndarray (n_walkers, d)
        Initial walker positions.
    seed : int
        Seeds emcee's random state (reproducible chains).
    tau_factor : float
        Stop once ``N >= tau_factor * max(tau)`` and the tau estimate changed by < 5 % since the
        last check (emcee's recommended rule, with 50 instead of its 100).
    names : sequence of str
        Parameter names (kept in the result).
    min_steps, max_steps, check_every : int
        Steps at least, at most, and between convergence checks.
    vectorize : bool
        ``log_prob`` takes all walkers at once.
    max_time_s : float, optional
        Also stop after this wall time (the result then reports ``converged`` honestly).
    burn_factor : float
        Discard ``burn_factor * tau_max`` steps; samples are thinned by ``tau_min / 2``.
    pool : object with ``map(func, iterable)``, optional
        Where emcee evaluates ``log_prob`` (e.g. :class:`luxsim.calibration.pool.WalkerPool`);
        emcee draws its random numbers outside the map, so for a deterministic ``log_prob`` the
        chain is the same as without a pool.

    Returns
    -------
    ChainResult

    Notes
    -----
    Moves: 80 % differential evolution, 20 % DE snooker (emcee.moves), which mix faster than the
    default stretch move on the correlated, nearly Gaussian targets here.
    """
    import emcee

    p0 = np.asarray(p0, dtype=np.float64)
    nw, d = p0.shape
    sampler = emcee.EnsembleSampler(nw, d, log_prob, vectorize=vectorize, moves=_moves(), pool=pool)
    sampler.random_state = np.random.RandomState(seed % (2 ** 32)).get_state()
    t0 = time.perf_counter()
    history = []
    old = None
    for _ in sampler.sample(p0, iterations=max_steps, progress=False):
        n = sampler.iteration
        if n % check_every and n != max_steps:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):  # a not-yet-moving parameter gives nan: not converged
            tau = sampler.get_autocorr_time(tol=0, quiet=True)
        history.append((int(n), [float(t) for t in tau]))
        done = (n >= min_steps and np.all(np.isfinite(tau)) and n >= tau_factor * np.max(tau)
                and old is not None and np.all(np.abs(old - tau) / tau < 0.05))
        old = tau
        if done or (max_time_s is not None and time.perf_counter() - t0 > max_time_s):
            break
    wall = time.perf_counter() - t0
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.asarray(sampler.get_autocorr_time(quiet=True), dtype=np.float64)
    chain = sampler.get_chain()
    try:
        blobs = sampler.get_blobs()
    except Exception:
        blobs = None
    tmax = float(np.max(tau)) if np.all(np.isfinite(tau)) else chain.shape[0] / 10
    burn = min(int(math.ceil(burn_factor * tmax)), chain.shape[0] // 2)
    thin = max(1, int(0.5 * np.min(tau))) if np.all(np.isfinite(tau)) else 1
    return ChainResult(chain=chain, log_prob=sampler.get_log_prob(), blobs=None if blobs is None else np.asarray(blobs),
                       tau=tau, tau_history=history, acceptance=np.asarray(sampler.acceptance_fraction),
                       burn=burn, thin=thin, tau_factor=float(tau_factor), wall_time_s=wall, names=list(names))


def percentiles(x: np.ndarray, axis: int = 0) -> dict:
    """The 2.5, 16, 50, 84 and 97.5 percentiles of samples.

    Parameters
    ----------
    x : ndarray
        Samples along ``axis``.
    axis : int

    Returns
    -------
    dict
        ``p2.5``, ``p16``, ``p50``, ``p84``, ``p97.5`` (unit of ``x``).
    """
    q = np.percentile(x, [2.5, 16, 50, 84, 97.5], axis=axis)
    return {"p2.5": q[0], "p16": q[1], "p50": q[2], "p84": q[3], "p97.5": q[4]}
