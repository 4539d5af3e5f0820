"""``luxsim tradeoff SCENE``: error vs time vs memory of the quality presets on your own scene.

Runs each preset in its own process, compares it with a run of the reference preset (another
seed), prints the table and the cheapest preset within ``--tolerance``, and writes
``tradeoff.json`` and ``tradeoff.png`` (see :mod:`luxsim.tradeoff`).

Exit status: 0 done (whether or not a preset meets the tolerance), 2 bad input (one line naming
the file or flag).
"""

from __future__ import annotations

import argparse

from .solve_args import _relative

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``tradeoff`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("tradeoff", help="run the quality presets on a scene and recommend the cheapest one "
                                        "whose error (vs the most accurate run) is within a tolerance")
    p.add_argument("scene", help="USD stage (.usda/.usdc/.usdz)")
    p.add_argument("--tolerance", type=_relative, default=0.01,
                   help="largest acceptable relative error at any sensor, e.g. 0.01 or 1%% (default 1 %%)")
    p.add_argument("--out", default="tradeoff-out", help="output folder for tradeoff.json and tradeoff.png "
                                                         "(default: tradeoff-out/)")
    p.add_argument("--presets", default="draft,standard,high",
                   help="presets to compare, comma-separated (default draft,standard,high)")
    p.add_argument("--reference", default="high",
                   help="preset of the reference run, made with another seed (default high)")
    p.add_argument("--runs", type=int, default=1, help="runs per preset: median time, median error (default 1)")
    p.add_argument("--seed", type=int, default=0, help="first seed of the compared runs (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="print one progress line per stage even when not on a terminal")
    return p


def run(args) -> int:
    """Run ``luxsim tradeoff`` with parsed arguments; returns the exit status (0)."""
    from pathlib import Path

    from luxsim.tradeoff import FLOOR_REL, check_inputs, run_tradeoff

    from .outdir import check_output_dir
    from .progress import StageProgress

    check_inputs(args.scene, args.presets, args.reference, args.tolerance, args.runs, args.seed)
    from luxsim.tradeoff import LEGACY, MANIFEST
    check_output_dir(args.out, replaceable=True, manifest=MANIFEST, legacy=LEGACY)
    out = Path(args.out)
    bar = StageProgress(enabled=not args.quiet, log_stages=args.progress)
    try:
        res = run_tradeoff(args.scene, presets=args.presets, reference=args.reference, tolerance=args.tolerance,
                           runs=args.runs, seed=args.seed, progress=bar)
    except BaseException:
        bar.close(clear=True)
        raise
    bar.close()
    paths = res.write(out)
    print(f"scene: {res.scene}")
    print(f"reference: {res.reference} (seed {res.reference_seed}): {res.reference_patches} patches, "
          f"{res.reference_wall_s:.2f} s, {res.reference_peak_rss_mib:.0f} MiB; {res.sensors_compared} sensors "
          f"compared, {res.sensors_skipped} skipped (reference below {FLOOR_REL:g} of their grid's largest)")
    print()
    print(res.markdown_table())
    print()
    print(f"note: {res.note}")
    print(f"recommendation: {res.recommended or 'none'}: {res.reason}")
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0
