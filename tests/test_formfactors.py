"""Form factors against closed forms, for every method that claims each case.

Closed forms: Howell's catalogue of configuration factors, C-11 (parallel equal rectangles),
C-14 (perpendicular rectangles with a common edge), C-41 (parallel coaxial discs).  Surface
to surface factors are aggregated from the patch matrix as F_12 = sum_{i in 1} A_i
sum_{j in 2} F_ij / A_1.  Every test prints the error it measured (run with ``-s``).
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import Delaunay

from luxsim.errors import InputError
from luxsim.mesh import mesh_scene
from luxsim.raycast import RayCaster
from luxsim.scene import Material, Scene, Surfaces
from luxsim.transport import formfactors as ffm
from luxsim.transport.analytic import point_to_polygon_form_factor, triangle_irradiance_factor
from luxsim.transport.ff_analytic import (adjacent_pairs, analytic_raw, collapsed_gauss_rule,
                                          near_field_form_factors, pair_form_factors)
from luxsim.transport.formfactors import (FORM_FACTOR_METHODS, compute_form_factors, enforce_reciprocity,
                                          estimate_form_factor_memory)
from luxsim.transport.hemicube import hemicube_pixels

from scenes import box_surfaces

TOL = 0.005  # 0.5 % on every closed-form case

# per-method settings used for the closed-form cases
SETTINGS = {
    "monte-carlo": dict(rays_per_patch=4096),
    "hemicube": dict(hemicube_resolution=128),
    "analytic": dict(analytic_visibility=False),  # these cases have no occluders
}


# ----------------------------------------------------------------------------- closed forms
def f_parallel_rectangles(a: float, b: float, c: float) -> float:
    """Howell C-11: a x b rectangle to an identical parallel one directly opposite at distance c."""
    X, Y = a / c, b / c
    x1, y1 = math.sqrt(1 + X * X), math.sqrt(1 + Y * Y)
    return 2.0 / (math.pi * X * Y) * (math.log(x1 * y1 / math.sqrt(1 + X * X + Y * Y))
                                      + X * y1 * math.atan(X / y1) + Y * x1 * math.atan(Y / x1)
                                      - X * math.atan(X) - Y * math.atan(Y))


def f_perpendicular_rectangles(h: float, w: float, l: float) -> float:
    """Howell C-14: rectangle w x l to a perpendicular h x l one sharing the edge of length l."""
    H, W = h / l, w / l
    S = H * H + W * W
    a = W * math.atan(1 / W) + H * math.atan(1 / H) - math.sqrt(S) * math.atan(1 / math.sqrt(S))
    b = 0.25 * (math.log((1 + W * W) * (1 + H * H) / (1 + S))
                + W * W * math.log(W * W * (1 + S) / ((1 + W * W) * S))
                + H * H * math.log(H * H * (1 + S) / ((1 + H * H) * S)))
    return (a + b) / (math.pi * W)


def f_coaxial_discs(r1: float, r2: float, h: float) -> float:
    """Howell C-41: disc of radius r1 to a parallel coaxial disc of radius r2 at distance h."""
    R1, R2 = r1 / h, r2 / h
    S = 1 + (1 + R2 * R2) / (R1 * R1)
    return 0.5 * (S - math.sqrt(S * S - 4 * (r2 / r1) ** 2))


# ----------------------------------------------------------------------------- geometry helpers
def _quad(*corners) -> tuple[np.ndarray, np.ndarray]:
    """A planar quad, corners counter-clockwise about its front normal, as two triangles."""
    return np.asarray(corners, float), np.array([[0, 1, 2], [0, 2, 3]])


def _disc(center, radius, up: bool, segments: int = 48, rings: int = 3):
    """A disc as an equal-area regular polygon, Delaunay-triangulated over concentric rings."""
    r_eq = radius * math.sqrt(2 * math.pi / (segments * math.sin(2 * math.pi / segments)))
    pts = [np.zeros((1, 2))]
    for k in range(1, rings):
        n = max(6, int(round(segments * k / rings)))
        a = 2 * np.pi * (np.arange(n) + 0.5 * (k % 2)) / n
        rr = r_eq * math.cos(math.pi / segments) * k / rings  # strictly inside the polygon
        pts.append(np.stack([rr * np.cos(a), rr * np.sin(a)], 1))
    a = 2 * np.pi * np.arange(segments) / segments
    pts.append(np.stack([r_eq * np.cos(a), r_eq * np.sin(a)], 1))
    p2 = np.concatenate(pts)
    tri = Delaunay(p2).simplices.copy()
    v = np.c_[p2, np.zeros(len(p2))] + np.asarray(center, float)
    c = v[tri]
    nz = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])[:, 2]
    flip = (nz < 0) if up else (nz > 0)
    tri[flip] = tri[flip][:, ::-1]
    return v, tri


def _surfaces(polys, two_sided=None) -> Surfaces:
    """One Surfaces from [(vertices, triangles), ...]; prim_index = position in the list."""
    V, T, tag, off = [], [], [], 0
    for k, (v, t) in enumerate(polys):
        V.append(v)
        T.append(np.asarray(t) + off)
        tag.append(np.full(len(t), k))
        off += len(v)
    T, tag = np.concatenate(T), np.concatenate(tag)
    ts = None if two_sided is None else np.concatenate([np.full(len(t), b) for (_, t), b in zip(polys, two_sided)])
    return Surfaces(np.concatenate(V), T, np.zeros(len(T), int), tag, [f"/S{k}" for k in range(len(polys))], ts)


def _mesh(surfaces: Surfaces, edge: float, closed=None):
    patches = mesh_scene(Scene(surfaces, [Material("/M", 0.5)], [], [], closed=closed), edge)
    return patches, RayCaster(patches.corners_m[:patches.n_front])


def _aggregate(F, patches, a: int, b: int) -> float:
    """Surface-to-surface factor from the patch matrix (front patches of prims a and b)."""
    front = np.arange(patches.n) < patches.n_front
    ia = np.flatnonzero((patches.prim_index == a) & front)
    ib = np.flatnonzero((patches.prim_index == b) & front)
    A = patches.areas_m2
    return float((A[ia] * np.asarray(F[ia][:, ib].sum(axis=1)).ravel()).sum() / A[ia].sum())


def _reciprocity_error(F, A) -> float:
    G = sp.diags(A) @ F
    return float(abs(G - G.T).max() / abs(G).max())


# ----------------------------------------------------------------------------- cases (cached)
@functools.lru_cache(maxsize=None)
def _case(name: str):
    """(patches, caster, closed, {label: (surface a, surface b, exact)}) of a named case."""
    if name == "parallel":  # unit squares 1 apart: C-11, a = b = c = 1
        s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]),
                       _quad([0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1])])
        p, c = _mesh(s, 0.15)
        return p, c, False, {"F12": (0, 1, f_parallel_rectangles(1, 1, 1))}
    if name == "perpendicular":  # unit squares sharing an edge: C-14, h = w = l = 1
        s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]),
                       _quad([0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 0, 0])])
        p, c = _mesh(s, 0.15)
        return p, c, False, {"F12": (0, 1, f_perpendicular_rectangles(1, 1, 1))}
    if name == "discs":  # r1 = 0.5 below r2 = 1, h = 1: C-41
        s = _surfaces([_disc([0, 0, 0], 0.5, up=True, rings=2), _disc([0, 0, 1], 1.0, up=False, rings=3)])
        p, c = _mesh(s, 10.0)  # the Delaunay triangles are the patches
        return p, c, False, {"F12": (0, 1, f_coaxial_discs(0.5, 1.0, 1.0))}
    if name == "cube":  # unit cube, closed: 0.199825 to the opposite face, 0.200044 to a neighbour
        b = box_surfaces((1.0, 1.0, 1.0))
        c = b.corners()
        n = np.round(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])).astype(int)
        faces = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]
        tag = np.array([faces.index(tuple(x // max(abs(x).max(), 1))) for x in n])
        b = Surfaces(b.vertices_m, b.triangles, b.material_index, tag, [str(f) for f in faces])
        p, cst = _mesh(b, 0.25, closed=True)
        return p, cst, True, {"opposite": (0, 1, f_parallel_rectangles(1, 1, 1)),
                              "adjacent": (0, 2, f_perpendicular_rectangles(1, 1, 1))}
    raise KeyError(name)


@functools.lru_cache(maxsize=None)
def _solve(name: str, method: str):
    p, c, closed, _ = _case(name)
    t = time.perf_counter()
    ff = compute_form_factors(p, c, method, rng=np.random.default_rng(7), closed=closed, **SETTINGS[method])
    return ff, time.perf_counter() - t


def _check(name: str, method: str, tol: float = TOL):
    p, c, closed, refs = _case(name)
    ff, dt = _solve(name, method)
    for label, (a, b, exact) in refs.items():
        got = _aggregate(ff.matrix, p, a, b)
        err = got / exact - 1
        print(f"\n{name:13s} {label:8s} {method:11s} N={p.n:4d} F={got:.6f} exact={exact:.6f} "
              f"error={err * 100:+.3f} % ({ff.n_rays / 1e6:.1f} M rays, {dt:.2f} s)")
        assert abs(err) < tol, (name, label, method, err)
    return ff


METHODS = list(FORM_FACTOR_METHODS)


# ----------------------------------------------------------------------------- closed-form cases
@pytest.mark.parametrize("method", METHODS)
def test_parallel_coaxial_squares(method):
    """C-11, a = c = 1: F = 0.19982.  The hemicube is a centroid estimate: +0.2 % here at 98
    patches per square (+0.6 % at 32, +1.1 % at 18), i.e. the one-point rule over i, not
    aliasing (see ``test_hemicube_stratified_origins_remove_the_centroid_bias``)."""
    _check("parallel", method)


@pytest.mark.parametrize("method", METHODS)
def test_parallel_coaxial_discs(method):
    """C-41, r1 = 0.5, r2 = 1, h = 1.  The discs are equal-area 48-gons; the polygon's own
    factor (analytic method, exact up to quadrature) differs from the disc's by < 0.1 %."""
    _check("discs", method)


