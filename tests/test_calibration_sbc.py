"""luxsim.calibration.sbc: the linear surrogate and simulation-based calibration coverage."""

from __future__ import annotations

import numpy as np
import pytest

from luxsim.calibration.predictor import Predictor
from luxsim.calibration.sbc import linear_surrogate, sbc_check
from calibration_rooms import room_model, scene_room


@pytest.fixture()
def room():
    return scene_room()


def test_sbc_on_the_surrogate_is_calibrated(room):
    sc, fast, nom = room
    pred = Predictor(fast, nom)
    model = room_model(fast)
    sel = np.arange(pred.n_sensors)
    f, info = linear_surrogate(pred, model)
    assert info["n_evaluations"] == 5
    assert np.allclose(f(model.nominal)[0], pred.nominal_lux, rtol=1e-5)
    out = sbc_check(pred, model, sel, 0.02 * pred.nominal_lux, n_trials=12, seed=5, tau_factor=30)
    print(out["coverage"], out["coverage_per_parameter"], out["surrogate_max_error_sigma"])
    assert 0.65 <= out["coverage"] <= 1.0
    assert out["ranks"].shape == (12, 3) and out["length_over_tau"].min() >= 30
