"""Adaptive penumbrae of area emitters (issue 9, item 1a) against closed forms.

Geometry after CIE 171:2006 case 5.7: a 4 m x 3 m Lambertian wall (x = 0, emitting +x) partly
hidden by a black 4 m x 0.2 m x 1 m obstruction (x 1.0 .. 1.2 m, standing on the floor, the
wall's full width; a variant 2 m wide gives a shadow with corners).  Receivers on the floor
behind it (facing up) and on a vertical plane at x = 3 m (facing the wall), plus points that see
all of the wall or none of it.

Reference, in closed form: seen from a receiver x, the obstruction hides the convex hull of its
eight corners projected from x onto the wall's plane; the visible part of the (convex) emitter
polygon P is P minus (P cap hull), so E = L [F(P) - F(P cap hull)] with F Lambert's contour
integral of a convex polygon (:func:`luxsim.transport.analytic.point_to_polygon_form_factor`) and
``P cap hull`` by Sutherland-Hodgman clipping.  Exact for any receiver from which the whole
obstruction lies between it and the wall's plane.
"""

from __future__ import annotations

import numpy as np
import pytest

from luxsim.luminaires import AreaModel, luminaire_model
from luxsim.raycast import RayCaster
from luxsim.scene import Luminaire
from luxsim.transport.analytic import point_to_polygon_form_factor
from scenes import box_surfaces

L_WALL = 1000.0  # cd/m^2
WALL = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [0.0, 3.0]])  # (y, z), counter-clockwise about +x
FULL_WIDTH = ((1.0, 0.0, 0.0), (1.2, 4.0, 1.0))
TWO_METRES = ((1.0, 1.0, 0.0), (1.2, 3.0, 1.0))


# ------------------------------------------------------------------------------ geometry
def wall_emitter(polygon_yz: np.ndarray = WALL) -> Luminaire:
    """A Lambertian convex polygon in the plane x = 0 emitting towards +x, L = L_WALL."""
    P = np.c_[np.zeros(len(polygon_yz)), polygon_yz]
    tris = np.stack([np.repeat(P[:1], len(P) - 2, 0), P[1:-1], P[2:]], axis=1)
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1).sum()
    return Luminaire("/Wall", "mesh", np.pi * L_WALL * area, triangles_m=tris)


def obstruction(box) -> RayCaster:
    lo, hi = box
    return RayCaster(box_surfaces(tuple(np.subtract(hi, lo)), origin=lo, inward=False).corners())


def _clip(poly: list, a: np.ndarray, b: np.ndarray) -> list:
    """Sutherland-Hodgman: the part of a 2-D polygon left of the directed line a -> b."""
    out = []
    side = [(b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) for p in poly]
    for k in range(len(poly)):
        p, q, sp, sq = poly[k], poly[(k + 1) % len(poly)], side[k], side[(k + 1) % len(poly)]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            out.append(p + sp / (sp - sq) * (q - p))
    return out


def _hull(pts: np.ndarray) -> list:
    """Convex hull (counter-clockwise) of 2-D points, Andrew's monotone chain."""
    pts = sorted(map(tuple, pts))

    def half(seq):
        h = []
        for p in seq:
            while len(h) >= 2 and ((h[-1][0] - h[-2][0]) * (p[1] - h[-2][1])
                                   - (h[-1][1] - h[-2][1]) * (p[0] - h[-2][0])) <= 0:
                h.pop()
            h.append(p)
        return h
    lower, upper = half(pts), half(reversed(pts))
    return [np.array(p) for p in lower[:-1] + upper[:-1]]


def _F(x: np.ndarray, n: np.ndarray, poly_yz: list) -> float:
    if len(poly_yz) < 3:
        return 0.0
    return point_to_polygon_form_factor(x, n, [np.r_[0.0, p] for p in poly_yz])


