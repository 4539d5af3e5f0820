"""Results -> a new USD layer that sublayers the input stage (the input is never modified).

What the layer holds (``schemas/usd-attributes.md``, "Written by luxsim"; why it is built this
way: ``docs/bake.md``):

* ``/luxsim/Baked/<source prim path>`` (names made valid: a PointInstancer instance ``PI[3]`` ->
  ``PI_3`` with ``luxsim:sourceInstance = 3``): for every lit surface prim, a ``UsdGeom.Mesh`` of its
  **radiosity patches** (the refined mesh the solution lives on; a two-sided surface's back side
  is a second mesh ``<name>_back``) with ``vertex`` primvars interpolated from the patch solution
  (Gouraud, :mod:`luxsim.shading`): ``primvars:luxsim:illuminance`` (lx),
  ``primvars:luxsim:luminance`` (cd/m^2) and ``primvars:displayColor`` (tone-mapped luminance in
  the surface's colour, :mod:`luxsim.tonemap`), and ``rel luxsim:sourcePrim`` to the original.
  Each mesh's area-weighted mean of the interpolated illuminance equals the patch solution's
  exactly (float32 round-off; the identity is in :mod:`luxsim.shading`);
* an ``over`` with ``visibility = "invisible"`` on each original lit prim (an instance proxy's
  instance gets ``instanceable = false`` in this layer first: proxies cannot be edited), so a
  viewer shows the lit copies and not both on top of each other;
* on every sensor grid (``UsdGeom.Points``): ``primvars:luxsim:illuminance``,
  ``primvars:luxsim:illuminanceDirect``, ``primvars:luxsim:illuminanceIndirect`` and
  ``primvars:luxsim:ci95`` (``vertex``, one per sensor, lx) and its statistics as attributes
  ``luxsim:stats:E_avg``, ``:E_min``, ``:E_max`` (lx) and ``luxsim:stats:U0``; a grid luxsim
  generated is defined at its own path;
* ``customLayerData["luxsim"]``: version, scene, quality (name and settings), seed, errors
  (solver residual and bound, energy balance, what ci95 contains, warnings), per-grid statistics,
  units, the maintenance factor and its source (grids also get
  ``primvars:luxsim:illuminanceMaintained``); the root layer metadata the composed stage needs (``metersPerUnit``, ``upAxis``,
  ``defaultPrim``) copied from the input.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..patch_textures import patch_colour
from ..shading import vertex_shading
from ..spectral import spectral_setup
from ..tonemap import log_average, tone_map

if TYPE_CHECKING:
    from ..results import Results

__all__ = ["write_result_layer", "check_result_paths", "BAKED_SCOPE", "LAYER_SUFFIXES"]

#: Where the lit copies of the surfaces live.
BAKED_SCOPE = "/luxsim/Baked"
#: Layer formats the result can be written as.
LAYER_SUFFIXES = (".usda", ".usdc", ".usd")


def check_result_paths(src: Path, out: Path) -> None:
    """InputError unless ``src`` is a file and ``out`` a new layer path luxsim may write (not ``src``)."""
    src, out = Path(src), Path(out)
    if not src.is_file():
        raise InputError(str(src), "the result layer needs the solved stage as a USD file on disk")
    if out.suffix.lower() not in LAYER_SUFFIXES:
        raise InputError(str(out), f"the result layer must be one of {', '.join(LAYER_SUFFIXES)}")
    if out.resolve() == src.resolve():
        raise InputError(str(out), "the result layer cannot replace its input (the input is never modified)")
    if not out.parent.is_dir():
        raise InputError(str(out), f"folder {out.parent} does not exist")
    if not os.access(out.parent, os.W_OK | os.X_OK):
        raise InputError(str(out), f"folder {out.parent} is not writable")
    if out.is_dir():
        raise InputError(str(out), "is a folder, not a layer file name")


def _patch_colour(results: "Results") -> np.ndarray:
    """Linear sRGB per cd/m^2 of each patch's material under the scene's light, (N, 3)."""
    scene, patches = results.internals["scene"], results.internals["patches"]
    _setup, W, refl = spectral_setup(scene, 0.01, bands=1, return_inputs=True)
    return patch_colour(W, refl, patches, results.internals.get("patch_textures"))  # per patch when textured


def _float_primvar(api, name: str, values: np.ndarray, units: str, Sdf, UsdGeom, Vt):
    pv = api.CreatePrimvar(name, Sdf.ValueTypeNames.FloatArray, UsdGeom.Tokens.vertex)
    pv.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(values, dtype=np.float32)))
    pv.GetAttr().SetCustomDataByKey("units", units)
    return pv


def _source_prim(src_path: str) -> tuple[str, int]:
    """The prim a surface came from and its instance index: ``/World/PI[3]`` (a PointInstancer
    instance, as the reader names it) -> (``/World/PI``, 3); a prim path -> (path, -1)."""
    if src_path.endswith("]") and "[" in src_path:
        base, _, k = src_path[:-1].rpartition("[")
        if k.isdigit():
            return base, int(k)
    return src_path, -1


def _baked_path(src_path: str, back: bool) -> str:
    """Where the baked copy of a surface goes: ``/luxsim/Baked`` + its path, each name made a
    valid prim name (``PI[3]`` -> ``PI_3``), ``_back`` appended for a back side."""
    names = [re.sub(r"[^A-Za-z0-9_]", "_", n) for n in src_path.strip("/").split("/") if n]
    names = [("_" + n if n[0].isdigit() else n) for n in names if n] or ["surface"]
    names[-1] = names[-1].rstrip("_") + ("_back" if back else "")
    return BAKED_SCOPE + "/" + "/".join(names)


def _define_scopes(stage, path: str, UsdGeom, Sdf) -> None:
    """Scopes for every not yet defined ancestor of ``path`` (a valid absolute prim path)."""
    p = Sdf.Path(path).GetParentPath()
    todo = []
    while p.IsPrimPath() and p != Sdf.Path.absoluteRootPath and not stage.GetPrimAtPath(p):
        todo.append(p)
        p = p.GetParentPath()
    for q in reversed(todo):
        UsdGeom.Scope.Define(stage, q)


def _hide_original(stage, path: str, UsdGeom) -> str | None:
    """Author ``visibility = invisible`` on the prim.  An instance proxy cannot be edited, so its
    instance is made non-instanceable first (in this layer: the input keeps its instancing), and
    only the lit prim is hidden, not the rest of the instance (a luminaire asset's light, say)."""
    prim = stage.GetPrimAtPath(path)
    while prim and prim.IsInstanceProxy():
        inst = prim.GetParent()
        while inst.IsInstanceProxy():
            inst = inst.GetParent()
        inst.SetInstanceable(False)
        prim = stage.GetPrimAtPath(path)
    img = UsdGeom.Imageable(prim) if prim else None
    if not img:
        return None
    img.CreateVisibilityAttr().Set(UsdGeom.Tokens.invisible)
    return str(prim.GetPath())


def _bake_surfaces(stage, results: "Results", mpu: float, Sdf, UsdGeom, Vt) -> tuple[list[str], list[str]]:
    scene, patches = results.internals["scene"], results.internals["patches"]
    table = results.patch_table
    patches, el = patches.as_elements()  # a cluster (docs/clustering.md) is baked as its triangles
    shading = vertex_shading(patches)
    E_v = shading.vertex_values(np.asarray(table["illuminance_lux"], dtype=np.float64)[el])
    L_p = np.asarray(table["luminance_cd_m2"], dtype=np.float64)[el]
    L_v = shading.vertex_values(L_p)
    rgb_v = shading.vertex_values(_patch_colour(results)[el])
    L_w = log_average(L_p, patches.areas_m2)
    display = tone_map(L_v, L_w)[:, None] * rgb_v
    baked, hidden = [], []
    side = np.arange(patches.n) >= patches.n_front
    # luminous openings (luxsim.luminaires.openings) carry their light's path: not authored surfaces,
    # and hiding the light prim would switch it off in a viewer (mesh lights are baked like any mesh)
    lights = {l.path for l in scene.luminaires if l.kind != "mesh"}
    for k, src_path in enumerate(scene.surfaces.prim_paths):  # a few hundred prims at most
        if src_path in lights:
            continue
        for back in (False, True):
            sel = np.flatnonzero((patches.prim_index == k) & (side == back))
            if not len(sel):
                continue
            path = _baked_path(src_path, back)
            if stage.GetPrimAtPath(path):  # two sources that sanitise to one name (rare)
                path = f"{path}_{k}"
            used, local = np.unique(shading.corner_vertex[sel].ravel(), return_inverse=True)
            _define_scopes(stage, path, UsdGeom, Sdf)
            m = UsdGeom.Mesh.Define(stage, path)
            pts = (shading.vertices_m[used] / mpu).astype(np.float32)
            m.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(pts))
            m.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(sel), 3, dtype=np.int32)))
            m.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(local.astype(np.int32)))
            m.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            m.CreateDoubleSidedAttr(False)
            m.CreateExtentAttr(Vt.Vec3fArray.FromNumpy(np.stack([pts.min(axis=0), pts.max(axis=0)])))
            api = UsdGeom.PrimvarsAPI(m.GetPrim())
            _float_primvar(api, "luxsim:illuminance", E_v[used], "lx", Sdf, UsdGeom, Vt)
            _float_primvar(api, "luxsim:luminance", L_v[used], "cd/m^2", Sdf, UsdGeom, Vt)
            api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex).Set(
                Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(display[used], dtype=np.float32)))
            source, instance = _source_prim(src_path)
            m.GetPrim().CreateRelationship("luxsim:sourcePrim", custom=True).SetTargets([Sdf.Path(source)])
            if instance >= 0:
                m.GetPrim().CreateAttribute("luxsim:sourceInstance", Sdf.ValueTypeNames.Int, custom=True).Set(instance)
            baked.append(path)
        h = _hide_original(stage, _source_prim(src_path)[0], UsdGeom)
        if h is not None and h not in hidden:
            hidden.append(h)
    return baked, hidden


