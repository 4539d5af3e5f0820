"""USD stage -> :class:`luxsim.scene.Scene`.  The only reader that imports ``pxr``.

Conventions understood (documented in README "USD conventions" and ``schemas/usd-attributes.md``):

* ``metersPerUnit`` scales every length to metres; ``upAxis`` sets ``Scene.up`` (the frame itself
  is kept: results are reported in the stage's world axes, in metres).
* Geometry: ``UsdGeom.Mesh`` (any polygons, concave ones ear-clipped, ``holeIndices`` faces
  dropped, ``orientation`` honoured, ``doubleSided``) and ``UsdGeom.Cube``; instance proxies and
  ``PointInstancer`` instances; invisible prims and prims whose purpose is not read (default: ``proxy``
  and ``guide``) skipped; other gprims skipped
  with a warning naming them.
* Materials: ``luxsim:reflectance`` (grey) or ``luxsim:reflectance:wavelengths/values`` (spectral) on
  the prim or its bound material (prim wins), else the surface shader's diffuse colour
  (UsdPreviewSurface / MaterialX, textures averaged over the prim: :mod:`luxsim.usd.materials`).
* Luminaires: Rect/Disk/Sphere/Cylinder lights and meshes with ``MeshLightAPI``; flux from
  ``luxsim:luminousFlux`` (lm) when authored, else from the UsdLux luminance; UsdLux ShapingAPI
  (:mod:`luxsim.usd.shaping_attrs`); ``luxsim:reflectance`` (grey, default 0) of the luminous
  opening (``docs/luminaire-openings.md``); a mesh light without material or ``luxsim:reflectance``
  is black.
* Variant selections and the time code: :mod:`luxsim.usd.stage_options`.
* Grids: ``UsdGeom.Points`` with ``luxsim:sensor = true``; observers: ``luxsim:observer = true``;
  maintenance factors, requirements, cylindrical requests: :mod:`luxsim.usd.metrics_attrs`.
"""

from __future__ import annotations

import contextvars
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..scene import Luminaire, Material, Scene, SensorGrid, Spectrum, Surfaces
from ..sampling import triangle_areas
from .metrics_attrs import (grid_cylindrical, grid_requirement, light_maintenance_factor, observer_set,
                            stage_maintenance_factor)
from .checks import check_light_attributes, check_transform, up_axis
from .triangulate import triangulate_faces

__all__ = ["read_stage"]

_DEFAULT_GREY = 0.5
_DISK_SEGMENTS = 64
_CYLINDER_SEGMENTS = 48


def _pxr():
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade  # noqa: F401
    return Usd, UsdGeom, UsdLux, UsdShade, Sdf, Gf


#: The time code attributes are read at (set by read_stage; ``stage_options.resolve_time``).
_TIME: contextvars.ContextVar = contextvars.ContextVar("luxsim_read_time", default=None)


def _t():
    """The Usd.TimeCode of the current read (Default outside read_stage)."""
    t = _TIME.get()
    if t is None:
        from pxr import Usd
        return Usd.TimeCode.Default()
    return t


def _composition_errors(stage, where: str) -> None:
    """Raise for the first composition error USD met: a missing or unreadable sublayer,
    reference or payload, a sublayer cycle, ... (luxsim's own check; USD itself only warns)."""
    errors = list(stage.GetCompositionErrors()) if hasattr(stage, "GetCompositionErrors") else []
    if errors:
        first = errors[0]
        site = str(getattr(first, "rootSite", "")).rsplit("<", 1)
        prim = "<" + site[1] if len(site) == 2 else ""
        more = f" (and {len(errors) - 1} more composition error(s))" if len(errors) > 1 else ""
        raise InputError(f"{where} {prim}".strip(), f"composition error: {str(first).strip()}{more}")


class _CapturedStderr:
    """Capture what C++ code writes to file descriptor 2 (USD's own warnings) while open."""

    def __enter__(self) -> "_CapturedStderr":
        import tempfile
        self._tmp = tempfile.TemporaryFile(mode="w+b")
        self._saved = os.dup(2)
        os.dup2(self._tmp.fileno(), 2)
        self.text = ""
        return self

    def __exit__(self, *exc) -> None:
        os.dup2(self._saved, 2)
        os.close(self._saved)
        self._tmp.seek(0)
        self.text = self._tmp.read().decode("utf-8", "replace")
        self._tmp.close()


def _open(path_or_stage):
    Usd, *_ = _pxr()
    if not isinstance(path_or_stage, (str, os.PathLike)):
        where = str(path_or_stage.GetRootLayer().identifier)
        _composition_errors(path_or_stage, where)
        return path_or_stage, where
    path = os.fspath(path_or_stage)
    if not os.path.exists(path):
        raise InputError(path, "file not found")
    if os.path.isdir(path):
        raise InputError(path, "is a directory, not a USD file")
    try:
        with _CapturedStderr():  # USD's warnings: luxsim reports the composition errors itself
            stage = Usd.Stage.Open(path, Usd.Stage.LoadAll)  # payloads are loaded
    except Exception as exc:  # pxr raises Tf.ErrorException with a multi-line message
        first = str(exc).strip().splitlines()
        raise InputError(path, "not a readable USD file (" + (first[-1].strip() if first else "open failed") + ")") from None
    if stage is None:
        raise InputError(path, "not a readable USD file")
    _composition_errors(stage, path)
    return stage, path


