"""The whole path once: stage -> Scene -> patches -> direct + radiosity -> lux at sensors.

This module is wiring only: it calls each stage's owner in data-flow order, gives each its random
stream, times it and reports progress.  The numerical work lives in the modules named below.

====================  =========================================  =================================
step                  owner                                      product
====================  =========================================  =================================
read                  :mod:`luxsim.usd.read`                     Scene (SI units)
grids                 :mod:`luxsim.grids`                        sensor grids (or a work plane)
bands                 :func:`luxsim.spectral.spectral_setup`     SpectralSetup
mesh                  :mod:`luxsim.mesh`                         Patches (uniform, then adaptive)
visibility            :mod:`luxsim.raycast`                      RayCaster (Embree)
direct light          :mod:`luxsim.transport.patch_direct`,      E0 per patch, E_d per sensor
                      :mod:`luxsim.transport.direct`
form factors          :func:`luxsim.transport.formfactors        F and its two halves
                      .split_form_factors`
gather rays           :mod:`luxsim.gather`                       patches seen from each sensor
solve + gather        :class:`luxsim.prepared.PreparedScene`     Evaluation (B, lux, sigma)
results               :mod:`luxsim.results`, :mod:`luxsim        Results, energy balance
                      .energy`
====================  =========================================  =================================
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ._version import __version__
from .energy import direct_flux_by_rays, energy_balance
from .error_budget import CI95_CONTENTS, CI95_HIERARCHICAL, CI95_WITHOUT_MESH, mesh_error_bound
from .gather import gather_hits, gather_rays_for
from .hierarchy import hierarchy_for_scene
from .grids import grids_to_solve
from .memory_guard import check_memory
from .luminaires import luminaire_model
from .luminaires.openings import with_openings
from .cluster import cluster_angle_for
from .mesh import Patches, adaptive_subdivision, mesh_scene, patch_edge_for
from .metrics import engineering_metrics
from .observers import observer_grids
from .patch_textures import check_texture_lookup, texture_setup
from .prepared import PreparedScene
from .quality import Quality, get_quality
from .requirements import apply_requirements
from .raycast import RayCaster
from .regather import halves_the_mesh, only_gather_changed, with_gather_rays, with_mesh_gather_rays
from .results import Results, grid_results, surface_photometry
from .scene import Scene
from .scene_checks import check_scene
from .seeds import stage_rng
from .spectral import spectral_setup
from .target import solve_to_target
from .transport.direct import (PAIR_BLOCK, PROBE_FAR_FIELD_TOLERANCE, PROBE_LIGHT_CULL, ROULETTE_MIN_LUMINAIRES,
                               SENSOR_NEAR_FIELD_SIDES, direct_illuminance)
from .transport.ff_correction import closure_tolerance
from .transport.formfactors import split_form_factors
from .transport.light_culling import culling_summary, kept_pair_share
from .transport.patch_direct import patch_direct_illuminance

__all__ = ["solve", "prepare", "load_scene"]

#: ``progress(stage_name, fraction_done)``
Progress = Callable[[str, float], None]


def load_scene(stage_or_path: str | os.PathLike | Scene | object, **read_options) -> Scene:
    """A Scene from a Scene, a USD path or a ``pxr.Usd.Stage`` (read by :mod:`luxsim.usd.read`).

    ``read_options`` (``purposes``, ``variants``, ``time``) go to :func:`luxsim.usd.read.read_stage`.
    """
    if isinstance(stage_or_path, Scene):
        return stage_or_path
    from .usd.read import read_stage  # pxr is imported only when a stage is read
    return read_stage(stage_or_path, **read_options)


class _Clock:
    """Wall time of each named step, s."""

    def __init__(self) -> None:
        self.timings_s: dict[str, float] = {}
        self._t0 = time.perf_counter()

    def lap(self, name: str) -> None:
        t = time.perf_counter()
        self.timings_s[name] = round(t - self._t0, 4)
        self._t0 = t


def culling_kept_share(scene: Scene, q: Quality, patches: Patches, sensor_pts: np.ndarray, sensor_nrm: np.ndarray,
                       seed: int) -> tuple[float, float] | None:
    """The light culling's sampled shares of evaluated (patch, luminaire) and (sensor, luminaire)
    pairs for the memory guard (:func:`luxsim.transport.light_culling.kept_pair_share` at the
    patch centroids and the sensors, from the ``memory_guard`` stream: no other stage's numbers
    change), or None without culling.
    """
    if not (q.light_cull > 0 and len(scene.luminaires) > 1):
        return None
    models = [luminaire_model(lum) for lum in scene.luminaires]
    rng = stage_rng(seed, "memory_guard")
    return (kept_pair_share(patches.centroids_m, patches.normals, models, q.light_cull, rng),
            kept_pair_share(sensor_pts, sensor_nrm, models, q.light_cull, rng))


def prepare(stage_or_path: str | os.PathLike | Scene | object, quality: str | Quality = "standard",
            seed: int = 0, *, bands: int | None = None, progress: Progress | None = None,
            make_default_grid: bool = True, patch_edge_m: float | None = None, min_divisions: int | None = None,
            rays_per_patch: int | None = None, gather_rays: int | None = None,
            emitter_subdivision: int | None = None, shadow_samples: int | None = None,
            direct_points_per_patch: int | None = None, solver: str | None = None, tolerance: float | None = None,
            band_tolerance: float | None = None, adaptive_levels: int | None = None,
            adaptive_threshold: float | None = None, form_factor_method: str | None = None,
            hemicube_resolution: int | None = None, sensor_shadow_rays: int | None = None,
            max_memory_bytes: int | None = None, texture_lookup: str = "prim",
            cluster_max_angle_deg: float | None = None, light_cull: float | None = None,
            light_roulette: float | None = None, gather_ray_share: float | None = None,
            sensor_direct: bool = True, mesh_companions: bool = False) -> PreparedScene:
    """Read, mesh and compute all geometry of a scene (see :class:`~luxsim.prepared.PreparedScene`).

    Parameters are those of :func:`solve`, and ``sensor_direct``: False leaves out the sensors'
    direct light and the escape check of the luminaires' flux (their arrays are zeros): for the
    mesh-error companions, whose sensors' direct light is not used -- only their patches'
    radiosity, gathered along the companions' rays (:meth:`PreparedScene.mesh_gather_lux`), is.
    Before meshing (with the uniform mesh's exact patch count), after meshing (with the light
    culling's sampled share of evaluated pairs) and after adaptive subdivision (with its exact
    count), :func:`luxsim.memory_guard.check_memory` refuses a scene whose estimated memory
    exceeds ``max_memory_bytes``; with ``mesh_companions`` (the caller will prepare and solve
    the mesh-error companions at 2h and 4h while this scene is held) their estimates count too.

    Returns
    -------
    PreparedScene
    """
    report = progress or (lambda stage, frac: None)
    texture_lookup = check_texture_lookup(texture_lookup)
    clock = _Clock()
    q = get_quality(quality, patch_edge_m=patch_edge_m, min_divisions=min_divisions, rays_per_patch=rays_per_patch,
                    gather_rays=gather_rays, emitter_subdivision=emitter_subdivision, shadow_samples=shadow_samples,
                    direct_points_per_patch=direct_points_per_patch, solver=solver, tolerance=tolerance,
                    band_tolerance=band_tolerance, adaptive_levels=adaptive_levels,
                    adaptive_threshold=adaptive_threshold, form_factor_method=form_factor_method,
                    hemicube_resolution=hemicube_resolution, sensor_shadow_rays=sensor_shadow_rays,
                    cluster_max_angle_deg=cluster_max_angle_deg, light_cull=light_cull, light_roulette=light_roulette,
                    gather_ray_share=gather_ray_share)

    report("read", 0.0)
    scene = load_scene(stage_or_path)
    grids, grid_warnings = grids_to_solve(scene, make_default_grid)
    grids = grids + observer_grids(scene)  # observers' eyes, solved as sensors facing the view
    scene, check_warnings = check_scene(scene, grids)  # on the authored scene: dark luminaires dropped
    scene = with_openings(scene)  # then the luminous openings become surfaces (idempotent)
    warnings = list(scene.warnings) + grid_warnings + check_warnings
    sensor_pts = np.concatenate([g.points_m for g in grids]) if grids else np.zeros((0, 3))
    sensor_nrm = np.concatenate([g.normals for g in grids]) if grids else np.zeros((0, 3))
    clock.lap("read")

    report("spectral", 0.05)
    setup, weighting, reflectance_81 = spectral_setup(scene, q.band_tolerance, bands, return_inputs=True)
    clock.lap("spectral")

    report("mesh", 0.1)
    edge = patch_edge_for(scene, q.patch_edge_m, q.min_divisions)
    # MemoryLimitError before allocating: before meshing the uniform mesh (exact) with no culled
    # pair evaluated (the least this solve needs); after meshing with the culling's sampled share
    # of evaluated pairs; after adaptive subdivision with its exact count -- each before the
    # direct light and the form factors allocate anything
    companion_edges = (tuple(patch_edge_for(scene, k * edge, 1) for k in (2.0, 4.0))
                       if mesh_companions and scene.luminaires else ())  # as _solve_once makes them
    check_memory(scene, q, edge, len(sensor_pts), max_memory_bytes, bands=setup.K, adaptive_share=0.0,
                 companion_edges_m=companion_edges, kept_share=(0.0, 0.0))
    cluster_deg = cluster_angle_for(q.cluster_max_angle_deg, q.form_factor_method, q.solver)  # docs/clustering.md
    patches = mesh_scene(scene, edge, cluster_deg)
    if patches.n_degenerate_skipped:
        warnings.append(f"skipped {patches.n_degenerate_skipped} degenerate (zero-area) triangle(s)")
    kept_share = culling_kept_share(scene, q, patches, sensor_pts, sensor_nrm, seed)
    check_memory(scene, q, edge, len(sensor_pts), max_memory_bytes, bands=setup.K,
                 **({"adaptive_share": 0.0} if q.adaptive_levels > 0 and scene.luminaires else {"n_patches": patches.n}),
                 n_uniform=patches.n, companion_edges_m=companion_edges, kept_share=kept_share)
    clock.lap("mesh")

    report("visibility build", 0.15)
    caster = RayCaster(patches.ray_triangles())
    clock.lap("visibility_build")
    n_uniform = patches.n
    if q.adaptive_levels > 0 and scene.luminaires:
        report("adaptive subdivision", 0.17)
        rng_adaptive = stage_rng(seed, "adaptive")

        def direct_probe(points, normals, occluders):
            probe_caster = RayCaster(occluders)
            step = max(1, PAIR_BLOCK // len(scene.luminaires))  # points per call: its dense arrays bounded
            return np.concatenate([
                direct_illuminance(points[s:s + step], normals[s:s + step], scene.luminaires, probe_caster,
                                   rng_adaptive, q.emitter_subdivision, q.shadow_samples,
                                   far_field_tolerance=PROBE_FAR_FIELD_TOLERANCE,
                                   light_cull=max(q.light_cull, PROBE_LIGHT_CULL) if q.light_cull > 0 else 0.0
                                   ).sum(axis=1)
                for s in range(0, max(len(points), 1), step)])

        patches = adaptive_subdivision(scene, patches, direct_probe, q.adaptive_levels, q.adaptive_threshold)
        check_memory(scene, q, edge, len(sensor_pts), max_memory_bytes, bands=setup.K, n_patches=patches.n,
                     n_uniform=n_uniform, companion_edges_m=companion_edges, kept_share=kept_share)
        caster = RayCaster(patches.ray_triangles())
        clock.lap("adaptive")

    pt = patch_rho = patch_rho_err = None
    if texture_lookup == "patch":  # each patch's own texture footprint (luxsim/patch_textures.py)
        report("textures", 0.19)
        pt, redone, patch_rho, patch_rho_err = texture_setup(scene, patches, q.band_tolerance, bands)
        warnings.extend(pt.warnings)
        if redone is not None:
            setup, weighting, reflectance_81 = redone
        clock.lap("textures")

    report("direct", 0.2)
    patch_cull: list = []  # light culling (q.light_cull > 0): what was skipped, as bounds
    patch_direct, patch_bound = patch_direct_illuminance(
        patches, scene.luminaires, caster, stage_rng(seed, "patch_direct"), q.direct_points_per_patch,
        q.emitter_subdivision, q.shadow_samples, return_bound=True, light_cull=q.light_cull, culling_out=patch_cull,
        roulette_share=q.light_roulette if len(scene.luminaires) >= ROULETTE_MIN_LUMINAIRES else 0.0)
    if sensor_direct:
        sensor_direct_lux, near, sensor_direct_err, sensor_exact, sensor_bound, sensor_cull = direct_illuminance(
            sensor_pts, sensor_nrm, scene.luminaires, caster, stage_rng(seed, "sensor_direct"),
            q.emitter_subdivision, q.sensor_shadow_rays, return_near_field=True, shadow_rays=q.sensor_shadow_rays,
            return_stderr=True, return_exact=True, return_bound=True, near_field_sides=SENSOR_NEAR_FIELD_SIDES,
            light_cull=q.light_cull, return_culling=True, minor_budgets=True)
        reached, reached_err = direct_flux_by_rays(scene.luminaires, patches, caster, stage_rng(seed, "escape"))
    else:  # a mesh-error companion: its sensors' direct light and flux check are never read
        shape = (len(sensor_pts), len(scene.luminaires))
        sensor_direct_lux, sensor_direct_err, sensor_bound = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        near, sensor_exact, sensor_cull = np.zeros(shape, bool), np.ones(shape, bool), None
        reached = reached_err = np.zeros(len(scene.luminaires))
    patch_cull = patch_cull[0] if patch_cull else None
    clock.lap("direct")

    report("form factors", 0.35)
    hierarchy = None
    if q.solver == "hierarchical":  # links instead of the flat matrix (docs/hierarchical.md)
        ff, hierarchy = hierarchy_for_scene(patches, caster, setup, patch_direct, scene.closed,
                                            stage_rng(seed, "hierarchy"))
        halves = ()
    else:
        ff, halves = split_form_factors(patches, caster, q.form_factor_method, rays_per_patch=q.rays_per_patch,
                                        hemicube_resolution=q.hemicube_resolution, closed=scene.closed,
                                        rng_a=stage_rng(seed, "form_factors_a"),
                                        rng_b=stage_rng(seed, "form_factors_b"), rng_near=stage_rng(seed, "near_field"),
                                        closure_tolerance=closure_tolerance(q.tolerance))
    if ff.correction is not None:
        warnings.extend(ff.correction.warnings())
    clock.lap("form_factors")

    report("gather rays", 0.6)
    requested = q.gather_rays  # a small grid gets more where they cost little (luxsim.gather.gather_rays_for)
    q = replace(q, gather_rays=gather_rays_for(requested, len(sensor_pts), patches.n * q.rays_per_patch,
                                               q.gather_ray_share))
    hits = gather_hits(sensor_pts, sensor_nrm, patches, caster, q.gather_rays, stage_rng(seed, "gather"))
    clock.lap("gather_rays")
    return PreparedScene(
        scene=scene, quality=q, gather_rays_requested=int(requested), seed=int(seed), grids=grids, warnings=warnings, spectral=setup,
        weighting=weighting, reflectance_81=reflectance_81, patches=patches, caster=caster, form_factors=ff,
        patch_direct_lux=patch_direct, sensor_direct_lux=sensor_direct_lux, near_field=near, gather_hits=hits,
        patch_edge_m=edge, timings_s=clock.timings_s, form_factor_halves=halves, n_uniform_patches=n_uniform,
        sensor_direct_stderr_lux=sensor_direct_err, direct_reached_lm=reached, direct_reached_stderr_lm=reached_err,
        sensor_direct_exact=sensor_exact, sensor_direct_bound_lux=sensor_bound, patch_direct_bound_lux=patch_bound,
        patch_textures=pt, patch_rho=patch_rho, patch_rho_error=patch_rho_err,
        hierarchy=hierarchy,

        sensor_cull_bound_lux=sensor_cull.skipped_bound_lux if sensor_cull is not None else None,
        patch_cull_bound_lux=patch_cull.skipped_bound_lux if patch_cull is not None else None,
        culling=culling_summary(patch_cull, sensor_cull, patch_direct.sum(axis=1)))


def solve(stage_or_path: str | os.PathLike | Scene | object, quality: str | Quality = "standard",
          seed: int = 0, *, bands: int | None = None, progress: Progress | None = None,
          make_default_grid: bool = True, mesh_error: bool = True, target_error: float | None = None,
          max_time_s: float | None = None, target_on: str = "sensors",
          patch_edge_m: float | None = None, min_divisions: int | None = None,
          rays_per_patch: int | None = None, gather_rays: int | None = None,
          emitter_subdivision: int | None = None, shadow_samples: int | None = None,
          direct_points_per_patch: int | None = None, solver: str | None = None, tolerance: float | None = None,
          band_tolerance: float | None = None, adaptive_levels: int | None = None,
          adaptive_threshold: float | None = None, form_factor_method: str | None = None,
          hemicube_resolution: int | None = None, sensor_shadow_rays: int | None = None,
          max_memory_bytes: int | None = None, texture_lookup: str = "prim",
          cluster_max_angle_deg: float | None = None, light_cull: float | None = None,
          light_roulette: float | None = None, gather_ray_share: float | None = None) -> Results:
    """Solve a scene and return illuminance at every calculation grid.

    Parameters
    ----------
    stage_or_path : str, os.PathLike, pxr.Usd.Stage or Scene
    quality : str or Quality
        Preset name (``draft``, ``standard``, ``high``, ``reference``) or a Quality.
    seed : int
        Seed of every random number used; the same seed gives the same numbers (each stage
        draws from its own stream, :mod:`luxsim.seeds`).
    bands : int, optional
        Force the number of spectral bands.
    progress : callable(stage: str, fraction: float), optional
    make_default_grid : bool
        When the scene has no grid, add the EN 12464-1 work-plane grid (and say so).
    mesh_error : bool
        Estimate the patch-size error of the inter-reflected light by a second solve on a mesh
        of twice the patch edge (Richardson, :func:`luxsim.error_budget.mesh_error_bound`) and
        include it in ci95 (about 30 % more time; off: ci95 leaves it out, and says so).
    target_error : float, optional
        Relative 95 % half-width wanted at every sensor (e.g. 0.002).  luxsim starts from
        ``quality`` and refines -- gather rays, form-factor rays, shadow rays, patch size, band
        tolerance -- where the widest interval says it pays (:func:`luxsim.quality.refine_quality`),
        until every sensor meets the target or ``max_time_s`` would be exceeded.  The gather
        starts from the preset's rays (``gather_ray_share`` 0 unless given): the plan's cost
        weighting decides how many more to cast.
        ``Results.target`` records each step.
    max_time_s : float, optional
        Wall-time budget of the refinement, s.
    target_on : {"sensors", "grid-stats"}
        What ``target_error`` applies to: every sensor (default) or each grid's E_avg / E_min.
    patch_edge_m, min_divisions, rays_per_patch, gather_rays, emitter_subdivision, shadow_samples, \
    direct_points_per_patch, solver, tolerance, band_tolerance, adaptive_levels, adaptive_threshold, \
    form_factor_method, hemicube_resolution, sensor_shadow_rays, cluster_max_angle_deg, light_cull, \
    light_roulette, gather_ray_share : optional
        Override the preset's knob of the same name (``None``: keep it); units and meaning in
        :class:`luxsim.quality.Quality`.
    max_memory_bytes : int, optional
        Refuse (InputError) a solve whose estimated memory exceeds this, before allocating
        (default 75 % of the available memory; :mod:`luxsim.memory_guard`).
    texture_lookup : {"prim", "patch"}
        A textured diffuse colour as each prim's area-weighted mean (default), or per patch over
        its own UV footprint (:mod:`luxsim.patch_textures`; its estimated error is in ci95).

    Returns
    -------
    Results
    """
    report = progress or (lambda stage, frac: None)
    q = get_quality(quality, patch_edge_m=patch_edge_m, min_divisions=min_divisions, rays_per_patch=rays_per_patch,
                    gather_rays=gather_rays, emitter_subdivision=emitter_subdivision, shadow_samples=shadow_samples,
                    direct_points_per_patch=direct_points_per_patch, solver=solver, tolerance=tolerance,
                    band_tolerance=band_tolerance, adaptive_levels=adaptive_levels,
                    adaptive_threshold=adaptive_threshold, form_factor_method=form_factor_method,
                    hemicube_resolution=hemicube_resolution, sensor_shadow_rays=sensor_shadow_rays,
                    cluster_max_angle_deg=cluster_max_angle_deg, light_cull=light_cull, light_roulette=light_roulette,
                    gather_ray_share=gather_ray_share)
    texture_lookup = check_texture_lookup(texture_lookup)
    scene = load_scene(stage_or_path)
    if target_error is None:
        return _solve_once(scene, q, seed, bands, report, make_default_grid, mesh_error, max_memory_bytes,
                           texture_lookup)
    if gather_ray_share is None:  # --target-error: its cost-weighted plan sets the gather rays, from the preset's
        q = replace(q, gather_ray_share=0.0)
    reuse: dict = {}  # the last step's prepared scenes, kept for a step that changes the gather rays only
    return solve_to_target(lambda qq: _solve_once(scene, qq, seed, bands, lambda stage, frac: None,
                                                   make_default_grid, mesh_error, max_memory_bytes, texture_lookup,
                                                   reuse),
                           q, target_error, max_time_s, report, target_on)


def _requested(prep: PreparedScene) -> Quality:
    """The settings a prepared scene was asked for (its ``quality`` has the gather rays cast)."""
    return replace(prep.quality, gather_rays=prep.gather_rays_requested or prep.quality.gather_rays)


def _solve_once(scene: Scene, q: Quality, seed: int, bands: int | None, report: Progress,
                make_default_grid: bool, mesh_error: bool, max_memory_bytes: int | None = None,
                texture_lookup: str = "prim", reuse: dict | None = None) -> Results:
    """prepare + evaluate + (mesh-error companion) + results, at fixed settings; ``reuse`` (a
    ``--target-error`` loop's dict) keeps the prepared scenes for a next step that changes only the
    gather rays (:mod:`luxsim.regather`)."""
    last = (reuse or {}).pop("prepared", None)
    last_coarse = None
    if last is not None and only_gather_changed(_requested(last[0]), q):
        prep, last_coarse = with_gather_rays(last[0], q.gather_rays, q.gather_ray_share), last[1]  # (2h, 4h)
    else:
        if (last is not None and last[1] is not None and mesh_error and halves_the_mesh(
                _requested(last[0]), q, last[0].patch_edge_m, patch_edge_for(last[0].scene, q.patch_edge_m,
                                                                              q.min_divisions))):
            last_coarse = (last[0], last[1][0])  # the last mesh (h) and its 2h companion: now 2h and 4h
        del last  # free the rest of the last step's geometry before preparing anew
        prep = prepare(scene, q, seed, bands=bands, progress=report, make_default_grid=make_default_grid,
                       max_memory_bytes=max_memory_bytes, texture_lookup=texture_lookup,
                       mesh_companions=mesh_error)  # the companions, new or reused, are held with it
        if last_coarse is not None:  # compared along the rays the companions were gathered with
            prep = with_mesh_gather_rays(prep, last_coarse[0].mesh_hits.shape[1])
    scene, q, patches, ff, setup = prep.scene, prep.quality, prep.patches, prep.form_factors, prep.spectral
    clock = _Clock()
    report("solve", 0.7)
    ev = prep.evaluate(callback=lambda it, res, B: report("solve", 0.7 + 0.25 * min(1.0, it / 100)),
                       form_factor_error=True, direct_bound=True)
    sol = ev.solution
    clock.lap("solve")
    coarse_pair = None
    coarse_preps = None
    if mesh_error and patches.n and scene.luminaires:
        report("mesh error", 0.95)
        if last_coarse is not None:  # reused as they are (a gather-only step, or a halved mesh): the
            coarse_preps = last_coarse  # fine mesh is compared along their rays (prep.mesh_gather_hits)
        else:  # meshes of 2h and 4h (the 4h one costs ~1/16), with the fine mesh's gather rays
            coarse_preps = tuple(prepare(scene, q, seed, bands=bands, make_default_grid=make_default_grid,
                                         patch_edge_m=k * prep.patch_edge_m, min_divisions=1, gather_ray_share=0.0,
                                         max_memory_bytes=max_memory_bytes, texture_lookup=texture_lookup,
                                         sensor_direct=False)
                                 for k in (2.0, 4.0))
        ev_coarse = coarse_preps[0].evaluate(form_factor_error=True)
        E_4h = coarse_preps[1].mesh_gather_lux(coarse_preps[1].evaluate().solution.radiosity)
        ev.mesh_bound_lux = mesh_error_bound(prep.mesh_gather_lux(sol.radiosity),
                                             coarse_preps[0].mesh_gather_lux(ev_coarse.solution.radiosity),
                                             E_coarser_lux=E_4h)
        coarse_pair = (coarse_preps[0], ev_coarse)
        clock.lap("mesh_error")
    if reuse is not None:
        reuse["prepared"] = (prep, coarse_preps)

    grids = grid_results(prep.grids, ev, setup, prep.near_field, [l.path for l in scene.luminaires],
                         prep.sensor_direct_exact, prep.sensor_cull_bound_lux)
    report("engineering metrics", 0.97)
    grids, engineering = engineering_metrics(prep, ev, grids, coarse_pair,  # docs/engineering-metrics.md
                                             coarser=coarse_preps[1] if coarse_preps else None)
    clock.lap("engineering")
    report("done", 1.0)
    incident = ev.E0 + ff.matrix @ sol.radiosity
    surfaces, patch_table = surface_photometry(scene, patches, incident, sol.radiosity, ev.E0, ev.rho)
    balance = energy_balance(float(sum(l.flux_lm for l in scene.luminaires)), patches.areas_m2, ev.rho, ev.E0,
                             sol.radiosity, incident, ff, float(prep.direct_reached_lm.sum()),
                             float(np.sqrt((prep.direct_reached_stderr_lm ** 2).sum())))
    warnings = prep.warnings + balance.warnings()
    clock.lap("results")
    timings = prep.timings_s | clock.timings_s

    res = Results(
        luxsim_version=__version__,
        scene=str(scene.source),
        quality=q.to_dict() | {"patch_edge_used_m": prep.patch_edge_m, "gather_rays_requested": prep.gather_rays_requested},
        seed=int(seed),
        grids=grids,
        solver={"method": sol.method, "iterations": sol.iterations, "matvecs": sol.matvecs,
                "converged": sol.converged, "tolerance": sol.tolerance,
                "residual": sol.residual, "error_bound": sol.error_bound, "message": sol.message}
        | ({"hierarchy": prep.hierarchy.to_dict()} if prep.hierarchy is not None else {}),
        timings_s=timings | {"total": round(sum(timings.values()), 4)},
        warnings=warnings,
        spectral={"bands": setup.K, "band_edges_nm": setup.bands.edges_nm.tolist(), "reason": setup.bands.reason,
                  "proxy_error": setup.bands.proxy_error},
        error={"residual_flux_fraction": sol.residual,
               "energy_balance_residual": balance.residual,
               "energy_balance": balance.to_dict(),
               "form_factor_correction": ff.correction.to_dict() if ff.correction else None,
               "form_factor_escape_fraction": ff.escape_fraction,
               "ci95_note": (CI95_CONTENTS if ev.mesh_bound_lux is not None else CI95_WITHOUT_MESH)
               + (CI95_HIERARCHICAL if prep.hierarchy is not None else ""),
               "mesh_error": {"method": "Richardson, meshes of edge h and 2h, order 1 (noise kept: conservative); "
                                        "where E(h) - E(2h) and E(2h) - E(4h) disagree in sign, the larger of the two",
                              "coarse_patch_edge_m": 2.0 * prep.patch_edge_m,
                              "coarser_patch_edge_m": 4.0 * prep.patch_edge_m,
                              "gather_rays": int(prep.mesh_hits.shape[1])}
               if ev.mesh_bound_lux is not None
               else None},
        luminaires=[{"path": l.path, "kind": l.kind, "flux_lm": l.flux_lm, "position_m": l.position_m.tolist()}
                    for l in scene.luminaires],
        surfaces=surfaces,
        patch_table=patch_table,
        patches={"count": patches.n, "front": patches.n_front, "edge_m": prep.patch_edge_m,
                 "uniform_count": prep.n_uniform_patches, "adaptive_levels": q.adaptive_levels,
                 "form_factor_nnz": ff.nnz, "rays_per_patch": q.rays_per_patch,
                 "form_factor_method": "hierarchical" if prep.hierarchy is not None else q.form_factor_method,
                 "degenerate_skipped": patches.n_degenerate_skipped, "light_culling": prep.culling,
                 "texture_lookup": prep.patch_textures.summary() if prep.patch_textures is not None
                 else {"lookup": "prim"},
                 "clusters": int(patches.is_cluster.sum()), "cluster_max_angle_deg": q.cluster_max_angle_deg},
        internals={"patches": patches, "radiosity_lm_m2": sol.radiosity, "direct_lux": ev.E0,
                   "irradiance_lux": incident, "rho": ev.rho, "form_factors": ff, "scene": scene,
                   "form_factor_halves": prep.form_factor_halves, "patch_textures": prep.patch_textures},
        engineering=engineering,
    )
    apply_requirements(res)  # verdicts per grid (luxsim/requirements.py)
    return res
