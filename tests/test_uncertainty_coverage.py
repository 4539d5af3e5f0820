"""The reported 95 % intervals are honest: over repeated seeds they cover the reference."""

import numpy as np

import luxsim
from scenes import box_surfaces, grid, rect_emitter, scene


def test_ci95_covers_reference_in_at_least_90_percent_of_sensors():
    """Reference: the same discretisation (draft patch size) with 16x the form-factor and gather
    rays, mean of 2 seeds; so only Monte Carlo error separates the two, which is what ci95_lux
    claims to bound (the discretisation error is a separate, reported estimate)."""
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.3, 3.7, 24), rng.uniform(0.3, 2.7, 24), rng.uniform(0.3, 2.0, 24)])
    nrm = rng.normal(size=(24, 3))
    sc = scene(box_surfaces((4.0, 3.0, 2.8)),
               [rect_emitter((1.2, 1.0, 2.79), (0.6, 0.6), flux_lm=3000), rect_emitter((3.0, 2.0, 2.79), (0.6, 0.6), flux_lm=2000)],
               [grid(pts, nrm)], rho=0.7)
    ref = np.mean([luxsim.solve(sc, quality="draft", seed=1000 + k, rays_per_patch=1024, gather_rays=4096)
                   .grids[0].illuminance_lux for k in range(2)], axis=0)
    covered, total, widths = 0, 0, []
    for seed in range(10):
        g = luxsim.solve(sc, quality="draft", seed=seed).grids[0]
        covered += int(np.sum(np.abs(g.illuminance_lux - ref) <= g.ci95_lux))
        total += len(ref)
        widths.append(np.median(g.ci95_lux / g.illuminance_lux))
    rate = covered / total
    print(f"95 % interval coverage over 10 seeds x 24 sensors: {rate:.1%} (median half-width {np.median(widths):.2%})")
    assert rate >= 0.90


def cornell_coverage(preset: str, seeds) -> tuple[float, float, float]:
    """Share of the 23 Cornell check points whose |luxsim - Mitsuba| <= sqrt(ci95^2 + (1.96
    sigma_Mitsuba)^2), over ``seeds``; also the largest error and the median ci95 (relative)."""
    import json
    from importlib import resources
    root = resources.files("luxsim_validation")
    ref = json.loads(root.joinpath("cornell_box", "reference", "mitsuba_reference.json").read_text())
    E_ref = np.array([p["E_lux"] for p in ref["points"]])
    s_ref = np.array([p["stderr_lux"] for p in ref["points"]])
    inside, errs, widths = [], [], []
    for seed in seeds:
        g = luxsim.solve(str(root.joinpath("scenes", "cornell_box.usda")), quality=preset, seed=seed
                         ).grid("/World/Grids/CheckPoints")
        d = np.abs(g.illuminance_lux - E_ref)
        inside.append(d <= np.hypot(g.ci95_lux, 1.96 * s_ref))
        errs.append(d / E_ref)
        widths.append(g.ci95_lux / E_ref)
    return float(np.mean(inside)), float(np.max(errs)), float(np.median(widths))


def test_ci95_covers_the_cornell_mitsuba_points_at_draft_and_standard():
    """Against an independent reference (Mitsuba 3, 2^22 samples per point): the interval must
    hold the truth at >= 95 % of the points, mesh and band-averaging errors included.  The
    `high` row comes from benchmarks/coverage.py (too slow here): 98.6 % on 2026-12-24 (94.2 %
    with the two-mesh patch-size estimate alone: docs/architecture.md).

    Seeds 0-3: 92 points per preset.  With two seeds (46 points) one draw more or less outside
    moves the share by 2.2 %, and a run whose intervals hold the truth at 95 % has 3 or more of
    46 outside 40 % of the time: when the form-factor and gather rays changed streams
    (2026-12-24, float32 directions), seeds 0-1 at standard went from 45/46 to 43/46 inside,
    while over seeds 0-7 it was 183/184 before and 181/184 after (docs/scale.md)."""
    rows = {q: cornell_coverage(q, range(4)) for q in ("draft", "standard")}
    print("\npreset    coverage  max error  median ci95")
    for q, (cov, err, w) in rows.items():
        print(f"{q:<9} {cov:8.1%}  {err:9.2%}  {w:11.2%}")
    assert all(cov >= 0.95 for cov, _, _ in rows.values()), rows
