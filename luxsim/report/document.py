"""The report document: ``report.json`` (``schemas/report.schema.json``), and writing it with
``report.html`` and ``junit.xml`` into an output folder (each file atomically)."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
from pathlib import Path

from .._version import __version__
from ..errors import InputError
from ..results import atomic_write_text
from .records import CaseResult, clean_json
from .render import render_html, render_junit

__all__ = ["REPORT_VERSION", "build_report", "write_reports", "check_out_dir"]

REPORT_VERSION = 1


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


def check_out_dir(out_dir: str | Path) -> Path:
    """Create the output folder (or fail early with an InputError naming it).

    Parameters
    ----------
    out_dir : str or Path

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    InputError
        It cannot be created or is not writable.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(str(out), f"cannot create the output folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise InputError(str(out), "output folder is not writable")
    return out


def write_reports(report: dict, out_dir: str | Path, plots: dict | None = None) -> dict[str, Path]:
    """Write ``report.json``, ``report.html`` and ``junit.xml`` into ``out_dir`` (atomically).

    Parameters
    ----------
    report : dict
        From :func:`build_report`.
    out_dir : str or Path
        Created if missing.
    plots : dict case id -> list of (caption, svg), optional
        Inlined in report.html.

    Returns
    -------
    dict
        ``{"json": path, "html": path, "junit": path}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "report.json", "html": out / "report.html", "junit": out / "junit.xml"}
    atomic_write_text(paths["json"], json.dumps(report, indent=1, allow_nan=False))
    atomic_write_text(paths["html"], render_html(report, plots))
    atomic_write_text(paths["junit"], render_junit(report))
    return paths
