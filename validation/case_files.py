"""Paths and data files named by a validation case: resolution relative to the case file or to this
package's data root, JSON data files, and references materialised from their data files.

Paths inside a case are resolved relative to the case file's folder first, then relative to
this package's data root (so a copy of ``cases/`` elsewhere still finds the scenes and data).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from luxsim.errors import InputError

__all__ = ["DATA_ROOT", "CASE_DIR", "SUITES", "COMPARISON_TYPES", "REQUIRED", "resolve", "read_json",
           "materialise_reference"]

DATA_ROOT = Path(__file__).resolve().parent
CASE_DIR = DATA_ROOT / "cases"
SUITES = ("quick", "full")
COMPARISON_TYPES = ("closed form", "published table", "independent computed reference", "measurement",
                    "assumed input uncertainty", "self-consistency")
REQUIRED = ("id", "title", "kind", "compares_against", "tolerance", "rationale", "suites", "settings")


def resolve(case: dict, rel: str) -> Path:
    """A path named in a case: relative to the case file's folder, else to the package data root.

    Parameters
    ----------
    case : dict
        A loaded case (``_file`` is its file).
    rel : str
        The path as written in the case.

    Returns
    -------
    Path
        The first of case folder, its parent and the data root holding it (else under the data root).
    """
    p = Path(rel)
    if p.is_absolute():
        return p
    here = Path(case.get("_file", DATA_ROOT / "cases" / "x")).parent
    for base in (here, here.parent, DATA_ROOT):
        if (base / p).exists():
            return base / p
    return DATA_ROOT / p


def read_json(path: Path, where: str) -> Any:
    """A JSON data file named by a case (or the case file itself).

    Parameters
    ----------
    path : Path
    where : str
        Who names the file (for the error message).

    Returns
    -------
    Any
        The parsed JSON.

    Raises
    ------
    InputError
        Missing file or invalid JSON (``where`` = ``file:line``).
    """
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(str(path), f"file not found (named by {where})") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}", f"not valid JSON: {exc.msg}") from None


def materialise_reference(case: dict) -> None:
    """Fill ``case['reference']['values']`` from the referenced data file (if not inline).

    A missing file is recorded as ``reference.missing`` (the runner reports it); the resolved path
    is kept as ``reference.file_resolved``.

    Parameters
    ----------
    case : dict
        Edited in place.

    Raises
    ------
    InputError
        Invalid JSON, or the named sub-case is not in the file.
    """
    ref = case.get("reference")
    if not ref or "values" in ref or "file" not in ref:
        return
    path = resolve(case, ref["file"])
    if not path.exists():
        case["reference"]["missing"] = f"{ref['file']} not found"
        return
    data = read_json(path, case["id"])
    if "case" in ref:
        found = [c for c in data.get("cases", []) if c.get("id") == ref["case"]]
        if not found:
            raise InputError(str(path), f"no case with id {ref['case']!r} (named by {case['id']})")
        data = found[0]
    items = data[ref.get("points_field", "points")]
    vf, lf = ref["value_field"], ref.get("label_field", "label")
    values = []
    for it in items:
        v = {"label": f"{lf}={it[lf]}" if lf == "rho" else str(it[lf]), "value": float(it[vf])}
        for key, dst in (("sigma_field", "sigma"), ("published_field", "published"),
                         ("source_field", "source"), ("published_source_field", "published_source")):
            if key in ref and ref[key] in it:
                v[dst] = it[ref[key]]
        for k in ref.get("keep_fields", []):
            if k in it:
                v[k] = it[k]
        values.append(v)
    ref["values"] = values
    ref["file_resolved"] = str(path)
