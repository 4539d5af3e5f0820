"""Real furniture: a desk box standing 1 cm above the floor and a rounded 20 000-triangle desk top.

Both used to stop the solve with ``ValueError: row sums of F must be <= 1`` (the closure
scaling stopped after 200 fixed-point sweeps, 1e-5 .. 1e-4 off, with patch areas spanning four
decades).  Now F must come out physical -- rows <= 1, reciprocal -- and the energy balance, with
the escape counted by rays, must close.
"""

import numpy as np
import pytest
import scipy.sparse as sp

import luxsim
from luxsim.energy import ENERGY_TOLERANCE
from luxsim.scene import Surfaces
from scenes import box_surfaces, grid, rect_emitter, scene


def _merge(*parts: Surfaces) -> Surfaces:
    V, T, M, P, off = [], [], [], [], 0
    for k, s in enumerate(parts):
        V.append(s.vertices_m)
        T.append(s.triangles + off)
        off += len(s.vertices_m)
        M.append(s.material_index)
        P.append(np.full(len(s.triangles), k))
    return Surfaces(np.concatenate(V), np.concatenate(T), np.concatenate(M), np.concatenate(P),
                    [f"/Part{k}" for k in range(len(parts))])


def rounded_slab(centre, size, n: int, exponent: float = 0.15) -> Surfaces:
    """A box with rounded edges: a superellipsoid, n x 2n quads (4 n^2 triangles, slivers at the
    poles and along the rounded edges, areas spanning four decades)."""
    th = np.linspace(0.0, np.pi, n + 1)
    ph = np.linspace(0.0, 2 * np.pi, 2 * n, endpoint=False)
    T_, P_ = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.sin(T_) * np.cos(P_), np.sin(T_) * np.sin(P_), np.cos(T_)], axis=-1)
    V = (np.asarray(centre) + 0.5 * np.asarray(size) * np.sign(unit) * np.abs(unit) ** exponent).reshape(-1, 3)
    m = 2 * n
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, i * m + (j + 1) % m
    c, d = a + m, b + m
    tri = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return Surfaces(V, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Slab"])


@pytest.mark.parametrize("cluster_deg", [0.0, None])  # clustering off (areas over four decades), and on
def test_desk_1cm_above_floor_and_rounded_20k_triangle_desk_solve_physically(cluster_deg):
    desk = box_surfaces((1.2, 0.6, 0.72), origin=(0.4, 0.4, 0.01), inward=False)  # 1 cm gap
    slab = rounded_slab((2.6, 1.8, 0.40), (1.4, 0.7, 0.78), 70)  # 19 600 triangles
    assert slab.n_triangles == 19600
    sc = scene(_merge(box_surfaces((4.0, 3.0, 2.8)), desk, slab),
               [rect_emitter((2.0, 1.5, 2.79), (0.6, 0.6), flux_lm=3000.0)],
               [grid([[1.0, 1.0, 0.8], [3.0, 2.4, 0.8]], [[0, 0, 1]] * 2)])
    res = luxsim.solve(sc, quality="draft", seed=1, direct_points_per_patch=4, mesh_error=False,
                       cluster_max_angle_deg=cluster_deg)
    ff = res.internals["form_factors"]
    A = res.internals["patches"].areas_m2
    F = ff.matrix
    rows = np.asarray(F.sum(axis=1)).ravel()
    AF = sp.diags(A) @ F
    print(f"\n{res.patches['count']} patches, areas {A.min():.1e} .. {A.max():.1e} m^2; "
          f"rows 1 {rows.min() - 1:+.1e} .. {rows.max() - 1:+.1e}; {res.error['form_factor_correction']}; "
          f"energy {res.error['energy_balance']['residual']:+.2e}; E = {res.grids[0].illuminance_lux} lx")
    if cluster_deg == 0.0:
        assert A.max() / A.min() > 1e3
    else:  # clustered (docs/clustering.md): the 19 600 triangles are a few dozen patches
        assert res.patches["count"] < 1000
    assert rows.max() <= 1.0 + 1e-12 and abs(AF - AF.T).max() <= 1e-12 * abs(AF).max()
    assert res.solver["converged"] and np.all(res.grids[0].illuminance_lux > 0)
    eb = res.error["energy_balance"]
    assert abs(eb["residual"]) <= 4 * eb["sigma"] + ENERGY_TOLERANCE
