"""Patch-to-patch form factors by name, and the correction that makes a sampled matrix physical.

One entry point, :func:`compute_form_factors`, with the method chosen by name
(``FORM_FACTOR_METHODS``):

``"monte-carlo"``
    Stratified points on every patch, each paired with a stratified cosine-weighted direction;
    the fraction of patch i's rays that land on the front of patch j estimates F_ij.  The
    direction strata are randomly permuted against the point strata per patch: pairing point
    stratum k with direction stratum k (the same grid order for both) samples only the
    "diagonal" of the 4-D (point, direction) domain and is biased (F = 0.268 instead of 0.200
    for two unit squares meeting at a right angle, one patch each).
``"hemicube"``
    Classic delta form factors of a hemicube of resolution R at each centroid, one Embree ray
    per pixel (:mod:`luxsim.transport.hemicube`).
``"analytic"``
    The exact differential-area-to-triangle factor averaged over quadrature points of i, one
    shadow ray per point (:mod:`luxsim.transport.ff_analytic`); O(N^2), for small scenes.

With ``near_field=True`` the ray-cast estimates of pairs of *touching* patches (sharing a
vertex or an edge; for the hemicube also the next ring) are replaced by the analytic estimate
before the correction (``apply_near_field``): there the ray-cast estimates are noisy (MC) or
biased (the hemicube is a centroid estimate), while the point-to-triangle factor is exact on
the j side and the quadrature on i is graded towards the shared edge, where F(dA_x -> j) has a
log-singular derivative (see ``ff_analytic``).  Each row keeps its sampled sum (the far
entries absorb the difference: a ratio estimator).

Every estimate is then made to satisfy reciprocity (A_i F_ij = A_j F_ji) and the row sums it
should have (1 for a closed scene) by a symmetric diagonal scaling (:mod:`.ff_correction`),
after combining A_i F_ij and A_j F_ji by inverse variance (the smaller patch's estimate wins).
The memory the matrix needs is estimated, and checked against the machine, before anything is
allocated (``estimate_form_factor_memory``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..cluster import rotate_directions
from ..mesh import Patches, patch_points
from ..seeds import require_rng
from ..raycast import RayCaster, resolve_hits
from ..sampling import cosine_hemisphere, points_on_triangles
from .ff_analytic import analytic_raw, near_field_form_factors
from .ff_correction import CLOSURE_TOLERANCE_MIN, FormFactorCorrection, correct_form_factors, enforce_reciprocity
from .hemicube import hemicube_pixel_count, hemicube_raw

__all__ = ["FormFactors", "FORM_FACTOR_METHODS", "compute_form_factors", "split_form_factors",
           "monte_carlo_raw", "estimate_form_factor_memory", "form_factor_index_factor",
           "FF_KEPT_BYTES_PER_RAY", "FF_PEAK_BYTES_PER_RAY", "enforce_reciprocity",
           "apply_near_field"]

_RAY_CHUNK = 1 << 20
#: Share of physical memory a form-factor matrix may take.
MEMORY_FRACTION = 0.8
_GIB = float(1 << 30)


@dataclass
class FormFactors:
    """A form-factor matrix and what is known about its sampling.

    Attributes
    ----------
    matrix : scipy.sparse.csr_matrix (N, N)
        Corrected form factors F_ij (reciprocal; row sums = 1 when closed, else the raw ones).
    raw_row_sums : ndarray (N,)
        Row sums of the estimate before correction (after the near-field replacement): the
        fraction of each patch's rays (MC), pixel weight (hemicube) or quadrature (analytic)
        that reached a reflecting front side.
    rays_per_patch : int
        Samples per patch: rays (MC), hemicube pixels 3 R^2 (hemicube), quadrature points
        (analytic).
    n_rays : int
        Rays cast in total.
    escape_fraction : float
        Area-weighted 1 - raw row sum: the share that left the scene or hit the back of
        one-sided geometry.
    method : str
        Name of the method (a key of ``FORM_FACTOR_METHODS``).
    memory_bytes : int
        The estimate checked before allocation, bytes.
    near_field_pairs : int
        Touching (i, j) pairs whose sampled entry was replaced analytically.
    closed : bool
        Whether the rows were scaled to 1 (closed enclosure).
    correction : FormFactorCorrection or None
        What the reciprocity and closure correction changed.
    """

    matrix: sp.csr_matrix
    raw_row_sums: np.ndarray
    rays_per_patch: int
    n_rays: int
    escape_fraction: float
    method: str = "monte-carlo"
    memory_bytes: int = 0
    near_field_pairs: int = 0
    closed: bool = False
    correction: FormFactorCorrection | None = None

    @property
    def nnz(self) -> int:
        return int(self.matrix.nnz)


def monte_carlo_raw(patches: Patches, caster: RayCaster, rays_per_patch: int,
                    rng: np.random.Generator) -> tuple[sp.csr_matrix, int]:
    """Uncorrected Monte Carlo form factors: hit fractions of stratified cosine-weighted rays.

    Parameters
    ----------
    patches : Patches
    caster : RayCaster
        Built from ``patches.ray_triangles()``.
    rays_per_patch : int
        Rays per patch: stratified points on the patch, stratified cosine-weighted directions,
        the direction strata randomly permuted against the point strata.
    rng : numpy.random.Generator

    Returns
    -------
    raw : scipy.sparse.csr_matrix (N, N)
    n_rays : int
    """
    N = patches.n
    n = int(rays_per_patch)
    if n < 1:
        raise InputError("rays per patch", f"must be >= 1, got {rays_per_patch}")
    per_chunk = max(1, _RAY_CHUNK // n)
    blocks = []
    for s in range(0, N, per_chunk):  # a few chunks of (patches x rays)
        e = min(s + per_chunk, N)
        m = e - s
        # every ray leaves on the front of the surface it starts on: pushed off it once, here
        if patches.clustered:
            origins, nrm = patch_points(patches, s, e, n, rng)  # on the real surface, its normal there
            origins, nrm = origins.reshape(-1, 3), nrm.reshape(-1, 3)
            origins += caster.offset_m * nrm
        else:  # the patch's triangle pushed off along its normal, in the caster's float32 frame
            # (where Embree traces: the points' round-off there, a few float32 ulps of coordinates
            # at most half the extent, <= 2e-7 of the extent, stays below the push-off, 1e-6 of it)
            lifted = caster.local_corners(patches.corners_m[s:e] + caster.offset_m * patches.normals[s:e, None, :])
            origins = points_on_triangles(lifted, n, rng, dtype=np.float32).reshape(-1, 3)
        # float32 directions (Embree's precision), their strata in a random order per patch:
        # decorrelated from the point strata
        dirs = cosine_hemisphere(patches.normals[s:e], n, rng, shuffle=True, dtype=np.float32).reshape(-1, 3)
        if patches.clustered:  # a cluster's members: cosine about each member's own normal
            dirs = rotate_directions(dirs, np.repeat(patches.normals[s:e], n, axis=0), nrm)
        tri = caster.hit_triangles(origins, dirs, unit_directions=True,  # patch normals are unit
                                   local_origins=not patches.clustered)
        j = resolve_hits(patches, tri, dirs)
        i = np.repeat(np.arange(m), n)
        ok = (j >= 0) & (j != i + s)
        if patches.clustered:  # a concave cluster sees itself (F_ii > 0); a triangle never does
            ok |= (j == i + s) & patches.is_cluster[j.clip(0)]
        # the rays are in row order already: the row pointers are their counts (no COO sort)
        indptr = np.zeros(m + 1, dtype=np.int64)
        np.cumsum(np.bincount(i[ok], minlength=m), out=indptr[1:])
        jj = j[ok]
        blk = sp.csr_matrix((np.full(len(jj), 1.0 / n), jj, indptr), shape=(m, N))
        blk.sum_duplicates()  # sorts each row's columns, merging the repeated hits
        blocks.append(blk)
    raw = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((N, N))
    return raw, N * n


# --------------------------------------------------------------------------- methods by name
RawMethod = Callable[..., tuple[sp.csr_matrix, int]]


def _method_monte_carlo(patches, caster, rng, *, rays_per_patch, **_):
    return monte_carlo_raw(patches, caster, rays_per_patch, rng)


def _method_hemicube(patches, caster, rng, *, hemicube_resolution, hemicube_origins="centroid", **_):
    return hemicube_raw(patches, caster, hemicube_resolution, rng, origins=hemicube_origins)


def _method_analytic(patches, caster, rng, *, analytic_points, analytic_visibility, **_):
    return analytic_raw(patches, caster, analytic_points, visibility=analytic_visibility, rng=rng)


#: Form-factor estimators by name.  Each is called as ``fn(patches, caster, rng, **settings)``
#: and returns the *uncorrected* matrix and the number of rays cast.
FORM_FACTOR_METHODS: dict[str, RawMethod] = {
    "monte-carlo": _method_monte_carlo,
    "hemicube": _method_hemicube,
    "analytic": _method_analytic,
}


def _samples_per_patch(method: str, n_patches: int, rays_per_patch: int, hemicube_resolution: int) -> int:
    if method == "monte-carlo":
        return int(rays_per_patch)
    if method == "hemicube":
        return hemicube_pixel_count(hemicube_resolution)
    return int(n_patches)  # analytic: every pair


# --------------------------------------------------------------------------- memory
#: Bytes per form-factor sample (N x samples per patch) kept after the stage: the mean and the
#: two half-sample matrices (each half's symmetric matrix has at most N s entries of 8 B value +
#: 4 B index, the mean at most their sum: 48 B; measured 39-42 B on the open-plan office,
#: ``benchmarks/memory_model.py``).
FF_KEPT_BYTES_PER_RAY = 48
#: The stage's peak per sample while the halves are balanced side by side (measured 55.5-68 B at
#: N s >= 4.6 M -- it depends on how the two halves' peaks overlap in time -- traced by
#: ``benchmarks/memory_model.py``), rounded up.
FF_PEAK_BYTES_PER_RAY = 72
#: Ray workspace per ray of the first 2^20 (a chunk's origins, directions, hits and their float32
#: copies; measured: the peak grows by 110-160 B per ray up to ~1 M rays, by 42-56 B beyond), and
#: a fixed part (the near field's arrays on small scenes), bytes.
FF_WORKSPACE_BYTES_PER_RAY = 128
FF_FIXED_BYTES = 16 << 20
#: With clusters (docs/clustering.md) every ray starts on a member triangle drawn by area, with
#: that member's normal, and its direction is rotated to it (:func:`luxsim.mesh.patch_points`,
#: :func:`luxsim.cluster.rotate_directions`): a chunk's workspace grows by 149-152 B per ray
#: (measured, rounded desks at 0.25 and 0.5 m, one half of the rays at a time), for the rays of
#: both halves' chunks at once.
FF_CLUSTER_WORKSPACE_BYTES_PER_RAY = 192


def form_factor_index_factor(n_entries: float) -> float:
    """How much larger a matrix of ``n_entries`` is than the 12 B per entry above: 1, or 1.5
    past 2^31 entries, where scipy's sparse indices become int64 (8 B value + 8 B index)."""
    return 1.5 if n_entries >= 2 ** 31 else 1.0


