"""Inputs never change and nothing is written outside --out (issue 13, item 7).

A stage with a sublayer, a photometric file, a texture and a readings CSV is hashed file by file
before and after ``solve``, ``report`` (of that solve), ``bake``, ``render``, ``batch`` (serial),
``calibrate`` (cheap settings), ``validate`` (one cheap case) and ``export radiance``; each command runs in a subprocess whose working folder and TMPDIR are empty
folders that must still be empty afterwards, and the folder holding the outputs must hold only
the output folders (no staging folder left beside them)."""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom, UsdLux, UsdShade

from calibration_rooms import reading_points, usd_room, write_readings_csv

ROOT = Path(__file__).resolve().parents[1]


def tree_hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file() and "__pycache__" not in p.parts}


def _inputs(d: Path) -> tuple[Path, Path]:
    d.mkdir()
    usd_room(d / "room.usda")
    shutil.copy(ROOT / "luxsim" / "examples" / "photometry" / "downlight_lambertian.ies", d / "lamp.ies")
    (d / "wood.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(64))  # a texture file (only its fallback is read)
    lights = Usd.Stage.CreateNew(str(d / "lights.usda"))
    UsdGeom.SetStageUpAxis(lights, UsdGeom.Tokens.z)
    L = UsdLux.SphereLight.Define(lights, "/World/Down")
    L.CreateRadiusAttr(0.05)
    L.GetPrim().CreateAttribute("luxsim:photometry:file", Sdf.ValueTypeNames.Asset, custom=True).Set("lamp.ies")
    UsdGeom.Xformable(L).AddTranslateOp().Set((1.0, 1.0, 2.7))
    UsdShade.Material.Define(lights, "/World/Looks/Wood")
    tex = UsdShade.Shader.Define(lights, "/World/Looks/Wood/Tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("wood.png")
    lights.GetRootLayer().Save()
    root = Usd.Stage.CreateNew(str(d / "scene.usda"))
    UsdGeom.SetStageUpAxis(root, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(root, 1.0)
    for sub in ("./lights.usda", "./room.usda"):
        root.GetRootLayer().subLayerPaths.append(sub)
    root.GetRootLayer().Save()
    pts, nrm = reading_points()
    csv_ = write_readings_csv(d / "readings.csv", pts, nrm, [300.0] * len(pts), cls="B")
    return d / "scene.usda", csv_


def test_no_command_changes_an_input_or_writes_outside_out(tmp_path):
    scene, csv_ = _inputs(tmp_path / "inputs")
    outs, cwd, tmp = tmp_path / "outs", tmp_path / "cwd", tmp_path / "tmp"
    for f in (outs, cwd, tmp):
        f.mkdir()
    before = tree_hashes(tmp_path / "inputs")
    val_before = tree_hashes(ROOT / "validation")
    assert {"scene.usda", "lights.usda", "room.usda", "lamp.ies", "wood.png", "readings.csv"} <= set(before)
    commands = {
        "solve": ["solve", str(scene), "--quality", "draft", "--no-mesh-error", "--quiet", "--out", str(outs / "solve")],
        "report": ["report", str(outs / "solve")],
        "bake": ["bake", str(scene), "-o", str(outs / "lit.usda"), "--quality", "draft", "--no-mesh-error", "--quiet"],
        "render": ["render", str(scene), "-o", str(outs / "view.exr"), "--width", "48", "--quality", "draft",
                   "--no-mesh-error", "--quiet"],
        "batch": ["batch", str(scene), "--out", str(outs / "batch"), "--quality", "draft", "--no-mesh-error",
                  "--serial"],
        "calibrate": ["calibrate", str(scene), "--measurements", str(csv_), "--quality", "draft", "--mcmc-quality",
                      "draft", "--walkers", "8", "--tau-factor", "2", "--max-time", "1", "--out", str(outs / "cal")],
        "validate": ["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", str(outs / "val")],
        "export": ["export", "radiance", str(scene), str(outs / "rad")],
    }
    env = dict(os.environ, TMPDIR=str(tmp))
    for name, argv in commands.items():
        r = subprocess.run([sys.executable, "-m", "luxsim_cli.main", *argv], cwd=cwd, env=env, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode in (0, 1), (name, r.stderr[-2000:])  # calibrate may call the readings inconsistent
        assert "Traceback" not in r.stderr, (name, r.stderr)
        assert tree_hashes(tmp_path / "inputs") == before, f"{name} changed an input"
        assert not list(cwd.iterdir()), f"{name} wrote into its working folder: {list(cwd.iterdir())}"
        assert not list(tmp.iterdir()), f"{name} left files in TMPDIR: {list(tmp.iterdir())}"
    assert sorted(p.name for p in outs.iterdir()) == ["batch", "cal", "lit.usda", "rad", "solve", "val", "view.exr",
                                                      "view.json", "view.png"]
    assert tree_hashes(ROOT / "validation") == val_before, "validate changed its case files or scenes"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cwd", "inputs", "outs", "tmp"]
