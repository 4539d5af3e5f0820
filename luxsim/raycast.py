"""The one ray-casting back end: Embree (via embreex), built once per scene.

Both cores: every query is cut into batches of rays that run in a thread pool (embreex releases
the GIL inside Embree); each batch writes its own slice of the output, so the results are the
same whatever the number of threads or their scheduling (rays are generated before the call,
by the caller's random stream).

Embree works in float32.  A room 10 km from the origin would lose all precision in float32, so
the scene is *recentred in float64* (the bounding-box centre is subtracted) before it is handed to
Embree, and every query origin is recentred the same way.  Origins are offset off their surface by
``offset_m`` along the given normal, scaled to the scene size, so that rays do not re-hit the
triangle they start on.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from embreex import rtcore_scene as _rtcs
from embreex.mesh_construction import TriangleMesh as _TriangleMesh

if TYPE_CHECKING:  # typing only: the mesh module does not depend on ray casting, nor this on it
    from .mesh import Patches

__all__ = ["RayCaster", "resolve_hits", "origin_offset_m", "default_threads", "thread_cap"]

_CHUNK = 1 << 20  # rays per Embree call: bounds the temporary float32 copies
_MIN_BATCH = 1 << 14  # below this many rays per thread, threading costs more than it gains

_POOLS: dict[tuple[str, int], ThreadPoolExecutor] = {}
_POOL_LOCK = threading.Lock()


def default_threads() -> int:
    """Threads used for ray casting: ``LUXSIM_THREADS`` if set, else ``os.cpu_count()``."""
    env = os.environ.get("LUXSIM_THREADS", "")
    if env.strip().isdigit() and int(env) >= 1:
        return int(env)
    return max(1, os.cpu_count() or 1)


def thread_pool(n: int, purpose: str = "ray") -> ThreadPoolExecutor:
    """The shared pool of ``n`` worker threads for ``purpose``.

    ``"ray"``: ray batches, and GIL-free numpy work that casts no rays itself, such as light
    culling's per-chunk selection.  Work that waits on a pool's tasks gets a pool of its own, so
    that no pool's worker waits on that same pool (a deadlock once every worker waits):
    ``"direct"``, luminaire evaluations side by side, whose shadow rays go to the ray pool;
    ``"spmv"``, the form-factor balancing's row-block products.
    """
    with _POOL_LOCK:
        key = (purpose, n)
        if key not in _POOLS:
            _POOLS[key] = ThreadPoolExecutor(max_workers=n, thread_name_prefix=f"luxsim-{purpose}")
        return _POOLS[key]


def _batches(n_rays: int, threads: int) -> list[tuple[int, int]]:
    """Contiguous [start, end) ray ranges: ~4 per thread, each >= _MIN_BATCH and <= _CHUNK."""
    size = min(_CHUNK, max(_MIN_BATCH, -(-n_rays // (4 * threads))))
    return [(s, min(s + size, n_rays)) for s in range(0, n_rays, size)]


def forked_worker_reset() -> None:
    """In a forked worker process (:mod:`luxsim.processes`): the parent's pool threads do not
    exist here, and a lock may have been copied while held, so every query runs in the calling
    thread from now on, whatever a caster's ``threads``."""
    global _POOL_LOCK
    _THREAD_CAP[0] = 1
    _POOLS.clear()
    _POOL_LOCK = threading.Lock()


#: The most threads a query runs on (1 in a forked worker: :func:`forked_worker_reset`).
_THREAD_CAP = [1 << 30]


def thread_cap() -> int:
    """The most threads any pool of this process may use: 1 in a forked worker
    (:func:`forked_worker_reset`: the parent's pool threads do not exist there), else unbounded."""
    return _THREAD_CAP[0]


