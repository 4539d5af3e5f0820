"""Patch-to-patch form factors from the exact point-to-triangle factor (Lambert's contour integral).

For a point x on patch i (unit normal n_i) the unoccluded form factor from the differential
area at x to the whole triangle j is closed-form (Lambert; Howell's catalogue):

    F(dA_x -> j) = triangle_irradiance_factor(x, n_i, j) / pi,

and the patch-to-patch factor is its average over i,

    F_ij = (1 / A_i) int_{A_i} F(dA_x -> j) dA_x  ~=  sum_k w_k F(dA_{x_k} -> j).

The j side is exact; the only error is the quadrature over i.  The rule is a collapsed
(Duffy / Stroud conical) Gauss-Legendre product rule: with a pivot corner V and the opposite
edge AB, x = V + r ((1 - t) A + t B - V), dA = 2 A_i r dr dt, n x n Gauss points in r and t
("stratified" in the sense of one point per (r, t) cell, deterministic).

**Why the near field needs this.**  A ray-cast estimate (Monte Carlo or hemicube) of F_ij for
two patches that touch (share an edge or a vertex) is noisy (MC) or biased (the hemicube is a
point estimate at i's centroid, while F(dA_x -> j) varies fastest exactly near the shared edge).
There F(dA_x -> j) stays bounded (1/2 at a right-angle crease) but behaves like
F_0 - c d log(1/d) at distance d from the edge: its derivative is log-singular.  A plain
midpoint rule then converges only like h log(1/h): 16 centroids of a regular split are 1.6 % low
on a right-angle crease, 64 still 0.5 % low (measured).  For an edge-sharing pair the rule
therefore pivots on i's *unshared* corner (so the shared edge is r = 1), grades r towards the
edge (1 - r = (1 - u)^2) and t towards both ends (smoothstep): 8 x 8 points are within 4e-5
of the converged value for wedge angles between the patches from 10 to 150 degrees.  A
vertex-sharing pair pivots on the shared corner, where the Jacobian r already tames the
singularity (6 x 6 points: 1e-8).
Touching patches see each other unoccluded, so no visibility ray is cast for them.

As a complete method (every pair) this is O(N^2 n_pts): use it for small scenes or as a
reference; ``analytic_raw`` refuses more than ``MAX_PAIR_POINTS`` pair-points.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..mesh import Patches
from ..seeds import require_rng
from ..raycast import RayCaster
from .analytic import triangle_irradiance_factor, unclipped_polygon_factor

__all__ = ["MAX_PAIR_POINTS", "EDGE_POINTS", "VERTEX_POINTS", "adjacent_pairs", "collapsed_gauss_rule",
           "pair_form_factors", "neighbour_pairs", "near_field_form_factors", "analytic_raw"]

#: Largest N^2 x n_pts the full analytic method accepts (of the order of a minute of numpy work).
MAX_PAIR_POINTS = 4e7
#: Gauss points per axis for pairs sharing an edge (graded rule) and sharing one vertex.
EDGE_POINTS = 8
VERTEX_POINTS = 6

_ROW_CHUNK = 1 << 17  # (pair, point) rows per contour-integral batch


def collapsed_gauss_rule(n: int, pivot: int = 0, grade: str = "none") -> tuple[np.ndarray, np.ndarray]:
    """Collapsed (Duffy) n x n Gauss-Legendre rule on a triangle, in barycentric coordinates.

    Parameters
    ----------
    n : int
        Points per axis (n^2 in all).
    pivot : int
        Corner (0, 1, 2) the square is collapsed onto (r = 0); r = 1 is the opposite edge.
    grade : {"none", "edge"}
        ``"edge"``: cluster the points towards the edge opposite the pivot (1 - r = (1 - u)^2)
        and towards both ends of it (t = 3 s^2 - 2 s^3), for an integrand whose derivative is
        log-singular on that edge.

    Returns
    -------
    bary : ndarray (n^2, 3)
        Barycentric coordinates of the points (weights of corners 0, 1, 2).
    weights : ndarray (n^2,)
        Quadrature weights for the *mean* over the triangle (they sum to 1).
    """
    g, wg = np.polynomial.legendre.leggauss(max(1, int(n)))
    u, wu = 0.5 * (g + 1.0), 0.5 * wg
    if grade == "edge":
        q = 2.0
        r, dr = 1.0 - (1.0 - u) ** q, q * (1.0 - u) ** (q - 1.0)
        t, dt = 3.0 * u ** 2 - 2.0 * u ** 3, 6.0 * u * (1.0 - u)
    elif grade == "none":
        r, dr, t, dt = u, np.ones_like(u), u, np.ones_like(u)
    else:
        raise ValueError(f"unknown grade {grade!r}")
    R, T = np.meshgrid(r, t, indexing="ij")
    W = ((wu * dr)[:, None] * (wu * dt)[None, :] * 2.0 * R).ravel()
    R, T = R.ravel(), T.ravel()
    bary = np.empty((len(R), 3))
    bary[:, pivot] = 1.0 - R
    bary[:, (pivot + 1) % 3] = R * (1.0 - T)
    bary[:, (pivot + 2) % 3] = R * T
    return bary, W / W.sum()


def adjacent_pairs(patches: Patches) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (i, j), i != j, of patches sharing at least one welded vertex.

    Built as the incidence matrix I (patches x vertices): P = I I^T > 0 off the diagonal.  A
    front patch and its back twin share all three vertices and are included (their factor is
    0).  T-junctions (a vertex in the middle of a neighbour's edge) are not detected.  Clusters of
    input triangles (docs/clustering.md) are left out: their pairs keep the ray-cast estimate.

    Returns
    -------
    rows, cols : ndarray (K,), int64
    """
    N = patches.n
    pv = np.asarray(patches.patch_vertices, dtype=np.int64).reshape(-1, 3)
    V = int(pv.max()) + 1 if pv.size else 0
    inc = sp.csr_matrix((np.ones(pv.size), (np.repeat(np.arange(N), 3), pv.ravel())), shape=(N, V))
    P = (inc @ inc.T).tocoo()
    off = P.row != P.col
    if patches.clustered:  # a cluster's corners are a stand-in: its pairs keep their ray-cast value
        cl = patches.is_cluster
        off &= ~cl[P.row] & ~cl[P.col]
    return P.row[off].astype(np.int64), P.col[off].astype(np.int64)


