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

__all__ = ["only_gather_changed", "with_gather_rays"]


def only_gather_changed(old: Quality, new: Quality) -> bool:
    """Whether two settings differ in the gather's rays alone (``gather_rays``, ``gather_ray_share``;
    then the geometry can be reused)."""
    gather_only = {"gather_rays": new.gather_rays, "gather_ray_share": new.gather_ray_share}
    return old != new and dataclasses.replace(old, **gather_only) == new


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
    pts = np.concatenate([g.points_m for g in prep.grids]) if prep.grids else np.zeros((0, 3))
    nrm = np.concatenate([g.normals for g in prep.grids]) if prep.grids else np.zeros((0, 3))
    cast = gather_rays_for(int(gather_rays), len(pts), prep.patches.n * prep.quality.rays_per_patch, gather_ray_share)
    hits = gather_hits(pts, nrm, prep.patches, prep.caster, cast, stage_rng(prep.seed, "gather"))
    timings = {k: 0.0 for k in prep.timings_s} | {"gather_rays": round(time.perf_counter() - t0, 4)}
    quality = dataclasses.replace(prep.quality, gather_rays=cast, gather_ray_share=float(gather_ray_share))
    kept = prep.gather_hits.astype(np.int32) if prep.mesh_gather_hits is None else prep.mesh_gather_hits
    return dataclasses.replace(prep, quality=quality, gather_hits=hits, timings_s=timings,
                               gather_rays_requested=int(gather_rays), mesh_gather_hits=kept)