@dataclass
class _Builder:
    """Accumulates the Scene while the stage is traversed."""

    mpu: float
    where: str
    verts: list = field(default_factory=list)
    tris: list = field(default_factory=list)
    mats: list = field(default_factory=list)
    prims: list = field(default_factory=list)
    two: list = field(default_factory=list)
    uvs: list = field(default_factory=list)
    prim_paths: list = field(default_factory=list)
    materials: list = field(default_factory=list)
    material_keys: dict = field(default_factory=dict)
    luminaires: list = field(default_factory=list)
    up: "np.ndarray | None" = None
    grids: list = field(default_factory=list)
    observers: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    unbound: list = field(default_factory=list)
    skipped: dict = field(default_factory=dict)
    n_verts: int = 0

    def add_triangles(self, path: str, points_m: np.ndarray, tri: np.ndarray, material: int, two_sided: bool,
                      uv: np.ndarray | None = None):
        if len(tri) == 0:
            return
        self.uvs.append(uv)
        self.prim_paths.append(path)
        self.verts.append(points_m)
        self.tris.append(tri + self.n_verts)
        self.n_verts += len(points_m)
        self.mats.append(np.full(len(tri), material))
        self.prims.append(np.full(len(tri), len(self.prim_paths) - 1))
        self.two.append(np.full(len(tri), two_sided))

    def material_index(self, key, factory) -> int:
        if key not in self.material_keys:
            self.material_keys[key] = len(self.materials)
            self.materials.append(factory())
        return self.material_keys[key]

    def surfaces(self) -> Surfaces:
        if not self.tris:
            return Surfaces.empty()
        start = np.concatenate([[0], np.cumsum([len(v) for v in self.verts])]).astype(np.int64)
        uv = None
        if any(u is not None for u in self.uvs):  # texture coordinates per corner (per-patch texture lookup)
            uv = np.concatenate([u if u is not None else np.full((len(t), 3, 2), np.nan)
                                 for u, t in zip(self.uvs, self.tris)])
        return Surfaces(np.concatenate(self.verts), np.concatenate(self.tris), np.concatenate(self.mats),
                        np.concatenate(self.prims), self.prim_paths, np.concatenate(self.two), start, uv=uv)


# ---------------------------------------------------------------------------------------- utils
def _mat4(m) -> np.ndarray:
    return np.array(m, dtype=np.float64).reshape(4, 4)


def _apply(points: np.ndarray, M: np.ndarray, mpu: float) -> np.ndarray:
    """Row-vector USD convention: p_world = [p, 1] M, then scaled to metres."""
    return (points @ M[:3, :3] + M[3, :3]) * mpu


def _attr(prim, name, default=None):
    a = prim.GetAttribute(name)
    if a and a.HasAuthoredValue():
        v = a.Get(_t())
        return default if v is None else v
    return default


def _attr_any(prim, names, default=None):
    for n in names:
        v = _attr(prim, n)
        if v is not None:
            return v
    return default


def _finite_points(path: str, pts: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(pts)):
        bad = int((~np.isfinite(pts)).any(axis=1).sum())
        raise InputError(path, f"{bad} point(s) are NaN or infinite")
    return pts


# ------------------------------------------------------------------------------------ materials
def _check_reflectance(where: str, values, what="luxsim:reflectance") -> None:
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v < 0) or np.any(v > 1):
        raise InputError(where, f"{what} must be within [0, 1], got {np.round(np.atleast_1d(v), 4).tolist()[:8]}")


def _spectral(prim, base: str):
    wl = _attr(prim, f"{base}:wavelengths")
    vals = _attr(prim, f"{base}:values")
    if wl is None and vals is None:
        return None
    where = str(prim.GetPath())
    wl = np.asarray(wl if wl is not None else [], dtype=np.float64)
    vals = np.asarray(vals if vals is not None else [], dtype=np.float64)
    if len(wl) != len(vals) or len(wl) < 1:
        raise InputError(where, f"{base}:wavelengths and {base}:values must have the same non-zero length "
                                f"({len(wl)} vs {len(vals)})")
    if not np.all(np.isfinite(wl)) or np.any(np.diff(wl) <= 0):
        raise InputError(where, f"{base}:wavelengths must be finite and strictly increasing")
    return Spectrum(wl, vals, where)


def _luminous_mean(spec: Spectrum) -> float:
    """V(lambda)-weighted mean of a reflectance spectrum under an equal-energy illuminant."""
    from .. import spectral
    return spectral.luminous_reflectance(spec)


def _preview_surface_colour(material, builder: _Builder, prim=None, M=None, texture_out=None):
    """Diffuse reflectance of the material's surface shader, and whether it is per prim
    (UsdPreviewSurface / MaterialX, textures averaged through the prim's UVs):
    :mod:`luxsim.usd.materials`."""
    from .materials import surface_colour
    return surface_colour(material, prim, M, builder.mpu, _t(), builder.warnings, texture_out)