def reference_lux(x: np.ndarray, n: np.ndarray, box, polygon_yz: np.ndarray = WALL) -> tuple[float, float]:
    """Exact occluded and unoccluded illuminance (lx) at x from the wall behind ``box``."""
    lo, hi = box
    V = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])])
    assert np.all((V[:, 0] >= 0) & (V[:, 0] < x[0])), "the obstruction must lie between x and the wall"
    t = x[0] / (x[0] - V[:, 0])
    hull = _hull(x[None, 1:] + t[:, None] * (V[:, 1:] - x[None, 1:]))
    poly = [np.asarray(p, float) for p in polygon_yz]
    hidden = poly
    for k in range(len(hull)):
        hidden = _clip(hidden, hull[k], hull[(k + 1) % len(hull)])
        if not hidden:
            break
    full = np.pi * L_WALL * _F(x, n, poly)
    return full - np.pi * L_WALL * _F(x, n, hidden), full


def receivers() -> tuple[np.ndarray, np.ndarray]:
    """Floor points behind the obstruction (facing up), a vertical plane at x = 3 m facing the
    wall, two points high up that see the whole wall and two just behind it that see none."""
    pts, nrm = [], []
    for xx in (2.0, 2.5, 3.0, 3.5, 4.0):
        for yy in (0.5, 2.0, 3.5):
            pts.append((xx, yy, 0.0))
            nrm.append((0.0, 0.0, 1.0))
    for zz in (0.1, 0.5, 0.9, 1.3, 1.7, 2.1, 2.5):
        for yy in (0.3, 2.0):
            pts.append((3.0, yy, zz))
            nrm.append((-1.0, 0.0, 0.0))
    pts += [(1.5, 2.0, 2.5), (1.5, 0.7, 2.8), (1.3, 2.0, 0.1), (1.3, 2.0, 0.3)]
    nrm += [(-1.0, 0.0, 0.0)] * 4
    return np.array(pts), np.array(nrm)


def _errors(model: AreaModel, pts, nrm, caster, ref, rays: int, seeds: int, adaptive: bool = True):
    """Relative errors (seeds, P), the results of the last seed."""
    rel, res = [], None
    for s in range(seeds):
        res = model.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(1000 + s),
                                                shadow_rays=rays, adaptive=adaptive)
        rel.append(np.where(ref > 0, res.E_lux / np.where(ref > 0, ref, 1.0) - 1.0, res.E_lux))
    return np.array(rel), res


# ------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("box", [FULL_WIDTH, TWO_METRES], ids=["4m-obstruction", "2m-obstruction"])
def test_closed_form_reference_agrees_with_many_shadow_rays(box):
    """The clipped-polygon reference against the former ratio estimator with 20 x 4096 rays
    (its standard error ~2e-4 here): within 5 standard errors at three penumbra points."""
    model = luminaire_model(wall_emitter())
    caster = obstruction(box)
    pts = np.array([[2.0, 2.0, 0.0], [3.0, 0.5, 0.0], [3.0, 2.0, 0.5]])
    nrm = np.array([[0, 0, 1.0], [0, 0, 1.0], [-1.0, 0, 0]])
    for x, n in zip(pts, nrm):
        ref, full = reference_lux(x, n, box)
        est = [model.direct_illuminance_detailed(x[None], n[None], caster, np.random.default_rng(s),
                                                 shadow_rays=4096, adaptive=False).E_lux[0] for s in range(20)]
        mean, se = np.mean(est), np.std(est) / np.sqrt(len(est))
        print(f"{x}: closed form {ref:.3f} lx (unoccluded {full:.3f}); 20 x 4096 rays {mean:.3f} +- {se:.3f}")
        assert 0 < ref < full
        assert abs(mean - ref) < 5 * se + 1e-9 * ref


