"""A ray-traced view of a radiosity solution: float EXR (named channels) and a tone-mapped PNG.

One Embree ray per pixel (:mod:`luxsim.raycast`) from a :class:`~luxsim.camera.Camera`; at the
surface it hits:

* **direct illuminance, recomputed at the hit point** exactly as at a sensor
  (:func:`luxsim.transport.direct.direct_illuminance`: exact contour integrals for area emitters,
  ``shadow_rays`` stratified shadow rays in penumbrae), so shadows and light pools are as sharp
  as the luminaires make them;
* **inter-reflected illuminance interpolated** from the patch solution: Gouraud (per-vertex
  area-weighted means, barycentric inside the patch, :mod:`luxsim.shading`) or patch-constant;
* luminance ``L = (rho E + M_emitted) / pi`` (Lambertian; ``rho`` the patch's solved luminous
  reflectance, reflected / incident flux), and linear sRGB ``L x`` the surface colour under the
  scene's light (:mod:`luxsim.tonemap`).

A pixel that sees a luminaire shows its luminance ``I(-d) / sum_i A_i |n_i . d|`` (area emitters:
their uniform luminance; spheres ``I / (pi r^2)``); its illuminance channel is 0 (not a surface).
Misses are 0.

The **stated error** of a pixel's illuminance (channel ``illuminance_error``, lx) is
``|E_ind,Gouraud - E_ind,patch|`` (the interpolation estimate of :func:`luxsim.shading.interpolation_error`,
*estimated*) ``+ 1.96 sigma``, sigma combining the shadow rays of the direct light and the
form-factor noise of the patch solution's inter-reflected light (:func:`patch_indirect_sigma`),
both *sampled*.  It leaves out the patch-size (discretisation) error of the patch solution.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .camera import Camera, primary_rays
from .errors import InputError
from .error_budget import Z95
from .luminaires import luminaire_model
from .patch_textures import patch_colour
from .raycast import RayCaster, resolve_hits
from .seeds import stage_rng
from .shading import barycentric, interpolation_error, vertex_shading
from .spectral import d65, spectral_setup, to_reference_grid
from .tonemap import log_average, rgb_per_luminance, srgb_encode, tone_map
from .transport.direct import direct_illuminance

if TYPE_CHECKING:
    from .results import Results

__all__ = ["ViewImage", "render_view", "check_view_path", "patch_indirect_sigma", "CHANNELS", "INTERPOLATIONS"]

#: EXR channels, in order, and their units.
CHANNELS = {"R": "cd/m^2 (linear sRGB, Y = luminance)", "G": "cd/m^2", "B": "cd/m^2",
            "luminance": "cd/m^2", "illuminance": "lx", "illuminance_error": "lx"}
INTERPOLATIONS = ("gouraud", "patch")
_PIXEL_CHUNK = 1 << 15  # pixels per direct-light call (bounds the shadow-ray memory)


@dataclass
class ViewImage:
    """A rendered view (row 0 at the top).

    Attributes
    ----------
    rgb : ndarray (H, W, 3)
        Linear sRGB in cd/m^2 (its luminance is ``luminance_cd_m2``).
    luminance_cd_m2, illuminance_lux, illuminance_error_lux : ndarray (H, W)
    patch : ndarray (H, W), int64
        Patch seen by each pixel (-1: a miss, an absorbing back face or a luminaire).
    luminaire : ndarray (H, W), int64
        Luminaire seen directly (-1: none).
    camera : Camera
    interpolation : str
    note : str
        What ``illuminance_error`` contains.
    """

    rgb: np.ndarray
    luminance_cd_m2: np.ndarray
    illuminance_lux: np.ndarray
    illuminance_error_lux: np.ndarray
    patch: np.ndarray
    luminaire: np.ndarray
    camera: Camera
    interpolation: str
    note: str

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in pixels."""
        return self.luminance_cd_m2.shape

    def display_srgb(self, key: float = 0.18) -> np.ndarray:
        """Tone-mapped (Reinhard 2002, key ``key`` on the log-average luminance), sRGB-encoded, (H, W, 3) in [0, 1]."""
        L = self.luminance_cd_m2
        Ld = tone_map(L, log_average(L), key=key)
        scale = np.where(L > 0, Ld / np.where(L > 0, L, 1.0), 0.0)
        return srgb_encode(self.rgb * scale[..., None])

    def write(self, exr_path: str | os.PathLike, manifest: dict | None = None) -> dict[str, Path]:
        """Write the float EXR (channels :data:`CHANNELS`), the tone-mapped sRGB PNG and the
        manifest ``<name>.json`` beside it, as one set (:class:`luxsim.output_set.FileSet`).

        The three files are staged in a hidden folder beside the EXR and moved in together
        (SIGTERM held until all are in); the manifest lists the EXR and the PNG with their SHA-256
        and the run id, which the EXR carries as ``luxsim:run_id`` and both images in their
        ``ImageDescription``.

        Parameters
        ----------
        exr_path : path
            ``<name>.exr``; its folder must exist.
        manifest : dict, optional
            More manifest fields (the CLI adds the scene and the solve settings).

        Returns
        -------
        dict
            ``{"exr": path, "png": path, "manifest": path}`` (``<name>.png``, ``<name>.json``).
        """
        import OpenImageIO as oiio

        from .output_set import FileSet

        exr = Path(exr_path)
        check_view_path(exr)
        png, js = exr.with_suffix(".png"), exr.with_suffix(".json")
        H, W = self.shape
        planes = np.dstack([self.rgb, self.luminance_cd_m2, self.illuminance_lux, self.illuminance_error_lux])
        with FileSet(js) as out:
            what = f"luxsim run {out.run_id}: view {self.camera.name}, {self.interpolation} interpolation"
            spec = oiio.ImageSpec(W, H, len(CHANNELS), oiio.FLOAT)
            spec.channelnames = tuple(CHANNELS)
            spec.attribute("compression", "zip")
            spec.attribute("luxsim:units", "; ".join(f"{k}: {v}" for k, v in CHANNELS.items()))
            spec.attribute("luxsim:camera", self.camera.name)
            spec.attribute("luxsim:interpolation", self.interpolation)
            spec.attribute("luxsim:illuminance_error", self.note)
            spec.attribute("luxsim:run_id", out.run_id)
            spec.attribute("ImageDescription", what)
            _write_image(out.path(exr.name), spec, planes.astype(np.float32))
            out.add_written(exr.name)
            disp = np.round(self.display_srgb() * 255.0).astype(np.uint8)
            pspec = oiio.ImageSpec(W, H, 3, oiio.UINT8)
            pspec.attribute("ImageDescription", what + " (tone-mapped sRGB)")
            _write_image(out.path(png.name), pspec, disp)
            out.add_written(png.name)
            out.commit({"kind": "render", "exr": exr.name, "png": png.name, "channels": CHANNELS,
                        "camera": self.camera.name, "width_px": W, "height_px": H,
                        "interpolation": self.interpolation, "illuminance_error": self.note, **(manifest or {})})
        return {"exr": exr, "png": png, "manifest": js}


