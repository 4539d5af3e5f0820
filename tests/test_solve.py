"""Tests of the radiosity solver family (luxsim.radiosity) against closed forms and dense solves.

Run with ``-s`` to see the measured errors and iteration counts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from luxsim.radiosity import (
    METHODS,
    SolveResult,
    choose_method,
    prepare_problem,
    relative_residual,
    solve_radiosity,
)

ALL = list(METHODS)


# ---------------------------------------------------------------- scene builders and references

def furnace(n: int, rng: np.random.Generator) -> tuple[sp.csr_array, np.ndarray]:
    """Interior of a sphere cut into ``n`` patches of random areas: F_ij = A_j / A_total."""
    A = rng.uniform(0.2, 3.0, n)
    F = sp.csr_array(np.tile(A / A.sum(), (n, 1)))
    return F, A


def closed_reciprocal(n: int, density: float, rng: np.random.Generator
                      ) -> tuple[sp.csr_array, np.ndarray]:
    """A random closed scene: sparse, reciprocal (A_i F_ij = A_j F_ji), row sums exactly 1.

    A random symmetric pattern W (no diagonal: flat patches) is balanced by symmetric Sinkhorn
    scaling ``G = diag(x) W diag(x)`` so that ``G @ 1 = A``; the last ~1e-9 of each row sum goes
    to the diagonal (``G_ii >= 0``), so ``F = diag(1/A) G`` has row sums 1 and ``diag(A) F = G``
    is symmetric by construction.
    """
    A = rng.uniform(0.2, 3.0, n)
    W = sp.random(n, n, density=density, random_state=rng, format="csr")
    W = (W + W.T).tocsr()
    W.setdiag(0)
    W.eliminate_zeros()
    x = np.ones(n)
    for _ in range(5000):
        x = np.sqrt(x * A / (W @ x))
        if np.abs(x * (W @ x) / A - 1.0).max() < 1e-13:
            break
    G = (sp.diags(x) @ W @ sp.diags(x)) * (1.0 - 1e-9)
    G = ((G + G.T) * 0.5).tocsr()
    d = A - np.asarray(G.sum(axis=1)).ravel()
    assert d.min() >= 0.0
    G = (G + sp.diags(d)).tocsr()
    F = sp.csr_array(sp.diags(1.0 / A) @ G)
    # the construction's promises
    np.testing.assert_allclose(F.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    Gc = sp.diags(A) @ F
    assert abs(Gc - Gc.T).max() <= 1e-15 * abs(Gc).max() * 10
    return F, A


def dense_reference(F, rho: np.ndarray, E0: np.ndarray) -> np.ndarray:
    """Per band ``numpy.linalg.solve((I - diag(rho_k) F), rho_k E0_k)``."""
    Fd = F.toarray()
    n = Fd.shape[0]
    return np.stack([np.linalg.solve(np.eye(n) - rho[:, k, None] * Fd, rho[:, k] * E0[:, k])
                     for k in range(rho.shape[1])], axis=1)


def residual_of(F, rho, E0, A, B) -> float:
    """The project's relative residual flux, recomputed independently."""
    r = rho * (E0 + F @ B) - B
    return float(np.sum(A[:, None] * np.abs(r)) / np.sum(A[:, None] * rho * E0))


def flux_error(A, rho, E0, B, ref) -> float:
    """sum A |B - B*| relative to the first-bounce flux (what error_bound bounds)."""
    return float(np.sum(A[:, None] * np.abs(B - ref)) / np.sum(A[:, None] * rho * E0))


def rel_max_error(B, ref) -> float:
    """max |B - B*| / max |B*| per band, max over bands."""
    return float(np.max(np.abs(B - ref).max(axis=0) / np.abs(ref).max(axis=0)))


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(20240611)
    F, A = closed_reciprocal(300, 0.05, rng)
    return F, A


# --------------------------------------------------------------------------- 1. the furnace

FURNACE_RHO = [0.0, 0.5, 0.9, 0.99, 0.999]
# (label, method, options, max_iterations)
FURNACE_RUNS = [
    ("progressive", "progressive", {}, 3000),
    ("progressive (no overshoot)", "progressive", {"overshoot": False}, 3000),
    ("jacobi", "jacobi", {}, 3000),
    ("gauss-seidel", "gauss-seidel", {}, 3000),
    ("krylov", "krylov", {}, None),
]


