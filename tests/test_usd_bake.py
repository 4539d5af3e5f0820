"""Results written back to USD: a new layer that sublayers the input (luxsim.usd.bake)."""

import hashlib
from importlib import resources
from pathlib import Path

import numpy as np
from pxr import Sdf, Usd, UsdGeom

import luxsim


def test_furnace_result_layer_has_the_closed_form_on_every_vertex(tmp_path):
    """White furnace (every wall emits M = 100 lm/m^2, rho = 0.5): every point receives
    E = M / (1 - rho) = 200 lx, so every per-vertex value on every wall and every sensor value in
    the layer must be 200 lx; the input stage's bytes must not change."""
    src = Path(str(resources.files("luxsim_validation").joinpath("scenes", "furnace.usda")))
    before = hashlib.sha256(src.read_bytes()).hexdigest()
    res = luxsim.solve(str(src), quality="draft", seed=1, tolerance=1e-10, mesh_error=False)
    paths = res.write(tmp_path)
    layer_path = paths["usd_layer"]
    assert hashlib.sha256(src.read_bytes()).hexdigest() == before
    layer = Sdf.Layer.FindOrOpen(str(layer_path))
    assert len(layer.subLayerPaths) == 1
    assert (tmp_path / layer.subLayerPaths[0]).resolve() == src.resolve()
    assert layer.customLayerData["luxsim"]["seed"] == 1
    stage = Usd.Stage.Open(str(layer_path))
    n_meshes = 0
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("luxsim:illuminance_lux")
            vals = np.asarray(pv.Get())
            assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
            assert len(vals) == len(UsdGeom.Mesh(prim).GetPointsAttr().Get())
            np.testing.assert_allclose(vals, 200.0, rtol=1e-3)
            assert UsdGeom.PrimvarsAPI(prim).GetPrimvar("displayColor").Get() is not None
            n_meshes += 1
    assert n_meshes == 6
    g = res.grids[0]
    sensors = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(g.path)).GetPrimvar("luxsim:illuminance_lux").Get()
    np.testing.assert_allclose(np.asarray(sensors), g.illuminance_lux, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(sensors), 200.0, rtol=1e-3)


def test_generated_grid_is_defined_in_the_layer(tmp_path):
    from usdtools import box_room, new_stage, rect_light
    path = tmp_path / "room.usda"
    stage = new_stage(path)
    box_room(stage, "/World/Room", (4, 3, 2.8))
    rect_light(stage, "/World/Lamp", (2, 1.5, 2.7), 0.6, 0.6, flux=3000)
    stage.GetRootLayer().Save()
    res = luxsim.solve(str(path), quality="draft", mesh_error=False)
    out = res.write(tmp_path / "out")["usd_layer"]
    composed = Usd.Stage.Open(str(out))
    pts = composed.GetPrimAtPath("/luxsim/Workplane")
    assert pts and pts.IsA(UsdGeom.Points)
    assert len(UsdGeom.Points(pts).GetPointsAttr().Get()) == res.grids[0].points_m.shape[0]
