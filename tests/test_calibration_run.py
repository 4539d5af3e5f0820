"""``luxsim calibrate`` end to end (luxsim.calibration.run): recovery of known parameters, the report files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from luxsim_cli.main import main
from calibration_rooms import reading_points, usd_room, write_readings_csv

ROOT = Path(__file__).resolve().parents[1]


def test_calibrate_recovers_known_parameters(tmp_path):
    """Readings synthesised by an independent luxsim solve of the room with the TRUE parameters
    (walls 0.66, floor 0.28, flux 2700 lm) plus 1.5 % noise; calibrating the nominal stage
    (0.6 / 0.3 / 3000 lm) must bracket the truth with its 95 % intervals."""
    import luxsim
    from luxsim.scene import SensorGrid
    from luxsim.usd.read import read_stage

    pts, nrm = reading_points()
    truth = read_stage(usd_room(tmp_path / "truth.usda", 0.66, 0.28, 2700.0))
    truth.grids = [SensorGrid("/g", pts, nrm)]
    E = luxsim.solve(truth, "standard", seed=7).grids[0].illuminance_lux
    rng = np.random.default_rng(11)
    sg = 0.015 * E
    y = E * (1 + 0.015 * rng.standard_normal(len(E)))
    csv_ = write_readings_csv(tmp_path / "readings.csv", pts, nrm, y, sigma=sg)
    stage = usd_room(tmp_path / "nominal.usda")
    out = tmp_path / "cal"
    code = main(["calibrate", str(stage), "--measurements", str(csv_), "--out", str(out), "--seed", "3",
                 "--walkers", "8", "--model-discrepancy", "0.01", "--tau-factor", "20"])
    rep = json.loads((out / "report.json").read_text())
    post = {p["parameter"]: p["display"] for p in rep["calibration"]["posterior"]}
    print(json.dumps(post, indent=1), rep["calibration"]["verdict"], rep["calibration"]["p_ppc"])
    assert post["rho:Walls"]["p2.5"] <= 0.66 <= post["rho:Walls"]["p97.5"]
    assert post["rho:Floor"]["p2.5"] <= 0.28 <= post["rho:Floor"]["p97.5"]
    assert post["flux:Panel"]["p2.5"] <= 2700 <= post["flux:Panel"]["p97.5"]
    assert rep["calibration"]["verdict"] == "consistent" and code == 0
    jsonschema = pytest.importorskip("jsonschema")
    jsonschema.validate(rep, json.loads((ROOT / "schemas" / "report.schema.json").read_text()))
    grids = {g["path"]: g for g in rep["calibration"]["grids"]}
    assert len(grids["/luxsim/Measurements"]["posterior_p50_lux"]) == len(pts)
    assert (out / "report.html").is_file() and (out / "junit.xml").is_file() and (out / "predictive.csv").is_file()
    from test_output_sets_commands import manifest_of  # one set: report.json lists the others with SHA-256
    rid = manifest_of(out, "report.json", {"report.html", "junit.xml", "predictive.csv"})[0]
    assert rid in (out / "report.html").read_text() and rid in (out / "junit.xml").read_text()
    lines = (out / "predictive.csv").read_text().splitlines()
    assert lines[0].endswith(",run_id") and all(line.endswith("," + rid) for line in lines[1:])
