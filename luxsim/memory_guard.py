"""The memory guard: estimate every stage's patches, rays and bytes from the scene, before allocating.

:func:`estimate_memory` counts the uniform patches *exactly* without building them (the mesher's
own rules: parallelogram pairs are gridded into ``2 ceil(|u|/h) ceil(|w|/h)`` cells, other
triangles split into ``ceil(longest edge / h)^2``, two-sided ones get a twin), so a scene meshed
at 1 mm is judged in milliseconds.  Adaptive subdivision cannot be counted before direct light
is known, so the pipeline checks twice (:func:`check_memory`): before meshing with the uniform
patches only (``adaptive_share=0``: the least the solve can need, so a refusal there is certain)
and, when adaptive subdivision ran, again with its exact patch count before the direct-light and
form-factor stages allocate anything.  Meshing, the Embree build and the subdivision's probes
(4 points per patch, every luminaire: at most the direct stage's own arrays) are inside the first
estimate.  Without a patch count, :func:`estimate_memory` takes :data:`ADAPTIVE_SPLIT_SHARE` per
round (an upper guess).  From the patches, the quality knobs and the number of luminaires and
sensors it estimates the bytes of each stage:

==============  ==================================================================================
stage           bytes
==============  ==================================================================================
mesh            ``PATCH_BYTES`` per patch (corners, normals, centroids, areas, indices)
visibility      ``EMBREE_BYTES_PER_TRIANGLE`` per front patch (BVH + float32 copy)
direct          dense (receiving points x luminaires) illuminance, standard error and near-field
                flag (17 B per pair) plus the (patches x luminaires) mean kept for the solve;
                sensors alike; with light culling 10 B more per pair (the skipped pairs' bounds,
                the kept mask and the budget class), 4 B more at patch points with the roulette
                (its weights), and the patches' mean bounds
form factors    :func:`luxsim.transport.formfactors.estimate_form_factor_memory` (COO, CSR,
                reciprocity correction, ray workspace) plus the two half-ray matrices kept;
                with ``--solver hierarchical`` the links instead
                (:func:`luxsim.hierarchy.estimate_hierarchy_memory`: measured links per patch
                at the oracle's tolerance, the refinement's peak per link)
gather          8 B per gather ray (the patch each ray hit)
solve           ``SOLVER_VECTORS`` vectors of N x bands float64 (Krylov workspace)
==============  ==================================================================================

The estimate is the sum (every stage's product stays alive until the results), compared with
``max_memory_bytes`` (default: :data:`DEFAULT_SHARE` of the available memory, ``MemAvailable``
in ``/proc/meminfo``, else of the physical memory); a scene over it is refused with
:class:`luxsim.errors.InputError` quoting the estimate, its largest stage and the knobs to turn.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError, MemoryLimitError
from .gather import gather_rays_for
from .cluster import cluster_angle_for
from .mesh import cluster_parts, find_parallelograms  # the mesher's own selection: the count stays exact
from .quality import Quality
from .sampling import triangle_areas
from .scene import Scene
from .hierarchy import DEFAULT_SAMPLES as HIERARCHY_SAMPLES, estimate_hierarchy_memory
from .transport.formfactors import estimate_form_factor_memory

__all__ = ["MemoryEstimate", "estimate_memory", "check_memory", "available_memory_bytes", "count_patches",
           "DEFAULT_SHARE", "parse_memory"]

#: Share of the available memory a solve may plan to use when no limit is given.
DEFAULT_SHARE = 0.75
#: Share of patches an adaptive round splits into four when no patch count is given (an upper
#: guess; measured on the open-plan office at ``standard``: 4.6 % at n = 4, docs/scale.md).
ADAPTIVE_SPLIT_SHARE = 0.3
PATCH_BYTES = 400
EMBREE_BYTES_PER_TRIANGLE = 160
SOLVER_VECTORS = 12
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
        Stage -> bytes.
    subdivision_pending : bool
        The estimate is of the uniform mesh, and adaptive subdivision is still to come (it can
        only add patches).
    """

    patches: int
    uniform_patches: int
    rays: dict = field(default_factory=dict)
    bytes_by_stage: dict = field(default_factory=dict)
    subdivision_pending: bool = False

    @property
    def total_bytes(self) -> int:
        return int(sum(self.bytes_by_stage.values()))

    def describe(self) -> str:
        big = max(self.bytes_by_stage, key=self.bytes_by_stage.get)
        mesh = (f"{self.patches:,} patches before adaptive subdivision (which can only add more)"
                if self.subdivision_pending else
                f"{self.patches:,} patches ({self.uniform_patches:,} before adaptive subdivision)")
        return (f"{mesh}, "
                f"{self.total_bytes / _GIB:.1f} GiB estimated (largest: {big} "
                f"{self.bytes_by_stage[big] / _GIB:.1f} GiB; form-factor rays {self.rays.get('form_factors', 0):.3g})")


