"""Making a sampled form-factor matrix physical, and saying how much that changed it.

A ray-cast estimate of F is neither reciprocal (A_i F_ij = A_j F_ji) nor, in a closed scene,
exactly closed (row sums 1) once its near field has been replaced.  :func:`correct_form_factors`
combines the two estimates of each pair into one symmetric G_ij = A_i F_ij, rescales it
symmetrically to the row sums it should have, and returns a :class:`FormFactorCorrection` that
records the reciprocity defect and the closure correction it applied, so a caller can warn
when they are large (few rays, a broken estimate) instead of hiding them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import scipy.sparse as sp

from ..raycast import default_threads, thread_cap, thread_pool

__all__ = ["FormFactorCorrection", "correct_form_factors", "enforce_reciprocity", "balance_symmetric",
           "closure_tolerance", "RowBlockProduct", "RECIPROCITY_WARN", "CLOSURE_WARN"]

#: Warn when the flux-weighted reciprocity defect of the sampled estimate exceeds this.
RECIPROCITY_WARN = 0.25
#: Warn when the area-weighted mean closure correction of a row exceeds this.
CLOSURE_WARN = 0.02
#: Row sums above 1 by more than this (rounding) after the balancing are scaled down to 1.
ROW_CLAMP_SLACK = 1e-12
#: The balancing's row-sum tolerance as a share of the radiosity solver's (:func:`closure_tolerance`).
CLOSURE_TOLERANCE_SHARE = 1e-3
#: The tightest balancing tolerance (and the default): round-off of sums of ~10^2 terms.
CLOSURE_TOLERANCE_MIN = 1e-12


def closure_tolerance(solver_tolerance: float) -> float:
    """The balancing's relative row-sum tolerance for a solve that stops at ``solver_tolerance``.

    :func:`correct_form_factors` leaves every row of F within delta below its target and none
    above it.  Such a row-sum error changes the reflected flux by at most delta q / (1 - q) of it
    (q: the largest rho times row sum; a little flux lost, none created), against the solver's
    own stated bound tolerance / (1 - q) (``solver.error_bound``): at delta =
    :data:`CLOSURE_TOLERANCE_SHARE` x tolerance the closure's part is at most 1e-3 of the
    solver's.  results.json reports both (``form_factor_correction.row_sum_error`` and
    ``.tolerance``).  Draft (1e-4) balances to 1e-7, standard (1e-6) to 1e-9, reference (1e-9)
    to 1e-12 (the fixed tolerance before, for every preset).

    Parameters
    ----------
    solver_tolerance : float
        Relative residual at which the radiosity solver stops, dimensionless.

    Returns
    -------
    float
        Relative row-sum tolerance of :func:`balance_symmetric`, dimensionless.
    """
    return max(CLOSURE_TOLERANCE_SHARE * float(solver_tolerance), CLOSURE_TOLERANCE_MIN)


#: Below this many entries a matrix-vector product runs in the calling thread (a thread hand-off
#: costs ~0.1 ms; a product of 10^6 entries ~1 ms).
PARALLEL_PRODUCT_MIN_NNZ = 1 << 20


class RowBlockProduct:
    """v -> M v for a CSR matrix, its rows cut into blocks of equal entries run on threads.

    scipy's CSR product releases the GIL, so the blocks run side by side; each row's sum is
    the same loop over the same entries as in ``M @ v``, so the result is bit-identical to it
    whatever the number of threads.  The blocks are views of ``M``'s arrays (only their row
    pointers are copied).  Used by the balancing (:func:`balance_symmetric`): when the other
    half's estimate is still casting or balancing, the blocks share the cores with it; when it
    is done, this one gets both (before, one core idled for the last ~0.5 s of the stage).

    Parameters
    ----------
    M : scipy.sparse.csr_matrix (n, m)
    threads : int, optional
        Blocks (default :func:`luxsim.raycast.default_threads`; 1 in a forked worker).
    """

    def __init__(self, M: sp.csr_matrix, threads: int | None = None) -> None:
        self.M = M
        n = min(int(threads if threads is not None else default_threads()), thread_cap())
        self.cuts: list[int] = []
        self.blocks: list[sp.csr_matrix] = []
        if n > 1 and M.nnz >= PARALLEL_PRODUCT_MIN_NNZ and M.shape[0] >= n:
            # row boundaries at equal shares of the entries (the product's cost)
            cuts = np.searchsorted(M.indptr, np.linspace(0, M.nnz, n + 1)[1:-1]).tolist()
            self.cuts = [0] + sorted(set(min(max(int(c), 1), M.shape[0] - 1) for c in cuts)) + [M.shape[0]]
            for r0, r1 in zip(self.cuts[:-1], self.cuts[1:]):
                a, b = int(M.indptr[r0]), int(M.indptr[r1])
                self.blocks.append(sp.csr_matrix((M.data[a:b], M.indices[a:b], M.indptr[r0:r1 + 1] - a),
                                                 shape=(r1 - r0, M.shape[1])))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        if not self.blocks:
            return self.M @ v
        out = np.empty(self.M.shape[0], dtype=np.result_type(self.M.dtype, v.dtype))

        def block(k: int) -> None:
            out[self.cuts[k]:self.cuts[k + 1]] = self.blocks[k] @ v

        pool = thread_pool(len(self.blocks), "spmv")  # not the ray pool: this call waits on it
        for f in [pool.submit(block, k) for k in range(len(self.blocks))]:
            f.result()
        return out


@dataclass(frozen=True)
class FormFactorCorrection:
    """What the reciprocity and closure correction did to a sampled F (all dimensionless).

    Attributes
    ----------
    reciprocity_defect : float
        Area-weighted mean relative change of the row sums made by combining A_i F_ij and
        A_j F_ji into one reciprocal estimate (before the closure scaling): how much the two
        directions of the pairs disagree row by row (0 for an exact matrix).
    closure_correction_max : float
        Largest |row sum after - row sum before| of the correction.
    closure_correction_mean : float
        Area-weighted mean of the same.
    row_sum_error : float
        Largest |row sum - target| left after the scaling (its convergence).
    sweeps : int
        Scaling steps used (fixed-point sweeps + Newton steps).
    rows_above_one : int
        Rows of the estimate whose sum exceeded 1 (near-field quadrature rounding on finely
        tessellated curved surfaces) and were scaled down to 1.
    max_row_excess : float
        Largest (row sum - 1) of those, before the correction.
    rows_clamped : int
        Rows still above 1 after the balancing (a target it could not meet: in an open scene a
        patch whose partners barely see it back, e.g. the back of a luminaire opening 1 cm under
        a ceiling), scaled down to 1 so that no patch reflects more than it receives.
    max_clamped_excess : float
        Largest (row sum - 1) of those before the clamp.
    tolerance : float
        The balancing's relative row-sum tolerance (:func:`closure_tolerance`).
    """

    reciprocity_defect: float
    closure_correction_max: float
    closure_correction_mean: float
    row_sum_error: float
    sweeps: int
    rows_above_one: int = 0
    max_row_excess: float = 0.0
    rows_clamped: int = 0
    max_clamped_excess: float = 0.0
    tolerance: float = CLOSURE_TOLERANCE_MIN

    def to_dict(self) -> dict:
        return asdict(self)

    def warnings(self) -> list[str]:
        """Sentences for the results' warnings when a figure exceeds its threshold."""
        out = []
        if self.reciprocity_defect > RECIPROCITY_WARN:
            out.append(f"form factors: the sampled estimate's reciprocity defect is {self.reciprocity_defect:.1%} "
                       f"of the exchanged flux (> {RECIPROCITY_WARN:.0%}); use more rays per patch")
        if self.closure_correction_mean > CLOSURE_WARN:
            out.append(f"form factors: the closure correction changed the row sums by {self.closure_correction_mean:.2%} "
                       f"on average (max {self.closure_correction_max:.2%}; > {CLOSURE_WARN:.0%}); "
                       "use more rays per patch")
        if self.rows_clamped:
            out.append(f"form factors: {self.rows_clamped} row(s) still summed above 1 after the reciprocity "
                       f"balancing (at most 1 + {self.max_clamped_excess:.1e}) and were scaled down to 1; "
                       "reciprocity is not exact for those patches")
        return out


