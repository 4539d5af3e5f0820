"""Results written back to USD: a new layer that sublayers the input (luxsim.usd.bake, luxsim.bake,
``luxsim bake``)."""

import hashlib
import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdValidation

import luxsim
from luxsim.examples import example_path
from luxsim.usd.bake import BAKED_SCOPE


def _sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _validation_errors(layer_path) -> list[str]:
    """What ``usdchecker`` reports as errors.  usd-core 26 has no ``UsdUtils.ComplianceChecker``
    any more (its rules moved into the UsdValidation framework, which usdchecker now runs): every
    registered validator is run on the composed stage."""
    ctx = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    stage = Usd.Stage.Open(str(layer_path))
    return [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(stage)
            if e.GetType() == UsdValidation.ValidationErrorType.Error]


def _baked_meshes(stage):
    return [p for p in Usd.PrimRange(stage.GetPrimAtPath(BAKED_SCOPE)) if p.IsA(UsdGeom.Mesh)]


def _gouraud_mean(mesh_prim, name="luxsim:illuminance") -> tuple[float, float]:
    """Area-weighted mean of the linearly interpolated per-vertex primvar over the mesh's
    triangles (exact integral of the Gouraud field), and the mesh area (stage units^2)."""
    m = UsdGeom.Mesh(mesh_prim)
    pts = np.asarray(m.GetPointsAttr().Get(), dtype=np.float64)
    idx = np.asarray(m.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    v = np.asarray(UsdGeom.PrimvarsAPI(mesh_prim).GetPrimvar(name).Get(), dtype=np.float64)
    c = pts[idx]
    a = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
    return float((a * v[idx].mean(axis=1)).sum() / a.sum()), float(a.sum())


def test_furnace_result_layer_has_the_closed_form_on_every_vertex(tmp_path):
    """White furnace (every wall emits M = 100 lm/m^2, rho = 0.5): every point receives
    E = M / (1 - rho) = 200 lx and every wall's luminance is (M + rho E) / pi = 200 / pi cd/m^2,
    so every per-vertex value on every baked wall and every sensor value must be that; the input
    stage's bytes must not change."""
    src = Path(str(resources.files("luxsim_validation").joinpath("scenes", "furnace.usda")))
    before = _sha(src)
    res = luxsim.solve(str(src), quality="draft", seed=1, tolerance=1e-10, mesh_error=False)
    layer_path = res.write(tmp_path)["usd_layer"]
    assert _sha(src) == before
    layer = Sdf.Layer.FindOrOpen(str(layer_path))
    assert len(layer.subLayerPaths) == 1
    assert (tmp_path / layer.subLayerPaths[0]).resolve() == src.resolve()
    assert layer.customLayerData["luxsim"]["seed"] == 1
    stage = Usd.Stage.Open(str(layer_path))
    meshes = _baked_meshes(stage)
    assert len(meshes) == 6
    for prim in meshes:
        api = UsdGeom.PrimvarsAPI(prim)
        pv = api.GetPrimvar("luxsim:illuminance")
        assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
        assert len(pv.Get()) == len(UsdGeom.Mesh(prim).GetPointsAttr().Get())
        np.testing.assert_allclose(np.asarray(pv.Get()), 200.0, rtol=1e-3)
        np.testing.assert_allclose(np.asarray(api.GetPrimvar("luxsim:luminance").Get()), 200.0 / np.pi, rtol=1e-3)
        assert len(api.GetPrimvar("displayColor").Get()) == len(pv.Get())
        src_prim = prim.GetRelationship("luxsim:sourcePrim").GetTargets()[0]
        assert UsdGeom.Imageable(stage.GetPrimAtPath(src_prim)).ComputeVisibility() == UsdGeom.Tokens.invisible
    g = res.grids[0]
    sensors = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(g.path)).GetPrimvar("luxsim:illuminance").Get()
    np.testing.assert_allclose(np.asarray(sensors), g.illuminance_lux, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(sensors), 200.0, rtol=1e-3)


@pytest.fixture(scope="module")
def office_baked(tmp_path_factory):
    d = tmp_path_factory.mktemp("bake")
    src = example_path("office")
    before = _sha(src)
    baked = luxsim.bake(src, d / "OUT.usda", quality="draft", seed=4)
    paths = baked.results.write(d / "solve")
    return src, before, baked, json.loads(paths["results"].read_text()), d


