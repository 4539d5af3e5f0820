"""luxsim.calibration.measurements: DIN 5032-7 classes, the readings CSV, bad rows named by file and line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from luxsim.calibration.measurements import METER_CLASS_LIMIT, class_sigma_lux, read_measurements
from luxsim.errors import InputError
from luxsim_cli.main import main
from calibration_rooms import reading_points, usd_room, write_readings_csv


def test_meter_classes():
    assert METER_CLASS_LIMIT == {"L": 0.03, "A": 0.05, "B": 0.10, "C": 0.20}
    assert class_sigma_lux(500.0, "b") == pytest.approx(math.hypot(0.1 * 500 / math.sqrt(3), 0.5 / math.sqrt(3)))
    assert class_sigma_lux(0.0, "L") > 0


def test_read_measurements(tmp_path):
    pts, nrm = reading_points()
    f = write_readings_csv(tmp_path / "r.csv", pts, nrm, np.full(len(pts), 400.0), cls="B")
    r = read_measurements(f)
    assert len(r) == len(pts) and r.lines[0] == 3 and r.sigma_source[0] == "class B"
    assert np.allclose(r.sigma_lux, class_sigma_lux(400.0, "B"))
    assert np.allclose(np.linalg.norm(r.normals, axis=1), 1)


@pytest.mark.parametrize("mutate, msg", [
    (lambda L: L[:2] + [L[2].replace("0.75", "abc", 1)] + L[3:], "r.csv:3: column z_m"),
    (lambda L: L[:3] + [L[3].replace(",B", ",Q")] + L[4:], "r.csv:4: meter_class"),
    (lambda L: L[:2] + [L[2].replace(",0.0,0.0,1.0,", ",0.0,0.0,0.0,", 1)] + L[3:], "r.csv:3: the normal"),
    (lambda L: L[:4] + [L[4] + ",extra"] + L[5:], "r.csv:5:"),
    (lambda L: L[:1] + ["label,x_m,y_m,z_m,E_lux,sigma_lux"] + L[2:], "r.csv:2: header lacks"),
    (lambda L: L[:2] + [L[2].replace(",B", ",")] + L[3:], "r.csv:3: needs sigma_lux or meter_class"),
    (lambda L: L[:2] + [L[2].replace("400.000", "-3")] + L[3:], "r.csv:3: E_lux must be >= 0"),
])
def test_bad_csv_names_file_and_line_and_exits_2(tmp_path, capsys, mutate, msg):
    pts, nrm = reading_points()
    f = write_readings_csv(tmp_path / "r.csv", pts, nrm, np.full(len(pts), 400.0), cls="B")
    f.write_text("\n".join(mutate(f.read_text().splitlines())) + "\n")
    with pytest.raises(InputError, match=msg.replace("(", r"\(")):
        read_measurements(f)
    stage = usd_room(tmp_path / "room.usda")
    code = main(["calibrate", str(stage), "--measurements", str(f), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and msg in err and err.count("\n") == 1
    assert not (tmp_path / "out" / "report.json").exists()
