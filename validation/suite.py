"""``luxsim validate``: run a suite of validation cases and write the reports.

>>> from luxsim_validation.suite import run_suite          # doctest: +SKIP
>>> status = run_suite("quick", "validation-out")           # 0 = every case passed, 1 = a case failed
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Callable

from luxsim.report.document import build_report, check_out_dir, write_reports

from .context import Context
from .loading import load_cases
from .runners import run_case

__all__ = ["run_suite"]


def run_suite(suite: str = "quick", out_dir: str | Path = "validation-out", *, cases_dir: str | Path | None = None,
              only: list[str] | None = None, overrides: list[str] | None = None,
              log: Callable[[str], None] | None = None) -> int:
    """Run the cases of ``suite`` and write ``report.json``, ``report.html`` and ``junit.xml``.

    Parameters
    ----------
    suite : str
        ``"quick"`` (CI, a few minutes) or ``"full"`` (everything: Cornell at high, SBC >= 100 trials).
    out_dir : path
        Output folder (created).
    cases_dir : path, optional
        Folder of case files (default: the installed ``luxsim_validation/cases``).
    only : list of str, optional
        Case ids to run.
    overrides : list of str, optional
        ``CASE_ID:dotted.path=JSON`` edits of the loaded cases (reported per case).
    log : callable(str), optional
        Progress lines (default: stdout).

    Returns
    -------
    int
        0 when every case passed, 1 otherwise.

    Raises
    ------
    luxsim.errors.InputError
        Bad suite name, case folder or case file, or a bad override (the CLI exits 2).
    """
    log = log or (lambda s: print(s, flush=True))
    t0 = time.perf_counter()
    cases = load_cases(cases_dir, suite, only, overrides)
    check_out_dir(out_dir)
    ctx = Context(suite, log)
    log(f"luxsim validate: {len(cases)} case(s), suite {suite}")
    results = []
    for c in cases:
        log(f"- {c['id']} ({c['kind']})")
        r = run_case(c, ctx)
        results.append(r)
        worst = r.metrics.get("max_abs_error_rel")
        extra = f", max |error| {100 * worst:.3f} %" if isinstance(worst, float) else ""
        log(f"  {r.status.upper()} in {r.wall_time_s:.1f} s{extra}" + (f": {r.message}" if r.message else ""))
        if r.metrics.get("summary"):
            log(f"  {r.metrics['summary']}")
    wall = time.perf_counter() - t0
    extra = {"benchmarks": {"likelihood": ctx.cache["evals_per_s"]}} if "evals_per_s" in ctx.cache else {}
    report = build_report(results, kind="validation", suite=suite, wall_time_s=wall, extra=extra)
    paths = write_reports(report, out_dir, {r.id: r.plots for r in results})
    s = report["summary"]
    log(f"{s['passed']}/{s['cases']} passed in {wall:.1f} s" + (f"; FAILED: {', '.join(s['failed_ids'])}"
                                                                 if s["failed_ids"] else ""))
    if "evals_per_s" in ctx.cache:
        b = ctx.cache["evals_per_s"]
        log(f"likelihood evaluations: {b['evals_per_s_median']:.0f}/s (Cornell box, {b['preset']}, median of "
            f"{len(b['runs'])} runs)")
    log("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(run_suite(sys.argv[1] if len(sys.argv) > 1 else "quick"))
