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

__all__ = ["FormFactorCorrection", "correct_form_factors", "enforce_reciprocity",
           "RECIPROCITY_WARN", "CLOSURE_WARN"]

#: Warn when the flux-weighted reciprocity defect of the sampled estimate exceeds this.
RECIPROCITY_WARN = 0.5
#: Warn when the area-weighted mean closure correction of a row exceeds this.
CLOSURE_WARN = 0.02


@dataclass(frozen=True)
class FormFactorCorrection:
    """What the reciprocity and closure correction did to a sampled F (all dimensionless).

    Attributes
    ----------
    reciprocity_defect : float
        sum |A_i F_ij - A_j F_ji| / sum (A_i F_ij + A_j F_ji) over the sampled estimate: the
        share of the exchanged flux on which the two directions disagree (Monte Carlo noise
        of the pairs; 0 for an exact matrix).
    closure_correction_max : float
        Largest |row sum after - row sum before| of the correction.
    closure_correction_mean : float
        Area-weighted mean of the same.
    row_sum_error : float
        Largest |row sum - target| left after the scaling (its convergence).
    sweeps : int
        Scaling sweeps used.
    """

    reciprocity_defect: float
    closure_correction_max: float
    closure_correction_mean: float
    row_sum_error: float
    sweeps: int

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
        return out


def _symmetric_estimate(F: sp.csr_matrix, A: np.ndarray, weighting: str) -> sp.csr_matrix:
    """One symmetric G_ij ~ A_i F_ij from the two sampled directions of each pair.

    ``"variance"``: a hit-count estimate of A_i F_ij with n rays per patch has variance
    ~ A_i (A_i F_ij) / n, so the inverse-variance combination is
    G_ij = A_i A_j (F_ij + F_ji) / (A_i + A_j), dominated by the smaller patch, whose rays
    resolve the pair far better.  ``"mean"``: G = (A F + (A F)^T) / 2.
    """
    if weighting == "variance":
        H = (F + F.T).tocoo()
        r, c = H.row, H.col
        return sp.csr_matrix((H.data * (A[r] * A[c] / np.maximum(A[r] + A[c], 1e-300)), (r, c)), shape=F.shape)
    if weighting == "mean":
        G = sp.diags(A) @ F
        return ((G + G.T) * 0.5).tocsr()
    raise ValueError(f"unknown weighting {weighting!r}")


def _reciprocity_defect(F: sp.csr_matrix, A: np.ndarray) -> float:
    AF = (sp.diags(A) @ F).tocsr()
    den = 2.0 * float(AF.sum())
    return float(abs(AF - AF.T).sum()) / den if den > 0 else 0.0


def correct_form_factors(F: sp.spmatrix, areas_m2: np.ndarray, row_sums: np.ndarray,
                         iterations: int = 200, rtol: float = 1e-12, weighting: str = "variance"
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
        Maximum scaling sweeps.
    rtol : float
        Stop when every row sum is within this relative tolerance.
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
    d = np.ones(len(A))
    has = np.asarray(G.sum(axis=1)).ravel() > 0
    sweeps = 0
    for sweeps in range(iterations):
        Gd = G @ d
        cur = d * Gd
        err = np.abs(cur[has] - target[has]) / np.maximum(target[has], 1e-300)
        if not len(err) or err.max() < rtol:
            break
        d[has] = np.sqrt(d[has] * target[has] / np.maximum(Gd[has], 1e-300))
    else:
        sweeps = iterations
    D = sp.diags(d)
    out = (sp.diags(1.0 / np.where(A > 0, A, 1.0)) @ D @ G @ D).tocsr()
    out.eliminate_zeros()
    after = np.asarray(out.sum(axis=1)).ravel()
    change = np.abs(after - before)
    report = FormFactorCorrection(
        reciprocity_defect=_reciprocity_defect(F, A),
        closure_correction_max=float(change.max()) if len(change) else 0.0,
        closure_correction_mean=float(np.sum(A * change) / max(A.sum(), 1e-300)),
        row_sum_error=float(np.abs(after - np.asarray(row_sums))[has].max()) if has.any() else 0.0,
        sweeps=int(sweeps))
    return out, report


def enforce_reciprocity(F: sp.spmatrix, areas_m2: np.ndarray, row_sums: np.ndarray,
                        iterations: int = 200, rtol: float = 1e-12,
                        weighting: str = "variance") -> sp.csr_matrix:
    """The corrected matrix of :func:`correct_form_factors` alone (same parameters)."""
    return correct_form_factors(F, areas_m2, row_sums, iterations, rtol, weighting)[0]
