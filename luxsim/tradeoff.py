"""Error vs time vs memory of the quality presets on the user's own scene (``luxsim tradeoff``).

Every compared preset runs ``runs`` times (seeds ``seed`` .. ``seed + runs - 1``), each run in a
fresh child process (``multiprocessing`` with the ``spawn`` context), so the peak resident memory
each run reports (``getrusage(RUSAGE_SELF).ru_maxrss``) is its own.  The reference is one more
run of the ``reference`` preset with the seed ``seed + REFERENCE_SEED_OFFSET``: its Monte Carlo
noise is independent of the compared runs', so when the reference preset is also compared its row
is the difference between two seeds of the same preset (its noise, not its bias).

Errors are relative to the reference's illuminance, sensor by sensor, over all sensors of all
grids; sensors whose reference illuminance is below ``FLOOR_REL`` of their grid's largest are
skipped (a relative error in full shadow means nothing) and counted.  The recommendation is the
fastest preset (median wall time) whose largest error is within the tolerance.

The errors do not contain the reference's own error: they say how far each preset is from the
reference, which is a finer preset, not the truth (the validation suite compares with closed
forms and other codes).
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import statistics
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ._version import __version__
from .errors import InputError
from .plot_png import ChartPoint, loglog_chart, write_png
from .quality import PRESETS
from .output_set import OutputSet

__all__ = ["TradeoffRow", "TradeoffResult", "run_tradeoff", "check_inputs", "recommend", "JSON_SCHEMA",
           "REFERENCE_SEED_OFFSET", "FLOOR_REL"]

#: The reference run's seed is the compared runs' first seed + this (runs must be fewer).
REFERENCE_SEED_OFFSET = 10_000
#: Sensors below this fraction of their grid's largest reference illuminance are not compared.
FLOOR_REL = 1e-9

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class TradeoffRow:
    """One compared preset.

    Attributes
    ----------
    preset : str
        Quality preset name.
    patches : int
        Patch count (median over runs; adaptive subdivision may differ between seeds).
    wall_s : float
        Median wall time of ``luxsim.solve`` over the runs, seconds (reading the stage included,
        starting the process and importing luxsim not).
    peak_rss_mib : float
        Largest peak resident memory of the runs' processes, MiB.
    max_error_rel : float
        Largest relative deviation from the reference over the compared sensors (median over runs).
    mean_error_rel : float
        Mean relative deviation over the compared sensors (median over runs).
    ci95_median_rel : float
        Median over the compared sensors of the reported ci95, relative to the reference
        illuminance like the errors (median over runs).
    meets_tolerance : bool
        ``max_error_rel <= tolerance``.
    seeds : tuple of int
        The runs' seeds.
    """

    preset: str
    patches: int
    wall_s: float
    peak_rss_mib: float
    max_error_rel: float
    mean_error_rel: float
    ci95_median_rel: float
    meets_tolerance: bool
    seeds: tuple[int, ...]


@dataclass(frozen=True)
class TradeoffResult:
    """The table of ``luxsim tradeoff`` and its recommendation.

    Attributes
    ----------
    scene : str
        Absolute path of the stage.
    tolerance_rel : float
        Largest acceptable relative error (0.01 = 1 %).
    runs : int
        Runs per compared preset.
    rows : tuple of TradeoffRow
        One per compared preset, in the order asked.
    recommended : str or None
        The fastest preset meeting the tolerance; None when none does.
    reason : str
        Why, in one sentence.
    reference : str
        Preset of the reference run.
    reference_seed : int
    reference_wall_s : float
        Wall time of the reference run, seconds.
    reference_peak_rss_mib : float
        Peak resident memory of the reference run, MiB.
    reference_patches : int
    sensors_compared : int
        Sensors in every error (all grids).
    sensors_skipped : int
        Sensors left out: reference illuminance < ``FLOOR_REL`` of their grid's largest.
    note : str
        What the errors are measured against.
    """

    scene: str
    tolerance_rel: float
    runs: int
    rows: tuple[TradeoffRow, ...]
    recommended: str | None
    reason: str
    reference: str
    reference_seed: int
    reference_wall_s: float
    reference_peak_rss_mib: float
    reference_patches: int
    sensors_compared: int
    sensors_skipped: int
    note: str

    def to_dict(self) -> dict:
        """JSON-ready dictionary (the content of ``tradeoff.json``, see :data:`JSON_SCHEMA`)."""
        d = asdict(self)
        d["rows"] = [dict(r, seeds=list(r["seeds"])) for r in d["rows"]]
        d["units"] = dict(UNITS)
        d["luxsim_version"] = __version__
        return d

    def markdown_table(self) -> str:
        """The table as markdown, in the layout of the README's preset table.

        Returns
        -------
        str
            Header, separator and one line per row (time in s, memory in MiB, errors in %).
        """
        lines = ["| preset | patches | time (s, median) | peak RSS (MiB) | max error | mean error | median ci95 "
                 "| meets tolerance |", "|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            lines.append(f"| {r.preset} | {r.patches} | {r.wall_s:.2f} | {r.peak_rss_mib:.0f} | {r.max_error_rel:.2%} "
                         f"| {r.mean_error_rel:.2%} | {r.ci95_median_rel:.2%} | {'yes' if r.meets_tolerance else 'no'} |")
        return "\n".join(lines)

    def chart(self, width: int = 800, height: int = 520) -> np.ndarray:
        """Error vs time picture: max error against median wall time, log-log, one labelled point
        per preset, the tolerance as a dashed line, the recommended point marked.

        Parameters
        ----------
        width, height : int
            Picture size, pixels.

        Returns
        -------
        numpy.ndarray
            RGB float image (height, width, 3), see :func:`luxsim.plot_png.loglog_chart`.
        """
        pts = [ChartPoint(r.wall_s, r.max_error_rel,
                          f"{r.preset}{' (recommended)' if r.preset == self.recommended else ''}",
                          marked=r.preset == self.recommended) for r in self.rows]
        return loglog_chart(pts, title=f"{Path(self.scene).name}: error vs time of the quality presets",
                            xlabel="wall time (s, median)",
                            ylabel=f"max relative error vs {self.reference} (seed {self.reference_seed})",
                            hline=self.tolerance_rel, hline_label=f"tolerance {_pct(self.tolerance_rel)}",
                            note=f"{self.sensors_compared} sensors compared, {self.sensors_skipped} skipped; "
                                 f"{self.runs} run(s) per preset",
                            x_format=lambda v: f"{v:g} s", y_format=_pct, width=width, height=height)

    def write(self, out_dir: str | os.PathLike) -> dict[str, Path]:
        """Write ``tradeoff.json`` and ``tradeoff.png`` into ``out_dir`` as one output set.

        ``tradeoff.json`` is the set's manifest (``run_id``, ``files`` with SHA-256,
        :mod:`luxsim.output_set`); the PNG carries the run id in its ``ImageDescription``.

        Parameters
        ----------
        out_dir : str or os.PathLike
            Output folder: absent, empty or holding a previous tradeoff set (replaced as a whole).

        Returns
        -------
        dict
            ``{"json": path, "png": path}``.
        """
        with OutputSet(out_dir, manifest=MANIFEST, legacy=LEGACY) as out:
            write_png(out.path("tradeoff.png"), self.chart(),
                      description=f"luxsim run {out.run_id}: {Path(self.scene).name} error vs time of the presets")
            png = out.add_written("tradeoff.png")
            final = out.commit(self.to_dict())
        return {"json": final[MANIFEST], "png": png}


#: The manifest of a tradeoff output set, and the names tradeoff wrote before its outputs were sets.
MANIFEST = "tradeoff.json"
LEGACY = ("tradeoff.json", "tradeoff.png", ".*.tmp*", ".*.tmp.png")

UNITS = {"wall_s": "s", "peak_rss_mib": "MiB (2^20 bytes)",
         "max_error_rel": "relative (0.01 = 1 %)", "mean_error_rel": "relative", "ci95_median_rel": "relative",
         "tolerance_rel": "relative"}

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}


def _object(props: dict) -> dict:
    return {"type": "object", "required": sorted(props), "properties": props, "additionalProperties": False}


#: JSON Schema of ``tradeoff.json`` (draft 2020-12 subset); its keys are the dataclass fields.
JSON_SCHEMA: dict = _object({
    "scene": _STR, "tolerance_rel": {"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 1},
    "runs": {"type": "integer", "minimum": 1},
    "rows": {"type": "array", "minItems": 1, "items": _object({
        "preset": _STR, "patches": _INT, "wall_s": {"type": "number", "exclusiveMinimum": 0},
        "peak_rss_mib": {"type": "number", "exclusiveMinimum": 0},
        "max_error_rel": {"type": "number", "minimum": 0}, "mean_error_rel": {"type": "number", "minimum": 0},
        "ci95_median_rel": {"type": "number", "minimum": 0}, "meets_tolerance": {"type": "boolean"},
        "seeds": {"type": "array", "items": _INT, "minItems": 1}})},
    "recommended": {"type": ["string", "null"]}, "reason": _STR, "reference": _STR, "reference_seed": _INT,
    "reference_wall_s": _NUM, "reference_peak_rss_mib": _NUM, "reference_patches": _INT,
    "sensors_compared": {"type": "integer", "minimum": 1}, "sensors_skipped": {"type": "integer", "minimum": 0},
    "note": _STR, "units": {"type": "object", "additionalProperties": _STR}, "luxsim_version": _STR,
    "run_id": _STR, "files": {"type": "array", "items": _object({"name": _STR, "sha256": _STR, "bytes": _INT})},
})
JSON_SCHEMA["required"] = [k for k in JSON_SCHEMA["required"] if k not in ("run_id", "files")]  # only in the file


def _pct(v: float) -> str:
    return f"{100 * v:.3g} %"


def recommend(rows: Sequence[TradeoffRow], tolerance_rel: float) -> tuple[str | None, str]:
    """The fastest preset whose largest error is within the tolerance.

    Parameters
    ----------
    rows : sequence of TradeoffRow
        Only ``preset``, ``wall_s`` and ``max_error_rel`` are used (not ``meets_tolerance``, so
        the same rows can be judged against another tolerance).
    tolerance_rel : float
        Largest acceptable relative error.

    Returns
    -------
    preset : str or None
        The recommended preset, None when no row meets the tolerance.
    reason : str
        One sentence; when none meets the tolerance it names the most accurate preset.
    """
    ok = [r for r in rows if r.max_error_rel <= tolerance_rel]
    if ok:
        best = min(ok, key=lambda r: r.wall_s)
        return best.preset, (f"{best.preset} is the fastest preset whose max error ({best.max_error_rel:.2%}) is within "
                             f"the tolerance ({tolerance_rel:.2%}): {best.wall_s:.2f} s, {best.peak_rss_mib:.0f} MiB")
    best = min(rows, key=lambda r: r.max_error_rel)
    return None, (f"no preset meets the tolerance ({tolerance_rel:.2%}); the most accurate is {best.preset} "
                  f"(max error {best.max_error_rel:.2%}, {best.wall_s:.2f} s): compare finer presets "
                  f"(--presets ...,high --reference reference) or loosen --tolerance")


def check_inputs(scene_path: str | os.PathLike, presets: Sequence[str] | str, reference: str, tolerance: float,
                 runs: int, seed: int) -> tuple[Path, tuple[str, ...]]:
    """Validate the arguments of :func:`run_tradeoff` (fast: nothing is solved).

    Returns
    -------
    scene : pathlib.Path
        Absolute path of the stage.
    presets : tuple of str
        The preset names (a comma-separated string is split).

    Raises
    ------
    InputError
        Missing scene file, unknown or repeated preset, tolerance not in (0, 1), runs < 1 or
        >= ``REFERENCE_SEED_OFFSET``, seed < 0; the message names the file or flag.
    """
    scene = Path(scene_path)
    if not scene.exists():
        raise InputError(str(scene_path), "scene file not found")
    if not scene.is_file():
        raise InputError(str(scene_path), "scene is not a file")
    names = tuple(p.strip() for p in (presets.split(",") if isinstance(presets, str) else presets))
    if not names or not all(names):
        raise InputError(f"--presets {','.join(names)}", "give one or more preset names separated by commas")
    for name in (*names, reference):
        if name not in PRESETS:
            flag = "--reference" if name == reference and name not in names else "--presets"
            raise InputError(f"{flag} {name}", f"unknown quality preset; choose from {', '.join(PRESETS)}")
    if len(set(names)) != len(names):
        raise InputError(f"--presets {','.join(names)}", "a preset is listed twice")
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or not 0 < tolerance < 1:
        raise InputError(f"--tolerance {tolerance}", "must be a relative error in (0, 1), e.g. 0.01 for 1 %")
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs < REFERENCE_SEED_OFFSET:
        raise InputError(f"--runs {runs}", f"must be an integer in [1, {REFERENCE_SEED_OFFSET})")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed {seed}", "must be an integer >= 0")
    return scene.absolute(), names


def _child(scene: str, preset: str, seed: int, out: multiprocessing.Queue) -> None:
    """One solve in a fresh process; puts progress, then the result or the error, on ``out``."""
    try:
        import resource

        from .pipeline import solve
        last = ["", -1.0]

        def report(stage: str, fraction: float) -> None:
            if stage != last[0] or fraction - last[1] >= 0.02:  # a few hundred messages at most
                last[:] = [stage, fraction]
                out.put(("progress", stage, float(fraction)))

        t0 = time.perf_counter()
        res = solve(scene, quality=preset, seed=seed, progress=report)
        wall = time.perf_counter() - t0
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux, bytes on macOS
        out.put(("result", {
            "wall_s": wall, "peak_rss_mib": rss / (1024.0 ** 2 if sys.platform == "darwin" else 1024.0),
            "patches": int(res.patches["count"]),
            "grids": [(g.path, np.asarray(g.illuminance_lux, float), np.asarray(g.ci95_lux, float))
                      for g in res.grids]}))
    except InputError as err:
        out.put(("input_error", err.where, err.what))
    except BaseException:  # noqa: BLE001 -- handed to the parent, which raises it
        out.put(("error", traceback.format_exc()))


def _run_in_child(scene: Path, preset: str, seed: int, report: Progress) -> dict:
    """Run :func:`_child` in a spawned process and return its result (re-raising its error)."""
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(str(scene), preset, seed, q), name=f"luxsim-tradeoff-{preset}-{seed}")
    proc.start()
    try:
        while True:
            try:
                msg = q.get(timeout=0.5)
            except queue.Empty:
                if proc.is_alive():
                    continue
                try:  # it may have put its last message just before ending
                    msg = q.get(timeout=2.0)
                except queue.Empty:
                    raise RuntimeError(f"{preset} seed {seed}: the solve's process ended with exit code "
                                       f"{proc.exitcode} and no result (out of memory?)") from None
            if msg[0] == "progress":
                report(msg[1], msg[2])
                continue
            break
        proc.join(timeout=60)
    finally:
        if proc.is_alive():
            proc.terminate()
            proc.join()
        q.close()
    if msg[0] == "input_error":
        raise InputError(msg[1], msg[2])
    if msg[0] == "error":
        raise RuntimeError(f"{preset} seed {seed} failed in its process:\n{msg[1]}")
    return msg[1]


def _compare(run: dict, ref: dict, floor_rel: float = FLOOR_REL) -> tuple[np.ndarray, np.ndarray, int]:
    """Relative errors and relative ci95 of one run against the reference, over all grids.

    Returns
    -------
    err_rel, ci95_rel : numpy.ndarray
        |E / E_ref - 1| and ci95 / E_ref at the compared sensors.
    skipped : int
        Sensors with E_ref < floor_rel × (their grid's largest E_ref).
    """
    if [(p, len(E)) for p, E, _ in run["grids"]] != [(p, len(E)) for p, E, _ in ref["grids"]]:
        raise RuntimeError("the presets' runs have different calculation grids; cannot compare them")
    errs, cis, skipped = [], [], 0
    for (_, E, ci), (_, R, _) in zip(run["grids"], ref["grids"]):
        keep = R >= floor_rel * R.max() if len(R) and R.max() > 0 else np.zeros(len(R), bool)
        skipped += int(len(R) - keep.sum())
        errs.append(np.abs(E[keep] / R[keep] - 1.0))
        cis.append(ci[keep] / R[keep])
    return np.concatenate(errs), np.concatenate(cis), skipped


def run_tradeoff(scene_path: str | os.PathLike, presets: Sequence[str] | str = ("draft", "standard", "high"),
                 reference: str = "high", tolerance: float = 0.01, runs: int = 1, seed: int = 0,
                 progress: Progress | None = None) -> TradeoffResult:
    """Run the quality presets on a scene and compare each with the most accurate run.

    Parameters
    ----------
    scene_path : str or os.PathLike
        USD stage (.usda/.usdc/.usdz).
    presets : sequence of str or str
        Presets to compare (a comma-separated string is split), in the order of the table.
    reference : str
        Preset of the reference run (seed ``seed + REFERENCE_SEED_OFFSET``).
    tolerance : float
        Largest acceptable relative error at any sensor, in (0, 1) (0.01 = 1 %).
    runs : int
        Runs per compared preset (seeds ``seed`` .. ``seed + runs - 1``): time is their median,
        memory their largest, errors the median of each run's.
    seed : int
        First seed, >= 0.
    progress : callable(stage: str, fraction: float), optional
        Told ``"<preset> seed <n>: <solve stage>"`` and the fraction of all runs done.

    Returns
    -------
    TradeoffResult

    Raises
    ------
    InputError
        Bad arguments (see :func:`check_inputs`), a stage the solver rejects, or no sensor lit in
        the reference run.
    RuntimeError
        A run's process failed otherwise (its traceback is in the message).
    """
    scene, names = check_inputs(scene_path, presets, reference, tolerance, runs, seed)
    report = progress or (lambda stage, fraction: None)
    seeds = tuple(range(seed, seed + runs))
    ref_seed = seed + REFERENCE_SEED_OFFSET
    jobs = [(reference, ref_seed)] + [(p, s) for p in names for s in seeds]
    done = []
    for i, (preset, s) in enumerate(jobs):
        def child_report(stage: str, fraction: float, i: int = i, preset: str = preset, s: int = s) -> None:
            report(f"{preset} seed {s}: {stage}", (i + min(max(fraction, 0.0), 1.0)) / len(jobs))
        done.append(_run_in_child(scene, preset, s, child_report))
    report("done", 1.0)
    ref, results = done[0], done[1:]
    rows, skipped, compared = [], 0, 0
    for k, name in enumerate(names):
        mine = results[k * runs:(k + 1) * runs]
        cmp = [_compare(r, ref) for r in mine]
        skipped, compared = cmp[0][2], len(cmp[0][0])
        if compared == 0:
            raise InputError(str(scene_path), f"no sensor is lit in the {reference} run; nothing to compare")
        max_err = statistics.median(float(e.max()) for e, _, _ in cmp)
        rows.append(TradeoffRow(
            preset=name, patches=int(statistics.median_low(r["patches"] for r in mine)),
            wall_s=statistics.median(r["wall_s"] for r in mine), peak_rss_mib=max(r["peak_rss_mib"] for r in mine),
            max_error_rel=max_err, mean_error_rel=statistics.median(float(e.mean()) for e, _, _ in cmp),
            ci95_median_rel=statistics.median(float(np.median(c)) for _, c, _ in cmp),
            meets_tolerance=bool(max_err <= tolerance), seeds=seeds))
    chosen, reason = recommend(rows, tolerance)
    note = (f"errors are relative to the {reference} preset run with seed {ref_seed}; they leave out the "
            f"reference's own error" + (f"; the {reference} row is the difference between two of its seeds "
                                        f"(Monte Carlo noise, not patch-size bias)" if reference in names else ""))
    return TradeoffResult(scene=str(scene), tolerance_rel=float(tolerance), runs=runs, rows=tuple(rows),
                          recommended=chosen, reason=reason, reference=reference, reference_seed=ref_seed,
                          reference_wall_s=ref["wall_s"], reference_peak_rss_mib=ref["peak_rss_mib"],
                          reference_patches=ref["patches"], sensors_compared=compared, sensors_skipped=skipped,
                          note=note)

