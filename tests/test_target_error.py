"""--target-error: luxsim refines until every sensor's 95 % interval meets the target."""

import numpy as np
import pytest

import luxsim
from luxsim.errors import InputError, MemoryLimitError
from luxsim.quality import PRESETS, refine_quality
from scenes import box_surfaces, grid, rect_emitter, scene


def _room():
    pts = [[x, y, 0.8] for x in (0.6, 1.6, 2.6, 3.4) for y in (0.6, 1.5, 2.4)]
    return scene(box_surfaces((4.0, 3.0, 2.8)), [rect_emitter((2.0, 1.5, 2.79), (0.6, 0.6), flux_lm=3000.0)],
                 [grid(pts, [[0, 0, 1]] * len(pts))], rho=0.6)


def test_target_is_met_at_every_sensor_and_the_truth_is_inside():
    res = luxsim.solve(_room(), quality="draft", seed=3, target_error=0.01)
    t = res.target
    g = res.grids[0]
    rel = g.ci95_lux / g.illuminance_lux
    print(f"\ntarget 1 %: achieved {t['achieved_rel']:.3%} in {len(t['steps'])} steps, "
          f"{[s['worst_ci95_rel'] for s in t['steps']]}, refined {[s.get('refined') for s in t['steps']]}")
    assert t["met"] and len(t["steps"]) >= 2 and rel.max() <= 0.01 + 1e-12
    assert t["steps"][0]["worst_ci95_rel"] > 0.01  # draft alone does not meet it: the loop did the work
    ref = luxsim.solve(_room(), quality="high", seed=99, gather_rays=16384, sensor_shadow_rays=4096).grids[0]
    inside = np.abs(g.illuminance_lux - ref.illuminance_lux) <= g.ci95_lux + ref.ci95_lux
    assert inside.mean() >= 0.95, (g.illuminance_lux, ref.illuminance_lux)


def test_time_budget_stops_and_says_so():
    res = luxsim.solve(_room(), quality="draft", seed=3, target_error=1e-4, max_time_s=0.5)
    assert not res.target["met"] and "max-time" in res.target["stopped_because"]
    assert any("--target-error" in w for w in res.warnings)


def test_a_step_the_memory_guard_refuses_ends_the_loop_with_the_last_result(monkeypatch):
    """A small target on the Cornell box once asked for a 19.4 GiB step: the memory guard refuses it
    before allocating, and the loop stops there with the last step's result, saying why."""
    import luxsim.memory_guard as mg
    real = mg.check_memory
    edges = []

    def guard(scene, q, edge, *a, **k):
        edges.append(edge)
        if edge < 0.999 * edges[0]:  # the first step (edges h, 2h, 4h) fits; a finer mesh does not
            raise MemoryLimitError("--max-memory", "this solve would need about 99 GiB; use a coarser preset")
        return real(scene, q, edge, *a, **k)
    monkeypatch.setattr("luxsim.pipeline.check_memory", guard)
    res = luxsim.solve(_room(), quality="draft", seed=3, target_error=1e-4)
    t = res.target
    assert not t["met"] and "would not fit in memory" in t["stopped_because"] and len(t["steps"]) == 1
    assert "99 GiB" in t["steps"][0]["refused"]
    assert t["achieved_rel"] == t["steps"][0]["worst_ci95_rel"] > 1e-4
    assert any("not fit in memory" in w for w in res.warnings)
    assert np.all(np.isfinite(res.grids[0].illuminance_lux))

def test_refinement_policy_spends_on_the_widest_part():
    q = PRESETS["draft"]
    q2, ch = refine_quality(q, {"gather": 0.04, "form_factor": 0.001, "shadow": 0.0, "mesh": 0.0, "band": 0.0},
                            0.01, 0.5)
    assert set(ch) == {"gather_rays"} and q2.gather_rays == 16 * q.gather_rays  # (0.04 / 0.008)^2 = 25 -> cap 16
    q3, ch = refine_quality(q, {"gather": 0.001, "mesh": 0.02}, 0.01, 0.5)  # gather < 5 %: kept, uses budget
    assert set(ch) == {"patch_edge_m"} and q3.patch_edge_m == pytest.approx(0.5 * 0.5)  # halved (k = 0.35)
    q3b, ch = refine_quality(q, {"gather": 0.001, "mesh": 0.0095}, 0.01, 0.5)  # k = 0.74: halved too
    assert set(ch) == {"patch_edge_m"} and q3b.patch_edge_m == pytest.approx(0.25)
    q4, ch = refine_quality(q, {"gather": 0.004, "band": 0.004}, 0.01, 0.5)
    assert q4 is q and ch == {}