def test_furnace_closed_form():
    rng = np.random.default_rng(7)
    n, E, tol = 200, 250.0, 1e-6
    F, A = furnace(n, rng)
    table = {label: [] for label, *_ in FURNACE_RUNS}
    print("\nfurnace, N=200, tol=1e-6: method, rho, iterations, matvecs, converged, residual, "
          "max rel. error, error_bound")
    for r in FURNACE_RHO:
        rho = np.full((n, 1), r)
        E0 = np.full((n, 1), E)
        exact = r * E / (1.0 - r)
        for label, method, opts, cap in FURNACE_RUNS:
            res = solve_radiosity(F, rho, E0, A, method=method, tol=tol, max_iterations=cap,
                                  **opts)
            B = res.radiosity
            assert B.shape == (n, 1) and np.all(np.isfinite(B))
            err = float(np.abs(B - exact).max() / exact) if exact else float(np.abs(B).max())
            table[label].append(f"{res.iterations}{'' if res.converged else '*'}")
            print(f"  {label:27s} rho={r:<6} it={res.iterations:5d} mv={res.matvecs:6d} "
                  f"conv={res.converged!s:5} res={res.residual:.2e} err={err:.2e} "
                  f"bound={res.error_bound:.2e}")
            if r == 0.0:
                assert res.converged and res.residual == 0.0 and np.all(B == 0.0)
                continue
            # honesty: reported residual == residual recomputed from the returned B
            recomputed = residual_of(F, rho, E0, A, B)
            assert res.residual == pytest.approx(recomputed, rel=1e-9, abs=1e-300)
            assert res.converged == (res.residual <= tol)
            # flux error is always within the reported bound (q = rho here)
            fe = flux_error(A, rho, E0, B, np.full_like(B, exact))
            # (slack for rounding: the computed residual is only good to ~eps |B| per entry,
            # i.e. a relative 1e-7 here, and the bound holds in exact arithmetic)
            assert fe <= res.error_bound * (1 + 1e-6) + 1e-12 / (1 - r)
            if method == "krylov":
                assert res.converged
                assert err < 1e-3
            elif res.converged:
                assert err <= tol / (1.0 - r) * (1 + 1e-6)
            else:
                assert res.residual > tol and np.isfinite(res.residual)
    print("\niterations vs rho (* = not converged within max_iterations=3000):")
    print("  " + " " * 27 + "".join(f"{r:>9}" for r in FURNACE_RHO))
    for label, counts in table.items():
        print(f"  {label:27s}" + "".join(f"{c:>9}" for c in counts))


# ------------------------------------------------- 2. general closed reciprocal scene, K = 3

def test_all_methods_agree_with_dense_solve(scene):
    F, A = scene
    rng = np.random.default_rng(11)
    n, K = F.shape[0], 3
    rho = rng.uniform(0.0, 0.95, (n, K))
    rho[rng.random((n, K)) < 0.05] = 0.0          # a few exactly black patches/bands
    E0 = rng.uniform(0.0, 800.0, (n, K)) * (rng.random((n, K)) < 0.6)
    ref = dense_reference(F, rho, E0)
    print(f"\nrandom closed reciprocal scene N={n}, nnz={F.nnz}, K={K}")
    for method, opts in [(m, {}) for m in ALL] + [("krylov", {"solver": "gmres"}),
                                                  ("progressive", {"overshoot": False})]:
        res = solve_radiosity(F, rho, E0, A, method=method, tol=1e-10, **opts)
        err = rel_max_error(res.radiosity, ref)
        print(f"  {method:12s} {str(opts):24s} it={res.iterations:5d} mv={res.matvecs:5d} "
              f"res={res.residual:.2e} rel.err={err:.2e} q={res.extras['contraction']:.3f}")
        assert res.converged, res.message
        assert err < 1e-6
        assert np.all(res.radiosity[rho == 0.0] == 0.0)
    # auto on this scene: q_rows = max rho * rowsum = max rho > 0.7 -> krylov
    assert solve_radiosity(F, rho, E0, A).method == "krylov"


def test_non_reciprocal_F_uses_gmres_and_is_right():
    rng = np.random.default_rng(3)
    n, K = 150, 2
    M = sp.random(n, n, density=0.1, random_state=rng, format="csr") + sp.eye(n) * 0.01
    rs = np.asarray(M.sum(axis=1)).ravel()
    F = sp.csr_array(sp.diags(rng.uniform(0.6, 1.0, n) / rs) @ M)     # rows sum to 0.6..1
    A = rng.uniform(0.5, 2.0, n)
    rho = rng.uniform(0.5, 0.98, (n, K))
    E0 = rng.uniform(0.0, 100.0, (n, K))
    ref = dense_reference(F, rho, E0)
    for method in ALL:
        res = solve_radiosity(F, rho, E0, A, method=method, tol=1e-10)
        assert res.converged, res.message
        assert rel_max_error(res.radiosity, ref) < 1e-6
        if method == "krylov":
            assert res.extras["solver"] == "gmres"
            assert res.extras["reciprocity_defect"] > 1e-3


