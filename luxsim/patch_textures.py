"""Per-patch texture lookup (``--texture-lookup patch``): each patch's own mean reflectance.

By default (``prim``) a textured ``diffuseColor`` is the area-weighted mean of the texture over
each prim that uses it (:mod:`luxsim.usd.textures`).  With ``patch``, every patch of a textured
prim gets the mean linear RGB of the texture over its own UV footprint:

* the patch's corners are mapped to texture coordinates through its source triangle's corner UVs
  (``Surfaces.uv``; barycentric in the source triangle, or in the other triangle of a gridded
  parallelogram, ``Patches.surface_partner``, whichever the point lies in), so uniform meshing,
  parallelogram gridding and adaptive subdivision all give each (child) patch its own footprint;
* the texture (bilinear, with its wrap modes, :mod:`luxsim.texture_sampling`) is averaged over the
  centroids of the ``m x m`` regular sub-triangles of the patch (``m^2`` stratified samples, equal
  areas: the centroid rule, exact where the interpolated texture is linear over each
  sub-triangle); ``m`` = 2 per texel along the patch's longest UV extent, at least
  :data:`MIN_SAMPLES_PER_EDGE` (16 samples) and at most :data:`MAX_SAMPLES_PER_EDGE` (1024);
* the lookup error is *estimated* (as the patch-size error is): the same mean on the lattice of
  half the resolution (``ceil(m/2)``), ``|rgb_m - rgb_m/2|`` per channel -- for a rule of order
  p >= 1 that is at least the fine lattice's error (``1/(2^p - 1)`` of it); it is carried through
  the inter-reflection to the sensors (:meth:`luxsim.prepared.PreparedScene.evaluate`) into ci95;
* the RGB becomes a spectrum as a material's colour does (:func:`luxsim.spectral.reflectance_from_rgb`,
  linear in RGB, so a prim's patches average to its mean's spectrum); values outside [0, 1]
  (a scale or bias pushing them there) are clipped with a warning naming the material.

Where the lookup is not possible (no texture-coordinate primvar, two textures driving one colour,
a wrap mode not in :data:`luxsim.texture_sampling.WRAP_MODES`), the prim keeps its mean with a
warning naming the prim and the reason.  All of it is vectorised over patches: the loops run
over (material, lattice size) groups, a handful.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .mesh import Patches
from .scene import Scene
from .texture_sampling import bilinear, lattice

__all__ = ["TEXTURE_LOOKUPS", "PatchTextures", "patch_texture_rgb", "check_texture_lookup",
           "MIN_SAMPLES_PER_EDGE", "MAX_SAMPLES_PER_EDGE"]

#: ``--texture-lookup`` choices: the prim's area-weighted mean (default) or per patch.
TEXTURE_LOOKUPS = ("prim", "patch")
#: Sub-triangles per patch edge: m^2 samples per patch, 16 .. 1024.
MIN_SAMPLES_PER_EDGE = 4
MAX_SAMPLES_PER_EDGE = 32
_SAMPLES_PER_TEXEL = 2.0
_CHUNK_SAMPLES = 1 << 20


def check_texture_lookup(mode: str) -> str:
    """The lookup mode, or InputError naming ``--texture-lookup``."""
    m = str(mode or "prim").strip().lower()
    if m not in TEXTURE_LOOKUPS:
        raise InputError("--texture-lookup", f"{mode!r} is not one of {', '.join(TEXTURE_LOOKUPS)}")
    return m


@dataclass
class PatchTextures:
    """Per-patch texture reflectance (linear RGB).

    Attributes
    ----------
    textured : ndarray (N,), bool
        Patches whose reflectance comes from the lookup.
    rgb : ndarray (N, 3)
        Linear RGB reflectance of each textured patch (NaN elsewhere), in [0, 1].
    rgb_error : ndarray (N, 3)
        Estimated lookup error of ``rgb`` (0 elsewhere).
    samples : ndarray (N,), int64
        Texture samples averaged per patch (0 where not textured).
    warnings : list of str
    """

    textured: np.ndarray
    rgb: np.ndarray
    rgb_error: np.ndarray
    samples: np.ndarray
    warnings: list = field(default_factory=list)

    def summary(self) -> dict:
        """For results.json (``textures``)."""
        t = self.textured
        return {"lookup": "patch", "textured_patches": int(t.sum()),
                "samples_per_patch": [int(self.samples[t].min()), int(self.samples[t].max())] if t.any() else [0, 0],
                "rgb_error_estimate_max": float(self.rgb_error[t].max()) if t.any() else 0.0,
                "method": "mean of the bilinear texture at the centroids of m x m sub-triangles per patch "
                          "(2 per texel, m in 4..32); error estimated from the m/2 lattice"}


def _barycentric(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (..., 3) of points p (..., 3) in the planes of triangles tri (..., 3, 3)."""
    a = tri[..., 0, :]
    v0 = tri[..., 1, :] - a
    v1 = tri[..., 2, :] - a
    v2 = p - a
    d00 = (v0 * v0).sum(-1)
    d01 = (v0 * v1).sum(-1)
    d11 = (v1 * v1).sum(-1)
    d20 = (v2 * v0).sum(-1)
    d21 = (v2 * v1).sum(-1)
    den = d00 * d11 - d01 * d01
    den = np.where(den == 0, 1.0, den)
    b1 = (d11 * d20 - d01 * d21) / den
    b2 = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - b1 - b2, b1, b2], axis=-1)


