"""Clustering of input triangles much smaller than the patch size (luxsim/cluster.py, docs/clustering.md).

Closed forms: the flux a point source sends onto a rectangle (its solid angle, corner formula
Omega = atan(a b / (d sqrt(a^2 + b^2 + d^2))) summed over four rectangles), and in a closed room of
one reflectance rho the total incident flux sum A E = (sum A E0) / (1 - rho) (every reflected lumen
lands again).  A floor of 20 000 triangles must give them as a 2-triangle floor does, with about
as many patches; a rounded 20 000-triangle desk must cost at most twice a box desk.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

import luxsim
from luxsim.cluster import MAX_SPREAD_DEG, normal_spread_deg
from luxsim.errors import InputError
from luxsim.mesh import mesh_scene, patch_edge_for
from luxsim.quality import get_quality
from luxsim.scene import Surfaces
from luxsim.energy import ENERGY_TOLERANCE
from scenes import box_surfaces, grid, point_source, rect_emitter, scene, merge_surfaces

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from openplan import DESK_SIZE, DESK_THICKNESS, rounded_slab  # noqa: E402  the benchmark's 20 164-triangle desk

ROOM = 4.0
SOURCE = (1.3, 2.4, 1.5)
FLUX = 1000.0


def fine_floor(size: float, k: int) -> Surfaces:
    """A size x size floor at z = 0 facing +z as k x k quads (2 k^2 triangles)."""
    x = np.linspace(0.0, size, k + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X, Y, np.zeros_like(X)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    a = (i * (k + 1) + j).ravel()
    b, c, d = a + (k + 1), a + (k + 1) + 1, a + 1
    tri = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return Surfaces(V, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Floor"])


def room(k: int | None):
    """Closed 4 m cube, rho 0.5, a point source; the floor 2 triangles (k None) or 2 k^2."""
    box = box_surfaces((ROOM, ROOM, ROOM))
    if k is None:
        surf = merge_surfaces(box)
        floor_prim = None
    else:
        z0 = (box.corners()[:, :, 2] == 0.0).all(axis=1)
        walls = Surfaces(box.vertices_m, box.triangles[~z0], box.material_index[~z0], np.zeros(int((~z0).sum()), int),
                         ["/Walls"])
        surf = merge_surfaces(walls, fine_floor(ROOM, k))
        floor_prim = 1
    sc = scene(surf, [point_source(SOURCE, FLUX)], [grid([[2.0, 2.0, 0.8], [1.0, 3.0, 0.8]], [[0, 0, 1]] * 2)],
               rho=0.5, closed=True)
    return sc, floor_prim


def _rect_solid_angle(a: float, b: float, d: float) -> float:
    """Solid angle of an a x b rectangle seen from a point at height d above one of its corners."""
    return float(np.arctan(a * b / (d * np.sqrt(a * a + b * b + d * d))))


def floor_flux_closed_form() -> float:
    x, y, d = SOURCE
    omega = sum(_rect_solid_angle(a, b, d) for a in (x, ROOM - x) for b in (y, ROOM - y))
    return FLUX / (4 * np.pi) * omega


def _floor_patches(res, floor_prim):
    p = res.internals["patches"]
    front = np.arange(p.n) < p.n_front
    if floor_prim is None:
        return front & (np.abs(p.centroids_m[:, 2]) < 1e-9)
    return front & (p.prim_index == floor_prim)


@pytest.mark.parametrize("k", [None, 100])  # 2 triangles; 20 000 triangles
def test_fine_floor_costs_a_floor_and_gets_the_closed_form_flux(k):
    sc, floor_prim = room(k)
    res = luxsim.solve(sc, quality="draft", seed=2, mesh_error=False, direct_points_per_patch=16)
    p = res.internals["patches"]
    on_floor = _floor_patches(res, floor_prim)
    n_floor = int(on_floor.sum())
    edge = patch_edge_for(sc, get_quality("draft").patch_edge_m, get_quality("draft").min_divisions)
    # a 2-triangle floor is gridded into (4 / h)^2 cells of 2 triangles; the fine one clusters to
    # about one patch per cell
    assert n_floor <= 2 * (ROOM / edge) ** 2, n_floor
    if k is not None:
        assert n_floor >= 0.5 * (ROOM / edge) ** 2 and p.is_cluster[on_floor].all()
    E0 = res.internals["direct_lux"].sum(axis=1)
    flux = float(np.sum(E0[on_floor] * p.areas_m2[on_floor]))
    want = floor_flux_closed_form()
    print(f"\nfloor of {2 if k is None else 2 * k * k} triangles: {n_floor} patches, direct flux {flux:.3f} lm, "
          f"closed form {want:.3f} lm ({flux / want - 1:+.2e})")
    assert abs(p.areas_m2[on_floor].sum() - ROOM ** 2) < 1e-9
    assert flux == pytest.approx(want, rel=5e-3)  # 16 stratified points per patch (sampled)
    # closed room, one reflectance: every reflected lumen lands again
    A = p.areas_m2
    E = res.internals["irradiance_lux"].sum(axis=1)
    assert np.sum(A * E) == pytest.approx(np.sum(A * E0) / (1 - 0.5), rel=2e-3)
    assert res.solver["converged"]


def _desk_scene(desk: Surfaces):
    return scene(merge_surfaces(box_surfaces((6.0, 6.0, 2.8)), desk), [point_source((3.0, 3.0, 2.7), 3000.0)],
                 [grid([[1.0, 1.0, 0.75]], [[0, 0, 1]])], closed=True)


def _rounded_desk() -> Surfaces:
    V, tri = rounded_slab((3.5, 3.0, 0.72 - DESK_THICKNESS / 2), (DESK_SIZE[0], DESK_SIZE[1], DESK_THICKNESS))
    return Surfaces(V, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Desk"])


def _box_desk() -> Surfaces:
    return box_surfaces((DESK_SIZE[0], DESK_SIZE[1], DESK_THICKNESS),
                        origin=(3.5 - DESK_SIZE[0] / 2, 3.0 - DESK_SIZE[1] / 2, 0.72 - DESK_THICKNESS), inward=False)


@pytest.mark.parametrize("preset", ["draft", "standard", "high"])
def test_rounded_20k_triangle_desk_costs_at_most_twice_a_box_desk(preset):
    q = get_quality(preset)
    rounded, box = _desk_scene(_rounded_desk()), _desk_scene(_box_desk())
    assert rounded.surfaces.n_triangles > 20000
    edge = patch_edge_for(rounded, q.patch_edge_m, q.min_divisions)
    n_room = mesh_scene(_desk_scene(Surfaces(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros(0, int),
                                             np.zeros(0, int), ["/None"])), edge).n
    p_round = mesh_scene(rounded, edge, q.cluster_max_angle_deg)
    n_round = p_round.n - n_room
    n_box = mesh_scene(box, edge, q.cluster_max_angle_deg).n - n_room
    n_off = mesh_scene(rounded, edge, 0.0).n - n_room
    print(f"\n{preset}: box desk {n_box} patches, rounded desk {n_round} (clustering off: {n_off})")
    assert n_round <= 2 * n_box
    assert n_off > 20000  # what it cost before
    # the normal spread of every cluster is within its stated bound (docs/clustering.md)
    cl = np.flatnonzero(p_round.is_cluster)
    ep = p_round.element_patch
    inc = np.isin(ep, cl)
    lab = np.searchsorted(cl, ep[inc])
    _, spread = normal_spread_deg(p_round.element_normals[inc], p_round.element_areas_m2[inc], lab, len(cl))
    patch_area = 0.5 * edge ** 2
    bound = np.minimum(MAX_SPREAD_DEG, q.cluster_max_angle_deg * np.maximum(1.0, patch_area / p_round.areas_m2[cl]))
    assert np.all(spread <= bound + 1e-9)
    assert p_round.areas_m2.sum() == pytest.approx(mesh_scene(rounded, edge, 0.0).areas_m2.sum(), rel=1e-12)


def test_coarser_patches_never_cost_the_desk_more_patches():
    """The mesh-error companions mesh at 2h and 4h (draft: 1 m and 2 m), where one cluster
    would hold the whole desk and must split into faces.  A closed slab's normals cancel (their
    mean is about 0), which once gave the split no second side: every triangle then became a
    patch of its own (5 429 patches at 1 m, 20 000 at 2 m, against 75 at 0.5 m).  A coarser
    patch size must never cost more patches, and the desk stays within 2x a box desk at the
    finest (draft's) edge."""
    rounded, box = _desk_scene(_rounded_desk()), _desk_scene(_box_desk())
    empty = _desk_scene(Surfaces(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros(0, int), np.zeros(0, int), ["/None"]))
    counts = []
    for edge in (0.5, 1.0, 2.0, 4.0):
        n_room = mesh_scene(empty, edge).n
        p_round = mesh_scene(rounded, edge, 25.0)
        counts.append((p_round.n - n_room, mesh_scene(box, edge, 25.0).n - n_room))
        assert p_round.areas_m2.sum() == pytest.approx(mesh_scene(rounded, edge, 0.0).areas_m2.sum(), rel=1e-12)
        print(f"\nedge {edge} m: rounded desk {counts[-1][0]} patches, box desk {counts[-1][1]}")
    rounded_counts = [c[0] for c in counts]
    assert rounded_counts == sorted(rounded_counts, reverse=True)  # coarser: never more patches
    assert rounded_counts[0] <= 2 * counts[0][1]


def test_a_closed_sphere_smaller_than_a_patch_stays_a_few_patches():
    """A 20 480-triangle sphere of 0.3 m radius (its normals cancel everywhere) in the 6 m room:
    at patch edges of 0.5-2 m a few dozen patches, never more at a coarser edge (the split about
    the unit mean made it 20 480 patches, one per triangle, from 1 m up)."""
    from test_photometric_light import icosphere
    tri = icosphere(0.3, 5, inward=False) + np.array([3.0, 3.0, 1.0])
    sphere = Surfaces(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3), np.zeros(len(tri), int),
                      np.zeros(len(tri), int), ["/Sphere"])
    empty = Surfaces(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros(0, int), np.zeros(0, int), ["/None"])
    counts = [mesh_scene(_desk_scene(sphere), h, 25.0).n - mesh_scene(_desk_scene(empty), h).n for h in (0.5, 1.0, 2.0)]
    print(f"\nsphere of {len(tri)} triangles: {counts} patches at 0.5, 1, 2 m")
    assert len(tri) == 20480
    assert counts == sorted(counts, reverse=True) and counts[0] <= 64


