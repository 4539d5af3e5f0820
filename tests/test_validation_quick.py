"""``luxsim validate --suite quick`` end to end (what CI runs), and its failure and bad-input paths."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "validation" / "cases"


def _luxsim(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "luxsim_cli.main", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("vq") / "out"  # not the working folder: the report set replaces --out whole
    p = _luxsim("validate", "--suite", "quick", "--out", str(out), cwd=out.parent)
    print(p.stdout[-4000:], p.stderr[-2000:])
    return p, out


def test_quick_suite_passes_and_writes_three_files(quick):
    p, out = quick
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    rep = json.loads((out / "report.json").read_text())
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(rep, json.loads((ROOT / "schemas" / "report.schema.json").read_text()))
    assert rep["passed"] and rep["suite"] == "quick" and rep["summary"]["failed"] == 0
    ids = {c["id"] for c in rep["cases"]}
    assert {"CIE171-5.2-diffuse", "CIE171-5.3-diffuse", "CIE171-5.8", "furnace", "lumen-round-trip", "cornell-mitsuba",
            "cornell-input-uncertainty", "cornell-calibration", "cornell-sbc"} <= ids
    assert rep["benchmarks"]["likelihood"]["evals_per_s_median"] > 0
    junit = ET.parse(out / "junit.xml").getroot()
    assert {t.get("name") for t in junit.iter("testcase")} == ids
    assert junit.get("failures") == "0" and junit.get("errors") == "0"
    html = (out / "report.html").read_text()
    assert html.count("<svg") >= 15 and "evaluations/s" in html
    assert not list(out.glob(".*.tmp"))  # atomic writes leave no temporaries
    print(f"quick suite wall time {rep['wall_time_s']:.1f} s")
    assert rep["wall_time_s"] < 300


def test_a_broken_reference_value_exits_1_and_names_the_case(tmp_path):
    p = _luxsim("validate", "--suite", "quick", "--out", str(tmp_path / "o"), "--case", "CIE171-5.2-diffuse",
                "--case-override", "CIE171-5.2-diffuse:reference.values.0.value=120", cwd=tmp_path)
    assert p.returncode == 1, p.stdout + p.stderr
    assert "FAILED: CIE171-5.2-diffuse" in p.stdout
    junit = ET.parse(tmp_path / "o" / "junit.xml").getroot()
    failed = [t.get("name") for t in junit.iter("testcase") if t.find("failure") is not None]
    assert failed == ["CIE171-5.2-diffuse"]
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert rep["cases"][0]["overrides"] == ["reference.values.0.value=120"]


def test_an_edited_copy_of_the_case_folder_fails(tmp_path):
    cases = tmp_path / "cases"
    shutil.copytree(CASES, cases)
    f = cases / "cie171_5_3.json"
    c = json.loads(f.read_text())
    c["tolerance"]["relative"] = 1e-12          # impossible: luxsim is exact to ~1e-7 here
    f.write_text(json.dumps(c))
    p = _luxsim("validate", "--cases-dir", str(cases), "--case", "CIE171-5.3-diffuse", "--out", str(tmp_path / "o"),
                cwd=tmp_path)
    assert p.returncode == 1 and "CIE171-5.3-diffuse" in p.stdout


@pytest.mark.parametrize("args, text", [
    (["--case-override", "garbage"], "expected CASE_ID:dotted.path=VALUE"),
    (["--cases-dir", "/nonexistent/cases"], "case folder not found"),
    (["--case", "no-such-case"], "unknown case id"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, text):
    p = _luxsim("validate", "--out", str(tmp_path / "o"), *args, cwd=tmp_path)
    assert p.returncode == 2 and text in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert not (tmp_path / "o" / "report.json").exists()