@pytest.mark.parametrize("box", [FULL_WIDTH, TWO_METRES], ids=["4m-obstruction", "2m-obstruction"])
def test_adaptive_penumbra_against_closed_form(box):
    """Old (ratio estimator over the whole emitter) vs new (adaptive) at 256 shadow rays, and
    new at 1024, RMS relative error over 8 seeds per receiver (the table is printed):

    * all-or-nothing receivers: the new value is exact (error 0, ``exact`` True, stderr 0);
    * every penumbra receiver where the old RMS error is >= 1 %: at 256 rays the new one is at
      least 3.5x lower (measured 3.9x .. 100x, median 8-11x) and <= 0.8 % (measured <= 0.63 %,
      where only a 14 % strip of the wall is visible along the 4 m edge, or along the 2 m
      obstruction's three edges); at 1024 rays <= 0.25 % (measured <= 0.17 %).  The 256-ray
      error is about twice what corner rays alone would give (0.13 % at most where >= 30 % is
      visible behind the full-width obstruction): a quarter of the budget goes to test rays and
      an eighth to verifying samples, the price of finding small occluders (see
      test_small_occluder_between_the_corners_is_found_without_bias).
    """
    model = luminaire_model(wall_emitter())
    assert model._cells().shape == 4  # the wall is one parallelogram cell
    caster = obstruction(box)
    pts, nrm = receivers()
    ref, full = np.array([reference_lux(x, n, box) for x, n in zip(pts, nrm)]).T
    vis = ref / full
    old, _ = _errors(model, pts, nrm, caster, ref, 256, 8, adaptive=False)
    new, res = _errors(model, pts, nrm, caster, ref, 256, 8)
    new1k, _ = _errors(model, pts, nrm, caster, ref, 1024, 8)
    rms = lambda e: np.sqrt((e ** 2).mean(axis=0))  # noqa: E731
    o, w, w1 = rms(old), rms(new), rms(new1k)
    decided = (vis == 0) | (vis == 1)
    print(f"\n{'receiver':>22} {'visible':>7} {'old rms':>8} {'new rms':>8} {'new 1024':>8}  exact")
    for k in range(len(pts)):
        print(f"{np.array2string(pts[k], precision=1):>22} {vis[k]:7.3f} {o[k]:8.2%} {w[k]:8.3%} {w1[k]:8.3%}  {res.exact[k]}")
    assert decided.sum() == 4
    assert np.all(np.abs(new[:, decided]) <= 1e-12) and res.exact[decided].all()
    assert np.all(res.stderr_lux[decided] == 0)
    pen = ~decided & (o >= 0.01)
    assert pen.sum() >= 20 and not res.exact[pen].any()
    assert np.all(w[pen] <= o[pen] / 3.5), (o[pen] / w[pen]).min()
    assert np.all(w[pen] <= 0.008), w[pen].max()
    assert np.all(w1[pen] <= 0.0025), w1[pen].max()


def test_standard_error_covers_the_closed_form():
    """The reported standard error (only the pieces left mixed contribute) is calibrated:
    over 30 seeds x 25 penumbra receivers, 95 % intervals contain the closed form 90-99 % of
    the time and the RMS z-score is 0.8 .. 1.25."""
    model = luminaire_model(wall_emitter())
    caster = obstruction(TWO_METRES)
    pts, nrm = receivers()
    ref = np.array([reference_lux(x, n, TWO_METRES)[0] for x, n in zip(pts, nrm)])
    z = []
    for s in range(30):
        r = model.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(s), shadow_rays=256)
        pen = ~r.exact
        z.append((r.E_lux[pen] - ref[pen]) / r.stderr_lux[pen])
    z = np.concatenate(z)
    cover, rz = np.mean(np.abs(z) < 1.96), np.sqrt(np.mean(z ** 2))
    print(f"coverage {cover:.3f}, rms z {rz:.3f} over {len(z)} values")
    assert 0.90 <= cover <= 0.99 and 0.8 <= rz <= 1.25