def test_disc_polygon_error_is_small():
    p, c, _, refs = _case("discs")
    ff, _ = _solve("discs", "analytic")
    a, b, exact = refs["F12"]
    err = _aggregate(ff.matrix, p, a, b) / exact - 1
    print(f"\nequal-area 48-gon vs disc (analytic): {err * 100:+.4f} %")
    assert abs(err) < 1e-3


@pytest.mark.parametrize("method", METHODS)
def test_perpendicular_squares_sharing_an_edge(method):
    """C-14, 1 x 1 and 1 x 1: F = 0.200044.  Near field on (the default)."""
    _check("perpendicular", method)


def test_hemicube_stratified_origins_remove_the_centroid_bias():
    """Parallel unit squares 1 apart at only 32 patches per square, R = 64: the classic
    (centroid) hemicube is biased by the one-point rule over i; starting each pixel ray from its
    own stratified point of i removes that."""
    s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]),
                   _quad([0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1])])
    p, c = _mesh(s, 0.25)
    exact = f_parallel_rectangles(1, 1, 1)
    err = {}
    for origins in ("centroid", "stratified"):
        ff = compute_form_factors(p, c, "hemicube", hemicube_resolution=64, hemicube_origins=origins,
                                  rng=np.random.default_rng(1))
        err[origins] = _aggregate(ff.matrix, p, 0, 1) / exact - 1
    print(f"\nhemicube, {p.n // 2} patches per square: centroid origins {err['centroid'] * 100:+.3f} %, "
          f"stratified origins {err['stratified'] * 100:+.3f} %")
    assert err["centroid"] > 0.004 and abs(err["stratified"]) < 0.002


