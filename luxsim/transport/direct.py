"""Direct illuminance from luminaires at receiving points, with shadow rays.

A thin loop over the luminaires: each is classified by :func:`luxsim.luminaires.luminaire_model`
and its model computes its own contribution (vectorised over the points):

* Lambertian **area emitters** (:mod:`luxsim.luminaires.area`): the *exact* unoccluded
  illuminance of every emitting triangle (Lambert's contour integral, clipped to the receiver's
  horizon) times the visible fraction of n^2 area-stratified shadow rays, each weighted by its
  cos cos / r^2 contribution.  Unoccluded, the result is exact at any distance (near field
  included); the shadow rays only decide penumbrae.
* **Point-like emitters** (:mod:`luxsim.luminaires.point`: points, spheres;
  :mod:`luxsim.luminaires.photometric`: photometric webs) contribute I(direction) cos / d^2
  with visibility from shadow rays to points on the luminous sphere (spheres) or to the centre.
  Within ``NEAR_FIELD_FACTOR`` (5) opening sizes of a photometric luminaire the opening is split
  into sub-sources, each radiating its area share of I(direction) from its own position.

Illuminance in lux for a luminaire whose flux is in lumens.
"""

from __future__ import annotations

import numpy as np

from ..luminaires import luminaire_model
from ..raycast import RayCaster
from ..scene import Luminaire

__all__ = ["direct_illuminance"]


def direct_illuminance(points_m: np.ndarray, normals: np.ndarray, luminaires: list[Luminaire],
                       caster: RayCaster | None, rng: np.random.Generator,
                       emitter_subdivision: int = 8, shadow_samples: int = 4,
                       return_near_field: bool = False, shadow_rays: int | None = None,
                       return_stderr: bool = False) -> np.ndarray | tuple[np.ndarray, ...]:
    """Direct illuminance at points from each luminaire.

    Parameters
    ----------
    points_m : ndarray (P, 3)
        Receiving points, world metres.
    normals : ndarray (P, 3)
        Unit receiver normals.
    luminaires : list of Luminaire
    caster : RayCaster or None
        Occluding geometry; None means unoccluded.
    rng : numpy.random.Generator
    emitter_subdivision : int
        n: each receiver casts n^2 stratified shadow rays towards each Lambertian area emitter
        (unless ``shadow_rays`` is given); in the near field of a photometric luminaire its
        opening is split into 2^k <= 2n sub-sources per side, each no larger than 1/5 of the
        distance.
    shadow_samples : int
        Shadow rays per receiver towards a spherical luminaire.
    return_near_field : bool
        Also return which (point, luminaire) pairs were treated as near field.
    shadow_rays : int, optional
        Shadow rays per receiver towards each area emitter (overrides n^2).
    return_stderr : bool
        Also return the Monte Carlo standard error of each value (shadow-ray sampling), lx.

    Returns
    -------
    E : ndarray (P, n_luminaires)
        Illuminance, lx.
    near : ndarray (P, n_luminaires), bool
        With ``return_near_field``: the pair was within NEAR_FIELD_FACTOR opening sizes of a
        photometric luminaire, so its opening was subdivided.
    stderr : ndarray (P, n_luminaires)
        With ``return_stderr``.

    Raises
    ------
    InputError
        A luminaire of unknown ``kind`` (see :func:`luxsim.luminaires.luminaire_model`).
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    out = np.zeros((len(pts), len(luminaires)))
    err = np.zeros_like(out)
    near = np.zeros((len(pts), len(luminaires)), dtype=bool)
    n_area = shadow_rays if shadow_rays is not None else emitter_subdivision ** 2
    models = [luminaire_model(lum) for lum in luminaires]  # InputError for an unknown kind
    for j, model in enumerate(models):  # few luminaires; each call is vectorised over points
        if model.flux_lm == 0:
            continue
        out[:, j], near[:, j], err[:, j] = model.direct_illuminance(
            pts, nrm, caster, rng, shadow_rays=n_area, shadow_samples=shadow_samples,
            near_field_sides=2 * emitter_subdivision)
    res = (out,)
    if return_near_field:
        res += (near,)
    if return_stderr:
        res += (err,)
    return res if len(res) > 1 else out
