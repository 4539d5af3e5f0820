"""Patches from surfaces: uniform subdivision to a target edge length, clustering of triangles much
smaller than it (``luxsim.cluster``, docs/clustering.md), adaptive refinement at illuminance
gradients, vertex connectivity."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .cluster import SMALL_FRACTION, cluster_labels, fine_regions
from .sampling import points_on_triangles, triangle_areas, triangle_normals
from .scene import Scene

__all__ = ["Patches", "mesh_scene", "refine_patches", "adaptive_subdivision", "patch_edge_for", "subdivide_triangles", "find_parallelograms",
           "subdivide_parallelograms", "patch_points", "anchor_points", "cluster_parts"]


@dataclass
class Patches:
    """Radiosity elements (triangles), structure-of-arrays, world metres.

    Attributes
    ----------
    corners_m : ndarray (N, 3, 3)
    centroids_m : ndarray (N, 3)
    normals : ndarray (N, 3)
        Unit front normals.
    areas_m2 : ndarray (N,)
    material_index : ndarray (N,)
    surface_triangle : ndarray (N,)
        Index of the source triangle in ``Scene.surfaces``.
    prim_index : ndarray (N,)
        Index into ``Scene.surfaces.prim_paths``.
    two_sided : ndarray (N,), bool
    vertices_m : ndarray (V, 3)
        Welded patch vertices (shared between neighbouring patches).
    patch_vertices : ndarray (N, 3)
        Indices into ``vertices_m``; used to interpolate per-vertex values for display.
    n_degenerate_skipped : int
        Zero-area source triangles that were dropped.
    n_front : int
        Patches ``[0, n_front)`` are the geometry handed to the ray caster; a two-sided source
        triangle additionally gets a reversed twin (index ``back_twin[i]``) after them, which
        carries the radiosity of the back side.
    back_twin : ndarray (n_front,), int64
        Index of the back-side twin of each front patch, -1 when the surface is one-sided
        (a ray reaching the back of a one-sided patch is absorbed).
    element_corners_m, element_normals, element_areas_m2, element_patch, element_source
        ``None`` unless some patch is a cluster of input triangles (docs/clustering.md).  Then
        every patch is made of elements (triangles; a plain patch is its own single element):
        corners (M, 3, 3), unit normals (M, 3), areas (M,), the patch of each (M,), ascending,
        so a patch's elements are contiguous and the front patches' elements come first) and
        the source triangle of each (M,).  For a cluster, ``corners_m`` / ``patch_vertices`` are
        its largest member (a stand-in, not its geometry), ``centroids_m`` the area centroid,
        ``normals`` the area-weighted mean, ``areas_m2`` the sum of its members.
    surface_partner : ndarray (N,), int64, or None
        For a patch of a gridded parallelogram, the other source triangle of the pair (the patch
        may lie in either; ``surface_triangle`` is the first), else -1.  Per-corner data of the
        source triangles (texture coordinates) is interpolated from the one the point is in.
    """

    corners_m: np.ndarray
    centroids_m: np.ndarray
    normals: np.ndarray
    areas_m2: np.ndarray
    material_index: np.ndarray
    surface_triangle: np.ndarray
    prim_index: np.ndarray
    two_sided: np.ndarray
    vertices_m: np.ndarray
    patch_vertices: np.ndarray
    n_degenerate_skipped: int = 0
    n_front: int = 0
    back_twin: np.ndarray | None = None
    element_corners_m: np.ndarray | None = None
    element_normals: np.ndarray | None = None
    element_areas_m2: np.ndarray | None = None
    element_patch: np.ndarray | None = None
    element_source: np.ndarray | None = None
    surface_partner: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(len(self.areas_m2))

    @property
    def clustered(self) -> bool:
        """Whether some patch is a cluster of several triangles."""
        return self.element_patch is not None

    @property
    def is_cluster(self) -> np.ndarray:
        """(N,) bool: patches made of more than one element."""
        if self.element_patch is None:
            return np.zeros(self.n, dtype=bool)
        return np.bincount(self.element_patch, minlength=self.n) > 1

    @property
    def n_front_elements(self) -> int:
        """Number of elements of the front patches (the triangles handed to the ray caster)."""
        if self.element_patch is None:
            return self.n_front
        return int(np.searchsorted(self.element_patch, self.n_front))

    def ray_triangles(self) -> np.ndarray:
        """The triangles of the front patches for :class:`luxsim.raycast.RayCaster`, (M_front, 3, 3);
        a hit's triangle index is mapped to its patch by :func:`luxsim.raycast.resolve_hits`."""
        if self.element_corners_m is None:
            return self.corners_m[:self.n_front]
        return self.element_corners_m[:self.n_front_elements]

    def as_elements(self) -> tuple["Patches", np.ndarray]:
        """One patch per element (display, interpolation), and the patch of each: ``(P, index)``.

        Unclustered patches come back unchanged with ``index = arange(n)``.  Values per patch
        become values per element as ``values[index]``.
        """
        if self.element_corners_m is None:
            return self, np.arange(self.n)
        ep = self.element_patch
        flat = self.element_corners_m.reshape(-1, 3)
        v = self.vertices_m
        ext = float(np.linalg.norm(np.ptp(v, axis=0))) if len(v) else 1.0
        q = np.round((flat - flat.min(axis=0)) / (1e-9 * max(ext, 1e-9))).astype(np.int64)
        uniq, inverse = np.unique(q, axis=0, return_inverse=True)
        verts = np.zeros((len(uniq), 3))
        verts[inverse.reshape(-1)] = flat
        nfe = self.n_front_elements
        twin_el = np.full(nfe, -1, dtype=np.int64)  # elements of twins follow their front's order
        if self.back_twin is not None:
            has = self.back_twin[ep[:nfe]] >= 0
            twin_el[has] = nfe + np.arange(int(has.sum()))
        return Patches(corners_m=self.element_corners_m, centroids_m=self.element_corners_m.mean(axis=1),
                       normals=self.element_normals, areas_m2=self.element_areas_m2,
                       material_index=self.material_index[ep], surface_triangle=self.element_source,
                       prim_index=self.prim_index[ep], two_sided=self.two_sided[ep], vertices_m=verts,
                       patch_vertices=inverse.reshape(-1, 3), n_degenerate_skipped=self.n_degenerate_skipped,
                       n_front=nfe, back_twin=twin_el), ep


