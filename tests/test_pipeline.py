"""End-to-end solves against closed forms: furnace, flux conservation in a closed room, frames."""

import math

import numpy as np
import pytest

import luxsim
from luxsim.scene import Luminaire
from scenes import box_surfaces, grid, point_source, rect_emitter, scene


def _furnace_scene(rho, size=(2.0, 3.0, 2.5), M=100.0):
    room = box_surfaces(size)
    corners = room.corners()
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum()
    lum = Luminaire("/Walls", "mesh", M * area, triangles_m=corners)
    rng = np.random.default_rng(5)
    pts = rng.uniform(0.3, 1.7, (12, 3)) * np.array(size) / 2
    nrm = rng.normal(size=(12, 3))
    return scene(room, [lum], [grid(pts, nrm)], rho=rho, closed=True), M


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9, 0.99, 0.999])
def test_white_furnace_radiosity_is_E_over_one_minus_rho(rho):
    """Closed box, every wall emitting M = 100 lm/m^2, reflectance rho: every patch's total
    exitance and every sensor's illuminance equal M / (1 - rho) (exact) within 0.1 % (Krylov)."""
    sc, M = _furnace_scene(rho)
    res = luxsim.solve(sc, quality="draft", seed=1, solver="krylov", tolerance=1e-9)
    exact = M / (1 - rho)
    B = res.internals["radiosity_lm_m2"].sum(axis=1) + M  # reflected + emitted
    err_patch = np.abs(B / exact - 1).max()
    E = res.grids[0].illuminance_lux
    err_sensor = np.abs(E / exact - 1).max()
    print(f"furnace rho={rho}: max patch error {err_patch:.2e}, max sensor error {err_sensor:.2e}")
    assert err_patch < 0.001
    assert err_sensor < 0.001


@pytest.mark.parametrize("rho", [0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95])
def test_closed_room_average_indirect_matches_flux_balance(rho):
    """CIE 171:2006 5.8: 4 m cube, isotropic 10 000 lm source at the centre, uniform rho:
    area-averaged indirect illuminance = rho Phi / (S_T (1 - rho)) (exact, flux conservation)."""
    room = box_surfaces((4.0, 4.0, 4.0))
    phi = 10000.0
    sc = scene(room, [point_source((2.0, 2.0, 2.0), phi)], [grid([[2, 2, 0.01]], [[0, 0, 1]])], rho=rho, closed=True)
    res = luxsim.solve(sc, quality="draft", seed=2)
    inc = res.internals["irradiance_lux"].sum(axis=1)
    direct = res.internals["direct_lux"].sum(axis=1)
    A = res.internals["patches"].areas_m2
    avg_ind = float(np.sum(A * (inc - direct)) / A.sum())
    exact = rho * phi / (96.0 * (1 - rho))
    print(f"rho={rho}: average indirect {avg_ind:.4f} lx vs exact {exact:.4f} lx ({avg_ind / exact - 1:+.2e})")
    assert avg_ind == pytest.approx(exact, rel=0.005)


def test_stage_without_luminaires_is_zero_lux_with_warning():
    """A USD stage with a room and a sensor but no light: 0 lx, and the reader says why."""
    from usdtools import box_room, new_stage, sensors
    stage = new_stage()
    box_room(stage, "/World/Room", (3, 3, 3))
    sensors(stage, "/World/Grid", [(1.5, 1.5, 1.0)])
    res = luxsim.solve(stage, quality="draft")
    assert res.grids[0].illuminance_lux.tolist() == [0.0]
    assert any("no luminaires" in w for w in res.warnings), res.warnings


def test_default_workplane_grid_en12464():
    """No grid in the scene: a work plane 0.75 m up, 0.5 m in, spacing <= 0.2 * 5^log10(d)."""
    sc = scene(box_surfaces((6.0, 4.0, 2.8)), [rect_emitter((3, 2, 2.79), (0.6, 0.6), flux_lm=3000)])
    res = luxsim.solve(sc, quality="draft")
    g = res.grids[0]
    assert g.path == "/luxsim/Workplane" and g.generated
    assert np.allclose(g.points_m[:, 2], 0.75)
    p = 0.2 * 5 ** math.log10(5.0)
    xs, ys = np.unique(g.points_m[:, 0]), np.unique(g.points_m[:, 1])
    assert xs.min() == pytest.approx(0.5 + (5.0 / len(xs)) / 2) and np.diff(xs).max() <= p + 1e-9
    assert np.diff(ys).max() <= p + 1e-9
    assert any("no calculation grid" in w for w in res.warnings)


def test_same_seed_same_numbers():
    sc = scene(box_surfaces((3, 3, 3)), [rect_emitter((1.5, 1.5, 2.99), (0.5, 0.5))], [grid([[1, 1, 0.8]], [[0, 0, 1]])])
    a = luxsim.solve(sc, quality="draft", seed=7).grids[0].illuminance_lux
    b = luxsim.solve(sc, quality="draft", seed=7).grids[0].illuminance_lux
    assert a.tolist() == b.tolist()


def test_prepared_scene_reuses_geometry_and_is_linear_in_flux():
    """evaluate() on a PreparedScene reproduces solve(), and scales exactly linearly with flux
    (1e-3 .. 1e7 lm) — the radiosity system is linear, geometry is shared."""
    from luxsim.pipeline import prepare
    room = box_surfaces((4.0, 3.0, 2.8))
    sc = scene(room, [rect_emitter((2, 1.5, 2.79), (0.6, 0.6), flux_lm=1.0)],
               [grid([[1, 1, 0.75], [3, 2, 0.75]], [[0, 0, 1]] * 2)], rho=0.6)
    prep = prepare(sc, quality="draft", seed=9)
    ref = luxsim.solve(sc, quality="draft", seed=9).grids[0].illuminance_lux
    assert np.allclose(prep.evaluate().illuminance_lux, ref, rtol=1e-12)
    base = prep.evaluate(tol=1e-12).illuminance_lux
    for phi in (1e-3, 1.0, 1e3, 1e7):
        E = prep.evaluate(flux_scale=[phi], tol=1e-12).illuminance_lux
        assert np.allclose(E / phi, base, rtol=1e-9), phi