def test_refinement_is_cost_aware_and_meets_its_budget():
    """The plan k_p = mu (c_p / v_p)^(1/3) minimises sum c_p / k_p^2 under sum k_p v_p = 0.8 target:
    with the mesh 30x dearer than the gather, the ray counts shrink their parts more (form-factor
    rays x16 instead of x4 with equal costs); the plan meets the budget exactly.  The mesh itself is
    halved either way (the last two meshes are then the next step's companions).  (With form
    factors at 0.05 % instead of 0.08 % a gather-only step would be predicted to suffice.)"""
    q = PRESETS["draft"]
    parts = {"gather": 0.0013, "form_factor": 0.0008, "mesh": 0.0015}
    costs = {"gather": 0.3, "form_factor": 1.0, "mesh": 9.0}
    qa, ca = refine_quality(q, parts, 0.002, 0.125, costs)
    qe, ce = refine_quality(q, parts, 0.002, 0.125)
    assert qa.patch_edge_m == qe.patch_edge_m == pytest.approx(0.0625)
    assert qa.rays_per_patch == 16 * q.rays_per_patch and qe.rays_per_patch == 4 * q.rays_per_patch
    w = {p: (costs[p] / v) ** (1 / 3) for p, v in parts.items()}
    mu = 0.8 * 0.002 / sum(parts[p] * w[p] for p in parts)
    k_ff = mu * w["form_factor"]  # (1 / k)^2 rounded up to a power of 4
    assert 4 < 1 / k_ff ** 2 <= 16
    assert sum(parts[p] * mu * w[p] for p in parts) == pytest.approx(0.8 * 0.002)


@pytest.mark.parametrize("bad", [0.0, 1.5, float("nan"), -0.1])
def test_bad_target_is_an_input_error(bad):
    with pytest.raises(InputError):
        luxsim.solve(_room(), quality="draft", target_error=bad)


def test_gather_only_step_is_planned_when_it_suffices():
    """More gather rays alone meet 0.95 x the target by the ci95 formula (sampled parts in quadrature,
    the rest added, the mesh part unchanged): sqrt(0.004^2 / 4 + 0.0005^2) + 0.0005 = 0.256 % <=
    0.38 %, so x4, nothing else; with form factors at 0.28 %, x4 gives 0.394 %, x16 0.347 %."""
    q = PRESETS["draft"]
    q2, ch = refine_quality(q, {"gather": 0.004, "form_factor": 0.0005, "mesh": 0.0005}, 0.004, 0.5)
    assert ch == {"gather_rays": (q.gather_rays, 4 * q.gather_rays)} and q2.patch_edge_m == q.patch_edge_m
    q3, ch = refine_quality(q, {"gather": 0.004, "form_factor": 0.0028, "mesh": 0.0005}, 0.004, 0.5)
    assert ch == {"gather_rays": (q.gather_rays, 16 * q.gather_rays)}


def test_gather_only_step_reuses_the_geometry_and_equals_a_fresh_solve():
    """A --target-error step that changes only the gather rays re-casts them alone (luxsim/regather.py):
    its illuminance and its noise parts are bit for bit those of a fresh solve at the new settings;
    its patch-size part is the first step's exactly (the fine mesh is compared with the 2h and 4h
    companions along the rays they were gathered with, results.json ``mesh_error.gather_rays``),
    so the companions are neither prepared nor gathered again."""
    from luxsim.pipeline import _solve_once
    from luxsim.quality import get_quality
    q = get_quality("draft", gather_ray_share=0.0)
    q4 = get_quality("draft", gather_rays=4 * q.gather_rays, gather_ray_share=0.0)
    quiet = lambda stage, frac: None  # noqa: E731
    reuse: dict = {}
    first = _solve_once(_room(), q, 3, None, quiet, True, True, None, reuse=reuse)
    again = _solve_once(_room(), q4, 3, None, quiet, True, True, None, reuse=reuse)
    fresh = _solve_once(_room(), q4, 3, None, quiet, True, True, None)
    assert again.timings_s["form_factors"] == 0.0 and again.timings_s["mesh"] == 0.0  # reused
    assert again.quality["gather_rays"] == 4 * first.quality["gather_rays"]
    assert again.error["mesh_error"]["gather_rays"] == first.quality["gather_rays"]
    assert fresh.error["mesh_error"]["gather_rays"] == fresh.quality["gather_rays"]
    for a, b, f in zip(again.grids, fresh.grids, first.grids):
        assert np.array_equal(a.illuminance_lux, b.illuminance_lux)
        assert np.array_equal(a.extra["ci95_gather_lux"], b.extra["ci95_gather_lux"])
        assert np.array_equal(a.extra["ci95_form_factor_lux"], b.extra["ci95_form_factor_lux"])
        assert np.array_equal(a.extra["ci95_mesh_lux"], f.extra["ci95_mesh_lux"])
        assert np.all(f.extra["ci95_mesh_lux"] > 0)
    # and the kept rays are the first gather's, however many steps follow
    q16 = get_quality("draft", gather_rays=16 * q.gather_rays, gather_ray_share=0.0)
    third = _solve_once(_room(), q16, 3, None, quiet, True, True, None, reuse=reuse)
    assert third.error["mesh_error"]["gather_rays"] == first.quality["gather_rays"]
    assert np.array_equal(third.grids[0].extra["ci95_mesh_lux"], first.grids[0].extra["ci95_mesh_lux"])


