"""How many final-gather rays a sensor gets (luxsim.gather.gather_rays_for) and what they buy.

A small grid pays next to nothing for more gather rays while their noise is most of its interval,
so a preset's rays are multiplied by 4 or 16 while the gather's rays in all stay within
``gather_ray_share`` x the form-factor stage's rays.  Checked: the rule on the counts of the
office (55 sensors), the CIE 5.8 cube (100) and the n = 16 open plan (36 864 sensors); in a solve,
that the rays are cast, recorded, and that the gather's part of ci95 shrinks as 1/sqrt(rays) while
the result stays inside the combined interval of the unraised one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import luxsim
from luxsim.gather import GATHER_MAX_FACTOR, gather_rays_for

OFFICE = Path(luxsim.__file__).parent / "examples" / "office.usda"


@pytest.mark.parametrize("rays, sensors, ff_rays, share, want", [
    (1024, 55, 3855 * 256, 1.0, 16 * 1024),     # office at standard: 0.9 M gather rays <= 0.99 M
    (1024, 100, 3072 * 256, 1.0, 4 * 1024),     # cube at standard: x16 would be 1.6 M > 0.79 M
    (256, 36864, 206848 * 64, 1.0, 256),        # n = 16 open plan at draft: x4 would be 38 M > 13 M
    (1024, 55, 3855 * 256, 0.0, 1024),          # share 0: exactly as asked
    (1024, 0, 3855 * 256, 1.0, 1024),           # no sensors
    (1024, 1, 1e12, 1.0, GATHER_MAX_FACTOR * 1024),  # never more than x16
])
def test_the_rule_on_known_counts(rays, sensors, ff_rays, share, want):
    assert gather_rays_for(rays, sensors, ff_rays, share) == want


def test_the_gather_stays_within_its_share():
    rng = np.random.default_rng(0)
    for _ in range(500):
        rays, S = int(4 ** rng.integers(1, 7)), int(rng.integers(1, 50_000))
        ff, share = float(rng.uniform(1e3, 1e9)), float(rng.uniform(0.1, 4))
        got = gather_rays_for(rays, S, ff, share)
        factor = got // rays
        assert got % rays == 0 and factor in (1, 4, 16)
        assert factor == 1 or S * got <= share * ff  # raised only within the share
        assert factor == GATHER_MAX_FACTOR or S * got * 4 > share * ff  # and as far as it allows


def test_a_small_grid_casts_more_rays_and_its_gather_noise_shrinks():
    """The office at draft (55 sensors, 920 patches x 64 rays): the rule gives x4.  The gather's
    ci95 part shrinks as 1/sqrt(4) (0.35..0.7 allowed), the direct light is bit-identical, and every
    sensor's illuminance stays within the combined ci95 of the two runs."""
    a = luxsim.solve(OFFICE, quality="draft", seed=5, gather_ray_share=0, mesh_error=False)
    b = luxsim.solve(OFFICE, quality="draft", seed=5, mesh_error=False)
    assert a.quality["gather_rays"] == a.quality["gather_rays_requested"] == 256
    factor = b.quality["gather_rays"] // b.quality["gather_rays_requested"]
    n_ff = b.patches["count"] * b.quality["rays_per_patch"]
    assert factor == gather_rays_for(256, len(b.grids[0].illuminance_lux), n_ff, 1.0) // 256 == 4
    ga, gb = a.grids[0], b.grids[0]
    assert np.array_equal(ga.direct_lux, gb.direct_lux)
    ratio = np.median(np.asarray(gb.extra["ci95_gather_lux"]) / np.asarray(ga.extra["ci95_gather_lux"]))
    print(f"gather ci95 ratio at x{factor}: {ratio:.3f} (1/sqrt(factor) = {factor ** -0.5:.3f})")
    assert 0.35 <= ratio <= 0.7
    z = np.abs(ga.illuminance_lux - gb.illuminance_lux) / np.hypot(ga.ci95_lux, gb.ci95_lux)
    assert z.max() <= 1.0, z.max()


def test_target_error_starts_from_the_presets_gather_rays():
    """Under --target-error the refinement's cost weighting decides the gather rays, so its first
    step casts the preset's number (256 at draft), not the small-grid rule's x4."""
    res = luxsim.solve(OFFICE, quality="draft", seed=5, target_error=0.2, mesh_error=False)
    first = res.target["steps"][0]["quality"]
    assert first["gather_rays"] == 256 and first["gather_ray_share"] == 0.0
    forced = luxsim.solve(OFFICE, quality="draft", seed=5, target_error=0.2, mesh_error=False, gather_ray_share=1.0)
    assert forced.target["steps"][0]["quality"]["gather_rays"] == 1024