def test_triangle_cells_disk_like_emitter():
    """An emitter whose triangles do not pair into parallelograms (a hexagon fan) is refined
    on its triangles: penumbra errors at 256 rays at least 5x below the former method's
    (measured 7.5x .. 100x) and <= 0.8 %, exact where all-or-nothing."""
    ang = np.radians(np.arange(6) * 60.0)
    hexagon = np.c_[2.0 + 1.5 * np.cos(ang), 1.5 + 1.5 * np.sin(ang)]
    model = luminaire_model(wall_emitter(hexagon))
    assert model._cells().shape == 3
    caster = obstruction(FULL_WIDTH)
    pts, nrm = receivers()
    ref, full = np.array([reference_lux(x, n, FULL_WIDTH, hexagon) for x, n in zip(pts, nrm)]).T
    vis = np.where(full > 0, ref / np.where(full > 0, full, 1.0), 0.0)
    old, _ = _errors(model, pts, nrm, caster, ref, 256, 6, adaptive=False)
    new, res = _errors(model, pts, nrm, caster, ref, 256, 6)
    o, w = np.sqrt((old ** 2).mean(0)), np.sqrt((new ** 2).mean(0))
    pen = (vis > 0) & (vis < 1) & (o >= 0.01)
    print("hexagon: old rms", np.round(100 * o[pen], 2), "% -> new", np.round(100 * w[pen], 3), "%")
    assert pen.sum() >= 15
    assert np.all(w[pen] <= 0.008) and np.all(w[pen] <= o[pen] / 5)
    decided = (vis == 0) | (vis == 1)
    assert np.all(np.abs(new[:, decided]) <= 1e-12) and res.exact[decided].all()


class _CountingCaster:
    """A RayCaster stand-in that counts the shadow rays per origin point."""

    def __init__(self, caster: RayCaster) -> None:
        self.caster, self.n_triangles, self.count = caster, caster.n_triangles, {}

    def occluded(self, origins, targets, **kw):
        for o in map(tuple, np.round(np.asarray(origins), 9)):
            self.count[o] = self.count.get(o, 0) + 1
        return self.caster.occluded(origins, targets, **kw)


@pytest.mark.parametrize("rays", [16, 64, 256])
def test_shadow_ray_budget_per_receiver_is_kept(rays):
    """Corner rays and samples together never exceed ``shadow_rays`` per receiver."""
    model = luminaire_model(wall_emitter())
    caster = _CountingCaster(obstruction(TWO_METRES))
    pts, nrm = receivers()
    model.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(0), shadow_rays=rays)
    used = np.array(list(caster.count.values()))
    print(f"budget {rays}: rays per receiver {used.min()} .. {used.max()}")
    assert used.max() <= rays


def test_fully_visible_emitter_is_bit_identical_to_unoccluded():
    """An occluder that hides nothing: the value is the unpieced contour integral, bit for bit,
    exact and without error; so is an emitter seen through nothing at all."""
    model = luminaire_model(wall_emitter())
    caster = obstruction(((5.0, 0.0, 0.0), (5.2, 4.0, 1.0)))  # behind the receivers
    pts = np.array([[3.0, 2.0, 0.0], [2.0, 1.0, 1.5], [4.0, 3.0, 0.2]])
    nrm = np.array([[0, 0, 1.0], [-1.0, 0, 0], [-0.6, 0.0, 0.8]])
    free = model.direct_illuminance_detailed(pts, nrm, None, np.random.default_rng(0), shadow_rays=256)
    occ = model.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(0), shadow_rays=256)
    assert np.array_equal(free.E_lux, occ.E_lux)
    assert occ.exact.all() and not occ.stderr_lux.any() and not occ.bound_rel.any()
    ref = np.array([np.pi * L_WALL * _F(x, n, list(WALL)) for x, n in zip(pts, nrm)])
    np.testing.assert_allclose(occ.E_lux, ref, rtol=1e-12)


def test_direct_illuminance_returns_the_detailed_fields():
    """``direct_illuminance`` is the first three fields of ``direct_illuminance_detailed``."""
    model = luminaire_model(wall_emitter())
    caster = obstruction(FULL_WIDTH)
    pts, nrm = receivers()
    a = model.direct_illuminance(pts, nrm, caster, np.random.default_rng(4), shadow_rays=64)
    b = model.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(4), shadow_rays=64)
    assert all(np.array_equal(x, y) for x, y in zip(a, b[:3]))