def _uv_at(p: np.ndarray, src: np.ndarray, src_uv: np.ndarray, par: np.ndarray | None,
           par_uv: np.ndarray | None) -> np.ndarray:
    """Texture coordinates (n, S, 2) of points p (n, S, 3) on patches with source triangles
    (n, 3, 3) and their corner UVs (n, 3, 2); the partner triangle where the point lies in it."""
    b = _barycentric(p, src[:, None])
    uv = np.einsum("nsk,nkc->nsc", b, src_uv)
    if par is not None:
        bp = _barycentric(p, par[:, None])
        use = bp.min(axis=-1) > b.min(axis=-1)
        uv = np.where(use[..., None], np.einsum("nsk,nkc->nsc", bp, par_uv), uv)
    return uv


def _lattice_points(corners: np.ndarray, m: int) -> np.ndarray:
    bc = lattice(m)
    c = corners
    return (c[:, None, 0] + bc[None, :, 0, None] * (c[:, None, 1] - c[:, None, 0])
            + bc[None, :, 1, None] * (c[:, None, 2] - c[:, None, 0]))


def patch_texture_rgb(scene: Scene, patches: Patches) -> PatchTextures:
    """Per-patch mean linear RGB of the textures of the scene's materials (module docstring).

    Parameters
    ----------
    scene : Scene
        Materials with ``texture`` and ``Surfaces.uv``.
    patches : Patches

    Returns
    -------
    PatchTextures
    """
    if patches.clustered and patches.is_cluster.any():
        return _cluster_texture_rgb(scene, patches)
    n = patches.n
    s = scene.surfaces
    out = PatchTextures(np.zeros(n, bool), np.full((n, 3), np.nan), np.zeros((n, 3)), np.zeros(n, np.int64))
    mats = scene.materials
    prim_paths = s.prim_paths
    used_mats = np.unique(patches.material_index) if n else np.zeros(0, np.int64)
    for k in used_mats:  # few materials
        m = mats[int(k)]
        sel = np.flatnonzero(patches.material_index == k)
        prims = sorted({prim_paths[i] for i in np.unique(patches.prim_index[sel])})
        if m.texture is None:
            if m.texture_note:
                out.warnings.extend(f"{p}: per-patch texture lookup not possible ({m.texture_note}); using the "
                                    f"prim's mean reflectance of {m.name}" for p in prims)
            continue
        tex = m.texture
        uv_src = s.uv[patches.surface_triangle[sel]] if s.uv is not None else np.full((len(sel), 3, 2), np.nan)
        ok = np.isfinite(uv_src).all(axis=(1, 2))
        if not ok.all():
            bad = sorted({prim_paths[i] for i in np.unique(patches.prim_index[sel[~ok]])})
            out.warnings.extend(f"{p}: no texture coordinates ({tex.primvar}) for the per-patch texture lookup; "
                                f"using the prim's mean reflectance of {m.name}" for p in bad)
        sel, uv_src = sel[ok], uv_src[ok]
        if not len(sel):
            continue
        src = s.vertices_m[s.triangles[patches.surface_triangle[sel]]]
        par_idx = patches.surface_partner[sel] if patches.surface_partner is not None else np.full(len(sel), -1)
        has_par = par_idx >= 0
        par = par_uv = None
        if has_par.any():
            pi = np.where(has_par, par_idx, patches.surface_triangle[sel])
            par = s.vertices_m[s.triangles[pi]]
            par_uv = s.uv[pi]
            okp = np.isfinite(par_uv).all(axis=(1, 2))
            par = np.where(okp[:, None, None], par, src)
            par_uv = np.where(okp[:, None, None], par_uv, uv_src)
        corners = patches.corners_m[sel]
        H, W = tex.image.shape[:2]
        cuv = _uv_at(corners, src, uv_src, par, par_uv)                      # (n, 3, 2)
        d = np.abs(cuv[:, [1, 2, 0]] - cuv) * np.array([W, H])
        extent = d.max(axis=(1, 2))
        msz = np.clip(np.ceil(_SAMPLES_PER_TEXEL * extent), MIN_SAMPLES_PER_EDGE, MAX_SAMPLES_PER_EDGE).astype(np.int64)
        rgb = np.zeros((len(sel), 3))
        err = np.zeros((len(sel), 3))
        groups = []
        for mm in np.unique(msz):  # few lattice sizes, in chunks of <= _CHUNK_SAMPLES samples
            g_all = np.flatnonzero(msz == mm)
            step = max(1, _CHUNK_SAMPLES // int(mm) ** 2)
            groups += [(int(mm), g_all[i:i + step]) for i in range(0, len(g_all), step)]
        for mm, g in groups:
            means = []
            for size in (int(mm), (int(mm) + 1) // 2):
                p = _lattice_points(corners[g], size)                       # (g, S, 3)
                uv = _uv_at(p, src[g], uv_src[g], None if par is None else par[g],
                            None if par_uv is None else par_uv[g])
                val = bilinear(tex.image, uv.reshape(-1, 2), tex.wrap_s, tex.wrap_t).reshape(len(g), -1, 3)
                means.append(val.mean(axis=1) * tex.scale + tex.bias)
            rgb[g] = means[0]
            err[g] = np.abs(means[0] - means[1])
            out.samples[sel[g]] = int(mm) ** 2
        clipped = (rgb < 0) | (rgb > 1)
        if clipped.any():
            out.warnings.append(f"{m.name}: {int(clipped.any(axis=1).sum())} patch(es) of texture {tex.source} "
                                f"have a reflectance outside [0, 1] (scale/bias); clipped")
            rgb = np.clip(rgb, 0.0, 1.0)
        out.textured[sel] = True
        out.rgb[sel] = rgb
        out.rgb_error[sel] = err
    return out


def _cluster_texture_rgb(scene: Scene, patches: Patches) -> PatchTextures:
    """The lookup for patches some of which are clusters of input triangles (docs/clustering.md):
    each element (a member triangle, or a plain patch itself) is looked up on its own source
    triangle, and a patch's RGB, error and sample count are its elements' area-weighted means
    (error: the area-weighted mean of the elements' errors, a bound on the mean's error) and sum."""
    from types import SimpleNamespace
    ep = patches.element_patch
    plain = ~patches.is_cluster[ep]
    partner = np.full(len(ep), -1, np.int64)
    if patches.surface_partner is not None:
        partner[plain] = patches.surface_partner[ep[plain]]
    elements = SimpleNamespace(n=len(ep), clustered=False, corners_m=patches.element_corners_m,
                               material_index=patches.material_index[ep], prim_index=patches.prim_index[ep],
                               surface_triangle=patches.element_source, surface_partner=partner)
    eo = patch_texture_rgb(scene, elements)  # type: ignore[arg-type]
    n = patches.n
    w = np.where(eo.textured, patches.element_areas_m2, 0.0)
    wsum = np.bincount(ep, weights=w, minlength=n)
    out = PatchTextures(wsum > 0, np.full((n, 3), np.nan), np.zeros((n, 3)),
                        np.bincount(ep, weights=eo.samples, minlength=n).astype(np.int64), eo.warnings)
    t = out.textured
    for c in range(3):
        rgb = np.bincount(ep, weights=w * np.nan_to_num(eo.rgb[:, c]), minlength=n)
        err = np.bincount(ep, weights=w * eo.rgb_error[:, c], minlength=n)
        out.rgb[t, c] = rgb[t] / wsum[t]
        out.rgb_error[t, c] = err[t] / wsum[t]
    out.samples[~t] = 0
    return out


#: Distinct textured-patch colours (quantised to 1/32) added to the band choice, at most.
MAX_BAND_COLOURS = 32


def representative_reflectances(pt: PatchTextures) -> np.ndarray:
    """Spectra (M, 81) of the distinct textured-patch colours (RGB quantised to 1/32; at most
    :data:`MAX_BAND_COLOURS`, evenly through their sorted list, always with the channel-wise
    extremes), for the band choice (:func:`luxsim.spectral.choose_bands`)."""
    from .spectral import rgb_to_reflectance_81
    rgb = pt.rgb[pt.textured]
    if not len(rgb):
        return np.zeros((0, 81))
    q = np.unique(np.round(rgb * 32) / 32, axis=0)
    if len(q) > MAX_BAND_COLOURS:
        ext = np.concatenate([q.argmin(axis=0), q.argmax(axis=0)])
        even = np.linspace(0, len(q) - 1, MAX_BAND_COLOURS - len(ext)).round().astype(np.int64)
        q = q[np.unique(np.concatenate([ext, even]))]
    return rgb_to_reflectance_81(np.clip(q, 0.0, 1.0))


def texture_setup(scene: Scene, patches: Patches, band_tolerance: float, bands: int | None):
    """The per-patch lookup and what depends on it: bands chosen with the patches' colours.

    Returns
    -------
    pt : PatchTextures
    spectral : tuple or None
        ``spectral_setup(..., return_inputs=True)`` redone with the patches' colours (None when
        no patch is textured: the scene's setup stands).
    patch_rho, patch_rho_error : ndarray (N, K) or None
        Band reflectance of each textured patch and its estimated lookup error (linear in RGB:
        the error's bands are the RGB error's, :func:`luxsim.spectral.band_reflectance_rgb`).
    """
    from .spectral import band_reflectance_rgb, spectral_setup
    pt = patch_texture_rgb(scene, patches)
    if not pt.textured.any():
        return pt, None, None, None
    setup = spectral_setup(scene, band_tolerance, bands, return_inputs=True,
                           extra_reflectances=representative_reflectances(pt))
    W, bs = setup[1], setup[0].bands
    rho = np.zeros((patches.n, bs.K))
    err = np.zeros((patches.n, bs.K))
    t = pt.textured
    rho[t] = band_reflectance_rgb(pt.rgb[t], W, bs)
    err[t] = band_reflectance_rgb(np.minimum(pt.rgb_error[t], 1.0), W, bs)
    return pt, setup, rho, err


def patch_colour(light_81: np.ndarray, material_reflectance_81: np.ndarray, patches: Patches,
                 pt: PatchTextures | None = None) -> np.ndarray:
    """Linear sRGB per cd/m^2 of each patch's surface under a light, (N, 3): its material's
    colour, or with the per-patch lookup its own texture colour (the spectrum luxsim makes of it).

    Parameters
    ----------
    light_81 : ndarray (81,)
        The light's relative SPD.
    material_reflectance_81 : ndarray (n_materials, 81)
    patches : Patches
    pt : PatchTextures, optional
    """
    from .spectral import rgb_to_reflectance_81
    from .tonemap import rgb_per_luminance
    if not len(material_reflectance_81):
        return np.ones((patches.n, 3))
    colour = rgb_per_luminance(light_81, material_reflectance_81)[patches.material_index]
    if pt is not None and pt.textured.any():
        t = pt.textured
        colour[t] = rgb_per_luminance(light_81, rgb_to_reflectance_81(pt.rgb[t]))
    return colour