def _template(n: int) -> np.ndarray:
    """Barycentric corners (n*n, 3, 3) of the regular n-subdivision of a triangle."""
    tris = []
    for i in range(n):
        for j in range(n - i):
            a = (i, j)
            b = (i + 1, j)
            c = (i, j + 1)
            tris.append((a, b, c))
            if j < n - i - 1:
                tris.append(((i + 1, j), (i + 1, j + 1), (i, j + 1)))
    t = np.asarray(tris, dtype=np.float64) / n  # (n*n, 3, 2): (u, v) weights of corners 1 and 2
    w0 = 1.0 - t[..., 0] - t[..., 1]
    return np.stack([w0, t[..., 0], t[..., 1]], axis=-1)


def subdivide_triangles(corners_m: np.ndarray, max_edge_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Split each triangle regularly into n^2 similar triangles with edges <= ``max_edge_m``.

    Parameters
    ----------
    corners_m : ndarray (T, 3, 3)
    max_edge_m : float
        Target maximum edge length, metres.

    Returns
    -------
    sub_corners : ndarray (S, 3, 3)
    parent : ndarray (S,), int64
        Source triangle of each sub-triangle.
    """
    c = np.asarray(corners_m, dtype=np.float64).reshape(-1, 3, 3)
    if len(c) == 0:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    edges = np.linalg.norm(c[:, [1, 2, 0]] - c, axis=2).max(axis=1)
    n_split = np.maximum(1, np.ceil(edges / max_edge_m - 1e-9)).astype(np.int64)
    out, parent = [], []
    for n in np.unique(n_split):  # few distinct levels: loop over levels, not triangles
        sel = np.flatnonzero(n_split == n)
        w = _template(int(n))  # (s, 3, 3) barycentric
        sub = np.einsum("skc,tcx->tskx", w, c[sel]).reshape(-1, 3, 3)
        out.append(sub)
        parent.append(np.repeat(sel, len(w)))
    order = np.argsort(np.concatenate(parent), kind="stable")
    return np.concatenate(out)[order], np.concatenate(parent)[order]


def mesh_scene(scene: Scene, max_edge_m: float, cluster_max_angle_deg: float = 0.0) -> Patches:
    """Mesh the scene's reflecting surfaces into patches no larger than ``max_edge_m``.

    Zero-area (degenerate) triangles are skipped and counted.  With ``cluster_max_angle_deg`` > 0
    triangles much smaller than ``max_edge_m`` are clustered into patches of about that size
    (:func:`luxsim.cluster.cluster_labels`, docs/clustering.md); 0 (the default here) keeps one
    patch or more per input triangle.
    """
    s = scene.surfaces
    corners = s.corners()
    area = triangle_areas(corners)
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0))) if len(s.vertices_m) else 1.0
    good = np.isfinite(area) & (area > 1e-14 * max(extent, 1e-9) ** 2)  # relative to scene size
    n_bad = int((~good).sum())
    idx = np.flatnonzero(good)
    members = np.zeros(0, np.int64)
    if cluster_max_angle_deg > 0:
        members, m_src, m_lab, loose, l_src = cluster_parts(scene, corners, idx, max_edge_m, cluster_max_angle_deg,
                                                         1e-9 * max(extent, 1e-9))
        if len(members):
            idx = np.setdiff1d(idx, np.union1d(m_src, l_src))
    quads, q_parent, used, q_partner = find_parallelograms(corners[idx], s.material_index[idx] * 2 + s.two_sided[idx],
                                                           s.prim_index[idx], return_partner=True)
    rest = idx[~used]
    sub_t, par_t = subdivide_triangles(corners[rest], max_edge_m)
    sub_q, par_q = subdivide_parallelograms(quads, max_edge_m)
    sub = np.concatenate([sub_q, sub_t])
    parent = np.concatenate([idx[q_parent][par_q], rest[par_t]])
    partner = np.concatenate([idx[q_partner][par_q], np.full(len(par_t), -1, np.int64)])
    if not len(members):
        order = np.argsort(parent, kind="stable")  # keep patches of one source together
        return _assemble(scene, sub[order], parent[order], n_bad, partner=partner[order])
    sub = np.concatenate([sub, loose])  # pieces of clustered sources left out of every cluster
    parent = np.concatenate([parent, l_src])
    partner = np.concatenate([partner, np.full(len(l_src), -1, np.int64)])
    order = np.argsort(parent, kind="stable")
    return _assemble(scene, sub[order], parent[order], n_bad, members, m_src, m_lab, partner=partner[order])


def cluster_parts(scene: Scene, corners: np.ndarray, idx: np.ndarray, edge_m: float, max_angle_deg: float,
              eps_m: float) -> tuple[np.ndarray, ...]:
    """The clustered part of a mesh (docs/clustering.md).

    Returns
    -------
    members : ndarray (M, 3, 3)
        Member triangles of the clusters (pieces of the sources), sorted by cluster.
    m_src, m_lab : ndarray (M,)
        Source triangle and cluster (0 .. C-1, ascending) of each member.
    loose : ndarray (L, 3, 3)
        Pieces of clustered sources that joined no cluster (they become patches of their own).
    l_src : ndarray (L,)
    """
    s = scene.surfaces
    key = (id(s.vertices_m), id(s.triangles), hash(np.asarray(idx).tobytes()), float(edge_m), float(max_angle_deg),
           float(eps_m))
    for k, _, out in _CLUSTER_CACHE:  # the memory guard's counts (h, 2h, 4h), then the meshes
        if k == key:
            return out
    out = _cluster_parts(scene, corners, idx, edge_m, max_angle_deg, eps_m)
    _CLUSTER_CACHE[:] = [(key, (s.vertices_m, s.triangles), out)] + _CLUSTER_CACHE[:_CLUSTER_CACHE_SIZE - 1]
    return out


#: Entries (key, the arrays the key's ids name -- kept alive --, the result) of the last
#: :func:`cluster_parts` calls, newest first: one per patch edge a solve meshes (the fine mesh
#: and its two mesh-error companions).
_CLUSTER_CACHE: list = []
_CLUSTER_CACHE_SIZE = 3


def _cluster_parts(scene: Scene, corners: np.ndarray, idx: np.ndarray, edge_m: float, max_angle_deg: float,
                   eps_m: float) -> tuple[np.ndarray, ...]:
    s = scene.surfaces
    small = SMALL_FRACTION * edge_m
    empty = (np.zeros((0, 3, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3, 3)),
             np.zeros(0, np.int64))
    group = np.stack([s.material_index[idx] * 2 + s.two_sided[idx], s.prim_index[idx]], 1)
    cand = fine_regions(corners[idx], group, edge_m, max_angle_deg, eps_m)
    lum_paths = {l.path for l in scene.luminaires}
    if lum_paths:  # emitters and luminous openings stay as they are
        lum_prim = np.array([p in lum_paths for p in s.prim_paths], dtype=bool)
        cand &= ~lum_prim[s.prim_index[idx]]
    src = idx[cand]
    if len(src) < 2:
        return empty
    pieces, par = subdivide_triangles(corners[src], small)
    p_src = src[par]
    lab = cluster_labels(pieces, np.stack([s.material_index[p_src] * 2 + s.two_sided[p_src], s.prim_index[p_src]], 1),
                         edge_m, max_angle_deg, eps_m, source=par, source_corners_m=corners[src])
    n = int(lab.max()) + 1
    if n == 0:
        return empty
    cl = lab >= 0
    lo = np.full(n, np.iinfo(np.int64).max)
    hi = np.full(n, -1)
    np.minimum.at(lo, lab[cl], p_src[cl])
    np.maximum.at(hi, lab[cl], p_src[cl])
    real = lo < hi  # a cluster of the pieces of one source triangle: that triangle is meshed as before
    new = np.full(n, -1, dtype=np.int64)
    new[real] = np.arange(int(real.sum()))
    lab = np.where(cl, new[np.maximum(lab, 0)], -1)
    cl = lab >= 0
    if not cl.any():
        return empty
    taken = np.isin(p_src, np.unique(p_src[cl]))
    o = np.flatnonzero(cl)[np.argsort(lab[cl], kind="stable")]
    loose = taken & ~cl
    return pieces[o], p_src[o], lab[o], pieces[loose], p_src[loose]


def _pair_parallelograms(corners: np.ndarray, group: np.ndarray, prim: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`find_parallelograms`, also returning the second triangle of each pair:
    ``quads, first, second, used``."""
    T = len(corners)
    used = np.zeros(T, dtype=bool)
    if T < 2:
        return np.zeros((0, 4, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64), used
    c = np.asarray(corners, dtype=np.float64)
    elen = np.linalg.norm(c[:, [1, 2, 0]] - c, axis=2)          # edge k: corner k -> k+1
    k = elen.argmax(axis=1)                                      # the longest edge (diagonal candidate)
    t = np.arange(T)
    e1 = c[t, k]
    e2 = c[t, (k + 1) % 3]
    o = c[t, (k + 2) % 3]
    scale = elen.max(axis=1)
    q = 1e-9 * max(float(np.abs(c).max()), 1.0)
    key_fwd = np.concatenate([np.round(e1 / q), np.round(e2 / q)], axis=1)   # e1 -> e2
    key_rev = np.concatenate([np.round(e2 / q), np.round(e1 / q)], axis=1)   # the twin sees e2 -> e1
    keys = np.concatenate([key_fwd, key_rev]).astype(np.int64)
    g = np.concatenate([group, group])[:, None]
    pr = np.concatenate([prim, prim])[:, None]
    _, inv, cnt = np.unique(np.concatenate([keys, g, pr], axis=1), axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    fwd, rev = inv[:T], inv[T:]
    # triangle i pairs with triangle j when fwd[i] == rev[j] (the same directed diagonal reversed)
    order = np.argsort(rev, kind="stable")
    pos = np.searchsorted(rev[order], fwd)
    pos = np.minimum(pos, T - 1)
    j = order[pos]
    match = (rev[j] == fwd) & (j != t) & (cnt[fwd] == 2)
    i_idx = np.flatnonzero(match & (t < j))
    j_idx = j[i_idx]
    # parallelogram: e1 + e2 == o_i + o_j
    para = np.linalg.norm(e1[i_idx] + e2[i_idx] - o[i_idx] - o[j_idx], axis=1) <= 1e-9 * scale[i_idx]
    i_idx, j_idx = i_idx[para], j_idx[para]
    # each triangle in at most one quad
    ok = ~np.isin(i_idx, j_idx)
    i_idx, j_idx = i_idx[ok], j_idx[ok]
    used[i_idx] = True
    used[j_idx] = True
    quads = np.stack([e1[i_idx], o[j_idx], e2[i_idx], o[i_idx]], axis=1)
    return quads, i_idx, j_idx, used


def find_parallelograms(corners: np.ndarray, group: np.ndarray, prim: np.ndarray, return_partner: bool = False
                        ) -> tuple[np.ndarray, ...]:
    """Pairs of triangles that form a parallelogram across their shared longest edge.

    Rooms are mostly rectangles authored as quads; gridding a rectangle a x b into cells of
    side <= h needs about 2ab/h^2 triangles, while splitting its two triangles regularly by
    their diagonal needs 2(a^2 + b^2)/h^2 (2.6x more for a 6 m x 2.8 m wall).

    Parameters
    ----------
    corners : ndarray (T, 3, 3)
    group, prim : ndarray (T,)
        Triangles pair only within the same group (material, sidedness) and prim.

    Returns
    -------
    quads : ndarray (Q, 4, 3)
        Corners a, b, c, d counter-clockwise (a + c = b + d).
    parent : ndarray (Q,)
        The first triangle of each pair (index into ``corners``).
    used : ndarray (T,), bool
        Triangles consumed by a quad.
    partner : ndarray (Q,)
        The second triangle of each pair (with ``return_partner``).
    """
    quads, i_idx, j_idx, used = _pair_parallelograms(corners, group, prim)
    if return_partner:
        return quads, i_idx, used, j_idx
    return quads, i_idx, used


def subdivide_parallelograms(quads: np.ndarray, max_edge_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid parallelograms into cells with sides <= ``max_edge_m``, two triangles per cell.

    Returns
    -------
    sub_corners : ndarray (S, 3, 3)
    parent : ndarray (S,)
        Index of the source quad.
    """
    qd = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 3)
    if len(qd) == 0:
        return np.zeros((0, 3, 3)), np.zeros(0, np.int64)
    u = qd[:, 1] - qd[:, 0]
    w = qd[:, 3] - qd[:, 0]
    nu = np.maximum(1, np.ceil(np.linalg.norm(u, axis=1) / max_edge_m - 1e-9)).astype(np.int64)
    nv = np.maximum(1, np.ceil(np.linalg.norm(w, axis=1) / max_edge_m - 1e-9)).astype(np.int64)
    out, parent = [], []
    for a, b in np.unique(np.stack([nu, nv], 1), axis=0):  # few distinct grid shapes
        sel = np.flatnonzero((nu == a) & (nv == b))
        ii, jj = np.meshgrid(np.arange(a), np.arange(b), indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        cell = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]])  # two CCW triangles
        fu = (ii[:, None] + cell[None, :, 0]) / a   # (cells, 6)
        fv = (jj[:, None] + cell[None, :, 1]) / b
        pts = (qd[sel, 0][:, None, None] + fu[None, ..., None] * u[sel][:, None, None]
               + fv[None, ..., None] * w[sel][:, None, None])  # (q, cells, 6, 3)
        out.append(pts.reshape(-1, 3, 3))
        parent.append(np.repeat(sel, 2 * len(ii)))
    par = np.concatenate(parent)
    order = np.argsort(par, kind="stable")
    return np.concatenate(out)[order], par[order]


def refine_patches(scene: Scene, patches: Patches, split: np.ndarray) -> Patches:
    """Split the marked front patches into four (edge midpoints); their back twins follow.

    Parameters
    ----------
    scene : Scene
    patches : Patches
    split : ndarray (n_front,), bool
        Front patches to split (clusters of input triangles are never split: they stay as
        they are, docs/clustering.md).

    Returns
    -------
    Patches
        A new set of patches (indices change; T-junctions with unsplit neighbours are fine for
        radiosity, which never interpolates across patches for reported values).
    """
    nf = patches.n_front
    is_cl = patches.is_cluster[:nf]
    c = patches.corners_m[:nf]
    keep = ~np.asarray(split, dtype=bool) & ~is_cl
    cut = np.asarray(split, dtype=bool) & ~is_cl
    w = _template(2)
    halves = np.einsum("skc,tcx->tskx", w, c[cut]).reshape(-1, 3, 3)
    parent = np.concatenate([patches.surface_triangle[:nf][keep],
                             np.repeat(patches.surface_triangle[:nf][cut], 4)])
    corners = np.concatenate([c[keep], halves])
    partner = None
    if patches.surface_partner is not None:  # children lie in their parent's source pair
        sp = patches.surface_partner[:nf]
        partner = np.concatenate([sp[keep], np.repeat(sp[cut], 4)])
    if not is_cl.any():
        return _assemble(scene, corners, parent, patches.n_degenerate_skipped, partner=partner)
    ep = patches.element_patch
    el = np.flatnonzero(is_cl[np.minimum(ep, nf - 1)] & (ep < nf))
    lab = np.unique(ep[el], return_inverse=True)[1].reshape(-1)
    return _assemble(scene, corners, parent, patches.n_degenerate_skipped, patches.element_corners_m[el],
                     patches.element_source[el], lab, partner=partner)


def _assemble(scene: Scene, sub: np.ndarray, parent: np.ndarray, n_bad: int,
              cl_corners: np.ndarray | None = None, cl_source: np.ndarray | None = None,
              cl_label: np.ndarray | None = None, partner: np.ndarray | None = None) -> Patches:
    """Patches from front sub-triangles and their source triangles: adds back twins, welds vertices.

    ``cl_corners`` (M, 3, 3), ``cl_source`` (M,), ``cl_label`` (M,) ascending 0 .. C-1: member
    triangles of clusters, which become front patches after the sub-triangles.  ``partner`` (R,):
    the other source triangle of each sub-triangle's parallelogram, -1 if none (clusters get -1).
    """
    s = scene.surfaces
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0))) if len(s.vertices_m) else 1.0
    R = len(sub)
    if cl_corners is not None and len(cl_corners):
        C = int(cl_label.max()) + 1
        el_area = triangle_areas(cl_corners)
        big = np.lexsort((-el_area, cl_label))
        first = big[np.searchsorted(cl_label[big], np.arange(C))]  # the largest member of each cluster
        sub = np.concatenate([sub, cl_corners[first]])
        parent = np.concatenate([parent, cl_source[first]])
        if partner is not None:
            partner = np.concatenate([partner, np.full(C, -1, np.int64)])
    else:
        C = 0
    n_front = R + C
    twin_of = np.flatnonzero(s.two_sided[parent])
    back_twin = np.full(n_front, -1, dtype=np.int64)
    back_twin[twin_of] = n_front + np.arange(len(twin_of))
    sub = np.concatenate([sub, sub[twin_of][:, ::-1]])
    parent = np.concatenate([parent, parent[twin_of]])
    if partner is not None:
        partner = np.concatenate([partner, partner[twin_of]])
    normals = triangle_normals(sub)
    areas = triangle_areas(sub)
    centroids = sub.mean(axis=1)
    elements = {}
    if C:
        e_corners = np.concatenate([sub[:R], cl_corners])
        e_patch = np.concatenate([np.arange(R), R + cl_label])
        e_source = np.concatenate([parent[:R], cl_source])
        tw = back_twin[e_patch] >= 0
        e_corners = np.concatenate([e_corners, e_corners[tw][:, ::-1]])
        e_source = np.concatenate([e_source, e_source[tw]])
        e_patch = np.concatenate([e_patch, back_twin[e_patch[tw]]])
        o = np.argsort(e_patch, kind="stable")
        e_corners, e_patch, e_source = e_corners[o], e_patch[o], e_source[o]
        e_n = triangle_normals(e_corners)
        e_a = triangle_areas(e_corners)
        N = len(sub)
        A = np.bincount(e_patch, weights=e_a, minlength=N)
        m = np.stack([np.bincount(e_patch, weights=e_a * e_n[:, k], minlength=N) for k in range(3)], 1)
        x = np.stack([np.bincount(e_patch, weights=e_a * e_corners[:, :, k].mean(axis=1), minlength=N)
                      for k in range(3)], 1)
        cl = np.bincount(e_patch, minlength=N) > 1
        normals[cl] = m[cl] / np.linalg.norm(m[cl], axis=1)[:, None]
        areas[cl] = A[cl]
        centroids[cl] = x[cl] / A[cl][:, None]
        elements = dict(element_corners_m=e_corners, element_normals=e_n, element_areas_m2=e_a,
                        element_patch=e_patch.astype(np.int64), element_source=e_source)
    # weld vertices (quantised to 1e-9 of the scene extent) for connectivity
    flat = sub.reshape(-1, 3)
    q = np.round((flat - flat.min(axis=0)) / (1e-9 * max(extent, 1e-9))).astype(np.int64) if len(flat) else np.zeros((0, 3), np.int64)
    uniq, inverse = np.unique(q, axis=0, return_inverse=True)
    verts = np.zeros((len(uniq), 3))
    verts[inverse.reshape(-1)] = flat
    return Patches(
        corners_m=sub,
        centroids_m=centroids,
        normals=normals,
        areas_m2=areas,
        material_index=s.material_index[parent],
        surface_triangle=parent,
        prim_index=s.prim_index[parent],
        two_sided=s.two_sided[parent],
        vertices_m=verts,
        patch_vertices=inverse.reshape(-1, 3),
        n_degenerate_skipped=n_bad,
        n_front=n_front,
        back_twin=back_twin,
        surface_partner=partner,
        **elements,
    )


def patch_points(patches: Patches, start: int, stop: int, n_samples: int, rng: np.random.Generator
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Stratified uniform points on patches ``start .. stop-1`` and the surface normal at each.

    A triangle patch: :func:`luxsim.sampling.points_on_triangles`, its normal.  A cluster: the
    same draw, then each point is replaced by one on a member triangle chosen with probability
    proportional to its area (stratified: the k-th of n points takes the member at area fraction
    (k + u)/n), uniform on it, with that member's normal -- so rays start on the real surface.

    Returns
    -------
    points : ndarray (stop - start, n_samples, 3)
    normals : ndarray (stop - start, n_samples, 3)
    """
    pts = points_on_triangles(patches.corners_m[start:stop], n_samples, rng)
    nrm = np.broadcast_to(patches.normals[start:stop, None], pts.shape).copy()
    if patches.element_patch is None:
        return pts, nrm
    cl = np.flatnonzero(patches.is_cluster[start:stop])
    if not len(cl):
        return pts, nrm
    p = start + cl
    ep = patches.element_patch
    lo = np.searchsorted(ep, p)
    hi = np.searchsorted(ep, p, side="right")
    cum = np.concatenate([[0.0], np.cumsum(patches.element_areas_m2)])
    k = np.arange(n_samples)
    u = (k[None, :] + rng.random((len(p), n_samples))) / n_samples              # (P, n) in [0, 1)
    target = cum[lo][:, None] + u * (cum[hi] - cum[lo])[:, None]
    e = np.clip(np.searchsorted(cum, target, side="right") - 1, lo[:, None], hi[:, None] - 1)
    r = rng.random((len(p), n_samples, 2))
    su = np.sqrt(r[..., 0])
    b = np.stack([1.0 - su, r[..., 1] * su, su * (1.0 - r[..., 1])], axis=-1)     # (P, n, 3)
    pts[cl] = np.einsum("pnk,pnkx->pnx", b, patches.element_corners_m[e])
    nrm[cl] = patches.element_normals[e]
    return pts, nrm


def anchor_points(patches: Patches) -> tuple[np.ndarray, np.ndarray]:
    """One point on each patch and the normal there, (N, 3) each: the centroid and normal of a
    triangle patch; for a cluster, the centroid and normal of its member nearest the area centroid
    (a curved cluster's area centroid lies off its surface)."""
    pts = patches.centroids_m.copy()
    nrm = patches.normals.copy()
    if patches.element_patch is None:
        return pts, nrm
    ep = patches.element_patch
    ec = patches.element_corners_m.mean(axis=1)
    d = np.linalg.norm(ec - patches.centroids_m[ep], axis=1)
    o = np.lexsort((d, ep))
    first = o[np.searchsorted(ep[o], np.arange(patches.n))]
    cl = patches.is_cluster
    pts[cl] = ec[first[cl]]
    nrm[cl] = patches.element_normals[first[cl]]
    return pts, nrm


def patch_edge_for(scene: Scene, patch_edge_m: float, min_divisions: int) -> float:
    """The patch edge used for a scene: the preset's, but at most diagonal / ``min_divisions``.

    Parameters
    ----------
    scene : Scene
    patch_edge_m : float
        The preset's largest patch edge, metres.
    min_divisions : int
        Small scenes (a Cornell box) get at least this many patches along their bounding-box
        diagonal.

    Returns
    -------
    float
        Metres.
    """
    lo, hi = scene.bounds_m()
    diag = float(np.linalg.norm(hi - lo))
    return min(patch_edge_m, diag / min_divisions) if diag > 0 else patch_edge_m


#: ``illuminance_at(points_m (P, 3), normals (P, 3), occluders_m (T, 3, 3)) -> E_lux (P,)``
IlluminanceProbe = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def adaptive_subdivision(scene: Scene, patches: Patches, illuminance_at: IlluminanceProbe,
                         levels: int, threshold: float) -> Patches:
    """Split patches at illuminance gradients (shadow boundaries, luminaire footprints).

    Each round evaluates the illuminance (``illuminance_at``: the pipeline passes the direct
    light, which carries every sharp gradient; the inter-reflected part is smooth and judging it
    would cost an extra form-factor pass per round) at every front patch's centre and near its
    three corners, and splits the patches whose corners differ from the centre by more than
    ``threshold`` of (the centre value + 5 % of the scene mean); flat, evenly lit walls stay
    coarse.  Patches are never split below 1/2^levels of the uniform edge.

    Parameters
    ----------
    scene : Scene
    patches : Patches
        The uniform mesh.
    illuminance_at : callable
        Illuminance in lx at points with normals, occluded by the given front-patch triangles.
    levels : int
        Rounds of splitting (each halves the edge of the patches it splits).
    threshold : float
        Relative corner-to-centre difference that triggers a split.

    Returns
    -------
    Patches
    """
    base_edge = np.linalg.norm(patches.corners_m[:, [1, 2, 0]] - patches.corners_m, axis=2).max()
    min_edge = base_edge / 2 ** levels * 0.999
    for _ in range(levels):
        nf = patches.n_front
        reg = np.flatnonzero(~patches.is_cluster[:nf])  # clusters are not probed, not split
        c = patches.corners_m[reg]
        cen = patches.centroids_m[reg]
        nrm = patches.normals[reg]
        probe = np.concatenate([cen[:, None], c + 0.1 * (cen[:, None] - c)], axis=1)  # (nr, 4, 3)
        E = np.asarray(illuminance_at(probe.reshape(-1, 3), np.repeat(nrm, 4, axis=0),
                                      patches.ray_triangles())).reshape(len(reg), 4)
        ref = E[:, 0] + 0.05 * max(float(E[:, 0].mean()) if len(reg) else 0.0, 1e-300)
        spread = np.abs(E[:, 1:] - E[:, :1]).max(axis=1)
        edge = np.linalg.norm(c[:, [1, 2, 0]] - c, axis=2).max(axis=1)
        split = np.zeros(nf, dtype=bool)
        split[reg] = (spread > threshold * ref) & (edge > 2 * min_edge)
        if not split.any():
            break
        patches = refine_patches(scene, patches, split)
    return patches
