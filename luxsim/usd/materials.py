"""The diffuse reflectance a renderer would see in a UsdShade material network.

Surface shaders understood (by ``info:id``), found with ``ComputeSurfaceSource`` in the
universal render context, else the ``mtlx`` one:

==========================================  ===========================================================
``UsdPreviewSurface``,                      ``inputs:diffuseColor`` (fallback 0.18, UsdPreviewSurface
``ND_UsdPreviewSurface_surfaceshader``      spec)
``ND_standard_surface_surfaceshader``       ``inputs:base_color`` x ``inputs:base`` (nodedef fallbacks
                                            (1, 1, 1) and 0.8: MaterialX ``standard_surface.mtlx``);
                                            ``metalness`` / ``transmission`` > 0 are reported, not modelled
==========================================  ===========================================================

An input's value is followed through connections and node-graph interfaces
(``GetValueProducingAttributes``).  Texture nodes understood: ``UsdUVTexture`` (``inputs:file``,
``sourceColorSpace``, ``scale``, ``bias``, ``wrapS``/``wrapT``, ``fallback``, outputs ``rgb`` /
``r`` / ``g`` / ``b`` / ``a``; its ``st`` from a ``UsdPrimvarReader_float2``'s ``varname``) and the
MaterialX ``ND_image_color3`` / ``ND_image_color4`` / ``ND_tiledimage_color3`` (``file`` with its
``colorSpace`` metadata, ``uaddressmode`` / ``vaddressmode``).  The texture becomes the
area-weighted mean linear reflectance over each prim that uses it (through the prim's UVs; the
image mean where the prim has none): :mod:`luxsim.usd.textures`; with ``--texture-lookup patch``
the texture itself (one texture, as an affine map: :class:`luxsim.scene.MaterialTexture`) is kept
for the per-patch lookup (:mod:`luxsim.patch_textures`).  The asset path is resolved
relative to the layer that authored it; a missing file is an InputError naming the material and
the path.  Anything else -- another surface shader, a procedural node, a UDIM set -- falls back
(grey 0.5 for an unknown shader, the texture's ``fallback`` for an unusable texture) with a
warning naming the material.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InputError
from ..scene import MaterialTexture
from ..texture_sampling import WRAP_MODES
from . import textures

__all__ = ["surface_colour", "PREVIEW_IDS", "STANDARD_SURFACE_ID", "UNKNOWN_GREY"]

PREVIEW_IDS = ("UsdPreviewSurface", "ND_UsdPreviewSurface_surfaceshader")
STANDARD_SURFACE_ID = "ND_standard_surface_surfaceshader"
_UV_TEXTURE = "UsdUVTexture"
_MTLX_IMAGES = ("ND_image_color3", "ND_image_color4", "ND_tiledimage_color3", "ND_tiledimage_color4")
#: Reflectance used for a material whose surface shader luxsim does not understand.
UNKNOWN_GREY = 0.5
_MTLX_WRAP = {"periodic": "repeat", "clamp": "clamp", "mirror": "mirror", "constant": "black"}


class _Ctx:
    def __init__(self, material, prim, M, mpu, time, warnings):
        self.material, self.prim, self.M, self.mpu, self.time, self.warnings = material, prim, M, mpu, time, warnings
        self.mpath = str(material.GetPath())
        self.per_prim = False
        self.lookups: list[dict] = []   # textures looked up through this prim's UVs (per-patch lookup)
        self.notes: list[str] = []      # why a texture cannot be looked up per patch


def _shader_id(shader) -> str:
    sid = shader.GetShaderId()
    return str(sid) if sid else ""


def _produce(inp, ctx):
    """(value, producing shader or None, output name) of a UsdShade input."""
    from pxr import UsdShade
    attrs = inp.GetValueProducingAttributes(False)
    if not attrs:
        return inp.Get(ctx.time), None, ""
    a = attrs[0]
    if UsdShade.Utils.GetType(a.GetName()) == UsdShade.AttributeType.Output:
        return None, UsdShade.Shader(a.GetPrim()), UsdShade.Utils.GetBaseNameAndType(a.GetName())[0]
    return a.Get(ctx.time), None, ""


def _rgb_input(shader, name: str, default, ctx):
    """Linear RGB (3,) of a colour input, following connections; ``default`` if unauthored."""
    inp = shader.GetInput(name)
    if not inp:
        return np.asarray(default, dtype=np.float64)
    value, src, out = _produce(inp, ctx)
    if src is not None:
        return _node_rgb(src, out, ctx, name)
    if value is None:
        return np.asarray(default, dtype=np.float64)
    v = np.atleast_1d(np.asarray(value, dtype=np.float64))
    return np.repeat(v[:1], 3) if v.size == 1 else v[:3]


def _float_input(shader, name: str, default: float, ctx) -> float:
    inp = shader.GetInput(name)
    if not inp:
        return float(default)
    value, src, out = _produce(inp, ctx)
    if src is not None:
        return float(np.mean(_node_rgb(src, out, ctx, name)))
    return float(default) if value is None else float(value)


def _asset(shader, name: str, ctx) -> tuple[str | None, str, object]:
    """(resolved path or None, the authored path, the attribute) of an asset input."""
    inp = shader.GetInput(name)
    if not inp:
        return None, "", None
    value, src, _ = _produce(inp, ctx)
    attr = inp.GetAttr()
    if value is None:
        return None, "", attr
    raw = getattr(value, "path", str(value))
    if not raw:
        return None, "", attr
    if "<UDIM>" in raw or "<udim>" in raw.lower():
        return "<UDIM>", raw, attr
    resolved = getattr(value, "resolvedPath", "") or ""
    if resolved and os.path.isfile(resolved):
        return resolved, raw, attr
    stack = attr.GetPropertyStack(ctx.time) if attr else []
    layer = stack[0].layer if stack else ctx.prim.GetStage().GetRootLayer()
    cand = layer.ComputeAbsolutePath(raw) if layer else raw
    if not os.path.isfile(cand):
        raise InputError(ctx.mpath, f"{shader.GetPath()}.inputs:{name}: texture not found: {raw} (looked for {cand})")
    return cand, raw, attr


def _uv_triangles(ctx, varname: str):
    """World triangles (T, 3, 3) and their UVs (T, 3, 2) of the prim, or None without that primvar."""
    from pxr import UsdGeom
    from .texcoords import face_varying_uv
    prim = ctx.prim
    if prim is None or not prim.IsA(UsdGeom.Mesh):
        return None
    fv_uv, reason = face_varying_uv(prim, varname, ctx.time)
    if fv_uv is None:
        ctx.notes.append(reason)
        if "values for" in reason:
            ctx.warnings.append(f"{ctx.mpath}: {reason} on {prim.GetPath()}; using the image mean")
        return None
    mesh = UsdGeom.Mesh(prim)
    pts = mesh.GetPointsAttr().Get(ctx.time)
    counts = mesh.GetFaceVertexCountsAttr().Get(ctx.time)
    idx = mesh.GetFaceVertexIndicesAttr().Get(ctx.time)
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 3)
    counts = np.asarray(counts, dtype=np.int64)
    idx = np.asarray(idx, dtype=np.int64)
    holes = set(int(h) for h in (mesh.GetHoleIndicesAttr().Get(ctx.time) or []))
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    fan = [(s, s + k, s + k + 1) for f, (s, n) in enumerate(zip(start, counts)) if f not in holes
           for k in range(1, int(n) - 1)]  # fan in face-vertex order: exact area for convex faces
    if not fan:
        return None
    fan = np.asarray(fan, dtype=np.int64)
    world = (pts @ ctx.M[:3, :3] + ctx.M[3, :3]) * ctx.mpu if ctx.M is not None else pts
    return world[idx[fan]], fv_uv[fan]


def _texture_mean(ctx, node, path: str, space: str, output: str, wrap_s: str, wrap_t: str,
                  varname: str | None) -> np.ndarray:
    try:
        img, _ = textures.load_linear(path, space)
    except InputError as err:
        raise InputError(ctx.mpath, f"{node.GetPath()}.inputs:file: {err.where}: {err.what}") from None
    if varname is not None:
        tris = _uv_triangles(ctx, varname)
        if tris is not None:
            ctx.per_prim = True
            ctx.lookups.append({"image": textures.channels(img, output), "wrap_s": wrap_s, "wrap_t": wrap_t,
                                "primvar": varname, "source": path, "node": str(node.GetPath()),
                                "scale": np.ones(3), "bias": np.zeros(3)})
            return textures.uv_area_mean(img, tris[0], tris[1], wrap_s, wrap_t, output)
    if varname is None:
        ctx.notes.append(f"{node.GetPath()} has no texture coordinates connected")
        ctx.warnings.append(f"{ctx.mpath}: {node.GetPath()} has no texture coordinates connected; "
                            f"using the image mean")
    return textures.image_mean(img, output)


def _varname_of(shader, input_name: str, ctx) -> str | None:
    """Primvar name feeding a texture's coordinates (None: not connected)."""
    inp = shader.GetInput(input_name)
    if not inp:
        return None
    _, src, _ = _produce(inp, ctx)
    if src is None:
        return None
    sid = _shader_id(src)
    if sid.startswith("UsdPrimvarReader"):
        v = src.GetInput("varname")
        name = v.Get(ctx.time) if v else None
        return str(name) if name else "st"
    if sid.startswith("ND_texcoord"):
        return "st"
    if sid.startswith("ND_geompropvalue"):
        v = src.GetInput("geomprop")
        name = v.Get(ctx.time) if v else None
        return str(name) if name else "st"
    return None


