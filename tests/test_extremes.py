"""Numerical stability at the extremes users push luxsim to."""

import numpy as np
import pytest

import luxsim
from luxsim.energy import ENERGY_TOLERANCE
from luxsim.scene import Surfaces
from scenes import box_surfaces, grid, point_source, rect_emitter, scene

SENSORS = [[1.0, 1.0, 0.75], [3.0, 2.0, 0.75], [2.0, 1.5, 2.0], [0.2, 0.2, 0.1]]


def _room(offset=(0.0, 0.0, 0.0), flux=3000.0, rho=0.6, walls=None):
    o = np.asarray(offset, float)
    room = box_surfaces((4.0, 3.0, 2.8), origin=o) if walls is None else walls
    lum = rect_emitter(tuple(np.array([2.0, 1.5, 2.79]) + o), (0.6, 0.6), flux_lm=flux)
    return scene(room, [lum], [grid(np.array(SENSORS) + o, [[0, 0, 1]] * len(SENSORS))], rho=rho)


def test_flux_from_1e_minus3_to_1e7_lm_scales_lux_linearly():
    base = luxsim.solve(_room(flux=1.0), quality="draft", seed=1, tolerance=1e-12).grids[0].illuminance_lux
    for phi in (1e-3, 1e2, 1e5, 1e7):
        E = luxsim.solve(_room(flux=phi), quality="draft", seed=1, tolerance=1e-12).grids[0].illuminance_lux
        rel = np.abs(E / (phi * base) - 1).max()
        print(f"Phi = {phi:g} lm: max deviation from linearity {rel:.1e}")
        assert rel < 1e-9


def test_room_10_km_from_the_origin_gives_the_same_lux():
    near = luxsim.solve(_room(), quality="draft", seed=2)
    far = luxsim.solve(_room(offset=(1e4, -1e4, 1e4)), quality="draft", seed=2)
    a, b = near.grids[0].illuminance_lux, far.grids[0].illuminance_lux
    noise = np.hypot(near.grids[0].ci95_lux, far.grids[0].ci95_lux)
    rel = np.abs(a / b - 1).max()
    print(f"10 km translation: max rel diff {rel:.2e} (95 % noise {np.max(noise / a):.2e})")
    assert np.all(np.abs(a - b) <= noise + 1e-9 * a)
    assert np.array_equal(near.grids[0].direct_lux.round(6), far.grids[0].direct_lux.round(6)) or \
        np.allclose(near.grids[0].direct_lux, far.grids[0].direct_lux, rtol=1e-6)


def test_degenerate_triangles_are_skipped_with_a_count():
    room = box_surfaces((4.0, 3.0, 2.8))
    v = np.vstack([room.vertices_m, [[1, 1, 1], [2, 2, 2], [3, 3, 3]]])  # collinear
    n = len(room.vertices_m)
    tri = np.vstack([room.triangles, [[n, n + 1, n + 2], [0, 0, 1]]])
    bad = Surfaces(v, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Box"])
    a = luxsim.solve(_room(), quality="draft", seed=3)
    b = luxsim.solve(_room(walls=bad), quality="draft", seed=3)
    assert b.patches["degenerate_skipped"] == 2
    assert any("2 degenerate" in w for w in b.warnings)
    assert np.allclose(a.grids[0].illuminance_lux, b.grids[0].illuminance_lux, rtol=1e-12)


@pytest.mark.parametrize("rho", [0.0, 1.0])
def test_reflectance_exactly_0_and_1_in_an_open_scene(rho):
    """An open box (no ceiling) with rho = 0 has no inter-reflection at all; with rho = 1 the
    solve stays finite, converges, and conserves energy (what is not absorbed escapes)."""
    room = box_surfaces((4.0, 3.0, 2.8))
    keep = room.corners()[:, :, 2].min(axis=1) < 2.8 - 1e-9  # drop the ceiling's two triangles
    open_box = Surfaces(room.vertices_m, room.triangles[keep], room.material_index[keep],
                        room.prim_index[keep], room.prim_paths)
    sc = scene(open_box, [point_source((2.0, 1.5, 2.0), 1000.0)], [grid(SENSORS, [[0, 0, 1]] * 4)], rho=rho)
    res = luxsim.solve(sc, quality="draft", seed=4)
    g = res.grids[0]
    assert np.all(np.isfinite(g.illuminance_lux)) and res.solver["converged"]
    if rho == 0.0:
        assert np.all(g.indirect_lux == 0.0)
    else:
        assert np.all(g.indirect_lux > 0)
        # rho = 1: nothing is absorbed, so all 1000 lm escape through the opening; the escape is
        # counted by rays (emission rays, form-factor rays), so the balance closes within its
        # Monte Carlo noise plus the patch-averaging tolerance of E0
        eb = res.error["energy_balance"]
        assert eb["absorbed_lm"] == 0.0
        assert abs(eb["residual"]) <= 4 * eb["sigma"] + ENERGY_TOLERANCE
        assert eb["escaped_direct_lm"] + eb["escaped_reflected_lm"] == pytest.approx(1000.0, rel=0.01)
    print(f"rho={rho}: E = {np.round(g.illuminance_lux, 2)} lx, solver {res.solver['method']} "
          f"{res.solver['iterations']} it, energy balance {res.error['energy_balance_residual']:.1e}")
