"""Illuminance readings for ``luxsim calibrate``: the CSV format and its reader.

Format (``schemas/measurements.schema.json`` describes one row; ``validation/README.md`` has the
prose): UTF-8 CSV, one header row, then one reading per row.  ``#`` starts a comment line.

========== ======== ==========================================================================
column     unit     meaning
========== ======== ==========================================================================
label      --       optional name of the reading (default ``M<line>``)
x_m, y_m,  m        sensor position in the stage's world frame, metres (as in results.json)
z_m
nx, ny, nz --       sensor facing (normalised on reading; must not be zero)
E_lux      lx       the reading, >= 0
sigma_lux  lx       1-sigma uncertainty of the reading (> 0), or empty
meter_class --      DIN 5032-7 class L, A, B or C (used when sigma_lux is empty)
========== ======== ==========================================================================

Every row needs ``sigma_lux`` or ``meter_class``.  A class is converted to a standard deviation by
:func:`class_sigma_lux`: the class's *total error limit* f (DIN 5032-7:1985, as reproduced in
instrument manuals: L 3 %, A 5 %, B 10 %, C 20 %; the limit includes the calibration uncertainty of
the standard) is a bound, not a standard deviation, so it is read as the half-width of a
rectangular distribution (GUM 4.3.7): sigma = f E / sqrt(3); a display-resolution term of one
digit (1 lx, rectangular: 0.5 / sqrt(3) lx) is added in quadrature so that a reading of 0 lx
still has a finite sigma.  CIE 69 defines the error characteristics behind these limits (f1'
V(lambda) match, f2 cosine response, ...) but no classes.  If you have a calibration certificate,
give ``sigma_lux`` instead.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["METER_CLASS_LIMIT", "RESOLUTION_LUX", "Readings", "read_measurements", "class_sigma_lux",
           "REQUIRED_COLUMNS"]

METER_CLASS_LIMIT: dict[str, float] = {"L": 0.03, "A": 0.05, "B": 0.10, "C": 0.20}
"""DIN 5032-7 total error limit per class (relative)."""

RESOLUTION_LUX = 1.0
"""Assumed display resolution of a class-rated meter, lx (one digit)."""

REQUIRED_COLUMNS = ("x_m", "y_m", "z_m", "nx", "ny", "nz", "E_lux")


def class_sigma_lux(E_lux: float, meter_class: str) -> float:
    """Standard deviation (lx) of a reading ``E_lux`` from a meter of DIN 5032-7 class ``meter_class``.

    ``sqrt((f E / sqrt 3)^2 + (0.5 lx / sqrt 3)^2)`` with f from :data:`METER_CLASS_LIMIT`.

    Parameters
    ----------
    E_lux : float
        The reading, lx.
    meter_class : str
        ``L``, ``A``, ``B`` or ``C`` (case and surrounding blanks ignored).

    Returns
    -------
    float
        lx.

    Raises
    ------
    KeyError
        An unknown class.
    """
    f = METER_CLASS_LIMIT[meter_class.strip().upper()]
    return math.hypot(f * E_lux / math.sqrt(3.0), 0.5 * RESOLUTION_LUX / math.sqrt(3.0))


@dataclass
class Readings:
    """Parsed measurements.

    Attributes
    ----------
    labels : list of str
    points_m : ndarray (n, 3)
    normals : ndarray (n, 3)
        Unit facings.
    E_lux : ndarray (n,)
    sigma_lux : ndarray (n,)
    sigma_source : list of str
        ``"sigma_lux"`` or ``"class X"`` per row.
    lines : list of int
        Line number of each reading in the file (1-based).
    path : str
    """

    labels: list
    points_m: np.ndarray
    normals: np.ndarray
    E_lux: np.ndarray
    sigma_lux: np.ndarray
    sigma_source: list
    lines: list
    path: str

    def __len__(self) -> int:
        """Number of readings."""
        return len(self.labels)


def _num(text: str, where: str, col: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(where, f"column {col}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(where, f"column {col}: {text!r} is not finite")
    return v


def read_measurements(path: str | Path) -> Readings:
    """Read a measurements CSV (format in the module docstring).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Readings

    Raises
    ------
    InputError
        ``where`` = ``file`` (missing, empty, bad header) or ``file:line`` (bad value), with what
        is wrong.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(str(p), "measurements file not found")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(str(p), "not a UTF-8 text file") from None
    lines = text.splitlines()
    rows = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise InputError(str(p), "empty: expected a header row and at least one reading")
    reader = csv.reader([ln for _, ln in rows])
    header = [h.strip() for h in next(reader)]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{p}:{rows[0][0]}", f"header lacks column(s) {missing}; required: {list(REQUIRED_COLUMNS)} "
                         f"and sigma_lux or meter_class")
    if "sigma_lux" not in header and "meter_class" not in header:
        raise InputError(f"{p}:{rows[0][0]}", "header needs a sigma_lux or a meter_class column")
    known = set(REQUIRED_COLUMNS) | {"label", "sigma_lux", "meter_class"}
    unknown = [h for h in header if h not in known]
    if unknown:
        raise InputError(f"{p}:{rows[0][0]}", f"unknown column(s) {unknown}; known: {sorted(known)}")
    col = {h: k for k, h in enumerate(header)}
    labels, pts, nrm, E, sg, src, where_lines = [], [], [], [], [], [], []
    for (line, _), rec in zip(rows[1:], reader):
        where = f"{p}:{line}"
        if len(rec) != len(header):
            raise InputError(where, f"{len(rec)} fields, the header has {len(header)}")
        get = {h: rec[k].strip() for h, k in col.items()}
        xyz = [_num(get[c], where, c) for c in ("x_m", "y_m", "z_m")]
        n = np.array([_num(get[c], where, c) for c in ("nx", "ny", "nz")])
        ln = float(np.linalg.norm(n))
        if ln == 0.0:
            raise InputError(where, "the normal (nx, ny, nz) is zero")
        e = _num(get["E_lux"], where, "E_lux")
        if e < 0:
            raise InputError(where, f"E_lux must be >= 0, got {e:g}")
        s_txt = get.get("sigma_lux", "")
        c_txt = get.get("meter_class", "")
        if s_txt:
            s = _num(s_txt, where, "sigma_lux")
            if s <= 0:
                raise InputError(where, f"sigma_lux must be > 0, got {s:g}")
            src.append("sigma_lux")
        elif c_txt:
            if c_txt.upper() not in METER_CLASS_LIMIT:
                raise InputError(where, f"meter_class must be one of L, A, B, C (DIN 5032-7), got {c_txt!r}")
            s = class_sigma_lux(e, c_txt)
            src.append(f"class {c_txt.upper()}")
        else:
            raise InputError(where, "needs sigma_lux or meter_class")
        labels.append(get.get("label") or f"M{line}")
        pts.append(xyz)
        nrm.append(n / ln)
        E.append(e)
        sg.append(s)
        where_lines.append(line)
    if not labels:
        raise InputError(str(p), "no readings after the header")
    return Readings(labels, np.array(pts, float), np.array(nrm, float), np.array(E, float), np.array(sg, float),
                    src, where_lines, str(p))
