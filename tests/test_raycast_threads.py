"""Ray casting on both cores: the threaded caster gives bit-identical answers (luxsim.raycast)."""

import numpy as np

import luxsim
from luxsim.raycast import RayCaster, _batches
from scenes import box_surfaces, grid, rect_emitter, scene


def _soup(rng, n=20000):
    c = rng.uniform(-3, 3, (n, 1, 3))
    return c + rng.uniform(-0.1, 0.1, (n, 3, 3))


def test_threaded_queries_equal_single_thread():
    rng = np.random.default_rng(1)
    tri = _soup(rng)
    one, four = RayCaster(tri, threads=1), RayCaster(tri, threads=4)
    assert four.threads == 4 and len(_batches(300_000, 4)) > 4
    o = rng.uniform(-3, 3, (300_000, 3))
    d = rng.normal(size=(300_000, 3))
    t1, d1 = one.intersect(o, d)
    t4, d4 = four.intersect(o, d)
    assert (t1 >= 0).mean() > 0.2 and (t1 < 0).mean() > 0.2  # not vacuous: many hits and misses
    np.testing.assert_array_equal(t1, t4)
    np.testing.assert_array_equal(d1, d4)
    # the triangle-only query (form factors, the gather) hits what the closest-hit query hits
    np.testing.assert_array_equal(one.hit_triangles(o, d), t1)
    np.testing.assert_array_equal(four.hit_triangles(o, d), t1)
    tgt = o + 2.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    b1, b4 = one.occluded(o, tgt), four.occluded(o, tgt)
    assert 0.05 < b1.mean() < 0.95
    np.testing.assert_array_equal(b1, b4)


def test_solve_identical_with_one_and_two_threads(monkeypatch):
    sc = scene(box_surfaces((4.0, 3.0, 2.8)), [rect_emitter((2.0, 1.5, 2.79), (0.6, 0.6), flux_lm=3000.0)],
               [grid([[1.0, 1.0, 0.8], [3.0, 2.0, 0.8]], [[0, 0, 1]] * 2)])
    out = []
    for n in ("1", "2"):
        monkeypatch.setenv("LUXSIM_THREADS", n)
        r = luxsim.solve(sc, quality="draft", seed=5, mesh_error=False)
        out.append((r.grids[0].illuminance_lux, r.internals["radiosity_lm_m2"]))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_unit_directions_are_traced_as_given_and_hit_what_normalised_ones_hit():
    rng = np.random.default_rng(2)
    caster = RayCaster(_soup(rng), threads=2)
    o = rng.uniform(-3, 3, (200_000, 3))
    d = rng.normal(size=(200_000, 3))
    d = (d / np.linalg.norm(d, axis=1, keepdims=True)).astype(np.float32)  # unit to float32 round-off
    t_norm, dist_norm = caster.intersect(o, 3.0 * d)  # normalised by the caster: distances in metres
    t_unit, dist_unit = caster.intersect(o, d, unit_directions=True)
    assert (t_norm >= 0).mean() > 0.2
    same = t_norm == t_unit  # a ray through an edge may pick the other triangle after a 1-ulp change
    assert same.mean() > 0.9999
    hit = same & (t_norm >= 0)
    # float32 tracing: a grazing hit moves by ~1e-5 m when its direction moves by 1 ulp
    np.testing.assert_allclose(dist_unit[hit], dist_norm[hit], rtol=1e-5, atol=1e-4)


def test_resolve_hits_in_float32_picks_the_side_float64_picks():
    """The side of each hit from float32 directions and normals equals the float64 answer for
    every ray that is not within 1e-5 of grazing; misses stay -1 (both code paths: all hit, some miss)."""
    from types import SimpleNamespace

    from luxsim.raycast import resolve_hits
    rng = np.random.default_rng(3)
    n_patch = 500
    nrm = rng.normal(size=(n_patch, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    patches = SimpleNamespace(normals=nrm, back_twin=np.where(rng.random(n_patch) < 0.5, -1, rng.integers(0, n_patch, n_patch)),
                              element_patch=None)
    d64 = rng.normal(size=(100_000, 3))
    d64 /= np.linalg.norm(d64, axis=1, keepdims=True)
    for miss_share in (0.0, 0.3):
        tri = rng.integers(0, n_patch, 100_000)
        tri[rng.random(100_000) < miss_share] = -1
        cos = np.einsum("ij,ij->i", d64, nrm[tri.clip(0)])
        # the definition: a ray arriving against the normal hits the front, else the back twin
        want = np.where(tri < 0, -1, np.where(cos < 0, tri, patches.back_twin[tri.clip(0)]))
        np.testing.assert_array_equal(resolve_hits(patches, tri, d64), want)
        got = resolve_hits(patches, tri, d64.astype(np.float32))
        graze = np.abs(cos) < 1e-5
        assert (want[tri < 0] == -1).all() and (got[tri < 0] == -1).all()
        np.testing.assert_array_equal(got[~graze], want[~graze])
        assert got.dtype == np.int64 and (want[tri >= 0] >= 0).any() and (want[tri >= 0] == -1).any()
