"""Patch-average direct illuminance: the direct term E0 of the radiosity system."""

from __future__ import annotations

import numpy as np

from ..mesh import Patches, patch_points
from ..raycast import RayCaster
from ..sampling import points_on_triangles
from ..scene import Luminaire
from .direct import PAIR_BLOCK, PATCH_FAR_FIELD_TOLERANCE, direct_illuminance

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
    # the plain patches' means over their k points, in blocks of at most PAIR_BLOCK pairs
    E, bound, report = _patch_means(pts, nrm, k, luminaires, caster, rng, emitter_subdivision, shadow_samples,
                                    far_field_tolerance, light_cull, roulette_share)
    if len(cl):
        plain = ~patches.is_cluster
        full_E = np.zeros((patches.n, E.shape[1]))
        full_b = np.zeros_like(full_E)
        full_E[plain], full_b[plain] = E, bound
        n_cl = max(n, CLUSTER_DIRECT_POINTS)
        E_c, b_c, rep_c = _cluster_direct(patches, cl, luminaires, caster, rng, n_cl, emitter_subdivision,
                                          shadow_samples, far_field_tolerance, light_cull, roulette_share)
        full_E[cl], full_b[cl] = E_c, b_c
        if culling_out is not None:
            culling_out.append(_merge_reports(report, rep_c, plain, cl, patches.n))
        return (full_E, full_b) if return_bound else full_E
    if culling_out is not None:
        culling_out.append(report)
    if return_bound:
        return E, bound
    return E


def _patch_means(pts: np.ndarray, nrm: np.ndarray, k: int, luminaires, caster, rng, emitter_subdivision: int,
                 shadow_samples: int, far_field_tolerance: float, light_cull: float, roulette_share: float):
    """Direct light at points grouped ``k`` per patch, as the patches' means: E, bound (M, J) lx
    and the culling report of the patch means (None without culling).  The points go to
    :func:`~luxsim.transport.direct.direct_illuminance` in blocks of whole patches of at most
    :data:`~luxsim.transport.direct.PAIR_BLOCK` pairs, one after another on ``rng``; with one block
    the values are the unblocked ones bit for bit (each patch's mean is its own rows')."""
    J = len(luminaires)
    M = len(pts) // k
    per_block = max(1, PAIR_BLOCK // max(k * J, 1))  # patches
    starts = range(0, max(M, 1), per_block)
    E = bound = None  # with several blocks (M, J) arrays filled block by block; with one, its means
    reports = []
    for s in starts:
        e = min(s + per_block, M)
        E_b, b_b, rep = direct_illuminance(pts[s * k:e * k], nrm[s * k:e * k], luminaires, caster, rng,
                                           emitter_subdivision, shadow_samples, return_bound=True,
                                           far_field_tolerance=far_field_tolerance, light_cull=light_cull,
                                           return_culling=True, roulette_share=roulette_share)
        if k == 1:  # one point per patch (the centroid): its values are the means, no copy
            mean_E, mean_b = E_b, b_b
            del E_b, b_b
        else:
            mean_E = E_b.reshape(e - s, k, J).mean(axis=1)
            del E_b  # each point array goes as soon as its mean is made (the dense arrays are the peak)
            mean_b = b_b.reshape(e - s, k, J).mean(axis=1)
            del b_b
        reports.append(rep.mean_over(k) if rep is not None else None)
        del rep
        if len(starts) == 1:
            E, bound = mean_E, mean_b
        else:
            if E is None:
                E, bound = np.empty((M, J)), np.empty((M, J))
            E[s:e], bound[s:e] = mean_E, mean_b
        del mean_E, mean_b
    return E, bound, _concatenate_reports(reports)


def _combined_report(parts: list, skipped_bound_lux: np.ndarray, roulette_variance_lux2: np.ndarray | None):
    """One culling report of ``parts`` (in receiver order) with the given per-row skipped bounds
    and roulette variances: counts per point concatenated, totals summed, the worst ratio kept."""
    from .light_culling import CullReport
    return CullReport(parts[0].tolerance, skipped_bound_lux, np.concatenate([r.n_culled for r in parts]),
                      np.concatenate([r.n_culled_positive for r in parts]),
                      max(r.achieved_relative for r in parts), sum(r.pairs_evaluated for r in parts),
                      sum(r.pairs_total for r in parts), sum(r.receivers_second_pass for r in parts),
                      parts[0].roulette_share, sum(r.roulette_pairs for r in parts),
                      sum(r.roulette_evaluated for r in parts), roulette_variance_lux2)


def _concatenate_reports(reports: list):
    """One culling report of consecutive blocks of receivers (None without culling)."""
    parts = [r for r in reports if r is not None]
    if len(parts) <= 1:
        return parts[0] if parts else None
    rv = parts[0].roulette_variance_lux2
    return _combined_report(parts, np.concatenate([r.skipped_bound_lux for r in parts]),
                            None if rv is None else np.concatenate([r.roulette_variance_lux2 for r in parts]))


#: Points per cluster of input triangles (at least; more when the preset asks for more): a
#: cluster is larger and, when curved, varied in normal, so one point would not do.
CLUSTER_DIRECT_POINTS = 4


def _cluster_direct(patches: Patches, cl: np.ndarray, luminaires, caster, rng, n: int, emitter_subdivision: int,
                    shadow_samples: int, far_field_tolerance: float, light_cull: float = 0.0,
                    roulette_share: float = 0.0) -> tuple[np.ndarray, np.ndarray, object]:
    """Mean direct illuminance over each cluster ``cl``: stratified points on its member triangles
    (area-weighted), each with its member's normal (the cluster's flux per area), lx; with the
    quadrature bound and the culling report of the cluster means (None without culling)."""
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
    return _patch_means(pts.reshape(-1, 3), nrm.reshape(-1, 3), n, luminaires, caster, rng, emitter_subdivision,
                        shadow_samples, far_field_tolerance, light_cull, roulette_share)


def _merge_reports(plain, clusters, plain_rows: np.ndarray, cl: np.ndarray, n_patches: int):
    """One per-patch culling report from the plain patches' and the clusters' (``cl``) reports,
    both already patch means of their points' skipped bounds (the mean of the points' bounds
    bounds the error of their mean); counts per point."""
    if plain is None and clusters is None:
        return None
    J = (plain if plain is not None else clusters).skipped_bound_lux.shape[1]
    sk = np.zeros((n_patches, J))
    if plain is not None:
        sk[plain_rows] = plain.skipped_bound_lux
    rv = None
    if any(r is not None and r.roulette_variance_lux2 is not None for r in (plain, clusters)):
        rv = np.zeros(n_patches)
        if plain is not None and plain.roulette_variance_lux2 is not None:
            rv[plain_rows] = plain.roulette_variance_lux2
    if clusters is not None:
        sk[cl] = clusters.skipped_bound_lux
        if rv is not None and clusters.roulette_variance_lux2 is not None:
            rv[cl] = clusters.roulette_variance_lux2
    return _combined_report([r for r in (plain, clusters) if r is not None], sk, rv)
