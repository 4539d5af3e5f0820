"""Worker processes for the per-luminaire direct-light calls, which hold the GIL.

The direct light is evaluated one luminaire at a time, each call vectorised over its receivers
(:func:`luxsim.transport.light_culling.culled_direct`).  Its shadow rays release the GIL, but the
small numpy steps around them do not, so two threads gain little (n = 8 draft open plan: 1.14x;
docs/scale.md).  Forked workers run those calls side by side instead: a worker inherits the
prepared state (the Embree scene, the luminaire models, the receivers) by ``fork``, copy-on-write,
so nothing but the task number goes in and the result arrays come back.

Determinism: each call gets its own random stream, spawned from the stage's seed sequence before
the fork, so the results are the same bits whatever the number of workers (a test checks it).

Workers are single-threaded (``LUXSIM_THREADS=1`` and every ray caster's queries in the calling
thread, :func:`luxsim.raycast.forked_worker_reset`: the parent's pool threads do not exist in a
forked child, so a query handed to them would wait for ever), ignore SIGINT and take SIGTERM's default action, so an interrupted or terminated
run ends as its parent does (docs/error-contract.md), without a worker's traceback.

``LUXSIM_PROCESSES``: the number of workers (default: :func:`luxsim.raycast.default_threads`;
``1`` runs every call in the calling process).  Only ``fork`` platforms (Linux) use workers, and
not from a daemonic process (a Dask worker of ``luxsim batch``: it may not have children).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from typing import Any, Callable, Sequence

from .raycast import default_threads, forked_worker_reset

__all__ = ["default_processes", "map_in_processes", "MIN_TASKS"]

#: Fewer calls than this run in the calling process: forking costs ~0.1 s at a few GiB.
MIN_TASKS = 64

_JOB: list = [None]  # (function, items), set just before the fork; the workers read it


def default_processes() -> int:
    """Worker processes for the direct light: ``LUXSIM_PROCESSES`` if set, else the threads'
    number (:func:`luxsim.raycast.default_threads`); 1 where ``fork`` is not available or in a
    daemonic process (which may not have children)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if multiprocessing.current_process().daemon:  # e.g. a Dask worker (luxsim batch): no children allowed
        return 1
    env = os.environ.get("LUXSIM_PROCESSES", "")
    if env.strip().isdigit() and int(env) >= 1:
        return int(env)
    return default_threads()


def _worker_init() -> None:
    forked_worker_reset()  # the ray casters' pool threads are not in this process
    os.environ["LUXSIM_THREADS"] = "1"
    os.environ["LUXSIM_PROCESSES"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _worker_run(i: int) -> tuple[int, Any]:
    fn, items = _JOB[0]
    return i, fn(*items[i])


def map_in_processes(fn: Callable[..., Any], items: Sequence[tuple], processes: int | None = None,
                     min_tasks: int = MIN_TASKS) -> list:
    """``[fn(*item) for item in items]``, in forked worker processes when there are enough items.

    Parameters
    ----------
    fn : callable
        Any function (it is not pickled: the workers inherit it); its results are pickled back.
    items : sequence of tuples
        The arguments of each call (inherited too).
    processes : int, optional
        Default :func:`default_processes`.
    min_tasks : int
        Fewer items run in the calling process, one after another.

    Returns
    -------
    list
        The results, in the order of ``items``.
    """
    n = default_processes() if processes is None else int(processes)
    if n <= 1 or len(items) < max(min_tasks, 2):
        return [fn(*it) for it in items]
    out: list = [None] * len(items)
    _JOB[0] = (fn, items)
    try:
        ctx = multiprocessing.get_context("fork")
        with ctx.Pool(n, initializer=_worker_init) as pool:
            chunk = max(1, len(items) // (8 * n))
            for i, res in pool.imap_unordered(_worker_run, range(len(items)), chunksize=chunk):
                out[i] = res
    finally:
        _JOB[0] = None
    return out
