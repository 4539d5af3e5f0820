"""Light culling: many luminaires at a stated relative error bound (luxsim.transport.light_culling).

Closed forms: an isotropic point source gives E = (Phi / 4 pi) cos / d^2 exactly; a Lambertian
rectangle parallel to a horizontal receiver gives, below a corner of an a x b rectangle at height
h, E = M / (2 pi) [X / sqrt(1 + X^2) atan(Y / sqrt(1 + X^2)) + Y / sqrt(1 + Y^2) atan(X / sqrt(1 + Y^2))]
with X = a / h, Y = b / h, M = Phi / A (the corner formula; any point by superposition of four
signed corner rectangles) -- independent of luxsim's contour integral.
"""

from pathlib import Path

import numpy as np
import pytest

from luxsim.luminaires import PhotometricModel, luminaire_model
from luxsim.photometry import read_photometry
from luxsim.raycast import RayCaster
from luxsim.transport import light_culling
from luxsim.transport.direct import direct_illuminance
from scenes import box_surfaces, disk_emitter, grid, point_source, rect_emitter, scene
from test_photometric_light import luminaire_for, rotation

PHOT = Path(__file__).resolve().parents[1] / "luxsim" / "examples" / "photometry"


def _points_floor(rng, n=600, size=(300.0, 3.0)):
    pts = np.column_stack([rng.uniform(0, size[0], n), rng.uniform(0, size[1], n), rng.uniform(0.0, 1.0, n)])
    nrm = rng.normal(size=(n, 3)) * [0.4, 0.4, 1.0] + [0, 0, 1.0]  # mostly up, some tilted
    return pts, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def _point_row(rng, nx=200):
    """A 300 m row of point sources of random flux (along a row the share of light from beyond
    R falls as (h / R)^2, so culling has something to skip)."""
    return [point_source((1.5 * i + 0.5, 1.5, 3.0), float(rng.uniform(500, 5000)), path=f"/P{i}") for i in range(nx)]


def _closed_form_points(pts, nrm, lums):
    E = np.zeros((len(pts), len(lums)))
    for j, l in enumerate(lums):  # 200 sources
        v = l.position_m - pts
        d2 = np.einsum("ij,ij->i", v, v)
        cos = np.maximum(np.einsum("ij,ij->i", v, nrm), 0.0) / np.sqrt(d2)
        E[:, j] = l.flux_lm / (4 * np.pi) * cos / d2
    return E


def _corner(a, b, h):
    """Fraction M -> E below the corner of an a x b rectangle at height h (signed a, b)."""
    X, Y = np.abs(a) / h, np.abs(b) / h
    sx, sy = np.sqrt(1 + X * X), np.sqrt(1 + Y * Y)
    f = (X / sx * np.arctan(Y / sx) + Y / sy * np.arctan(X / sy)) / (2 * np.pi)
    return np.sign(a) * np.sign(b) * f


def _closed_form_rects(pts, centres, size, flux):
    """Horizontal receivers (normal +z) below downward rectangles parallel to them, lx (P, J)."""
    w, l = size
    M = flux / (w * l)
    E = np.zeros((len(pts), len(centres)))
    for j, c in enumerate(centres):  # a row of panels
        h = c[2] - pts[:, 2]
        x0, x1 = c[0] - w / 2 - pts[:, 0], c[0] + w / 2 - pts[:, 0]
        y0, y1 = c[1] - l / 2 - pts[:, 1], c[1] + l / 2 - pts[:, 1]
        E[:, j] = M * (_corner(x1, y1, h) - _corner(x0, y1, h) - _corner(x1, y0, h) + _corner(x0, y0, h))
    return E


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_culled_point_sources_within_stated_bound_of_closed_form(tol):
    rng = np.random.default_rng(4)
    lums = _point_row(rng)
    pts, nrm = _points_floor(rng)
    exact = _closed_form_points(pts, nrm, lums)
    full = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0))
    np.testing.assert_allclose(full, exact, rtol=1e-12, atol=1e-15)
    E, rep = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=tol, return_culling=True)
    Es, S = E.sum(axis=1), rep.skipped_bound_lux.sum(axis=1)
    missing = exact.sum(axis=1) - Es
    print(f"\ntol {tol:g}: {rep.luminaires_per_receiver:.1f} of {len(lums)} luminaires per receiver, "
          f"second pass {rep.receivers_second_pass}, worst missing / E {np.max(missing / np.maximum(Es, 1e-300)):.2e}, "
          f"worst stated bound / E {rep.achieved_relative:.2e}")
    kept = rep.skipped_bound_lux == 0
    np.testing.assert_allclose(E[kept], exact[kept], rtol=1e-12, atol=1e-15)  # kept pairs unchanged
    assert np.all(exact[~kept] <= rep.skipped_bound_lux[~kept] * (1 + 1e-12))  # each skipped pair bounded
    assert np.all(missing >= -1e-9 * Es)                                      # culling only removes light
    assert np.all(missing <= S * (1 + 1e-9) + 1e-12 * Es)                     # within the reported bound
    assert np.all(S <= tol * Es * (1 + 1e-9))                                 # the stated relative bound
    assert rep.luminaires_per_receiver < 0.5 * len(lums)                      # and it does skip most pairs


