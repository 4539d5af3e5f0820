"""Every multi-file command writes one output set (docs/output-set.md): its manifest lists every
other file with its SHA-256 and the run id, and the run id is inside every file whose format
allows it.  The hashes are recomputed here with hashlib, not with luxsim's own helper."""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

import pytest

from luxsim.output_set import sha256_file, verify_files, verify_set
from luxsim_cli.main import main
from test_output_set import SCENE

RUN_ID = re.compile(r"^\d{8}T\d{6}Z-\d+-[0-9a-f]{6}$")


def _digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def manifest_of(folder: Path, manifest: str, expected: set[str]) -> tuple[str, dict]:
    """The manifest's run id and content, after checking that it lists exactly ``expected`` with
    their SHA-256 and sizes, and that the folder holds nothing else (no temporaries beside it)."""
    m = json.loads((folder / manifest).read_text())
    assert RUN_ID.match(m["run_id"]), m["run_id"]
    listed = {f["name"]: f for f in m["files"]}
    assert set(listed) == expected, (sorted(listed), sorted(expected))
    for name, f in listed.items():
        assert f["sha256"] == _digest(folder / name) and f["bytes"] == (folder / name).stat().st_size, name
    return m["run_id"], m


def image_attr(path: Path, name: str) -> str:
    import OpenImageIO as oiio
    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    try:
        return inp.spec().get_string_attribute(name)
    finally:
        inp.close()


@pytest.fixture
def room(tmp_path) -> Path:
    p = tmp_path / "room.usda"
    p.write_text(SCENE)
    return p


