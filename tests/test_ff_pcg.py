"""The balancing's own conjugate gradients (``ff_correction._pcg``) against a direct solve."""

import math

import numpy as np
import pytest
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


def _sampled(n: int, seed: int, empty: tuple[int, ...] = ()) -> sp.csr_matrix:
    """A sampled-like F: non-negative, not reciprocal, rows < 1; rows and columns ``empty`` empty."""
    F = sp.random(n, n, density=0.08, random_state=seed, format="lil")
    for k in empty:
        F[k, :] = 0
        F[:, k] = 0
    F = F.tocsr()
    F.eliminate_zeros()
    rows = np.asarray(F.sum(axis=1)).ravel()
    return sp.csr_matrix(sp.diags(0.9 / np.where(rows > 0, rows, 1.0)) @ F)


def test_symmetric_estimate_is_the_inverse_variance_combination_and_exactly_symmetric():
    """G_ij = A_i A_j (F_ij + F_ji) / (A_i + A_j), computed densely (the weighting's closed form)."""
    from luxsim.transport.ff_correction import _symmetric_estimate
    F = _sampled(120, 11)
    A = np.random.default_rng(12).uniform(1e-3, 5.0, 120)
    G = _symmetric_estimate(F, A, "variance")
    D = F.toarray()
    expected = np.outer(A, A) * (D + D.T) / np.add.outer(A, A)
    np.testing.assert_allclose(G.toarray(), expected, rtol=1e-14, atol=0)
    assert abs(G - G.T).max() == 0.0  # symmetric bit for bit: the balancing relies on it
    assert G.has_canonical_format


def test_submatrix_of_the_rows_kept_equals_fancy_indexing():
    """Left-out rows that are empty: the copy-free path; a left-out row with entries: the general
    one.  Both must equal ``G[idx][:, idx]`` exactly."""
    from luxsim.transport.ff_correction import _principal_submatrix, _symmetric_estimate
    A = np.random.default_rng(13).uniform(0.1, 2.0, 80)
    G = _symmetric_estimate(_sampled(80, 14, empty=(3, 40, 79)), A, "variance")
    for left_out in ((3, 40, 79), (3, 5, 40)):  # 5 has entries: general path
        keep = np.ones(80, bool)
        keep[list(left_out)] = False
        idx = np.flatnonzero(keep)
        got, want = _principal_submatrix(G, keep, idx), G[idx][:, idx].tocsr()
        assert got.shape == want.shape
        assert np.array_equal(got.toarray(), want.toarray())


def test_balance_leaves_empty_and_dark_rows_at_zero_and_meets_the_rest():
    from luxsim.transport.ff_correction import _symmetric_estimate
    A = np.random.default_rng(15).uniform(0.01, 10.0, 150)
    G = _symmetric_estimate(_sampled(150, 16, empty=(0, 77)), A, "variance")
    target = A.copy()
    target[9] = 0.0  # a row with entries but nothing to reach
    d, _ = balance_symmetric(G, target, rtol=1e-12)
    assert d[0] == d[77] == d[9] == 0.0
    live = target > 0
    live[[0, 77]] = False
    got = d * (G @ d)
    assert np.max(np.abs(got[live] - target[live]) / target[live]) < 1e-12


def test_row_block_product_equals_the_plain_product_bit_for_bit():
    """The balancing's threaded product: the rows cut into blocks of equal entries, each row's
    sum the same loop as scipy's, so every value is the plain product's bit for bit, whatever
    the number of blocks -- including empty rows at the cuts and a matrix too small to cut."""
    from luxsim.transport.ff_correction import PARALLEL_PRODUCT_MIN_NNZ, RowBlockProduct
    n = 40_000
    rng = np.random.default_rng(11)
    counts = rng.integers(0, 80, n) * (np.arange(n) % 7 != 0)  # ~40 entries a row, every 7th row empty
    rows = np.repeat(np.arange(n), counts)
    M = sp.csr_matrix((rng.random(len(rows)), (rows, rng.integers(0, n, len(rows)))), shape=(n, n))
    assert M.nnz >= PARALLEL_PRODUCT_MIN_NNZ
    v = np.random.default_rng(12).normal(size=n)
    plain = M @ v
    for threads in (1, 2, 3, 4):
        product = RowBlockProduct(M, threads=threads)
        assert len(product.blocks) == (threads if threads > 1 else 0)  # the threaded path is exercised
        np.testing.assert_array_equal(product(v), plain)
    small = M[:100]
    assert not RowBlockProduct(small, threads=4).blocks  # below the threshold: the plain product
    np.testing.assert_array_equal(RowBlockProduct(small, threads=4)(v), small @ v)


def test_a_looser_closure_moves_a_furnace_by_at_most_its_stated_bound():
    """The derivation of ``closure_tolerance``.  After the balancing every row of a closed scene's
    F is within delta below 1 and none above it (balanced to 1 - delta / 2 within delta / 2), so a
    furnace (uniform rho, uniform emission) is off its exact B* = rho E0 / (1 - rho) by at most
    delta rho / (1 - rho) of B*: e = rho F e + rho (F 1 - 1) B* gives |e| <= rho delta B* / (1 - rho).
    Checked with a direct solve at three tolerances; F stays reciprocal (no row needed the clamp);
    and each preset's balancing tolerance is 1e-3 of its solver tolerance."""
    from luxsim.quality import PRESETS
    from luxsim.transport.ff_correction import CLOSURE_TOLERANCE_MIN, closure_tolerance, correct_form_factors
    n = 300
    rng = np.random.default_rng(21)
    F = _sampled(n, 22)
    area = rng.uniform(0.05, 5.0, n)
    rho, E0 = 0.95, 100.0
    exact = rho * E0 / (1.0 - rho)
    for delta in (1e-4, 1e-7, 1e-10):
        out, rep = correct_form_factors(F, area, np.ones(n), rtol=delta)
        rows = np.asarray(out.sum(axis=1)).ravel()
        assert rows.max() <= 1.0 + 1e-12 and rows.min() >= 1.0 - delta  # one-sided: no flux created
        assert rep.rows_clamped == 0  # balanced from below: no row needed the clamp
        G = sp.diags(area) @ out
        assert abs(G - G.T).max() <= 1e-13 * abs(G).max()  # so reciprocity is exact to round-off
        B = np.linalg.solve(np.eye(n) - rho * out.toarray(), np.full(n, rho * E0))
        err = np.max(np.abs(B - exact)) / exact
        assert err <= delta * rho / (1.0 - rho) + 1e-12, (delta, err)
    for q in PRESETS.values():
        assert closure_tolerance(q.tolerance) == max(1e-3 * q.tolerance, CLOSURE_TOLERANCE_MIN)
    assert closure_tolerance(PRESETS["draft"].tolerance) == pytest.approx(1e-7)