def _material_for(prim, builder: _Builder, M: np.ndarray | None = None) -> int:
    _, _, _, UsdShade, _, _ = _pxr()
    path = str(prim.GetPath())
    grey = _attr(prim, "luxsim:reflectance")
    spec = _spectral(prim, "luxsim:reflectance")
    owner = path
    material = None
    if grey is None and spec is None:
        material, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        if material:
            mprim = material.GetPrim()
            owner = str(mprim.GetPath())
            grey = _attr(mprim, "luxsim:reflectance")
            spec = _spectral(mprim, "luxsim:reflectance")
        else:
            material = None
    if spec is not None:
        _check_reflectance(owner, spec.values, "luxsim:reflectance:values")
        key = ("spec", owner)
        return builder.material_index(key, lambda: Material(owner, _luminous_mean(spec), spec))
    if grey is not None:
        _check_reflectance(owner, grey)
        key = ("grey", owner, float(grey))
        return builder.material_index(key, lambda: Material(owner, float(grey), None))
    if material is not None:
        tex: list = []
        rgb, per_prim = _preview_surface_colour(material, builder, prim, M, tex)
        if rgb is not None:
            _check_reflectance(owner, rgb, "the surface shader's diffuse colour")
            key = ("rgb", owner, path) if per_prim else ("rgb", owner)
            i = builder.material_index(key, lambda: _rgb_material(owner, rgb))
            if tex:  # for the per-patch texture lookup (luxsim/patch_textures.py)
                if isinstance(tex[0], str):
                    builder.materials[i].texture_note = builder.materials[i].texture_note or tex[0]
                elif per_prim:
                    builder.materials[i].texture = tex[0]
            return i
    builder.unbound.append(path)
    return builder.material_index(("default",), lambda: Material("<default grey 0.5>", _DEFAULT_GREY, None))


def _rgb_material(owner: str, rgb) -> Material:
    from .. import spectral
    r, g, b = (float(x) for x in rgb)
    if r == g == b:
        return Material(owner, r, None)
    spec = spectral.reflectance_from_rgb((r, g, b))
    return Material(owner, spectral.luminous_reflectance(spec), spec)


# ------------------------------------------------------------------------------------ geometry
def _mesh_triangles(prim, M: np.ndarray, builder: _Builder):
    _, UsdGeom, *_ = _pxr()
    mesh = UsdGeom.Mesh(prim)
    path = str(prim.GetPath())
    pts = mesh.GetPointsAttr().Get(_t())
    counts = mesh.GetFaceVertexCountsAttr().Get(_t())
    idx = mesh.GetFaceVertexIndicesAttr().Get(_t())
    if pts is None or counts is None or idx is None or len(pts) == 0:
        builder.warnings.append(f"{path}: mesh without points or faces, skipped")
        return None
    pts = _finite_points(path, np.asarray(pts, dtype=np.float64).reshape(-1, 3))
    counts = np.asarray(counts, dtype=np.int64)
    idx = np.asarray(idx, dtype=np.int64)
    if counts.sum() != len(idx) or (len(idx) and (idx.min() < 0 or idx.max() >= len(pts))) or np.any(counts < 3):
        raise InputError(path, "faceVertexCounts/faceVertexIndices are inconsistent with points")
    holes = np.asarray(mesh.GetHoleIndicesAttr().Get(_t()) or [], dtype=np.int64)
    if len(holes) and (holes.min() < 0 or holes.max() >= len(counts)):
        raise InputError(f"{path}.holeIndices", f"face index {int(holes.max() if holes.max() >= len(counts) else holes.min())} "
                                                f"out of range: the mesh has {len(counts)} faces")
    world = _finite_points(path, _apply(pts, M, builder.mpu))
    # triangulated in face-vertex positions (the same triangles: same corners in the same order),
    # so face-varying data (texture coordinates) follows each corner
    tri_fv = triangulate_faces(world[idx], counts, np.arange(len(idx)), holes)
    left = mesh.GetOrientationAttr().Get(_t()) == UsdGeom.Tokens.leftHanded
    # a transform with negative determinant mirrors the winding as well
    if left != (np.linalg.det(M[:3, :3]) < 0):
        tri_fv = tri_fv[:, ::-1]
    two = bool(mesh.GetDoubleSidedAttr().Get(_t()))
    return world, idx[tri_fv], two, tri_fv


def _corner_uv(prim, material: Material, tri_fv: np.ndarray) -> np.ndarray | None:
    """Texture coordinates (T, 3, 2) of the triangles' corners when the material's texture is
    looked up per patch (:mod:`luxsim.usd.texcoords`), else None."""
    if material.texture is None:
        return None
    from .texcoords import face_varying_uv
    fv_uv, _ = face_varying_uv(prim, material.texture.primvar, _t())
    return None if fv_uv is None else fv_uv[tri_fv]