def test_exact_flags_of_point_and_sphere_models():
    """A point's single shadow ray decides (exact); a sphere's samples are exact where they
    agree and sampled (with a standard error) where they disagree."""
    caster = obstruction(((1.0, 1.9, 0.0), (1.2, 2.1, 1.0)))  # a post in front of the wall
    point = luminaire_model(Luminaire("/P", "point", 1000.0, position_m=(0.5, 2.0, 0.5)))
    sphere = luminaire_model(Luminaire("/S", "sphere", 1000.0, position_m=(0.5, 2.0, 0.5), radius_m=0.2))
    pts = np.array([[3.0, 2.0, 0.5], [3.0, 0.5, 0.5], [3.0, 2.35, 0.5]])  # behind the post, clear, its edge
    nrm = np.tile([-1.0, 0, 0], (3, 1))
    r = point.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(0), shadow_samples=1)
    assert r.exact.all() and r.E_lux[0] == 0 and r.E_lux[1] > 0 and not r.bound_rel.any()
    s = sphere.direct_illuminance_detailed(pts, nrm, caster, np.random.default_rng(0), shadow_samples=64)
    print("sphere: E", s.E_lux, "exact", s.exact, "stderr", s.stderr_lux)
    assert s.exact[1] and s.stderr_lux[1] == 0
    assert not s.exact[2] and s.stderr_lux[2] > 0


def _tube(length=0.6, radius=0.02, n=16, centre=(2.0, 2.0, 2.5)) -> np.ndarray:
    """A tube light's lateral surface: n long thin quads (two triangles each), normals outward."""
    a = 2 * np.pi * np.arange(n) / n
    ring = np.c_[np.zeros(n), radius * np.cos(a), radius * np.sin(a)]
    p0, p1 = ring - [length / 2, 0, 0], ring + [length / 2, 0, 0]
    k2 = (np.arange(n) + 1) % n
    t = np.concatenate([np.stack([p0, p1, p1[k2]], 1), np.stack([p0, p1[k2], p0[k2]], 1)])
    nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    flip = np.einsum("ij,ij->i", nrm, t.mean(1) * [0, 1, 1]) < 0
    t[flip] = t[flip][:, ::-1]
    return t + np.asarray(centre)


def test_small_occluder_between_the_corners_is_found_without_bias():
    """A 0.6 m x 4 cm tube light over a 10 cm post that stops 8 cm below it: the post's shadow
    covers the middle of the tube's long thin cells and none of their corners.  Corner rays
    alone call the tube fully visible (up to 11 % too bright, reported exact); the test rays
    find the shadow and the verifying samples keep the result unbiased: at 256 rays the mean
    over 12 seeds is within 4 standard errors of an 8 x 16384-ray reference at every receiver,
    and the RMS error is no worse than the former estimator's (measured max 2.8 % vs 7.6 %,
    mean 1.0 % vs 2.6 %); the reported standard error is within 0.5 .. 2x of the spread."""
    lum = Luminaire("/Tube", "cylinder", 1000.0, position_m=(2.0, 2.0, 2.5), triangles_m=_tube())
    model = luminaire_model(lum)
    assert model._cells().shape == 4
    post = RayCaster(box_surfaces((0.1, 0.1, 2.4), origin=(1.8, 1.95, 0.0), inward=False).corners())
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(0, 4, 30), rng.uniform(0, 4, 30), rng.uniform(0, 2, 30)]
    nrm = np.tile([0, 0, 1.0], (30, 1))
    big = [model.direct_illuminance_detailed(pts, nrm, post, np.random.default_rng(s), shadow_rays=16384,
                                             adaptive=False) for s in range(8)]
    ref = np.mean([r.E_lux for r in big], axis=0)
    ref_se = np.sqrt(np.mean([r.stderr_lux ** 2 for r in big], axis=0) / len(big))
    free = model.direct_illuminance_detailed(pts, nrm, None, rng, shadow_rays=256).E_lux
    shaded = (ref > 1) & (ref < 0.995 * free)
    assert shaded.sum() >= 8
    runs = [model.direct_illuminance_detailed(pts, nrm, post, np.random.default_rng(100 + s), shadow_rays=256)
            for s in range(12)]
    new = np.array([r.E_lux for r in runs])[:, shaded] / ref[shaded] - 1
    se = np.array([r.stderr_lux for r in runs])[:, shaded] / ref[shaded]
    old = np.array([model.direct_illuminance_detailed(pts, nrm, post, np.random.default_rng(100 + s), shadow_rays=256,
                                                      adaptive=False).E_lux for s in range(12)])[:, shaded] / ref[shaded] - 1
    rms_new, rms_old = np.sqrt((new ** 2).mean(0)), np.sqrt((old ** 2).mean(0))
    print(f"tube: {shaded.sum()} shaded receivers; new rms max {rms_new.max():.2%} mean {rms_new.mean():.2%}; "
          f"old rms max {rms_old.max():.2%} mean {rms_old.mean():.2%}; "
          f"corners alone would say +{(free[shaded] / ref[shaded] - 1).max():.1%}")
    tol = 4 * np.sqrt(new.var(0) / 12 + (ref_se[shaded] / ref[shaded]) ** 2)
    assert np.all(np.abs(new.mean(0)) <= tol), (np.abs(new.mean(0)) / tol).max()
    assert rms_new.max() <= rms_old.max() and rms_new.mean() <= rms_old.mean()
    ratio = np.sqrt((se ** 2).mean()) / np.sqrt((new ** 2).mean())
    assert 0.5 <= ratio <= 2.0, ratio