def _bake_grids(stage, results: "Results", mpu: float, Sdf, UsdGeom, Vt) -> None:
    for g in results.grids:
        prim = stage.GetPrimAtPath(g.path)
        if not prim:  # a grid luxsim generated: define it
            _define_scopes(stage, g.path, UsdGeom, Sdf)
            pts = UsdGeom.Points.Define(stage, g.path)
            pts.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((g.points_m / mpu).astype(np.float32)))
            prim = pts.GetPrim()
        api = UsdGeom.PrimvarsAPI(prim)
        maintained = g.extra.get("illuminance_maintained_lux")
        for name, v in (("illuminance", g.illuminance_lux), ("illuminanceDirect", g.direct_lux),
                        ("illuminanceIndirect", g.indirect_lux), ("ci95", g.ci95_lux)) + \
                ((("illuminanceMaintained", maintained),) if maintained is not None else ()):
            _float_primvar(api, f"luxsim:{name}", np.asarray(v), "lx", Sdf, UsdGeom, Vt)
        for key, value in g.stats.items():
            attr = prim.CreateAttribute(f"luxsim:stats:{key.replace('_lux', '')}", Sdf.ValueTypeNames.Double,
                                        custom=True)
            attr.Set(float(value) if value is not None else float("nan"))
            if key.endswith("_lux"):
                attr.SetCustomDataByKey("units", "lx")