def _cube_triangles(prim, M: np.ndarray, builder: _Builder):
    _, UsdGeom, *_ = _pxr()
    size = float(UsdGeom.Cube(prim).GetSizeAttr().Get(_t()) or 2.0)
    h = size / 2
    c = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    # faces outward, counter-clockwise seen from outside
    quads = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    world = _apply(c, M, builder.mpu)
    if np.linalg.det(M[:3, :3]) < 0:
        tri = tri[:, ::-1]
    return world, tri, bool(UsdGeom.Gprim(prim).GetDoubleSidedAttr().Get(_t()))


# ------------------------------------------------------------------------------------ lights
def _light_flux(prim, kind: str, area_m2: float, builder: _Builder) -> float:
    path = str(prim.GetPath())
    flux = _attr(prim, "luxsim:luminousFlux")
    if flux is not None:
        flux = float(flux)
        if not math.isfinite(flux) or flux < 0:
            raise InputError(path, f"luxsim:luminousFlux must be a finite number >= 0 lm, got {flux}")
        return flux
    intensity = float(_attr_any(prim, ["inputs:intensity", "intensity"], 1.0))
    exposure = float(_attr_any(prim, ["inputs:exposure", "exposure"], 0.0))
    normalize = bool(_attr_any(prim, ["inputs:normalize", "normalize"], False))
    color = np.asarray(_attr_any(prim, ["inputs:color", "color"], (1.0, 1.0, 1.0)), dtype=np.float64)
    if not (math.isfinite(intensity) and math.isfinite(exposure)) or intensity < 0:
        raise InputError(path, f"inputs:intensity must be finite and >= 0, got {intensity}")
    luminance = intensity * 2.0 ** exposure  # nits
    luminance *= float(0.2126 * color[0] + 0.7152 * color[1] + 0.0722 * color[2])  # luminance of the tint
    if normalize and area_m2 > 0:
        luminance /= area_m2
    builder.warnings.append(f"{path}: no luxsim:luminousFlux; flux derived from UsdLux luminance "
                            f"{luminance:.6g} cd/m^2 over {area_m2:.6g} m^2 (Phi = pi L A)")
    return math.pi * luminance * area_m2


def _frame(M: np.ndarray) -> np.ndarray:
    """Unit local axes (columns) of a USD row-vector matrix."""
    axes = M[:3, :3].T.copy()  # column j = image of local axis j
    return axes / np.linalg.norm(axes, axis=0, keepdims=True)


