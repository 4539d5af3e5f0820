"""``luxsim tradeoff``: presets run in their own processes, compared with another seed, a table,
a PNG, tradeoff.json and the recommendation of the fastest preset within the tolerance.

The real runs (a small lit room at draft and standard, reference standard) are made once; the
tests that vary the tolerance replay those runs' outputs through ``run_tradeoff`` instead of
solving again.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import jsonschema
import numpy as np
import pytest

from luxsim.errors import InputError, LuxsimError
from luxsim import tradeoff as T
from luxsim.tradeoff import TradeoffRow, recommend, run_tradeoff

PRESETS = ("draft", "standard")


def _room(path) -> None:
    from usdtools import box_room, new_stage, rect_light, sensors
    st = new_stage(path)
    box_room(st, "/World/Room", (3.0, 2.5, 2.5), rho=0.6)
    rect_light(st, "/World/Light", (1.5, 1.25, 2.49), 0.6, 0.6, flux=3000.0)
    pts = [(0.5 + 0.5 * i, 0.45 + 0.4 * j, 0.8) for i in range(5) for j in range(5)]
    sensors(st, "/World/Sensors", pts, [(0, 0, 1)] * len(pts))
    st.GetRootLayer().Save()


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    """One real run of draft and standard against standard (seed 10000), its files and its raw runs."""
    tmp = tmp_path_factory.mktemp("tradeoff")
    scene = tmp / "room.usda"
    _room(scene)
    raw, seen = {}, []
    real = T._run_in_child

    def recording(scene_path, preset, seed, report):
        raw[preset, seed] = out = real(scene_path, preset, seed, report)
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(T, "_run_in_child", recording)
        res = run_tradeoff(scene, presets=PRESETS, reference="standard", tolerance=0.01, runs=1,
                           progress=lambda stage, f: seen.append((stage, f)))
    paths = res.write(tmp / "out")
    return {"scene": scene, "res": res, "paths": paths, "raw": raw, "progress": seen, "out": tmp / "out"}


@pytest.fixture
def replay(measured, monkeypatch):
    """``run_tradeoff`` without solving: each (preset, seed) returns the measured run's output."""
    monkeypatch.setattr(T, "_run_in_child", lambda scene, preset, seed, report: measured["raw"][preset, seed])
    return measured


def _rows(res):
    return {r.preset: r for r in res.rows}


def test_table_has_a_row_per_preset_with_time_memory_and_patches(measured):
    res = measured["res"]
    assert [r.preset for r in res.rows] == list(PRESETS)
    for r in res.rows:
        assert r.wall_s > 0 and r.peak_rss_mib > 0 and r.patches > 0 and r.seeds == (0,)
        assert r.ci95_median_rel > 0 and 0 < r.mean_error_rel <= r.max_error_rel
    rows = _rows(res)
    assert rows["draft"].patches < rows["standard"].patches
    assert res.sensors_compared == 25 and res.sensors_skipped == 0
    # each run is its own process: three runs (reference + two), three peak-memory figures
    assert len(measured["raw"]) == 3 and {s for _, s in measured["raw"]} == {0, T.REFERENCE_SEED_OFFSET}
    table = res.markdown_table().splitlines()
    assert table[0] == ("| preset | patches | time (s, median) | peak RSS (MiB) | max error | mean error "
                        "| median ci95 | meets tolerance |")
    assert len(table) == 2 + len(PRESETS) and table[2].startswith("| draft | ")
    fractions = [f for _, f in measured["progress"]]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0


def test_reference_preset_row_is_the_seed_to_seed_difference(measured):
    res = measured["res"]
    std = _rows(res)["standard"]
    assert res.reference == "standard" and res.reference_seed not in std.seeds
    assert 0 < std.max_error_rel < 0.05  # two seeds differ (independent noise), but only by noise
    assert "two of its seeds" in res.note


def test_png_is_a_valid_image_of_the_written_size(measured):
    import OpenImageIO as oiio
    png = measured["paths"]["png"]
    assert png.name == "tradeoff.png" and png.stat().st_size > 1000
    inp = oiio.ImageInput.open(str(png))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    pixels = inp.read_image(oiio.UINT8)
    inp.close()
    h, w, _ = measured["res"].chart().shape
    assert (spec.width, spec.height, spec.nchannels) == (w, h, 3) == (800, 520, 3)
    assert pixels.shape == (h, w, 3) and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 10  # drawn on
    assert not list(measured["out"].glob(".*tmp*"))


def test_json_and_png_are_one_set_with_the_run_id(measured):
    from test_output_sets_commands import image_attr, manifest_of
    rid, doc = manifest_of(measured["out"], "tradeoff.json", {"tradeoff.png"})
    assert rid in image_attr(measured["paths"]["png"], "ImageDescription")
    assert doc["recommended"] == measured["res"].recommended
    assert sorted(p.name for p in measured["out"].parent.iterdir() if p.name.startswith("out")) == ["out"]


def test_json_validates_against_its_fields(measured):
    doc = json.loads(measured["paths"]["json"].read_text())
    jsonschema.validate(doc, T.JSON_SCHEMA)
    names = {f.name for f in dataclasses.fields(T.TradeoffResult)}
    assert set(T.JSON_SCHEMA["properties"]) == names | {"units", "luxsim_version", "run_id", "files"}
    assert set(T.JSON_SCHEMA["properties"]["rows"]["items"]["properties"]) == \
        {f.name for f in dataclasses.fields(TradeoffRow)}
    assert [TradeoffRow(**dict(r, seeds=tuple(r["seeds"]))) for r in doc["rows"]] == list(measured["res"].rows)
    assert doc["recommended"] == measured["res"].recommended and doc["tolerance_rel"] == 0.01
    bad = dict(doc, rows=[dict(doc["rows"][0], wall_s=-1.0)])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, T.JSON_SCHEMA)