def _symmetric_estimate(F: sp.csr_matrix, A: np.ndarray, weighting: str) -> sp.csr_matrix:
    """One symmetric G_ij ~ A_i F_ij from the two sampled directions of each pair.

    ``"variance"``: a hit-count estimate of A_i F_ij with n rays per patch has variance
    ~ A_i (A_i F_ij) / n, so the inverse-variance combination is
    G_ij = A_i A_j (F_ij + F_ji) / (A_i + A_j), dominated by the smaller patch, whose rays
    resolve the pair far better.  ``"mean"``: G = (A F + (A F)^T) / 2.
    """
    if weighting == "variance":
        if not F.has_canonical_format:  # sorted and unique: then M + M^T is too, without a sort
            F = F.copy()
            F.sum_duplicates()
        # the weight w_ij = A_i A_j / (A_i + A_j) is symmetric, so G = M + M^T with M = w o F:
        # weighted on F's entries, half of those of G
        w = np.repeat(A, np.diff(F.indptr))  # A of each entry's row, A[c] of its column
        Ac = A[F.indices]
        den = np.maximum(w + Ac, 1e-300)
        w *= Ac
        w /= den
        w *= F.data
        M = sp.csr_matrix((w, F.indices, F.indptr), shape=F.shape)
        H = M + M.T.tocsr()
        if not H.has_canonical_format:
            H.sum_duplicates()
        return H
    if weighting == "mean":
        G = sp.diags(A) @ F
        return ((G + G.T) * 0.5).tocsr()
    raise ValueError(f"unknown weighting {weighting!r}")