def _light(prim, M: np.ndarray, builder: _Builder, mesh_world=None):
    Usd, UsdGeom, UsdLux, *_ = _pxr()
    path = str(prim.GetPath())
    check_light_attributes(prim, builder.warnings)
    mpu = builder.mpu
    origin = _apply(np.zeros((1, 3)), M, mpu)[0]
    frame = _frame(M)
    kind, tris, radius = None, np.zeros((0, 3, 3)), 0.0
    if mesh_world is not None:
        world, tri, two = mesh_world
        kind, tris = "mesh", world[tri]
    elif prim.IsA(UsdLux.RectLight):
        w = float(_attr_any(prim, ["inputs:width", "width"], 1.0))
        h = float(_attr_any(prim, ["inputs:height", "height"], 1.0))
        q = np.array([[-w / 2, -h / 2, 0], [-w / 2, h / 2, 0], [w / 2, h / 2, 0], [w / 2, -h / 2, 0]])
        # counter-clockwise about local -Z (the emitting direction)
        qw = _apply(q, M, mpu)
        kind, tris = "rect", np.stack([qw[[0, 1, 2]], qw[[0, 2, 3]]])
    elif prim.IsA(UsdLux.DiskLight):
        r = float(_attr_any(prim, ["inputs:radius", "radius"], 0.5))
        n = _DISK_SEGMENTS
        r_eq = r * math.sqrt(2 * math.pi / (n * math.sin(2 * math.pi / n)))  # polygon of equal area
        a = -2 * np.pi * np.arange(n) / n  # clockwise about +Z = counter-clockwise about -Z
        ring = np.stack([r_eq * np.cos(a), r_eq * np.sin(a), np.zeros(n)], 1)
        rw = _apply(np.vstack([np.zeros((1, 3)), ring]), M, mpu)
        kind = "disk"
        tris = np.stack([np.repeat(rw[:1], n, 0), rw[1:], np.roll(rw[1:], -1, 0)], 1)
    elif prim.IsA(UsdLux.SphereLight):
        r = float(_attr_any(prim, ["inputs:radius", "radius"], 0.5))
        scale = float(np.cbrt(abs(np.linalg.det(M[:3, :3])))) * mpu
        radius = r * scale
        point = bool(_attr_any(prim, ["treatAsPoint"], False))
        kind = "point" if point or radius == 0 else "sphere"
    elif prim.IsA(UsdLux.CylinderLight):
        length = float(_attr_any(prim, ["inputs:length", "length"], 1.0))
        r = float(_attr_any(prim, ["inputs:radius", "radius"], 0.5))
        n = _CYLINDER_SEGMENTS
        r_eq = r * math.pi / (n * math.sin(math.pi / n))  # prism of equal lateral area (perimeter)
        a = 2 * np.pi * np.arange(n) / n
        ring = np.stack([np.zeros(n), r_eq * np.cos(a), r_eq * np.sin(a)], 1)  # axis along local X
        x0 = ring + [-length / 2, 0, 0]
        x1 = ring + [length / 2, 0, 0]
        k = np.arange(n)
        k1 = np.roll(k, -1)
        # outward normals: (x1[k]-x0[k]) x (x0[k1]-x0[k]) points outward for this ordering
        t1 = np.stack([x0[k], x0[k1], x1[k1]], 1)
        t2 = np.stack([x0[k], x1[k1], x1[k]], 1)
        loc = np.concatenate([t1, t2])
        kind, tris = "cylinder", _apply(loc.reshape(-1, 3), M, mpu).reshape(-1, 3, 3)
    else:
        builder.skipped.setdefault(prim.GetTypeName(), []).append(path)
        return
    if kind in ("point", "sphere"):
        area = 4 * math.pi * radius ** 2
        if kind == "point" and radius == 0:
            area = 1.0  # normalize-like: Phi = pi L for a true point without a radius
    else:
        area = float(triangle_areas(tris).sum())
        if mesh_world is not None and mesh_world[2]:
            area *= 2.0  # a doubleSided mesh light emits its luminance from both faces
    flux = _light_flux(prim, kind, area, builder)
    web, flux = _photometry(prim, kind, area, flux, builder)
    if web is not None and getattr(web, "tilt", None) is not None and builder.up is not None:
        flux = _lamp_tilt(prim, web, frame, flux, builder)
    if web is not None and len(tris) == 0 and kind in ("point", "sphere") and max(web.opening_m[:2]) > 0:
        tris = _opening_triangles(web, M, mpu)
    from .shaping_attrs import shape_light, unsupported_light_inputs
    web, flux = shape_light(prim, _attr, kind, web, flux, _attr(prim, "luxsim:luminousFlux") is not None,
                            builder.warnings)  # UsdLux ShapingAPI cone / softness / focus
    unsupported_light_inputs(prim, _attr, builder.warnings)
    spectrum = _light_spectrum(prim, builder)
    rho = _attr(prim, "luxsim:reflectance", 0.0)  # of the luminous opening (luminaires/openings.py)
    try:
        rho = float(rho)
    except (TypeError, ValueError):
        raise InputError(path, f"luxsim:reflectance must be a number within [0, 1], got {rho!r}") from None
    _check_reflectance(path, rho)
    builder.luminaires.append(Luminaire(path=path, kind=kind, flux_lm=flux, position_m=origin, frame=frame,
                                        triangles_m=tris, radius_m=radius, distribution=web,
                                        spectrum=spectrum, maintenance_factor=light_maintenance_factor(prim),
                                        two_sided=two if mesh_world is not None else False, reflectance=rho))


def _asset_path(prim, names) -> str | None:
    """Resolved file path of the first authored asset attribute in ``names``."""
    for name in names:
        a = prim.GetAttribute(name)
        if not a or not a.HasAuthoredValue():
            continue
        v = a.Get(_t())
        if v is None:
            continue
        raw = getattr(v, "path", str(v))
        if not raw:
            continue
        resolved = getattr(v, "resolvedPath", "") or ""
        if resolved and os.path.exists(resolved):
            return resolved
        stack = a.GetPropertyStack()
        layer = stack[0].layer if stack else prim.GetStage().GetRootLayer()
        cand = layer.ComputeAbsolutePath(raw) if layer else raw
        if not os.path.exists(cand):
            raise InputError(str(prim.GetPath()), f"{name}: photometry file not found: {raw} (looked for {cand})")
        return cand
    return None


