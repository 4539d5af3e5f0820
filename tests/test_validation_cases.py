"""The validation suite as data: case files, generated scenes, references, overrides, reports."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from luxsim.errors import InputError
from luxsim.report.document import build_report
from luxsim.report.render import render_html, render_junit
from luxsim_validation import build_scenes
from luxsim_validation.context import Context
from luxsim_validation.loading import load_cases
from luxsim_validation.overrides import parse_override
from luxsim_validation.runners import run_case

ROOT = Path(__file__).resolve().parents[1]
VAL = ROOT / "validation"


def test_case_files_match_their_schema_and_are_labelled_honestly():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((VAL / "case.schema.json").read_text())
    files = sorted((VAL / "cases").glob("*.json"))
    assert len(files) >= 9
    for f in files:
        c = json.loads(f.read_text())
        jsonschema.validate(c, schema)
        # nothing in the suite is a measurement; computed references say so
        assert c["compares_against"]["type"] != "measurement", f.name
        if c["compares_against"]["type"] == "independent computed reference":
            assert "NOT a measurement" in c["compares_against"]["label"], f.name
        assert (VAL / c["scene"]).is_file(), c["scene"]


def test_both_suites_load_and_cover_the_required_cases():
    for suite in ("quick", "full"):
        ids = {c["id"] for c in load_cases(suite=suite)}
        assert {"CIE171-5.2-diffuse", "CIE171-5.3-diffuse", "CIE171-5.8", "furnace", "lumen-round-trip",
                "cornell-mitsuba", "cornell-input-uncertainty", "cornell-calibration", "cornell-sbc"} <= ids
    full = {c["id"]: c for c in load_cases(suite="full")}
    assert full["cornell-sbc"]["settings"]["full"]["n_trials"] >= 100
    assert full["cornell-sbc"]["settings"]["full"]["coverage_band"] == [0.80, 0.97]
    assert full["cornell-mitsuba"]["settings"]["full"]["quality"]["preset"] == "high"
    assert full["cornell-mitsuba"]["tolerance"]["relative"] == 0.02


def test_scenes_are_generated_deterministically(tmp_path):
    """validation/scenes/ is what build_scenes.py writes, byte for byte (rerun it after data changes)."""
    build_scenes.build_all(tmp_path)
    for name in build_scenes.SCENE_FILES + build_scenes.IES_FILES:
        assert (tmp_path / name).read_bytes() == (VAL / "scenes" / name).read_bytes(), name


def test_references_come_from_the_data_files():
    pub = {c["id"]: c for c in json.loads((VAL / "cie171" / "public_cases.json").read_text())["cases"]}
    cs = {c["id"]: c for c in load_cases(suite="quick")}
    v52 = cs["CIE171-5.2-diffuse"]["reference"]["values"]
    assert [v["value"] for v in v52] == [p["E_lux"] for p in pub["CIE171-5.2-diffuse"]["points"]]
    assert [v["published"] for v in v52] == [p["E_published_lux"] for p in pub["CIE171-5.2-diffuse"]["points"]]
    v58 = cs["CIE171-5.8"]["reference"]["values"]
    for v, r in zip(v58, pub["CIE171-5.8"]["reference_average"]):
        assert v["value"] == pytest.approx(r["rho"] * 10000 / (96 * (1 - r["rho"])), rel=1e-6)
    assert [v["rho"] for v in v58] == [0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95]


def test_cornell_scene_holds_the_reference_check_points():
    from luxsim.usd.read import read_stage
    cp = json.loads((VAL / "cornell_box" / "reference" / "check_points.json").read_text())["points"]
    sc = read_stage(VAL / "scenes" / "cornell_box.usda")
    g = {g.path: g for g in sc.grids}["/World/Grids/CheckPoints"]
    assert np.allclose(g.points_m, [p["position_m"] for p in cp], atol=2e-6, rtol=0)
    assert np.allclose(g.normals, [p["normal"] for p in cp], atol=1e-6)
    ref = VAL / "cornell_box" / "reference" / "mitsuba_reference.json"
    if ref.exists():
        assert [p["label"] for p in json.loads(ref.read_text())["points"]] == [p["label"] for p in cp]


def test_overrides():
    assert parse_override('a-b:reference.values.0.value=1.5') == ("a-b", "reference.values.0.value", 1.5)
    assert parse_override("x:tolerance.description=some text") == ("x", "tolerance.description", "some text")
    with pytest.raises(InputError):
        parse_override("no-colon-or-equals")
    c = load_cases(suite="quick", only=["CIE171-5.2-diffuse"],
                   overrides=["CIE171-5.2-diffuse:reference.values.3.value=80"])[0]
    assert c["reference"]["values"][3]["value"] == 80
    assert c["_overrides"] == ["reference.values.3.value=80"]
    with pytest.raises(InputError, match="no case"):
        load_cases(suite="quick", overrides=["nope:reference.values.0.value=1"])
    with pytest.raises(InputError, match="no list item"):
        load_cases(suite="quick", only=["CIE171-5.2-diffuse"],
                   overrides=["CIE171-5.2-diffuse:reference.values.99.value=1"])
    with pytest.raises(InputError, match="unknown suite"):
        load_cases(suite="nightly")
    with pytest.raises(InputError, match="unknown case"):
        load_cases(suite="quick", only=["nope"])


def test_bad_case_file_is_input_error(tmp_path):
    (tmp_path / "bad.json").write_text('{"id": "x", "title": "t"')
    with pytest.raises(InputError, match="bad.json:1"):
        load_cases(tmp_path)
    (tmp_path / "bad.json").write_text(json.dumps({"id": "x"}))
    with pytest.raises(InputError, match="missing field"):
        load_cases(tmp_path)


@pytest.fixture(scope="module")
def cheap_results():
    ctx = Context("quick")
    cs = load_cases(suite="quick", only=["CIE171-5.2-diffuse", "CIE171-5.3-diffuse", "CIE171-5.8", "furnace",
                                          "lumen-round-trip"])
    return [run_case(c, ctx) for c in cs]


def test_closed_form_cases_pass_at_quick_quality(cheap_results):
    for r in cheap_results:
        print(r.id, r.status, r.metrics.get("max_abs_error_rel"), r.message)
        assert r.status == "pass", (r.id, r.message)
    by = {r.id: r for r in cheap_results}
    assert max(abs(x.error_rel) for x in by["CIE171-5.2-diffuse"].rows) < 0.005
    assert max(abs(x.error_rel) for x in by["CIE171-5.3-diffuse"].rows) < 0.005
    assert len(by["CIE171-5.8"].rows) == 11 and max(abs(x.error_rel) for x in by["CIE171-5.8"].rows) < 0.005
    assert by["CIE171-5.8"].metrics["surfaces_crosscheck"]["rel_diff"] < 1e-9
    assert max(abs(x.error_rel) for x in by["furnace"].rows) < 0.001


def test_a_wrong_reference_fails_and_is_named():
    ctx = Context("quick")
    c = load_cases(suite="quick", only=["CIE171-5.3-diffuse"],
                   overrides=["CIE171-5.3-diffuse:reference.values.2.value=90"])[0]
    r = run_case(c, ctx)
    assert r.status == "fail"
    assert "C:" in r.message
    rep = build_report([r], kind="validation", suite="quick", wall_time_s=1.0)
    assert not rep["passed"] and rep["summary"]["failed_ids"] == ["CIE171-5.3-diffuse"]
    junit = ET.fromstring(render_junit(rep))
    tc = junit.find(".//testcase")
    assert tc.get("name") == "CIE171-5.3-diffuse" and tc.find("failure") is not None


def test_runner_exception_is_an_error_not_a_crash(tmp_path):
    c = load_cases(suite="quick", only=["furnace"], overrides=["furnace:scene=scenes/missing.usda"])[0]
    r = run_case(c, Context("quick"))
    assert r.status == "error" and "missing.usda" in r.message


def test_report_is_schema_valid_and_html_has_tables_and_plots(cheap_results):
    jsonschema = pytest.importorskip("jsonschema")
    rep = build_report(cheap_results, kind="validation", suite="quick", wall_time_s=3.0)
    schema = json.loads((ROOT / "schemas" / "report.schema.json").read_text())
    jsonschema.validate(json.loads(json.dumps(rep, allow_nan=False)), schema)
    html = render_html(rep, {r.id: r.plots for r in cheap_results})
    assert html.count("<svg") >= len(cheap_results) and "CIE171-5.8" in html and "closed form" in html
    junit = ET.fromstring(render_junit(rep))
    assert len(junit.findall(".//testcase")) == len(cheap_results)
    assert junit.get("failures") == "0"


def test_uncertainty_checks_share_the_cornell_case_quality():
    """The emcee checks anchor to the same nominal preparation as cornell-mitsuba (one prepare per suite)."""
    for suite in ("quick", "full"):
        cs = {c["id"]: c for c in load_cases(suite=suite)}
        q = cs["cornell-mitsuba"]["settings"][suite]["quality"]
        for cid in ("cornell-input-uncertainty", "cornell-calibration", "cornell-sbc"):
            st = cs[cid]["settings"][suite]
            assert st["nominal"] == q and st.get("seed", 1) == cs["cornell-mitsuba"]["settings"][suite].get("seed", 1)
