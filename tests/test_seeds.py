"""A random stream per stage (luxsim.seeds): changing one stage's effort leaves the others' samples alone."""

import numpy as np
import pytest

import luxsim
from luxsim.seeds import STAGES, require_rng, stage_rng
from scenes import box_surfaces, grid, rect_emitter, scene


def _room():
    pts = [[x, y, 0.8] for x in (0.7, 1.5, 2.3) for y in (0.7, 1.5, 2.3)]
    return scene(box_surfaces((3.0, 3.0, 2.5)),
                 [rect_emitter((1.5, 1.5, 2.49), (0.6, 0.6), flux_lm=2000.0)],
                 [grid(pts, [[0, 0, 1]] * len(pts))], rho=0.6)


def _prep(**knobs):
    knobs.setdefault("gather_ray_share", 0)  # the gather's rays exactly as asked (not raised by the counts)
    return luxsim.prepare(_room(), quality="draft", seed=11, **knobs)


def _same_matrix(a, b) -> bool:
    return a.shape == b.shape and (a != b).nnz == 0


def test_more_gather_rays_leave_form_factors_and_direct_light_bit_identical():
    a, b = _prep(gather_rays=256), _prep(gather_rays=1024)
    assert _same_matrix(a.form_factors.matrix, b.form_factors.matrix)
    assert np.array_equal(a.patch_direct_lux, b.patch_direct_lux)
    assert np.array_equal(a.sensor_direct_lux, b.sensor_direct_lux)
    assert a.gather_hits.shape != b.gather_hits.shape


def test_more_form_factor_rays_leave_gather_and_direct_light_bit_identical():
    a, b = _prep(rays_per_patch=64), _prep(rays_per_patch=128)
    assert not _same_matrix(a.form_factors.matrix, b.form_factors.matrix)
    assert np.array_equal(a.gather_hits, b.gather_hits)
    assert np.array_equal(a.patch_direct_lux, b.patch_direct_lux)
    assert np.array_equal(a.sensor_direct_lux, b.sensor_direct_lux)


def test_more_sensor_shadow_rays_leave_form_factors_and_gather_bit_identical():
    """The sensors' direct light is sampled *before* the form factors in the data flow: with one
    shared generator (the old design) this is the check that fails."""
    a, b = _prep(sensor_shadow_rays=16), _prep(sensor_shadow_rays=64)
    assert _same_matrix(a.form_factors.matrix, b.form_factors.matrix)
    assert np.array_equal(a.gather_hits, b.gather_hits)


def test_stage_streams_are_distinct_reproducible_and_named():
    draws = {s: stage_rng(3, s).random(4) for s in STAGES}
    assert len({tuple(v) for v in draws.values()}) == len(STAGES)
    assert np.array_equal(stage_rng(3, "gather").random(4), draws["gather"])
    assert not np.array_equal(stage_rng(4, "gather").random(4), draws["gather"])
    with pytest.raises(KeyError):
        stage_rng(3, "gathre")
    with pytest.raises(TypeError):
        require_rng(None, "a test")