def _reciprocity_defect(F: sp.csr_matrix, G: sp.csr_matrix, A: np.ndarray) -> float:
    """Area-weighted mean |row sum of the reciprocal estimate - sampled row sum| / sampled row sum.

    How far the reciprocity averaging moved each patch's total before the closure scaling:
    a row-level measure of how much the two directions of the pairs disagree (0 for an exact
    matrix; Monte Carlo noise, shrinking as 1/sqrt(rays), otherwise).
    """
    raw = np.asarray(F.sum(axis=1)).ravel()
    sym = np.asarray(G.sum(axis=1)).ravel() / np.where(A > 0, A, 1.0)
    den = float(np.sum(A * raw))
    return float(np.sum(A * np.abs(sym - raw)) / den) if den > 0 else 0.0


def correct_form_factors(F: sp.spmatrix, areas_m2: np.ndarray, row_sums: np.ndarray,
                         iterations: int = 200, rtol: float = CLOSURE_TOLERANCE_MIN, weighting: str = "variance"
                         ) -> tuple[sp.csr_matrix, FormFactorCorrection]:
    """Make a sampled form-factor matrix reciprocal with prescribed row sums.

    The symmetric G (see ``weighting``) is scaled as D G D with d_i (G d)_i = A_i r_i, which
    restores the row sums r without breaking the symmetry; F' = diag(1/A) D G D.

    Parameters
    ----------
    F : sparse (N, N)
        Sampled form factors (dimensionless).
    areas_m2 : ndarray (N,)
        Patch areas, m^2.
    row_sums : ndarray (N,)
        Target row sums (1 for a closed scene, the sampled ones otherwise).
    iterations : int
        Maximum Newton steps of the scaling (:func:`balance_symmetric`).
    rtol : float
        Every row sum ends within this relative tolerance below its target, none above it
        (:func:`closure_tolerance`).
    weighting : {"variance", "mean"}
        How the two estimates of each pair are combined.

    Returns
    -------
    F : scipy.sparse.csr_matrix (N, N)
    report : FormFactorCorrection
    """
    A = np.asarray(areas_m2, dtype=np.float64)
    F = sp.csr_matrix(F, dtype=np.float64)
    before = np.asarray(F.sum(axis=1)).ravel()
    G = _symmetric_estimate(F, A, weighting)
    target = A * np.asarray(row_sums, dtype=np.float64)
    # balanced to (1 - rtol / 2) of the targets within rtol / 2: every row ends at most rtol below
    # its target and never above it, so only a target the balancing cannot meet needs the clamp
    # below (which would break reciprocity), and D G D stays reciprocal to round-off; the rows'
    # error is one-sided (a little flux lost, none created) and at most rtol
    half = 0.5 * float(rtol)
    d, sweeps = balance_symmetric(G, target * (1.0 - half), rtol=half, max_steps=iterations)
    # diag(1/A) D G D, entry by entry: (d_i / A_i) G_ij d_j (the products' own order)
    scale_rows = (1.0 / np.where(A > 0, A, 1.0)) * d
    out = sp.csr_matrix(((np.repeat(scale_rows, np.diff(G.indptr)) * G.data) * d[G.indices],
                         G.indices.copy(), G.indptr.copy()), shape=G.shape)
    out.eliminate_zeros()
    after = np.asarray(out.sum(axis=1)).ravel()
    over = after > 1.0 + ROW_CLAMP_SLACK  # physical by construction: no row may sum above 1
    clamped_excess = float((after[over] - 1.0).max()) if over.any() else 0.0
    if over.any():  # in place, row by row (a copy of the matrix would cost a pass over it)
        out.data *= np.repeat(np.where(over, 1.0 / np.where(over, after, 1.0), 1.0), np.diff(out.indptr))
        after = np.asarray(out.sum(axis=1)).ravel()
    change = np.abs(after - before)
    report = FormFactorCorrection(
        reciprocity_defect=_reciprocity_defect(F, G, A),
        closure_correction_max=float(change.max()) if len(change) else 0.0,
        closure_correction_mean=float(np.sum(A * change) / max(A.sum(), 1e-300)),
        row_sum_error=float(np.abs(after - np.asarray(row_sums)).max()) if len(after) else 0.0,
        sweeps=int(sweeps), rows_above_one=int(np.count_nonzero(before > 1.0 + 1e-12)),
        max_row_excess=float(max(before.max() - 1.0, 0.0)) if len(before) else 0.0,
        rows_clamped=int(np.count_nonzero(over)), max_clamped_excess=clamped_excess, tolerance=float(rtol))
    return out, report


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum(a * b) by numpy's pairwise summation, not BLAS ``ddot``.

    A threaded BLAS splits a dot product of more than ~10^4 entries across its threads and
    waits for all of them: on a loaded machine one call then costs a scheduler time slice
    (~8 ms measured on 2 shared cores for N = 14656, against ~10 us here), which made the
    conjugate-gradient loop 2/3 of the form-factor stage (docs/scale.md).  The pairwise sum
    also does not depend on the BLAS thread count.
    """
    return float(np.add.reduce(a * b))


def _pcg(matvec, inv_diag: np.ndarray, b: np.ndarray, rtol: float, maxiter: int) -> np.ndarray:
    """Jacobi-preconditioned conjugate gradients for a symmetric positive (semi-)definite system.

    The iteration of ``scipy.sparse.linalg.cg`` (x0 = 0, stop when ||r|| < rtol ||b||, at most
    ``maxiter`` steps), with its dot products by :func:`_dot` instead of BLAS.

    Parameters
    ----------
    matvec : callable
        v -> M v.
    inv_diag : ndarray (n,)
        The preconditioner: 1 / diag(M).
    b : ndarray (n,)
        Right-hand side.
    rtol : float
        Relative residual tolerance.
    maxiter : int
        Iterations at most.

    Returns
    -------
    ndarray (n,)
        The (possibly unconverged) solution.
    """
    x = np.zeros_like(b)
    bnrm2 = np.sqrt(_dot(b, b))
    if bnrm2 == 0:
        return b.copy()
    atol = rtol * bnrm2
    r = b.copy()
    rho_prev, p = 0.0, None
    for it in range(maxiter):
        if np.sqrt(_dot(r, r)) < atol:
            break
        z = inv_diag * r
        rho = _dot(r, z)
        if it > 0:
            p *= rho / rho_prev
            p += z
        else:
            p = z.copy()
        q = matvec(p)
        alpha = rho / _dot(p, q)
        x += alpha * p
        r -= alpha * q
        rho_prev = rho
    return x


def _principal_submatrix(G: sp.csr_matrix, keep: np.ndarray, idx: np.ndarray) -> sp.csr_matrix:
    """G[idx][:, idx] of a structurally symmetric G; without copying or searching the entries
    when every left-out row is empty (then, by the symmetry, so is every left-out column)."""
    lengths = np.diff(G.indptr)
    if lengths[~keep].any():
        return G[idx][:, idx].tocsr()
    new_index = np.full(G.shape[1], -1, dtype=G.indices.dtype)
    new_index[idx] = np.arange(len(idx), dtype=G.indices.dtype)
    indices = new_index[G.indices]
    if (indices < 0).any():  # not structurally symmetric after all: the general way
        return G[idx][:, idx].tocsr()
    indptr = np.concatenate([[0], np.cumsum(lengths[idx])]).astype(G.indptr.dtype)
    return sp.csr_matrix((G.data, indices, indptr), shape=(len(idx), len(idx)))


def balance_symmetric(G: sp.csr_matrix, target: np.ndarray, rtol: float = 1e-12, max_steps: int = 200,
                      warm_sweeps: int = 8) -> tuple[np.ndarray, int]:
    """Positive d with d_i (G d)_i = t_i for a symmetric non-negative G (symmetric matrix balancing).

    A few sweeps of the classic fixed point d <- sqrt(d t / (G d)) (symmetric Sinkhorn–Knopp)
    bring d close; Newton's method then converges quadratically where the fixed point crawls
    (patch areas spanning 10^3-10^4, as with furniture beside walls, need ~1000 sweeps for
    1e-12).  The Newton system J delta = t - d (G d), J = diag(G d) + diag(d) G, is symmetrised
    by diag(1/d): (diag(G d / d) + G) delta = t / d - G d, whose matrix is
    diag(1/d) (diag(P 1) + P) diag(1/d) with P = diag(d) G diag(d) >= 0, positive
    semi-definite (a signless Laplacian), so it is solved by preconditioned conjugate
    gradients (:func:`_pcg`; the symmetric case of Knight & Ruiz, IMA J. Numer. Anal. 33, 2013).  Steps are
    shortened to keep d positive.  Rows that have no entries, or a target of 0, get d = 0, and so do
    rows all of whose partners got d = 0 (an open scene: a small patch whose rays hit a big one
    that never hit it back; its target cannot be met, and the fixed point would overflow).

    Parameters
    ----------
    G : scipy.sparse.csr_matrix (N, N)
        Symmetric, non-negative.
    target : ndarray (N,)
        Row sums wanted of diag(d) G diag(d), >= 0.
    rtol : float
        Stop when every row is within this relative tolerance.
    max_steps : int
        Newton steps at most (each a CG solve).
    warm_sweeps : int
        Fixed-point sweeps before Newton.

    Returns
    -------
    d : ndarray (N,)
    steps : int
        Sweeps + Newton steps used.
    """
    t_all = np.asarray(target, dtype=np.float64)
    d = np.zeros(len(t_all))
    G = G.tocsr()
    keep = (np.asarray(G.sum(axis=1)).ravel() > 0) & (t_all > 0)
    # a row whose every partner was left out cannot reach its target: leave it out too (with every
    # row in, each has a partner: its row sum is > 0).  G >= 0, so a row's sum over the kept
    # columns is G @ keep.
    while 0 < keep.sum() < len(t_all):
        alive = keep & (G @ keep.astype(np.float64) > 0)
        if np.array_equal(alive, keep):
            break
        keep = alive
    idx = np.flatnonzero(keep)
    if not len(idx):
        return d, 0
    Gs = G if len(idx) == len(t_all) else _principal_submatrix(G, keep, idx)
    product = RowBlockProduct(Gs)  # every Gs @ v below: bit-identical, on the free cores
    t = t_all[idx]
    x = np.ones(len(idx))
    steps = 0

    def rel_error(Gx: np.ndarray) -> float:
        return float(np.max(np.abs(x * Gx - t) / t))

    Gx = product(x)
    for _ in range(warm_sweeps):
        if rel_error(Gx) < rtol:
            break
        x = np.sqrt(x * t / np.maximum(Gx, 1e-300))
        Gx = product(x)
        steps += 1
    diag_G = Gs.diagonal()
    for _ in range(max_steps):
        err = rel_error(Gx)
        if err < rtol:
            break
        dg = Gx / x
        # the forcing term: err (quadratic convergence), but no tighter than the step needs to
        # land within rtol (the new error is about forcing x err): the last step's CG stops early
        delta = _pcg(lambda v, dg=dg: dg * v + product(v), 1.0 / (dg + diag_G), t / x - Gx,
                     rtol=min(0.1, max(err, 0.1 * rtol / err, 1e-14)), maxiter=200)
        neg = delta < 0
        alpha = min(1.0, 0.95 * float(np.min(x[neg] / -delta[neg]))) if neg.any() else 1.0
        x_new = x + alpha * delta
        Gx_new = product(x_new)
        steps += 1
        if not np.all(np.isfinite(x_new)) or rel_error(Gx_new) > err and alpha < 1e-3:
            x = np.sqrt(x * t / np.maximum(Gx, 1e-300))  # stalled: a fixed-point sweep instead
            Gx = product(x)
            continue
        x, Gx = x_new, Gx_new
    d[idx] = x
    return d, steps


def enforce_reciprocity(F: sp.spmatrix, areas_m2: np.ndarray, row_sums: np.ndarray,
                        iterations: int = 200, rtol: float = 1e-12,
                        weighting: str = "variance") -> sp.csr_matrix:
    """The corrected matrix of :func:`correct_form_factors` alone (same parameters)."""
    return correct_form_factors(F, areas_m2, row_sums, iterations, rtol, weighting)[0]