def _wrap_token(shader, name: str, ctx, default: str) -> str:
    inp = shader.GetInput(name)
    v = inp.Get(ctx.time) if inp else None
    v = str(v) if v else default
    if v not in _MTLX_WRAP and v not in WRAP_MODES:
        ctx.notes.append(f"{shader.GetPath()}.inputs:{name} = {v!r} is not a wrap mode luxsim supports "
                         f"({', '.join(WRAP_MODES)})")
    return _MTLX_WRAP.get(v, v if v in WRAP_MODES else "repeat")


def _node_rgb(node, output: str, ctx, where: str) -> np.ndarray:
    """Linear RGB (3,) a node's output contributes (its mean over the prim)."""
    sid = _shader_id(node)
    if sid == _UV_TEXTURE:
        path, raw, _ = _asset(node, "file", ctx)
        fb = node.GetInput("fallback")
        fallback = np.asarray((fb.Get(ctx.time) if fb and fb.Get(ctx.time) is not None else (0, 0, 0, 1)),
                              dtype=np.float64)
        if path is None or path == "<UDIM>":
            ctx.warnings.append(f"{ctx.mpath}: texture {node.GetPath()}: " + ("UDIM textures are not read" if path else
                                "no inputs:file") + f"; using its fallback {tuple(np.round(fallback[:3], 4))}")
            return fallback[:3] if output not in ("r", "g", "b", "a") else np.repeat(fallback["rgba".index(output)], 3)
        sp = node.GetInput("sourceColorSpace")
        space = str(sp.Get(ctx.time)) if sp and sp.Get(ctx.time) else "auto"
        n_before = len(ctx.lookups)
        rgb = _texture_mean(ctx, node, path, space, output or "rgb", _wrap_token(node, "wrapS", ctx, "repeat"),
                            _wrap_token(node, "wrapT", ctx, "repeat"), _varname_of(node, "st", ctx))
        k = "rgba".index(output) if output in ("r", "g", "b", "a") else slice(0, 3)
        sc = node.GetInput("scale")
        bi = node.GetInput("bias")
        scale = np.asarray(sc.Get(ctx.time) if sc and sc.Get(ctx.time) is not None else (1, 1, 1, 1), dtype=np.float64)
        bias = np.asarray(bi.Get(ctx.time) if bi and bi.Get(ctx.time) is not None else (0, 0, 0, 0), dtype=np.float64)
        for rec in ctx.lookups[n_before:]:  # the same affine map, per patch
            rec["scale"] = rec["scale"] * scale[k]
            rec["bias"] = np.broadcast_to(np.asarray(bias[k], dtype=np.float64), (3,)).copy()
        return rgb * scale[k] + bias[k]
    if sid in _MTLX_IMAGES:
        path, raw, attr = _asset(node, "file", ctx)
        if path is None or path == "<UDIM>":
            dflt = _rgb_input(node, "default", (0, 0, 0), ctx)
            ctx.warnings.append(f"{ctx.mpath}: texture {node.GetPath()}: no usable file; using its default")
            return dflt
        space = (attr.GetColorSpace() if attr and attr.HasColorSpace() else "") or "auto"
        return _texture_mean(ctx, node, path, str(space), "rgb", _wrap_token(node, "uaddressmode", ctx, "periodic"),
                             _wrap_token(node, "vaddressmode", ctx, "periodic"),
                             _varname_of(node, "texcoord", ctx) or "st")
    ctx.warnings.append(f"{ctx.mpath}: {where} is driven by {node.GetPath()} ({sid or 'no info:id'}), "
                        f"which luxsim does not evaluate; using grey {UNKNOWN_GREY}")
    return np.full(3, UNKNOWN_GREY)