@functools.lru_cache(maxsize=None)
def _coarse_cube():
    b = box_surfaces((1.0, 1.0, 1.0))
    c = b.corners()
    n = np.round(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])).astype(int)
    faces = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]
    tag = np.array([faces.index(tuple(x // max(abs(x).max(), 1))) for x in n])
    p, cst = _mesh(Surfaces(b.vertices_m, b.triangles, b.material_index, tag, [str(f) for f in faces]),
                   0.34, closed=True)
    ref = compute_form_factors(p, cst, "analytic", analytic_visibility=False, closed=True).matrix
    return p, cst, ref


@pytest.mark.parametrize("method,kw", [("monte-carlo", dict(rays_per_patch=1024)),
                                       ("hemicube", dict(hemicube_resolution=64))])
def test_near_field_replaces_touching_pairs(method, kw):
    """Per-pair accuracy of the touching pairs (across the cube's edges), against the analytic
    method (exact to ~1e-5 there), with the near field off and on; and what it does to the
    opposite-face factor (the hemicube needs its default 2 rings: with 1 ring the centroid
    bias of the second ring is no longer cancelled by that of the first)."""
    p, cst, ref = _coarse_cube()
    r, c = adjacent_pairs(p)
    b = np.asarray(ref[r, c]).ravel()
    keep = b > 1e-6
    out = {}
    for label, nf, rings in [("off", False, None), ("1 ring", True, 1), ("default", True, None)]:
        ff = compute_form_factors(p, cst, method, rng=np.random.default_rng(2), closed=True,
                                  near_field=nf, near_field_rings=rings, **kw)
        a = np.asarray(ff.matrix[r, c]).ravel()
        rms = float(np.sqrt(np.mean(((a[keep] - b[keep]) / b[keep]) ** 2)))
        opp = _aggregate(ff.matrix, p, 0, 1) / f_parallel_rectangles(1, 1, 1) - 1
        out[label] = (rms, opp)
    print(f"\n{method}, cube N={p.n}, touching pairs: " + "; ".join(
        f"near field {k}: rms pair error {v[0] * 100:.2f} %, opposite face {v[1] * 100:+.2f} %"
        for k, v in out.items()))
    assert out["default"][0] < 0.02 < out["off"][0] and out["default"][0] < out["off"][0] / 5


@pytest.mark.parametrize("method", METHODS)
def test_cube_faces(method):
    """Closed unit cube: opposite face 0.199825, adjacent face 0.200044; reciprocity to 1e-10
    and every row summing to 1 within 1e-10 after the correction."""
    ff = _check("cube", method)
    p = _case("cube")[0]
    rec = _reciprocity_error(ff.matrix, p.areas_m2)
    rows = float(np.abs(np.asarray(ff.matrix.sum(axis=1)).ravel() - 1).max())
    print(f"cube {method}: reciprocity {rec:.1e}, max |row sum - 1| {rows:.1e}")
    assert rec < 1e-10 and rows < 1e-10 and ff.closed


def test_open_scene_reciprocity():
    ff, _ = _solve("parallel", "monte-carlo")
    p = _case("parallel")[0]
    rec = _reciprocity_error(ff.matrix, p.areas_m2)
    print(f"\nparallel squares (open) reciprocity {rec:.1e}, escape {ff.escape_fraction:.3f}")
    assert rec < 1e-10 and not ff.closed
    assert ff.escape_fraction == pytest.approx(1 - f_parallel_rectangles(1, 1, 1), abs=0.01)


# ----------------------------------------------------------------------------- near-field rule
@pytest.mark.parametrize("wedge_deg", [10, 45, 90, 150])
def test_near_field_rule_on_a_crease(wedge_deg):
    """Two triangles meeting along a shared edge at a wedge angle: the graded near-field rule
    (8 x 8 points) against the converged value (128 x 128 graded points), and what a plain
    16-point midpoint rule gives at a right angle."""
    w = math.radians(wedge_deg)
    tri_i = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)  # normal +z, edge y = 0 shared
    tip = np.array([0.0, math.cos(w), math.sin(w)])  # j leans over i by the wedge angle
    tri_j = np.array([[0, 0, 0], [1, 0, 0], tip])
    if np.dot(np.cross(tri_j[1] - tri_j[0], tri_j[2] - tri_j[0]), [0.3, 0.3, 0.0] - tri_j[0]) < 0:
        tri_j = tri_j[[0, 2, 1]]  # front side towards i
    s = _surfaces([(tri_i, np.array([[0, 1, 2]])), (tri_j, np.array([[0, 1, 2]]))])
    p, _ = _mesh(s, 10.0)
    i, j = (0, 1) if p.prim_index[0] == 0 else (1, 0)
    got = pair_form_factors(p, np.array([i]), np.array([j]))[0]
    shared = np.isin(p.patch_vertices[i], p.patch_vertices[j])
    bary, wts = collapsed_gauss_rule(128, int(np.flatnonzero(~shared)[0]), "edge")
    x = bary @ p.corners_m[i]
    f = triangle_irradiance_factor(x, np.repeat(p.normals[i:i + 1], len(x), 0),
                                   np.repeat(p.corners_m[j:j + 1], len(x), 0), eps_m=1e-12) / np.pi
    ref = float(f @ wts)
    msg = f"\nwedge {wedge_deg:3d} deg: F={ref:.8f}, graded 8x8 rule {got / ref - 1:+.2e}"
    if wedge_deg == 90:
        mid = []  # the 16 centroids of the regular 4-split (a 16-entry template)
        for a in range(4):
            for b in range(4 - a):
                mid.append([(a + 1 / 3) / 4, (b + 1 / 3) / 4])
                if b < 3 - a:
                    mid.append([(a + 2 / 3) / 4, (b + 2 / 3) / 4])
        mid = np.asarray(mid)
        c0, c1, c2 = p.corners_m[i]
        xm = c0 + mid[:, 0:1] * (c1 - c0) + mid[:, 1:2] * (c2 - c0)
        fm = triangle_irradiance_factor(xm, np.repeat(p.normals[i:i + 1], len(xm), 0),
                                        np.repeat(p.corners_m[j:j + 1], len(xm), 0), eps_m=1e-12).mean() / np.pi
        msg += f", 16-point midpoint rule {fm / ref - 1:+.2e}"
        assert abs(fm / ref - 1) > 1e-2  # why the near field needs the graded rule
        assert ref == pytest.approx(0.2113248659, rel=1e-8)
    print(msg)
    assert abs(got / ref - 1) < 1e-4


def test_monte_carlo_big_patches_unbiased():
    """One patch pair per square at a right angle, no near-field help: the point and direction
    strata must be decorrelated (pairing them index by index gave 0.268 instead of 0.200)."""
    s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]),
                   _quad([0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 0, 0])])
    p, c = _mesh(s, 10.0)
    ff = compute_form_factors(p, c, "monte-carlo", rays_per_patch=16384, rng=np.random.default_rng(3),
                              closed=False, near_field=False)
    exact = f_perpendicular_rectangles(1, 1, 1)
    err = _aggregate(ff.matrix, p, 0, 1) / exact - 1
    print(f"\nMC, 2 patches per square, no near field: error {err * 100:+.3f} %")
    assert abs(err) < 0.02