# ------------------------------------------------------------------------- 3. edge cases

@pytest.mark.parametrize("method", ALL + ["auto"])
def test_black_white_and_dark(method, scene):
    F, A = scene
    rng = np.random.default_rng(5)
    n = F.shape[0]
    E0 = rng.uniform(10.0, 100.0, (n, 2))
    # rho exactly 0: no reflected light at all
    res = solve_radiosity(F, np.zeros((n, 2)), E0, A, method=method)
    assert res.converged and res.residual == 0.0 and np.all(res.radiosity == 0.0)
    # E0 = 0: nothing to reflect
    res = solve_radiosity(F, np.full((n, 2), 0.8), np.zeros((n, 2)), A, method=method)
    assert res.converged and res.residual == 0.0 and np.all(res.radiosity == 0.0)
    # rho exactly 1 in an open scene (row sums 0.5): finite, q = 0.5 < 1, matches dense
    F_open = sp.csr_array(F * 0.5)
    rho = np.ones((n, 2))
    rho[: n // 3, 1] = 0.0                        # band 1: a third of the patches black
    res = solve_radiosity(F_open, rho, E0, A, method=method, tol=1e-10)
    ref = dense_reference(F_open, rho, E0)
    assert res.converged and np.all(np.isfinite(res.radiosity))
    assert res.extras["contraction"] == pytest.approx(0.5, rel=1e-9)
    assert math.isfinite(res.error_bound)
    assert rel_max_error(res.radiosity, ref) < 1e-6


def test_error_bound_uses_the_flux_contraction(scene):
    # furnace with a few white patches: q = area-mean of rho < 1, so the bound stays finite
    # (the max-norm constant max rho * rowsum = 1 would give none) -- and it holds
    rng = np.random.default_rng(8)
    Ff, Af = furnace(40, rng)
    rho = np.full((40, 1), 0.5)
    rho[:5] = 1.0
    E0 = np.full((40, 1), 10.0)
    res = solve_radiosity(Ff, rho, E0, Af, method="jacobi", max_iterations=4)
    assert res.extras["contraction_rows"] == 1.0
    assert res.extras["contraction"] == pytest.approx(Af @ rho[:, 0] / Af.sum())
    fe = flux_error(Af, rho, E0, res.radiosity, dense_reference(Ff, rho, E0))
    assert fe <= res.error_bound * (1 + 1e-9) and res.error_bound < math.inf   # tight here
    print(f"\n  furnace with white patches, 4 Jacobi its: flux error {fe:.6e}, "
          f"bound {res.error_bound:.6e}")
    # closed scene where everything patch 0 sees is white: q = 1, no a-priori bound (inf)
    F, A = scene
    n = F.shape[0]
    rho = np.full((n, 1), 0.5)
    rho[F[[0], :].indices] = 1.0
    res = solve_radiosity(F, rho, np.full((n, 1), 10.0), A, method="krylov")
    assert res.converged
    assert res.extras["contraction"] >= 1.0 - 1e-12 and res.error_bound == math.inf


def test_error_bound_is_not_the_max_norm_constant():
    # Two patches, reciprocal, open: a small dim patch 0 looks only at a bright patch 1 which
    # sees little.  max rho * rowsum = 0.18, but 90 % of the flux leaving patch 0 is reflected
    # by patch 1: the flux contraction is q = 0.9.  residual / (1 - 0.18) is *not* a bound.
    A = np.array([0.2, 1.0])
    F = sp.csr_array(np.array([[0.0, 1.0], [0.2, 0.0]]))        # A0 F01 = A1 F10 = 0.2
    rho = np.array([[0.05], [0.9]])
    E0 = np.array([[100.0], [0.0]])
    ref = dense_reference(F, rho, E0)
    res = solve_radiosity(F, rho, E0, A, method="jacobi", tol=0.0, max_iterations=1)
    fe = flux_error(A, rho, E0, res.radiosity, ref)
    assert res.extras["contraction_rows"] == pytest.approx(0.18)
    assert res.extras["contraction"] == pytest.approx(0.9)
    assert fe > res.residual / (1 - 0.18)                         # the max-norm constant fails
    assert fe <= res.error_bound                                  # the flux constant holds
    print(f"\n  2-patch open scene: flux error {fe:.4f}, residual/(1-0.18) = "
          f"{res.residual / 0.82:.4f}, error_bound = {res.error_bound:.4f}")


def test_other_input_forms():
    rng = np.random.default_rng(41)
    F, A = closed_reciprocal(60, 0.2, rng)
    rho = rng.uniform(0.2, 0.8, (60, 2))
    E0 = rng.uniform(0.0, 10.0, (60, 2))
    ref = dense_reference(F, rho, E0)
    for form in (sp.csr_matrix(F), F.toarray(), sp.coo_array(F), sp.csc_matrix(F)):
        for method in ALL:
            res = solve_radiosity(form, rho, E0, A, method=method, tol=1e-10)
            assert res.converged and rel_max_error(res.radiosity, ref) < 1e-8
    empty = solve_radiosity(sp.csr_array((0, 0)), np.zeros((0, 2)), np.zeros((0, 2)),
                            np.zeros(0))
    assert empty.converged and empty.radiosity.shape == (0, 2)
    for method in ALL:                           # max_iterations=0: the initial guess, honestly
        res = solve_radiosity(F, rho, E0, A, method=method, max_iterations=0)
        assert res.iterations == 0 and not res.converged
        assert res.residual == pytest.approx(residual_of(F, rho, E0, A, res.radiosity))


def test_input_validation(scene):
    F, A = scene
    n = F.shape[0]
    rho, E0 = np.full((n, 1), 0.5), np.ones((n, 1))
    with pytest.raises(ValueError, match="progressive.*jacobi.*gauss-seidel.*krylov"):
        solve_radiosity(F, rho, E0, A, method="multigrid")
    with pytest.raises(ValueError, match="rho"):
        solve_radiosity(F, rho * 3, E0, A)
    with pytest.raises(ValueError, match="E0"):
        solve_radiosity(F, rho, -E0, A)
    with pytest.raises(ValueError, match="row sums"):
        solve_radiosity(sp.csr_array(F * 1.1), rho, E0, A)
    with pytest.raises(ValueError, match="areas"):
        solve_radiosity(F, rho, E0, -A)
    with pytest.raises(ValueError, match="singular"):
        solve_radiosity(sp.eye_array(3, format="csr"), np.ones(3), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="options"):
        solve_radiosity(F, rho, E0, A, method="jacobi", batch_size=3)


def test_auto_rule(scene):
    F, A = scene
    n = F.shape[0]
    E0 = np.ones((n, 1))
    low = solve_radiosity(F, np.full((n, 1), 0.69), E0, A)
    high = solve_radiosity(F, np.full((n, 1), 0.71), E0, A)
    assert (low.method, high.method) == ("gauss-seidel", "krylov")
    assert choose_method(prepare_problem(F * 0.5, np.ones(n), E0, A)) == "gauss-seidel"


# ------------------------------------------------------------- 4. stopping-rule honesty

@pytest.mark.parametrize("method", ALL)
def test_unconverged_run_is_honest(method, scene):
    F, A = scene
    rng = np.random.default_rng(17)
    n = F.shape[0]
    rho = rng.uniform(0.9, 0.99, (n, 2))
    E0 = rng.uniform(0.0, 100.0, (n, 2))
    ref = dense_reference(F, rho, E0)
    cap = 2 if method != "progressive" else 5
    res = solve_radiosity(F, rho, E0, A, method=method, tol=1e-12, max_iterations=cap)
    true_flux_err = flux_error(A, rho, E0, res.radiosity, ref)
    total = float(np.sum(A[:, None] * ref))
    total_err = abs(float(np.sum(A[:, None] * res.radiosity)) - total) / total
    print(f"\n  {method:12s} {cap} its: residual={res.residual:.3e} "
          f"error_bound={res.error_bound:.3e} true flux error={true_flux_err:.3e} "
          f"total-flux error={total_err:.3e}")
    assert not res.converged
    assert res.iterations == cap
    assert res.residual == pytest.approx(residual_of(F, rho, E0, A, res.radiosity), rel=1e-9)
    assert math.isfinite(res.error_bound)
    assert res.error_bound >= true_flux_err >= total_err


# ------------------------------------------------------------------------- 5. linearity

@pytest.mark.parametrize("method", ALL)
def test_linearity_in_E0(method, scene):
    F, A = scene
    rng = np.random.default_rng(23)
    n = F.shape[0]
    rho = rng.uniform(0.0, 0.9, (n, 2))
    E0 = rng.uniform(0.0, 300.0, (n, 2))
    base = solve_radiosity(F, rho, E0, A, method=method, tol=1e-8)
    for scale in (1e-3, 1e-1, 1e3, 1e7):
        res = solve_radiosity(F, rho, E0 * scale, A, method=method, tol=1e-8)
        np.testing.assert_allclose(res.radiosity, base.radiosity * scale, rtol=1e-9,
                                   atol=1e-9 * scale * np.abs(base.radiosity).max())
        assert res.iterations == base.iterations
        assert res.residual == pytest.approx(base.residual, rel=1e-6)


# ----------------------------------------------------------------- 6. callback and ambient

@pytest.mark.parametrize("method", ALL)
def test_callback_residuals_decrease(method, scene):
    F, A = scene
    rng = np.random.default_rng(29)
    n = F.shape[0]
    rho = rng.uniform(0.3, 0.9, (n, 3))
    E0 = rng.uniform(0.0, 100.0, (n, 3))
    calls: list[tuple[int, float]] = []

    def cb(i, r, B):
        assert B.shape == (n, 3)
        calls.append((i, r))

    res = solve_radiosity(F, rho, E0, A, method=method, tol=1e-9, callback=cb)
    its = [i for i, _ in calls]
    h = np.array([r for _, r in calls])
    assert res.converged and its == list(range(len(calls)))
    assert len(res.history) == len(calls)
    np.testing.assert_allclose(res.history[:-1], h[:-1])
    # decreasing in trend: each quarter's median below the previous one, and a big overall drop
    q = np.array_split(h, 4) if len(h) >= 8 else [h[:1], h[-1:]]
    meds = [np.median(part) for part in q if len(part)]
    assert all(b < a for a, b in zip(meds, meds[1:]))
    assert h[-1] < 1e-3 * h[0]


def test_callback_can_stop(scene):
    F, A = scene
    n = F.shape[0]
    res = solve_radiosity(F, np.full((n, 1), 0.9), np.ones((n, 1)), A, method="jacobi",
                          tol=1e-12, callback=lambda i, r, B: i >= 3)
    assert res.iterations == 3 and not res.converged and "callback" in res.message


def test_progressive_ambient_term(scene):
    # furnace: at step 0 Cohen's display value B + rho * ambient is already the exact answer
    rng = np.random.default_rng(31)
    n, r, E = 120, 0.8, 50.0
    Ff, Af = furnace(n, rng)
    seen = []

    def cb(i, res, B, ambient):
        seen.append((B.copy(), ambient.copy()))

    out = solve_radiosity(Ff, np.full((n, 1), r), np.full((n, 1), E), Af,
                          method="progressive", callback=cb)
    B0, amb0 = seen[0]
    assert amb0.shape == (1,)
    np.testing.assert_allclose(B0 + r * amb0, r * E / (1 - r), rtol=1e-12)
    assert out.extras["ambient"].shape == (1,)
    # the ambient is never part of the answer: the result is the exact solution, not B + ambient
    np.testing.assert_allclose(out.radiosity, r * E / (1 - r), rtol=1e-6)

    # general scene: the display estimate is closer to the answer than the raw estimate early on
    F, A = scene
    m = F.shape[0]
    rho = rng.uniform(0.4, 0.9, (m, 3))
    E0 = rng.uniform(0.0, 100.0, (m, 3))
    ref = dense_reference(F, rho, E0)
    seen.clear()
    out = solve_radiosity(F, rho, E0, A, method="progressive", tol=1e-8, callback=cb)
    assert out.converged and out.extras["ambient"].shape == (3,)
    for B, amb in seen[:5]:
        assert (flux_error(A, rho, E0, B + rho * amb, ref)
                < flux_error(A, rho, E0, B, ref))
    final_amb = out.extras["ambient"]
    assert np.all(np.abs(final_amb) < 1e-6 * np.abs(ref).max())   # vanishes at convergence
    print(f"\n  progressive: {out.iterations} steps of {out.extras['batch_size']} shots, "
          f"overshoot factor {out.extras['overshoot_factor']}, ambient at step 0 {seen[0][1]}")


def test_overshooting_is_exact_and_helps(scene):
    F, A = scene
    rng = np.random.default_rng(37)
    n = F.shape[0]
    rho = rng.uniform(0.85, 0.99, (n, 2))
    E0 = rng.uniform(0.0, 100.0, (n, 2))
    ref = dense_reference(F, rho, E0)
    on = solve_radiosity(F, rho, E0, A, method="progressive", tol=1e-9, overshoot=True)
    off = solve_radiosity(F, rho, E0, A, method="progressive", tol=1e-9, overshoot=False)
    print(f"\n  progressive high rho: {on.iterations} steps with overshooting, "
          f"{off.iterations} without")
    assert on.converged and off.converged
    assert rel_max_error(on.radiosity, ref) < 1e-6
    assert on.iterations < off.iterations
    for bs in (1, 7, n):                          # m = 1 is Cohen's original, m = N is Jacobi
        res = solve_radiosity(F, rho[:, :1], E0[:, :1], A, method="progressive", tol=1e-7,
                              batch_size=bs, max_iterations=200_000)
        assert res.converged and rel_max_error(res.radiosity, ref[:, :1]) < 1e-4


# ------------------------------------------------------------------------------ misc API

def test_result_and_helpers(scene):
    F, A = scene
    n = F.shape[0]
    rho = np.full(n, 0.6)                         # 1-D: grey, broadcast against 2 bands
    E0 = np.ones((n, 2))
    res = solve_radiosity(F.tocoo(), rho, E0, A, method="gauss-seidel")   # any sparse format
    assert isinstance(res, SolveResult) and res.radiosity.shape == (n, 2)
    assert res.matvecs > 0 and res.tolerance == 1e-6 and res.method == "gauss-seidel"
    assert relative_residual(F, rho, E0, A, res.radiosity) == pytest.approx(res.residual)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 12), k=st.integers(1, 3), seed=st.integers(0, 2**32 - 1),
       open_=st.floats(0.3, 1.0), rho_max=st.sampled_from([0.0, 0.5, 0.95, 1.0]))
