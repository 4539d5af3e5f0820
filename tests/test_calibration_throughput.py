"""luxsim.calibration.throughput: evaluate calls per second."""

from __future__ import annotations

import pytest

from luxsim.calibration.throughput import evals_per_second
from calibration_rooms import scene_room


@pytest.fixture()
def room():
    return scene_room()


def test_evals_per_second_reports_a_rate(room):
    b = evals_per_second(room[1], n=5, repeats=3)
    assert b["evals_per_s_median"] > 0 and len(b["runs"]) == 3 and b["preset"] == "draft"