def estimate_form_factor_memory(n_patches: int, samples_per_patch: int, clustered: bool = False) -> int:
    """Peak memory of estimating and correcting an N x N sparse form-factor matrix, bytes.

    ``FF_PEAK_BYTES_PER_RAY`` per sample, the samples capped at N^2 (each sample hits at most
    one patch, so nnz <= min(N s, N^2)), plus the ray workspace (``FF_WORKSPACE_BYTES_PER_RAY``
    per ray of the first 2^20) and ``FF_FIXED_BYTES``.

    Parameters
    ----------
    n_patches : int
        N, patches (front and back twins).
    samples_per_patch : int
        Rays (Monte Carlo), hemicube pixels 3 R^2, or N for the all-pairs analytic method.
    clustered : bool
        Some patches are clusters: ``FF_CLUSTER_WORKSPACE_BYTES_PER_RAY`` more per ray of the
        two halves' chunks (at most 2 x 2^20 rays).

    Returns
    -------
    int
        Bytes.
    """
    N = int(n_patches)
    s = int(samples_per_patch)
    samples = min(N * s, N * N)
    workspace = FF_WORKSPACE_BYTES_PER_RAY * min(N * s, _RAY_CHUNK) + FF_FIXED_BYTES
    if clustered:
        workspace += FF_CLUSTER_WORKSPACE_BYTES_PER_RAY * min(N * s, 2 * _RAY_CHUNK)
    return int(form_factor_index_factor(samples) * FF_PEAK_BYTES_PER_RAY * samples + workspace + 64 * N)