def test_small_random_systems(n, k, seed, open_, rho_max):
    rng = np.random.default_rng(seed)
    W = rng.random((n, n)) * (rng.random((n, n)) < 0.6)
    W = W + W.T
    A = rng.uniform(0.1, 5.0, n)
    # reciprocal with row sums <= open_: G symmetric, G @ 1 <= open_ * A
    s = W.sum(axis=1)
    scale = open_ * A.min() / s.max() if s.max() > 0 else 0.0
    G = W * scale
    np.fill_diagonal(G, G.diagonal() + np.maximum(open_ * A - G.sum(axis=1), 0) * 0.5)
    F = sp.csr_array(G / A[:, None])
    rho = rng.uniform(0.0, rho_max, (n, k)) if rho_max > 0 else np.zeros((n, k))
    if rho_max == 1.0 and open_ < 0.99:
        rho[rng.random((n, k)) < 0.5] = 1.0
    E0 = rng.uniform(0.0, 10.0, (n, k))
    ref = dense_reference(F, rho, E0)
    for method in ALL:
        res = solve_radiosity(F, rho, E0, A, method=method, tol=1e-11, max_iterations=20_000)
        assert res.converged, res.message
        scale_ref = max(np.abs(ref).max(), 1e-300)
        assert np.abs(res.radiosity - ref).max() <= 1e-7 * scale_ref


def test_reciprocity_defect_kept_on_the_matrix_follows_its_data_and_areas():
    """The defect is kept on F for repeated solves; new data or other areas recompute it."""
    import scipy.sparse as sp
    from luxsim.radiosity.krylov import reciprocity_defect
    from luxsim.radiosity import prepare_problem

    A = np.array([1.0, 2.0])
    F = sp.csr_array(np.array([[0.0, 0.4], [0.2, 0.0]]))  # A1 F12 = A2 F21 = 0.4: reciprocal
    rho = np.full((2, 1), 0.5)
    E0 = np.ones((2, 1))
    assert reciprocity_defect(prepare_problem(F, rho, E0, A)) == 0.0
    assert reciprocity_defect(prepare_problem(F, rho, E0, A)) == 0.0  # kept
    assert reciprocity_defect(prepare_problem(F, rho, E0, np.array([1.0, 1.0]))) == pytest.approx(0.5)
    assert reciprocity_defect(prepare_problem(F, rho, E0, A)) == 0.0
    F.data = F.data * np.array([1.0, 2.0])  # F21 = 0.4 now: A2 F21 = 0.8 against A1 F12 = 0.4
    assert reciprocity_defect(prepare_problem(F, rho, E0, A)) == pytest.approx(0.5)