def test_row_of_rect_panels_over_a_plane_closed_form():
    """40 identical 0.6 m panels (3600 lm) in a row at 2.8 m over a 60 m x 3 m floor: the
    unculled value is the corner-formula closed form; culled + its bound contains it at every
    receiver, and the bound is <= light_cull x E everywhere."""
    rng = np.random.default_rng(11)
    centres = [(1.5 * k + 0.75, 1.5, 2.8) for k in range(40)]
    lums = [rect_emitter(c, (0.6, 0.6), flux_lm=3600.0, path=f"/R{k}") for k, c in enumerate(centres)]
    pts = np.column_stack([rng.uniform(0, 60, 800), rng.uniform(0, 3, 800), rng.uniform(0, 0.85, 800)])
    nrm = np.tile([0.0, 0.0, 1.0], (800, 1))
    exact = _closed_form_rects(pts, centres, (0.6, 0.6), 3600.0).sum(axis=1)
    full = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0)).sum(axis=1)
    np.testing.assert_allclose(full, exact, rtol=1e-9)
    tol = 2e-3
    E, rep = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=tol, return_culling=True)
    E, S = E.sum(axis=1), rep.skipped_bound_lux.sum(axis=1)
    print(f"\n{rep.luminaires_per_receiver:.1f} of {len(lums)} panels per receiver; missing / E max "
          f"{np.max((exact - E) / E):.2e}, bound / E max {np.max(S / E):.2e}")
    assert np.all(E <= exact * (1 + 1e-9)) and np.all(E + S >= exact * (1 - 1e-9))
    assert np.all(S <= tol * E * (1 + 1e-9))
    assert rep.luminaires_per_receiver < 0.6 * len(lums)


def test_a_broken_bound_is_caught(monkeypatch):
    """Mutation: an influence bound that decays too fast with distance (x exp(-d / 3 m)) lets
    culling skip light beyond the stated bound, and the closed-form check sees it.  (A bound too
    small by a constant factor is not enough: pass 1 compares bounds with bounds.)"""
    rng = np.random.default_rng(4)
    lums = _point_row(rng)
    pts, nrm = _points_floor(rng)
    exact = _closed_form_points(pts, nrm, lums).sum(axis=1)
    good = light_culling.InfluenceBounds._bounds_from  # (d^2, n . v, h) -> bound, behind bounds() and the estimates
    monkeypatch.setattr(light_culling.InfluenceBounds, "_bounds_from",
                        lambda self, d2, vn, h: good(self, d2, vn, h) * np.exp(-np.sqrt(d2) / 3.0))
    E = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=1e-3).sum(axis=1)
    lit = exact > 0
    assert np.max((exact - E)[lit] / exact[lit]) > 1e-3