def _layer_data(results: "Results", baked: list[str], hidden: list[str], Vt) -> dict:
    err = results.error or {}
    sv = results.solver or {}

    def num(x) -> float:
        return float(x) if isinstance(x, (int, float)) and x is not None else float("nan")

    return {"luxsim": {
        "version": results.luxsim_version, "scene": str(results.scene), "quality": results.quality["name"],
        "qualitySettings": json.dumps(results.quality, sort_keys=True, default=str),
        "seed": int(results.seed),
        **({"run_id": str(results.run_id)} if getattr(results, "run_id", None) else {}),
        "units": "illuminance lx, luminance cd/m^2, lengths in stage units",
        "errors": {"solverResidual": num(sv.get("residual")), "solverErrorBound": num(sv.get("error_bound")),
                   "solverConverged": bool(sv.get("converged", False)),
                   "energyBalanceResidual": num(err.get("energy_balance_residual")),
                   "ci95": err.get("ci95_note", ""), "warnings": Vt.StringArray(list(results.warnings))},
        "grids": {g.path: {k: (float(v) if v is not None else float("nan")) for k, v in g.stats.items()}
                  for g in results.grids},
        "baked": Vt.StringArray(baked), "hidden": Vt.StringArray(hidden),
        **({"maintenanceFactor": float(results.engineering["maintenance_factor"]),
            "maintenanceFactorSource": str(results.engineering["maintenance_factor_source"])}
           if results.engineering else {}),
        "interpolation": "per-vertex values on the patch mesh: area-weighted means of the touching patches "
                         "(Gouraud display values; surface means are kept exactly; reported lux are the grids')"}}


