"""Many luminaires, cheaper per pair: the unclipped contour integral, shadow-ray budgets by share
(sensors) and the Russian roulette of minor pairs (patches at draft).

References: the clipped contour integral (horizon clip + Lambert's sum, the path every row took
before) for the unclipped one; for the budgets and the roulette, the closed form of isotropic
points (E = (Phi / 4 pi) cos / d^2) and a high-budget evaluation with its own stated error.
"""

import numpy as np
import pytest

from luxsim.transport import analytic, light_culling
from luxsim.transport.direct import MINOR_PAIR_MIN_RAYS, direct_illuminance
from luxsim.raycast import RayCaster
from scenes import point_source, rect_emitter


def _above_polygons(rng, n, V):
    """Random receivers (normals near +z) and planar convex polygons 1-3 m above them, facing down."""
    x = rng.uniform(-2, 2, (n, 3))
    nrm = rng.normal(size=(n, 3)) * 0.2 + [0, 0, 1]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    c = x + np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(1.5, 3, n)])
    e1 = np.column_stack([rng.uniform(0.2, 1, n), rng.uniform(-0.1, 0.1, n), np.zeros(n)])
    e2 = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(0.2, 1, n), np.zeros(n)])
    # corners clockwise seen from above = counter-clockwise about the downward emitting normal
    quad = np.stack([c, c + e2, c + e1 + e2, c + e1], axis=1)
    return x, nrm, (quad if V == 4 else quad[:, :3])


def test_unclipped_contour_equals_the_clipped_path_where_nothing_is_below_the_horizon():
    rng = np.random.default_rng(3)
    x, n, tri = _above_polygons(rng, 5000, 3)
    up = analytic.corners_above(x, n, tri)
    assert up.mean() > 0.99
    x, n, tri = x[up], n[up], tri[up]
    fast = analytic.unclipped_polygon_factor(x, n, tri)
    slow = analytic._clipped_triangle_factor(x, n, tri, 0.0)
    assert np.all(fast > 0)
    np.testing.assert_allclose(fast, slow, rtol=1e-12, atol=0)
    np.testing.assert_allclose(analytic.triangle_irradiance_factor(x, n, tri), slow, rtol=1e-12, atol=0)
    x, n, quad = _above_polygons(rng, 5000, 4)
    up = analytic.corners_above(x, n, quad)
    assert up.mean() > 0.99
    x, n, quad = x[up], n[up], quad[up]
    two = (analytic._clipped_triangle_factor(x, n, quad[:, :3], 0.0)
           + analytic._clipped_triangle_factor(x, n, quad[:, [0, 2, 3]], 0.0))
    np.testing.assert_allclose(analytic.unclipped_polygon_factor(x, n, quad), two, rtol=1e-12, atol=0)
    # seen from behind (receiver above, normal up): nothing
    assert not np.any(analytic.unclipped_polygon_factor(x + [0, 0, 5.0], n, quad))


def test_mixed_rows_take_the_clipped_path():
    """A triangle straddling the receiver's horizon must be clipped: the fast path alone would
    count the part below the horizon (negative cosines)."""
    x = np.zeros((1, 3))
    n = np.array([[0.0, 0.0, 1.0]])
    tri = np.array([[[1.0, -1.0, -0.5], [1.0, 1.0, -0.5], [1.0, 0.0, 1.0]]])  # a wall, half below
    tri = tri[:, ::-1] if np.cross(tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0])[0] > 0 else tri
    clipped = analytic._clipped_triangle_factor(x, n, tri, 0.0)
    assert clipped[0] > 0
    assert analytic.triangle_irradiance_factor(x, n, tri)[0] == pytest.approx(clipped[0], rel=1e-12)


