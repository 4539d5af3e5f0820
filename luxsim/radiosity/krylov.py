"""Krylov solvers for high reflectance: block preconditioned CG, GMRES fallback.

Choice
------
With reciprocity ``A_i F_ij = A_j F_ji`` the matrix ``G = diag(A) F`` is symmetric, and for
the patches with ``rho_ik > 0`` the system ``B = rho * (E0 + F B)`` is equivalent to::

    (diag(A / rho_k) - G) B_k = A * E0_k                       (lm per patch)

which is symmetric and (weakly) diagonally dominant with positive diagonal
(``A_i / rho_i - G_ii >= sum_{j != i} G_ij`` because ``rho_i * rowsum_i <= 1``), hence positive
semi-definite, and positive definite unless part of the scene is a closed white enclosure (which
has no finite solution anyway).  Patches with ``rho_ik = 0`` have ``B_ik = 0``: they are given an
identity row (``B_ik = 0`` stays exactly 0), so no sub-matrix is extracted.  ``rho = 1`` needs
nothing special (``A / rho = A``; open scenes stay definite).

This is solved by conjugate gradients with the Jacobi (diagonal) preconditioner, written here
as a *block* CG over the ``K`` bands: the bands are independent CG runs with their own scalars,
but share one sparse product ``G @ P`` per iteration (``K`` matvecs).  ``G`` is the symmetric
part ``(diag(A) F + F^T diag(A)) / 2``; where ``diag(A) F`` is symmetric up to rounding (relative
asymmetry <= ``ROUNDING_DEFECT``: every corrected form-factor matrix) the product is
``A * (F @ P)`` itself, with no matrix built per solve.  The CG residual relates to
the project's residual exactly: ``r_cg = (A / rho) * r``, so the relative residual flux is
``sum_ik rho_ik |r_cg,ik| / sum A rho E0``; each band stops when its share is below
``safety * tol * (its first-bounce flux)``, then the true residual is recomputed from scratch
with the original ``F`` and, if it is not below ``tol`` (recursive-residual drift, or a slightly
non-reciprocal ``F`` that was symmetrised), CG is restarted from the current solution with a
10x tighter safety factor (iterative refinement).  Starting guess: the first bounce ``rho E0``.

If ``F`` is not reciprocal (``max |G - G^T| > 1e-8 max |G|``), each band is solved with
:func:`scipy.sparse.linalg.gmres` on ``(I - diag(rho_k) F) B_k = rho_k E0_k`` (a
:class:`~scipy.sparse.linalg.LinearOperator`), with an absolute tolerance chosen so that the
project's residual is below ``tol`` (``sum A |r| <= max(A) sqrt(N) ||r||_2``), checked after
and tightened/restarted if needed.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, gmres

from ._common import Callback, Monitor, RadiosityProblem, SolveOutcome

__all__ = ["krylov", "reciprocity_defect", "DEFAULT_MAX_ITERATIONS", "SYMMETRY_TOL", "ROUNDING_DEFECT"]

#: Default cap on CG (or inner GMRES) iterations.
DEFAULT_MAX_ITERATIONS = 10_000
#: Relative asymmetry of ``diag(A) F`` up to which CG (on the symmetrised matrix) is used.
SYMMETRY_TOL = 1e-8
#: Relative asymmetry of ``diag(A) F`` that is rounding alone (every corrected form-factor matrix:
#: 2-3e-16 measured): CG then multiplies by ``A * (F @ x)`` without building the symmetrised
#: matrix -- no copy of F, no transpose per solve; the residual that stops it is the true one.
ROUNDING_DEFECT = 1e-14
_SAFETY = 0.5
_MAX_RESTARTS = 8


def _weighted(problem: RadiosityProblem) -> sp.csr_array:
    F = problem.F
    row_areas = np.repeat(np.asarray(problem.areas, dtype=np.float64), np.diff(F.indptr))  # A_i of each entry
    return sp.csr_array((F.data * row_areas, F.indices, F.indptr), shape=F.shape)


def _symmetric_weighted(problem: RadiosityProblem) -> sp.csr_array:
    """``(G + G^T) / 2`` with ``G = diag(A) F`` (m^2), the operator of the conjugate gradients.

    One transpose; when ``G`` is canonical and its pattern symmetric (every corrected form-factor
    matrix: :func:`luxsim.transport.ff_correction.correct_form_factors` scales a symmetric
    matrix), the mean of the two data arrays on ``G``'s own index arrays -- the same sums in the
    same order as ``(G + G.T) * 0.5``, so bit-identical, without the sparse addition's index
    arrays and its scaled copy (the solve's peak memory, docs/scale.md).
    """
    G = _weighted(problem)
    GT = G.T.tocsr()  # G^T, indices sorted
    if (G.has_canonical_format and np.array_equal(GT.indptr, G.indptr)
            and np.array_equal(GT.indices, G.indices)):
        data = G.data + GT.data
        del GT
        data *= 0.5
        return sp.csr_array((data, G.indices, G.indptr), shape=G.shape)
    return sp.csr_array((G + GT) * 0.5)


def reciprocity_defect(problem: RadiosityProblem) -> float:
    """Relative reciprocity defect ``max |A_i F_ij - A_j F_ji| / max A_i F_ij`` (dimensionless).

    Parameters
    ----------
    problem : RadiosityProblem
        The validated system.

    Returns
    -------
    float
        0 for an exactly reciprocal ``F``.

    Notes
    -----
    The value is kept on the matrix (with its data array and the areas it was computed for):
    one prepared scene solves with the same ``F`` several times (the solution, the bounds carried
    through the inter-reflection), and the transpose is the costly part (~1 s at 2e5 patches).
    """
    F = problem.F
    kept = getattr(F, "_luxsim_reciprocity_defect", None)
    if kept is not None and kept[0] is F.data and np.array_equal(kept[1], problem.areas):
        return kept[2]
    G = _weighted(problem)
    if G.nnz == 0:
        value = 0.0
    else:
        GT = G.T.tocsr()  # G^T, indices sorted
        if (G.has_canonical_format and np.array_equal(GT.indptr, G.indptr)
                and np.array_equal(GT.indices, G.indices)):  # a symmetric pattern: entry by entry
            diff = np.abs(G.data - GT.data)
            top = float(diff.max())
            value = top / float(np.abs(G.data).max()) if top > 0 else 0.0
        else:
            D = (G - G.T).tocsr()
            value = float(np.abs(D.data).max() / np.abs(G.data).max()) if D.nnz else 0.0
    try:
        F._luxsim_reciprocity_defect = (F.data, np.array(problem.areas, copy=True), value)
    except AttributeError:  # a matrix type without attributes: computed every time
        pass
    return value


def krylov(problem: RadiosityProblem, tol: float, max_iterations: int | None = None,
           callback: Callback | None = None, *, solver: str | None = None,
           initial: np.ndarray | None = None) -> SolveOutcome:
    """Krylov solve: block Jacobi-preconditioned CG (reciprocal ``F``) or per-band GMRES.

    Parameters
    ----------
    problem : RadiosityProblem
        The validated system.
    tol : float
        Target relative residual flux (dimensionless).
    max_iterations : int, optional
        Cap on CG iterations (all bands advance together), or on GMRES inner iterations per
        band.  Default :data:`DEFAULT_MAX_ITERATIONS`.
    callback : callable, optional
        ``callback(i, residual_i, B_i)`` at the start and after each CG iteration (GMRES: after
        each band's solve).
    solver : {"cg", "gmres"}, optional
        Force the inner solver; default CG if ``F`` is reciprocal within :data:`SYMMETRY_TOL`.
    initial : ndarray (N, K), optional
        Starting radiosity, lm/m^2 (default rho E0).  A nearby solution -- the mean form
        factors' when solving with one half-ray estimate -- saves iterations; the stopping rule
        (the residual recomputed from scratch) is the same, so the result meets the same tolerance.

    Returns
    -------
    SolveOutcome
        ``history`` holds the residuals from CG's recursive residual (exact in exact arithmetic);
        ``residual`` is recomputed from scratch for the returned radiosity.  Extras: ``solver``,
        ``reciprocity_defect``, ``restarts``.
    """
    if max_iterations is None:
        cap = DEFAULT_MAX_ITERATIONS
    elif int(max_iterations) < 0:
        raise ValueError("max_iterations must be >= 0")
    else:
        cap = int(max_iterations)
    defect = reciprocity_defect(problem)
    if solver is None:
        solver = "cg" if defect <= SYMMETRY_TOL else "gmres"
    if solver == "cg":
        out = _block_pcg(problem, tol, cap, callback, initial, defect)
    elif solver == "gmres":
        out = _gmres(problem, tol, cap, callback, initial)
    else:
        raise ValueError(f"solver must be 'cg' or 'gmres', got {solver!r}")
    out.extras["reciprocity_defect"] = defect
    return out


def _start(problem: RadiosityProblem, initial: np.ndarray | None) -> np.ndarray:
    """The starting radiosity: ``initial`` (its shape checked) or rho E0, as a new array."""
    if initial is None:
        return problem.rho_E0.copy()
    X = np.array(initial, dtype=np.float64).reshape(problem.rho_E0.shape)
    if not np.isfinite(X).all():
        raise ValueError("initial radiosity must be finite")
    return X


def _block_pcg(problem: RadiosityProblem, tol: float, cap: int,
               callback: Callback | None, initial: np.ndarray | None = None,
               defect: float | None = None) -> SolveOutcome:
    A = problem.areas[:, None]
    rho = problem.rho
    if defect is not None and defect <= ROUNDING_DEFECT:  # A F is symmetric up to rounding: use it as it is
        F = problem.F
        G_diag = problem.areas * F.diagonal()

        def g_times(V: np.ndarray) -> np.ndarray:
            return A * (F @ V)
    else:
        Gs = _symmetric_weighted(problem)              # exact G when F is reciprocal
        G_diag = Gs.diagonal()

        def g_times(V: np.ndarray) -> np.ndarray:
            return Gs @ V
    pos = rho > 0.0
    dvec = np.where(pos, A / np.where(pos, rho, 1.0), 1.0)
    Minv = 1.0 / np.where(pos, dvec - G_diag[:, None], 1.0)   # > 0, see module doc
    posf = pos.astype(np.float64)
    ones = np.ones(problem.n_patches)                  # column sums as BLAS gemv

    def op(X: np.ndarray, c: np.ndarray) -> np.ndarray:
        Pm = posf[:, c]
        return dvec[:, c] * X - Pm * g_times(Pm * X)

    mon = Monitor(callback)
    X = _start(problem, initial)
    band_den = problem.band_denominators
    live = band_den > 0.0                              # bands with nothing to solve stay 0
    X[:, ~live] = 0.0
    safety = _SAFETY
    it = 0
    restarts = 0
    broken = np.zeros(problem.n_bands, dtype=bool)
    # Initial residual from scratch (original F): r_cg = (A / rho) r on rho > 0, else 0.
    r_true, res = problem.residual(X)
    while True:
        Rm = posf * dvec * r_true
        band_res = ones @ (rho * np.abs(Rm))
        Z = Minv * Rm
        rz = ones @ (Rm * Z)
        Pd = Z.copy()
        if it == 0:
            mon(it, res, X)
        while it < cap and not mon.stopped:
            active = live & ~broken & (band_res > safety * tol * band_den)
            c = np.flatnonzero(active)
            if c.size == 0:
                break
            Q = op(Pd[:, c], c)
            problem.matvecs += c.size
            pq = ones @ (Pd[:, c] * Q)
            bad = ~(pq > 0.0)
            if bad.any():                               # indefinite / singular band
                broken[c[bad]] = True
                c, Q, pq = c[~bad], Q[:, ~bad], pq[~bad]
            alpha = rz[c] / pq
            X[:, c] += alpha * Pd[:, c]
            Rc = Rm[:, c] - alpha * Q
            Rm[:, c] = Rc
            Zc = Minv[:, c] * Rc
            rz_new = ones @ (Rc * Zc)
            with np.errstate(invalid="ignore", divide="ignore"):
                beta = np.where(rz[c] > 0.0, rz_new / rz[c], 0.0)
            Pd[:, c] = Zc + beta * Pd[:, c]
            rz[c] = rz_new
            band_res[c] = ones @ (rho[:, c] * np.abs(Rc))
            it += 1
            mon(it, float(band_res.sum()) / problem.denominator, X)
        r_true, res = problem.residual(X)
        if mon.history:
            mon.history[-1] = res
        if res <= tol or it >= cap or mon.stopped or broken.any() or restarts >= _MAX_RESTARTS:
            break
        restarts += 1
        safety *= 0.1
    if res <= tol:
        msg = f"krylov (block PCG): converged in {it} iterations (residual {res:.3g})"
    elif broken.any():
        msg = (f"krylov (block PCG): breakdown in bands {np.flatnonzero(broken).tolist()} "
               f"(singular system, e.g. a closed enclosure with rho = 1); residual {res:.3g}")
    elif mon.stopped:
        msg = f"krylov (block PCG): stopped by the callback after {it} iterations"
    else:
        msg = (f"krylov (block PCG): not converged after {it} iterations "
               f"(residual {res:.3g} > tol {tol:.3g})")
    return SolveOutcome(radiosity=X, residual=res, iterations=it, history=mon.history,
                        message=msg, extras={"solver": "cg", "restarts": restarts})


def _gmres(problem: RadiosityProblem, tol: float, cap: int,
           callback: Callback | None, initial: np.ndarray | None = None) -> SolveOutcome:
    n, K = problem.n_patches, problem.n_bands
    F = problem.F
    mon = Monitor(callback)
    X = _start(problem, initial)
    r_true, res = problem.residual(X)
    mon(0, res, X)
    scale = float(problem.areas.max()) * math.sqrt(max(n, 1))
    restart = max(1, min(n, 50))
    safety = _SAFETY
    it = 0
    restarts = 0
    counter = [0]
    while res > tol and it < cap and not mon.stopped:
        for k in range(K):
            band_res = float(problem.areas @ np.abs(r_true[:, k]))
            target = safety * tol * problem.band_denominators[k]
            if band_res <= target or problem.band_denominators[k] == 0.0:
                continue
            rk = problem.rho[:, k]

            def mv(x: np.ndarray, rk: np.ndarray = rk) -> np.ndarray:
                counter[0] += 1
                return x - rk * (F @ x)

            M = LinearOperator((n, n), matvec=mv, dtype=np.float64)
            inner = [0]

            def cb(_pr: float) -> None:
                inner[0] += 1

            budget = max(cap - it, 1)
            x, _info = gmres(M, problem.rho_E0[:, k], x0=X[:, k], rtol=0.0,
                             atol=target / scale, restart=restart,
                             maxiter=-(-budget // restart), callback=cb,
                             callback_type="pr_norm")
            X[:, k] = x
            it += inner[0]
            r_true, res = problem.residual(X)
            if mon(it, res, X):
                break
        r_true, res = problem.residual(X)
        if mon.history:
            mon.history[-1] = res
        if res <= tol or it >= cap or restarts >= _MAX_RESTARTS:
            break
        restarts += 1
        safety *= 0.1
    problem.matvecs += counter[0]
    if res <= tol:
        msg = f"krylov (GMRES, non-reciprocal F): converged in {it} iterations (residual {res:.3g})"
    else:
        msg = (f"krylov (GMRES, non-reciprocal F): not converged after {it} iterations "
               f"(residual {res:.3g} > tol {tol:.3g})")
    return SolveOutcome(radiosity=X, residual=res, iterations=it, history=mon.history,
                        message=msg, extras={"solver": "gmres", "restarts": restarts})