# ----------------------------------------------------------------------------- precision cases
def test_plates_one_millimetre_apart():
    """1 m x 1 m plates 1 mm apart: F -> 0.998 (C-11).  Checks the origin offsets and the
    float32 recentring of the ray caster.  Monte Carlo."""
    c = 0.001
    s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]),
                   _quad([0, 0, c], [0, 1, c], [1, 1, c], [1, 0, c])])
    p, cst = _mesh(s, 0.25)
    t = time.perf_counter()
    ff = compute_form_factors(p, cst, "monte-carlo", rays_per_patch=4096, rng=np.random.default_rng(1))
    exact = f_parallel_rectangles(1, 1, c)
    got = _aggregate(ff.matrix, p, 0, 1)
    print(f"\nplates 1 mm apart: F={got:.6f} exact={exact:.6f} error={(got / exact - 1) * 100:+.4f} % "
          f"({time.perf_counter() - t:.2f} s)")
    assert abs(got / exact - 1) < 5e-4
    assert not ff.closed


@functools.lru_cache(maxsize=None)
def _tiny_box():
    """A 10 m box, and a two-sided 1 mm x 1 mm square 1 mm above the floor, 1 mm from two walls."""
    box = box_surfaces((10.0, 10.0, 10.0))
    e = 1e-3
    sq = _quad([e, e, e], [2 * e, e, e], [2 * e, 2 * e, e], [e, 2 * e, e])
    s = _surfaces([(box.vertices_m, box.triangles), sq], two_sided=[False, True])
    return _mesh(s, 5.0, closed=True)