@pytest.mark.parametrize("preset, tol", [("standard", 0.0025), ("high", 0.001)])
def test_presets_resolve_the_cie171_5_7_penumbra(preset, tol):
    """The issue's acceptance for CIE 171 5.7 (the direct light behind the obstruction): every
    receiver within 0.25 % at ``standard`` and 0.1 % at ``high`` with the preset's own sensor
    shadow rays (3 seeds, both obstructions; measured over 8 seeds: worst 0.09 % at 2048 rays,
    0.03 % at 4096; at the former 256 rays 1.2 %)."""
    from luxsim.quality import PRESETS
    rays = PRESETS[preset].sensor_shadow_rays
    model = luminaire_model(wall_emitter())
    worst = 0.0
    for box in (FULL_WIDTH, TWO_METRES):
        caster = obstruction(box)
        pts, nrm = receivers()
        ref, _ = np.array([reference_lux(x, n, box) for x, n in zip(pts, nrm)]).T
        rel, _ = _errors(model, pts, nrm, caster, ref, rays, 3)
        worst = max(worst, float(np.abs(rel[:, ref > 0]).max()))
    print(f"{preset}: {rays} sensor shadow rays, worst |error| {worst:.3%}")
    assert worst <= tol


def test_test_ray_strata_fit_each_piece_whatever_the_mix_of_shapes():
    """The test rays' jittered strata (``_Refiner._strata``): pieces of different aspects in one
    call get grids shaped like each of them (m_u x m_v about the aspect).  Every point lies in
    the unit square, and point k lies in stratum k of its piece's grid (row-major): a square
    4 x 4, a piece 16x longer along e1 16 x 1, one 16x longer along e2 1 x 16."""
    from luxsim.luminaires.area import _Refiner
    refiner = _Refiner.__new__(_Refiner)  # only the piece shape is read
    refiner.S = 4
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    corners = np.stack([sq, sq * [4, 0.25, 1], sq * [0.25, 4, 1], sq])
    T = 16
    u = refiner._strata({"corners": corners}, T, np.random.default_rng(0))
    assert u.shape == (4, T, 2) and (u >= 0).all() and (u < 1).all()
    for piece, (mu, mv) in enumerate([(4, 4), (16, 1), (1, 16), (4, 4)]):
        cell = np.floor(u[piece, :, 0] * mu) * mv + np.floor(u[piece, :, 1] * mv)
        assert (cell.astype(int) == np.arange(mu * mv)).all(), piece  # point k in stratum k, row-major
