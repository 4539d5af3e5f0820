"""Many stages in one run: serially, or on a Dask ``distributed`` cluster (the ``distributed`` extra).

A batch is a list of stages (a building's rooms, a pipeline's shots, design options), each solved
by :func:`luxsim.pipeline.solve` with the same preset and seed and written to its own folder under
the batch's output folder, plus ``batch.json`` (one record per stage: status, folder, grid
statistics, the sha256 of every file written, wall time).

Determinism: a stage's numbers depend only on the stage, the preset and the seed (every random
stream is derived from the seed, :mod:`luxsim.seeds`), never on which worker ran it or in which
order, so a batch on a cluster gives the same bytes as a serial run (``timings_s`` aside).

Failure isolation: a stage that fails (bad input, or any exception) is recorded with its message and
exit status; the other stages still run.  The batch's own status is the worst of its stages'
(0 all solved, 2 some stage had bad input, 1 some stage failed otherwise).

Remote schedulers: workers write the stage folders themselves, so the stage files and the output
folder must be on a filesystem the workers share (as for any file-based Dask batch); paths are made
absolute before submission.
"""

from __future__ import annotations

import json
import os
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .dask_client import dask_client
from .errors import InputError, LuxsimError
from .output_set import sha256_file

__all__ = ["StageJob", "stage_folder_names", "run_stage", "run_batch", "BATCH_EXIT_OK", "BATCH_EXIT_BAD_INPUT",
           "BATCH_EXIT_FAILED"]

BATCH_EXIT_OK = 0
BATCH_EXIT_FAILED = 1
BATCH_EXIT_BAD_INPUT = 2


@dataclass(frozen=True)
class StageJob:
    """One stage of a batch: what to solve and where to write it.

    Attributes
    ----------
    scene : str
        Absolute path of the USD stage.
    out_dir : str
        Absolute path of the stage's output folder.
    quality : str
        Preset name.
    seed : int
        Seed (the same for every stage of a batch).
    options : dict
        Further keyword arguments of :func:`luxsim.pipeline.solve` (quality knobs).
    """

    scene: str
    out_dir: str
    quality: str = "standard"
    seed: int = 0
    options: dict = field(default_factory=dict)


def stage_folder_names(scenes: Sequence[str]) -> list[str]:
    """A distinct output-folder name per stage: the file stem, ``-2``, ``-3`` ... on collisions."""
    names: list[str] = []
    seen: dict[str, int] = {}
    for s in scenes:
        stem = Path(s).stem or "stage"
        k = seen.get(stem, 0) + 1
        seen[stem] = k
        names.append(stem if k == 1 else f"{stem}-{k}")
    return names


def run_stage(job: StageJob) -> dict:
    """Solve one stage and write its files; never raises (a failure becomes the record).

    Returns
    -------
    dict
        ``scene``, ``out_dir``, ``status`` (``ok`` | ``bad input`` | ``failed``), ``exit_status``
        (0 / 2 / 1), ``error`` (one line, or None), ``grids`` (path and stats per grid),
        ``files`` (name -> sha256), ``time_s`` (wall time, s), ``worker`` (host:pid).
    """
    from .pipeline import solve

    t0 = time.perf_counter()
    rec: dict = {"scene": job.scene, "out_dir": job.out_dir, "status": "ok", "exit_status": BATCH_EXIT_OK,
                 "error": None, "grids": [], "files": {}, "worker": f"{os.uname().nodename}:{os.getpid()}"}
    try:
        res = solve(job.scene, quality=job.quality, seed=job.seed, **job.options)
        paths = res.write(job.out_dir)
        rec["grids"] = [{"path": g.path, "stats": g.stats} for g in res.grids]
        rec["files"] = {Path(p).name: sha256_file(p) for p in paths.values()}
        rec["warnings"] = list(res.warnings)
    except LuxsimError as err:
        rec.update(status="bad input", exit_status=BATCH_EXIT_BAD_INPUT, error=str(err))
    except Exception as err:  # isolate: one stage's crash must not stop the batch
        rec.update(status="failed", exit_status=BATCH_EXIT_FAILED,
                   error=f"{type(err).__name__}: {err}", traceback=traceback.format_exc())
    rec["time_s"] = time.perf_counter() - t0
    return rec