def test_gather_only_step_keeps_the_mesh_part_in_its_prediction():
    """The 5.8 cube at rho = 0.9, 100 sensors, standard: gather 0.158 %, form factors 0.020 %, mesh
    0.126 %.  A gather-only step leaves the mesh part as it is (the companions are compared along
    their own rays), so x4 gather rays predict sqrt(0.079^2 + 0.020^2) + 0.126 = 0.208 % > 0.95 x
    0.2 % and x16 predicts sqrt(0.0395^2 + 0.020^2) + 0.126 = 0.170 % <= 0.19 %: x16, no re-mesh.
    A mesh part of 0.16 % leaves no room for any gather (0.16 + 0.020 + 0.0395/...): the full plan."""
    q = PRESETS["standard"]
    parts = {"gather": 0.00158, "form_factor": 0.0002, "mesh": 0.00126}
    q2, ch = refine_quality(q, parts, 0.002, 0.25)
    assert ch == {"gather_rays": (q.gather_rays, 16 * q.gather_rays)}
    q2, ch = refine_quality(q, parts | {"mesh": 0.0009}, 0.002, 0.25)  # 0.0815 + 0.09 = 0.1715 %: x4 will do
    assert ch == {"gather_rays": (q.gather_rays, 4 * q.gather_rays)}
    q3, ch = refine_quality(q, parts | {"mesh": 0.0016}, 0.002, 0.25)  # 0.0447 + 0.16 = 0.2047 % > 0.19 %
    assert "patch_edge_m" in ch


def test_small_parts_that_alone_exceed_a_tiny_target_are_refined_too():
    """Parts under 5 % of the interval keep their size and their share of the budget -- unless they
    alone exceed it (target 1e-4 against a 0.07 % remainder): then every part is refined, rather than
    stopping with "nothing left to refine"."""
    q = PRESETS["draft"]
    q2, ch = refine_quality(q, {"gather": 0.0004, "band": 0.0003, "mesh": 0.02}, 1e-4, 0.5)
    assert {"patch_edge_m", "gather_rays", "band_tolerance"} <= set(ch), ch
    assert q2.patch_edge_m < q.patch_edge_m and q2.gather_rays > q.gather_rays


def test_a_halved_mesh_reuses_the_last_two_meshes_as_its_companions():
    """A --target-error step that halves the patch edge (and changes ray counts at most) takes the
    last step's mesh (h) and its 2h companion as its own 2h and 4h companions: only the new mesh is
    prepared, and its patch-size part is mesh_error_bound of the three along the companions' rays.
    A step that also changes how meshes are made (adaptive subdivision) prepares fresh companions."""
    from dataclasses import replace

    from luxsim.error_budget import mesh_error_bound
    from luxsim.pipeline import _solve_once
    from luxsim.quality import get_quality
    quiet = lambda stage, frac: None  # noqa: E731
    q = get_quality("draft", gather_ray_share=0.0)
    reuse: dict = {}
    first = _solve_once(_room(), q, 3, None, quiet, True, True, None, reuse=reuse)
    p1, (c2, _c4) = reuse["prepared"]
    h = first.quality["patch_edge_used_m"]
    q2 = replace(q, patch_edge_m=0.5 * h, min_divisions=1, rays_per_patch=4 * q.rays_per_patch,
                 gather_rays=4 * q.gather_rays)
    second = _solve_once(_room(), q2, 3, None, quiet, True, True, None, reuse=reuse)
    p2, (d2, d4) = reuse["prepared"]
    assert d2 is p1 and d4 is c2
    assert second.error["mesh_error"]["coarse_patch_edge_m"] == pytest.approx(h)
    assert second.error["mesh_error"]["gather_rays"] == q.gather_rays < second.quality["gather_rays"]
    E = [p.mesh_gather_lux(p.evaluate().solution.radiosity) for p in (p2, p1, c2)]
    want = mesh_error_bound(E[0], E[1], E_coarser_lux=E[2])
    assert np.allclose(second.grids[0].extra["ci95_mesh_lux"], want, rtol=1e-9, atol=1e-12)
    assert np.all(want > 0)
    q3 = replace(q2, patch_edge_m=0.25 * h, adaptive_levels=q2.adaptive_levels + 1)
    _solve_once(_room(), q3, 3, None, quiet, True, True, None, reuse=reuse)
    _, (e2, e4) = reuse["prepared"]
    assert e2 is not p2 and e4 is not p1
