"""Likelihood-evaluation throughput: :meth:`luxsim.pipeline.PreparedScene.evaluate` re-solves per second."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..prepared import PreparedScene

__all__ = ["evals_per_second"]


def evals_per_second(prep: PreparedScene, n: int = 40, repeats: int = 5, seed: int = 0) -> dict:
    """Likelihood-evaluation throughput of a PreparedScene: ``evaluate`` calls per second.

    Each call re-solves with randomly perturbed reflectances (+-2 %) and flux scales (+-5 %), as a
    chain would.

    Parameters
    ----------
    prep : luxsim.pipeline.PreparedScene
    n : int
        Calls per timed run.
    repeats : int
        Timed runs.
    seed : int
        Seeds the perturbations.

    Returns
    -------
    dict
        ``evals_per_s_median`` (1/s, median over the runs), ``runs`` (each run's rate, 1/s),
        ``n_per_run``, ``patches``, ``bands``, ``preset``, ``tol``.
    """
    rng = np.random.default_rng(seed)
    n_lum = len(prep.scene.luminaires)
    base = prep.reflectance_81
    runs = []
    for _ in range(repeats):
        R = [np.clip(base * rng.uniform(0.98, 1.02, (len(base), 1)), 0, 1) for _ in range(n)]
        F = [rng.uniform(0.95, 1.05, n_lum) for _ in range(n)]
        t = time.perf_counter()
        for r, fl in zip(R, F):
            prep.evaluate(reflectance_81=r, flux_scale=fl, tol=1e-6)
        runs.append(n / (time.perf_counter() - t))
    return {"evals_per_s_median": float(np.median(runs)), "runs": [float(r) for r in runs], "n_per_run": n,
            "patches": int(prep.patches.n), "bands": int(prep.spectral.K), "preset": prep.quality.name,
            "tol": 1e-6}
