"""The patch-size part of ci95 from two meshes (h, 2h), checked by a third (4h).

Order-1 Richardson says E(h) - E(0) = E(h) - E(2h) when the error shrinks monotonically.  Where
the two steps d1 = E(h) - E(2h) and d2 = E(2h) - E(4h) disagree in sign the error is not yet
converging and the larger step is taken (luxsim.error_budget.mesh_error_bound).  Checked on
numbers, and against the independent Cornell-box reference at the one point where the two-mesh
estimate fell short (floor_centre at high: measured d1 = -0.25 %, d2 = +0.66 % of E, actual error
-0.54 %, two-mesh interval 0.32 %).
"""

from __future__ import annotations

import numpy as np

from luxsim.error_budget import mesh_error_bound


def test_monotone_steps_keep_the_two_mesh_estimate():
    Eh, E2h, E4h = np.array([100.0, 50.0]), np.array([98.0, 51.0]), np.array([94.0, 53.0])
    assert np.allclose(mesh_error_bound(Eh, E2h, E_coarser_lux=E4h), [2.0, 1.0])
    assert np.allclose(mesh_error_bound(Eh, E2h), [2.0, 1.0])


def test_steps_of_opposite_sign_take_the_larger():
    # the Cornell floor_centre pattern (percent of E): d1 = -0.25, d2 = +0.66
    Eh, E2h = np.array([99.46]), np.array([99.71])
    E4h = E2h - 0.66
    got = mesh_error_bound(Eh, E2h, E_coarser_lux=E4h)
    assert np.allclose(got, [0.66]) and got[0] >= 0.54  # covers the measured -0.54 %
    assert np.allclose(mesh_error_bound(Eh, E2h), [0.25])  # the two-mesh estimate alone did not
    # a first step of 0 (no sign) keeps the two-mesh value 0
    assert mesh_error_bound(np.array([1.0]), np.array([1.0]), E_coarser_lux=np.array([3.0]))[0] == 0.0


def test_a_solve_states_the_three_meshes():
    """results.json names both coarse meshes, and a sensor's mesh part is at least the two-mesh one."""
    import luxsim
    from luxsim.examples import example_path
    r = luxsim.solve(example_path("office"), quality="draft", seed=2)
    me = r.error["mesh_error"]
    assert me["coarser_patch_edge_m"] == 2 * me["coarse_patch_edge_m"] and "disagree in sign" in me["method"]
    assert "four times the edge" in r.error["ci95_note"]



def test_companions_without_sensor_direct_light_give_the_same_results(monkeypatch):
    """The 2h and 4h companions skip their sensors' direct light (never read: the patch-size part
    compares the inter-reflected light along the companions' gather rays).  Every stage draws
    from its own stream, so the whole result -- each sensor's value, its mesh part, the
    maintained values, the room surfaces from the 2h mesh -- must equal, bit for bit, a solve
    whose companions do compute it."""
    import luxsim
    import luxsim.pipeline as pipeline
    from luxsim.examples import example_path

    path = example_path("office_en12464")  # maintenance factor, observers, cylindrical grid
    fast = luxsim.solve(path, quality="draft", seed=3)
    calls = []
    prepare = pipeline.prepare

    def full_companions(*args, sensor_direct=True, **kw):
        calls.append(sensor_direct)
        return prepare(*args, **kw)  # every prepare computes the sensors' direct light

    monkeypatch.setattr(pipeline, "prepare", full_companions)
    full = luxsim.solve(path, quality="draft", seed=3)
    assert calls == [True, False, False]  # the fine mesh, then its two companions
    for a, b in zip(fast.grids, full.grids):
        assert np.array_equal(a.illuminance_lux, b.illuminance_lux)
        assert np.array_equal(a.ci95_lux, b.ci95_lux)
        assert np.array_equal(a.extra["ci95_mesh_lux"], b.extra["ci95_mesh_lux"])
        assert np.array_equal(a.extra["illuminance_maintained_lux"], b.extra["illuminance_maintained_lux"])
        assert np.array_equal(a.extra["ci95_maintained_lux"], b.extra["ci95_maintained_lux"])
    assert fast.engineering["room_surfaces"] == full.engineering["room_surfaces"]
    assert max(a.extra["ci95_mesh_lux"].max() for a in fast.grids) > 0  # the part is there to compare
