"""Hierarchical radiosity with clustering (luxsim/hierarchy/, solver "hierarchical").

Closed forms: the CIE 171:2006 5.8 cube (integrating sphere: area-mean indirect illuminance
rho Phi / (S (1 - rho)), exact by flux conservation); agreement with the flat solver within both
intervals; convergence to the flat solution as the oracle tolerance shrinks; the operator's
algebra (transpose, reciprocity, closure) on small scenes; links per patch as the mesh is refined.
"""

from __future__ import annotations

import numpy as np
import pytest

import luxsim
from luxsim.hierarchy import (HierarchicalOperator, build_tree, hierarchy_for_scene, reflected_bound)
from luxsim.pipeline import prepare
from luxsim.radiosity import solve_radiosity
from luxsim.seeds import stage_rng

from scenes import box_surfaces, grid, point_source, rect_emitter, scene

PHI = 10000.0


def _cube(rho, sensors=True):
    pts = [[2, 2, 0.01], [2, 2, 3.99], [0.01, 2, 2], [1, 1, 0.01], [3, 0.7, 0.01], [0.5, 3.5, 0.01]]
    nrm = [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, 1]]
    return scene(box_surfaces((4.0, 4.0, 4.0)), [point_source((2.0, 2.0, 2.0), PHI)],
                 [grid(pts, nrm)] if sensors else [], rho=rho, closed=True)


def _setup(prep):
    p = prep.patches
    rho = prep.spectral.material_rho[p.material_index]
    E0 = prep.patch_direct_lux @ prep.spectral.luminaire_fractions
    return p, rho, E0


@pytest.mark.parametrize("rho", [0.2, 0.5, 0.9])
def test_cie171_5_8_integrating_sphere(rho):
    """CIE 171 5.8 (4 m cube, 10 000 lm isotropic point at the centre, uniform rho): the area-mean
    indirect illuminance is rho Phi_0 / (S (1 - rho)) exactly for any energy-conserving transport,
    Phi_0 = sum A E0 the flux the direct stage delivered (tolerance 1e-6: the balanced, reciprocal
    link operator conserves energy to the solver tolerance); against the nominal rho Phi / (S (1 - rho))
    within the stated error (area mean of the propagated oracle bound) + 0.5 % for the draft
    direct light's patch quadrature (the flat solver's test allows the same 0.5 %)."""
    res = luxsim.solve(_cube(rho), quality="draft", seed=2, solver="hierarchical", tolerance=1e-9, mesh_error=False)
    assert res.solver["method"] == "hierarchical" and res.patches["form_factor_method"] == "hierarchical"
    inc = res.internals["irradiance_lux"].sum(axis=1)
    direct = res.internals["direct_lux"].sum(axis=1)
    A = res.internals["patches"].areas_m2
    S = A.sum()
    avg_ind = float(A @ (inc - direct)) / S
    delivered = rho * float(A @ direct) / (S * (1 - rho))
    nominal = rho * PHI / (96.0 * (1 - rho))
    ff = res.internals["form_factors"]
    _, dE = reflected_bound(ff.matrix, res.internals["rho"], res.internals["radiosity_lm_m2"], A, 1e-9)
    stated = float(A @ dE.sum(axis=1)) / S
    h = res.solver["hierarchy"]
    print(f"rho={rho}: {h['n_links']} links ({h['n_cluster_links']} cluster) for {res.patches['count']} patches; "
          f"avg indirect {avg_ind:.4f} lx, delivered-flux form {delivered:.4f} ({avg_ind / delivered - 1:+.1e}), "
          f"nominal {nominal:.4f} ({avg_ind / nominal - 1:+.2e}), stated error {stated:.3f} lx")
    assert avg_ind == pytest.approx(delivered, rel=1e-6)
    assert abs(avg_ind - nominal) <= stated + 0.005 * nominal


def test_agrees_with_flat_solver_within_both_intervals():
    """CIE 171 5.8 cube at rho = 0.5, six sensors: |E_hier - E_flat| <= ci95_hier + ci95_flat, and
    (measured, to catch a gross regression well inside those intervals) within 3 %."""
    sc = _cube(0.5)
    hier = luxsim.solve(sc, quality="draft", seed=4, solver="hierarchical", mesh_error=False)
    flat = luxsim.solve(sc, quality="draft", seed=4, mesh_error=False)
    Eh, Ef = hier.grids[0].illuminance_lux, flat.grids[0].illuminance_lux
    ch, cf = np.asarray(hier.grids[0].ci95_lux), np.asarray(flat.grids[0].ci95_lux)
    print("hier", np.round(Eh, 2), "+-", np.round(ch, 2))
    print("flat", np.round(Ef, 2), "+-", np.round(cf, 2))
    assert np.all(np.abs(Eh - Ef) <= ch + cf)
    assert np.all(np.abs(Eh / Ef - 1) < 0.03)
    assert np.all(ch > cf)  # the links' stated error is in the hierarchical ci95