def _photometry(prim, kind: str, area_m2: float, flux: float, builder: _Builder):
    """Photometric web of a light, and the light's flux with it (lm).

    ``luxsim:photometry = "absolute"`` (default with a file): the file's candela are the source and
    ``intensity * 2^exposure`` only dims them.  ``"usd"``: the UsdLux luminance sets the flux
    (pi L A) and the profile only shapes it; with ``shaping:ies:normalize`` off the profile also
    attenuates by (web flux) / (pi * web peak), i.e. relative to a Lambertian of the same peak.
    ``luxsim:luminousFlux`` stays authoritative in both modes.
    """
    path = str(prim.GetPath())
    f = _asset_path(prim, ["luxsim:photometry:file", "shaping:ies:file", "inputs:shaping:ies:file"])
    if f is None:
        return None, flux
    from ..photometry import read_photometry
    web = read_photometry(f)
    builder.warnings.extend(f"{path}: {w}" for w in getattr(web, "warnings", []))
    if kind == "mesh":
        builder.warnings.append(f"{path}: photometric file on a mesh light is ignored (Lambertian mesh emitter)")
        return None, flux
    mode = str(_attr(prim, "luxsim:photometry", "absolute"))
    if mode not in ("absolute", "usd"):
        raise InputError(path, f'luxsim:photometry must be "absolute" or "usd", got "{mode}"')
    from .shaping_attrs import angle_scale
    web = angle_scale(prim, _attr, web, builder.warnings)  # UsdLux ies:angleScale re-samples the web
    if mode == "absolute" and bool(_attr_any(prim, ["shaping:ies:normalize", "inputs:shaping:ies:normalize"], False)):
        builder.warnings.append(f'{path}: inputs:shaping:ies:normalize is not applied with luxsim:photometry = '
                                f'"absolute" (the file\'s candela are the source)')
    if _attr(prim, "luxsim:luminousFlux") is not None:
        return web, flux
    if web.flux_lm <= 0:
        raise InputError(f, "the photometric table integrates to 0 lm")
    if mode == "absolute":
        intensity = float(_attr_any(prim, ["inputs:intensity", "intensity"], 1.0))
        exposure = float(_attr_any(prim, ["inputs:exposure", "exposure"], 0.0))
        # the warning _light_flux added about UsdLux luminance does not apply in absolute mode
        if builder.warnings and builder.warnings[-1].startswith(f"{path}: no luxsim:luminousFlux"):
            builder.warnings.pop()
        return web, web.flux_lm * intensity * 2.0 ** exposure
    normalize = bool(_attr_any(prim, ["shaping:ies:normalize", "inputs:shaping:ies:normalize"], False))
    if not normalize:
        flux *= web.flux_lm / (math.pi * web.peak_cd)
    return web, flux


def _lamp_tilt(prim, web, frame: np.ndarray, flux: float, builder: _Builder) -> float:
    """The flux with the IES lamp-tilt multiplier of the mounted light (:mod:`luxsim.usd.tilt`)."""
    from .tilt import tilt_angle_deg, tilt_multiplier
    path = str(prim.GetPath())
    angle = tilt_angle_deg(frame, builder.up)
    m = tilt_multiplier(web.tilt, angle)
    if _attr(prim, "luxsim:luminousFlux") is not None or str(_attr(prim, "luxsim:photometry", "absolute")) != "absolute":
        builder.warnings.append(f"{path}: IES TILT multiplier {m:.4g} at {angle:.1f} deg not applied "
                                "(luxsim:luminousFlux authored, or luxsim:photometry = \"usd\")")
        return flux
    if m != 1.0:
        builder.warnings.append(f"{path}: IES TILT applied: tilted {angle:.1f} deg from the photometered position, "
                                f"candela x {m:.4g}")
    return flux * m


def _opening_triangles(web, M: np.ndarray, mpu: float) -> np.ndarray:
    """The luminous opening of a photometric web (length along local X, width along Y), world m."""
    w, l = web.opening_m[0] / mpu, web.opening_m[1] / mpu
    w = w or l
    l = l or w
    q = np.array([[-l / 2, -w / 2, 0], [-l / 2, w / 2, 0], [l / 2, w / 2, 0], [l / 2, -w / 2, 0]])
    qw = _apply(q, M, mpu)
    return np.stack([qw[[0, 1, 2]], qw[[0, 2, 3]]])


def _light_spectrum(prim, builder: _Builder) -> Spectrum | None:
    """Relative SPD of a light: explicit samples, a named CIE illuminant, a colour temperature,
    else None (= CIE D65, the UsdLux default).  ``inputs:color`` tints a named illuminant, a colour
    temperature or the default; explicit ``luxsim:spectrum:values`` are the complete SPD and are not
    tinted (``inputs:color`` is then the viewers' RGB of it)."""
    from .. import spectral
    path = str(prim.GetPath())
    spec = _spectral(prim, "luxsim:spectrum")
    explicit = spec is not None
    if spec is not None:
        if np.any(spec.values < 0) or not np.any(spec.values > 0):
            raise InputError(path, "luxsim:spectrum:values must be >= 0 and not all zero")
    if spec is None:
        name = _attr(prim, "luxsim:spectrum")
        if name is not None:
            try:
                spec = spectral.named_illuminant(str(name))
            except InputError as err:
                raise InputError(path, f"luxsim:spectrum = \"{name}\": {err.what}") from None
    if spec is None and bool(_attr_any(prim, ["inputs:enableColorTemperature", "enableColorTemperature"], False)):
        T = float(_attr_any(prim, ["inputs:colorTemperature", "colorTemperature"], 6500.0))
        try:
            spec = spectral.blackbody(T)
        except InputError as err:
            raise InputError(path, f"inputs:colorTemperature: {err.what}") from None
    color = _attr_any(prim, ["inputs:color", "color"])
    if color is not None and tuple(float(c) for c in color) != (1.0, 1.0, 1.0):
        # luxsim:spectrum:values is the complete SPD (as luxsim:reflectance:values is the complete
        # reflectance): inputs:color is then the viewers' RGB of it, not a filter on top of it
        if not explicit:
            spec = spectral.tint(spec if spec is not None else spectral.d65(), tuple(float(c) for c in color))
    return spec


