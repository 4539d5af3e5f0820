"""Patch-average direct illuminance: the direct term E0 of the radiosity system."""

from __future__ import annotations

import numpy as np

from ..mesh import Patches
from ..raycast import RayCaster
from ..sampling import points_on_triangles
from ..scene import Luminaire
from .direct import PATCH_FAR_FIELD_TOLERANCE, direct_illuminance

__all__ = ["patch_direct_illuminance"]


def patch_direct_illuminance(patches: Patches, luminaires: list[Luminaire], caster: RayCaster,
                             rng: np.random.Generator, points_per_patch: int, emitter_subdivision: int,
                             shadow_samples: int, far_field_tolerance: float = PATCH_FAR_FIELD_TOLERANCE,
                             return_bound: bool = False, light_cull: float = 0.0,
                             culling_out: list | None = None) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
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
    far_field_tolerance : float
        Relative bound a photometric opening's quadrature must reach at each receiving point
        (default :data:`~luxsim.transport.direct.PATCH_FAR_FIELD_TOLERANCE`, 1e-2: looser than
        the sensors' 1e-3, since this term only feeds the inter-reflection and its bound is
        carried into the sensors' interval).
    return_bound : bool
        Also return the patch mean of the points' quadrature bounds.
    light_cull : float
        Many-light culling tolerance (:func:`~luxsim.transport.direct.direct_illuminance`): at
        every receiving point the skipped part is <= light_cull x the computed value, so also
        for each patch mean; 0: every pair.
    culling_out : list, optional
        Receives (appended) the :class:`~luxsim.transport.light_culling.CullReport` with the
        patch means of the points' skipped bounds, (N, n_luminaires) lx (None without culling).

    Returns
    -------
    E : ndarray (N, n_luminaires)
        lx at each luminaire's stated flux.
    bound : ndarray (N, n_luminaires)
        With ``return_bound``: bound of the quadrature error of ``E`` (the mean of the points'
        bounds bounds the error of their mean), lx.
    """
    n = points_per_patch
    if n <= 1:
        pts = patches.centroids_m
        nrm = patches.normals
    else:
        pts = points_on_triangles(patches.corners_m, n, rng).reshape(-1, 3)
        nrm = np.repeat(patches.normals, n, axis=0)
    E, bound, report = direct_illuminance(pts, nrm, luminaires, caster, rng, emitter_subdivision, shadow_samples,
                                          return_bound=True, far_field_tolerance=far_field_tolerance,
                                          light_cull=light_cull, return_culling=True)
    E = E.reshape(patches.n, max(n, 1), -1).mean(axis=1)
    if culling_out is not None:
        culling_out.append(report.mean_over(max(n, 1)) if report is not None else None)
    if return_bound:
        return E, bound.reshape(patches.n, max(n, 1), -1).mean(axis=1)
    return E
