"""Hemicube form factors, with the hemicube's pixels cast as rays through Embree.

The classic hemicube (Cohen & Greenberg 1985) puts a unit half-cube over the centroid of patch
i: a top face z = 1 with x, y in [-1, 1] split into R x R pixels and four side faces of
R x R/2 pixels (z in [0, 1]).  A pixel of area dA at (x, y, 1) on the top face has the delta
form factor

    dF = dA / (pi (x^2 + y^2 + 1)^2),

and a side pixel at (1, y, z) (and its rotations)

    dF = z dA / (pi (y^2 + z^2 + 1)^2),

the differential-area-to-pixel factor.  Instead of rasterising the scene onto the faces, one
ray is cast through the centre of every pixel (Embree closest hit) and the pixel's dF is
credited to the patch it hits: F_ij = sum of dF over the pixels that see the front of j.

Aliasing (a patch's projection covers a varying whole number of pixels) is broken up by
rotating each patch's hemicube by a random angle about its normal (seeded).

The estimate is a point (centroid) estimate of the area average over i, biased by O(h^2) for
patches of size h at distance ~h and more (+1.1 % for unit squares 1 apart at 18 patches per
square, +0.2 % at 98).  ``compute_form_factors`` therefore replaces the first two rings of
neighbours by :mod:`luxsim.transport.ff_analytic`; ``origins="stratified"`` (each pixel ray from
its own stratified point of i) removes the bias altogether at the price of some noise.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..cluster import rotate_directions
from ..mesh import Patches, anchor_points, patch_points
from ..seeds import require_rng
from ..raycast import RayCaster, resolve_hits
from ..sampling import tangent_frames

__all__ = ["hemicube_pixels", "hemicube_raw", "hemicube_pixel_count"]

_RAY_CHUNK = 1 << 20


def hemicube_pixel_count(resolution: int) -> int:
    """Pixels (rays) of one hemicube of resolution R: R^2 + 4 R (R/2) = 3 R^2."""
    r = int(resolution)
    return r * r + 4 * r * (r // 2)


def hemicube_pixels(resolution: int, normalise: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Pixel-centre directions and delta form factors of a hemicube in its local frame.

    Parameters
    ----------
    resolution : int
        R, even, >= 2: the top face has R x R pixels, each side face R x R/2.
    normalise : bool
        Scale the delta form factors to sum to exactly 1.  The centre-point rule sums to
        1 + O(1/R^2) (1.3e-4 high at R = 64, 3.3e-5 at R = 128); the hemicube covers the
        whole hemisphere, so the excess is discretisation error, not energy.

    Returns
    -------
    directions : ndarray (3 R^2, 3)
        Unit directions through the pixel centres, local frame (z = normal).
    delta_ff : ndarray (3 R^2,)
        Delta form factor of each pixel, dimensionless.
    """
    R = int(resolution)
    if R < 2 or R % 2:
        raise InputError("hemicube resolution", f"must be an even integer >= 2, got {resolution}")
    h = 2.0 / R
    dA = h * h
    c = -1.0 + h * (np.arange(R) + 0.5)  # pixel centres across a face, [-1, 1]
    zc = h * (np.arange(R // 2) + 0.5)  # pixel centres up a side face, (0, 1)
    x, y = np.meshgrid(c, c, indexing="ij")
    x, y = x.ravel(), y.ravel()
    top = np.stack([x, y, np.ones_like(x)], axis=1)
    dF_top = dA / (np.pi * (x * x + y * y + 1.0) ** 2)
    u, z = np.meshgrid(c, zc, indexing="ij")
    u, z = u.ravel(), z.ravel()
    one = np.ones_like(u)
    sides = np.concatenate([np.stack([one, u, z], 1), np.stack([-one, u, z], 1),
                            np.stack([u, one, z], 1), np.stack([u, -one, z], 1)])
    dF_side = np.tile(z * dA / (np.pi * (u * u + z * z + 1.0) ** 2), 4)
    d = np.concatenate([top, sides])
    dF = np.concatenate([dF_top, dF_side])
    if normalise:
        dF = dF / dF.sum()
    return d / np.linalg.norm(d, axis=1, keepdims=True), dF


def hemicube_raw(patches: Patches, caster: RayCaster, resolution: int = 64,
                 rng: np.random.Generator | None = None,
                 origins: str = "centroid") -> tuple[sp.csr_matrix, int]:
    """Uncorrected hemicube form factors (no reciprocity, no near-field replacement).

    Parameters
    ----------
    patches : Patches
    caster : RayCaster
        Built from ``patches.ray_triangles()``.
    resolution : int
        Hemicube resolution R (3 R^2 rays per patch).
    rng : numpy.random.Generator, optional
        Source of the per-patch rotation angles about the normal (required; see :mod:`luxsim.seeds`).
    origins : {"centroid", "stratified"}
        ``"centroid"``: the classic hemicube, every pixel ray leaves i's centroid (a point
        estimate of the area average; biased by O(h^2) for patches of size h).
        ``"stratified"``: each pixel ray leaves its own stratified random point of i (the
        strata randomly assigned to the pixels), which makes the pixel sum an unbiased
        estimate of the area-averaged F_ij at the price of some noise.

    Returns
    -------
    raw : scipy.sparse.csr_matrix (N, N)
        F_ij = sum of the delta form factors of i's pixels that see the front of j (j != i).
    n_rays : int
        Rays cast.
    """

    rng = require_rng(rng, "hemicube_raw")
    N = patches.n
    local, dF = hemicube_pixels(resolution)
    P = len(dF)
    theta = rng.uniform(0.0, 2.0 * np.pi, N)
    anchor, n = anchor_points(patches)  # triangles: centroid, normal; clusters: on a member
    t0, b0 = tangent_frames(n)
    ct, st = np.cos(theta)[:, None], np.sin(theta)[:, None]
    # rows of each frame: the tangents rotated by theta about the normal, and the normal
    frames = np.stack([ct * t0 + st * b0, -st * t0 + ct * b0, n], axis=1)  # (N, 3, 3)
    # every pixel direction is above the tangent plane: push the origins off once, here
    origins_all = anchor + caster.offset_m * n
    if origins not in ("centroid", "stratified"):
        raise InputError("hemicube origins", f"must be 'centroid' or 'stratified', got {origins!r}")
    per_chunk = max(1, _RAY_CHUNK // P)
    blocks = []
    for s in range(0, N, per_chunk):  # a few chunks of (patches x pixels)
        e = min(s + per_chunk, N)
        m = e - s
        dirs = np.matmul(local[None], frames[s:e]).reshape(-1, 3)  # (m P, 3) world directions
        if origins == "centroid":
            org = np.repeat(origins_all[s:e], P, axis=0)
        else:
            pts, pn = patch_points(patches, s, e, P, rng)
            perm = np.argsort(rng.random((m, P)), axis=1)  # strata to pixels at random
            pts = np.take_along_axis(pts, perm[..., None], axis=1)
            if patches.clustered:  # each member's own hemisphere
                pn = np.take_along_axis(pn, perm[..., None], axis=1).reshape(-1, 3)
                dirs = rotate_directions(dirs, np.repeat(n[s:e], P, axis=0), pn)
                org = pts.reshape(-1, 3) + caster.offset_m * pn
            else:
                org = (pts + caster.offset_m * n[s:e, None]).reshape(-1, 3)
        tri = caster.hit_triangles(org, dirs)
        j = resolve_hits(patches, tri, dirs)
        i = np.repeat(np.arange(m), P)
        ok = (j >= 0) & (j != i + s)
        if patches.clustered:  # a concave cluster sees itself (F_ii > 0); a triangle never does
            ok |= (j == i + s) & patches.is_cluster[j.clip(0)]
        w = np.tile(dF, m)[ok]
        blk = sp.coo_matrix((w, (i[ok], j[ok])), shape=(m, N)).tocsr()
        blk.sum_duplicates()
        blocks.append(blk)
    raw = sp.vstack(blocks, format="csr") if blocks else sp.csr_matrix((N, N))
    return raw, N * P
