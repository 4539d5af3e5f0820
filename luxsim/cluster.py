"""Clustering of input triangles much smaller than the patch size into patches of about the patch size.

A finely tessellated surface (a 20 000-triangle rounded desk, a floor exported as a fine grid)
would otherwise cost one patch per input triangle however small.  Here (docs/clustering.md):

1. candidates (:func:`fine_regions`): the triangles of finely tessellated smooth regions -- more
   than ``MIN_REGION_TRIANGLES`` triangles of one group (prim, material, sidedness), connected by
   shared edges (vertices welded), neighbours' normals within ``max_angle_deg``, of mean area
   below ``SMALL_FRACTION`` h^2 / 2 -- not of a luminaire's own prim (emitters and openings stay as
   they are).  The mesher splits each regularly to edges <= ``SMALL_FRACTION`` * h (a long sliver
   becomes pieces); everything else is meshed as before (gridded or split to edges <= h);
2. :func:`cluster_labels`: the pieces' smooth regions again (pieces of neighbouring sources count
   as neighbours across the T-junctions the splitting made); each region's bounding box (of its
   centroids) is cut into ceil(extent / h) equal cells per axis, so no sliver of a cell is left;
3. a cluster is a connected set of one region in one cell; a lone piece (one the cell grid cut
   off, touching its cell-mates only at a corner) joins a neighbouring cluster;
4. normal spread = the largest angle between a member's normal and the cluster's area-weighted
   mean normal.  Its bound: ``max_angle_deg`` for a cluster of at least a patch's area h^2/2,
   min(``MAX_SPREAD_DEG``, ``max_angle_deg`` * (h^2/2) / area) for a smaller one.  A cluster beyond
   its bound is halved across the main axis of its members' normals (the largest eigenvector of
   their area-weighted covariance) and step 3 repeated, up to ``MAX_SPLIT_ROUNDS`` times; members
   of a cluster still beyond it become patches of their own.  The mesher also dissolves a cluster
   made of the pieces of one source triangle (that triangle is meshed as before), so a scene
   without finely tessellated surfaces is meshed exactly as without clustering.

A cluster is one patch: area = the sum of its members' areas, normal = the area-weighted mean,
centroid = the area centroid; its members stay its geometry (rays hit them, points are drawn on
them with their own normals).  ``max_angle_deg = 0`` turns clustering off.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .sampling import triangle_areas, triangle_normals

__all__ = ["cluster_angle_for", "SMALL_FRACTION", "MAX_SPREAD_DEG", "MIN_REGION_TRIANGLES", "cluster_labels", "fine_regions",
           "normal_spread_deg", "rotate_directions"]


def cluster_angle_for(cluster_max_angle_deg: float, form_factor_method: str, solver: str) -> float:
    """The clustering angle a solve uses, degrees: the preset's, or 0 (off) where the transport
    needs triangle patches -- the analytic form factors (point-to-triangle quadrature) and the
    hierarchical solver (its leaf pairs use the patches' corners; docs/clustering.md)."""
    if form_factor_method == "analytic" or solver == "hierarchical":
        return 0.0
    return float(cluster_max_angle_deg)

#: Regions of mean triangle area below SMALL_FRACTION h^2/2 are clustered; pieces have edges <= SMALL_FRACTION h.
SMALL_FRACTION = 0.5
#: A smooth region of at most this many triangles is never clustered (an authored face).
MIN_REGION_TRIANGLES = 2
#: Rounds of halving a cluster whose normals spread too wide (each about halves the spread).
MAX_SPLIT_ROUNDS = 8
#: Spread no cluster exceeds however small, degrees (half a right angle from its mean).
MAX_SPREAD_DEG = 45.0


def _row_ids(rows: np.ndarray) -> np.ndarray:
    """Dense ids of equal integer rows (R, K) (a faster ``np.unique(axis=0, return_inverse=True)``)."""
    rows = np.asarray(rows, dtype=np.int64).reshape(len(rows), -1)
    if len(rows) == 0:
        return np.zeros(0, np.int64)
    order = np.lexsort(rows.T[::-1])
    r = rows[order]
    new = np.concatenate([[0], (r[1:] != r[:-1]).any(axis=1).astype(np.int64)])
    ids = np.empty(len(rows), np.int64)
    ids[order] = np.cumsum(new)
    return ids


def _welded_edges(corners: np.ndarray, eps_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (a, b) of triangles sharing an edge (welded vertices), each pair once."""
    T = len(corners)
    flat = corners.reshape(-1, 3)
    q = np.round((flat - flat.min(axis=0)) / eps_m).astype(np.int64)
    vid = _row_ids(q)
    vid = vid.reshape(T, 3)
    e = np.stack([vid, vid[:, [1, 2, 0]]], axis=-1).reshape(-1, 2)       # (3T, 2)
    e.sort(axis=1)
    tri = np.repeat(np.arange(T), 3)
    ok = e[:, 0] != e[:, 1]                                             # collapsed edges join nothing
    e, tri = e[ok], tri[ok]
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, tri = e[order], tri[order]
    same = (e[1:] == e[:-1]).all(axis=1) & (tri[1:] != tri[:-1])        # consecutive equal edges
    return tri[:-1][same], tri[1:][same]


def _source_links(source: np.ndarray, key: np.ndarray, source_edges: tuple[np.ndarray, np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Links between pieces of neighbouring source triangles that lie in the same cell and group:
    one link per (source pair, key), between a representative piece of each side, and from every
    piece to the representative of its (source, key)."""
    K = int(key.max()) + 1
    sk = source * K + key
    u, first, inv = np.unique(sk, return_index=True, return_inverse=True)  # (source, key) groups, sorted
    inv = inv.reshape(-1)
    g_src = u // K
    s1, s2 = source_edges
    lo = np.searchsorted(g_src, s1)
    cnt = np.searchsorted(g_src, s1, side="right") - lo     # groups of each pair's first source
    rep = np.repeat(np.arange(len(s1)), cnt)
    g1 = np.repeat(lo, cnt) + (np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    want = s2[rep] * K + u[g1] % K
    pos = np.minimum(np.searchsorted(u, want), len(u) - 1)
    hit = u[pos] == want
    # and every piece with its group's representative: a source's pieces in one (convex) cell are
    # one piece of surface, even where splitting the cell's border left them touching only corners
    return np.concatenate([first[g1[hit]], np.arange(len(sk))]), np.concatenate([first[pos[hit]], first[inv]])


def _components(T: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    g = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(T, T))
    return connected_components(g, directed=False)[1].astype(np.int64)


def normal_spread_deg(normals: np.ndarray, areas: np.ndarray, labels: np.ndarray, n_labels: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted mean normal of each label and the largest angle of a member's normal from it.

    Returns
    -------
    mean : ndarray (n_labels, 3)
        Unit mean normals.
    spread_deg : ndarray (n_labels,)
        Degrees.
    """
    m = np.stack([np.bincount(labels, weights=areas * normals[:, k], minlength=n_labels) for k in range(3)], 1)
    length = np.linalg.norm(m, axis=1)
    mean = m / np.where(length > 0, length, 1.0)[:, None]
    cos = np.clip(np.einsum("ij,ij->i", normals, mean[labels]), -1.0, 1.0)
    spread = np.zeros(n_labels)
    np.maximum.at(spread, labels, np.degrees(np.arccos(cos)))
    spread[length <= 0] = 180.0
    return mean, spread


def cluster_labels(corners_m: np.ndarray, group: np.ndarray, edge_m: float, max_angle_deg: float,
                   eps_m: float, source: np.ndarray | None = None,
                   source_corners_m: np.ndarray | None = None) -> np.ndarray:
    """Cluster of each triangle (``0 .. C-1``), or -1 where it stays a patch (or patches) of its own.

    Parameters
    ----------
    corners_m : ndarray (T, 3, 3)
        Non-degenerate candidate triangles (pieces of :func:`fine_regions`' triangles), metres.
    group : ndarray (T,) or (T, G), int
        Triangles cluster only within one group (prim, material, sidedness).
    edge_m : float
        Patch edge h, metres: the grid cell of the clusters.
    max_angle_deg : float
        Largest normal spread of a patch-sized cluster, degrees (0: no clustering); smaller
        clusters may spread more, up to ``MAX_SPREAD_DEG`` (see the module docstring).
    eps_m : float
        Vertex welding distance, metres.
    source : ndarray (T,), int, optional
        Index of the source triangle each triangle is a piece of (into ``source_corners_m``):
        pieces of neighbouring sources (sharing an edge) are neighbours too, across the
        T-junctions that splitting them made.
    source_corners_m : ndarray (S, 3, 3), optional

    Returns
    -------
    ndarray (T,), int64
        Labels; every label names at least two triangles.
    """
    c = np.asarray(corners_m, dtype=np.float64).reshape(-1, 3, 3)
    T = len(c)
    out = np.full(T, -1, dtype=np.int64)
    if T < 2 or max_angle_deg <= 0 or not edge_m > 0:
        return out
    cand = np.arange(T)
    cc = c
    nrm = triangle_normals(cc)
    area = triangle_areas(cc)
    cen = cc.mean(axis=1)
    g = np.asarray(group, dtype=np.int64).reshape(len(c), -1)[cand]
    gid = _row_ids(g)
    cos_max = np.cos(np.radians(max_angle_deg))
    src = None if source is None else np.asarray(source, dtype=np.int64)
    shared = _welded_edges(cc, eps_m)
    if src is not None:
        s1, s2 = _welded_edges(np.asarray(source_corners_m, dtype=np.float64), eps_m)
        src_edges = (np.concatenate([s1, s2]), np.concatenate([s2, s1]))

    def links(k: np.ndarray, sub: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Neighbouring pieces of equal key whose normals differ by at most the angle (among the
        pieces ``sub`` only, indices into it, when given)."""
        a, b = shared
        if sub is not None:
            pos = np.full(len(cc), -1, dtype=np.int64)
            pos[sub] = np.arange(len(sub))
            both = (pos[a] >= 0) & (pos[b] >= 0)
            a, b = pos[a[both]], pos[b[both]]
            k_, n_ = k[sub], nrm[sub]
        else:
            k_, n_ = k, nrm
        if src is not None:
            sa, sb = _source_links(src if sub is None else src[sub], k_, src_edges)
            a, b = np.concatenate([a, sa]), np.concatenate([b, sb])
        ok = (k_[a] == k_[b]) & (np.einsum("ij,ij->i", n_[a], n_[b]) >= cos_max)
        return a[ok], b[ok]

    # smooth regions (connected, one group), each gridded into cells of about h fitted to its extent
    region_links = links(gid)
    region = _components(len(cc), *region_links)
    R = int(region.max()) + 1
    lo = np.full((R, 3), np.inf)
    hi = np.full((R, 3), -np.inf)
    np.minimum.at(lo, region, cen)
    np.maximum.at(hi, region, cen)
    ncell = np.maximum(1, np.ceil((hi - lo) / edge_m - 1e-9))
    size = np.where(hi > lo, (hi - lo) / ncell, 1.0)
    cell = np.minimum(np.floor((cen - lo[region]) / size[region]), ncell[region] - 1).astype(np.int64)
    key = _row_ids(np.column_stack([region, cell]))
    lab = _components(len(cc), *links(key))
    n = int(lab.max()) + 1
    mean, spread = normal_spread_deg(nrm, area, lab, n)
    patch_area = 0.5 * edge_m ** 2

    def allowed(lab: np.ndarray, n: int) -> np.ndarray:
        """Largest spread of each cluster: the angle, or more for a cluster smaller than a patch."""
        a = np.bincount(lab, weights=area, minlength=n)
        return np.minimum(MAX_SPREAD_DEG, max_angle_deg * np.maximum(1.0, patch_area / np.maximum(a, 1e-300)))

    for _ in range(MAX_SPLIT_ROUNDS):  # halve the wide clusters across their normals' main axis
        wide = spread > allowed(lab, n)
        if not wide.any():
            break
        # deviations from the normals' area centroid (not from the unit mean normal): their
        # area-weighted projections on any axis sum to 0, so both sides of the split are never
        # empty.  About the unit mean, a closed slab (normals cancelling, mean ~ 0 scaled up to
        # length 1 along, say, +z) put every member on one side and nothing was ever split.
        a_lab = np.bincount(lab, weights=area, minlength=n)
        centroid = np.stack([np.bincount(lab, weights=area * nrm[:, k], minlength=n) for k in range(3)], 1)
        centroid /= np.maximum(a_lab, 1e-300)[:, None]
        d = nrm - centroid[lab]
        cov = np.zeros((n, 3, 3))
        np.add.at(cov, lab, area[:, None, None] * d[:, :, None] * d[:, None, :])
        axis = np.linalg.eigh(cov)[1][:, :, -1]                          # main axis of each spread
        side = np.einsum("ij,ij->i", d, axis[lab]) > 0
        key = _row_ids(np.stack([key, 2 * lab + (side & wide[lab])], 1))
        sub = np.flatnonzero(wide[lab])  # only the wide clusters' pieces are relabelled
        sub_lab = _components(len(sub), *links(key, sub))
        lab = lab.copy()
        lab[sub] = n + sub_lab
        lab = np.unique(lab, return_inverse=True)[1].reshape(-1)
        n = int(lab.max()) + 1
        mean, spread = normal_spread_deg(nrm, area, lab, n)
    # a lone triangle cut off by the cell grid (touching its cell only at a corner) joins a
    # neighbouring cluster of its region
    a, b = region_links
    a, b = np.concatenate([a, b]), np.concatenate([b, a])
    lone = np.bincount(lab, minlength=n)[lab] == 1
    sel = lone[a] & ~lone[b]
    if sel.any():
        target = lab.copy()
        target[a[sel]] = lab[b[sel]]
        lab = np.unique(target, return_inverse=True)[1].reshape(-1)
        n = int(lab.max()) + 1
        mean, spread = normal_spread_deg(nrm, area, lab, n)
    size = np.bincount(lab, minlength=n)
    keep = (size >= 2) & (spread <= allowed(lab, n))
    new = np.full(n, -1, dtype=np.int64)
    new[keep] = np.arange(int(keep.sum()))
    out[cand] = new[lab]
    return out


def fine_regions(corners_m: np.ndarray, group: np.ndarray, edge_m: float, max_angle_deg: float,
                 eps_m: float) -> np.ndarray:
    """Triangles of finely tessellated smooth regions: the clustering candidates.

    A smooth region is a connected set of triangles of one group (sharing edges, neighbours'
    normals within ``max_angle_deg``).  It is finely tessellated when it has more than
    ``MIN_REGION_TRIANGLES`` triangles and their mean area is below ``SMALL_FRACTION`` h^2 / 2
    (half a patch of a gridded cell; h = ``edge_m``).  An authored face of one or two triangles
    (a box's side, a room's wall) never is, however thin, nor is a polygon triangulated into
    triangles about the patch size or larger.

    Returns
    -------
    ndarray (T,), bool
    """
    c = np.asarray(corners_m, dtype=np.float64).reshape(-1, 3, 3)
    T = len(c)
    if T <= MIN_REGION_TRIANGLES or max_angle_deg <= 0:
        return np.zeros(T, dtype=bool)
    nrm = triangle_normals(c)
    gid = _row_ids(np.asarray(group, dtype=np.int64).reshape(T, -1))
    a, b = _welded_edges(c, eps_m)
    ok = (gid[a] == gid[b]) & (np.einsum("ij,ij->i", nrm[a], nrm[b]) >= np.cos(np.radians(max_angle_deg)))
    region = _components(T, a[ok], b[ok])
    count = np.bincount(region)
    area = np.bincount(region, weights=triangle_areas(c))
    fine = (count > MIN_REGION_TRIANGLES) & (area < count * SMALL_FRACTION * 0.5 * edge_m ** 2)
    return fine[region]


def rotate_directions(dirs: np.ndarray, from_n: np.ndarray, to_n: np.ndarray) -> np.ndarray:
    """Rotate each direction by the smallest rotation taking unit ``from_n`` to unit ``to_n``.

    A cosine-distributed direction about ``from_n`` becomes one about ``to_n`` (the
    distribution is rotation invariant); rows with opposite normals are reflected.
    """
    d = np.asarray(dirs, dtype=np.float64)
    v = np.cross(from_n, to_n)
    c = np.einsum("ij,ij->i", from_n, to_n)
    k = 1.0 / np.maximum(1.0 + c, 1e-12)
    # Rodrigues: R d = d c + (v x d) + v (v . d) / (1 + c)
    out = d * c[:, None] + np.cross(v, d) + v * (np.einsum("ij,ij->i", v, d) * k)[:, None]
    flip = c < -1.0 + 1e-9
    out[flip] = -d[flip]
    return out
