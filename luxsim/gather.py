"""Sensor illuminance: exact direct + a final gather of the inter-reflected light.

The indirect illuminance at a sensor is E_ind = integral of L cos dw over the hemisphere =
pi * E_cos[L] = E_cos[B], the mean of the reflected exitance B (lm/m^2) of the patches seen along
stratified cosine-weighted rays.  Its Monte Carlo standard error uses the collapsed-strata
estimator (pairs of neighbouring strata), which respects the stratification.  Emission is not gathered: it is in the
direct term already.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mesh import Patches
from .raycast import RayCaster, resolve_hits
from .sampling import cosine_hemisphere

__all__ = ["GatherResult", "gather_hits", "gather_from_hits", "stratified_stderr", "gather_rays_for",
           "GATHER_MAX_FACTOR"]

_RAY_CHUNK = 1 << 20

#: The most :func:`gather_rays_for` multiplies a preset's gather rays by (two factors of 4).
GATHER_MAX_FACTOR = 16


def gather_rays_for(min_rays: int, n_sensors: int, form_factor_rays: float, share: float) -> int:
    """Final-gather rays per sensor: the preset's number, raised where the gather is cheap.

    A small grid (an office's 55 sensors) pays next to nothing for more gather rays, while their
    noise is most of its interval (1024 rays: ~0.8 % of E at the office's sensors).  So the rays
    are multiplied by 4, then 16 (:data:`GATHER_MAX_FACTOR`; powers of 4 keep the stratified
    pattern square) as long as the gather's rays in all stay within ``share`` x the form-factor
    stage's rays: the gather then costs at most about what the form factors cost.  A large grid
    (36 864 sensors on a 9 216 m^2 floor) keeps the preset's number.  Deterministic: it depends on
    counts only, never on the noise.

    Parameters
    ----------
    min_rays : int
        The preset's (or ``--gather-rays``) rays per sensor: the minimum.
    n_sensors : int
    form_factor_rays : float
        Rays of the form-factor stage (patches x rays per patch).
    share : float
        ``Quality.gather_ray_share``, dimensionless; 0 gives ``min_rays`` exactly.

    Returns
    -------
    int
        ``min_rays`` x 1, 4 or 16.
    """
    rays = int(min_rays)
    if share <= 0 or n_sensors <= 0:
        return rays
    budget = float(share) * float(form_factor_rays)
    factor = 1
    while factor * 4 <= GATHER_MAX_FACTOR and float(n_sensors) * rays * factor * 4 <= budget:
        factor *= 4
    return rays * factor


@dataclass
class GatherResult:
    """Indirect illuminance at sensors.

    Attributes
    ----------
    illuminance_lux : ndarray (S, K)
        Indirect illuminance per band, lx.
    stderr_lux : ndarray (S, K)
        Monte Carlo standard error per band, lx.
    stderr_total_lux : ndarray (S,)
        Monte Carlo standard error of the band sum (the illuminance), lx.
    rays_per_sensor : int
    """

    illuminance_lux: np.ndarray
    stderr_lux: np.ndarray
    stderr_total_lux: np.ndarray
    rays_per_sensor: int


def gather_hits(points_m: np.ndarray, normals: np.ndarray, patches: Patches, caster: RayCaster,
                rays_per_sensor: int, rng: np.random.Generator) -> np.ndarray:
    """Patches seen along stratified cosine-weighted rays from each sensor.

    The geometry part of the final gather; it does not depend on the radiosity, so a solve that
    only changes reflectances or fluxes reuses it (:class:`luxsim.prepared.PreparedScene`).

    Returns
    -------
    ndarray (S, rays_per_sensor), int64
        Patch index hit by each ray, -1 for a miss or the back of a one-sided surface.
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    S, n = len(pts), rays_per_sensor
    hits = np.full((S, n), -1, dtype=np.int64)
    per_chunk = max(1, _RAY_CHUNK // n)
    for s in range(0, S, per_chunk):
        e = min(s + per_chunk, S)
        dirs = cosine_hemisphere(nrm[s:e], n, rng, dtype=np.float32).reshape(-1, 3)  # Embree's precision
        # every ray leaves on the front of its sensor: the origin pushed off once per sensor
        origins = np.repeat(pts[s:e] + caster.offset_m * nrm[s:e], n, axis=0)
        tri = caster.hit_triangles(origins, dirs, unit_directions=True)  # grid normals are unit
        hits[s:e] = resolve_hits(patches, tri, dirs).reshape(e - s, n)
    return hits


def _stratified_stderr(vals: np.ndarray) -> np.ndarray:
    """Standard error of the mean over axis 1 of stratified samples (one per stratum).

    Neighbouring strata are paired (collapsed strata estimator, Cochran 1977 sec. 5A.12):
    var(mean) ~= sum over pairs of (x_a - x_b)^2 / n^2.  Unlike the i.i.d. formula it does not
    count the variation *between* strata, which stratification has already removed, so it is
    much tighter; it stays conservative (>= the true variance in expectation).
    """
    n = vals.shape[1]
    m = n - (n % 2)
    d = vals[:, 0:m:2] - vals[:, 1:m:2]
    var = np.sum(d * d, axis=1) / n ** 2
    if n % 2:  # an odd sample out: add its share with the i.i.d. estimate
        var = var + vals.var(axis=1, ddof=1) / n ** 2
    return np.sqrt(var)


def gather_from_hits(hits: np.ndarray, radiosity: np.ndarray) -> GatherResult:
    """Indirect illuminance (mean reflected exitance over the rays) and its standard error.

    Parameters
    ----------
    hits : ndarray (S, n)
        From :func:`gather_hits`.
    radiosity : ndarray (N, K)
        Reflected exitance per patch and band, lm/m^2.
    """
    S, n = hits.shape
    K = radiosity.shape[1]
    B = np.vstack([radiosity, np.zeros((1, K))])  # index -1 -> zero row
    vals = B[hits]  # (S, n, K)
    mean = vals.mean(axis=1) if n else np.zeros((S, K))
    if n > 1:
        err = _stratified_stderr(vals)
        err_tot = _stratified_stderr(vals.sum(axis=2, keepdims=True))[:, 0]
    else:
        err, err_tot = np.zeros((S, K)), np.zeros(S)
    return GatherResult(mean, err, err_tot, n)


#: Public name of the collapsed-strata standard error (used by :mod:`luxsim.cylindrical`).
stratified_stderr = _stratified_stderr