def write_result_layer(results: "Results", input_path: str | os.PathLike, out_path: str | os.PathLike) -> Path:
    """Write the results as a USD layer whose only sublayer is the input stage.

    Parameters
    ----------
    results : Results
        From :func:`luxsim.solve` on ``input_path`` (its ``internals`` hold the scene and patches).
    input_path : path
        The solved stage (``.usda``/``.usdc``/``.usdz``); sublayered by a path relative to the new layer.
    out_path : path
        The layer to write (``.usda``, ``.usdc`` or ``.usd``); written under a temporary name and
        renamed into place.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        The input is not a USD file on disk; the output is the input, has another suffix, or its
        folder does not exist.
    """
    from pxr import Sdf, Usd, UsdGeom, Vt

    src, out = Path(input_path), Path(out_path)
    check_result_paths(src, out)
    src_layer = Sdf.Layer.FindOrOpen(str(src))
    src_stage = Usd.Stage.Open(src_layer, Usd.Stage.LoadAll)
    mpu = float(UsdGeom.GetStageMetersPerUnit(src_stage))
    fd, tmp = tempfile.mkstemp(prefix=f".{out.stem}.", suffix=out.suffix, dir=out.parent)
    os.close(fd)
    os.unlink(tmp)  # Sdf creates the file itself
    try:
        layer = Sdf.Layer.CreateNew(tmp)
        layer.subLayerPaths.append(os.path.relpath(src.resolve(), out.parent.resolve()))
        stage = Usd.Stage.Open(layer, Usd.Stage.LoadAll)
        stage.SetEditTarget(layer)
        UsdGeom.SetStageMetersPerUnit(stage, mpu)
        if UsdGeom.GetStageUpAxis(src_stage) in (UsdGeom.Tokens.y, UsdGeom.Tokens.z):  # USD allows no other
            UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(src_stage))
        UsdGeom.Scope.Define(stage, "/luxsim")
        baked_scope = UsdGeom.Scope.Define(stage, BAKED_SCOPE).GetPrim()
        baked_scope.CreateAttribute("luxsim:baked", Sdf.ValueTypeNames.Bool, custom=True).Set(True)
        baked, hidden = _bake_surfaces(stage, results, mpu, Sdf, UsdGeom, Vt)
        _bake_grids(stage, results, mpu, Sdf, UsdGeom, Vt)
        default = src_stage.GetDefaultPrim()
        layer.defaultPrim = default.GetName() if default else "luxsim"
        layer.customLayerData = _layer_data(results, baked, hidden, Vt)
        layer.Save()
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return out
