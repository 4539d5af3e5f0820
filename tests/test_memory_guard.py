"""The memory guard (luxsim.memory_guard): exact patch counts before meshing, refusal before allocating."""

import subprocess
from pathlib import Path
import sys
import time

import numpy as np
import pytest

import luxsim
from luxsim.errors import InputError
from luxsim.examples import example_path
from luxsim.luminaires.openings import with_openings
from luxsim.memory_guard import check_memory, count_patches, estimate_memory, parse_memory
from luxsim.mesh import mesh_scene
from luxsim.quality import get_quality
from scenes import box_surfaces, grid, rect_emitter, scene


@pytest.mark.parametrize("edge", [0.5, 0.25, 0.13])
def test_patch_count_is_exact_without_meshing(edge):
    office = luxsim.read_stage(str(example_path("office")))
    assert count_patches(office, edge) == mesh_scene(office, edge).n
    # slivers, a two-sided triangle, triangles that are not parallelograms
    s = box_surfaces((3.0, 2.0, 2.5))
    s.two_sided[:3] = True
    s.vertices_m[0] += [0.0, 0.0, 0.3]  # breaks two of the box's parallelograms
    sc = scene(s, [])
    assert count_patches(sc, edge) == mesh_scene(sc, edge).n


def test_cli_refuses_a_1_mm_patch_edge_within_seconds(tmp_path):
    t0 = time.process_time()
    proc = subprocess.run([sys.executable, "-m", "luxsim_cli.main", "solve", "--patch-edge", "0.001",
                           "--out", str(tmp_path / "o"), "--quiet"], capture_output=True, text=True)
    err = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(err) == 1, proc.stderr
    assert "--max-memory" in err[0] and "GiB estimated" in err[0] and "patches" in err[0]
    assert not (tmp_path / "o" / "results.json").exists()
    office = luxsim.read_stage(str(example_path("office")))
    t0 = time.process_time()
    with pytest.raises(InputError):
        check_memory(office, get_quality("standard", patch_edge_m=0.001), 0.001, 55)
    assert time.process_time() - t0 < 5.0  # judged without meshing


def test_refused_at_standard_runs_at_draft():
    sc = scene(box_surfaces((4.0, 3.0, 2.8)), [rect_emitter((2.0, 1.5, 2.79), (0.6, 0.6), flux_lm=3000.0)],
               [grid([[1.0, 1.0, 0.8]], [[0, 0, 1]])])
    # the first check: the uniform mesh (exact count), before meshing
    est = {name: estimate_memory(sc, get_quality(name), get_quality(name).patch_edge_m, 1, adaptive_share=0.0).total_bytes
           for name in ("draft", "standard")}
    assert est["draft"] < est["standard"]
    limit = int(np.sqrt(est["draft"] * est["standard"]))
    with pytest.raises(InputError, match="--max-memory") as refused:
        luxsim.solve(sc, quality="standard", max_memory_bytes=limit, mesh_error=False)
    from luxsim.errors import MemoryLimitError
    assert isinstance(refused.value, MemoryLimitError)  # what a --target-error loop stops on
    assert "need at least" in str(refused.value) and "before adaptive subdivision (which can only add more)" in str(refused.value)
    r = luxsim.solve(sc, quality="draft", max_memory_bytes=limit, mesh_error=False)
    assert r.grids[0].illuminance_lux[0] > 0


