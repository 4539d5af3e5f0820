"""Runner of the form-factor case: the solved F, aggregated face to face in a closed cube, against
closed forms (Howell C-11, C-14) — the check that sees how F distributes each row, which the
furnace and the CIE 5.8 average cannot (any F with unit rows passes those)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from luxsim.report import svgplot
from luxsim.report.records import CaseResult, Check, Row

from ..context import Context
from ..form_factor_closed_forms import cube_face_factors
from .common import relative_tolerance, rows_check

__all__ = ["run_form_factor_aggregates", "face_aggregates"]


def face_aggregates(prep) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Area-weighted face-to-face form factors of the solved F.

    F_ST = sum_{i in S} A_i sum_{j in T} F_ij / A_S, faces = the source prims of the patches.

    Parameters
    ----------
    prep : luxsim.prepared.PreparedScene

    Returns
    -------
    faces : list of str
        Prim paths.
    F_faces : ndarray (n_faces, n_faces)
    normals : ndarray (n_faces, 3)
        Area-weighted mean normal of each face.
    """
    p = prep.patches
    prim_paths = prep.scene.surfaces.prim_paths
    used, face = np.unique(p.prim_index, return_inverse=True)
    n = len(used)
    M = sp.csr_matrix((np.ones(p.n), (np.arange(p.n), face)), shape=(p.n, n))
    A = p.areas_m2
    AF = sp.diags(A) @ prep.form_factors.matrix
    flux = (M.T @ AF @ M).toarray()
    area = np.asarray(M.T @ A).ravel()
    nrm = np.asarray(M.T @ (A[:, None] * p.normals))
    return [prim_paths[k] for k in used], flux / area[:, None], nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def run_form_factor_aggregates(case: dict, st: dict, ctx: Context) -> CaseResult:
    """Face-to-face form factors of a closed cube against the closed forms.

    Per face three rows: to itself (a plane sees none of itself: exactly 0, absolute tolerance
    ``tolerance.self_absolute``), to the opposite face (C-11) and the mean to the four adjacent
    faces (C-14), relative tolerance ``tolerance.relative``.

    Parameters
    ----------
    case : dict
    st : dict
        ``quality`` ({preset, overrides}), ``seed``.
    ctx : Context

    Returns
    -------
    CaseResult
    """
    prep = ctx.prepare(case, st["quality"], st.get("seed", 1))
    faces, Ff, nrm = face_aggregates(prep)
    exact = cube_face_factors()
    tol = relative_tolerance(case)
    tol_self = float(case["tolerance"]["self_absolute"])
    cos = nrm @ nrm.T
    rows = []
    for s, name in enumerate(faces):
        short = name.rsplit("/", 1)[-1]
        opp = np.flatnonzero(cos[s] < -0.99)
        adj = np.flatnonzero(np.abs(cos[s]) < 0.01)
        val = float(Ff[s, s])
        rows.append(Row(f"{short} -> itself", 0.0, val, val, tol_self, bool(abs(val) <= tol_self),
                        extra={"tolerance_kind": "absolute"}))
        for label, sel, ref in ((f"{short} -> opposite", opp, exact["opposite"]),
                                (f"{short} -> adjacent (mean of {len(adj)})", adj, exact["adjacent"])):
            v = float(Ff[s, sel].mean()) if len(sel) else float("nan")
            err = v / ref - 1
            rows.append(Row(label, ref, v, err, tol, bool(abs(err) <= tol)))
    shape_ok = len(faces) == 6 and all(len(np.flatnonzero(cos[s] < -0.99)) == 1 for s in range(len(faces)))
    checks = [rows_check(rows, f"every face: itself <= {tol_self:g}, opposite and adjacent within {100 * tol:g} %"),
              Check("the scene is a cube: six faces, one opposite and four adjacent each",
                    f"{len(faces)} faces", "6 faces", bool(shape_ok))]
    plots = [("face-to-face form factors, relative error (self rows: absolute value)",
              svgplot.error_plot([r.label for r in rows], [r.error_rel for r in rows], tolerance=tol,
                                 title=case["id"]))]
    m = {"patches": prep.patches.n, "rays_per_patch": prep.quality.rays_per_patch,
         "closure": prep.form_factors.correction.to_dict() if prep.form_factors.correction else None,
         "timings_s": prep.timings_s}
    return CaseResult(case, "", rows, checks, m, plots)
