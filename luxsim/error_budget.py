"""What a reported 95 % interval contains: the one place that says it.

Every sensor's ``ci95_lux`` is

    ci95 = 1.96 * sqrt(sigma_gather^2 + sigma_FF^2 + sigma_shadow^2)

* **sampled** parts (Monte Carlo standard errors, combined in quadrature):

  - ``sigma_gather``: the final gather's stratified cosine-weighted rays, by the
    collapsed-strata estimator (:func:`luxsim.gather.gather_from_hits`);
  - ``sigma_FF``: the form factors' ray sampling, from two independent half-ray solves
    (:func:`pooled_half_sigma`: the relative error pooled over each grid);
  - ``sigma_shadow``: the sensors' shadow rays towards area and spherical luminaires (their
    penumbrae), from pairs of neighbouring strata.

* **exact** parts add nothing: unoccluded direct light from Lambertian area emitters (contour
  integrals) and point sources.

* **not included** (known, reported elsewhere, or the subject of open work): the
  discretisation (patch-size) error of the inter-reflected light; the far-field (5x opening)
  rule of photometric luminaires outside their near field; the solver residual (reported as
  ``solver.error_bound``, at most the preset's tolerance, far below the sampled part); band
  averaging (bounded by the preset's band tolerance, reported with the bands).

``CI95_CONTENTS`` repeats this in one sentence for results.json and the command line; the
README and docs/architecture.md link here instead of restating it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CI95_CONTENTS", "Z95", "pooled_half_sigma", "combined_sigma"]

#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.96

CI95_CONTENTS = (
    "ci95_lux = 1.96 x sqrt(final-gather variance + form-factor variance (two independent half-ray "
    "solves, relative error pooled per grid) + shadow-ray variance of the direct light); unoccluded "
    "direct light from area emitters and point sources is exact; NOT included: patch-size "
    "(discretisation) error, the far-field rule of photometric luminaires, solver residual "
    "(see solver.error_bound) and band averaging (see spectral). Defined in luxsim/error_budget.py")


def pooled_half_sigma(Ea: np.ndarray, Eb: np.ndarray, E: np.ndarray, grid_sizes: list[int]) -> np.ndarray:
    """Form-factor standard error of E = (Ea + Eb)/2 from two independent half estimates.

    One pair gives one degree of freedom per sensor, far too few for an interval, so the
    *relative* error is pooled over each grid (over all sensors when a grid has fewer than 8):
    sigma_rel^2 = mean(((Ea - Eb) / 2)^2 / E^2), sigma = sigma_rel * E.

    Parameters
    ----------
    Ea, Eb : ndarray (S,)
        Sensor illuminance from each half, lx.
    E : ndarray (S,)
        Sensor illuminance from the mean, lx.
    grid_sizes : list of int
        Sensors per grid, in order (they sum to S).

    Returns
    -------
    ndarray (S,)
        lx.
    """
    d2 = ((Ea - Eb) / 2.0) ** 2
    rel = np.divide(d2, E ** 2, out=np.zeros_like(E), where=E > 0)
    out = np.zeros_like(E)
    pooled_all = float(rel.mean()) if len(rel) else 0.0
    start = 0
    for n in grid_sizes:  # a few grids
        sl = slice(start, start + n)
        start += n
        r = float(rel[sl].mean()) if n >= 8 else pooled_all
        out[sl] = np.sqrt(r) * E[sl]
    return out


def combined_sigma(*sigmas_lux: np.ndarray | None) -> np.ndarray:
    """Quadrature sum of independent standard errors (``None`` entries skipped), lx."""
    parts = [np.asarray(s, dtype=np.float64) for s in sigmas_lux if s is not None]
    return np.sqrt(sum(p ** 2 for p in parts))
