"""Priors of luxsim.calibration.priors: truncated normal and log-uniform draws and densities."""

from __future__ import annotations

import numpy as np

from luxsim.calibration.priors import Prior


def test_priors():
    rng = np.random.default_rng(0)
    p = Prior("normal", 1.0, 0.1, lower=0.9)
    x = p.sample(rng, 20000)
    assert x.min() >= 0.9 and np.isinf(p.logpdf(np.array([0.8]))[0])
    lu = Prior("loguniform", 0.1, 10.0)
    y = lu.sample(rng, 20000)
    assert 0.1 <= y.min() and y.max() <= 10 and abs(np.median(np.log(y))) < 0.05
    assert lu.logpdf(np.array([1.0, 20.0]))[1] == -np.inf
