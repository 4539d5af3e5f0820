"""The memory guard: estimate every stage's patches, rays and bytes from the scene, before allocating.

:func:`estimate_memory` counts the uniform patches *exactly* without building them (the mesher's
own rules: parallelogram pairs are gridded into ``2 ceil(|u|/h) ceil(|w|/h)`` cells, other
triangles split into ``ceil(longest edge / h)^2``, two-sided ones get a twin), so a scene meshed
at 1 mm is judged in milliseconds.  Adaptive subdivision cannot be counted before direct light
is known, so the pipeline checks twice (:func:`check_memory`): before meshing with the uniform
patches only (``adaptive_share=0``: the least the solve can need, so a refusal there is certain)
and, when adaptive subdivision ran, again with its exact patch count before the direct-light and
form-factor stages allocate anything.  Without a patch count, :func:`estimate_memory` takes
:data:`ADAPTIVE_SPLIT_SHARE` per round (an upper guess).

Each stage has a *peak* (what it holds at its largest, its own product included) and a *kept*
part (its product, alive until the results); the estimate of a solve is the largest of
``kept by the stages before + this stage's peak`` over the stages in the pipeline's order
(:attr:`MemoryEstimate.total_bytes`).  With the mesh-error companions (meshes of 2h and 4h,
prepared and solved while the fine one is held) their stages follow the fine mesh's
(:func:`check_memory` ``companion_edges_m``).  The bytes per unit are the code's arrays, measured:
the traced peak (``tracemalloc``, every numpy and scipy allocation) of each stage on the issue-10
open-plan office, n = 1 ... 4 (and 8 at draft), at draft and standard, rounded up by 15-30 %
(``benchmarks/memory_model.py`` prints measured against estimated per stage; docs/scale.md,
"The memory model"); the fixed parts are the stages' chunked ray workspaces.  Embree's BVH is
not traced; it is counted per triangle:

=============  =================================================================================
stage          peak (kept)
=============  =================================================================================
clustering     with clustering (docs/clustering.md), before meshing:
               ``CLUSTER_PEAK_BYTES_PER_TRIANGLE`` per scene triangle +
               ``CLUSTER_PEAK_BYTES_PER_PIECE`` per cluster member (``CLUSTER_CACHE_BYTES_PER_PIECE``
               kept for the mesher)
mesh           ``MESH_PEAK_BYTES`` per patch (``PATCH_BYTES`` kept: corners, normals, centroids,
               areas, indices) + ``ELEMENT_PEAK_BYTES`` per cluster member (``ELEMENT_KEPT_BYTES``
               kept)
visibility     ``EMBREE_BYTES_PER_TRIANGLE`` per front patch and cluster member (BVH + float32
               copy; kept)
adaptive       the probes: direct light at 4 points per uniform patch (as ``patch_direct``)
patch_direct   ``DIRECT_PAIR_BYTES`` per (receiving point, luminaire) pair (the dense arrays of
               values, errors, bounds and the culling's selection) plus, per worker thread or
               process, ``DIRECT_CALL_FIXED_BYTES`` + ``DIRECT_CALL_BYTES_PER_RECEIVER`` per
               receiver of one luminaire's call (its chunked shadow rays and the emitter cells'
               factors); kept ``DIRECT_KEPT_PATCH_BYTES`` per (patch, luminaire)
sensor_direct  the same at the sensors; kept ``DIRECT_KEPT_SENSOR_BYTES`` per (sensor, luminaire)
escape         ``ESCAPE_BYTES_PER_RAY`` per emission ray of one luminaire (the flux check casts one
               batch per luminaire)
form_factors   :func:`luxsim.transport.formfactors.estimate_form_factor_memory` (bytes per
               form-factor ray + two ray workspaces: the halves run side by side); kept
               ``FF_KEPT_BYTES_PER_RAY`` of that module (the mean and the two half-ray matrices:
               each entry 8 B value + 4 B index, x 1.5 past 2^31 entries); with
               ``--solver hierarchical`` the links instead
               (:func:`luxsim.hierarchy.estimate_hierarchy_memory`)
gather         8 B per gather ray kept, + ``GATHER_BYTES_PER_RAY`` per ray up to ``RAY_WORKSPACE_BYTES``
solve          ``SOLVE_PEAK_BYTES_PER_RAY`` per form-factor ray (the symmetric weighted operator
               of the conjugate gradients is built per solve) + ``SOLVER_VECTORS`` vectors of
               N x bands (kept) + the gather's (sensors x rays x bands) values
results        ``RESULTS_BYTES`` + ``RESULTS_BYTES_PER_SENSOR`` per sensor (grid statistics, tables)
=============  =================================================================================

The estimate is compared with ``max_memory_bytes`` (default: :data:`DEFAULT_SHARE` of the
available memory, ``MemAvailable`` in ``/proc/meminfo``, else of the physical memory); a scene
over it is refused with :class:`luxsim.errors.MemoryLimitError` quoting the estimate, its largest
stage and the knobs to turn.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import InputError, MemoryLimitError
from .energy import ESCAPE_RAYS
from .gather import gather_rays_for
from .luminaires import model_name
from .cluster import cluster_angle_for
from .mesh import cluster_parts, find_parallelograms  # the mesher's own selection: the count stays exact
from .processes import default_processes
from .quality import Quality
from .raycast import default_threads
from .sampling import triangle_areas
from .scene import Scene
from .hierarchy import DEFAULT_SAMPLES as HIERARCHY_SAMPLES, estimate_hierarchy_memory
from .transport.direct import PAIR_BLOCK
from .transport.formfactors import (FF_KEPT_BYTES_PER_RAY, estimate_form_factor_memory,
                                   form_factor_index_factor)

__all__ = ["MemoryEstimate", "estimate_memory", "check_memory", "companion_estimates", "solve_peak_bytes",
           "direct_stage_bytes",
           "available_memory_bytes", "count_patches", "count_cluster_elements",
           "DEFAULT_SHARE", "parse_memory"]

#: Share of the available memory a solve may plan to use when no limit is given.
DEFAULT_SHARE = 0.75
#: Share of patches an adaptive round splits into four when no patch count is given (an upper
#: guess; measured on the open-plan office at ``standard``: 4.6 % at n = 4, docs/scale.md).
ADAPTIVE_SPLIT_SHARE = 0.3
_MIB = 1 << 20
#: Mesh: kept per patch (measured 190 B), and the mesher's peak per patch (measured <= 600 B).
PATCH_BYTES = 400
MESH_PEAK_BYTES = 800
#: Clustering finely tessellated surfaces (docs/clustering.md), measured with ``tracemalloc`` on
#: the open-plan office with 20 164-triangle rounded desks (n = 1, 2; patch edges 0.25-2 m):
#: finding the clusters (before meshing: the guard's count) peaks at 716 B per scene triangle +
#: 438 B per member triangle (fitted; 22-138 MiB), rounded up, and keeps the members for the
#: mesher (measured 85-86 B each).  The mesh then holds each member (corners, normal, area, its
#: patch: measured <= 119 B kept, <= 343 B at the mesher's peak); adaptive subdivision's mesh
#: its own copy (measured 241-253 B per member).
CLUSTER_PEAK_BYTES_PER_TRIANGLE = 800
CLUSTER_PEAK_BYTES_PER_PIECE = 500
CLUSTER_CACHE_BYTES_PER_PIECE = 96
ELEMENT_PEAK_BYTES = 400
ELEMENT_KEPT_BYTES = 128
ADAPTIVE_ELEMENT_KEPT_BYTES = 320
EMBREE_BYTES_PER_TRIANGLE = 160
#: Direct light per (receiving point, luminaire) pair, bytes: the dense arrays of
#: :func:`luxsim.transport.light_culling.culled_direct` (value, error, bound, skipped bound: 32 B;
#: near, exact, kept, budget class: 4 B; the roulette's weight 4 B), or without culling those of
#: :func:`luxsim.transport.direct.direct_illuminance` (value, error, bound, near, exact: 26 B).
DIRECT_DENSE_BYTES = 40
DIRECT_DENSE_BYTES_UNCULLED = 26
#: Per pair that culling evaluates: its index pair, order, values and the evaluation's results
#: on their way back (measured 78 B at n = 4 standard, 3.8 M of 8.0 M pairs evaluated).  The
#: share of evaluated pairs is sampled after meshing (:func:`luxsim.transport.light_culling.kept_pair_share`).
DIRECT_KEPT_PAIR_BYTES = 96
#: One luminaire's call, per worker: its shadow rays, in chunks of at most
#: :data:`~luxsim.luminaires.base.PAIR_CHUNK` (``DIRECT_BYTES_PER_SHADOW_RAY`` each, at most
#: ``DIRECT_CALL_FIXED_BYTES``: measured 82-88 MiB for area lights at 9 to 2 048 rays per
#: receiver), and the emitter cells' factors per receiver (measured 161 MiB for 218 624
#: receivers at 16 cells).
DIRECT_CALL_FIXED_BYTES = 96 * _MIB
DIRECT_BYTES_PER_SHADOW_RAY = 256
DIRECT_CALL_BYTES_PER_RECEIVER = 640
#: Kept after the direct light, per (patch, luminaire): the patch means of the values, their
#: bounds and (with culling) the skipped bounds, 8 B each, and with culling the report's counts
#: per receiving point (24 B); per (sensor, luminaire): value, error, bound, skipped bound, near
#: and exact flags (34 B).
DIRECT_KEPT_PATCH_BYTES = 24
DIRECT_KEPT_SENSOR_BYTES = 34
#: A ray-casting stage's chunked workspace (2^20 rays: origins, directions, hits; measured
#: <= 100 MiB for the gather and the flux check).
RAY_WORKSPACE_BYTES = 128 * _MIB
#: The flux check's workspace per emission ray (one batch per luminaire), bytes.
ESCAPE_BYTES_PER_RAY = 480
#: The gather's workspace per ray of its first chunk (measured 75-100 B), bytes.
GATHER_BYTES_PER_RAY = 128
#: The solves (:meth:`luxsim.prepared.PreparedScene.evaluate`): per solve the conjugate
#: gradients' symmetric weighted operator (A F, its transpose, their mean on A F's indices) on
#: top of the kept matrices: measured 56.5 B per form-factor ray at n = 2 standard (69-72 B
#: before the mean reused the indices).
SOLVE_PEAK_BYTES_PER_RAY = 72
SOLVER_VECTORS = 12
SOLVE_KEPT_BYTES_PER_PAIR = 2
#: The results' grids, statistics and tables: a fixed part (measured 44 MiB on the first solve of
#: a process) and per sensor (measured 68 MiB at 36 864 sensors).
RESULTS_BYTES = 64 * _MIB
RESULTS_BYTES_PER_SENSOR = 2048
_GIB = float(1 << 30)


@dataclass
class MemoryEstimate:
    """Estimated size of one solve.

    Attributes
    ----------
    patches : int
        Patches after meshing (exact) and adaptive subdivision (exact when counted, else
        estimated).
    uniform_patches : int
        Patches of the uniform mesh (exact).
    rays : dict
        Stage -> rays cast (upper estimates: every luminaire at every receiver).
    bytes_by_stage : dict
        Stage -> its peak, bytes (its product included), in the pipeline's order.
    kept_by_stage : dict
        Stage -> the bytes it leaves alive until the results.
    subdivision_pending : bool
        The estimate is of the uniform mesh, and adaptive subdivision is still to come (it can
        only add patches).
    """

    patches: int
    uniform_patches: int
    rays: dict = field(default_factory=dict)
    bytes_by_stage: dict = field(default_factory=dict)
    subdivision_pending: bool = False
    kept_by_stage: dict = field(default_factory=dict)

    @property
    def kept_bytes(self) -> int:
        """What the prepared and solved scene holds at the end, bytes."""
        return int(sum(self.kept_by_stage.values()))

    @property
    def total_bytes(self) -> int:
        """Peak of the solve: the largest ``kept before + peak`` over the stages, bytes."""
        return solve_peak_bytes([self])

    def describe(self) -> str:
        big = max(self.bytes_by_stage, key=self.bytes_by_stage.get)
        mesh = (f"{self.patches:,} patches before adaptive subdivision (which can only add more)"
                if self.subdivision_pending else
                f"{self.patches:,} patches ({self.uniform_patches:,} before adaptive subdivision)")
        return (f"{mesh}, "
                f"{self.total_bytes / _GIB:.1f} GiB estimated (largest: {big} "
                f"{self.bytes_by_stage[big] / _GIB:.1f} GiB; form-factor rays {self.rays.get('form_factors', 0):.3g})")


def solve_peak_bytes(estimates: list[MemoryEstimate]) -> int:
    """Peak of solves run one after another, each one's products kept: the largest
    ``kept so far + a stage's peak`` over all stages in the pipeline's order, bytes.

    The first estimate is the fine mesh; the others (the mesh-error companions) are prepared
    after its solve, and solved after all of them are prepared; the fine mesh's results come
    last."""
    fine, rest = estimates[0], estimates[1:]
    order = [(fine, k) for k in fine.bytes_by_stage if k != "results"]
    order += [(e, k) for e in rest for k in e.bytes_by_stage if k not in ("solve", "results")]
    order += [(e, k) for e in rest for k in e.bytes_by_stage if k == "solve"]
    order += [(fine, k) for k in fine.bytes_by_stage if k == "results"]
    kept = 0
    peak = 0
    for e, k in order:
        peak = max(peak, kept + int(e.bytes_by_stage[k]))
        kept += int(e.kept_by_stage.get(k, 0))
    return int(min(peak, 2 ** 62))


def _meshed_triangles(scene: Scene) -> tuple[np.ndarray, np.ndarray, float]:
    """The scene's triangle corners, the non-degenerate ones the mesher keeps (indices) and its
    welding distance (metres)."""
    s = scene.surfaces
    corners = s.corners()
    area = triangle_areas(corners)
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0)))
    idx = np.flatnonzero(np.isfinite(area) & (area > 1e-14 * max(extent, 1e-9) ** 2))
    return corners, idx, 1e-9 * max(extent, 1e-9)


def count_cluster_elements(scene: Scene, edge_m: float, cluster_max_angle_deg: float) -> int:
    """Member triangles of the clusters :func:`luxsim.mesh.mesh_scene` makes at patch edge
    ``edge_m`` (the triangles the caster then holds instead of those clusters; 0 without
    clustering), found as the mesher finds them (and cached for it: docs/clustering.md)."""
    if cluster_max_angle_deg <= 0 or scene.surfaces.n_triangles == 0:
        return 0
    corners, idx, eps = _meshed_triangles(scene)
    return int(len(cluster_parts(scene, corners, idx, edge_m, cluster_max_angle_deg, eps)[1]))


def count_patches(scene: Scene, edge_m: float, cluster_max_angle_deg: float = 0.0) -> int:
    """Exact number of patches :func:`luxsim.mesh.mesh_scene` makes at patch edge ``edge_m``
    (front patches plus two-sided twins), without building them (the clusters of small
    triangles, docs/clustering.md, are found as the mesher finds them)."""
    return _count_mesh(scene, edge_m, cluster_max_angle_deg)[0]


def _count_mesh(scene: Scene, edge_m: float, cluster_max_angle_deg: float) -> tuple[int, int]:
    """:func:`count_patches` and :func:`count_cluster_elements` from one pass over the triangles."""
    s = scene.surfaces
    if s.n_triangles == 0:
        return 0, 0
    corners, idx, eps = _meshed_triangles(scene)
    n_cl = 0.0
    elements = 0
    if cluster_max_angle_deg > 0:
        _, m_src, m_lab, _, l_src = cluster_parts(scene, corners, idx, edge_m, cluster_max_angle_deg, eps)
        elements = int(len(m_src))
        if len(m_lab):
            first = np.searchsorted(m_lab, np.arange(int(m_lab.max()) + 1))
            n_cl = float(np.sum(1 + s.two_sided[m_src[first]])) + float(np.sum(1 + s.two_sided[l_src]))
            idx = np.setdiff1d(idx, np.union1d(m_src, l_src))
    quads, q_parent, used = find_parallelograms(corners[idx], s.material_index[idx] * 2 + s.two_sided[idx],
                                                s.prim_index[idx])
    rest = corners[idx[~used]]
    longest = np.linalg.norm(rest[:, [1, 2, 0]] - rest, axis=2).max(axis=1) if len(rest) else np.zeros(0)
    k = np.maximum(1.0, np.ceil(longest / edge_m - 1e-9))
    n_tri = k * k
    two_t = s.two_sided[idx[~used]]
    n = float(np.sum(n_tri * (1 + two_t)))
    if len(quads):
        nu = np.maximum(1.0, np.ceil(np.linalg.norm(quads[:, 1] - quads[:, 0], axis=1) / edge_m - 1e-9))
        nv = np.maximum(1.0, np.ceil(np.linalg.norm(quads[:, 3] - quads[:, 0], axis=1) / edge_m - 1e-9))
        two_q = s.two_sided[idx[q_parent]]
        n += float(np.sum(2.0 * nu * nv * (1 + two_q)))
    return int(min(n + n_cl, 2 ** 62)), elements


def direct_stage_bytes(receivers: int, luminaires: int, shadow_rays: int, culled: bool, kept_share: float = 1.0,
                       workers: int | None = None, photometric: bool = False) -> int:
    """Peak of one direct-light evaluation (:func:`luxsim.transport.direct.direct_illuminance`), bytes.

    The dense (receiver, luminaire) arrays (``DIRECT_DENSE_BYTES`` per pair with culling,
    ``DIRECT_DENSE_BYTES_UNCULLED`` without), the evaluated pairs' work arrays
    (``DIRECT_KEPT_PAIR_BYTES`` x ``kept_share`` per pair, with culling) and, per worker thread
    or process, one luminaire's call: its shadow rays in chunks (``DIRECT_BYTES_PER_SHADOW_RAY``
    each, at most ``DIRECT_CALL_FIXED_BYTES``) and ``DIRECT_CALL_BYTES_PER_RECEIVER`` per receiver.

    Parameters
    ----------
    receivers, luminaires : int
    shadow_rays : int
        Shadow rays per (receiver, luminaire) pair.
    culled : bool
        Light culling is on (and there is more than one luminaire).
    kept_share : float
        Share of the pairs culling evaluates (:func:`luxsim.transport.light_culling.kept_pair_share`).
    workers : int, optional
        Evaluations side by side; default the threads' or processes' number, the larger.
    photometric : bool
        Some luminaire is a photometric web: its opening's quadrature points, not the shadow
        rays, fill a call's chunks (measured 7.8 MiB for 55 receivers of the office example), so
        the call's workspace is taken at its cap ``DIRECT_CALL_FIXED_BYTES``.

    Returns
    -------
    int
    """
    P, J = int(receivers), max(1, int(luminaires))
    w = max(default_threads(), default_processes()) if workers is None else int(workers)
    pairs = DIRECT_DENSE_BYTES + DIRECT_KEPT_PAIR_BYTES * float(kept_share) if culled else DIRECT_DENSE_BYTES_UNCULLED
    rays = (DIRECT_CALL_FIXED_BYTES if photometric
            else min(DIRECT_CALL_FIXED_BYTES, DIRECT_BYTES_PER_SHADOW_RAY * P * int(shadow_rays)))
    return int(pairs * P * J + w * (rays + DIRECT_CALL_BYTES_PER_RECEIVER * P))


def estimate_memory(scene: Scene, q: Quality, edge_m: float, n_sensors: int, bands: int = 1,
                    n_patches: int | None = None, adaptive_share: float = ADAPTIVE_SPLIT_SHARE,
                    n_uniform: int | None = None, companion: bool = False,
                    kept_share: tuple[float, float] | None = None) -> MemoryEstimate:
    """Patches, rays and bytes of each stage of a solve (see the module docstring).

    Parameters
    ----------
    scene : Scene
    q : Quality
    edge_m : float
        Patch edge used, metres.
    n_sensors : int
    bands : int
        Spectral bands (an upper guess is fine; the solver's vectors scale with it).
    n_patches : int, optional
        The patches after adaptive subdivision, when known (exact); else estimated from the
        uniform count and ``adaptive_share``.
    adaptive_share : float
        Share of the patches each adaptive round splits into four, when ``n_patches`` is not
        given (0: the uniform mesh only).
    n_uniform : int, optional
        The uniform mesh's patch count, when known (else counted, :func:`count_patches`).
    companion : bool
        A mesh-error companion (``prepare(..., sensor_direct=False)``): no sensor direct light,
        no flux check, no results of its own.
    kept_share : (float, float), optional
        With light culling, the shares of the (patch point, luminaire) and (sensor, luminaire)
        pairs that are evaluated (:func:`luxsim.transport.light_culling.kept_pair_share`, an
        upper estimate sampled after meshing); default 1 (every pair); (0, 0) before meshing
        (the least the solve can need).

    Returns
    -------
    MemoryEstimate
    """
    cluster_deg = cluster_angle_for(q.cluster_max_angle_deg, q.form_factor_method, q.solver)
    if n_uniform is None:  # and the clusters' member triangles
        n_uniform, elements = _count_mesh(scene, edge_m, cluster_deg)
    else:
        elements = count_cluster_elements(scene, edge_m, cluster_deg)
    # finding the clusters: every triangle's smooth region, then the candidates' pieces
    clustering = (CLUSTER_PEAK_BYTES_PER_TRIANGLE * scene.surfaces.n_triangles
                  + CLUSTER_PEAK_BYTES_PER_PIECE * elements + _MIB) if cluster_deg > 0 else 0  # + fixed arrays
    n_front = n_uniform + elements  # the caster holds the clusters' members (an upper count)
    if n_patches is not None:
        N = int(n_patches)
    else:
        N = int(n_uniform * (1.0 + 3.0 * float(adaptive_share)) ** q.adaptive_levels)
    J = max(1, len(scene.luminaires))
    S = int(n_sensors)
    K = max(1, int(bands))
    pts = N * max(1, q.direct_points_per_patch)
    workers = max(default_threads(), default_processes())
    gather_rays = gather_rays_for(q.gather_rays, S, N * q.rays_per_patch, getattr(q, "gather_ray_share", 0.0))

    culled = q.light_cull > 0 and len(scene.luminaires) > 1
    share_p, share_s = (1.0, 1.0) if kept_share is None else kept_share

    photometric = any(model_name(lum) == "photometric" for lum in scene.luminaires)

    def direct_peak(receivers: int, shadow_rays: int, share: float) -> int:
        return direct_stage_bytes(receivers, J, shadow_rays, culled, share, workers, photometric)

    patch_rays = max(q.emitter_subdivision ** 2, q.shadow_samples)  # shadow rays per patch point and luminaire
    ff_rays = float(N) * q.rays_per_patch
    if q.solver == "hierarchical":  # links instead of the flat matrix (docs/hierarchical.md)
        ff_peak, links = estimate_hierarchy_memory(N)
        ff_kept = solve_peak = ff_peak
        ff_rays = float(links) * HIERARCHY_SAMPLES  # at most one link sample per shadow ray
    else:
        wide = form_factor_index_factor(ff_rays)  # scipy's int64 indices past 2^31 entries
        ff_kept = int(wide * FF_KEPT_BYTES_PER_RAY * ff_rays)
        ff_peak = estimate_form_factor_memory(N, q.rays_per_patch, clustered=elements > 0)
        solve_peak = int(wide * SOLVE_PEAK_BYTES_PER_RAY * ff_rays)
    kept = {"mesh": PATCH_BYTES * (n_uniform if q.adaptive_levels else N)  # subdivision adds the rest
            + ELEMENT_KEPT_BYTES * elements,
            "visibility": EMBREE_BYTES_PER_TRIANGLE * n_front,
            "patch_direct": (DIRECT_KEPT_PATCH_BYTES if culled else 16) * N * J + (24 * pts if culled else 0),
            "form_factors": ff_kept,
            "gather": 8 * S * gather_rays}
    peak = {"mesh": MESH_PEAK_BYTES * n_uniform + ELEMENT_PEAK_BYTES * elements
            + _MIB,  # + the mesher's fixed arrays (small scenes)
            "visibility": EMBREE_BYTES_PER_TRIANGLE * n_front * (2 if q.adaptive_levels else 1)}
    if q.adaptive_levels:
        probes = 4 * n_uniform  # in calls of at most PAIR_BLOCK pairs (the pipeline's probe)
        peak["adaptive"] = direct_peak(min(probes, max(1, PAIR_BLOCK // J)), patch_rays, share_p) + PATCH_BYTES * N
        # the subdivided mesh replaces the uniform one, with its own copy of the clusters' members
        kept["adaptive"] = PATCH_BYTES * (N - n_uniform) + ADAPTIVE_ELEMENT_KEPT_BYTES * elements
    # blocks of whole patches of at most PAIR_BLOCK pairs (luxsim.transport.patch_direct); with more
    # than one, the patch means (and the skipped bounds' concatenation) are alive beside a block
    k = max(1, q.direct_points_per_patch)
    block = min(pts, max(1, PAIR_BLOCK // (k * J)) * k)
    means = kept["patch_direct"] + 8 * N * J if block < pts else 0
    peak["patch_direct"] = direct_peak(block, patch_rays, share_p) + means + 48 * pts  # + the points, normals
    if not companion:
        kept["sensor_direct"] = DIRECT_KEPT_SENSOR_BYTES * S * J
        peak["sensor_direct"] = direct_peak(S, max(q.sensor_shadow_rays, q.shadow_samples), share_s)  # kept: its own arrays
        # one batch of emission rays per luminaire (luxsim.energy.direct_flux_by_rays): measured
        # 280-384 B per ray (140 MiB for one luminaire's 2^19 rays, 96 MiB for two luminaires' 2^18)
        peak["escape"] = ESCAPE_BYTES_PER_RAY * max(1024, ESCAPE_RAYS // J)
    peak["form_factors"] = ff_peak
    peak["gather"] = kept["gather"] + min(RAY_WORKSPACE_BYTES, GATHER_BYTES_PER_RAY * S * gather_rays)
    peak["solve"] = solve_peak + 8 * SOLVER_VECTORS * N * K + 3 * 8 * S * gather_rays * K
    # the solution, its halves' and its bounds' radiosities, and what the evaluation keeps per (patch,
    # luminaire) (measured 1.5-1.8 B at n = 4 standard and n = 16 draft)
    kept["solve"] = 8 * SOLVER_VECTORS * N * K + SOLVE_KEPT_BYTES_PER_PAIR * N * J
    if not companion:
        peak["results"] = RESULTS_BYTES + RESULTS_BYTES_PER_SENSOR * S
    rays = {"direct": float(pts) * J * q.emitter_subdivision ** 2, "form_factors": ff_rays,
            "sensor_direct": 0.0 if companion else float(S) * J * q.sensor_shadow_rays, "gather": float(S) * gather_rays}
    if clustering:  # found before meshing (the guard's count), cached for the mesher: a stage first.
        # A companion's clusters are found in the fine mesh's first check (check_memory), before
        # anything large is allocated: at its own preparation only its cached members count
        peak = {"clustering": _MIB if companion else clustering, **peak}  # (its cache lookup)
        kept = {"clustering": CLUSTER_CACHE_BYTES_PER_PIECE * elements, **kept}
    pending = n_patches is None and float(adaptive_share) == 0.0 and q.adaptive_levels > 0
    clip = {k: int(min(v, 2 ** 62)) for k, v in peak.items()}
    return MemoryEstimate(N, n_uniform, rays, clip, pending, {k: int(min(v, 2 ** 62)) for k, v in kept.items()})


def available_memory_bytes() -> int:
    """Memory available to a new allocation, bytes: ``MemAvailable`` (Linux ``/proc/meminfo``),
    else the physical memory (``os.sysconf``), else 2^62 (no guard)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def parse_memory(text: str) -> int:
    """``"8G"``, ``"512M"``, ``"2.5GiB"``, ``"1e9"`` (bytes) or ``"60%"`` (of the available memory) -> bytes.

    Raises
    ------
    InputError
        Not a size (names ``--max-memory``).
    """
    t = str(text).strip().upper().removesuffix("IB").removesuffix("B")
    units = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    try:
        if t.endswith("%"):
            value = float(t[:-1]) / 100.0 * available_memory_bytes()
        elif t and t[-1] in units:
            value = float(t[:-1]) * units[t[-1]]
        else:
            value = float(t)
    except ValueError:
        raise InputError("--max-memory", f"not a memory size: {text!r} (e.g. 8G, 512M, 60%)") from None
    if not np.isfinite(value) or value <= 0:
        raise InputError("--max-memory", f"must be > 0, got {text!r}")
    return int(value)


def check_memory(scene: Scene, q: Quality, edge_m: float, n_sensors: int, max_memory_bytes: int | None = None,
                 bands: int = 1, n_patches: int | None = None, adaptive_share: float = ADAPTIVE_SPLIT_SHARE,
                 n_uniform: int | None = None, companion_edges_m: tuple[float, ...] = (),
                 kept_share: tuple[float, float] | None = None) -> MemoryEstimate:
    """Refuse a solve whose estimate exceeds the limit, before anything large is allocated.

    Parameters
    ----------
    scene, q, edge_m, n_sensors, bands, n_patches, adaptive_share, n_uniform, kept_share
        See :func:`estimate_memory`.
    max_memory_bytes : int, optional
        Limit; default :data:`DEFAULT_SHARE` of :func:`available_memory_bytes`.
    companion_edges_m : tuple of float
        Patch edges, m, of the meshes the solve prepares and solves later while this one is held
        (the mesh-error companions at 2h and 4h): each is estimated like this mesh (its uniform
        count exact; subdivided in this mesh's proportion when ``n_patches`` is given, else with
        the same ``adaptive_share``), and the peak is that of the whole sequence
        (:func:`companion_estimates`).

    Returns
    -------
    MemoryEstimate
        This mesh's estimate.

    Raises
    ------
    MemoryLimitError
        The estimate exceeds the limit: names ``--max-memory`` and quotes the estimate, the limit
        and the knobs that reduce it.
    """
    est = estimate_memory(scene, q, edge_m, n_sensors, bands, n_patches=n_patches, adaptive_share=adaptive_share,
                          n_uniform=n_uniform, kept_share=kept_share)
    companions = companion_estimates(scene, q, est, companion_edges_m, n_sensors, bands, n_patches is not None,
                                     adaptive_share, kept_share)
    total = solve_peak_bytes([est] + companions)
    limit = int(max_memory_bytes) if max_memory_bytes is not None else int(DEFAULT_SHARE * available_memory_bytes())
    if total > limit:
        also = (f"; with the mesh-error companions at patch edges {', '.join(f'{e:g}' for e in companion_edges_m)} m "
                f"the solve's peak is {total / _GIB:.1f} GiB (--no-mesh-error leaves them out)"
                if total > est.total_bytes else "")  # named only where they raise the peak
        raise MemoryLimitError("--max-memory", (
            f"this solve would need {'at least' if est.subdivision_pending else 'about'} {est.describe()} at patch edge "
            f"{edge_m:g} m{also}, over the limit of "
            f"{limit / _GIB:.1f} GiB; use a coarser preset (--quality draft), a larger --patch-edge, fewer "
            f"--rays-per-patch / --gather-rays, or raise --max-memory (default {DEFAULT_SHARE:.0%} of the "
            f"available memory)"))
    return est


def companion_estimates(scene: Scene, q: Quality, fine: MemoryEstimate, edges_m: tuple[float, ...], n_sensors: int,
                        bands: int = 1, subdivided: bool = True, adaptive_share: float = ADAPTIVE_SPLIT_SHARE,
                        kept_share: tuple[float, float] | None = None) -> list[MemoryEstimate]:
    """Estimates of the mesh-error companions (patch edges ``edges_m``) of a solve estimated as
    ``fine``, casting the fine mesh's gather rays: uniform counts exact; with ``subdivided`` (the
    fine mesh's subdivided count is known) each is subdivided in the fine mesh's proportion, else
    with ``adaptive_share``; ``kept_share`` as for the fine mesh.  The whole sequence's peak is
    ``solve_peak_bytes([fine] + companions)``."""
    # the companions cast the fine mesh's gather rays (its quality, the rays it got, share 0)
    qc = replace(q, gather_rays=gather_rays_for(q.gather_rays, int(n_sensors), fine.patches * q.rays_per_patch,
                                                getattr(q, "gather_ray_share", 0.0)), gather_ray_share=0.0)
    out = []
    for e in edges_m:
        c = estimate_memory(scene, qc, e, n_sensors, bands, adaptive_share=adaptive_share, companion=True,
                            kept_share=kept_share)
        if subdivided:
            ratio = fine.patches / max(fine.uniform_patches, 1)
            c = estimate_memory(scene, qc, e, n_sensors, bands, n_patches=int(np.ceil(c.uniform_patches * ratio)),
                                n_uniform=c.uniform_patches, companion=True, kept_share=kept_share)
        out.append(c)
    return out