def test_office_round_trip_grids_equal_results_json(office_baked):
    src, before, baked, rj, d = office_baked
    assert _sha(src) == before  # the input's bytes never change
    layer = Sdf.Layer.FindOrOpen(str(baked.layer))
    sub = layer.subLayerPaths[0]
    assert not Path(sub).is_absolute() and (d / sub).resolve() == Path(src).resolve()
    meta = layer.customLayerData["luxsim"]
    assert (meta["quality"], meta["seed"], meta["version"]) == ("draft", 4, luxsim.__version__)
    assert set(meta["errors"]) >= {"solverResidual", "energyBalanceResidual", "ci95", "warnings"}
    stage = Usd.Stage.Open(str(baked.layer))
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0 and UsdGeom.GetStageUpAxis(stage) == "Z"
    for g in rj["grids"]:
        prim = stage.GetPrimAtPath(g["path"])
        E = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("luxsim:illuminance").Get(), dtype=np.float64)
        np.testing.assert_allclose(E, g["illuminance_lux"], rtol=1e-6)  # float32 in USD
        ci = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("luxsim:ci95").Get(), dtype=np.float64)
        np.testing.assert_allclose(ci, g["ci95_lux"], rtol=1e-6)
        assert prim.GetAttribute("luxsim:stats:E_avg").Get() == pytest.approx(g["stats"]["E_avg_lux"], rel=1e-12)
        assert prim.GetAttribute("luxsim:stats:U0").Get() == pytest.approx(g["stats"]["U0"], rel=1e-12)


def test_office_round_trip_surface_means_equal_the_patch_solution(office_baked):
    """On each surface (and side) the area-weighted mean of the baked per-vertex illuminance
    -- the exact integral of its Gouraud interpolation over the baked triangles -- equals the
    patch solution's area-weighted mean (patches.csv) within 1 % (the construction keeps it
    exactly; float32 storage leaves ~1e-7)."""
    _, _, baked, _, d = office_baked
    res = baked.results
    t = res.patch_table
    n_front = res.patches["front"]
    stage = Usd.Stage.Open(str(baked.layer))
    meshes = _baked_meshes(stage)
    openings = {l["path"] for l in res.luminaires}  # the lights' luminous openings: surfaces, not baked
    assert len(meshes) == len([s for s in res.surfaces if s["path"] not in openings]) == 7
    worst = 0.0
    for prim in meshes:
        src = str(prim.GetRelationship("luxsim:sourcePrim").GetTargets()[0])
        back = prim.GetName().endswith("_back")
        sel = (t["prim"] == src) & ((np.arange(len(t["prim"])) >= n_front) == back)
        a = t["area_m2"][sel]
        ref = float((a * t["illuminance_lux"][sel]).sum() / a.sum())
        mean, area = _gouraud_mean(prim)
        assert area == pytest.approx(a.sum(), rel=1e-5)
        worst = max(worst, abs(mean / ref - 1))
        lum, _ = _gouraud_mean(prim, "luxsim:luminance")
        assert lum == pytest.approx(float((a * t["luminance_cd_m2"][sel]).sum() / a.sum()), rel=1e-2)
    print(f"largest relative difference of a surface mean: {worst:.2e}")
    assert worst < 0.01


def test_result_layer_passes_usd_validation(office_baked):
    _, _, baked, _, _ = office_baked
    assert _validation_errors(baked.layer) == []


def test_bake_is_deterministic_for_a_seed(tmp_path):
    """Bake twice with one seed (into sibling folders, so the relative sublayer path is the
    same): byte-identical layers apart from the run id (customLayerData.luxsim.run_id, unique per
    run, docs/output-set.md); another seed changes them."""
    import re
    rid = re.compile(rb'string run_id = "(\d{8}T\d{6}Z-\d+-[0-9a-f]{6})"')
    src = example_path("office")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = luxsim.bake(src, tmp_path / "a" / "OUT.usda", quality="draft", seed=4, mesh_error=False).layer
    b = luxsim.bake(src, tmp_path / "b" / "OUT.usda", quality="draft", seed=4, mesh_error=False).layer
    ids = [rid.findall(x.read_bytes()) for x in (a, b)]
    assert len(ids[0]) == len(ids[1]) == 1 and ids[0] != ids[1]
    assert rid.sub(b"ID", a.read_bytes()) == rid.sub(b"ID", b.read_bytes())
    c = luxsim.bake(src, tmp_path / "a" / "other.usda", quality="draft", seed=5, mesh_error=False).layer
    assert c.read_bytes() != a.read_bytes()


def test_bake_cli_and_bad_input(tmp_path, capsys):
    from luxsim_cli.main import main
    from usdtools import box_room, new_stage, rect_light
    path = tmp_path / "room.usda"
    stage = new_stage(path)
    box_room(stage, "/World/Room", (4, 3, 2.8))
    rect_light(stage, "/World/Lamp", (2, 1.5, 2.7), 0.6, 0.6, flux=3000)
    stage.GetRootLayer().Save()
    before = _sha(path)
    out = tmp_path / "lit.usda"
    assert main(["bake", str(path), "-o", str(out), "--quality", "draft", "--seed", "3", "--patch-edge", "0.5",
                 "--no-mesh-error", "--quiet"]) == 0
    assert _sha(path) == before
    composed = Usd.Stage.Open(str(out))
    assert composed.GetPrimAtPath("/luxsim/Workplane").IsA(UsdGeom.Points)  # a generated grid is defined
    assert json.loads(Sdf.Layer.FindOrOpen(str(out)).customLayerData["luxsim"]["qualitySettings"])[
        "patch_edge_m"] == 0.5
    capsys.readouterr()
    assert main(["bake", str(path), "-o", str(path), "--quality", "draft", "--quiet"]) == 2
    assert str(path) in capsys.readouterr().err and _sha(path) == before
    assert main(["bake", str(tmp_path / "missing.usda"), "-o", str(out), "--quiet"]) == 2
    assert "missing.usda" in capsys.readouterr().err
    assert main(["bake", str(path), "-o", str(tmp_path / "lit.json"), "--quality", "draft", "--quiet"]) == 2
    assert main(["bake", str(path), "-o", str(out), "--patch-edge", "-1", "--quiet"]) == 2
    assert "--patch-edge" in capsys.readouterr().err
    # solving the result layer itself would light the baked copies (the originals are hidden): refused
    assert main(["solve", str(out), "--out", str(tmp_path / "again"), "--quality", "draft", "--quiet"]) == 2
    assert "/luxsim/Baked" in capsys.readouterr().err


