"""Result records of a validation case or a calibration: compared rows, acceptance checks, the outcome.

``CaseResult.to_dict`` is one entry of ``cases`` in ``report.json`` (``schemas/report.schema.json``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Row", "Check", "CaseResult", "clean_json"]


@dataclass
class Row:
    """One compared quantity.

    Attributes
    ----------
    label : str
    reference, luxsim : float
        Reference value and luxsim's value (unit in ``unit``).
    error_rel : float
        ``luxsim / reference - 1``.
    tolerance_rel : float or None
    passed : bool or None
        None for informative rows (not part of the verdict).
    unit : str
        Unit of ``reference`` and ``luxsim`` (default ``"lx"``).
    reference_sigma, luxsim_sigma : float or None
        1-sigma uncertainties, when known (unit in ``unit``).
    extra : dict
        More columns (interval ends, published values, direct/indirect split...).
    """

    label: str
    reference: float
    luxsim: float
    error_rel: float
    tolerance_rel: float | None
    passed: bool | None
    unit: str = "lx"
    reference_sigma: float | None = None
    luxsim_sigma: float | None = None
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict of the row (numpy values converted, non-finite floats as None).

        Returns
        -------
        dict
        """
        return clean_json({"label": self.label, "unit": self.unit, "reference": self.reference,
                           "reference_sigma": self.reference_sigma, "luxsim": self.luxsim,
                           "luxsim_sigma": self.luxsim_sigma, "error_rel": self.error_rel,
                           "tolerance_rel": self.tolerance_rel, "passed": self.passed, "extra": self.extra})


@dataclass
class Check:
    """One acceptance criterion of a case.

    Attributes
    ----------
    name : str
        What is checked.
    value : Any
        The value found (shown as text).
    threshold : str
        What is required.
    passed : bool
    """

    name: str
    value: Any
    threshold: str
    passed: bool

    def to_dict(self) -> dict:
        """JSON-ready dict of the check.

        Returns
        -------
        dict
        """
        return clean_json({"name": self.name, "value": self.value, "threshold": self.threshold,
                           "passed": bool(self.passed)})


@dataclass
class CaseResult:
    """Outcome of one case.

    Attributes
    ----------
    case : dict
        The case (validation case file, or the calibration's description of itself).
    status : str
        ``"pass"``, ``"fail"`` or ``"error"``.
    rows : list of Row
    checks : list of Check
    metrics : dict
    plots : list of (str, str)
        (caption, inline SVG).
    message : str
        Failure or error message.
    wall_time_s : float
        Wall time, s.
    settings : dict
        The settings the case ran with.
    """

    case: dict
    status: str                      # "pass" | "fail" | "error"
    rows: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    plots: list = field(default_factory=list)   # (caption, svg)
    message: str = ""
    wall_time_s: float = 0.0
    settings: dict = field(default_factory=dict)

    @property
    def id(self) -> str:
        """The case id."""
        return self.case["id"]

    @property
    def passed(self) -> bool:
        """True when the status is ``"pass"``."""
        return self.status == "pass"

    def failure_message(self) -> str:
        """What failed: the failing checks and (up to 12) rows outside their tolerance.

        Returns
        -------
        str
            The error message itself for status ``"error"``.
        """
        if self.status == "error":
            return self.message
        bad = [c.name + f" (value {c.value})" for c in self.checks if not c.passed]
        rows = [f"{r.label}: {100 * r.error_rel:+.3f} % (tolerance {100 * r.tolerance_rel:.3g} %)"
                for r in self.rows if r.passed is False and r.tolerance_rel is not None]
        return "; ".join(bad + rows[:12] + (["..."] if len(rows) > 12 else []))

    def to_dict(self) -> dict:
        """JSON-ready dict: one entry of ``cases`` in ``report.json``.

        Returns
        -------
        dict
        """
        c = self.case
        return clean_json({
            "id": c["id"], "title": c["title"], "kind": c["kind"], "status": self.status,
            "compares_against": c["compares_against"], "scene": c.get("scene"),
            "tolerance": c["tolerance"], "rationale": c["rationale"], "suites": c["suites"],
            "settings": self.settings, "overrides": c.get("_overrides", []), "source_file": c.get("_file"),
            "message": self.message, "wall_time_s": round(self.wall_time_s, 3),
            "checks": [k.to_dict() for k in self.checks], "rows": [r.to_dict() for r in self.rows],
            "metrics": self.metrics})


def clean_json(v: Any) -> Any:
    """JSON-safe copy: numpy -> Python, tuples -> lists, non-finite floats -> None.

    Parameters
    ----------
    v : Any
        Nested dicts, lists, tuples, numpy arrays and scalars.

    Returns
    -------
    Any
        The same structure with only JSON types (dict keys as str).
    """
    if isinstance(v, dict):
        return {str(k): clean_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [clean_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return clean_json(v.tolist())
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v
