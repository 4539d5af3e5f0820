"""The balancing's own conjugate gradients (``ff_correction._pcg``) against a direct solve."""

import math

import numpy as np
import scipy.sparse as sp

from luxsim.transport.ff_correction import _dot, _pcg, balance_symmetric


def _spd(n: int, seed: int) -> sp.csr_matrix:
    """diag(s) + G with G symmetric non-negative and s > 0: the shape of the Newton system."""
    rng = np.random.default_rng(seed)
    G = sp.random(n, n, density=0.05, random_state=seed, format="csr")
    G = (G + G.T).tocsr()
    return (sp.diags(rng.uniform(0.1, 2.0, n) + np.asarray(G.sum(axis=1)).ravel()) + G).tocsr()


def test_pcg_matches_a_direct_solve_to_its_tolerance():
    M = _spd(400, 3)
    b = np.random.default_rng(4).normal(size=400)
    x = _pcg(lambda v: M @ v, 1.0 / M.diagonal(), b, rtol=1e-12, maxiter=200)
    exact = np.linalg.solve(M.toarray(), b)
    # residual below rtol ||b|| -> error below cond(M) rtol; cond of this diagonally dominant M < 1e3
    assert np.linalg.norm(M @ x - b) <= 1e-12 * np.linalg.norm(b)
    assert np.max(np.abs(x - exact)) <= 1e-9 * np.max(np.abs(exact))


def test_pcg_zero_rhs_and_dot_is_an_exact_enough_sum():
    assert not _pcg(lambda v: v, np.ones(5), np.zeros(5), rtol=1e-12, maxiter=10).any()
    a = np.random.default_rng(5).normal(size=20_000)
    b = np.random.default_rng(6).normal(size=20_000)
    exact = math.fsum(a * b)  # correctly rounded sum of the products
    assert abs(_dot(a, b) - exact) <= 1e-13 * math.fsum(np.abs(a * b))


def test_balance_symmetric_reaches_its_targets_with_own_cg():
    rng = np.random.default_rng(7)
    G = sp.random(300, 300, density=0.05, random_state=8, format="csr")
    G = (G + G.T).tocsr() + sp.eye(300, format="csr") * 1e-3
    area = rng.uniform(0.01, 10.0, 300)  # 3 decades of patch areas: Newton (CG) steps needed
    d, steps = balance_symmetric(G.tocsr(), area, rtol=1e-12)
    got = d * (G @ d)
    assert np.max(np.abs(got - area) / area) < 1e-12
    assert steps > 8  # past the fixed-point warm-up: the CG steps were exercised
