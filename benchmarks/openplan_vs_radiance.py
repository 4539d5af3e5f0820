"""The open-plan office against Radiance: is every work-plane sensor's error inside its ci95?

Issue 10 asks, at scale, for "every work-plane sensor's error (vs the same scene at reference or
a brute-force run on a subset) inside its ci95".  This benchmark builds the issue's open-plan
office (``benchmarks/openplan.py``: n x n bays, two 3600 lm panels each, desks and partitions),
exports it once with :func:`luxsim.export.export_radiance` (the same triangles, reflectances,
luminaires and sensors for both codes), and runs Radiance's ``rtrace`` at its most accurate
setting on a subset of the work-plane sensors: every ``--every``-th one of the row-major grid
(a stride that does not divide the row length, 12 n sensors, so the subset runs diagonally over
desks, partitions and open floor).  luxsim solves the whole floor as ``luxsim solve`` does
(mesh-error companions included, seed 1) for each preset.

Printed per preset: wall time, max / mean |E / E_ref - 1| over the subset, the share of subset
sensors with |E - E_ref| <= ci95 (luxsim's own interval), the largest |E - E_ref| / ci95, the
direct part's difference from Radiance ``-ab 0`` relative to the sensor's total E (the direct part
alone can be a fraction of a lux behind a partition) and the median and widest relative ci95.  The Radiance reference has
noise of its own: it runs twice (``--reference-runs``; ``rtrace -n 2`` is not repeatable), prints
the two runs' difference next to luxsim's intervals, and the mean of both is the reference.

Usage::

    python benchmarks/openplan_vs_radiance.py --n 2 --every 7       # about 7 min
    python benchmarks/openplan_vs_radiance.py --n 4 --every 23

Needs Radiance (``pip install -e '.[bench]'``: pyradiance).  Results: docs/scale.md, "Against
Radiance".
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import luxsim  # noqa: E402
from luxsim.export.radiance import DIRECT_OPTIONS, export_radiance, run_radiance  # noqa: E402
from luxsim.quality import get_quality  # noqa: E402
from openplan import build_openplan  # noqa: E402
from vs_radiance import coverage, errors  # noqa: E402

#: Radiance at -ad 2048 (vs_radiance.py's reference) was too noisy here: on n = 2 it put 6 of 83
#: sensors outside luxsim standard's ci95 (max 1.65 ci95) that the mean of two -ad 8192 runs
#: (0.24 % max apart) puts inside (max 0.69 ci95): the reference's noise must be well below the
#: intervals it checks.
RADIANCE_REFERENCE = "-aa 0 -ad 8192 -ab 300 -lw 1e-8 -lr 0"


def subset_sensors(export, every: int) -> np.ndarray:
    """Keep every ``every``-th line of the export's ``sensors.pts`` (the whole file is kept as
    ``sensors_all.pts``); returns the kept indices into the full grid."""
    pts_file = Path(export.files["sensors"])
    full = pts_file.with_name("sensors_all.pts")
    if not full.exists():
        full.write_text(pts_file.read_text())
    lines = full.read_text().splitlines()
    idx = np.arange(0, len(lines), every)
    pts_file.write_text("".join(lines[i] + "\n" for i in idx))
    return idx


def plot(rows: list[dict], ref: np.ndarray, n: int, path: Path) -> str:
    """Per preset, each subset sensor's |E / E_ref - 1| against its relative ci95 (log-log, with
    the line error = ci95: a sensor above it is outside its interval, drawn ringed); one PNG."""
    from luxsim.plot_png import ChartPoint, loglog_chart, write_png
    charts = []
    for w in rows:
        E, ci = np.asarray(w["E_lux"]), np.asarray(w["ci95_lux"])
        err = np.maximum(np.abs(E / ref - 1.0), 1e-6)
        pts = [ChartPoint(c, e, "", marked=e > c) for c, e in zip(ci / E, err)]
        charts.append(loglog_chart(
            pts, title=f"open plan n = {n}, {w['preset']}: error vs Radiance against ci95 ({len(E)} sensors)",
            xlabel="ci95 / E (luxsim)", ylabel="|E / E_Radiance - 1|", diagonal_label="error = ci95",
            note=f"{w['coverage']:.1%} inside their ci95 (ringed: outside); Radiance: mean of its reference runs",
            x_format=lambda v: f"{v:.2%}", y_format=lambda v: f"{v:.3%}", height=460))
    write_png(path, np.concatenate(charts, axis=0))
    return f"wrote {path}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2, help="bays per side (default 2: 144 m2, 8 luminaires)")
    ap.add_argument("--every", type=int, default=7, help="every k-th work-plane sensor for Radiance (default 7)")
    ap.add_argument("--presets", default="draft,standard", help="luxsim presets, comma-separated")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--radiance-reference", default=RADIANCE_REFERENCE)
    ap.add_argument("--reference-runs", type=int, default=2,
                    help="Radiance reference runs, averaged; with 2 or more, the first two runs' spread is printed (default 2)")
    ap.add_argument("--procs", type=int, default=2, help="rtrace processes (-n)")
    ap.add_argument("--out", default=None, help="folder for the stage, the export and openplan_vs_radiance.json")
    args = ap.parse_args(argv)
    for flag, value in (("--n", args.n), ("--every", args.every), ("--reference-runs", args.reference_runs),
                        ("--procs", args.procs)):
        if value < 1:
            ap.error(f"{flag} must be an integer >= 1, got {value}")  # exit status 2
    presets = [p.strip() for p in args.presets.split(",") if p.strip()]
    for preset in presets:  # before the long Radiance runs
        get_quality(preset)
    out = Path(args.out or tempfile.mkdtemp(prefix="openplan-vs-radiance-"))
    out.mkdir(parents=True, exist_ok=True)
    log = lambda s: print(s, flush=True)  # noqa: E731

    stage = build_openplan(args.n, out / f"openplan_{args.n}.usda")
    scene = luxsim.read_stage(stage)
    exp = export_radiance(scene, out / "radiance")
    idx = subset_sensors(exp, args.every)
    log(f"open plan n = {args.n}: {len(scene.luminaires)} luminaires, {exp.n_polygons} polygons, "
        f"{exp.n_sensors} work-plane sensors, {len(idx)} of them (every {args.every}-th) for Radiance")

    t0 = time.perf_counter()
    rad_direct = run_radiance(exp, rtrace_options=f"-ab 0 {DIRECT_OPTIONS}", processes=args.procs)
    log(f"Radiance direct (-ab 0): {time.perf_counter() - t0:.1f} s")
    refs, ref_walls = [], []
    for _ in range(args.reference_runs):
        t0 = time.perf_counter()
        refs.append(run_radiance(exp, rtrace_options=f"{args.radiance_reference} {DIRECT_OPTIONS}",
                                 processes=args.procs))
        ref_walls.append(time.perf_counter() - t0)
        log(f"Radiance reference {args.radiance_reference}: {ref_walls[-1]:.1f} s")
    ref = np.mean(refs, axis=0)
    ref_noise = errors(refs[0], refs[1]) if len(refs) > 1 else None
    if ref_noise is not None:
        log(f"Radiance reference, run 1 vs run 2: max {ref_noise[0]:.3%}, mean {ref_noise[1]:.3%}")

    rows = []
    for preset in presets:
        t0 = time.perf_counter()
        r = luxsim.solve(stage, quality=preset, seed=args.seed)
        wall = time.perf_counter() - t0
        g = r.grids[0]
        E, Ed, ci = g.illuminance_lux[idx], g.direct_lux[idx], g.ci95_lux[idx]
        err = errors(E, ref)
        row = {"preset": preset, "wall_s": wall, "patches": r.patches["count"], "max_err": err[0],
               "mean_err": err[1], "coverage": coverage(E, ci, ref),
               "max_err_over_ci95": float(np.max(np.abs(E - ref) / ci)),
               "direct_vs_radiance": errors(Ed, rad_direct),
               "direct_diff_over_E": (float(np.max(np.abs(Ed - rad_direct) / E)), float(np.mean(np.abs(Ed - rad_direct) / E))),
               "ci95_rel_max": float(np.max(ci / E)),
               "ci95_rel_median": float(np.median(ci / E)), "E_lux": E.tolist(), "E_direct_lux": Ed.tolist(),
               "ci95_lux": ci.tolist()}
        if ref_noise is not None:  # the reference's own spread against the intervals
            row["reference_spread_over_ci95_max"] = float(np.max(np.abs(refs[0] - refs[1]) / ci))
        rows.append(row)
        log(f"luxsim {preset}: {wall:.1f} s, {row['patches']} patches")

    log("\n| preset | wall s | patches | max / mean err vs Radiance | sensors inside ci95 | max abs err / ci95 "
        "| direct minus Radiance -ab 0, over E: max / mean | ci95 / E: median, max |")
    log("|---|---|---|---|---|---|---|---|")
    for w in rows:
        d = w["direct_diff_over_E"]
        log(f"| {w['preset']} | {w['wall_s']:.1f} | {w['patches']} | {w['max_err']:.2%} / {w['mean_err']:.2%} "
            f"| {w['coverage']:.1%} | {w['max_err_over_ci95']:.2f} | {d[0]:.3%} / {d[1]:.3%} "
            f"| {w['ci95_rel_median']:.2%}, {w['ci95_rel_max']:.2%} |")
    log(f"({len(idx)} sensors; Radiance reference {args.radiance_reference} {DIRECT_OPTIONS}, "
        f"{args.reference_runs} run(s), {np.median(ref_walls):.1f} s each)")
    (out / "openplan_vs_radiance.json").write_text(json.dumps({
        "n": args.n, "every": args.every, "sensor_indices": idx.tolist(), "radiance_reference": args.radiance_reference,
        "reference_runs": [x.tolist() for x in refs], "reference_walls_s": ref_walls,
        "radiance_direct_lux": rad_direct.tolist(), "reference_run_spread": ref_noise, "rows": rows}, indent=1))
    log(f"wrote {out / 'openplan_vs_radiance.json'}")
    log(plot(rows, ref, args.n, out / "openplan_vs_radiance.png"))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except luxsim.InputError as err:  # no Radiance, an unknown preset: one line, exit status 2
        print(f"openplan_vs_radiance.py: error: {err}", file=sys.stderr)
        sys.exit(2)
