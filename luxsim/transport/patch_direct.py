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
                             return_bound: bool = False, light_cull: float = 0.0,
                             culling_out: list | None = None, roulette_share: float = 0.0
                             ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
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
    light_cull : float
        Many-light culling tolerance (:func:`~luxsim.transport.direct.direct_illuminance`): at
        every receiving point the skipped part is <= light_cull x the computed value, so also
        for each patch mean; 0: every pair.
    culling_out : list, optional
        Receives (appended) the :class:`~luxsim.transport.light_culling.CullReport` with the
        patch means of the points' skipped bounds, (N, n_luminaires) lx (None without culling).
    roulette_share : float
        With culling: Russian roulette of the minor kept pairs
        (:func:`~luxsim.transport.light_culling.culled_direct`), 0 = off.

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
    k = max(n, 1)
    cl = np.flatnonzero(patches.is_cluster)
    if len(cl):  # clusters: the triangle rows above are stand-ins; their points are redone below
        keep = np.repeat(~patches.is_cluster, k)
        pts, nrm = pts[keep], nrm[keep]
    E, bound, report = direct_illuminance(pts, nrm, luminaires, caster, rng, emitter_subdivision, shadow_samples,
                                          return_bound=True, far_field_tolerance=far_field_tolerance,
                                          light_cull=light_cull, return_culling=True, roulette_share=roulette_share)
    if len(cl):
        full_E = np.zeros((patches.n * k, E.shape[1]))
        full_b = np.zeros_like(full_E)
        full_E[keep], full_b[keep] = E, bound
        n_cl = max(n, CLUSTER_DIRECT_POINTS)
        E_c, b_c, rep_c = _cluster_direct(patches, cl, luminaires, caster, rng, n_cl, emitter_subdivision,
                                          shadow_samples, far_field_tolerance, light_cull, roulette_share)
        E = full_E.reshape(patches.n, k, -1).mean(axis=1)
        bound = full_b.reshape(patches.n, k, -1).mean(axis=1)
        E[cl], bound[cl] = E_c, b_c
        if culling_out is not None:
            culling_out.append(_merge_reports(report, rep_c, keep, cl, patches.n, k, n_cl))
        return (E, bound) if return_bound else E
    E = E.reshape(patches.n, k, -1).mean(axis=1)
    if culling_out is not None:
        culling_out.append(report.mean_over(k) if report is not None else None)
    if return_bound:
        return E, bound.reshape(patches.n, k, -1).mean(axis=1)
    return E


#: Points per cluster of input triangles (at least; more when the preset asks for more): a
#: cluster is larger and, when curved, varied in normal, so one point would not do.
CLUSTER_DIRECT_POINTS = 4


def _cluster_direct(patches: Patches, cl: np.ndarray, luminaires, caster, rng, n: int, emitter_subdivision: int,
                    shadow_samples: int, far_field_tolerance: float, light_cull: float = 0.0,
                    roulette_share: float = 0.0) -> tuple[np.ndarray, np.ndarray, object]:
    """Mean direct illuminance over each cluster ``cl``: stratified points on its member triangles
    (area-weighted), each with its member's normal (the cluster's flux per area), lx; with the
    quadrature bound and the points' culling report (None without culling)."""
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
    E, bound, report = direct_illuminance(pts.reshape(-1, 3), nrm.reshape(-1, 3), luminaires, caster, rng,
                                          emitter_subdivision, shadow_samples, return_bound=True,
                                          far_field_tolerance=far_field_tolerance, light_cull=light_cull,
                                          return_culling=True, roulette_share=roulette_share)
    return E.reshape(len(cl), n, -1).mean(axis=1), bound.reshape(len(cl), n, -1).mean(axis=1), report


def _merge_reports(plain, clusters, keep: np.ndarray, cl: np.ndarray, n_patches: int, k: int, n_cl: int):
    """One per-patch culling report from the plain patches' points (``k`` per patch, rows
    ``keep``) and the clusters' points (``n_cl`` per cluster ``cl``): patch means of the skipped
    bounds (the mean of the points' bounds bounds the error of their mean), counts per point."""
    from .light_culling import CullReport
    if plain is None and clusters is None:
        return None
    J = (plain if plain is not None else clusters).skipped_bound_lux.shape[1]
    full = np.zeros((n_patches * k, J))
    if plain is not None:
        full[keep] = plain.skipped_bound_lux
    sk = full.reshape(n_patches, k, J).mean(axis=1)
    rv = None
    if any(r is not None and r.roulette_variance_lux2 is not None for r in (plain, clusters)):
        rv_points = np.zeros(n_patches * k)
        if plain is not None and plain.roulette_variance_lux2 is not None:
            rv_points[keep] = plain.roulette_variance_lux2
        rv = rv_points.reshape(n_patches, k).sum(axis=1) / (k * k)
    if clusters is not None:
        c_mean = clusters.mean_over(n_cl)
        sk[cl] = c_mean.skipped_bound_lux
        if rv is not None and c_mean.roulette_variance_lux2 is not None:
            rv[cl] = c_mean.roulette_variance_lux2
    parts = [r for r in (plain, clusters) if r is not None]
    return CullReport(parts[0].tolerance, sk, np.concatenate([r.n_culled for r in parts]),
                      np.concatenate([r.n_culled_positive for r in parts]),
                      max(r.achieved_relative for r in parts), sum(r.pairs_evaluated for r in parts),
                      sum(r.pairs_total for r in parts), sum(r.receivers_second_pass for r in parts),
                      parts[0].roulette_share, sum(r.roulette_pairs for r in parts),
                      sum(r.roulette_evaluated for r in parts), rv)
