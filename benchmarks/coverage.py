"""ci95 coverage per preset against the Cornell box Mitsuba 3 reference (23 check points).

    python benchmarks/coverage.py --presets draft,standard,high --seeds 3

Prints, per preset, the share of points inside their interval (luxsim's ci95 combined with the
reference's own 1.96 sigma), the largest and median error, the median ci95 and the time per run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_uncertainty_coverage import cornell_coverage  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="draft,standard,high")
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    print("| preset | coverage | max error | median ci95 | s per run |")
    print("|---|---|---|---|---|")
    for q in args.presets.split(","):
        t = time.perf_counter()
        cov, err, w = cornell_coverage(q, range(args.seeds))
        print(f"| {q} | {cov:.1%} | {err:.2%} | {w:.2%} | {(time.perf_counter() - t) / args.seeds:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