def count_patches(scene: Scene, edge_m: float, cluster_max_angle_deg: float = 0.0) -> int:
    """Exact number of patches :func:`luxsim.mesh.mesh_scene` makes at patch edge ``edge_m``
    (front patches plus two-sided twins), without building them (the clusters of small
    triangles, docs/clustering.md, are found as the mesher finds them)."""
    s = scene.surfaces
    if s.n_triangles == 0:
        return 0
    corners = s.corners()
    area = triangle_areas(corners)
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0)))
    idx = np.flatnonzero(np.isfinite(area) & (area > 1e-14 * max(extent, 1e-9) ** 2))
    n_cl = 0.0
    if cluster_max_angle_deg > 0:
        _, m_src, m_lab, _, l_src = cluster_parts(scene, corners, idx, edge_m, cluster_max_angle_deg,
                                              1e-9 * max(extent, 1e-9))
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
    return int(min(n + n_cl, 2 ** 62))


def estimate_memory(scene: Scene, q: Quality, edge_m: float, n_sensors: int, bands: int = 1,
                    n_patches: int | None = None, adaptive_share: float = ADAPTIVE_SPLIT_SHARE,
                    n_uniform: int | None = None) -> MemoryEstimate:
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

    Returns
    -------
    MemoryEstimate
    """
    if n_uniform is None:
        n_uniform = count_patches(scene, edge_m, cluster_angle_for(q.cluster_max_angle_deg, q.form_factor_method,
                                                                   q.solver))
    n_front = n_uniform
    if n_patches is not None:
        N = int(n_patches)
    else:
        N = int(n_uniform * (1.0 + 3.0 * float(adaptive_share)) ** q.adaptive_levels)
    J = max(1, len(scene.luminaires))
    S = int(n_sensors)
    pts = N * max(1, q.direct_points_per_patch)
    half = max(1, q.rays_per_patch // 2)
    # light culling: the skipped bounds, the kept mask and the budget class per pair, and with the
    # patches' roulette its weights (float32)
    cull = 10 if getattr(q, "light_cull", 0.0) > 0 else 0
    roulette = 4 if cull and getattr(q, "light_roulette", 0.0) > 0 else 0
    nnz_half = min(N * half, N * N)
    gather_rays = gather_rays_for(q.gather_rays, S, N * q.rays_per_patch, getattr(q, "gather_ray_share", 0.0))
    if q.solver == "hierarchical":  # links instead of the flat matrix (docs/hierarchical.md)
        ff_bytes, links = estimate_hierarchy_memory(N)
        ff_rays = float(links) * HIERARCHY_SAMPLES  # at most one link sample per shadow ray
    else:
        ff_bytes = estimate_form_factor_memory(N, q.rays_per_patch) + 2 * (16 * nnz_half + 8 * (N + 1))
        ff_rays = float(N) * q.rays_per_patch
    b = {
        "mesh": PATCH_BYTES * N,
        "visibility": EMBREE_BYTES_PER_TRIANGLE * n_front * (2 if q.adaptive_levels else 1),
        "direct": (17 + cull + roulette) * pts * J + (8 + (8 if cull else 0)) * N * J + (17 + cull) * S * J,
        "form_factors": ff_bytes,
        "gather": 8 * S * gather_rays,
        "solve": 8 * SOLVER_VECTORS * N * max(1, bands),
    }
    rays = {"direct": float(pts) * J * q.emitter_subdivision ** 2, "form_factors": ff_rays,
            "sensor_direct": float(S) * J * q.sensor_shadow_rays, "gather": float(S) * gather_rays}
    pending = n_patches is None and float(adaptive_share) == 0.0 and q.adaptive_levels > 0
    return MemoryEstimate(N, n_uniform, rays, {k: int(min(v, 2 ** 62)) for k, v in b.items()}, pending)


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
                 n_uniform: int | None = None) -> MemoryEstimate:
    """Refuse a solve whose estimate exceeds the limit, before anything large is allocated.

    Parameters
    ----------
    scene, q, edge_m, n_sensors, bands, n_patches, adaptive_share, n_uniform
        See :func:`estimate_memory`.
    max_memory_bytes : int, optional
        Limit; default :data:`DEFAULT_SHARE` of :func:`available_memory_bytes`.

    Returns
    -------
    MemoryEstimate

    Raises
    ------
    InputError
        The estimate exceeds the limit: names ``--max-memory`` and quotes the estimate, the limit
        and the knobs that reduce it.
    """
    est = estimate_memory(scene, q, edge_m, n_sensors, bands, n_patches=n_patches, adaptive_share=adaptive_share,
                          n_uniform=n_uniform)
    limit = int(max_memory_bytes) if max_memory_bytes is not None else int(DEFAULT_SHARE * available_memory_bytes())
    if est.total_bytes > limit:
        raise MemoryLimitError("--max-memory", (
            f"this solve would need {'at least' if est.subdivision_pending else 'about'} {est.describe()} at patch edge {edge_m:g} m, over the limit of "
            f"{limit / _GIB:.1f} GiB; use a coarser preset (--quality draft), a larger --patch-edge, fewer "
            f"--rays-per-patch / --gather-rays, or raise --max-memory (default {DEFAULT_SHARE:.0%} of the "
            f"available memory)"))
    return est