def _flat_reference(sc, rays=4096):
    prep = prepare(sc, "draft", seed=2, solver="krylov", rays_per_patch=rays)
    p, rho, E0 = _setup(prep)
    B = solve_radiosity(prep.form_factors.matrix, rho, E0, p.areas_m2, method="krylov", tol=1e-10).radiosity
    return prep, (E0 + prep.form_factors.matrix @ B).sum(axis=1)


def test_refining_epsilon_converges_to_the_flat_solution():
    """Patch irradiance vs a flat solve with 4096 rays per patch (its own noise ~0.3 %): the mean
    and the largest relative error fall as epsilon falls; at epsilon = 0.002 the mean is below
    0.6 % and the largest below 4 %; the range bound covers every patch."""
    sc = _cube(0.5, sensors=False)
    prep, E_ref = _flat_reference(sc)
    p, rho, E0 = _setup(prep)
    A = p.areas_m2
    means, maxes, links = [], [], []
    for eps in (0.05, 0.01, 0.002):
        ff, info = hierarchy_for_scene(p, prep.caster, prep.spectral, prep.patch_direct_lux, True,
                                       stage_rng(2, "hierarchy"), epsilon=eps)
        B = solve_radiosity(ff.matrix, rho, E0, A, method="hierarchical", tol=1e-10).radiosity
        E = (E0 + ff.matrix @ B).sum(axis=1)
        err = np.abs(E / E_ref - 1)
        _, dE = reflected_bound(ff.matrix, rho, B, A, 1e-10, kind="range")
        covered = np.mean(np.abs(E - E_ref) <= dE.sum(axis=1))
        means.append(err.mean())
        maxes.append(err.max())
        links.append(info.n_links)
        print(f"eps {eps}: {info.n_links} links (flat 4096-ray nnz {prep.form_factors.nnz}); mean error "
              f"{err.mean():.2e}, max {err.max():.2e}; range bound covers {covered:.3f}")
        assert covered == 1.0
    assert means[0] > means[1] > means[2] and maxes[0] > maxes[2]
    assert links[0] < links[1] < links[2]
    assert means[2] < 0.006 and maxes[2] < 0.04