def test_second_check_refuses_after_adaptive_subdivision_with_its_exact_count():
    """The uniform mesh fits, the subdivided one does not: refused after the subdivision, before
    the direct light and the form factors, quoting the subdivided mesh's exact patch count."""
    # a small panel 0.7 m above the desk height: a steep footprint on the floor, so patches split
    sc = scene(box_surfaces((4.0, 3.0, 2.8)), [rect_emitter((1.0, 1.0, 1.5), (0.3, 0.3), flux_lm=3000.0)],
               [grid([[1.0, 1.0, 0.8]], [[0, 0, 1]])])
    q = get_quality("standard")
    free = luxsim.solve(sc, quality="standard", mesh_error=False)
    n_uniform, n_adaptive = free.patches["uniform_count"], free.patches["count"]
    assert n_adaptive > n_uniform  # the light's footprint was subdivided
    edge = free.patches["edge_m"]
    solved = with_openings(sc)  # what the pipeline meshes: the luminous opening is a surface too
    first = estimate_memory(solved, q, edge, 1, adaptive_share=0.0).total_bytes
    second = estimate_memory(solved, q, edge, 1, n_patches=n_adaptive).total_bytes
    assert first < second
    limit = (first + second) // 2
    with pytest.raises(InputError, match=f"{n_adaptive:,} patches \\({n_uniform:,} before adaptive") as refused:
        luxsim.solve(sc, quality="standard", max_memory_bytes=limit, mesh_error=False)
    from luxsim.errors import MemoryLimitError
    assert isinstance(refused.value, MemoryLimitError)
    assert second < estimate_memory(solved, q, edge, 1).total_bytes  # the old single check: 30 % per round
    assert luxsim.solve(sc, quality="standard", max_memory_bytes=second + 1, mesh_error=False).patches["count"] == n_adaptive


def test_parse_memory():
    assert parse_memory("8G") == 8 << 30 and parse_memory("512M") == 512 << 20 and parse_memory("1e9") == 10 ** 9
    assert parse_memory("2GiB") == 2 << 30 and 0 < parse_memory("50%")
    for bad in ("lots", "-1G", "0"):
        with pytest.raises(InputError, match="--max-memory"):
            parse_memory(bad)


def test_hierarchical_estimate_covers_the_measured_links_and_peak(tmp_path, monkeypatch):
    """With --solver hierarchical the guard estimates the links, not the flat matrix: on the
    issue-10 open-plan office (n = 1, one bay, draft) the estimated links bound the links the
    oracle made, within 2x, and the estimated bytes bound the refinement's traced peak."""
    import functools
    import tracemalloc
    from pathlib import Path

    import luxsim.pipeline as pipeline
    from luxsim.hierarchy import estimate_hierarchy_memory
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from openplan import build_openplan

    stage = build_openplan(1, tmp_path / "openplan_1.usda")
    seen = {}
    original = pipeline.hierarchy_for_scene

    @functools.wraps(original)
    def traced(patches, *args, **kwargs):
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        ff, info = original(patches, *args, **kwargs)
        seen.update(patches=patches.n, links=info.n_links, peak=tracemalloc.get_traced_memory()[1] - base)
        return ff, info

    monkeypatch.setattr(pipeline, "hierarchy_for_scene", traced)
    tracemalloc.start()
    try:
        luxsim.solve(str(stage), quality="draft", solver="hierarchical", mesh_error=False, seed=1)
    finally:
        tracemalloc.stop()
    est_bytes, est_links = estimate_hierarchy_memory(seen["patches"])
    assert seen["links"] <= est_links <= 2 * seen["links"], (seen, est_links)
    assert seen["peak"] <= est_bytes, (seen, est_bytes)
    # the guard's form-factor stage is that estimate, and far from the flat matrix's
    office = luxsim.read_stage(str(stage))
    q_flat, q_hier = get_quality("draft"), get_quality("draft", solver="hierarchical")
    hier = estimate_memory(office, q_hier, 0.5, 144)
    assert hier.bytes_by_stage["form_factors"] == estimate_hierarchy_memory(hier.patches)[0]
    assert hier.rays["form_factors"] > estimate_memory(office, q_flat, 0.5, 144).rays["form_factors"]