def _area_mean_point_factor(corners, normal, polygon, n: int = 12) -> float:
    """Mean over triangles ``corners`` (T, 3, 3) of the exact point-to-polygon factor."""
    bary, w = collapsed_gauss_rule(n)
    x = np.einsum("qc,tcx->tqx", bary, corners).reshape(-1, 3)
    tris = np.stack([np.repeat(polygon[:1], len(polygon) - 2, 0), polygon[1:-1], polygon[2:]], 1)
    P = len(x)
    f = triangle_irradiance_factor(np.repeat(x, len(tris), 0), np.tile(normal, (P * len(tris), 1)),
                                   np.tile(tris, (P, 1, 1))).reshape(P, -1).sum(1) / np.pi
    a = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    return float((f.reshape(len(corners), -1) @ w * a).sum() / a.sum())


@pytest.mark.parametrize("method", ["monte-carlo", "hemicube"])
def test_millimetre_patch_beside_ten_metre_walls(method):
    """The tiny patch's raw row sees nothing escape and its corrected row sums to 1; its
    factors to the ceiling 10 m away and to the wall 1 mm away match the exact point-to-polygon
    factor (averaged over the tiny patch, which matters 1 mm from a wall: the centroid value is
    0.4 % off there) within 1 %."""
    p, cst = _tiny_box()
    t = time.perf_counter()
    kw = dict(rays_per_patch=16384) if method == "monte-carlo" else dict(hemicube_resolution=128)
    ff = compute_form_factors(p, cst, method, rng=np.random.default_rng(5), closed=True, **kw)
    dt = time.perf_counter() - t
    tiny = np.flatnonzero((p.prim_index == 1) & (np.arange(p.n) < p.n_front))
    assert len(tiny) == 2 and p.areas_m2[tiny].sum() == pytest.approx(1e-6)
    F = ff.matrix
    rows = np.asarray(F.sum(axis=1)).ravel()
    x = p.centroids_m[tiny].mean(axis=0)
    up = np.array([0.0, 0.0, 1.0])
    ceiling = np.array([[0, 0, 10], [0, 10, 10], [10, 10, 10], [10, 0, 10]], float)  # ccw seen from below
    wall_x0 = np.array([[0, 0, 0], [0, 10, 0], [0, 10, 10], [0, 0, 10]], float)  # normal +x
    A = p.areas_m2
    out = {}
    for label, poly, keep in [("ceiling", ceiling, lambda q: q[:, 2] > 10 - 1e-9),
                              ("wall x=0", wall_x0, lambda q: q[:, 0] < 1e-9)]:
        exact = _area_mean_point_factor(p.corners_m[tiny], up, poly)
        if label == "ceiling":  # 10 m away the centroid is as good as the area mean
            assert exact == pytest.approx(point_to_polygon_form_factor(x, up, poly), rel=1e-6)
        cols = np.flatnonzero(keep(p.centroids_m) & (p.prim_index == 0) & (np.arange(p.n) < p.n_front))
        got = float((A[tiny] * np.asarray(F[tiny][:, cols].sum(axis=1)).ravel()).sum() / A[tiny].sum())
        out[label] = (got, exact)
    msg = ", ".join(f"{k} F={g:.5f} vs {e:.5f} ({(g / e - 1) * 100:+.2f} %)" for k, (g, e) in out.items())
    print(f"\n1 mm patch, {method}: raw row {ff.raw_row_sums[tiny].min():.6f}, "
          f"corrected row {rows[tiny].min():.12f}; {msg} ({dt:.2f} s)")
    assert np.abs(rows[tiny] - 1).max() < 1e-10 and np.abs(rows - 1).max() < 1e-10
    if method == "monte-carlo":
        assert ff.raw_row_sums[tiny].min() == 1.0  # every ray from 1 mm off three walls hit a front side
    for g, e in out.values():
        assert abs(g / e - 1) < 0.01


