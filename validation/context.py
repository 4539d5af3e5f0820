"""The shared state of one suite run (:class:`Context`: prepared scenes, cached results) and a case's
per-suite settings."""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING, Callable

from luxsim.errors import InputError

from .case_files import resolve

if TYPE_CHECKING:
    from luxsim.prepared import PreparedScene

__all__ = ["Context", "case_settings"]


class Context:
    """Shared state of one suite run: prepared scenes (geometry computed once) and results.

    Parameters
    ----------
    suite : str
    log : callable(str), optional
        Progress lines (default: none).

    Attributes
    ----------
    cache : dict
        Results shared between cases (the Cornell predictor, the likelihood benchmark).
    prepare_time_s : float
        Time spent in ``prepare``, s.
    """

    def __init__(self, suite: str, log: Callable[[str], None] | None = None) -> None:
        self.suite = suite
        self.log = log or (lambda s: None)
        self._preps: dict = {}
        self.cache: dict = {}
        self.prepare_time_s = 0.0

    def prepare(self, case: dict, quality: dict, seed: int, scene_key: str = "scene") -> PreparedScene:
        """PreparedScene of the case's scene at ``quality``, cached per (scene, quality, seed).

        Parameters
        ----------
        case : dict
        quality : dict
            ``{"preset": name, "overrides": {knob: value}}``.
        seed : int
        scene_key : str
            The case field naming the scene.

        Returns
        -------
        luxsim.pipeline.PreparedScene

        Raises
        ------
        InputError
            The scene file does not exist.
        """
        from luxsim.pipeline import prepare
        path = resolve(case, case[scene_key])
        if not path.exists():
            raise InputError(str(path), f"scene not found (case {case['id']}); run validation/build_scenes.py")
        ov = dict(quality.get("overrides", {}))
        key = (str(path), quality["preset"], json.dumps(ov, sort_keys=True), int(seed))
        if key not in self._preps:
            t = time.perf_counter()
            self.log(f"  prepare {path.name} at {quality['preset']} {ov or ''} seed {seed}")
            self._preps[key] = prepare(str(path), quality["preset"], seed=int(seed), **ov)
            dt = time.perf_counter() - t
            self.prepare_time_s += dt
            self.log(f"    {self._preps[key].patches.n} patches, {dt:.1f} s")
        return self._preps[key]


def case_settings(case: dict, suite: str) -> dict:
    """The settings of ``case`` for ``suite`` (quality preset, overrides, seeds, chain knobs).

    Parameters
    ----------
    case : dict
    suite : str

    Returns
    -------
    dict

    Raises
    ------
    InputError
        The case has no settings for the suite.
    """
    s = case["settings"].get(suite)
    if s is None:
        raise InputError(case["_file"], f"no settings for suite {suite!r}")
    return s