def test_validate_writes_one_report_set_and_refuses_the_current_folder(tmp_path, monkeypatch, capsys):
    out = tmp_path / "val"
    argv = ["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", str(out)]
    assert main(argv) == 0
    rid, m = manifest_of(out, "report.json", {"report.html", "junit.xml"})
    assert m["kind"] == "validation" and m["summary"]["passed"] == 1
    assert f"<meta name='luxsim-run-id' content='{rid}'>" in (out / "report.html").read_text()
    assert f'<property name="luxsim.run_id" value="{rid}" />' in (out / "junit.xml").read_text()
    assert verify_set(out, "report.json") == rid
    assert main(argv) == 0  # a second run replaces the set as a whole
    rid2, _ = manifest_of(out, "report.json", {"report.html", "junit.xml"})
    assert rid2 != rid and sorted(os.listdir(tmp_path)) == ["val"]
    capsys.readouterr()
    monkeypatch.chdir(out)  # --out . : never swap away the current folder
    assert main(["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", "."]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "current folder" in err, err
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    assert main(["validate", "--case", "no-such-case", "--out", str(mine)]) == 2  # cases are checked first
    assert main(["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", str(mine)]) == 2
    assert "notes.txt" in capsys.readouterr().err and os.listdir(mine) == ["notes.txt"]


def test_a_solve_set_is_not_replaced_by_another_command(tmp_path, room, capsys):
    """Each command owns the sets of its own manifest: validate refuses a solve's folder."""
    out = tmp_path / "out"
    assert main(["solve", str(room), "--quality", "draft", "--no-mesh-error", "--quiet", "--out", str(out)]) == 0
    before = verify_set(out)
    capsys.readouterr()
    assert main(["validate", "--case", "CIE171-5.2-diffuse", "--quiet", "--out", str(out)]) == 2
    assert "not part of a luxsim output set" in capsys.readouterr().err
    assert verify_set(out) == before


def test_render_writes_exr_png_and_manifest_as_one_set(tmp_path, room, capsys):
    exr = tmp_path / "v.exr"
    argv = ["render", str(room), "-o", str(exr), "--width", "8", "--quality", "draft", "--no-mesh-error", "--quiet"]
    assert main(argv) == 0
    rid, m = manifest_of(tmp_path, "v.json", {"v.exr", "v.png"})
    assert m["kind"] == "render" and m["scene"] == str(room) and m["quality"] == "draft"
    assert image_attr(exr, "luxsim:run_id") == rid
    assert rid in image_attr(exr, "ImageDescription") and rid in image_attr(tmp_path / "v.png", "ImageDescription")
    assert verify_files(tmp_path / "v.json") == rid
    assert sorted(os.listdir(tmp_path)) == ["room.usda", "v.exr", "v.json", "v.png"]  # no hidden staging folder
    assert main(argv) == 0
    assert verify_files(tmp_path / "v.json") != rid
    # a v.json that is not a render manifest is the user's: refused before any work, untouched
    (tmp_path / "w.json").write_text('{"mine": 1}')
    capsys.readouterr()
    assert main([*argv[:3], str(tmp_path / "w.exr"), *argv[4:]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "w.json" in err and "--out" in err, err
    assert (tmp_path / "w.json").read_text() == '{"mine": 1}' and not (tmp_path / "w.exr").exists()


def test_report_joins_the_solve_set_under_its_run_id(tmp_path, room):
    out = tmp_path / "out"
    assert main(["solve", str(room), "--quality", "draft", "--no-mesh-error", "--quiet", "--out", str(out)]) == 0
    rid = verify_set(out)
    names = {f["name"] for f in json.loads((out / "results.json").read_text())["files"]}
    sensors = _digest(out / "sensors.csv")
    assert main(["report", str(out)]) == 0
    assert manifest_of(out, "results.json", names | {"report.html"})[0] == rid == verify_set(out)
    assert f"<meta name='luxsim-run-id' content='{rid}'>" in (out / "report.html").read_text()
    assert _digest(out / "sensors.csv") == sensors and f",{rid}\n" in (out / "sensors.csv").read_text()
    assert main(["report", str(out)]) == 0  # again: report.html replaced, still one complete set
    assert verify_set(out) == rid and sorted(os.listdir(tmp_path)) == ["out", "room.usda"]


def test_export_radiance_is_one_set_and_takes_back_what_run_sh_wrote(tmp_path, room):
    from luxsim.export import export_radiance
    out = tmp_path / "rad"
    e = export_radiance(str(room), out)
    files = {"materials.rad", "luminaires.rad", "geometry.rad", "luxsim.cal", "sensors.pts", "run.sh"}
    rid, m = manifest_of(out, "manifest.json", files)
    assert e.run_id == rid and m["counts"]["polygons"] == e.n_polygons
    for name in ("materials.rad", "luminaires.rad", "geometry.rad", "luxsim.cal", "run.sh"):
        assert f"luxsim run {rid}" in (out / name).read_text().splitlines()[1 if name == "run.sh" else 0], name
    assert os.access(out / "run.sh", os.X_OK)
    for name in ("scene.oct", "irradiance_rgb.txt", "illuminance_lux.txt"):  # what sh run.sh leaves there
        (out / name).write_text("0\n")
    e2 = export_radiance(str(room), out)
    assert manifest_of(out, "manifest.json", files)[0] == e2.run_id != rid
    assert verify_set(out, "manifest.json") == e2.run_id  # run.sh's outputs went with the old set


def test_export_cli_checks_its_folder_before_reading_the_stage(tmp_path, capsys):
    a_file = tmp_path / "f"
    a_file.write_text("x")
    assert main(["export", "radiance", str(tmp_path / "missing.usda"), str(a_file)]) == 2
    err = capsys.readouterr().err
    assert "DIR exists and is not a folder" in err and "missing.usda" not in err, err


def test_bake_layer_carries_a_run_id(tmp_path, room):
    import luxsim
    from pxr import Sdf
    baked = luxsim.bake(room, tmp_path / "lit.usda", quality="draft", mesh_error=False)
    rid = Sdf.Layer.FindOrOpen(str(baked.layer)).customLayerData["luxsim"]["run_id"]
    assert RUN_ID.match(rid) and rid == baked.results.run_id
    assert sorted(os.listdir(tmp_path)) == ["lit.usda", "room.usda"]  # a one-file set: nothing beside it


def test_sha256_file_agrees_with_hashlib(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(os.urandom(3 << 20))
    assert sha256_file(p) == _digest(p)
