"""``--case-override CASE_ID:dotted.path=JSON``: parsing and applying an edit of a loaded case."""

from __future__ import annotations

import json
from typing import Any

from luxsim.errors import InputError

__all__ = ["parse_override", "apply_override"]


def parse_override(text: str) -> tuple[str, str, Any]:
    """``CASE_ID:dotted.path=JSON`` -> (case id, path, value).

    The value is parsed as JSON (``1.05``, ``"text"``, ``[1, 2]``); if that fails it is kept as a
    string.  List items are addressed by index (``reference.values.3.value``).

    Parameters
    ----------
    text : str

    Returns
    -------
    (str, str, Any)

    Raises
    ------
    InputError
        Not of the form ``CASE_ID:dotted.path=VALUE``.
    """
    if ":" not in text or "=" not in text:
        raise InputError(f"--case-override {text}", "expected CASE_ID:dotted.path=VALUE")
    cid, rest = text.split(":", 1)
    path, raw = rest.split("=", 1)
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if not cid or not path:
        raise InputError(f"--case-override {text}", "expected CASE_ID:dotted.path=VALUE")
    return cid, path, value


def apply_override(case: dict, path: str, value: Any) -> None:
    """Set ``case[path] = value`` (dotted path; integers index lists) and list it in ``case["_overrides"]``.

    Parameters
    ----------
    case : dict
    path : str
        Dotted path, e.g. ``reference.values.3.value``.
    value : Any

    Raises
    ------
    InputError
        The path does not exist (a missing list item, or a step through a non-container).
    """
    keys = path.split(".")
    node = case
    where = f"--case-override {case['id']}:{path}"
    for k in keys[:-1]:
        if isinstance(node, list):
            try:
                node = node[int(k)]
            except (ValueError, IndexError):
                raise InputError(where, f"no list item {k!r}") from None
        elif isinstance(node, dict):
            if k not in node:
                node[k] = {}
            node = node[k]
        else:
            raise InputError(where, f"{k!r} is not inside an object or list")
    last = keys[-1]
    if isinstance(node, list):
        try:
            node[int(last)] = value
        except (ValueError, IndexError):
            raise InputError(where, f"no list item {last!r}") from None
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise InputError(where, "target is not an object or list")
    case.setdefault("_overrides", []).append(f"{path}={json.dumps(value)}")
