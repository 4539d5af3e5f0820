"""Direct light in blocks of at most PAIR_BLOCK (receiver, luminaire) pairs (luxsim.transport.direct).

The patches' direct light and the adaptive-subdivision probes reduce their (receiver, luminaire)
arrays (to patch means, to sums over the luminaires), so they are evaluated in blocks of
receivers and the dense arrays stay bounded.  With exact direct light (no occluders: every
shadow ray is visible, so the values use no random numbers) the blocked solve must equal the
unblocked one bit for bit -- values, intervals, the culling's bounds -- whatever the blocks.
"""

import numpy as np
import pytest

import luxsim
import luxsim.pipeline as pipeline
import luxsim.transport.patch_direct as patch_direct
from luxsim.quality import get_quality
from scenes import box_surfaces, clustered_floor_under_points, grid, rect_emitter, scene


def _empty_room():
    """A 12 m x 6 m room with six ceiling panels and nothing in it: every shadow ray is visible."""
    lums = [rect_emitter((2.0 * k + 1.0, 3.0, 2.79), (0.6, 0.6), flux_lm=3600.0, path=f"/R{k}") for k in range(6)]
    pts = [[x, y, 0.8] for x in np.linspace(0.5, 11.5, 12) for y in (1.5, 3.0, 4.5)]
    return scene(box_surfaces((12.0, 6.0, 2.8)), lums, [grid(pts, [[0, 0, 1]] * len(pts))], rho=0.5)


def _counting(f, log: list):
    """``f`` that appends the number of receivers of each call to ``log``."""
    def counted(points, *a, **k):
        log.append(len(points))
        return f(points, *a, **k)
    return counted


@pytest.mark.parametrize("case, kw", [
    ("floor", dict(quality="standard", patch_edge_m=1.0)),  # clusters, 4+ points each, probes
    ("room", dict(quality="standard")),                      # plain patches, 4 points each, probes
    ("room", dict(quality="draft")),                         # centroids, roulette
])
def test_blocked_direct_light_equals_one_block(monkeypatch, case, kw):
    sc = clustered_floor_under_points() if case == "floor" else _empty_room()
    kw = dict(kw, seed=3, mesh_error=False, light_cull=1e-2)
    probed = []  # each solve's probe values (the adaptive subdivision's direct light)
    subdivide = pipeline.adaptive_subdivision

    def recording(scene_, patches, probe, *a, **k):
        def recorded(*pa, **pk):
            v = probe(*pa, **pk)
            probed[-1].append(v)
            return v
        return subdivide(scene_, patches, recorded, *a, **k)

    monkeypatch.setattr(pipeline, "adaptive_subdivision", recording)
    probed.append([])
    one = luxsim.solve(sc, **kw)
    calls, probes = [], []  # receivers per direct-light call: the patches', the pipeline's (probes, sensors)
    monkeypatch.setattr(patch_direct, "direct_illuminance", _counting(patch_direct.direct_illuminance, calls))
    monkeypatch.setattr(pipeline, "direct_illuminance", _counting(pipeline.direct_illuminance, probes))
    k = get_quality(kw["quality"]).direct_points_per_patch
    block = one.patches["count"] * k * len(sc.luminaires) // 6  # about six blocks of the patches' points
    monkeypatch.setattr(patch_direct, "PAIR_BLOCK", block)
    monkeypatch.setattr(pipeline, "PAIR_BLOCK", block)
    probed.append([])
    blocked = luxsim.solve(sc, **kw)
    assert len(probed[0]) == len(probed[1])
    for a, b in zip(*probed):
        np.testing.assert_array_equal(b, a)
    assert len(calls) > 4  # the patches' points went in blocks
    if case == "room" and kw["quality"] == "standard":
        assert len(probes) > 4  # and so did the subdivision's probes (beside the sensors' one call)
    assert blocked.patches["count"] == one.patches["count"]
    np.testing.assert_array_equal(blocked.internals["direct_lux"], one.internals["direct_lux"])
    for g1, g2 in zip(one.grids, blocked.grids):
        np.testing.assert_array_equal(g2.illuminance_lux, g1.illuminance_lux)
        np.testing.assert_array_equal(g2.ci95_lux, g1.ci95_lux)
        np.testing.assert_array_equal(g2.extra["ci95_culling_lux"], g1.extra["ci95_culling_lux"])
    assert blocked.patches["light_culling"] == one.patches["light_culling"]