# ------------------------------------------------------------------------------------ grids
def _grid(prim, M: np.ndarray, builder: _Builder, up: np.ndarray):
    _, UsdGeom, *_ = _pxr()
    path = str(prim.GetPath())
    pts = UsdGeom.Points(prim).GetPointsAttr().Get(_t())
    if pts is None or len(pts) == 0:
        builder.warnings.append(f"{path}: luxsim:sensor grid without points, skipped")
        return
    pts = _finite_points(path, np.asarray(pts, dtype=np.float64).reshape(-1, 3))
    world = _apply(pts, M, builder.mpu)
    nrm = UsdGeom.PointBased(prim).GetNormalsAttr().Get(_t())
    if nrm is not None and len(nrm) in (1, len(pts)):
        n = np.asarray(nrm, dtype=np.float64).reshape(-1, 3)
        n = n @ np.linalg.inv(M[:3, :3]).T  # normals transform by the inverse transpose
    else:
        if nrm is not None and len(nrm):
            builder.warnings.append(f"{path}: {len(nrm)} normals for {len(pts)} points; using the up axis")
        n = up[None]
    ln = np.linalg.norm(n, axis=1)
    if not np.all(np.isfinite(ln)) or np.any(ln == 0):
        raise InputError(path, "sensor normals must be finite and non-zero")
    builder.grids.append(SensorGrid(path, world, n, requirement=grid_requirement(prim),
                                    cylindrical=grid_cylindrical(prim, M, up)))


# ------------------------------------------------------------------------------------ traversal
#: What a final render shows (UsdGeom purposes): ``proxy`` and ``guide`` prims are not lit.
RENDER_PURPOSES = ("default", "render")


def read_stage(path_or_stage: "str | os.PathLike | object",
               purposes: "tuple[str, ...] | list[str]" = RENDER_PURPOSES, *,
               variants: "tuple[str, ...] | list[str]" = (), time: "float | str | None" = None) -> Scene:
    """Read a USD stage into a Scene (SI units, stage world frame in metres).

    Parameters
    ----------
    path_or_stage : str, os.PathLike or pxr.Usd.Stage
    purposes : sequence of str
        UsdGeom purposes whose prims are read (default ``default`` and ``render``: what a final
        render shows; a ``proxy`` twin would shade and reflect beside its render twin).
    variants : sequence of str
        Variant selections ``SET=NAME`` (every prim with that set) or ``/Prim:SET=NAME``,
        applied in order on the stage's session layer before reading
        (:mod:`luxsim.usd.stage_options`).
    time : float, str or None
        Time code to read at; None: the stage's start time code if it authors a range, else
        ``Usd.TimeCode.Default()``; ``"default"``, ``"start"``, ``"end"`` or a number.

    Returns
    -------
    Scene

    Raises
    ------
    InputError
        Missing/unreadable file, no geometry, NaN points, invalid reflectance, ... ; the message
        names the file or prim.
    """
    Usd, UsdGeom, UsdLux, UsdShade, Sdf, Gf = _pxr()
    known = {"default", "render", "proxy", "guide"}
    bad = [p for p in purposes if p not in known]
    if bad or not purposes:
        raise InputError("--purpose", f"unknown purpose(s) {bad or '(none)'}; choose from {sorted(known)}")
    stage, where = _open(path_or_stage)
    from .stage_options import apply_variants, resolve_time
    variant_notes = apply_variants(stage, variants)
    if variant_notes:
        _composition_errors(stage, where)  # a selected variant may reference a missing file
    token = _TIME.set(resolve_time(stage, time))
    try:
        scene = _read(stage, where, purposes)
    finally:
        _TIME.reset(token)
    scene.warnings[:0] = variant_notes
    return scene


def _read(stage, where: str, purposes) -> Scene:
    Usd, UsdGeom, UsdLux, UsdShade, Sdf, Gf = _pxr()
    mpu = float(UsdGeom.GetStageMetersPerUnit(stage))
    if not math.isfinite(mpu) or mpu <= 0:
        raise InputError(where, f"metersPerUnit must be > 0, got {mpu}")
    b = _Builder(mpu=mpu, where=where)
    up = up_axis(UsdGeom.GetStageUpAxis(stage), where, b.warnings)
    b.up = np.asarray(up, dtype=np.float64)
    cache = UsdGeom.XformCache(_t())
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    it = iter(Usd.PrimRange(stage.GetPseudoRoot(), predicate))
    for prim in it:
        if prim.IsPseudoRoot():
            continue
        if prim.HasAttribute("luxsim:baked"):  # luxsim's own result layer (luxsim.usd.bake)
            raise InputError(f"{where}: {prim.GetPath()}", "holds luxsim results (a result layer is composed in): "
                             "solve the stage without it (the layer's sublayer)")
        img = UsdGeom.Imageable(prim)
        if img:
            if img.ComputeVisibility(_t()) == UsdGeom.Tokens.invisible or str(img.ComputePurpose()) not in purposes:
                it.PruneChildren()
                continue
        if prim.IsA(UsdGeom.PointInstancer):
            _instancer(prim, cache, b, up)
            it.PruneChildren()
            continue
        _prim(prim, _mat4(cache.GetLocalToWorldTransform(prim)), b, up)
    for typ, paths in sorted(b.skipped.items()):
        b.warnings.append(f"skipped {len(paths)} unsupported {typ} prim(s): {', '.join(paths[:10])}"
                          + (" ..." if len(paths) > 10 else ""))
    if b.unbound:
        b.warnings.append(f"no material on {len(b.unbound)} prim(s), using grey reflectance {_DEFAULT_GREY}: "
                          + ", ".join(b.unbound[:10]) + (" ..." if len(b.unbound) > 10 else ""))
    surfaces = b.surfaces()
    if surfaces.n_triangles == 0:
        raise InputError(where, "no geometry: the stage has no visible UsdGeom.Mesh or UsdGeom.Cube prims")
    if not b.luminaires:
        b.warnings.append("the stage has no luminaires: every illuminance is 0 lx")
    mf, mf_source = stage_maintenance_factor(stage, {l.path for l in b.luminaires})
    return Scene(surfaces, b.materials, b.luminaires, b.grids, up=up, source=where, warnings=b.warnings,
                 observers=b.observers, maintenance_factor=mf, maintenance_factor_source=mf_source)