def check_view_path(exr_path: str | os.PathLike, flag: str = "--out") -> None:
    """Fail (before any work) unless ``exr_path`` is an ``.exr`` name in an existing writable
    folder whose ``<name>.json`` beside it is absent or a previous view's manifest.

    Raises
    ------
    InputError
        Naming the path and ``flag``.
    """
    import json

    exr = Path(exr_path)
    if exr.suffix.lower() != ".exr":
        raise InputError(str(exr), f"{flag}: the view is written as OpenEXR: give a .exr file name")
    if not exr.parent.is_dir():
        raise InputError(str(exr), f"{flag}: folder {exr.parent} does not exist")
    if not os.access(exr.parent, os.W_OK | os.X_OK):
        raise InputError(str(exr), f"{flag}: folder {exr.parent} is not writable")
    if exr.is_dir():
        raise InputError(str(exr), f"{flag} is a folder, not a file name")
    js = exr.with_suffix(".json")
    if js.exists():
        try:
            ok = json.loads(js.read_text(encoding="utf-8")).get("kind") == "render"
        except (OSError, ValueError, AttributeError):
            ok = False
        if not ok:
            raise InputError(str(js), f"{flag}: the view's manifest would replace this file, which is not a "
                                      f"luxsim render manifest: choose another name")


def _write_image(path: Path, spec, pixels: np.ndarray) -> None:
    """Write an image with OpenImageIO (into a staging folder: no temporary name needed)."""
    import OpenImageIO as oiio
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec) or not out.write_image(pixels) or not out.close():
        raise OSError(f"{path}: cannot write image ({oiio.geterror()})")