def test_rounded_desk_solve_closes_the_energy_balance():
    sc = scene(merge_surfaces(box_surfaces((6.0, 6.0, 2.8)), _rounded_desk()), [rect_emitter((3.0, 3.0, 2.79), (0.6, 0.6), flux_lm=3000.0)],
               [grid([[1.0, 1.0, 0.75], [3.2, 3.0, 0.8]], [[0, 0, 1]] * 2)])
    res = luxsim.solve(sc, quality="draft", seed=1, mesh_error=False, direct_points_per_patch=4)  # as test_furniture
    p = res.internals["patches"]
    print(f"\n{res.patches['count']} patches; energy {res.error['energy_balance']}")
    assert p.clustered and res.patches["count"] < 2000
    assert res.solver["converged"] and np.all(res.grids[0].illuminance_lux > 0)
    eb = res.error["energy_balance"]
    assert abs(eb["residual"]) <= 4 * eb["sigma"] + ENERGY_TOLERANCE


EXAMPLES = Path(luxsim.__file__).resolve().parent / "examples"


@pytest.mark.parametrize("name", ["office.usda", "cornell_box.usda", "office_en12464.usda"])
def test_box_scenes_mesh_exactly_as_without_clustering(name):
    """Rooms of rectangles, box furniture, panel luminaires: clustering changes nothing, bit for bit."""
    from luxsim.luminaires.openings import with_openings
    sc = with_openings(luxsim.read_stage(EXAMPLES / name))
    for preset in ("draft", "standard", "high"):
        q = get_quality(preset)
        edge = patch_edge_for(sc, q.patch_edge_m, q.min_divisions)
        a, b = mesh_scene(sc, edge, 0.0), mesh_scene(sc, edge, q.cluster_max_angle_deg)
        assert not b.clustered
        for f in ("corners_m", "centroids_m", "normals", "areas_m2", "surface_triangle", "patch_vertices",
                  "vertices_m", "back_twin"):
            assert np.array_equal(getattr(a, f), getattr(b, f)), (name, preset, f)