def _surface_shader(material):
    for context in ("", "mtlx"):
        shader = None
        for arg in ((context,), ([context],)):  # one token (USD 26) or a list of contexts (older)
            try:
                shader = material.ComputeSurfaceSource(*arg)[0]
                break
            except Exception:
                continue
        if shader:
            return shader
    return None


def surface_colour(material, prim, M, mpu: float, time, warnings: list[str],
                   texture_out: list | None = None) -> tuple[tuple[float, float, float] | None, bool]:
    """Linear diffuse reflectance (R, G, B) of a bound material as a renderer would see it.

    Parameters
    ----------
    material : pxr.UsdShade.Material
    prim : pxr.Usd.Prim
        The gprim it is bound to (its UVs weight a texture).
    M : ndarray (4, 4) or None
        The prim's local-to-world matrix (row-vector convention); areas are taken in the world.
    mpu : float
        metersPerUnit.
    time : pxr.Usd.TimeCode
    warnings : list of str
        Appended to, naming the material.
    texture_out : list, optional
        When the colour comes from a texture, appended to: a :class:`luxsim.scene.MaterialTexture`
        (one texture through the prim's UVs, as an affine map: the per-patch lookup), or a str
        saying why the texture cannot be looked up per patch.

    Returns
    -------
    rgb : tuple or None
        None when the material has no surface shader (the caller's default applies).
    per_prim : bool
        The value depends on the prim (a texture averaged through its UVs).

    Raises
    ------
    InputError
        A texture file that does not exist or cannot be read, naming the material and the path.
    """
    shader = _surface_shader(material)
    if not shader:
        return None, False
    ctx = _Ctx(material, prim, M, mpu, time, warnings)
    sid = _shader_id(shader)
    if sid in PREVIEW_IDS or (not sid and shader.GetInput("diffuseColor")):
        rgb = _rgb_input(shader, "diffuseColor", (0.18, 0.18, 0.18), ctx)
    elif sid == STANDARD_SURFACE_ID:
        base = _float_input(shader, "base", 0.8, ctx)
        n_before = len(ctx.lookups)
        rgb = base * _rgb_input(shader, "base_color", (1.0, 1.0, 1.0), ctx)
        for rec in ctx.lookups[n_before:]:
            rec["scale"], rec["bias"] = rec["scale"] * base, rec["bias"] * base
        for name in ("metalness", "transmission", "subsurface"):
            inp = shader.GetInput(name)
            v = inp.Get(time) if inp else None
            if v is not None and float(v) > 0:
                warnings.append(f"{ctx.mpath}: inputs:{name} = {float(v):g} is not modelled "
                                f"(luxsim uses base x base_color as a Lambertian reflectance)")
    else:
        warnings.append(f"{ctx.mpath}: surface shader {shader.GetPath()} ({sid or 'no info:id'}) is not "
                        f"understood by luxsim; using grey {UNKNOWN_GREY}")
        rgb = np.full(3, UNKNOWN_GREY)
    if texture_out is not None:
        _texture_result(ctx, texture_out)
    return tuple(float(x) for x in rgb), ctx.per_prim


def _texture_result(ctx, out: list) -> None:
    """What the per-patch lookup gets: one texture (an affine map of its texels), or why not."""
    if len(ctx.lookups) > 1:
        out.append(f"{len(ctx.lookups)} textures drive the colour ({', '.join(r['node'] for r in ctx.lookups)}); "
                   f"only one can be looked up per patch")
    elif ctx.notes:
        out.append("; ".join(ctx.notes))
    elif ctx.lookups:
        r = ctx.lookups[0]
        out.append(MaterialTexture(np.asarray(r["image"]), r["wrap_s"], r["wrap_t"],
                                   np.broadcast_to(np.asarray(r["scale"], float), (3,)).copy(),
                                   np.broadcast_to(np.asarray(r["bias"], float), (3,)).copy(),
                                   str(r["primvar"]), str(r["source"])))