def _jobs(scenes: Sequence[str], out: Path, quality: str, seed: int, options: dict) -> list[StageJob]:
    names = stage_folder_names(scenes)
    return [StageJob(str(Path(s).absolute()), str((out / n).absolute()), quality, seed, dict(options))
            for s, n in zip(scenes, names)]


def _check_inputs(scenes: Sequence[str]) -> None:
    if not scenes:
        raise InputError("batch", "no stages given")
    for s in scenes:
        if not Path(s).is_file():
            raise InputError(s, "stage file not found")


def _run_serial(jobs: list[StageJob], on_done: Callable[[dict], None]) -> list[dict]:
    out = []
    for j in jobs:
        rec = run_stage(j)
        on_done(rec)
        out.append(rec)
    return out


def _run_dask(jobs: list[StageJob], scheduler: str | None, n_workers: int,
              on_done: Callable[[dict], None]) -> tuple[list[dict], dict]:
    with dask_client(scheduler, n_workers) as (client, info):
        from distributed import as_completed  # installed: dask_client checked

        futures = client.map(run_stage, jobs, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        records: list[dict | None] = [None] * len(jobs)
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                rec = fut.result()
            except Exception as err:  # a worker died: record it, go on with the others
                rec = {"scene": jobs[i].scene, "out_dir": jobs[i].out_dir, "status": "failed",
                       "exit_status": BATCH_EXIT_FAILED, "error": f"worker lost: {type(err).__name__}: {err}",
                       "grids": [], "files": {}}
            records[i] = rec
            on_done(rec)
    return [r for r in records if r is not None], info


def run_batch(scenes: Sequence[str], out_dir: str | os.PathLike, *, quality: str = "standard", seed: int = 0,
              scheduler: str | None = None, serial: bool = False, n_workers: int = 2,
              options: dict | None = None, on_done: Callable[[dict], None] | None = None) -> dict:
    """Solve many stages and write ``OUT/<stem>/...`` per stage plus ``OUT/batch.json``.

    Parameters
    ----------
    scenes : sequence of str
        USD stage paths.
    out_dir : path
        Batch output folder.
    quality, seed
        Preset and seed used for every stage.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default a ``LocalCluster``.
    serial : bool
        Run in this process, one stage after another (no Dask).
    n_workers : int
        Workers of the default ``LocalCluster`` (one thread each: a solve already uses the cores
        it is given).
    options : dict, optional
        Further :func:`luxsim.pipeline.solve` keywords.
    on_done : callable(record), optional
        Called as each stage finishes (progress).

    Returns
    -------
    dict
        What ``batch.json`` holds: ``stages`` (records in input order, :func:`run_stage`),
        ``exit_status`` (the worst), ``counts``, ``executor``, ``time_s``.
    """
    _check_inputs(scenes)
    from .quality import get_quality

    get_quality(quality)  # a bad preset is one error before any stage runs
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = _jobs(scenes, out, quality, seed, options or {})
    cb = on_done or (lambda rec: None)
    t0 = time.perf_counter()
    if serial:
        records, info = _run_serial(jobs, cb), {"scheduler": "serial"}
    else:
        records, info = _run_dask(jobs, scheduler, n_workers, cb)
    status = max((r["exit_status"] for r in records), key=lambda s: {0: 0, 1: 2, 2: 1}[s], default=0)
    counts = {k: sum(r["status"] == k for r in records) for k in ("ok", "bad input", "failed")}
    report = {"quality": quality, "seed": seed, "options": options or {}, "executor": info,
              "stages": records, "counts": counts, "exit_status": status, "time_s": time.perf_counter() - t0}
    tmp = out / ".batch.json.tmp"
    tmp.write_text(json.dumps(report, indent=1, default=str))
    os.replace(tmp, out / "batch.json")
    return report
