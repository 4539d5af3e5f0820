"""CIE 171 5.8 cube, every floor sensor at ``standard`` against Radiance, at several reflectances.

    python benchmarks/cube_points.py --rhos 0.5,0.9,0.95

The closed 4 m cube of :func:`scenes.closed_cube` (a 10 000 lm isotropic point at the centre, 10 x 10
floor sensors), exported for Radiance (``luxsim export radiance``); Radiance's reference
(``-aa 0 -ad 2048 -ab 300 -lw 1e-8 -lr 0`` with exact direct light, symmetrised over the floor's 8
symmetries as ``vs_radiance.py`` does) against luxsim at ``standard`` (seed 1, with its mesh-error
companions).  Prints per reflectance the largest and mean |E / E_ref - 1|, the share of sensors
inside luxsim's ci95, the closed-form average indirect rho Phi / (S (1 - rho)) against both codes'
floor means, and the wall times.  Only the accuracy is the point here: use ``vs_radiance.py`` for
timings.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import luxsim  # noqa: E402
from luxsim.export.radiance import DIRECT_OPTIONS, export_radiance, run_radiance  # noqa: E402
from scenes import closed_cube  # noqa: E402
from vs_radiance import CUBE_M, FLUX_LM, RADIANCE_REFERENCE, cube_direct, symmetrise_floor  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rhos", default="0.5,0.9,0.95")
    ap.add_argument("--quality", default="standard")
    ap.add_argument("--procs", type=int, default=2)
    ap.add_argument("--radiance-options", default=RADIANCE_REFERENCE,
                    help=f"rtrace options of the reference (default {RADIANCE_REFERENCE!r}); at rho = 0.5 "
                         f"fewer bounces and more divisions, e.g. '-aa 0 -ad 16384 -ab 60 -lw 1e-9 -lr 0'")
    ap.add_argument("--seeds", default="1", help="luxsim seeds, comma-separated (a row each)")
    args = ap.parse_args(argv)
    out = Path(tempfile.mkdtemp(prefix="cube-points-"))
    print(f"reference: rtrace {args.radiance_options} (symmetrised over the floor's 8 symmetries)")
    print("| rho | seed | max err (sensor, its ci95) | mean err | inside ci95 | closed-form indirect: luxsim / Radiance floor mean | luxsim s | Radiance s |")
    print("|---|---|---|---|---|---|---|---|")
    for rho in [float(x) for x in args.rhos.split(",")]:
        scene = closed_cube(rho, n_side=10)
        exp = export_radiance(scene, out / f"cube_{rho}")
        t0 = time.perf_counter()
        ref = symmetrise_floor(run_radiance(exp, rtrace_options=f"{args.radiance_options} {DIRECT_OPTIONS}",
                                            processes=args.procs), 10)
        t_rad = time.perf_counter() - t0
        for seed in [int(x) for x in args.seeds.split(",")]:
            t0 = time.perf_counter()
            r = luxsim.solve(scene, quality=args.quality, seed=seed)
            t_lux = time.perf_counter() - t0
            g = r.grids[0]
            E, ci = g.illuminance_lux, g.ci95_lux
            rel = np.abs(E / ref - 1)
            worst = int(np.argmax(rel))
            pts = g.points_m
            closed = rho * FLUX_LM / (6 * CUBE_M ** 2 * (1 - rho))
            direct = cube_direct(pts)
            cf_l, cf_r = np.mean(E - direct) / closed - 1, np.mean(ref - direct) / closed - 1
            print(f"| {rho} | {seed} | {rel.max():.3%} ([{worst}], {ci[worst] / E[worst]:.3%}) | {rel.mean():.3%} | "
                  f"{np.mean(np.abs(E - ref) <= ci):.0%} | {cf_l:+.3%} / {cf_r:+.3%} | {t_lux:.1f} | {t_rad:.1f} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
