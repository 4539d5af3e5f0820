"""Texture images for reflectance: read with OpenImageIO, decoded to linear, averaged.

Colour space (``UsdUVTexture inputs:sourceColorSpace``, or the ``colorSpace`` metadata of a
MaterialX image's ``inputs:file``):

* ``sRGB`` / ``srgb_texture``: the IEC 61966-2-1 transfer curve is inverted per colour channel
  (``c <= 0.04045: c / 12.92``, else ``((c + 0.055) / 1.055)^2.4``); alpha is never decoded;
* ``raw`` / ``lin_rec709`` / ``linear`` / ``scene_linear``: the values are used as stored;
* ``auto`` (the fallback): the file's own ``oiio:ColorSpace`` when it names sRGB or a linear
  space, else integer pixel formats (8/16-bit PNG, JPEG, TIFF) are sRGB and floating-point
  ones (EXR, HDR, float TIFF) linear -- what renderers do with UsdPreviewSurface textures.

All averaging is done on linear values.  Two means:

* :func:`image_mean` -- the mean over the texels (each texel the same weight): the mean
  reflectance of a surface whose UVs cover the unit square uniformly;
* :func:`uv_area_mean` -- the area-weighted mean over a mesh's surface of the bilinearly
  interpolated texture at its UVs, with the texture's wrap modes: a lattice of sub-triangle
  centroids per triangle (about two per texel along each edge, 1 to 32 per edge; the centroid
  rule, exact where the interpolated texture is linear over each sub-triangle, e.g. a constant
  or a ramp).  Per-patch texture lookup (``--texture-lookup patch``): :mod:`luxsim.patch_textures`.
"""

from __future__ import annotations

import os
from functools import lru_cache

import numpy as np

from ..errors import InputError
from ..texture_sampling import bilinear as _bilinear, channels as _channels, lattice as _lattice

__all__ = ["load_linear", "image_mean", "uv_area_mean", "srgb_to_linear", "is_srgb", "channels"]

channels = _channels

_SRGB_WORDS = {"srgb", "srgb_texture", "srgb_rec709", "srgb_display", "g22_rec709"}
_LINEAR_WORDS = {"raw", "linear", "lin_rec709", "scene_linear", "lin_srgb", "acescg", "data"}
_MAX_EDGE_SAMPLES = 32
_MAX_SAMPLES = 4_000_000


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """Inverse sRGB transfer function (IEC 61966-2-1), element-wise; dimensionless."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4)


def is_srgb(space: str, file_space: str, is_float: bool) -> bool:
    """Whether texel values are sRGB-encoded (rules in the module docstring)."""
    s = (space or "auto").strip().lower()
    if s in _SRGB_WORDS:
        return True
    if s in _LINEAR_WORDS:
        return False
    f = (file_space or "").strip().lower()
    if f in _SRGB_WORDS:
        return True
    if f in _LINEAR_WORDS:
        return False
    return not is_float


@lru_cache(maxsize=16)
def _load(path: str, mtime: float, space: str) -> tuple[np.ndarray, bool]:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(path, f"not a readable image ({oiio.geterror().strip() or 'OpenImageIO cannot open it'})")
    try:
        spec = inp.spec()
        pixels = inp.read_image(0, 0, 0, spec.nchannels, oiio.FLOAT)
        file_space = str(spec.getattribute("oiio:ColorSpace") or "")
        is_float = spec.format.basetype in (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
    finally:
        inp.close()
    if pixels is None:
        raise InputError(path, "could not read the image's pixels")
    img = np.asarray(pixels, dtype=np.float64).reshape(spec.height, spec.width, spec.nchannels)
    srgb = is_srgb(space, file_space, is_float)
    n_col = 3 if spec.nchannels >= 3 else 1
    if srgb:
        img = img.copy()
        img[..., :n_col] = srgb_to_linear(img[..., :n_col])
    img.setflags(write=False)
    return img, srgb


def load_linear(path: str, space: str = "auto") -> tuple[np.ndarray, bool]:
    """An image as linear float64 texels (H, W, C) (row 0 = the top of the image), and whether
    it was decoded from sRGB.  Cached per (path, modification time, colour space)."""
    if not os.path.isfile(path):
        raise InputError(path, "texture file not found")
    return _load(os.path.abspath(path), os.path.getmtime(path), str(space or "auto"))


def image_mean(img: np.ndarray, output: str = "rgb") -> np.ndarray:
    """Mean linear value of the texels, (3,)."""
    return _channels(img, output).reshape(-1, 3).mean(axis=0)


def uv_area_mean(img: np.ndarray, tri_xyz: np.ndarray, tri_uv: np.ndarray, wrap_s: str = "repeat",
                 wrap_t: str = "repeat", output: str = "rgb") -> np.ndarray:
    """Area-weighted mean of the texture over triangles, (3,) linear.

    Parameters
    ----------
    img : ndarray (H, W, C)
        Linear texels.
    tri_xyz : ndarray (T, 3, 3)
        Triangle corners, m (world: areas are the weights).
    tri_uv : ndarray (T, 3, 2)
        Texture coordinates of the corners.
    wrap_s, wrap_t : str
        ``repeat``, ``clamp``, ``mirror`` or ``black``.
    output : str
        Texture output used (``rgb``, ``r``, ``g``, ``b``, ``a``).
    """
    tex = _channels(img, output)
    H, W = tex.shape[:2]
    area = 0.5 * np.linalg.norm(np.cross(tri_xyz[:, 1] - tri_xyz[:, 0], tri_xyz[:, 2] - tri_xyz[:, 0]), axis=1)
    if area.sum() <= 0:
        return image_mean(img, output)
    duv = np.abs(np.concatenate([tri_uv[:, 1] - tri_uv[:, 0], tri_uv[:, 2] - tri_uv[:, 0],
                                 tri_uv[:, 2] - tri_uv[:, 1]], axis=1).reshape(-1, 3, 2))
    extent = np.max(duv * np.array([W, H]), axis=(1, 2))
    m = np.clip(np.ceil(2.0 * extent), 1, _MAX_EDGE_SAMPLES).astype(np.int64)
    while (m.astype(np.float64) ** 2).sum() > _MAX_SAMPLES and m.max() > 1:
        m = np.maximum(1, m // 2)
    total = np.zeros(3)
    for k in np.unique(m):
        sel = np.flatnonzero(m == k)
        bc = _lattice(int(k))                                            # (S, 2)
        t = tri_uv[sel]                                                  # (n, 3, 2)
        uv = (t[:, None, 0] * (1 - bc[:, 0] - bc[:, 1])[None, :, None] + t[:, None, 1] * bc[None, :, 0, None]
              + t[:, None, 2] * bc[None, :, 1, None]).reshape(-1, 2)
        val = _bilinear(tex, uv, wrap_s, wrap_t).reshape(len(sel), len(bc), 3).mean(axis=1)
        total += (area[sel, None] * val).sum(axis=0)
    return total / area.sum()