def _prim(prim, M: np.ndarray, b: _Builder, up: np.ndarray, path_override: str | None = None) -> None:
    Usd, UsdGeom, UsdLux, *_ = _pxr()
    path = path_override or str(prim.GetPath())
    surface = prim.IsA(UsdGeom.Mesh) or prim.IsA(UsdGeom.Cube)
    light = prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase)
    grid = prim.IsA(UsdGeom.Points) and bool(_attr(prim, "luxsim:sensor", False))
    if (surface or light or grid) and not check_transform(path, M, b.warnings, fatal=not surface):
        return
    if prim.IsA(UsdGeom.Mesh):
        got = _mesh_triangles(prim, M, b)
        if got is None:
            return
        world, tri, two, tri_fv = got
        m = _material_for(prim, b, M)
        if prim.HasAPI(UsdLux.MeshLightAPI) and b.unbound and b.unbound[-1] == path:
            b.unbound.pop()  # an emissive mesh without a material is a black opening, like every light
            m = b.material_index(("light-black",), lambda: Material("<light opening, default black>", 0.0, None))
        b.add_triangles(path, world, tri, m, two, _corner_uv(prim, b.materials[m], tri_fv))
        if prim.HasAPI(UsdLux.MeshLightAPI):
            _light(prim, M, b, mesh_world=(world, tri, two))
        return
    if prim.IsA(UsdGeom.Cube):
        world, tri, two = _cube_triangles(prim, M, b)
        b.add_triangles(path, world, tri, _material_for(prim, b, M), two)
        return
    if prim.IsA(UsdGeom.Points) and bool(_attr(prim, "luxsim:sensor", False)):
        _grid(prim, M, b, up)
        return
    if prim.IsA(UsdGeom.Points) and bool(_attr(prim, "luxsim:observer", False)):
        pts = UsdGeom.Points(prim).GetPointsAttr().Get()
        if pts is None or len(pts) == 0:
            b.warnings.append(f"{path}: luxsim:observer without points, skipped")
            return
        world = _apply(_finite_points(path, np.asarray(pts, dtype=np.float64).reshape(-1, 3)), M, b.mpu)
        b.observers.append(observer_set(prim, M, b.mpu, world))
        return
    if prim.IsA(UsdLux.BoundableLightBase) or prim.IsA(UsdLux.NonboundableLightBase):
        _light(prim, M, b)
        return
    if prim.IsA(UsdGeom.Gprim):
        b.skipped.setdefault(prim.GetTypeName(), []).append(path)


def _instancer(prim, cache, b: _Builder, up: np.ndarray) -> None:
    Usd, UsdGeom, *_ = _pxr()
    inst = UsdGeom.PointInstancer(prim)
    path = str(prim.GetPath())
    xforms = inst.ComputeInstanceTransformsAtTime(_t(), _t())
    proto_idx = inst.GetProtoIndicesAttr().Get(_t())
    targets = inst.GetPrototypesRel().GetTargets()
    if xforms is None or proto_idx is None:
        b.warnings.append(f"{path}: PointInstancer without instances, skipped")
        return
    world_inst = _mat4(cache.GetLocalToWorldTransform(prim))
    stage = prim.GetStage()
    for k, (xf, pi) in enumerate(zip(xforms, proto_idx)):  # instances are few in interiors
        if pi < 0 or pi >= len(targets):
            raise InputError(path, f"protoIndices[{k}] = {pi} but only {len(targets)} prototypes")
        root = stage.GetPrimAtPath(targets[pi])
        inst_m = _mat4(xf) @ world_inst
        for sub in Usd.PrimRange(root, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
            img = UsdGeom.Imageable(sub)
            if img and (img.ComputeVisibility(_t()) == UsdGeom.Tokens.invisible):
                continue
            rel, _ = cache.ComputeRelativeTransform(sub, root)
            _prim(sub, _mat4(rel) @ inst_m, b, up, path_override=f"{path}[{k}]{str(sub.GetPath())[len(str(root.GetPath())):]}")