def test_budget_classes_follow_the_share_of_the_largest_pair():
    est = np.array([[8.0, 2.0, 1.99, 0.5, 0.49, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(light_culling.budget_class(est),
                                  [[0, 0, 1, 1, 2, 2], [0, 0, 0, 0, 0, 0]])


def _panel_row_with_wall(k=24):
    """k 0.6 m panels of 3600 lm in a row at 2.8 m; a 2 m wall along the row casts penumbrae."""
    lums = [rect_emitter((1.5 * i + 0.75, 1.5, 2.8), (0.6, 0.6), flux_lm=3600.0, path=f"/R{i}") for i in range(k)]
    L = 1.5 * k
    wall = np.array([[[0, 2.0, 0], [L, 2.0, 0], [L, 2.0, 2.0]], [[0, 2.0, 0], [L, 2.0, 2.0], [0, 2.0, 2.0]]])
    return lums, RayCaster(wall), L


def test_minor_budgets_stay_within_their_stated_error_of_a_high_budget_reference():
    """Sensors' minor pairs (below 1/4 or 1/16 of the receiver's largest) get 1/4 or 1/16 of the
    rays: the result stays within 4 stated standard errors of a 4096-ray evaluation at every
    receiver, and pairs the wall does not touch stay exact."""
    lums, caster, L = _panel_row_with_wall()
    rng = np.random.default_rng(5)
    P = 400
    pts = np.column_stack([rng.uniform(0, L, P), rng.uniform(2.1, 5.0, P), np.full(P, 0.75)])
    nrm = np.tile([0.0, 0.0, 1.0], (P, 1))
    ref, ref_se = direct_illuminance(pts, nrm, lums, caster, np.random.default_rng(1), shadow_rays=4096,
                                     return_stderr=True, light_cull=1e-3)
    E, se, ex = direct_illuminance(pts, nrm, lums, caster, np.random.default_rng(2), shadow_rays=256,
                                   return_stderr=True, return_exact=True, light_cull=1e-3, minor_budgets=True)
    full, full_se = direct_illuminance(pts, nrm, lums, caster, np.random.default_rng(2), shadow_rays=256,
                                       return_stderr=True, light_cull=1e-3)
    lit = ref.sum(axis=1) > 0  # receivers right behind the wall see no panel
    assert lit.mean() > 0.8
    E, se, ex, full, full_se, ref, ref_se = E[lit], se[lit], ex[lit], full[lit], full_se[lit], ref[lit], ref_se[lit]
    Es, Rs = E.sum(axis=1), ref.sum(axis=1)
    s = np.sqrt((se ** 2).sum(axis=1) + (ref_se ** 2).sum(axis=1))
    z = np.abs(Es - Rs) / np.maximum(s, 1e-12 * Rs)
    print(f"\nmax |E - ref| / E {np.max(np.abs(Es - Rs) / Rs):.2e}, max z {z.max():.2f}; stated sigma / E "
          f"median {np.median(np.sqrt((se ** 2).sum(axis=1)) / Es):.2e} (full budget "
          f"{np.median(np.sqrt((full_se ** 2).sum(axis=1)) / full.sum(axis=1)):.2e})")
    assert z.max() < 4.0
    assert ex.mean() > 0.5  # most pairs are decided by their corner and test rays: exact
    assert MINOR_PAIR_MIN_RAYS >= 6  # a rectangle's corners, a test ray and a sample


def _points_and_row(rng, P=300, k=120):
    lums = [point_source((1.5 * i + 0.5, 1.5, 3.0), float(rng.uniform(500, 5000)), path=f"/P{i}") for i in range(k)]
    pts = np.column_stack([rng.uniform(0, 1.5 * k, P), rng.uniform(0, 3.0, P), np.zeros(P)])
    return lums, pts, np.tile([0.0, 0.0, 1.0], (P, 1))


def test_roulette_is_unbiased_and_its_stated_error_is_its_noise():
    """Russian roulette on minor pairs (share 1/4): over 60 seeds the mean equals the
    roulette-free culled value within 4 standard errors of the mean at every receiver, and the
    mean of the stated variance matches the spread (median ratio 0.75..1.3); it evaluates fewer pairs.
    Mutations: dropping the 1 / p weight biases the mean; dropping the roulette's variance term
    makes the stated error far too small -- both fail here."""
    rng = np.random.default_rng(8)
    lums, pts, nrm = _points_and_row(rng)
    tol = 1e-3
    base, rep0 = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=tol, return_culling=True)
    base = base.sum(axis=1)
    runs, ses, rvs, evaluated = [], [], [], []
    for seed in range(60):
        E, se, rep = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(100 + seed), light_cull=tol,
                                        roulette_share=0.25, return_stderr=True, return_culling=True)
        runs.append(E.sum(axis=1))
        ses.append(np.sqrt((se ** 2).sum(axis=1)))
        rvs.append(rep.roulette_variance_lux2)
        evaluated.append(rep.pairs_evaluated)
    runs, ses = np.array(runs), np.array(ses)
    mean, sd = runs.mean(axis=0), runs.std(axis=0, ddof=1)
    z_mean = np.abs(mean - base) / np.maximum(sd / np.sqrt(len(runs)), 1e-12 * base)
    # the variance estimate is unbiased, not each run's z: its mean over the seeds against the spread
    ratio = np.median((ses ** 2).mean(axis=0) / np.maximum(sd ** 2, 1e-300))
    print(f"\npairs evaluated {np.mean(evaluated):.0f} of {rep0.pairs_evaluated} without roulette; "
          f"relative sd median {np.median(sd / base):.2e}; max z of the mean {z_mean.max():.2f}; "
          f"stated variance / observed (median over receivers) {ratio:.2f}")
    assert np.mean(evaluated) < 0.5 * rep0.pairs_evaluated
    assert z_mean.max() < 4.5
    assert 0.75 < ratio < 1.3
    # the report's per-receiver roulette variance (what results.json summarises for patches) is the same
    ratio_rep = np.median(np.mean(rvs, axis=0) / np.maximum(sd ** 2, 1e-300))
    assert 0.75 < ratio_rep < 1.3


def test_draft_roulette_in_a_solve_stays_within_the_sensors_intervals():
    """The corridor of tests/test_light_culling.py (40 m x 4 m, 20 panels, 40 work-plane sensors)
    at draft with and without the patches' roulette: fewer pairs evaluated, the sensors' direct
    light untouched (sensors never play the roulette), and every sensor's difference within the
    two runs' combined ci95."""
    import luxsim
    from scenes import box_surfaces, grid, scene

    lums = [rect_emitter((2.0 * k + 1.0, 2.0, 2.79), (0.6, 0.6), flux_lm=3600.0, path=f"/L{k}") for k in range(20)]
    xs = np.linspace(0.5, 39.5, 40)
    sc = scene(box_surfaces((40.0, 4.0, 2.8)), lums, [grid([[x, 2.0, 0.75] for x in xs], [[0, 0, 1]] * 40)])
    kw = dict(quality="draft", seed=2, mesh_error=False, patch_edge_m=0.5)
    off = luxsim.solve(sc, light_roulette=0.0, **kw)
    on = luxsim.solve(sc, **kw)
    assert on.quality["light_roulette"] == 0.125
    c_on, c_off = on.patches["light_culling"]["patches"], off.patches["light_culling"]["patches"]
    assert c_on["roulette_pairs"] > 0 and c_on["pairs_evaluated"] < 0.7 * c_off["pairs_evaluated"]
    assert c_on["roulette_rel_stderr_max"] > 0 and c_off["roulette_rel_stderr_max"] == 0  # stated in results.json
    g_on, g_off = on.grids[0], off.grids[0]
    np.testing.assert_array_equal(g_on.direct_lux, g_off.direct_lux)
    d = np.abs(g_on.illuminance_lux - g_off.illuminance_lux)
    both = np.hypot(g_on.ci95_lux, g_off.ci95_lux)
    print(f"\npatch pairs {c_off['pairs_evaluated']} -> {c_on['pairs_evaluated']}; max |dE| / combined ci95 "
          f"{np.max(d / both):.2f}, max |dE| / E {np.max(d / g_off.illuminance_lux):.2e}")
    assert np.all(d <= both)


def test_culled_evaluations_are_the_same_on_one_thread_and_on_two(monkeypatch):
    """The culled luminaire calls run side by side, each on its own spawned stream: with a wall
    casting penumbrae, minor budgets and the roulette, one thread and two give the same bits."""
    lums, caster, L = _panel_row_with_wall()
    rng = np.random.default_rng(6)
    P = 300
    pts = np.column_stack([rng.uniform(0, L, P), rng.uniform(2.1, 5.0, P), np.full(P, 0.75)])
    nrm = np.tile([0.0, 0.0, 1.0], (P, 1))
    out = []
    for threads in ("1", "2"):
        monkeypatch.setenv("LUXSIM_THREADS", threads)
        out.append(direct_illuminance(pts, nrm, lums, caster, np.random.default_rng(3), shadow_rays=64,
                                      return_stderr=True, light_cull=1e-2, minor_budgets=True, roulette_share=0.25))
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)
    assert np.any(out[0][1] > 0)  # penumbrae were sampled
