"""Rooms for the calibration tests: a Python-built Scene (prepared once per session) and a USD stage
declaring uncertainty attributes, with a readings-CSV writer."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from luxsim.calibration.model import ParameterModel
from luxsim.calibration.priors import Parameter, Prior
from luxsim.pipeline import prepare
from scenes import box_surfaces, grid, rect_emitter, scene


@functools.cache
def scene_room():
    """A 4 x 3 x 2.8 m box, two materials (walls 0.6, floor 0.3 on the z = 0 face), one ceiling panel.

    Returns (scene, draft preparation seed 1, standard preparation seed 2), built once per session.
    """
    from luxsim.scene import Material
    s = box_surfaces((4.0, 3.0, 2.8))
    z0 = np.all(np.isclose(s.vertices_m[s.triangles][:, :, 2], 0.0), axis=1)
    s.material_index = np.where(z0, 1, 0)
    pts = [[1, 1, 0.75], [2, 1.5, 0.75], [3, 2, 0.75], [0.05, 1.5, 1.5], [2, 2.95, 1.2], [2, 1.5, 2.7]]
    nrm = [[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0], [0, -1, 0], [0, 0, -1]]
    sc = scene(s, [rect_emitter((2, 1.5, 2.79), (0.6, 0.6), flux_lm=3000.0)], [grid(pts, nrm)], rho=0.5)
    sc.materials = [Material("/Walls", 0.6), Material("/Floor", 0.3)]
    fast = prepare(sc, "draft", seed=1)
    nom = prepare(sc, "standard", seed=2)
    return sc, fast, nom


def room_model(fast, flux_prior="loguniform") -> ParameterModel:
    """Flux (log-uniform or normal prior), walls and floor reflectance scales (normal priors)."""
    prior = Prior("loguniform", 0.1, 10.0) if flux_prior == "loguniform" else Prior("normal", 1.0, 0.05, lower=0)
    return ParameterModel([Parameter("flux", "flux_scale", prior, 1.0, (0,)),
                           Parameter("walls", "reflectance_scale", Prior("normal", 1, 0.05, lower=0), 1.0, (0,)),
                           Parameter("floor", "reflectance_scale", Prior("normal", 1, 0.05, lower=0), 1.0, (1,))],
                          fast.reflectance_81, 1)


def usd_room(path: Path, wall_rho=0.6, floor_rho=0.3, flux=3000.0, sigmas=True, mf=None) -> Path:
    """A 4 x 3 x 2.8 m room (Z up, metres): walls+ceiling one material, floor another, one panel."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    mats = {}
    for name, rho, sig in (("Walls", wall_rho, 0.05), ("Floor", floor_rho, 0.03)):
        m = UsdShade.Material.Define(stage, f"/World/Looks/{name}")
        m.GetPrim().CreateAttribute("luxsim:reflectance", Sdf.ValueTypeNames.Float, custom=True).Set(rho)
        if sigmas:
            m.GetPrim().CreateAttribute("luxsim:reflectance:sigma", Sdf.ValueTypeNames.Float, custom=True).Set(sig)
        mats[name] = m
    X, Y, Z = 4.0, 3.0, 2.8
    v = [(0, 0, 0), (X, 0, 0), (X, Y, 0), (0, Y, 0), (0, 0, Z), (X, 0, Z), (X, Y, Z), (0, Y, Z)]
    faces = {"Floor": [[0, 1, 2, 3]], "Walls": [[4, 7, 6, 5], [0, 4, 5, 1], [1, 5, 6, 2], [2, 6, 7, 3], [3, 7, 4, 0]]}
    for name, f in faces.items():
        mesh = UsdGeom.Mesh.Define(stage, f"/World/{name}")
        mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in v])
        mesh.CreateFaceVertexCountsAttr([4] * len(f))
        mesh.CreateFaceVertexIndicesAttr([i for q in f for i in q])
        UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(mats[name])
    light = UsdLux.RectLight.Define(stage, "/World/Panel")
    light.CreateWidthAttr(0.6)
    light.CreateHeightAttr(0.6)
    UsdGeom.Xformable(light).AddTranslateOp().Set(Gf.Vec3d(2.0, 1.5, 2.79))
    light.GetPrim().CreateAttribute("luxsim:luminousFlux", Sdf.ValueTypeNames.Float, custom=True).Set(flux)
    if sigmas:
        light.GetPrim().CreateAttribute("luxsim:luminousFlux:sigma", Sdf.ValueTypeNames.Float, custom=True).Set(300.0)
    if mf is not None:
        world.GetPrim().CreateAttribute("luxsim:maintenanceFactor", Sdf.ValueTypeNames.Float, custom=True).Set(mf[0])
        if mf[1] is not None:
            world.GetPrim().CreateAttribute("luxsim:maintenanceFactor:sigma", Sdf.ValueTypeNames.Float,
                                            custom=True).Set(mf[1])
    stage.GetRootLayer().Save()
    return path


def reading_points() -> tuple[np.ndarray, np.ndarray]:
    """13 reading positions (m) in the USD room (9 on the work plane, 4 on walls/ceiling) and facings."""
    g = np.array([[x, y, 0.75] for x in (0.8, 2.0, 3.2) for y in (0.7, 1.5, 2.3)])
    walls = np.array([[0.01, 1.5, 1.4], [3.99, 1.0, 1.0], [2.0, 0.01, 2.0], [2.0, 1.5, 2.78]])
    nw = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, -1]], float)
    return np.vstack([g, walls]), np.vstack([np.tile([0, 0, 1.0], (len(g), 1)), nw])


def write_readings_csv(path: Path, pts, nrm, E, sigma=None, cls=None) -> Path:
    """A readings CSV (format of luxsim.calibration.measurements): E in lx, sigma in lx or a meter class."""
    lines = ["# synthetic readings for the calibrate test", "label,x_m,y_m,z_m,nx,ny,nz,E_lux,sigma_lux,meter_class"]
    for k, (p, n, e) in enumerate(zip(pts, nrm, E)):
        s = "" if sigma is None else f"{sigma[k]:.4f}"
        c = "" if cls is None else cls
        lines.append(f"P{k},{p[0]},{p[1]},{p[2]},{n[0]},{n[1]},{n[2]},{e:.3f},{s},{c}")
    path.write_text("\n".join(lines) + "\n")
    return path
