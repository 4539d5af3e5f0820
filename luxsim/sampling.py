"""Stratified sample patterns shared by every Monte Carlo estimator (all vectorised)."""

from __future__ import annotations

import numpy as np

__all__ = ["tangent_frames", "stratified_unit_square", "cosine_hemisphere", "uniform_sphere", "points_on_triangles",
           "triangle_areas", "triangle_normals"]


def triangle_areas(corners: np.ndarray) -> np.ndarray:
    """Areas of triangles with corners (T, 3, 3), in the square of the input unit."""
    c = np.asarray(corners, dtype=np.float64)
    return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)


def triangle_normals(corners: np.ndarray) -> np.ndarray:
    """Unit front normals (counter-clockwise winding) of triangles (T, 3, 3); zero for degenerate."""
    c = np.asarray(corners, dtype=np.float64)
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (t, b) perpendicular to each unit normal (Duff et al. 2017 branchless basis)."""
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    sign = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bt = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, bt


def stratified_unit_square(n_items: int, n_samples: int, rng: np.random.Generator,
                           shuffle: bool = False, dtype: type = np.float64) -> np.ndarray:
    """Jittered stratified points in [0,1)^2, shape (n_items, n_samples, 2).

    ``n_samples`` is split into an m x m grid (m = floor(sqrt(n))) plus random remainder
    points; every item gets an independent jitter and a random toroidal shift.

    Parameters
    ----------
    shuffle : bool
        Put each item's grid strata in a random order of their own (a random permutation per
        item, drawn from ``rng``): the k-th sample of one pattern is then unrelated to the k-th
        of another drawn alike, as when origin strata are paired with direction strata.
    dtype : numpy dtype
        float64 (default) or float32 (half the memory traffic, for ray directions that go to
        Embree in float32 anyway).
    """
    m = int(np.floor(np.sqrt(n_samples)))
    grid = (np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2)
            if m > 0 else np.zeros((0, 2))).astype(dtype)
    u = np.empty((n_items, n_samples, 2), dtype=dtype)
    k = len(grid)
    if shuffle and k > 1:  # a random permutation of the strata per item: argsort of random keys
        cells = np.take(grid, np.argsort(rng.random((n_items, k), dtype=np.float32), axis=1), axis=0)
        cells += rng.random((n_items, k, 2), dtype=dtype)
        u[:, :k] = cells / dtype(m)
    else:
        u[:, :k] = (grid[None] + rng.random((n_items, k, 2), dtype=dtype)) / dtype(max(m, 1))
    u[:, k:] = rng.random((n_items, n_samples - k, 2), dtype=dtype)
    return u


def cosine_hemisphere(normals: np.ndarray, n_samples: int, rng: np.random.Generator,
                      shuffle: bool = False, dtype: type = np.float64) -> np.ndarray:
    """Stratified cosine-weighted directions about each normal, shape (N, n_samples, 3).

    Uses Malley's method (concentric-free polar map of a stratified unit square): the pdf is
    cos(theta)/pi, so the mean of a quantity over the directions estimates its cosine-weighted
    hemispherical average.  ``shuffle`` and ``dtype`` as in :func:`stratified_unit_square`
    (float32: unit to float32 round-off, for Embree).
    """
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    u = stratified_unit_square(len(n), n_samples, rng, shuffle=shuffle, dtype=dtype)
    r = np.sqrt(u[..., 0])
    phi = dtype(2.0 * np.pi) * u[..., 1]
    x, y = r * np.cos(phi), r * np.sin(phi)
    z = np.sqrt(np.maximum(dtype(0.0), dtype(1.0) - u[..., 0]))
    t, b = tangent_frames(n)
    if dtype is not np.float64:
        t, b, n = t.astype(dtype), b.astype(dtype), n.astype(dtype)
    return _combine3(x, t, y, b, z, n)


def uniform_sphere(n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """Stratified uniformly distributed unit directions, shape (n_samples, 3).

    Archimedes' map of a stratified unit square: z = 1 - 2u, phi = 2 pi v (equal areas), so each
    stratum is an equal solid angle 4 pi / n.
    """
    u = stratified_unit_square(1, n_samples, rng)[0]
    z = 1.0 - 2.0 * u[:, 0]
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[:, 1]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def points_on_triangles(corners: np.ndarray, n_samples: int, rng: np.random.Generator,
                        dtype: type = np.float64) -> np.ndarray:
    """Stratified uniform points on each triangle, shape (T, n_samples, 3).

    The stratified unit square is folded onto the triangle (square-root parametrisation,
    Shirley 1990), which keeps the strata of equal area.  ``dtype`` float32: the corners, the
    draws and the points in float32 (for ray origins already in a ray caster's recentred frame,
    which Embree traces in float32 anyway: :meth:`luxsim.raycast.RayCaster.local_corners`).
    """
    c = np.asarray(corners, dtype=dtype)
    u = stratified_unit_square(len(c), n_samples, rng, dtype=dtype)
    su = np.sqrt(u[..., 0])
    one = dtype(1.0)
    b0 = one - su
    b1 = u[..., 1] * su
    b2 = one - b0 - b1
    return _combine3(b0, c[:, 0], b1, c[:, 1], b2, c[:, 2])


def _combine3(w0: np.ndarray, v0: np.ndarray, w1: np.ndarray, v1: np.ndarray, w2: np.ndarray,
              v2: np.ndarray) -> np.ndarray:
    """w0 v0 + w1 v1 + w2 v2 per item and sample, shape (T, S, 3).

    ``w*`` are (T, S) weights, ``v*`` (T, 3) vectors; the same operations in the same order as
    ``w0[..., None] * v0[:, None] + w1[..., None] * v1[:, None] + w2[..., None] * v2[:, None]``
    (bit-identical), computed one component at a time on a contiguous (T, S) plane, each
    copied into the interleaved result once (3x faster than the broadcast over a last axis of
    length 3).
    """
    dtype = np.result_type(w0, v0)
    result = np.empty(np.shape(w0) + (3,), dtype=dtype)
    plane = np.empty(np.shape(w0), dtype=dtype)
    tmp = np.empty(np.shape(w0), dtype=dtype)
    for c in range(3):  # the three components, not a loop over items
        np.multiply(w0, v0[:, c, None], out=plane)
        np.multiply(w1, v1[:, c, None], out=tmp)
        plane += tmp
        np.multiply(w2, v2[:, c, None], out=tmp)
        plane += tmp
        result[..., c] = plane  # interleaved one component at a time
    return result
