"""Patches from surfaces: uniform subdivision to a target edge length, adaptive refinement at
illuminance gradients, vertex connectivity."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .sampling import triangle_areas, triangle_normals
from .scene import Scene

__all__ = ["Patches", "mesh_scene", "refine_patches", "adaptive_subdivision", "patch_edge_for", "subdivide_triangles", "find_parallelograms",
           "subdivide_parallelograms"]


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
    surface_partner: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(len(self.areas_m2))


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


def mesh_scene(scene: Scene, max_edge_m: float) -> Patches:
    """Mesh the scene's reflecting surfaces into patches no larger than ``max_edge_m``.

    Zero-area (degenerate) triangles are skipped and counted.
    """
    s = scene.surfaces
    corners = s.corners()
    area = triangle_areas(corners)
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0))) if len(s.vertices_m) else 1.0
    good = np.isfinite(area) & (area > 1e-14 * max(extent, 1e-9) ** 2)  # relative to scene size
    n_bad = int((~good).sum())
    idx = np.flatnonzero(good)
    quads, q_parent, used, q_partner = find_parallelograms(corners[idx], s.material_index[idx] * 2 + s.two_sided[idx],
                                                           s.prim_index[idx], return_partner=True)
    rest = idx[~used]
    sub_t, par_t = subdivide_triangles(corners[rest], max_edge_m)
    sub_q, par_q = subdivide_parallelograms(quads, max_edge_m)
    sub = np.concatenate([sub_q, sub_t])
    parent = np.concatenate([idx[q_parent][par_q], rest[par_t]])
    partner = np.concatenate([idx[q_partner][par_q], np.full(len(par_t), -1, np.int64)])
    order = np.argsort(parent, kind="stable")  # keep patches of one source together
    return _assemble(scene, sub[order], parent[order], n_bad, partner[order])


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
    T = len(corners)
    used = np.zeros(T, dtype=bool)
    if T < 2:
        return (np.zeros((0, 4, 3)), np.zeros(0, np.int64), used) + ((np.zeros(0, np.int64),) if return_partner else ())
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
        Front patches to split.

    Returns
    -------
    Patches
        A new set of patches (indices change; T-junctions with unsplit neighbours are fine for
        radiosity, which never interpolates across patches for reported values).
    """
    nf = patches.n_front
    c = patches.corners_m[:nf]
    keep = ~np.asarray(split, dtype=bool)
    w = _template(2)
    halves = np.einsum("skc,tcx->tskx", w, c[~keep]).reshape(-1, 3, 3)
    parent = np.concatenate([patches.surface_triangle[:nf][keep],
                             np.repeat(patches.surface_triangle[:nf][~keep], 4)])
    corners = np.concatenate([c[keep], halves])
    partner = None
    if patches.surface_partner is not None:  # children lie in their parent's source pair
        sp = patches.surface_partner[:nf]
        partner = np.concatenate([sp[keep], np.repeat(sp[~keep], 4)])
    return _assemble(scene, corners, parent, patches.n_degenerate_skipped, partner)


def _assemble(scene: Scene, sub: np.ndarray, parent: np.ndarray, n_bad: int,
              partner: np.ndarray | None = None) -> Patches:
    """Patches from front sub-triangles and their source triangles: adds back twins, welds vertices."""
    s = scene.surfaces
    extent = float(np.linalg.norm(np.ptp(s.vertices_m, axis=0))) if len(s.vertices_m) else 1.0
    n_front = len(sub)
    twin_of = np.flatnonzero(s.two_sided[parent])
    back_twin = np.full(n_front, -1, dtype=np.int64)
    back_twin[twin_of] = n_front + np.arange(len(twin_of))
    sub = np.concatenate([sub, sub[twin_of][:, ::-1]])
    parent = np.concatenate([parent, parent[twin_of]])
    if partner is not None:
        partner = np.concatenate([partner, partner[twin_of]])
    normals = triangle_normals(sub)
    areas = triangle_areas(sub)
    # weld vertices (quantised to 1e-9 of the scene extent) for connectivity
    flat = sub.reshape(-1, 3)
    q = np.round((flat - flat.min(axis=0)) / (1e-9 * max(extent, 1e-9))).astype(np.int64) if len(flat) else np.zeros((0, 3), np.int64)
    uniq, inverse = np.unique(q, axis=0, return_inverse=True)
    verts = np.zeros((len(uniq), 3))
    verts[inverse.reshape(-1)] = flat
    return Patches(
        corners_m=sub,
        centroids_m=sub.mean(axis=1),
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
    )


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
        c = patches.corners_m[:nf]
        cen = patches.centroids_m[:nf]
        nrm = patches.normals[:nf]
        probe = np.concatenate([cen[:, None], c + 0.1 * (cen[:, None] - c)], axis=1)  # (nf, 4, 3)
        E = np.asarray(illuminance_at(probe.reshape(-1, 3), np.repeat(nrm, 4, axis=0), c)).reshape(nf, 4)
        ref = E[:, 0] + 0.05 * max(float(E[:, 0].mean()), 1e-300)
        spread = np.abs(E[:, 1:] - E[:, :1]).max(axis=1)
        edge = np.linalg.norm(c[:, [1, 2, 0]] - c, axis=2).max(axis=1)
        split = (spread > threshold * ref) & (edge > 2 * min_edge)
        if not split.any():
            break
        patches = refine_patches(scene, patches, split)
    return patches