def test_influence_bound_exceeds_exact_area_point_and_photometric_values():
    """The bound is >= the exact unoccluded value for every pair: rectangles (both orientations),
    a disk, a two-sided rectangle, a point and photometric webs with their opening (near field
    integrated to 1e-4), near and far, any receiver normal."""
    rng = np.random.default_rng(7)
    lums = [rect_emitter((2.0, 2.0, 2.8), (0.6, 1.2), flux_lm=3600.0),
            rect_emitter((5.0, 1.0, 0.3), (2.0, 2.0), normal_down=False, flux_lm=8000.0, path="/Up"),
            disk_emitter((1.0, 4.0, 2.5), 0.4, 2000.0),
            point_source((3.0, 3.0, 1.0), 1000.0)]
    two = rect_emitter((4.0, 4.0, 1.5), (1.0, 0.5), flux_lm=1000.0, path="/Two")
    two.two_sided = True
    lums.append(two)
    for k, name in enumerate(("batwing_linear.ies", "wallwasher_asymmetric.ies")):
        lums.append(luminaire_for(read_photometry(PHOT / name), np.array([2.0 + k, 3.0, 2.6]), rotation(k + 1)))
    models = [luminaire_model(l) for l in lums]
    assert [isinstance(m, PhotometricModel) for m in models] == [False] * 5 + [True] * 2
    ib = light_culling.influence_bounds(models)
    assert ib.planar.tolist()[:5] == [True, True, True, False, True]
    pts = rng.uniform([-1, -1, -0.5], [7, 7, 3.2], size=(3000, 3))
    nrm = rng.normal(size=(3000, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    b = ib.bounds(pts, nrm)
    for j, m in enumerate(models):
        kw = {"tolerance": 1e-4} if isinstance(m, PhotometricModel) else {}
        res = m.direct_illuminance_detailed(pts, nrm, None, rng, shadow_rays=0, shadow_samples=1,
                                            near_field_sides=64, **kw)
        E = res.E_lux  # photometric: within 1e-4 of the integral over the opening
        assert np.all(b[:, j] >= E * (1 - 1e-9) - 1e-12), (lums[j].path, np.min(b[:, j] - E))
        outside = np.linalg.norm(pts - ib.centre_m[j], axis=1) > ib.radius_m[j]
        assert np.all(np.isfinite(b[outside, j]))  # inf only inside the bounding sphere (never culled)
    far = (np.linalg.norm(pts - lums[0].position_m, axis=1) > 3.0)  # not vacuous: within a few x far away
    E0 = models[0].direct_illuminance(pts, nrm, None, rng, shadow_rays=0, shadow_samples=1, near_field_sides=2)[0]
    lit = far & (E0 > 0)
    assert np.median(b[lit, 0] / E0[lit]) < 3.0


def test_zero_tolerance_is_the_unculled_evaluation_bit_for_bit():
    """light_cull = 0 runs the per-luminaire loop: with occluders and sampled penumbrae, every
    returned array equals the models' own evaluation, called in order with the same stream."""
    rng = np.random.default_rng(3)
    lums = [rect_emitter((1.0 + k, 1.0, 2.5), (0.5, 0.5), flux_lm=1000.0 + 100 * k, path=f"/L{k}") for k in range(4)]
    lums.append(point_source((2.0, 2.5, 2.0), 800.0))
    box = np.array([[[1.2, 0.4, 1.0], [2.6, 0.4, 1.0], [2.6, 1.6, 1.0]], [[1.2, 0.4, 1.0], [2.6, 1.6, 1.0], [1.2, 1.6, 1.0]]])
    caster = RayCaster(box[:, ::-1])  # a shelf facing down: shadows and penumbrae on the floor
    pts = np.column_stack([rng.uniform(0, 5, 300), rng.uniform(0, 3, 300), np.zeros(300)])
    nrm = np.tile([0.0, 0.0, 1.0], (300, 1))
    got = direct_illuminance(pts, nrm, lums, caster, np.random.default_rng(9), 3, 4, return_near_field=True,
                             return_stderr=True, return_exact=True, return_bound=True, light_cull=0.0,
                             return_culling=True)
    r2 = np.random.default_rng(9)
    ref = [luminaire_model(l).direct_illuminance_detailed(pts, nrm, caster, r2, shadow_rays=9, shadow_samples=4,
                                                          near_field_sides=6) for l in lums]
    assert got[-1] is None
    assert not got[3].all()  # some penumbra was sampled: the stream matters
    for k, field in enumerate(("E_lux", "near_field", "stderr_lux", "exact")):
        assert np.array_equal(got[k], np.stack([getattr(r, field) for r in ref], axis=1)), field
    assert np.array_equal(got[4], np.stack([r.absolute_bound() for r in ref], axis=1))


def test_solve_reports_culling_bound_in_ci95_and_it_covers_the_difference(monkeypatch):
    """A 40 m x 4 m corridor with 20 panels, no occluders (the panels' direct light is exact):
    culled and unculled sensor illuminance differ by at most ci95_culling_lux (direct part at the
    sensor + the patches' bounds through the inter-reflection), patch E0 by at most light_cull,
    and light_cull = 0 never enters the culling code."""
    import luxsim

    lums = [rect_emitter((2.0 * k + 1.0, 2.0, 2.79), (0.6, 0.6), flux_lm=3600.0, path=f"/L{k}") for k in range(20)]
    xs = np.linspace(0.5, 39.5, 40)
    sc = scene(box_surfaces((40.0, 4.0, 2.8)), lums, [grid([[x, 2.0, 0.75] for x in xs], [[0, 0, 1]] * 40)])
    kw = dict(quality="draft", seed=2, mesh_error=False, patch_edge_m=1.0, tolerance=1e-10,
              light_roulette=0.0)  # the bound alone (the roulette: tests/test_light_budgets.py)
    cut = luxsim.solve(sc, light_cull=1e-2, **kw)

    def boom(*a, **k):
        raise AssertionError("culling code entered at light_cull = 0")

    monkeypatch.setattr("luxsim.transport.direct.culled_direct", boom)
    full = luxsim.solve(sc, light_cull=0.0, **kw)
    c = cut.patches["light_culling"]
    assert full.patches["light_culling"] is None
    assert c["luminaires_per_patch"] < 0.6 * len(lums) and c["patches"]["achieved_relative"] <= 1e-2
    g_full, g_cut = full.grids[0], cut.grids[0]
    assert not np.any(g_full.extra["ci95_culling_lux"])
    d = g_full.illuminance_lux - g_cut.illuminance_lux
    d_dir = g_full.direct_lux - g_cut.direct_lux
    bound = g_cut.extra["ci95_culling_lux"]
    print(f"\n{c['luminaires_per_patch']:.1f} luminaires per patch, {c['luminaires_per_sensor']:.1f} per sensor; "
          f"difference / E max {np.max(d / g_cut.illuminance_lux):.2e} (direct {np.max(d_dir / g_cut.direct_lux):.2e}), "
          f"culling part of ci95 / E max {np.max(bound / g_cut.illuminance_lux):.2e}")
    assert np.all(d_dir >= -1e-9 * g_full.direct_lux)
    assert np.all(d >= -1e-7 * g_full.illuminance_lux) and np.all(d <= bound * (1 + 1e-6) + 1e-9)
    assert np.all(d_dir <= 1e-2 * g_cut.direct_lux * (1 + 1e-9))
    assert np.all(bound <= g_cut.ci95_lux) and np.all(bound > 0)
    culled = np.asarray(g_cut.extra["direct_culled_luminaires"])
    assert np.all(culled > 0) and not np.any(g_cut.extra["direct_exact"])  # culled with a bound: not exact
    assert np.all(g_full.extra["direct_exact"]) and not np.any(g_full.extra["direct_culled_luminaires"])
    E0f, E0c = full.internals["direct_lux"].sum(axis=1), cut.internals["direct_lux"].sum(axis=1)
    assert np.all(E0f - E0c <= 1e-2 * E0c * (1 + 1e-9) + 1e-9)


def test_clusters_are_culled_within_the_bound():
    """A 40 m x 4 m floor of 5 120 triangles (0.25 m quads, clustered into patches of the 1 m
    patch edge, docs/clustering.md) under 20 point sources 2.5 m up (no occluders: their direct
    light is exact and uses no random numbers, so both runs see the same points): every patch's
    culled direct light is low by at least 0 and at most light_cull of itself."""
    import luxsim
    from scenes import clustered_floor_under_points

    # sensors facing down see only the floor: their light is the patches' reflected direct light, so
    # the culling part of their ci95 is the clusters' skipped bounds through the gather
    sc = clustered_floor_under_points()
    lums = sc.luminaires
    kw = dict(quality="draft", seed=2, mesh_error=False, patch_edge_m=1.0, light_roulette=0.0)
    cut = luxsim.solve(sc, light_cull=1e-2, **kw)
    full = luxsim.solve(sc, light_cull=0.0, **kw)
    p = cut.internals["patches"]
    assert p.is_cluster.sum() > 100 and cut.patches["light_culling"]["luminaires_per_patch"] < 0.8 * len(lums)
    E0f, E0c = full.internals["direct_lux"].sum(axis=1), cut.internals["direct_lux"].sum(axis=1)
    cl = p.is_cluster
    assert np.all(E0f[cl] - E0c[cl] >= -1e-9 * E0f[cl])
    assert np.all(E0f - E0c <= 1e-2 * E0c * (1 + 1e-9) + 1e-9)
    assert np.max((E0f[cl] - E0c[cl]) / E0c[cl]) > 1e-4  # something was culled at the clusters
    d = full.grids[0].illuminance_lux - cut.grids[0].illuminance_lux
    bound = cut.grids[0].extra["ci95_culling_lux"]
    assert np.all(bound > 0) and np.all(d <= bound * (1 + 1e-6) + 1e-9) and np.all(d >= -1e-7 * full.grids[0].illuminance_lux)


def _full_sort_keep(b: np.ndarray, est: np.ndarray, share: float) -> np.ndarray:
    """Pass 1's rule written out with one full sort per row (the definition)."""
    kept = np.zeros(b.shape, dtype=bool)
    for r in range(len(b)):  # a reference, row by row
        order = np.argsort(b[r], kind="stable")
        cs = np.cumsum(b[r][order])
        ce = np.cumsum(est[r][order])
        with np.errstate(invalid="ignore"):
            skip = ((cs <= share * (ce[-1] - ce)) & np.isfinite(cs)) | (b[r][order] <= 0)
        kept[r, order[~skip]] = True
    return kept


def test_first_pass_sorting_only_the_largest_candidates_selects_what_a_full_sort_does():
    """Rows of 300 luminaires with bounds falling off as 1/d^4 (most of them skipped), some rows
    with an infinite bound (never culled), some with zeros (dark pairs), some where the 32
    candidates are too few (many comparable luminaires): the split selection equals the
    row-by-row full sort, and the fast path is taken by most rows."""
    rng = np.random.default_rng(7)
    P, J = 400, 300
    d = rng.uniform(1.0, 60.0, (P, J))
    b = 1e4 / d ** 4
    est = b * rng.uniform(0.3, 1.0, (P, J))
    b[:20] = rng.uniform(1.0, 2.0, (20, J))  # flat rows: the candidates are not enough
    est[:20] = b[:20] * 0.9
    b[20:30, 5] = np.inf
    est[20:30, 5] = np.inf
    b[30:60, :100] = 0.0
    est[30:60, :100] = 0.0
    share = 0.02 / light_culling.PASS1_SAFETY
    ref = _full_sort_keep(b, est, share)
    got = light_culling.first_pass_keep(b, est, share, candidates=32)
    assert np.array_equal(got, ref)
    kept = ref.sum(axis=1)[60:]
    assert np.median(kept) < 32 < kept.max()  # most rows fit in the candidates, some do not
    assert ref[:20].sum(axis=1).min() > 32  # the flat rows need the full sort
    # every row keeps the rule: the skipped bounds sum to <= share x the kept estimates
    fin = np.isfinite(b).all(axis=1)
    assert (np.where(ref, 0, b).sum(axis=1)[fin] <= share * np.where(ref, est, 0).sum(axis=1)[fin] * (1 + 1e-12)).all()


@pytest.mark.parametrize("tol", [2e-2, 5e-3])
def test_sampled_kept_share_bounds_the_pairs_evaluated(tol):
    """The memory guard's sampled share of evaluated pairs (:func:`kept_pair_share`, 512 of 6 000
    receivers) is at least the share the culled evaluation of all receivers evaluates (passes 1
    and 2), and not the trivial bound 1: at most 2x it plus its sampling margin."""
    rng = np.random.default_rng(5)
    centres = [(1.5 * k + 0.75, 1.5, 2.8) for k in range(60)]
    lums = [rect_emitter(c, (0.6, 0.6), flux_lm=3600.0, path=f"/R{k}") for k, c in enumerate(centres)]
    n = 6000
    pts = np.column_stack([rng.uniform(0, 90, n), rng.uniform(0, 3, n), rng.uniform(0, 0.85, n)])
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    _, rep = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=tol, return_culling=True)
    evaluated = rep.pairs_evaluated / rep.pairs_total
    models = [luminaire_model(l) for l in lums]
    share = light_culling.kept_pair_share(pts, nrm, models, tol, np.random.default_rng(1), n_sample=512)
    print(f"\ntol {tol}: evaluated {evaluated:.3f} of the pairs, sampled upper share {share:.3f}")
    assert evaluated <= share <= 2.0 * evaluated + 0.05
    assert share < 0.5  # 60 panels in a row: a receiver needs a handful