def test_instances_point_instancer_cube_and_two_sided_surfaces_are_baked(tmp_path):
    """Instance proxies (de-instanced in the layer, the lit prim hidden), PointInstancer instances (``PI[k]`` ->
    ``PI_k`` + luxsim:sourceInstance), a Cube (no points: the patch mesh carries it) and a
    two-sided table top (front and ``_back`` meshes, each keeping its side's patch mean)."""
    from usdtools import box_room, mesh, new_stage, rect_light
    from pxr import Gf
    path = tmp_path / "inst.usda"
    st = new_stage(path)
    box_room(st, "/World/Room", (4, 3, 2.8))
    rect_light(st, "/World/Lamp", (2, 1.5, 2.7), 0.6, 0.6, flux=3000)
    cube = UsdGeom.Cube.Define(st, "/World/Box")
    cube.CreateSizeAttr(0.4)
    UsdGeom.Xformable(cube).AddTranslateOp().Set(Gf.Vec3d(1, 1, 0.5))
    cube.GetPrim().CreateAttribute("luxsim:reflectance", Sdf.ValueTypeNames.Float, custom=True).Set(0.3)
    mesh(st, "/Proto/Top", [(0, 0, 0.7), (0.5, 0, 0.7), (0.5, 0.5, 0.7), (0, 0.5, 0.7)], [4], range(4),
         reflectance=0.5, double_sided=True)
    st.GetPrimAtPath("/Proto").SetSpecifier(Sdf.SpecifierClass)
    for k in range(2):
        p = st.DefinePrim(f"/World/Table{k}")
        p.GetReferences().AddInternalReference("/Proto")
        p.SetInstanceable(True)
        UsdGeom.Xformable(p).AddTranslateOp().Set(Gf.Vec3d(2.5 + 0.7 * k, 1.0, 0))
    pi = UsdGeom.PointInstancer.Define(st, "/World/PI")
    mesh(st, "/World/PI/Protos/Q", [(0, 0, 0), (0.3, 0, 0), (0.3, 0.3, 0), (0, 0.3, 0)], [4], range(4), reflectance=0.5)
    pi.CreatePrototypesRel().SetTargets(["/World/PI/Protos/Q"])
    pi.CreateProtoIndicesAttr([0, 0])
    pi.CreatePositionsAttr([Gf.Vec3f(0.5, 2, 1.0), Gf.Vec3f(1.5, 2, 1.2)])
    st.GetRootLayer().Save()
    baked = luxsim.bake(path, tmp_path / "lit.usda", quality="draft", mesh_error=False)
    assert _validation_errors(baked.layer) == []
    stage = Usd.Stage.Open(str(baked.layer))
    meta = Sdf.Layer.FindOrOpen(str(baked.layer)).customLayerData["luxsim"]
    assert {"/World/Table0/Top", "/World/Table1/Top", "/World/PI", "/World/Box"} <= set(meta["hidden"])
    assert not stage.GetPrimAtPath("/World/Table0").IsInstanceable()  # in the result layer only
    assert Usd.Stage.Open(str(path)).GetPrimAtPath("/World/Table0").IsInstanceable()
    assert stage.GetPrimAtPath(BAKED_SCOPE + "/World/PI_1").GetAttribute("luxsim:sourceInstance").Get() == 1
    assert stage.GetPrimAtPath(BAKED_SCOPE + "/World/Box").IsA(UsdGeom.Mesh)
    t, nf = baked.results.patch_table, baked.results.patches["front"]
    for name, back in (("Top", False), ("Top_back", True)):
        prim = stage.GetPrimAtPath(f"{BAKED_SCOPE}/World/Table0/{name}")
        sel = (t["prim"] == "/World/Table0/Top") & ((np.arange(len(t["prim"])) >= nf) == back)
        ref = float((t["area_m2"][sel] * t["illuminance_lux"][sel]).sum() / t["area_m2"][sel].sum())
        assert _gouraud_mean(prim)[0] == pytest.approx(ref, rel=1e-5)
    top = _gouraud_mean(stage.GetPrimAtPath(f"{BAKED_SCOPE}/World/Table0/Top"))[0]
    under = _gouraud_mean(stage.GetPrimAtPath(f"{BAKED_SCOPE}/World/Table0/Top_back"))[0]
    assert top > 2 * under  # the lit face and the shaded underside were not averaged together
