"""Texture sampling in numpy: wrap modes, bilinear lookup at UVs, stratified barycentric lattices.

Shared by the per-prim area mean (:mod:`luxsim.usd.textures`) and the per-patch texture lookup
(:mod:`luxsim.patch_textures`).  Conventions (UsdUVTexture): texture coordinates ``st`` with
(0, 0) the bottom-left corner of the image and (1, 1) the top-right; image row 0 is the top
(OpenImageIO); texel (i, j) has its centre at ``st = ((j + 0.5) / W, 1 - (i + 0.5) / H)``;
between texel centres the texture is bilinear.  Wrap modes ``repeat``, ``clamp``, ``mirror``
and ``black`` (0 outside [0, 1]).
"""

from __future__ import annotations

import numpy as np

__all__ = ["WRAP_MODES", "wrap_index", "bilinear", "channels", "lattice"]

#: Wrap modes understood (UsdUVTexture ``wrapS`` / ``wrapT``; MaterialX address modes map onto them).
WRAP_MODES = ("repeat", "clamp", "mirror", "black")


def wrap_index(x: np.ndarray, n: int, mode: str) -> tuple[np.ndarray, np.ndarray]:
    """Integer texel index and validity (``black``: False outside) for texel coordinates ``x``."""
    i = np.floor(x).astype(np.int64)
    if mode == "clamp":
        return np.clip(i, 0, n - 1), np.ones(i.shape, bool)
    if mode == "mirror":
        m = np.mod(i, 2 * n)
        return np.where(m < n, m, 2 * n - 1 - m), np.ones(i.shape, bool)
    if mode == "black":
        return np.clip(i, 0, n - 1), (i >= 0) & (i < n)
    return np.mod(i, n), np.ones(i.shape, bool)  # repeat (and useMetadata's usual answer)


def bilinear(img: np.ndarray, uv: np.ndarray, wrap_s: str = "repeat", wrap_t: str = "repeat") -> np.ndarray:
    """Bilinear lookup of texels ``img`` (H, W, C) at texture coordinates ``uv`` (N, 2) -> (N, C)."""
    H, W = img.shape[:2]
    x = uv[:, 0] * W - 0.5
    y = (1.0 - uv[:, 1]) * H - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[:, None]
    fy = (y - y0)[:, None]
    out = 0.0
    for dx, wx in ((0, 1 - fx), (1, fx)):
        ix, okx = wrap_index(x0 + dx, W, wrap_s)
        for dy, wy in ((0, 1 - fy), (1, fy)):
            iy, oky = wrap_index(y0 + dy, H, wrap_t)
            out = out + wx * wy * img[iy, ix] * (okx & oky)[:, None]
    return out


def channels(img: np.ndarray, output: str = "rgb") -> np.ndarray:
    """The texture output ``rgb`` / ``r`` / ``g`` / ``b`` / ``a`` of texels (H, W, C) as (H, W, 3)."""
    c = img.shape[-1]
    if output in ("r", "g", "b", "a"):
        k = {"r": 0, "g": 1, "b": 2, "a": 3}[output]
        k = min(k, c - 1) if output != "a" else (3 if c >= 4 else None)
        ch = img[..., k] if k is not None else np.ones(img.shape[:-1])
        return np.repeat(ch[..., None], 3, axis=-1)
    if c >= 3:
        return img[..., :3]
    return np.repeat(img[..., :1], 3, axis=-1)


def lattice(m: int) -> np.ndarray:
    """Barycentric (b1, b2) of the centroids of the m^2 equal sub-triangles of a triangle, (m^2, 2).

    The centroid rule on this lattice integrates any function linear over each sub-triangle
    exactly (each sub-triangle has area 1/m^2 of the triangle)."""
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    up = (i + j) <= m - 1
    dn = (i + j) <= m - 2
    a = np.stack([(i[up] + 1 / 3) / m, (j[up] + 1 / 3) / m], 1)
    b = np.stack([(i[dn] + 2 / 3) / m, (j[dn] + 2 / 3) / m], 1)
    return np.concatenate([a, b])