def _run_batches(fn, n_rays: int, threads: int) -> None:
    """Call ``fn(start, end)`` over the batches, in the pool when it pays (results in place)."""
    threads = min(int(threads), _THREAD_CAP[0])
    batches = _batches(n_rays, threads)
    if threads <= 1 or len(batches) <= 1:
        for a, b in batches:
            fn(a, b)
        return
    for f in [thread_pool(threads).submit(fn, a, b) for a, b in batches]:
        f.result()  # re-raises a batch's exception


def origin_offset_m(extent_m: float) -> float:
    """Distance a ray origin is pushed off its surface in a scene of this size, metres.

    Parameters
    ----------
    extent_m : float
        Length of the bounding-box diagonal of the geometry, metres (0 counts as 1 m).

    Returns
    -------
    float
        ``max(1e-6 * extent_m, 1e-7)``: well above float32 round-off at the recentred
        coordinates, well below any gap luxsim is asked to resolve.
    """
    return max(1e-6 * (float(extent_m) or 1.0), 1e-7)


class RayCaster:
    """Batched closest-hit and occlusion queries against a triangle soup.

    Parameters
    ----------
    corners_m : ndarray, shape (T, 3, 3), float64
        Triangle corners in world coordinates, metres.

    Attributes
    ----------
    centre_m : ndarray (3,)
        The float64 recentring offset subtracted before the float32 build, metres.
    extent_m : float
        Length of the bounding-box diagonal, metres.
    offset_m : float
        Default distance an origin is pushed off its surface, metres (1e-6 of the extent, but
        at least 1e-7 m): well above float32 round-off at the recentred coordinates, well below
        any gap luxsim is asked to resolve (1 mm plates in a 10 m room).
    threads : int
        Threads a query runs on (default :func:`default_threads`); results do not depend on it.
    """

    def __init__(self, corners_m: np.ndarray, threads: int | None = None) -> None:
        self.threads = default_threads() if threads is None else max(1, int(threads))
        corners = np.asarray(corners_m, dtype=np.float64).reshape(-1, 3, 3)
        self.n_triangles = len(corners)
        if self.n_triangles:
            lo = corners.reshape(-1, 3).min(axis=0)
            hi = corners.reshape(-1, 3).max(axis=0)
        else:
            lo = hi = np.zeros(3)
        self.centre_m = 0.5 * (lo + hi)
        self.extent_m = float(np.linalg.norm(hi - lo)) or 1.0
        self.offset_m = origin_offset_m(self.extent_m)
        self._scene = None
        if self.n_triangles:
            self._scene = _rtcs.EmbreeScene()
            local = (corners - self.centre_m).astype(np.float32)
            self._mesh = _TriangleMesh(self._scene, local)

    # ------------------------------------------------------------------ helpers
    def _prepare(self, origins_m, directions, normals, offset_m):
        o = np.asarray(origins_m, dtype=np.float64).reshape(-1, 3) - self.centre_m
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        if normals is not None:
            n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
            side = np.sign(np.einsum("ij,ij->i", n, d))[:, None]
            side[side == 0] = 1.0
            o = o + n * (side * (self.offset_m if offset_m is None else offset_m))
        return o, d

    # ------------------------------------------------------------------ queries
    def intersect(self, origins_m: np.ndarray, directions: np.ndarray,
                  normals: np.ndarray | None = None,
                  offset_m: float | None = None,
                  unit_directions: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Closest hit of each ray: the triangle and its distance.

        Parameters
        ----------
        origins_m : ndarray (R, 3)
            Ray origins, world metres (float64).
        directions : ndarray (R, 3)
            Ray directions (any length; unit recommended), float64 or float32 (kept: Embree
            traces in float32).
        normals : ndarray (R, 3), optional
            Surface normal at each origin: the origin is pushed ``offset_m`` off the surface
            towards the side the ray leaves on.  Without it the origins are used as given
            (a caller whose rays all leave on the front pushes them itself, once per surface).
        offset_m : float, optional
            Override of the default origin offset, metres.
        unit_directions : bool
            The directions are unit vectors already (to their dtype's round-off, e.g. from
            :func:`luxsim.sampling.cosine_hemisphere`): they are not normalised again.

        Returns
        -------
        triangle : ndarray (R,), int64
            Index of the triangle hit, -1 for a miss.
        distance_m : ndarray (R,), float64
            Distance along the (unit-normalised) direction to the hit, metres; inf on a miss.
        """
        return self._closest(origins_m, directions, normals, offset_m, unit_directions, True)

    def hit_triangles(self, origins_m: np.ndarray, directions: np.ndarray,
                      normals: np.ndarray | None = None,
                      offset_m: float | None = None,
                      unit_directions: bool = False, local_origins: bool = False) -> np.ndarray:
        """The triangle each ray hits first (-1 for a miss), without its distance.

        The same hits as :meth:`intersect` (same parameters), from Embree's closest-hit query
        asked for the triangle index only: no distances, barycentrics or normals are copied
        out (~10 % faster on form-factor rays), for callers that only need what was hit.

        Parameters
        ----------
        local_origins : bool
            The origins are given in this caster's recentred frame (world minus
            :attr:`centre_m`, e.g. drawn on :meth:`local_corners`), in float32 or float64,
            and are traced as they are (``normals`` must then be None).

        Returns
        -------
        ndarray (R,), int64
        """
        if local_origins and normals is not None:
            raise ValueError("hit_triangles: local origins are traced as given (no normals)")
        return self._closest(origins_m, directions, normals, offset_m, unit_directions, False,
                             local_origins)[0]

    def local_corners(self, corners_m: np.ndarray) -> np.ndarray:
        """Triangle corners (..., 3) in this caster's recentred frame, float32 (the frame and
        precision Embree traces in): ray origins drawn on them need no recentring per ray."""
        return (np.asarray(corners_m, dtype=np.float64) - self.centre_m).astype(np.float32)

    def _closest(self, origins_m, directions, normals, offset_m, unit_directions: bool,
                 distances: bool, local_origins: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """:meth:`intersect` (``distances``) or :meth:`hit_triangles` (distance None)."""
        if normals is not None and not local_origins:
            o, d = self._prepare(origins_m, directions, normals, offset_m)  # recentred, pushed off
        else:  # recentred by the caller (local origins, kept in their dtype) or batch by batch in the pool
            o = np.asarray(origins_m, dtype=None if local_origins else np.float64).reshape(-1, 3)
            d = np.asarray(directions).reshape(-1, 3)
            if d.dtype != np.float32:  # float32 directions stay float32 (Embree's own precision)
                d = d.astype(np.float64, copy=False)
        recentred = normals is not None or local_origins
        r = len(o)
        tri = np.full(r, -1, dtype=np.int64)
        dist = np.full(r, np.inf) if distances else None
        if self._scene is None or r == 0:
            return tri, dist

        def batch(s: int, e: int) -> None:
            ob = o[s:e] if recentred else o[s:e] - self.centre_m
            db = d[s:e]
            if unit_directions:
                du = db
            else:
                norm = np.linalg.norm(db, axis=1)
                du = db / np.where(norm > 0, norm, 1.0)[:, None]
            if not distances:  # the triangle index only (-1 for a miss: one geometry)
                tri[s:e] = self._scene.run(ob.astype(np.float32, copy=False), du.astype(np.float32, copy=False))
                return
            res = self._scene.run(ob.astype(np.float32), du.astype(np.float32, copy=False), output=1)
            hit = res["geomID"] >= 0
            tri[s:e][hit] = res["primID"][hit]
            dist[s:e][hit] = res["tfar"][hit]

        _run_batches(batch, r, self.threads)
        return tri, dist

    def occluded(self, origins_m: np.ndarray, targets_m: np.ndarray,
                 normals: np.ndarray | None = None,
                 offset_m: float | None = None,
                 target_clearance_m: float | None = None,
                 target_normals: np.ndarray | None = None) -> np.ndarray:
        """Whether the segment from each origin to its target is blocked.

        Parameters
        ----------
        origins_m, targets_m : ndarray (R, 3)
            Segment end points, world metres.
        normals : ndarray (R, 3), optional
            Surface normal at each origin (see :meth:`intersect`).
        offset_m : float, optional
            Origin offset override, metres.
        target_clearance_m : float, optional
            The segment stops this far short of the target (default: the origin offset), so a
            target lying on a surface (an emitter mesh) does not occlude itself.
        target_normals : ndarray (R, 3), optional
            Normal of the surface each target lies on: the target is pushed off that surface,
            towards the origin's side, by the origin offset.  Needed for grazing segments, whose
            last stretch would otherwise run within float32 round-off of the target's surface.

        Returns
        -------
        ndarray (R,), bool
        """
        o, _ = self._prepare(origins_m, np.asarray(targets_m, dtype=np.float64) - origins_m,
                             normals, offset_m)
        t = np.asarray(targets_m, dtype=np.float64).reshape(-1, 3) - self.centre_m
        if target_normals is not None:
            m = np.asarray(target_normals, dtype=np.float64).reshape(-1, 3)
            side = np.sign(np.einsum("ij,ij->i", o - t, m))[:, None]
            t = t + m * side * (self.offset_m if offset_m is None else offset_m)
        d = t - o
        length = np.linalg.norm(d, axis=1)
        r = len(o)
        blocked = np.zeros(r, dtype=bool)
        if self._scene is None or r == 0:
            return blocked
        clearance = self.offset_m if target_clearance_m is None else target_clearance_m
        tmax = length - clearance
        ok = tmax > 0
        du = d / np.where(length > 0, length, 1.0)[:, None]
        idx = np.flatnonzero(ok)

        def batch(s: int, e: int) -> None:
            sel = idx[s:e]
            res = self._scene.run(o[sel].astype(np.float32), du[sel].astype(np.float32),
                                  dists=tmax[sel].astype(np.float32), query="OCCLUDED")
            blocked[sel] = np.asarray(res) >= 0

        _run_batches(batch, len(idx), self.threads)
        return blocked


def resolve_hits(patches: "Patches", triangle: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Map Embree triangle hits to the patch whose side was hit (-1: missed or absorbed back side).

    The caster is built from the front patches (``patches.ray_triangles()``: their elements
    when some patch is a cluster, docs/clustering.md); a ray
    that arrives against a front patch's normal hit its front, otherwise its back, which is the
    patch's reversed twin (``patches.back_twin``, -1 for a one-sided surface: absorbed).

    Parameters
    ----------
    patches : Patches
        Anything with ``normals`` (N, 3) and ``back_twin`` (N,) arrays.
    triangle : ndarray (R,)
        Front-patch (or front-element) index hit by each ray (from :meth:`RayCaster.intersect`),
        -1 for a miss.
    directions : ndarray (R, 3)
        Ray directions.
    """
    tri = np.asarray(triangle)
    out = np.full(len(tri), -1, dtype=np.int64)
    hit = tri >= 0
    every = bool(hit.all())
    t = tri if every else tri[hit]
    d = np.asarray(directions)
    d = d if every else d[hit]
    element_patch = getattr(patches, "element_patch", None)
    normals = patches.element_normals if element_patch is not None else patches.normals
    if d.dtype == np.float32:  # the side in the directions' own precision (half the gathered bytes)
        normals = normals.astype(np.float32)
    front_side = np.einsum("ij,ij->i", d, normals[t]) < 0.0
    if element_patch is not None:  # clustered patches: the caster holds their elements
        t = element_patch[t]
    out_hit = np.where(front_side, t, patches.back_twin[t])
    if every:
        return out_hit.astype(np.int64, copy=False)
    out[hit] = out_hit
    return out