def test_operator_algebra_transpose_reciprocity_closure():
    """On a small closed box: F_h^T from rmatvec equals the transpose of F_h (dense, column by
    column), diag(A) F_h is symmetric (reciprocal links), rows sum to 1 (balanced closure), and
    the pull/push of the tree are exact (area-mean of a constant, sum of node masses)."""
    sc = scene(box_surfaces((2.0, 3.0, 2.5)), [rect_emitter((1.0, 1.5, 2.49), (0.5, 0.5))], rho=0.6, closed=True)
    prep = prepare(sc, "draft", seed=1, solver="krylov", patch_edge_m=0.6, min_divisions=1)
    p, rho, E0 = _setup(prep)
    ff, _ = hierarchy_for_scene(p, prep.caster, prep.spectral, prep.patch_direct_lux, True, stage_rng(1, "hierarchy"),
                                epsilon=0.05)
    op = ff.matrix
    N = p.n
    Fd = op @ np.eye(N)
    Ft = op.T @ np.eye(N)
    np.testing.assert_allclose(Ft, Fd.T, rtol=1e-12, atol=1e-15)
    S = p.areas_m2[:, None] * Fd
    np.testing.assert_allclose(S, S.T, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(Fd.sum(axis=1), 1.0, atol=1e-8)
    assert np.abs(np.diag(Fd)).max() < 1e-12  # 0 up to the prefix sums' rounding
    tree = build_tree(p)
    np.testing.assert_allclose(tree.node_mean(np.full((N, 1), 3.0)), 3.0)
    np.testing.assert_allclose(tree.area_m2, tree.node_sum(p.areas_m2[:, None])[:, 0])
    assert tree.n_nodes == 2 * N - 1 and sorted(tree.order.tolist()) == list(range(N))


def test_links_per_patch_stay_bounded_as_the_mesh_is_refined():
    """Links grow about linearly in the patch count: from 0.5 m to 0.25 m patches (4x the patches)
    the links grow by less than 6x at a fixed epsilon (all pairs: 16x)."""
    sc = _cube(0.5, sensors=False)
    rows = []
    for edge in (0.5, 0.25):
        prep = prepare(sc, "draft", seed=2, solver="krylov", patch_edge_m=edge, rays_per_patch=8)
        ff, info = hierarchy_for_scene(prep.patches, prep.caster, prep.spectral, prep.patch_direct_lux, True,
                                       stage_rng(2, "hierarchy"), epsilon=0.01)
        rows.append((prep.patches.n, info.n_links, ff.matrix.memory_bytes))
        print(f"edge {edge} m: {prep.patches.n} patches, {info.n_links} links ({info.n_links / prep.patches.n:.1f} "
              f"per patch), operator {ff.matrix.memory_bytes / 1e6:.2f} MB")
    (n1, l1, _), (n2, l2, _) = rows
    assert n2 >= 3.5 * n1
    assert l2 / l1 < 6.0


def test_occluded_room_agrees_with_flat_and_cuts_links_at_shadows():
    """A closed 4 x 3 x 2.5 m room split by a free-standing double-sided partition, lit by a
    ceiling panel: sensors on the floor agree with the flat solver within both ci95; some links
    had undecided visibility (their shadow rays disagreed) and carry the range bound."""
    from luxsim.scene import Surfaces

    room = box_surfaces((4.0, 3.0, 2.5))
    v = np.array([[2.0, 0.5, 0.0], [2.0, 2.5, 0.0], [2.0, 2.5, 1.5], [2.0, 0.5, 1.5]])
    nv = len(room.vertices_m)
    tris = np.concatenate([room.triangles, np.array([[0, 1, 2], [0, 2, 3]]) + nv])
    two = np.concatenate([np.zeros(len(room.triangles), bool), np.ones(2, bool)])
    surf = Surfaces(np.concatenate([room.vertices_m, v]), tris, np.zeros(len(tris), int),
                    np.concatenate([room.prim_index, [1, 1]]), ["/Box", "/Partition"], two_sided=two)
    pts = [[x, 1.5, 0.01] for x in (0.5, 1.5, 2.5, 3.5)]
    sc = scene(surf, [rect_emitter((1.0, 1.5, 2.49), (0.6, 0.6))], [grid(pts, [[0, 0, 1]] * 4)], rho=0.5, closed=True)
    hier = luxsim.solve(sc, quality="draft", seed=3, solver="hierarchical", mesh_error=False)
    flat = luxsim.solve(sc, quality="draft", seed=3, mesh_error=False)
    Eh, Ef = hier.grids[0].illuminance_lux, flat.grids[0].illuminance_lux
    ch, cf = np.asarray(hier.grids[0].ci95_lux), np.asarray(flat.grids[0].ci95_lux)
    links = hier.internals["form_factors"].matrix.links
    print("hier", np.round(Eh, 2), "+-", np.round(ch, 2), "| flat", np.round(Ef, 2), "+-", np.round(cf, 2),
          f"| undecided links {int(links.partial.sum())} of {links.n}")
    assert np.all(np.abs(Eh - Ef) <= ch + cf)
    assert links.partial.any()


def test_bad_inputs():
    """Unknown solver names are an InputError naming --solver; a hierarchical operator refuses
    matrix methods; epsilon must be positive."""
    from luxsim.errors import InputError

    with pytest.raises(InputError, match="--solver"):
        luxsim.solve(_cube(0.5), quality="draft", solver="hierarchal", mesh_error=False)
    sc = _cube(0.5, sensors=False)
    prep = prepare(sc, "draft", seed=2, solver="hierarchical", patch_edge_m=1.0, min_divisions=1)
    assert isinstance(prep.form_factors.matrix, HierarchicalOperator)
    p, rho, E0 = _setup(prep)
    with pytest.raises(ValueError, match="hierarchical"):
        solve_radiosity(prep.form_factors.matrix, rho, E0, p.areas_m2, method="krylov")
    with pytest.raises(ValueError, match="epsilon"):
        hierarchy_for_scene(p, prep.caster, prep.spectral, prep.patch_direct_lux, True, stage_rng(2, "hierarchy"),
                            epsilon=0.0)