def _luminaire_hits(luminaires, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest directly seen luminaire (not a reflecting mesh): index, distance, luminance."""
    n = len(origins)
    lum_idx = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.inf)
    L = np.zeros(n)
    models = [luminaire_model(l) for l in luminaires]
    tris, owner = [], []
    for j, (lum, mdl) in enumerate(zip(luminaires, models)):  # few luminaires
        if mdl.surface_prim is None and len(lum.triangles_m):
            tris.append(lum.triangles_m)
            owner.append(np.full(len(lum.triangles_m), j))
    if tris:
        caster = RayCaster(np.concatenate(tris))
        own = np.concatenate(owner)
        t, d = caster.intersect(origins, dirs)
        hit = t >= 0
        lum_idx[hit], dist[hit] = own[t[hit]], d[hit]
    for j, (lum, mdl) in enumerate(zip(luminaires, models)):  # spheres: analytic intersection
        if mdl.surface_prim is None and not len(lum.triangles_m) and lum.radius_m > 0:
            oc = origins - lum.position_m
            b = np.einsum("ij,ij->i", oc, dirs)
            disc = b * b - (np.einsum("ij,ij->i", oc, oc) - lum.radius_m ** 2)
            tt = -b - np.sqrt(np.maximum(disc, 0.0))
            near = (disc > 0) & (tt > 0) & (tt < dist)
            lum_idx[near], dist[near] = j, tt[near]
    for j in np.unique(lum_idx[lum_idx >= 0]):  # few luminaires; vectorised over their pixels
        sel = np.flatnonzero(lum_idx == j)
        lum, mdl = luminaires[j], models[j]
        I = mdl.intensity_cd(-dirs[sel])
        if len(lum.triangles_m):
            t = lum.triangles_m
            m = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            proj = np.abs(dirs[sel] @ m.T).sum(axis=1)
        else:
            proj = np.full(len(sel), np.pi * lum.radius_m ** 2)
        L[sel] = np.where(proj > 0, I / np.where(proj > 0, proj, 1.0), 0.0)
    return lum_idx, dist, L


def patch_indirect_sigma(results: "Results") -> np.ndarray | None:
    """Form-factor Monte Carlo standard error of each patch's inter-reflected illuminance, lx.

    As for the sensors (:func:`luxsim.error_budget.pooled_half_sigma`): the radiosity is solved
    with each of the two independent half-ray form-factor estimates, the patch's indirect
    illuminance ``(F_h B_h)_i`` is taken from each, and the relative half-difference is pooled
    (root mean square) over each prim's patches; sigma = that relative value x the patch's
    indirect illuminance.  None when the solve had no halves (analytic or hemicube form factors).
    """
    halves = results.internals.get("form_factor_halves") or []
    if len(halves) != 2:
        return None
    from .radiosity import solve_radiosity
    patches = results.internals["patches"]
    rho, E0 = results.internals["rho"], results.internals["direct_lux"]
    method, tol = results.solver.get("method", "auto"), float(results.solver.get("tolerance", 1e-6))
    Ei = []
    for h in halves:  # two solves
        B = solve_radiosity(h.matrix, rho, E0, patches.areas_m2, method=method, tol=tol).radiosity
        Ei.append(np.asarray(h.matrix @ B).sum(axis=1))
    E = (results.internals["irradiance_lux"] - E0).sum(axis=1)
    rel = np.divide(((Ei[0] - Ei[1]) / 2.0) ** 2, E ** 2, out=np.zeros_like(E), where=E > 0)
    k = patches.prim_index
    n = np.bincount(k, minlength=k.max() + 1 if len(k) else 0)
    pooled = np.bincount(k, weights=rel, minlength=len(n)) / np.maximum(n, 1)
    return np.sqrt(pooled[k]) * E


def render_view(results: "Results", camera: Camera, width: int = 320, height: int | None = None, *,
                interpolation: str = "gouraud", shadow_rays: int = 16, seed: int | None = None) -> ViewImage:
    """Ray-trace a view of a solved scene.

    Parameters
    ----------
    results : Results
        From :func:`luxsim.solve` (its ``internals`` hold the scene, patches and solution).
    camera : Camera
    width : int
        Pixels across.
    height : int, optional
        Pixels down (default: ``width`` / the camera's aspect ratio).
    interpolation : str
        ``"gouraud"`` (default) or ``"patch"`` (patch-constant) for the inter-reflected light.
    shadow_rays : int
        Stratified shadow rays per pixel towards each area emitter (penumbrae only).
    seed : int, optional
        Seed of the shadow rays (default: the solve's).

    Returns
    -------
    ViewImage
    """
    if interpolation not in INTERPOLATIONS:
        raise InputError("--interpolation", f"must be one of {', '.join(INTERPOLATIONS)}, got {interpolation!r}")
    if int(width) < 1 or (height is not None and int(height) < 1):
        raise InputError("--width", f"the image needs at least 1 x 1 pixels, got {width} x {height}")
    if int(shadow_rays) < 1:
        raise InputError("--shadow-rays", f"must be >= 1, got {shadow_rays}")
    W = int(width)
    H = int(height) if height is not None else max(1, int(round(W / camera.aspect)))
    scene, patches = results.internals["scene"], results.internals["patches"]
    table = results.patch_table
    rng = stage_rng(results.seed if seed is None else seed, "view")
    origins, dirs = primary_rays(camera, W, H)
    caster = RayCaster(patches.ray_triangles())
    tri, dist = caster.intersect(origins, dirs)
    elements, el_patch = patches.as_elements()  # clusters (docs/clustering.md): the triangle hit
    el = resolve_hits(elements, tri, dirs)
    patch = np.where(el >= 0, el_patch[np.maximum(el, 0)], -1)
    lum_idx, lum_dist, lum_L = _luminaire_hits(scene.luminaires, origins, dirs)
    sees_lum = (lum_idx >= 0) & (lum_dist < dist)
    patch[sees_lum] = -1
    lum_idx[~sees_lum] = -1

    E = np.zeros(len(origins))
    err = np.zeros(len(origins))
    L = np.where(sees_lum, lum_L, 0.0)
    rgb = np.zeros((len(origins), 3))
    _setup, Wspd, refl = spectral_setup(scene, 0.01, bands=1, return_inputs=True)
    hit = np.flatnonzero(patch >= 0)
    if len(hit):
        p = patch[hit]
        eh = el[hit]
        x = origins[hit] + dirs[hit] * dist[hit, None]
        n = elements.normals[eh]
        Ed = np.zeros(len(hit))
        sd = np.zeros(len(hit))
        for s in range(0, len(hit), _PIXEL_CHUNK):  # bounded memory
            e, se = direct_illuminance(x[s:s + _PIXEL_CHUNK], n[s:s + _PIXEL_CHUNK], scene.luminaires, caster, rng,
                                       shadow_rays=int(shadow_rays), return_stderr=True)
            Ed[s:s + _PIXEL_CHUNK] = e.sum(axis=1)
            sd[s:s + _PIXEL_CHUNK] = np.sqrt((se ** 2).sum(axis=1))
        incident = results.internals["irradiance_lux"].sum(axis=1)
        B = results.internals["radiosity_lm_m2"].sum(axis=1)
        E_ind_patch = incident - results.internals["direct_lux"].sum(axis=1)
        shading = vertex_shading(elements)
        bary = barycentric(elements.corners_m[eh], x)
        g = shading.interpolate(shading.vertex_values(E_ind_patch[el_patch]), eh, bary)
        Ei = g if interpolation == "gouraud" else E_ind_patch[p]
        E[hit] = Ed + Ei
        sig_ff = patch_indirect_sigma(results)
        sig = np.sqrt(sd ** 2 + (sig_ff[p] ** 2 if sig_ff is not None else 0.0))
        err[hit] = interpolation_error(g, E_ind_patch[p]) + Z95 * sig
        rho_mat = np.array([m.reflectance for m in scene.materials])[patches.material_index]
        rho = np.where(incident > 0, B / np.where(incident > 0, incident, 1.0), rho_mat)
        emitted = np.maximum(np.asarray(table["exitance_lm_m2"], dtype=np.float64) - B, 0.0)
        L[hit] = (rho[p] * E[hit] + emitted[p]) / np.pi
        colour = patch_colour(Wspd, refl, patches, results.internals.get("patch_textures"))
        rgb[hit] = L[hit, None] * colour[p]
    for j in np.unique(lum_idx[lum_idx >= 0]):  # few luminaires
        lum = scene.luminaires[j]
        spd = to_reference_grid(lum.spectrum if lum.spectrum is not None else d65())
        rgb[lum_idx == j] = lum_L[lum_idx == j, None] * rgb_per_luminance(spd)
    note = ("illuminance_error = |Gouraud - patch-constant| of the inter-reflected light (estimated) + 1.96 sigma "
            "of the direct light's shadow rays and of the patch solution's form factors (sampled); the patch-size "
            "error of the patch solution is not included")
    return ViewImage(rgb=rgb.reshape(H, W, 3), luminance_cd_m2=L.reshape(H, W), illuminance_lux=E.reshape(H, W),
                     illuminance_error_lux=err.reshape(H, W), patch=patch.reshape(H, W),
                     luminaire=lum_idx.reshape(H, W), camera=camera, interpolation=interpolation, note=note)