def test_cluster_angle_knob_is_checked():
    with pytest.raises(InputError, match="--cluster-max-angle"):
        get_quality("draft", cluster_max_angle_deg=-1.0)
    with pytest.raises(InputError, match="--cluster-max-angle"):
        get_quality("draft", cluster_max_angle_deg=90.0)
    assert get_quality("reference").cluster_max_angle_deg == 0.0


def test_clustered_floor_renders_and_bakes_as_its_triangles(tmp_path):
    """A USD room whose floor is 20 000 triangles: pixels straight above floor sensors report the
    sensors' illuminance within the pixel's stated error + the sensor's ci95 (luxsim/view.py
    finds the element hit); the baked floor is the 20 000 triangles and its Gouraud mean equals
    the patch solution's area mean on the floor (the construction keeps it exactly).

    At ``standard``: the pixel's stated error leaves out the patch-size error of the patch solution
    (luxsim/view.py), and at draft that is what separates them once the sensors' interval is no
    longer wide with gather noise (seed 3: pixel 165.29 +- 1.09 lx, sensor 167.38 +- 0.19 lx, the
    same sensor at high 167.51 +- 0.06 lx; at standard the pixels read 166.72 +- 1.35 and 170.07 +- 1.40
    against 167.48 and 169.13)."""
    from pxr import Usd, UsdGeom

    from luxsim.camera import Camera
    from luxsim.view import render_view
    from usdtools import box_room, mesh, new_stage, rect_light, sensors

    path = tmp_path / "fine_floor.usda"
    stage = new_stage(path)
    box_room(stage, "/World/Room", (4, 3, 2.8))
    fl = fine_floor(1.0, 100)  # 1 m x 1 m of 20 000 triangles, 1 mm above the room's floor
    pts = fl.vertices_m + [1.5, 1.0, 0.001]
    mesh(stage, "/World/Rug", pts, [3] * len(fl.triangles), fl.triangles.ravel(), reflectance=0.3)
    rect_light(stage, "/World/Lamp", (2, 1.5, 2.7), 0.6, 0.6, flux=3000.0)
    sp = [(1.7, 1.2, 0.001), (2.2, 1.8, 0.001)]
    sensors(stage, "/World/OnRug", sp, [(0, 0, 1)] * len(sp))
    stage.GetRootLayer().Save()
    baked = luxsim.bake(str(path), tmp_path / "OUT.usda", quality="standard", seed=3)
    res = baked.results
    p = res.internals["patches"]
    rug = res.surfaces.index(next(s for s in res.surfaces if s["path"] == "/World/Rug"))
    on_rug = (p.prim_index == rug) & (np.arange(p.n) < p.n_front)
    assert p.is_cluster[on_rug].all() and on_rug.sum() < 40
    g = res.grid("/World/OnRug")
    for k, x in enumerate(g.points_m):
        cam = Camera(position_m=x + [0, 0, 1.0], forward=[0, 0, -1], up=[0, 1, 0], tan_half_h=0.01, tan_half_v=0.01)
        one = render_view(res, cam, 1, 1)
        assert one.patch[0, 0] >= 0 and on_rug[one.patch[0, 0]]
        diff = abs(one.illuminance_lux[0, 0] - g.illuminance_lux[k])
        assert diff <= one.illuminance_error_lux[0, 0] + g.ci95_lux[k], (k, one.illuminance_lux[0, 0], g.illuminance_lux[k])
    st = Usd.Stage.Open(str(baked.layer))
    prim = next(q for q in Usd.PrimRange(st.GetPseudoRoot()) if q.IsA(UsdGeom.Mesh) and q.HasRelationship("luxsim:sourcePrim")
                and str(q.GetRelationship("luxsim:sourcePrim").GetTargets()[0]) == "/World/Rug")
    m = UsdGeom.Mesh(prim)
    idx = np.asarray(m.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
    assert len(idx) == 20000
    c = np.asarray(m.GetPointsAttr().Get(), dtype=np.float64)[idx]
    a = 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
    v = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("luxsim:illuminance").Get(), dtype=np.float64)
    mean = float((a * v[idx].mean(axis=1)).sum() / a.sum())
    t = res.patch_table
    ref = float((p.areas_m2[on_rug] * t["illuminance_lux"][on_rug]).sum() / p.areas_m2[on_rug].sum())
    assert mean == pytest.approx(ref, rel=1e-5)


def test_hierarchical_solver_runs_without_clusters():
    """The hierarchical solver's leaf pairs use the patches' corners, so clustering is off for it
    (docs/clustering.md): the fine floor keeps its triangles and the closed-room identity holds."""
    sc, _ = room(20)
    res = luxsim.solve(sc, quality="draft", seed=2, mesh_error=False, solver="hierarchical")
    p = res.internals["patches"]
    assert not p.is_cluster.any() and res.patches["clusters"] == 0
    A, E0, E = p.areas_m2, res.internals["direct_lux"].sum(axis=1), res.internals["irradiance_lux"].sum(axis=1)
    assert np.sum(A * E) == pytest.approx(np.sum(A * E0) / (1 - 0.5), rel=2e-3)