def _physical_memory_bytes() -> int:
    """Physical memory of the machine, bytes (page size x physical pages)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # not POSIX: no guard
        return 1 << 62


# --------------------------------------------------------------------------- near field
def apply_near_field(raw: sp.spmatrix, patches: Patches, rings: int = 1,
                     caster: RayCaster | None = None, rng: np.random.Generator | None = None,
                     keep_row_sums: bool = True,
                     values: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                     ) -> tuple[sp.csr_matrix, int]:
    """Replace the sampled entries of neighbouring pairs by the analytic estimate.

    Parameters
    ----------
    raw : sparse (N, N)
        Sampled (uncorrected) form factors.
    patches : Patches
    rings : int
        1: pairs that touch (share a vertex or an edge), no visibility.  2: also pairs that
        touch a common neighbour, with one shadow ray per quadrature point (``caster``).
    caster : RayCaster, optional
        Visibility of the non-touching neighbours (rings >= 2).
    rng : numpy.random.Generator, optional
    keep_row_sums : bool
        Keep each row's sampled sum S_i (the share of i's samples that hit anything: exactly 1
        in a closed scene, and better resolved than any one entry) by scaling the row's
        remaining sampled entries by (S_i - near_i) / (S_i - sampled near_i), clamped at 0:
        the ratio estimator of the far entries given the near ones (one row's hit counts are
        multinomial, so the far part is anti-correlated with the near part's noise).  Without
        it the replaced entries' sampling noise leaves the rows of a closed scene a few per
        cent off 1 before the closure scaling.
    values : (rows, cols, F), optional
        Precomputed :func:`~luxsim.transport.ff_analytic.near_field_form_factors` output
        (``rings``, ``caster`` and ``rng`` are then unused).

    Returns
    -------
    matrix : scipy.sparse.csr_matrix (N, N)
    n_pairs : int
        Ordered pairs replaced.
    """
    N = patches.n
    r, c, f = values if values is not None else near_field_form_factors(patches, rings, caster=caster, rng=rng)
    pattern = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(N, N))
    # only the pairs that face each other carry a value (~1 % of the touching pairs on a
    # gridded floor): the others are zeros in the pattern, left out of the sum below
    nz = f != 0
    values = sp.csr_matrix((f[nz], (r[nz], c[nz])), shape=(N, N))
    raw = sp.csr_matrix(raw)
    sampled_near = raw.multiply(pattern).tocsr()
    far = (raw - sampled_near).tocsr()
    far.eliminate_zeros()
    if keep_row_sums:
        S = np.asarray(raw.sum(axis=1)).ravel()
        near_new = np.asarray(values.sum(axis=1)).ravel()
        far_sum = np.asarray(far.sum(axis=1)).ravel()
        scale = np.divide(np.maximum(S - near_new, 0.0), far_sum, out=np.ones(N), where=far_sum > 0)
        far.data *= np.repeat(scale, np.diff(far.indptr))  # diag(scale) far, in place
    out = (far + values).tocsr()
    out.eliminate_zeros()
    return out, int(len(r))


# --------------------------------------------------------------------------- the interface
def compute_form_factors(patches: Patches, caster: RayCaster, method: str = "monte-carlo", *,
                         rays_per_patch: int = 256, hemicube_resolution: int = 64,
                         rng: np.random.Generator | None = None, closed: bool | None = None,
                         near_field: bool = True, near_field_rings: int | None = None,
                         hemicube_origins: str = "centroid", analytic_points: int = 16,
                         analytic_visibility: bool = True,
                         near_field_values: (tuple[np.ndarray, np.ndarray, np.ndarray]
                                             | Callable[[], tuple[np.ndarray, np.ndarray, np.ndarray]] | None) = None,
                         closure_tolerance: float = CLOSURE_TOLERANCE_MIN) -> FormFactors:
    """Form factors by the named method, near field replaced, reciprocity and closure enforced.

    Parameters
    ----------
    patches : Patches
    caster : RayCaster
        Built from ``patches.ray_triangles()``.
    method : str
        A key of ``FORM_FACTOR_METHODS``: ``"monte-carlo"``, ``"hemicube"`` or ``"analytic"``.
    rays_per_patch : int
        Monte Carlo rays per patch.
    hemicube_resolution : int
        Hemicube resolution R (even): 3 R^2 rays per patch.
    rng : numpy.random.Generator, optional
        Every random number (required; see :mod:`luxsim.seeds`).
    closed : bool or None
        True: a closed enclosure, rows are scaled to sum to 1.  None: closed if the
        area-weighted escape fraction of the sampled estimate is below 1e-4 (reliable for the
        ray-cast methods, whose rays either hit or escape; pass it explicitly for
        ``"analytic"``, whose quadrature and shadow-ray noise leave rows ~1e-3 off 1).
    near_field : bool
        Replace the ray-cast entries of neighbouring pairs by the analytic estimate (ray-cast
        methods; the analytic method always treats touching pairs so).
    near_field_rings : int, optional
        How far the near field reaches in the vertex graph: 1 = touching pairs only, 2 = also
        the pairs that touch a common neighbour (with shadow rays).  Default: 1 for Monte
        Carlo (unbiased: only its noise is removed there; 2 also removes it from the second
        ring, rms 23 % -> 1.5 % per pair at 1024 rays), 2 for the hemicube (a centroid
        estimate, biased at distances comparable to the patch size: with 1 ring the unit
        cube's opposite-face factor is -1.2 % at 108 patches, with 2 rings +0.01 %).
    hemicube_origins : {"centroid", "stratified"}
        Where the hemicube's pixel rays start: the centroid (classic; O(h^2) bias for patches
        of size h) or a stratified random point of the patch per pixel (unbiased, a little
        noise).  See :func:`luxsim.transport.hemicube.hemicube_raw`.
    analytic_points : int
        Quadrature points per pair of the analytic method (rounded to a square).
    analytic_visibility : bool
        Shadow rays in the analytic method (False: assume no occlusion).
    near_field_values : (rows, cols, F), optional
        Precomputed ``ff_analytic.near_field_form_factors(patches, rings, caster=caster)``, to
        share one near field between several estimates of the same patches (e.g. two
        half-ray Monte Carlo estimates); or a callable returning them, called only when they
        are needed (after the rays: e.g. the ``result`` of a future computing them meanwhile).
    closure_tolerance : float
        Relative row-sum tolerance of the reciprocity and closure balancing, dimensionless
        (:func:`luxsim.transport.ff_correction.closure_tolerance` of the solver's tolerance).

    Returns
    -------
    FormFactors

    Raises
    ------
    InputError
        Unknown method; the matrix would need more than 80 % of physical memory; the analytic
        method on too many patches.
    """
    if method not in FORM_FACTOR_METHODS:
        raise InputError("form factor method",
                         f"unknown method {method!r}; choose one of {', '.join(FORM_FACTOR_METHODS)}")
    N = patches.n
    samples = _samples_per_patch(method, N, rays_per_patch, hemicube_resolution)
    need = estimate_form_factor_memory(N, samples, clustered=bool(patches.clustered))
    have = _physical_memory_bytes()
    if need > MEMORY_FRACTION * have:
        raise InputError("form factors",
                         f"{method} form factors of {N} patches x {samples} samples needs "
                         f"{need / _GIB:.1f} GiB, machine has {have / _GIB:.1f} GiB (limit "
                         f"{MEMORY_FRACTION:.0%}); use larger patches or fewer rays per patch")
    rng = require_rng(rng, f"{method} form factors") if method != "analytic" or analytic_visibility else rng
    raw, n_rays = FORM_FACTOR_METHODS[method](
        patches, caster, rng, rays_per_patch=rays_per_patch, hemicube_resolution=hemicube_resolution,
        hemicube_origins=hemicube_origins, analytic_points=analytic_points,
        analytic_visibility=analytic_visibility)
    A = patches.areas_m2
    raw_rows = np.asarray(raw.sum(axis=1)).ravel()
    # escape from the sampled rows: the near-field values are not hit counts
    escape = float(np.sum(A * (1.0 - raw_rows)) / max(A.sum(), 1e-300))
    n_nf = 0
    if near_field and method != "analytic":
        rings = near_field_rings if near_field_rings is not None else (2 if method == "hemicube" else 1)
        nfv = near_field_values() if callable(near_field_values) else near_field_values
        raw, n_nf = apply_near_field(raw, patches, rings, caster=caster, rng=rng, values=nfv)
        raw_rows = np.asarray(raw.sum(axis=1)).ravel()
    if closed is None:
        closed = escape < 1e-4
    # a row of F is a fraction of the patch's flux: never above 1.  Sampled rows are hit
    # fractions (<= 1); only the analytic near-field quadrature, on finely tessellated curved
    # surfaces, can push a row past 1 by its rounding -- the target clips it (and says so)
    target = np.ones(N) if closed else np.minimum(raw_rows, 1.0)
    F, correction = correct_form_factors(raw, A, target, rtol=closure_tolerance)
    per_patch = analytic_points if method == "analytic" else samples
    return FormFactors(F, raw_rows, int(per_patch), int(n_rays), escape, method=method,
                       memory_bytes=int(need), near_field_pairs=n_nf, closed=bool(closed), correction=correction)


def _worse(a: FormFactorCorrection, b: FormFactorCorrection) -> FormFactorCorrection:
    """Field by field the larger of two corrections (sweeps summed): every field, so that a
    field added to the report cannot be left at its default in the mean's (as the clamped rows
    once were)."""
    return FormFactorCorrection(**{
        f.name: getattr(a, f.name) + getattr(b, f.name) if f.name == "sweeps"
        else max(getattr(a, f.name), getattr(b, f.name)) for f in fields(FormFactorCorrection)})


def split_form_factors(patches: Patches, caster: RayCaster, method: str, *, rays_per_patch: int,
                       hemicube_resolution: int, closed: bool | None,
                       rng_a: np.random.Generator, rng_b: np.random.Generator,
                       rng_near: np.random.Generator | None = None,
                       closure_tolerance: float = CLOSURE_TOLERANCE_MIN
                       ) -> tuple[FormFactors, tuple[FormFactors, ...]]:
    """Form factors with their own Monte Carlo error: two independent half-ray estimates.

    Monte Carlo: the mean of two independent half-ray estimates, each made reciprocal and
    closed (the mean is reciprocal with the right row sums too), sharing one deterministic
    analytic near field for touching patches; the difference of the two halves gives the
    form-factor Monte Carlo error of whatever is computed from F
    (:func:`luxsim.error_budget.pooled_half_sigma`).  Hemicube / analytic: one estimate from
    ``rng_a``, no halves.

    With a multi-threaded caster the near field and the two halves run side by side in two
    threads (numpy, scipy.sparse and Embree release the GIL in their big loops); each uses only
    its own random stream and writes only its own arrays, so the result is bit-identical to the
    sequential order (``LUXSIM_THREADS=1``).

    Parameters
    ----------
    patches : Patches
    caster : RayCaster
        Built from ``patches.ray_triangles()``.
    method : str
        A key of ``FORM_FACTOR_METHODS``.
    rays_per_patch : int
        Monte Carlo rays per patch in total (split between the halves).
    hemicube_resolution : int
    closed : bool or None
        See :func:`compute_form_factors`.
    rng_a, rng_b : numpy.random.Generator
        The two halves' streams.
    rng_near : numpy.random.Generator, optional
        The near field's stream (unused with one ring: it is deterministic).
    closure_tolerance : float
        See :func:`compute_form_factors`.

    Returns
    -------
    form_factors : FormFactors
        The weighted mean (Monte Carlo) or the only estimate.
    halves : tuple of FormFactors
        The two halves (empty for hemicube / analytic).
    """
    if method != "monte-carlo":
        ff = compute_form_factors(patches, caster, method, rays_per_patch=rays_per_patch,
                                  hemicube_resolution=hemicube_resolution, rng=rng_a, closed=closed,
                                  closure_tolerance=closure_tolerance)
        return ff, ()
    na = max(1, rays_per_patch // 2)
    nb = max(1, rays_per_patch - na)
    if getattr(caster, "threads", 1) > 1:  # the near field and the two halves side by side
        with ThreadPoolExecutor(max_workers=2, thread_name_prefix="luxsim-ff") as ex:
            nf = ex.submit(near_field_form_factors, patches, 1, caster=caster, rng=rng_near)
            job_a = ex.submit(compute_form_factors, patches, caster, "monte-carlo", rays_per_patch=na, rng=rng_a,
                              closed=closed, near_field_values=nf.result,
                              closure_tolerance=closure_tolerance)
            fb = compute_form_factors(patches, caster, "monte-carlo", rays_per_patch=nb, rng=rng_b, closed=closed,
                                      near_field_values=nf.result, closure_tolerance=closure_tolerance)
            fa = job_a.result()
    else:
        nfv = near_field_form_factors(patches, 1, caster=caster, rng=rng_near)
        fa = compute_form_factors(patches, caster, "monte-carlo", rays_per_patch=na, rng=rng_a, closed=closed,
                                  near_field_values=nfv, closure_tolerance=closure_tolerance)
        fb = compute_form_factors(patches, caster, "monte-carlo", rays_per_patch=nb, rng=rng_b, closed=closed,
                                  near_field_values=nfv, closure_tolerance=closure_tolerance)
    wa = na / (na + nb)
    if na == nb:  # 0.5 a + 0.5 b = 0.5 (a + b) exactly (halving is exact): one pass fewer
        F = (fa.matrix + fb.matrix).tocsr()
        F.data *= 0.5
    else:
        F = (wa * fa.matrix + (1 - wa) * fb.matrix).tocsr()
    raw = wa * fa.raw_row_sums + (1 - wa) * fb.raw_row_sums
    esc = wa * fa.escape_fraction + (1 - wa) * fb.escape_fraction
    mean = FormFactors(F, raw, na + nb, fa.n_rays + fb.n_rays, esc, method="monte-carlo",
                       memory_bytes=fa.memory_bytes, near_field_pairs=fa.near_field_pairs,
                       closed=fa.closed, correction=_worse(fa.correction, fb.correction))
    return mean, (fa, fb)
