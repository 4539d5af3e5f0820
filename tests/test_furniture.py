"""Real furniture: a desk box standing 1 cm above the floor and a rounded 20 000-triangle desk top.

Both used to stop the solve with ``ValueError: row sums of F must be <= 1`` (the closure
scaling stopped after 200 fixed-point sweeps, 1e-5 .. 1e-4 off, with patch areas spanning four
decades).  Now F must come out physical -- rows <= 1, reciprocal -- and the energy balance, with
the escape counted by rays, must close.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

import luxsim
from luxsim.energy import ENERGY_TOLERANCE
from luxsim.scene import Surfaces
from scenes import box_surfaces, grid, rect_emitter, scene, merge_surfaces

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from openplan import rounded_slab as openplan_rounded_slab  # noqa: E402


def rounded_slab(centre, size, n: int) -> Surfaces:
    """A box with rounded edges (the benchmark's superellipsoid, ``benchmarks/openplan.py``):
    n x 2n quads, 4 n^2 triangles, slivers at the poles and along the rounded edges, areas
    spanning four decades."""
    V, tri = openplan_rounded_slab(centre, size, k=n)
    return Surfaces(V, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Slab"])


@pytest.mark.parametrize("cluster_deg", [0.0, None])  # clustering off (areas over four decades), and on
def test_desk_1cm_above_floor_and_rounded_20k_triangle_desk_solve_physically(cluster_deg):
    desk = box_surfaces((1.2, 0.6, 0.72), origin=(0.4, 0.4, 0.01), inward=False)  # 1 cm gap
    slab = rounded_slab((2.6, 1.8, 0.40), (1.4, 0.7, 0.78), 70)  # 19 600 triangles
    assert slab.n_triangles == 19600
    sc = scene(merge_surfaces(box_surfaces((4.0, 3.0, 2.8)), desk, slab),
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
