"""luxsim.calibration.posterior: recovery of known parameters and the predictive p-value verdict."""

from __future__ import annotations

import numpy as np
import pytest

from luxsim.calibration.posterior import calibrate
from luxsim.calibration.predictor import Predictor
from calibration_rooms import room_model, scene_room


@pytest.fixture()
def room():
    return scene_room()


def test_calibration_recovers_known_parameters(room):
    """Synthetic readings from the predictor at known parameters (+2 % noise): the 95 % posterior
    intervals contain the truth and the verdict is 'consistent'."""
    sc, fast, nom = room
    pred = Predictor(fast, nom)
    model = room_model(fast)
    truth = np.array([1.7, 1.06, 0.95])
    R, f, _ = model.inputs(truth)
    E = pred(R, f)
    rng = np.random.default_rng(4)
    sel = np.arange(len(E))
    sg = 0.01 * E
    y = E + rng.normal(size=E.shape) * sg
    out = calibrate(pred, model, sel, y, sg, seed=3, n_walkers=8, tau_factor=25)
    print(out["posterior"], out["chain"].summary()["tau_max_steps"], out["p_ppc"])
    for k, name in enumerate(model.names):
        q = out["posterior"][name]
        assert q["p2.5"] <= truth[k] <= q["p97.5"], name
    assert out["verdict"] == "consistent" and out["chain"].converged  # (>= 25 tau here, for speed)
    # a reading that is 30 % off makes it inconsistent
    y2 = y.copy()
    y2[0] *= 1.3
    bad = calibrate(pred, model, sel, y2, sg, seed=3, n_walkers=8, tau_factor=8, n_ppc=400)
    assert bad["verdict"] == "inconsistent" and bad["p_ppc"] < 0.05
