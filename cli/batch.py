"""``luxsim batch STAGES... --out DIR``: many stages, on a Dask cluster or serially.

Exit status: 0 every stage solved; 2 some stage had bad input; 1 some stage failed otherwise.
A failing stage is reported (on stderr and in ``DIR/batch.json``) and does not stop the others.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``batch`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("batch", help="solve many stages (rooms, shots, design options) on Dask or serially")
    p.add_argument("stages", nargs="+", help="USD stages")
    p.add_argument("--out", required=True, help="batch output folder: one sub-folder per stage + batch.json")
    p.add_argument("--quality", default="standard", help="draft | standard | high | reference (every stage)")
    p.add_argument("--seed", type=int, default=0, help="random seed, the same for every stage (default 0)")
    p.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://host:8786); default a LocalCluster")
    p.add_argument("--workers", type=int, default=2, help="LocalCluster workers (default 2)")
    p.add_argument("--serial", action="store_true", help="no Dask: one stage after another in this process")
    p.add_argument("--no-mesh-error", action="store_false", dest="mesh_error",
                   help="skip the coarser second solve (patch-size error left out of ci95)")
    p.add_argument("--texture-lookup", default="prim", choices=("prim", "patch"), dest="texture_lookup",
                   help="textured diffuse colours as each prim's mean (prim, default) or per patch (patch)")
    return p


def run(args) -> int:
    """Run ``luxsim batch``; returns the batch's exit status."""
    from luxsim.batch import run_batch
    from luxsim.errors import InputError

    from .outdir import check_output_dir

    check_output_dir(args.out)
    if args.seed < 0:
        raise InputError("--seed", f"must be >= 0, got {args.seed}")
    if args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    n = len(args.stages)
    done = [0]

    def on_done(rec: dict) -> None:
        done[0] += 1
        line = f"[{done[0]}/{n}] {rec['status']:<9s} {rec['scene']}"
        if rec["error"]:
            line += f": {rec['error']}"
        print(line, file=sys.stderr if rec["error"] else sys.stdout, flush=True)

    rep = run_batch(args.stages, args.out, quality=args.quality, seed=args.seed, scheduler=args.scheduler,
                    serial=args.serial, n_workers=args.workers, options={"mesh_error": args.mesh_error,
                                                                 "texture_lookup": args.texture_lookup},
                    on_done=on_done)
    c = rep["counts"]
    print(f"batch: {c['ok']} solved, {c['bad input']} bad input, {c['failed']} failed of {n} stages "
          f"on {rep['executor']['scheduler']} in {rep['time_s']:.1f} s; wrote {args.out}/batch.json")
    head = f"{'stage':<28s} {'grid':<30s} {'E_avg/lx':>9s} {'E_min/lx':>9s} {'U0':>6s}"
    print(head)
    print("-" * len(head))
    for rec in rep["stages"]:
        for g in rec["grids"]:
            s = g["stats"]
            u0 = f"{s['U0']:.3f}" if s["U0"] is not None else "  -  "
            print(f"{rec['out_dir'].rsplit('/', 1)[-1]:<28s} {g['path']:<30s} {s['E_avg_lux']:>9.1f} "
                  f"{s['E_min_lux']:>9.1f} {u0:>6s}")
    return rep["exit_status"]