def test_recommends_the_fastest_preset_within_the_tolerance(replay):
    rows = _rows(replay["res"])
    d, s = rows["draft"], rows["standard"]
    assert s.max_error_rel < d.max_error_rel, "premise: standard is closer to the reference than draft"
    assert d.wall_s < s.wall_s, "premise: draft is faster than standard"
    only_standard = (s.max_error_rel + d.max_error_rel) / 2
    both = min(0.99, 1.5 * d.max_error_rel)
    for tol, expected, meets in [(only_standard, "standard", {"standard"}), (both, "draft", {"draft", "standard"})]:
        res = run_tradeoff(replay["scene"], presets=PRESETS, reference="standard", tolerance=tol)
        assert res.recommended == expected, (tol, res.reason)
        assert {r.preset for r in res.rows if r.meets_tolerance} == meets
        assert res.reason.startswith(f"{expected} is the fastest preset")
    res = run_tradeoff(replay["scene"], presets=PRESETS, reference="standard", tolerance=s.max_error_rel / 2)
    assert res.recommended is None and "most accurate is standard" in res.reason
    assert not any(r.meets_tolerance for r in res.rows)


def test_cli_prints_the_table_and_the_recommendation(replay, tmp_path, capsys):
    from luxsim_cli import tradeoff as cli
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command"))
    out = tmp_path / "cli-out"
    args = parser.parse_args(["tradeoff", str(replay["scene"]), "--presets", "draft,standard",
                              "--reference", "standard", "--tolerance", "0.5", "--out", str(out), "--quiet"])
    assert cli.run(args) == 0
    text = capsys.readouterr().out
    assert "| preset | patches | time (s, median) | peak RSS (MiB) |" in text and "| standard | " in text
    assert "recommendation: draft: draft is the fastest preset" in text
    assert (out / "tradeoff.json").is_file() and (out / "tradeoff.png").is_file()
    args.tolerance = 1.5
    with pytest.raises(LuxsimError, match="--tolerance"):
        cli.run(args)


def _row(preset, wall_s, max_err):
    return TradeoffRow(preset=preset, patches=1, wall_s=wall_s, peak_rss_mib=100.0, max_error_rel=max_err,
                       mean_error_rel=max_err / 3, ci95_median_rel=max_err, meets_tolerance=False, seeds=(0,))


def test_recommendation_rule_on_made_up_rows():
    rows = [_row("slow-exact", 50.0, 0.001), _row("fast-rough", 1.0, 0.05), _row("mid", 5.0, 0.008),
            _row("mid-slower", 9.0, 0.004)]
    assert recommend(rows, 0.01)[0] == "mid"  # fastest among those within 1 %, not the most accurate
    assert recommend(rows, 0.005)[0] == "mid-slower"
    assert recommend(rows, 0.0011)[0] == "slow-exact"
    assert recommend(rows, 0.05)[0] == "fast-rough"  # <= tolerance counts as meeting it
    assert recommend(rows[::-1], 0.01)[0] == "mid"  # order of the rows does not matter
    name, reason = recommend(rows, 0.0005)
    assert name is None and "no preset meets" in reason and "most accurate is slow-exact" in reason


@pytest.mark.parametrize("kwargs, names", [
    ({"scene_path": "missing/room.usda"}, "missing/room.usda"),
    ({"presets": ("draft", "ultra")}, "--presets ultra"),
    ({"presets": "draft,,standard"}, "--presets"),
    ({"presets": ("draft", "draft")}, "--presets draft,draft"),
    ({"reference": "best"}, "--reference best"),
    ({"tolerance": 0.0}, "--tolerance"), ({"tolerance": 1.0}, "--tolerance"),
    ({"tolerance": -0.1}, "--tolerance"), ({"tolerance": float("nan")}, "--tolerance"),
    ({"runs": 0}, "--runs"), ({"seed": -1}, "--seed"),
])
def test_bad_input_raises_input_error_naming_it(tmp_path, kwargs, names, monkeypatch):
    monkeypatch.setattr(T, "_run_in_child", lambda *a: pytest.fail("solved despite bad input"))
    scene = tmp_path / "room.usda"
    scene.write_text("#usda 1.0\n")
    args = {"scene_path": scene, "presets": PRESETS, "reference": "standard", **kwargs}
    with pytest.raises(InputError) as e:
        run_tradeoff(**args)
    assert names in str(e.value)


def test_scene_folder_and_unreadable_stage_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not a file"):
        run_tradeoff(tmp_path)
    junk = tmp_path / "junk.usda"
    junk.write_text("#usda 1.0\n(((( not usd\n")
    with pytest.raises(InputError, match="junk.usda"):  # raised in the child, re-raised here
        run_tradeoff(junk, presets=("draft",), reference="draft")


def test_tradeoff_tolerance_takes_a_percentage_as_the_readme_writes_it():
    """``luxsim tradeoff room.usda --tolerance 1%`` (README): the same parser as --target-error."""
    from luxsim_cli.main import build_parser
    p = build_parser()
    assert p.parse_args(["tradeoff", "x.usda", "--tolerance", "1%"]).tolerance == pytest.approx(0.01)
    assert p.parse_args(["tradeoff", "x.usda", "--tolerance", "0.02"]).tolerance == pytest.approx(0.02)
    with pytest.raises(SystemExit) as e:
        p.parse_args(["tradeoff", "x.usda", "--tolerance", "150%"])
    assert e.value.code == 2
