"""The report document: ``report.json`` (``schemas/report.schema.json``), and writing it with
``report.html`` and ``junit.xml`` into an output folder as one output set (:mod:`luxsim.output_set`:
``report.json`` is the manifest, with the run id and every other file's SHA-256)."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
from pathlib import Path

from .._version import __version__
from ..output_set import OutputSet, check_replaceable, check_writable
from .records import CaseResult, clean_json
from .render import render_html, render_junit

__all__ = ["REPORT_VERSION", "REPORT_MANIFEST", "REPORT_LEGACY", "build_report", "write_reports", "check_out_dir"]

REPORT_VERSION = 1
#: The manifest of a validation / calibration output set.
REPORT_MANIFEST = "report.json"
#: Names ``validate`` / ``calibrate`` wrote before their outputs were sets (and its temporaries).
REPORT_LEGACY = ("report.json", "report.html", "junit.xml", "predictive.csv", ".*.tmp*")


def build_report(results: list[CaseResult], *, kind: str, suite: str | None, wall_time_s: float,
                 extra: dict | None = None) -> dict:
    """The report as a JSON-ready dict (see ``schemas/report.schema.json``).

    Parameters
    ----------
    results : list of CaseResult
    kind : str
        ``"validation"`` or ``"calibration"``.
    suite : str or None
        Suite name (validation) or None.
    wall_time_s : float
        Wall time of the whole run, s.
    extra : dict, optional
        Merged at top level (e.g. ``benchmarks``, ``calibration``).

    Returns
    -------
    dict
    """
    failed = [r.id for r in results if r.status == "fail"]
    errors = [r.id for r in results if r.status == "error"]
    rep = {
        "report_version": REPORT_VERSION,
        "kind": kind,
        "luxsim_version": __version__,
        "suite": suite,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "host": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count()},
        "wall_time_s": round(float(wall_time_s), 2),
        "passed": not failed and not errors and bool(results),
        "summary": {"cases": len(results), "passed": sum(r.status == "pass" for r in results),
                    "failed": len(failed), "errors": len(errors), "failed_ids": failed + errors},
        "cases": [r.to_dict() for r in results],
    }
    if extra:
        rep.update(clean_json(extra))
    return rep


def check_out_dir(out_dir: str | Path, flag: str = "--out") -> Path:
    """Fail early, before any work, unless ``out_dir`` can receive a report set (nothing is created).

    Parameters
    ----------
    out_dir : str or Path
    flag : str
        The command-line flag named in the error.

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    InputError
        It cannot be created or written, or it is (or contains) the current folder, or holds files
        that are not a previous report set (the folder is replaced as a whole,
        :func:`luxsim.output_set.check_replaceable`).
    """
    check_writable(out_dir, flag)
    check_replaceable(out_dir, flag, REPORT_MANIFEST, REPORT_LEGACY)
    return Path(out_dir)


def write_reports(report: dict, out_dir: str | Path, plots: dict | None = None, extra=None,
                  flag: str = "--out") -> dict[str, Path]:
    """Write ``report.json``, ``report.html`` and ``junit.xml`` into ``out_dir`` as one output set.

    The set is staged beside ``out_dir`` and swapped in whole (:class:`luxsim.output_set.OutputSet`);
    ``report.json`` is its manifest (``run_id``, ``files`` with SHA-256); report.html carries the
    run id in ``<meta name='luxsim-run-id'>``, junit.xml in the property ``luxsim.run_id``.

    Parameters
    ----------
    report : dict
        From :func:`build_report`.
    out_dir : str or Path
        Absent, empty or holding a previous report set (replaced as a whole).
    plots : dict case id -> list of (caption, svg), optional
        Inlined in report.html.
    extra : callable, optional
        ``extra(output_set, run_id) -> dict`` adds more files to the same set (``predictive.csv``).
    flag : str
        The command-line flag named in errors.

    Returns
    -------
    dict
        ``{"json": path, "html": path, "junit": path}`` and what ``extra`` returns.
    """
    with OutputSet(out_dir, flag=flag, manifest=REPORT_MANIFEST, legacy=REPORT_LEGACY) as out:
        report = {**report, "run_id": out.run_id}
        json.dumps(report, allow_nan=False)  # the report is strict JSON (no NaN)
        paths = {"html": out.add_text("report.html", render_html(report, plots)),
                 "junit": out.add_text("junit.xml", render_junit(report))}
        if extra is not None:
            paths.update(extra(out, out.run_id) or {})
        final = out.commit(report)
    return {"json": final[REPORT_MANIFEST], **paths}