def test_reciprocity_weighting_keeps_a_small_patch_row():
    """A closed scene of a 1 mm^2 patch (half its rays to each of two 1 m^2 walls) and the two
    walls (facing each other); one lucky ray of wall 1 (of 4096) hit the small patch.

    Reciprocity and closure pin this 3-patch matrix completely: rows 1 and 2 sum to 1 and
    A_1 F_12 = A_2 F_21, so A_1 F_10 = A_2 F_20 and the small patch's row must be (0.5, 0.5)
    whatever the weighting.  (The former 200-sweep fixed point stopped at 1e-6 and left the
    plain mean at 0.998 / 0.002, which only np.allclose's default rtol of 1e-5 let pass.)"""
    A = np.array([1e-6, 1.0, 1.0])
    F = sp.csr_matrix(np.array([[0.0, 0.5, 0.5],
                                [1.0 / 4096, 0.0, 1.0 - 1.0 / 4096],
                                [0.0, 1.0, 0.0]]))
    for weighting in ("variance", "mean"):
        G = enforce_reciprocity(F, A, np.ones(3), weighting=weighting)
        print(f"\n{weighting}: small patch row {G[0, 1]:.12f}, {G[0, 2]:.12f}")
        # rows 1, 2 pin A_0 F_0j to 1e-16 absolute, i.e. F_0j to 1e-16 / A_0 = 1e-10
        assert G[0, 1] == pytest.approx(0.5, abs=1e-9) and G[0, 2] == pytest.approx(0.5, abs=1e-9)
        assert _reciprocity_error(G, A) < 1e-12
        assert np.allclose(np.asarray(G.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)


def test_closure_converges_when_patch_areas_span_four_decades():
    """Furniture beside walls: areas from 2.8e-5 to 0.125 m^2 (4 400x, the rounded-desk case of
    issue 9).  The symmetric scaling must reach row sums of 1 to 1e-12 (the former fixed point
    was still 1e-4 off after 200 sweeps) and say so in its report."""
    from luxsim.transport.ff_correction import correct_form_factors
    rng = np.random.default_rng(8)
    N = 400
    A = np.exp(rng.uniform(np.log(2.8e-5), np.log(0.125), N))
    W = sp.random(N, N, density=0.05, random_state=9, format="csr")
    W = (W + W.T).tocsr()
    W.setdiag(0.0)
    W.eliminate_zeros()
    F = sp.diags(1.0 / np.asarray(W.sum(axis=1)).ravel()) @ W  # rows sum to 1, not reciprocal
    G, report = correct_form_factors(F, A, np.ones(N))
    rows = np.asarray(G.sum(axis=1)).ravel()
    print(f"\n{report}")
    assert np.abs(rows - 1).max() < 1e-12 and report.row_sum_error < 1e-12
    assert _reciprocity_error(G, A) < 1e-12
    assert report.reciprocity_defect > 0.01  # the input was far from reciprocal, and it says so


# ----------------------------------------------------------------------------- interface, memory
def test_unknown_method_lists_the_names():
    p, c, _, _ = _case("parallel")
    with pytest.raises(InputError) as e:
        compute_form_factors(p, c, "radiosity-by-magic")
    print(f"\n{e.value}")
    assert e.value.where == "form factor method"
    assert all(name in str(e.value) for name in FORM_FACTOR_METHODS)


def test_memory_estimate_grows_and_guard_raises(monkeypatch):
    a = estimate_form_factor_memory(100, 256)
    b = estimate_form_factor_memory(1000, 256)
    c = estimate_form_factor_memory(1000, 1024)
    huge = estimate_form_factor_memory(10_000_000, 4096)
    print(f"\nmemory estimates: {a} B, {b} B, {c} B; 1e7 patches x 4096 rays {huge / 2**30:.0f} GiB")
    assert 0 < a < b < c < huge
    assert estimate_form_factor_memory(1000, 10**6) < 1.05 * estimate_form_factor_memory(1000, 1000)  # nnz <= N^2
    p, cst, _, _ = _case("parallel")
    monkeypatch.setattr(ffm, "_physical_memory_bytes", lambda: 1 << 20)  # a 1 MiB machine
    with pytest.raises(InputError) as e:
        compute_form_factors(p, cst, "monte-carlo", rays_per_patch=64)
    print(e.value)
    assert e.value.where == "form factors" and "GiB" in str(e.value)


def test_analytic_refuses_too_many_patches():
    s = _surfaces([_quad([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0])])
    p, c = _mesh(s, 0.01)  # 20 000 patches
    with pytest.raises(InputError) as e:
        analytic_raw(p, c)
    print(f"\n{e.value}")
    assert "O(N^2)" in str(e.value)


def test_hemicube_delta_form_factors_sum_to_one():
    for R in (16, 64, 128):
        d, f = hemicube_pixels(R, normalise=False)
        print(f"\nhemicube R={R}: {len(f)} pixels, sum of delta form factors - 1 = {f.sum() - 1:+.2e}")
        assert len(f) == 3 * R * R and abs(f.sum() - 1) < 3.0 / R ** 2
        assert np.allclose(np.linalg.norm(d, axis=1), 1) and (d[:, 2] > 0).all()
    with pytest.raises(InputError):
        hemicube_pixels(7)


def test_shared_near_field_values_give_the_same_matrix():
    """Two half-ray estimates can share one near-field computation."""
    p, cst, _ = _coarse_cube()
    nfv = near_field_form_factors(p, 1, caster=cst)
    a = compute_form_factors(p, cst, "monte-carlo", rays_per_patch=128, rng=np.random.default_rng(4), closed=True)
    b = compute_form_factors(p, cst, "monte-carlo", rays_per_patch=128, rng=np.random.default_rng(4), closed=True,
                             near_field_values=nfv)
    print(f"\nshared near field: {len(nfv[0])} pairs, max |difference| {abs(a.matrix - b.matrix).max():.1e}")
    assert abs(a.matrix - b.matrix).max() == 0.0 and a.near_field_pairs == b.near_field_pairs


def test_near_field_keeps_every_touching_pair_that_faces_on_a_tilted_cube():
    """The near field skips touching pairs whose normals are the same bits (coplanar: they
    never face).  On a cube turned off every axis (no normal component is 0, so no shortcut on
    components can pass) its values must equal the near-field rule over every touching pair,
    coplanar neighbours 0 (the rule gives them round-off, ~1e-17), and the pairs across the
    cube's edges > 0."""
    b = box_surfaces((1.0, 1.0, 1.0))
    c = b.corners()
    n = np.round(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])).astype(int)
    faces = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)]
    tag = np.array([faces.index(tuple(x // max(abs(x).max(), 1))) for x in n])
    a1, a2 = math.radians(33.0), math.radians(21.0)
    rz = np.array([[math.cos(a1), -math.sin(a1), 0], [math.sin(a1), math.cos(a1), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(a2), -math.sin(a2)], [0, math.sin(a2), math.cos(a2)]])
    ry = np.array([[math.cos(a1), 0, math.sin(a1)], [0, 1, 0], [-math.sin(a1), 0, math.cos(a1)]])
    turned = Surfaces(b.vertices_m @ (ry @ rx @ rz).T + [1.0e3, -2.0e3, 50.0], b.triangles, b.material_index, tag,
                      [str(f) for f in faces])
    p, _ = _mesh(turned, 0.34, closed=True)
    assert (np.abs(p.normals) > 0.1).all()  # no normal component near 0
    r, c2, f = near_field_form_factors(p, 1)
    every = pair_form_factors(p, r, c2)  # the rule on every touching pair, no shortcut
    same_face = p.prim_index[r] == p.prim_index[c2]
    print(f"\ntilted cube: {len(r)} touching pairs, {int(same_face.sum())} coplanar, "
          f"{int((f > 0).sum())} facing")
    assert same_face.any() and (f[same_face] == 0).all()
    assert (f[~same_face & (p.prim_index[r] >= 0)] > 0).sum() > 0
    kept = f > 0
    np.testing.assert_array_equal(f[kept], every[kept])
    assert np.abs(every[~kept]).max() < 1e-12  # the pairs set to 0 are 0 to round-off by the rule too


def test_rows_the_balancing_leaves_above_one_are_scaled_down_to_one(monkeypatch):
    """Physical by construction: if the reciprocity balancing cannot meet a row's target (an open
    scene, a patch its partners barely see back) and leaves it above 1, that row is scaled to 1 and
    the report counts it (a warning says reciprocity is not exact there)."""
    import scipy.sparse as sp
    from luxsim.transport import ff_correction as fc
    F = sp.csr_matrix(np.array([[0.0, 0.5, 0.3], [0.5, 0.0, 0.2], [0.3, 0.2, 0.0]]))
    monkeypatch.setattr(fc, "balance_symmetric", lambda G, t, **kw: (np.array([1.5, 1.0, 1.0]), 1))
    out, rep = fc.correct_form_factors(F, np.ones(3), np.ones(3))
    rows = np.asarray(out.sum(axis=1)).ravel()
    assert rows.max() <= 1.0 + 1e-12
    assert rep.rows_clamped == 1 and rep.max_clamped_excess == pytest.approx(1.5 * (0.5 + 0.3) - 1.0)
    assert any("scaled down to 1" in w for w in rep.warnings())


def test_the_mean_of_the_halves_reports_the_rows_either_half_had_to_clamp(monkeypatch):
    """The solve warns from the mean's correction report, so it must carry what either half's
    balancing could not meet (rows scaled down to 1), and the tolerance it balanced to."""
    from luxsim.transport import ff_correction as fc
    p, cst, _ = _coarse_cube()
    real = fc.balance_symmetric

    def short_of_one_row(G, t, **kw):  # the first row overshoots its target, as an unmet target does
        d, steps = real(G, t, **kw)
        d[0] *= 1.5
        return d, steps

    monkeypatch.setattr(fc, "balance_symmetric", short_of_one_row)
    ff, halves = ffm.split_form_factors(p, cst, "monte-carlo", rays_per_patch=64, hemicube_resolution=64, closed=True,
                                        rng_a=np.random.default_rng(1), rng_b=np.random.default_rng(2),
                                        closure_tolerance=1e-7)
    assert all(h.correction.rows_clamped >= 1 for h in halves)
    assert ff.correction.rows_clamped == max(h.correction.rows_clamped for h in halves)
    assert ff.correction.max_clamped_excess == max(h.correction.max_clamped_excess for h in halves) > 0.1
    assert ff.correction.tolerance == 1e-7
    assert any("scaled down to 1" in w for w in ff.correction.warnings())
