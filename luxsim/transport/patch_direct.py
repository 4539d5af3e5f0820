"""Patch-average direct illuminance: the direct term E0 of the radiosity system."""

from __future__ import annotations

import numpy as np

from ..mesh import Patches
from ..raycast import RayCaster
from ..sampling import points_on_triangles
from ..scene import Luminaire
from .direct import direct_illuminance

__all__ = ["patch_direct_illuminance"]


def patch_direct_illuminance(patches: Patches, luminaires: list[Luminaire], caster: RayCaster,
                             rng: np.random.Generator, points_per_patch: int, emitter_subdivision: int,
                             shadow_samples: int) -> np.ndarray:
    """Direct illuminance averaged over each patch, per luminaire, lx.

    The mean over ``points_per_patch`` stratified points of the patch (1 = its centroid: the
    centroid over-estimates a patch's mean near a source, 0.1 % in the CIE 5.8 cube at draft).

    Parameters
    ----------
    patches : Patches
    luminaires : list of Luminaire
    caster : RayCaster
        Occluders (the front patches).
    rng : numpy.random.Generator
        Receiver points and shadow rays.
    points_per_patch : int
    emitter_subdivision, shadow_samples : int
        See :func:`luxsim.transport.direct.direct_illuminance`.

    Returns
    -------
    ndarray (N, n_luminaires)
        lx at each luminaire's stated flux.
    """
    n = points_per_patch
    if n <= 1:
        pts = patches.centroids_m
        nrm = patches.normals
    else:
        pts = points_on_triangles(patches.corners_m, n, rng).reshape(-1, 3)
        nrm = np.repeat(patches.normals, n, axis=0)
    E = direct_illuminance(pts, nrm, luminaires, caster, rng, emitter_subdivision, shadow_samples)
    return E.reshape(patches.n, max(n, 1), -1).mean(axis=1)
