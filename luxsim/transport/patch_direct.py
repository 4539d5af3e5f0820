"""Patch-average direct illuminance: the direct term E0 of the radiosity system."""

from __future__ import annotations

import numpy as np

from ..mesh import Patches, patch_points
from ..raycast import RayCaster
from ..sampling import points_on_triangles
from ..scene import Luminaire
from .direct import PATCH_FAR_FIELD_TOLERANCE, direct_illuminance

__all__ = ["patch_direct_illuminance"]


def patch_direct_illuminance(patches: Patches, luminaires: list[Luminaire], caster: RayCaster,
                             rng: np.random.Generator, points_per_patch: int, emitter_subdivision: int,
                             shadow_samples: int, far_field_tolerance: float = PATCH_FAR_FIELD_TOLERANCE,
                             return_bound: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Direct illuminance averaged over each patch, per luminaire, lx.

    The mean over ``points_per_patch`` stratified points of the patch (1 = its centroid: the
    centroid over-estimates a patch's mean near a source, 0.1 % in the CIE 5.8 cube at draft).
    A cluster of input triangles (docs/clustering.md) takes at least ``CLUSTER_DIRECT_POINTS``
    points on its members, each with its member's normal.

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
    cl = np.flatnonzero(patches.is_cluster)
    if len(cl):  # clusters: the triangle rows above are stand-ins; their points are redone below
        keep = np.repeat(~patches.is_cluster, max(n, 1))
        pts, nrm = pts[keep], nrm[keep]
    E, bound = direct_illuminance(pts, nrm, luminaires, caster, rng, emitter_subdivision, shadow_samples,
                                  return_bound=True, far_field_tolerance=far_field_tolerance)
    if len(cl):
        full_E = np.zeros((patches.n * max(n, 1), E.shape[1]))
        full_b = np.zeros_like(full_E)
        full_E[keep], full_b[keep] = E, bound
        E_c, b_c = _cluster_direct(patches, cl, luminaires, caster, rng, max(n, CLUSTER_DIRECT_POINTS),
                                   emitter_subdivision, shadow_samples, far_field_tolerance)
        E = full_E.reshape(patches.n, max(n, 1), -1).mean(axis=1)
        bound = full_b.reshape(patches.n, max(n, 1), -1).mean(axis=1)
        E[cl], bound[cl] = E_c, b_c
        return (E, bound) if return_bound else E
    E = E.reshape(patches.n, max(n, 1), -1).mean(axis=1)
    if return_bound:
        return E, bound.reshape(patches.n, max(n, 1), -1).mean(axis=1)
    return E


#: Points per cluster of input triangles (at least; more when the preset asks for more): a
#: cluster is larger and, when curved, varied in normal, so one point would not do.
CLUSTER_DIRECT_POINTS = 4


def _cluster_direct(patches: Patches, cl: np.ndarray, luminaires, caster, rng, n: int, emitter_subdivision: int,
                    shadow_samples: int, far_field_tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean direct illuminance over each cluster ``cl``: stratified points on its member triangles
    (area-weighted), each with its member's normal (the cluster's flux per area), lx."""
    pts = np.zeros((len(cl), n, 3))
    nrm = np.zeros((len(cl), n, 3))
    # patch_points works on a range; clusters are contiguous after the plain front patches, but
    # back twins are not: draw per contiguous run
    runs = np.split(cl, np.flatnonzero(np.diff(cl) != 1) + 1)
    at = 0
    for r in runs:  # a handful of runs (front clusters, their twins), not a loop over patches
        p, q = patch_points(patches, int(r[0]), int(r[-1]) + 1, n, rng)
        pts[at:at + len(r)], nrm[at:at + len(r)] = p, q
        at += len(r)
    E, bound = direct_illuminance(pts.reshape(-1, 3), nrm.reshape(-1, 3), luminaires, caster, rng,
                                  emitter_subdivision, shadow_samples, return_bound=True,
                                  far_field_tolerance=far_field_tolerance)
    return E.reshape(len(cl), n, -1).mean(axis=1), bound.reshape(len(cl), n, -1).mean(axis=1)
