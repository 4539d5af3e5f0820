"""luxsim.calibration.mcmc: the generic emcee runner on a known target."""

from __future__ import annotations

import numpy as np

from luxsim.calibration.mcmc import run_emcee


def test_emcee_runner_on_a_correlated_gaussian():
    C = np.array([[1.0, 0.8], [0.8, 1.0]]) * 0.01
    Ci = np.linalg.inv(C)
    mu = np.array([1.0, -2.0])

    def lp(x):
        d = x - mu
        return -0.5 * np.einsum("ni,ij,nj->n", d, Ci, d)

    ch = run_emcee(lp, mu + 0.01 * np.random.default_rng(0).normal(size=(16, 2)), seed=1, names=["a", "b"],
                   vectorize=True)
    s = ch.samples()
    print(ch.summary())
    assert ch.converged and ch.n_steps >= 50 * ch.tau_max
    assert np.allclose(s.mean(axis=0), mu, atol=0.02)
    assert np.allclose(np.cov(s.T), C, rtol=0.2, atol=0.002)
    assert 0.1 < ch.summary()["acceptance_mean"] < 0.9
    assert ch.tau_history and ch.tau_history[-1][0] == ch.n_steps