def _scene_eps(patches: Patches) -> float:
    v = patches.vertices_m
    return 1e-9 * (float(np.linalg.norm(np.ptp(v, axis=0))) if len(v) else 1.0)


def _rule_sum(patches: Patches, i: np.ndarray, j: np.ndarray, bary: np.ndarray, w: np.ndarray,
              eps_m: float, caster: RayCaster | None, rng: np.random.Generator) -> np.ndarray:
    """sum_k w_k F(dA_{x_k(i)} -> j) [* visibility] for pairs (i, j) with one rule, chunked."""
    K, Q = len(i), len(w)
    out = np.zeros(K)
    C = patches.corners_m
    nrm = patches.normals
    # pairs with no corner of j below i's plane need no horizon clip (fast path): corners in
    # the plane (a shared edge) only add edges along the horizon, which the contour integral
    # handles as they are
    above = (np.einsum("kx,kcx->kc", nrm[i], C[j] - C[i][:, :1]) > -eps_m).all(axis=1)
    per = max(1, _ROW_CHUNK // Q)
    for s in range(0, K, per):  # chunks of (pairs x points)
        e = min(s + per, K)
        m = e - s
        ii = np.repeat(i[s:e], Q)
        jj = np.repeat(j[s:e], Q)
        x = np.einsum("rc,rcx->rx", np.tile(bary, (m, 1)), C[ii])
        nx = nrm[ii]
        tri = C[jj]
        up = np.repeat(above[s:e], Q)
        f = np.empty(len(x))
        f[up] = unclipped_polygon_factor(x[up], nx[up], tri[up]) / np.pi
        f[~up] = triangle_irradiance_factor(x[~up], nx[~up], tri[~up], eps_m=eps_m) / np.pi
        if caster is not None:
            vis = np.flatnonzero(f > 0)
            if len(vis):
                u = rng.random((len(vis), 2))
                su = np.sqrt(u[:, 0])
                bj = np.stack([1.0 - su, u[:, 1] * su, su * (1.0 - u[:, 1])], axis=1)
                y = np.einsum("rc,rcx->rx", bj, tri[vis])
                f[vis[caster.occluded(x[vis], y, normals=nx[vis])]] = 0.0
        out[s:e] = (f * np.tile(w, m)).reshape(m, Q).sum(axis=1)
    return out


def pair_form_factors(patches: Patches, i: np.ndarray, j: np.ndarray, n_pts: int = 16, *,
                      caster: RayCaster | None = None, rng: np.random.Generator | None = None,
                      eps_m: float | None = None) -> np.ndarray:
    """F_ij for listed pairs: the exact point-to-triangle factor averaged over patch i.

    Pairs that share an edge or a vertex use the near-field rules (``EDGE_POINTS``^2 graded
    points pivoting on the unshared corner, ``VERTEX_POINTS``^2 points pivoting on the shared
    one) and no visibility; other pairs use an n x n collapsed Gauss rule (n = round(sqrt(
    n_pts))) and, when ``caster`` is given, one shadow ray per point.

    Parameters
    ----------
    patches : Patches
    i, j : ndarray (K,), int
        Emitter and receiver of each pair (F_ij: fraction of i's energy reaching j).
    n_pts : int
        Quadrature points per pair for non-touching pairs.
    caster : RayCaster, optional
        When given, one shadow ray per (point, non-touching pair), towards a uniformly random
        point of j, multiplies that point's factor by its visibility.  None: unoccluded.
    rng : numpy.random.Generator, optional
        For the shadow-ray targets (required; see :mod:`luxsim.seeds`).
    eps_m : float, optional
        Corners of j within this distance of the tangent plane at x count as below it, metres
        (default 1e-9 of the scene extent), so coplanar neighbours give exactly 0.

    Returns
    -------
    ndarray (K,)
        F_ij, dimensionless.
    """
    i = np.asarray(i, dtype=np.int64).ravel()
    j = np.asarray(j, dtype=np.int64).ravel()
    out = np.zeros(len(i))
    if len(i) == 0:
        return out
    eps_m = _scene_eps(patches) if eps_m is None else eps_m
    pv = patches.patch_vertices
    shared = (pv[i][:, :, None] == pv[j][:, None, :]).any(axis=2)  # (K, 3) corners of i shared with j
    count = shared.sum(axis=1)
    n_far = max(1, int(round(np.sqrt(max(int(n_pts), 1)))))
    if caster is not None and (count == 0).any():  # only non-touching pairs cast shadow rays
        rng = require_rng(rng, "pair_form_factors with visibility")
    groups = [(count == 0, collapsed_gauss_rule(n_far), caster)]
    for c in range(3):  # the 7 rules: far, and (edge, vertex) x pivot corner
        groups.append(((count == 2) & ~shared[:, c], collapsed_gauss_rule(EDGE_POINTS, c, "edge"), None))
        groups.append(((count == 1) & shared[:, c], collapsed_gauss_rule(VERTEX_POINTS, c), None))
    for sel, (bary, w), cast in groups:
        idx = np.flatnonzero(sel)
        if len(idx):
            out[idx] = _rule_sum(patches, i[idx], j[idx], bary, w, eps_m, cast, rng)
    return out  # count == 3 (a patch and its back twin, coplanar): 0


def _facing(patches: Patches, i: np.ndarray, j: np.ndarray, eps_m: float,
            touching: bool = False) -> np.ndarray:
    """Whether some corner of j is in front of i's plane and some corner of i in front of j's
    (necessary for F_ij > 0), for paired rows.

    ``touching``: every pair shares a vertex (:func:`adjacent_pairs`).  Then a pair whose two
    normals are the same bits lies in one plane (both planes hold the shared vertex), so it
    does not face: only the other pairs' corners are gathered and tested.  On a gridded floor
    that is ~90 % of the touching pairs (n = 16 open plan: 2 111 164 of 2 357 200).
    """
    C = patches.corners_m
    n = patches.normals
    out = np.zeros(len(i), dtype=bool)
    for s in range(0, len(i), _FACING_CHUNK):  # chunks of pairs: the gathered corners stay in cache
        ii, jj = i[s:s + _FACING_CHUNK], j[s:s + _FACING_CHUNK]
        at = np.arange(s, s + len(ii))
        if touching:  # coplanar neighbours (the same normal) never face each other
            tilted = np.flatnonzero((n[ii] != n[jj]).any(axis=1))
            ii, jj, at = ii[tilted], jj[tilted], at[tilted]
        Ci, Cj = C[ii], C[jj]  # gathered once each (k, 3, 3)
        a = (np.einsum("kx,kcx->kc", n[ii], Cj - Ci[:, :1]) > eps_m).any(axis=1)
        b = (np.einsum("kx,kcx->kc", n[jj], Ci - Cj[:, :1]) > eps_m).any(axis=1)
        out[at] = a & b
    return out


#: Pairs per chunk of :func:`_facing`.
_FACING_CHUNK = 1 << 15


def neighbour_pairs(patches: Patches, rings: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (i, j), i != j, within ``rings`` steps of each other in the vertex graph.

    rings = 1: pairs that share a vertex (:func:`adjacent_pairs`); rings = 2 adds the
    neighbours' neighbours, and so on (patterns of (P + I)^rings).

    Returns
    -------
    rows, cols : ndarray (K,), int64
    """
    r, c = adjacent_pairs(patches)
    if rings <= 1:
        return r, c
    N = patches.n
    P = (sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(N, N)) + sp.identity(N, format="csr")).tocsr()
    Q = P
    for _ in range(int(rings) - 1):  # a ring or two
        Q = (Q @ P).tocsr()
        Q.data[:] = 1.0
    Q = Q.tocoo()
    off = Q.row != Q.col
    return Q.row[off].astype(np.int64), Q.col[off].astype(np.int64)


def near_field_form_factors(patches: Patches, rings: int = 1, caster: RayCaster | None = None,
                            rng: np.random.Generator | None = None,
                            n_pts: int = 16) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic F_ij for every pair of patches within ``rings`` of each other.

    Touching pairs (ring 1) use the graded near-field rules and no visibility; pairs further
    out (rings >= 2) use an ``n_pts`` collapsed Gauss rule, with one shadow ray per point when
    ``caster`` is given.

    Parameters
    ----------
    patches : Patches
    rings : int
        Neighbourhood size in the vertex graph (1: pairs sharing a vertex or an edge).
    caster : RayCaster, optional
        Visibility for the non-touching pairs (rings >= 2).
    rng : numpy.random.Generator, optional
    n_pts : int
        Points per non-touching pair.

    Returns
    -------
    rows, cols : ndarray (K,), int64
        Every neighbouring pair (also those that do not face each other).
    values : ndarray (K,)
        F_ij of each pair (0 where they do not face each other).
    """
    r, c = neighbour_pairs(patches, rings)
    eps = _scene_eps(patches)
    f = np.zeros(len(r))
    face = _facing(patches, r, c, eps, touching=rings <= 1) if len(r) else np.zeros(0, bool)
    f[face] = pair_form_factors(patches, r[face], c[face], n_pts, caster=caster, rng=rng, eps_m=eps)
    return r, c, f


def _facing_pairs(patches: Patches, eps_m: float, block: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs (i, j), i != j, that pass :func:`_facing`, in row blocks."""
    C = patches.corners_m
    n = patches.normals
    N = patches.n
    off = np.einsum("ax,ax->a", n, C[:, 0])
    rows, cols = [], []
    for s in range(0, N, block):  # a few row blocks of the N x N test
        e = min(s + block, N)
        ab = (np.einsum("ax,bkx->abk", n[s:e], C) - off[s:e, None, None] > eps_m).any(axis=2)
        ba = (np.einsum("bx,akx->abk", n, C[s:e]) - off[None, :, None] > eps_m).any(axis=2)
        ok = ab & ba
        ok[np.arange(e - s), np.arange(s, e)] = False
        a, b = np.nonzero(ok)
        rows.append(a + s)
        cols.append(b)
    if not rows:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64)


def analytic_raw(patches: Patches, caster: RayCaster | None = None, n_pts: int = 16,
                 visibility: bool = True, rng: np.random.Generator | None = None,
                 max_pair_points: float = MAX_PAIR_POINTS) -> tuple[sp.csr_matrix, int]:
    """Uncorrected form factors of every facing pair from the point-to-triangle factor.

    Parameters
    ----------
    patches : Patches
    caster : RayCaster, optional
        Needed when ``visibility`` is True.
    n_pts : int
        Quadrature points per non-touching pair (rounded to a square).  Touching pairs use
        the near-field rules (see :func:`pair_form_factors`).
    visibility : bool
        One shadow ray per (point, non-touching pair) to a random point of j.  False: the scene
        is assumed free of occlusion (a convex room, two plates): exact up to quadrature.
    rng : numpy.random.Generator, optional
    max_pair_points : float
        Refuse when N^2 x n_pts exceeds this.

    Returns
    -------
    raw : scipy.sparse.csr_matrix (N, N)
    n_rays : int
        Shadow rays, at most (facing pairs x points; fewer are cast: none for touching pairs
        or where the unoccluded factor is 0).

    Raises
    ------
    InputError
        Too many patches for an O(N^2) method, visibility without a caster, or clustered patches.
    """
    N = patches.n
    cost = float(N) * float(N) * max(int(n_pts), 1)
    if cost > max_pair_points:
        raise InputError("form factor method 'analytic'",
                         f"{N} patches x {N} x {n_pts} points = {cost:.3g} pair-points exceeds the "
                         f"limit of {max_pair_points:.3g} for this O(N^2) method; use 'monte-carlo' "
                         f"or 'hemicube' (their near field is computed analytically anyway) or "
                         f"coarser patches")
    if visibility and caster is None:
        raise InputError("form factor method 'analytic'", "visibility=True needs a RayCaster")
    if patches.clustered:
        raise InputError("form factor method 'analytic'",
                         "needs triangle patches; clusters of input triangles are not (set "
                         "--cluster-max-angle 0, docs/clustering.md)")
    eps = _scene_eps(patches)
    i, j = _facing_pairs(patches, eps)
    f = pair_form_factors(patches, i, j, n_pts, caster=caster if visibility else None, rng=rng, eps_m=eps)
    keep = f > 0
    raw = sp.csr_matrix((f[keep], (i[keep], j[keep])), shape=(N, N))
    n_rays = int(len(i)) * max(1, int(round(np.sqrt(max(int(n_pts), 1))))) ** 2 if visibility else 0
    return raw, n_rays