def test_the_mesh_error_companions_count_before_meshing():
    """``luxsim solve`` also prepares and solves meshes of 2h and 4h (the patch-size estimate)
    while the fine one is held, each keeping its own gather rays: with 1 000 sensors x 4 096 rays
    the three meshes' rays outgrow the fine mesh's own peak.  A limit the fine mesh alone fits
    under, but not with its companions, is refused before meshing with the companions named;
    without the estimate (``mesh_error=False``) it runs, and with a limit above the whole
    sequence's peak it runs with the estimate."""
    from luxsim.errors import MemoryLimitError
    from luxsim.memory_guard import companion_estimates, solve_peak_bytes
    from luxsim.mesh import patch_edge_for
    xy = np.stack(np.meshgrid(np.linspace(0.2, 3.8, 40), np.linspace(0.2, 2.8, 25)), -1).reshape(-1, 2)
    sensors = np.column_stack([xy, np.full(len(xy), 0.8)])
    panels = [rect_emitter((1.0 + 2.0 * (k % 2), 0.75 + 1.5 * (k // 2), 2.79), (0.6, 0.6), flux_lm=3000.0,
                           path=f"/Panel{k}") for k in range(4)]  # four: the flux check's rays stay small
    sc = scene(box_surfaces((4.0, 3.0, 2.8)), panels, [grid(sensors, np.tile([0.0, 0.0, 1.0], (len(sensors), 1)))])
    knobs = {"gather_rays": 4096}
    q = get_quality("draft", **knobs)
    solved = with_openings(sc)
    edge = patch_edge_for(solved, q.patch_edge_m, q.min_divisions)
    fine = estimate_memory(solved, q, edge, len(sensors), adaptive_share=0.0)
    companions = companion_estimates(solved, q, fine, tuple(patch_edge_for(solved, k * edge, 1) for k in (2.0, 4.0)),
                                     len(sensors), subdivided=False, adaptive_share=0.0)
    alone, with_companions = fine.total_bytes, solve_peak_bytes([fine] + companions)
    assert alone < with_companions
    limit = (alone + with_companions) // 2
    with pytest.raises(MemoryLimitError, match="with the mesh-error companions at patch edges") as refused:
        luxsim.solve(sc, quality="draft", max_memory_bytes=limit, **knobs)
    assert "--no-mesh-error" in str(refused.value)
    free = luxsim.solve(sc, quality="draft", max_memory_bytes=limit, mesh_error=False, **knobs)
    assert free.grids[0].illuminance_lux[0] > 0 and free.quality["gather_rays"] == 4096
    assert luxsim.solve(sc, quality="draft", max_memory_bytes=with_companions + 1, **knobs).error["mesh_error"] is not None


def test_the_peak_adds_each_stage_to_what_the_stages_before_keep():
    """The estimate of a solve is the largest ``kept before + stage peak`` over its stages in
    order, not the sum of the peaks; companions are prepared after the fine mesh and solved last."""
    from luxsim.memory_guard import MemoryEstimate, solve_peak_bytes
    fine = MemoryEstimate(10, 10, bytes_by_stage={"mesh": 5, "form_factors": 100, "solve": 60},
                          kept_by_stage={"mesh": 5, "form_factors": 40})
    assert fine.total_bytes == 5 + 100  # the solve's 60 on top of 45 kept is less
    comp = MemoryEstimate(3, 3, bytes_by_stage={"mesh": 1, "form_factors": 30, "solve": 20},
                          kept_by_stage={"mesh": 1, "form_factors": 10})
    # fine mesh, fine FF, fine solve, companion mesh, companion FF (45 + 1 kept + 30), companion solve last
    assert solve_peak_bytes([fine, comp]) == 105
    big_solve = MemoryEstimate(3, 3, bytes_by_stage={"mesh": 1, "form_factors": 30, "solve": 80},
                               kept_by_stage={"mesh": 1, "form_factors": 10})
    assert solve_peak_bytes([fine, big_solve]) == 45 + 11 + 80  # after every mesh's products
    with_results = MemoryEstimate(10, 10, bytes_by_stage={"mesh": 5, "form_factors": 100, "solve": 60, "results": 70},
                                  kept_by_stage={"mesh": 5, "form_factors": 40})
    assert solve_peak_bytes([with_results]) == 45 + 70
    assert solve_peak_bytes([with_results, comp]) == 45 + 11 + 70  # the fine mesh's results come last


@pytest.mark.parametrize("quality", ["draft", "standard"])
def test_each_stage_estimate_covers_its_traced_peak(tmp_path, monkeypatch, quality):
    """Traced (tracemalloc: every numpy / scipy allocation) on the issue-10 open-plan office, n = 2,
    each stage's peak and the whole solve's -- the mesh-error companions included -- are at most
    the guard's estimate; and the estimate is not the old bound of every sample hitting a new
    patch: the form factors', the solves' and the whole solve's within 2.5x of their traced peaks
    at standard (``benchmarks/memory_model.py`` prints the same table for larger floors)."""
    monkeypatch.setenv("LUXSIM_PROCESSES", "1")  # a forked worker's allocations are not traced
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from memory_model import guard_estimates, merged, traced_solve
    from openplan import build_openplan
    from luxsim.memory_guard import solve_peak_bytes
    from luxsim.pipeline import load_scene

    stage = str(build_openplan(2, tmp_path / "openplan_2.usda"))
    log, res, _, whole = traced_solve(stage, quality, mesh_error=True)
    estimates = guard_estimates(stage, with_openings(load_scene(stage)), get_quality(quality), res, True)
    assert len(estimates) == 3
    stages = merged(log)
    assert {m for m, _ in stages} == {0, 1, 2}  # the fine mesh and both companions were traced
    for (mesh, name), m in stages.items():
        est = estimates[mesh].bytes_by_stage[name]
        assert m["peak"] <= est, (mesh, name, m["peak"], est)
    total = solve_peak_bytes(estimates)
    assert whole <= total, (whole, total)
    if quality == "standard":
        for name in ("form_factors", "solve"):
            assert estimates[0].bytes_by_stage[name] <= 2.5 * stages[(0, name)]["peak"], name
        assert total <= 2.5 * whole, (total, whole)


@pytest.mark.parametrize("tol", [1e-2, 0.0])
def test_direct_light_estimate_covers_its_traced_peak(monkeypatch, tol):
    """Where the (receiver, luminaire) pairs dominate -- 40 000 receivers under a 300 m row of 200
    point sources, 8 M pairs -- the traced peak of the direct light is at most the guard's
    estimate (with the culling's sampled share of evaluated pairs) and at least 40 % of it.
    Without culling every pair is evaluated on the dense arrays alone."""
    import tracemalloc
    from luxsim.luminaires import luminaire_model
    from luxsim.memory_guard import direct_stage_bytes
    from luxsim.transport.direct import direct_illuminance
    from luxsim.transport.light_culling import kept_pair_share
    from scenes import point_source
    monkeypatch.setenv("LUXSIM_PROCESSES", "1")  # a forked worker's allocations are not traced
    rng = np.random.default_rng(3)
    lums = [point_source((1.5 * i + 0.5, 1.5, 3.0), float(rng.uniform(500, 5000)), path=f"/P{i}") for i in range(200)]
    n = 40_000
    pts = np.column_stack([rng.uniform(0, 300, n), rng.uniform(0, 3, n), np.zeros(n)])
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    share = kept_pair_share(pts, nrm, [luminaire_model(l) for l in lums], tol, np.random.default_rng(4)) if tol else 1.0
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        out = direct_illuminance(pts, nrm, lums, None, np.random.default_rng(0), light_cull=tol, return_bound=True,
                                 return_stderr=True, return_culling=True)
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    est = direct_stage_bytes(n, len(lums), 1, culled=tol > 0, kept_share=share)
    print(f"\ntol {tol}: kept share {share:.3f}, traced peak {peak / 2**20:.0f} MiB, estimate {est / 2**20:.0f} MiB")
    assert out[0].shape == (n, len(lums))
    assert 0.4 * est <= peak <= est


@pytest.mark.parametrize("example", ["office", "cornell_box", "rounded_desk_bay"])
def test_stage_estimates_cover_the_examples(tmp_path, monkeypatch, example):
    """On scenes the model was not measured on -- the office (five photometric luminaires, whose
    calls fill their chunks with the opening's quadrature, not shadow rays), the Cornell box
    (one luminaire: the flux check's one batch of 2^19 emission rays) and one open-plan bay with
    a 20 164-triangle rounded desk (clustered: finding the clusters, their members in the mesh
    and the caster, rays drawn on the members) -- every traced stage peak, the companions'
    included, is at most its estimate."""
    monkeypatch.setenv("LUXSIM_PROCESSES", "1")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from memory_model import guard_estimates, merged, traced_solve
    from openplan import build_openplan
    from luxsim.pipeline import load_scene
    from luxsim.memory_guard import solve_peak_bytes

    stage = (str(build_openplan(1, tmp_path / "bay.usda", desk="rounded")) if example == "rounded_desk_bay"
             else str(example_path(example)))
    log, res, _, whole = traced_solve(stage, "draft", mesh_error=True)
    estimates = guard_estimates(stage, with_openings(load_scene(stage)), get_quality("draft"), res, True)
    for (mesh, name), m in merged(log).items():
        assert m["peak"] <= estimates[mesh].bytes_by_stage[name], (example, mesh, name, m["peak"])
    assert whole <= solve_peak_bytes(estimates)


def test_clustered_form_factor_rays_cost_their_measured_workspace():
    """Rays of clustered patches start on a member drawn by area and are rotated to its normal
    (luxsim.mesh.patch_points): one chunk of 128 rays per patch on a room with a rounded desk
    (clustered) peaks above the same room with a box desk by 96-192 B per ray, the bound
    ``FF_CLUSTER_WORKSPACE_BYTES_PER_RAY`` = 192 B the guard adds for clustered meshes."""
    import tracemalloc
    from luxsim.raycast import RayCaster
    from luxsim.transport.formfactors import FF_CLUSTER_WORKSPACE_BYTES_PER_RAY, monte_carlo_raw
    from test_cluster import _box_desk, _desk_scene, _rounded_desk

    per_ray = []
    for desk in (_rounded_desk(), _box_desk()):
        patches = mesh_scene(_desk_scene(desk), 0.25, 25.0)
        caster = RayCaster(patches.ray_triangles(), threads=1)
        tracemalloc.start()
        base = tracemalloc.get_traced_memory()[0]
        monte_carlo_raw(patches, caster, 128, np.random.default_rng(1))
        peak = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.stop()
        per_ray.append((peak, patches.n * 128, patches.clustered))
    (p_c, r_c, clustered), (p_b, r_b, plain) = per_ray
    assert clustered and not plain and r_c <= 1 << 20 and r_b <= 1 << 20  # one chunk each
    extra = p_c / r_c - p_b / r_b
    print(f"\nclustered {p_c / r_c:.0f} B/ray, box desk {p_b / r_b:.0f} B/ray: {extra:.0f} B/ray more")
    assert 0.5 * FF_CLUSTER_WORKSPACE_BYTES_PER_RAY <= extra <= FF_CLUSTER_WORKSPACE_BYTES_PER_RAY


@pytest.mark.parametrize("edge", [0.25, 0.5, 1.0])
def test_cluster_members_are_counted_exactly_before_meshing(edge):
    """The guard's counts before meshing are the mesher's: the patches and the clusters' member
    triangles of a room with a rounded desk, and so the estimate before meshing (counted) equals
    the one after (given the mesh's count)."""
    from luxsim.memory_guard import count_cluster_elements
    from test_cluster import _desk_scene, _rounded_desk

    sc = _desk_scene(_rounded_desk())
    patches = mesh_scene(sc, edge, 25.0)
    assert patches.clustered
    assert count_patches(sc, edge, 25.0) == patches.n
    assert count_cluster_elements(sc, edge, 25.0) == int(patches.is_cluster[patches.element_patch].sum())
    q = get_quality("draft")
    before = estimate_memory(sc, q, edge, 1, 1, n_patches=patches.n)
    after = estimate_memory(sc, q, edge, 1, 1, n_patches=patches.n, n_uniform=patches.n)
    assert before.bytes_by_stage == after.bytes_by_stage
    assert before.kept_by_stage == after.kept_by_stage
