"""Reuse a prepared scene when only the final-gather rays change (``--target-error`` steps).

The final gather's rays (:func:`luxsim.gather.gather_hits`) are the only part of
:func:`luxsim.pipeline.prepare` that depends on ``Quality.gather_rays`` and
``Quality.gather_ray_share`` (how many are cast: :func:`luxsim.gather.gather_rays_for`): the mesh, the direct
light, the form factors and the ray caster do not.  A ``--target-error`` step that refines only the
gather (:func:`luxsim.quality.refine_quality`) therefore keeps all of them and casts the new gather
rays alone, from the same stream (``stage_rng(seed, "gather")``) -- exactly what a fresh
``prepare`` at the new settings computes, at a fraction of its cost.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .gather import gather_hits, gather_rays_for
from .prepared import PreparedScene
from .quality import Quality
from .seeds import stage_rng

__all__ = ["only_gather_changed", "with_gather_rays", "halves_the_mesh", "with_mesh_gather_rays", "MESH_INDEPENDENT_KNOBS"]


def _sensors(prep: PreparedScene) -> tuple[np.ndarray, np.ndarray]:
    """All grids' sensor points (S, 3), m, and unit normals (S, 3), in the gather's order."""
    if not prep.grids:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate([g.points_m for g in prep.grids]), np.concatenate([g.normals for g in prep.grids])


def only_gather_changed(old: Quality, new: Quality) -> bool:
    """Whether two settings differ in the gather's rays alone (``gather_rays``, ``gather_ray_share``;
    then the geometry can be reused)."""
    gather_only = {"gather_rays": new.gather_rays, "gather_ray_share": new.gather_ray_share}
    return old != new and dataclasses.replace(old, **gather_only) == new


#: The knobs that do not change the mesh made at a given used edge (ray counts, the solver's
#: tolerance; ``patch_edge_m`` and ``min_divisions`` only through the used edge, compared apart): a
#: companion solved with other values is as valid a mesh-error companion (more noise is kept in
#: the estimate: conservative).
MESH_INDEPENDENT_KNOBS = ("gather_rays", "gather_ray_share", "rays_per_patch", "shadow_samples", "sensor_shadow_rays",
             "min_divisions", "patch_edge_m", "tolerance")


def halves_the_mesh(old: Quality, new: Quality, old_edge_used_m: float, new_edge_used_m: float) -> bool:
    """Whether a ``--target-error`` step went from patch edge h to exactly h / 2, with the same
    mesh-making settings otherwise (adaptive subdivision, form-factor method, direct light...).

    Then the last step's mesh (h) and its 2h companion are this step's 2h and 4h companions: the
    mesh depends on the used edge alone (``min_divisions`` only caps the edge,
    :func:`luxsim.mesh.patch_edge_for`), so only the new fine mesh is prepared.  Ray counts may
    differ (:data:`MESH_INDEPENDENT_KNOBS`)."""
    if not (old_edge_used_m > 0 and abs(new_edge_used_m - 0.5 * old_edge_used_m) <= 1e-9 * old_edge_used_m):
        return False
    same = {k: getattr(new, k) for k in MESH_INDEPENDENT_KNOBS}
    return dataclasses.replace(old, **same) == new


def with_mesh_gather_rays(prep: PreparedScene, rays: int) -> PreparedScene:
    """The prepared scene with ``mesh_gather_hits`` cast at ``rays`` per sensor (the count its
    reused mesh-error companions were gathered with), from the gather's own stream, so the
    patch-size estimate compares the meshes along the same rays; ``prep`` itself when it already
    casts that many."""
    if prep.gather_hits.shape[1] == int(rays):
        return prep
    pts, nrm = _sensors(prep)
    hits = gather_hits(pts, nrm, prep.patches, prep.caster, int(rays), stage_rng(prep.seed, "gather"))
    return dataclasses.replace(prep, mesh_gather_hits=hits.astype(np.int32))


def with_gather_rays(prep: PreparedScene, gather_rays: int, gather_ray_share: float = 0.0) -> PreparedScene:
    """The prepared scene with new final-gather rays per sensor, everything else reused.

    Parameters
    ----------
    prep : PreparedScene
        Not modified.
    gather_rays : int
        Rays per sensor asked for (the minimum).
    gather_ray_share : float
        As ``Quality.gather_ray_share``: the rays cast are
        ``gather_rays_for(gather_rays, sensors, patches x rays_per_patch, gather_ray_share)``,
        as a fresh :func:`~luxsim.pipeline.prepare` casts; 0 (default): exactly ``gather_rays``.

    Returns
    -------
    PreparedScene
        A copy whose ``gather_hits``, ``quality.gather_rays`` (cast), ``quality.gather_ray_share``
        and ``gather_rays_requested`` are new; ``mesh_gather_hits`` keeps the hits of the first
        gather (those the mesh-error companions were gathered with); its ``timings_s`` has the new ``gather_rays`` time
        and 0 for every reused stage.
    """
    t0 = time.perf_counter()
    pts, nrm = _sensors(prep)
    cast = gather_rays_for(int(gather_rays), len(pts), prep.patches.n * prep.quality.rays_per_patch, gather_ray_share)
    hits = gather_hits(pts, nrm, prep.patches, prep.caster, cast, stage_rng(prep.seed, "gather"))
    timings = {k: 0.0 for k in prep.timings_s} | {"gather_rays": round(time.perf_counter() - t0, 4)}
    quality = dataclasses.replace(prep.quality, gather_rays=cast, gather_ray_share=float(gather_ray_share))
    kept = prep.gather_hits.astype(np.int32) if prep.mesh_gather_hits is None else prep.mesh_gather_hits
    return dataclasses.replace(prep, quality=quality, gather_hits=hits, timings_s=timings,
                               gather_rays_requested=int(gather_rays), mesh_gather_hits=kept)
