"""emcee's likelihood evaluations on a Dask cluster (:class:`WalkerPool`), and one BLAS thread for
them wherever they run (:func:`one_blas_thread`), so a chain on a cluster equals the serial chain.

emcee draws every random number of a step (the move, the walkers it pairs, the acceptance) in the
sampler, before and after it maps the log probability over the proposed positions; the map
itself only evaluates.  So with a log probability that is a deterministic function of theta, the
chain depends on where the evaluations ran only through the bits of the evaluations.  Those are the
same on every process *if* the BLAS reductions in the re-solve run on the same number of threads:
OpenBLAS splits the dot products of vectors above ~10^4 entries over its threads, and the partial
sums change the last bits (measured here: ``v @ v`` for 20 000 entries differs between 1 and 2
threads).  Dask's nanny starts workers with ``OPENBLAS_NUM_THREADS=1``; the chain's evaluations in
this process and on the workers therefore all run with one BLAS thread.  (The sparse products of
the re-solve are single-threaded in any case; docs/scale.md measured one BLAS thread to be faster
for these vector sizes on a busy machine.)
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

import numpy as np

__all__ = ["WalkerPool", "one_blas_thread"]

_CONTROLLER = None  # one threadpoolctl controller per process, made at first use (the BLAS is loaded then)


@contextmanager
def one_blas_thread() -> Iterator[None]:
    """Run the block with every loaded BLAS library limited to one thread (threadpoolctl).

    The previous limits are restored on exit.
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        yield


def _evaluate_chunk(func: Callable, thetas: list) -> tuple[list, int, float]:
    """On a worker: ``func`` at each theta in order, with the evaluations its ``counters()`` saw.

    Returns
    -------
    (list, int, float)
        The results in the order of ``thetas``, the evaluations counted and their time, s.
    """
    counters = getattr(func, "counters", None)
    n0, t0 = counters() if counters else (0, 0.0)
    with one_blas_thread():
        out = [func(t) for t in thetas]
    n1, t1 = counters() if counters else (0, 0.0)
    return out, n1 - n0, t1 - t0


def _unwrap(func: Callable) -> Callable:
    """The user's function inside emcee's ``_FunctionWrapper`` (when it adds no arguments)."""
    inner = getattr(func, "f", None)
    if inner is not None and not getattr(func, "args", None) and not getattr(func, "kwargs", None):
        return inner
    return func


class WalkerPool:
    """An emcee ``pool``: the log probability scattered to every worker once, walkers mapped in chunks.

    Each ``map`` (emcee calls it for each half of the ensemble in a step) splits the positions
    into ``n_chunks`` contiguous chunks, submits one task per chunk against the scattered function
    and gathers the results in walker order.

    Parameters
    ----------
    client : distributed.Client
    func : callable
        The log probability emcee is given; ``map`` evaluates only it.
    shipped : callable, optional
        What the workers evaluate in its place (default ``func``): an equal function that pickles
        (e.g. :meth:`luxsim.calibration.posterior.LogPosterior.for_workers`).  Scattered with
        ``broadcast=True`` when the pool is made.
    n_chunks : int, optional
        Tasks per ``map`` (default: the workers connected now, at least 1).

    Attributes
    ----------
    n_maps : int
    map_time_s : float
        Wall time in ``map`` (submit, evaluate, gather), s.
    scatter_time_s : float
        Wall time of the scatter, s.
    n_evaluations : int
        Evaluations the workers counted (``shipped.counters()``, when it has one).
    eval_time_s : float
        Their time summed over the workers, s.
    """

    def __init__(self, client, func: Callable, *, shipped: Callable | None = None, n_chunks: int | None = None) -> None:
        self.client = client
        self.func = func
        t = time.perf_counter()
        self._remote = client.scatter(func if shipped is None else shipped, broadcast=True, hash=False)
        self.scatter_time_s = time.perf_counter() - t
        self.n_chunks = max(1, int(n_chunks or len(client.nthreads())))
        self.n_maps = 0
        self.map_time_s = 0.0
        self.n_evaluations = 0
        self.eval_time_s = 0.0

    def map(self, func: Callable, iterable: Iterable) -> list:
        """``[func(x) for x in iterable]``, evaluated on the workers, in the input order.

        Parameters
        ----------
        func : callable
            The pool's ``func`` (or emcee's wrapper around it).
        iterable : iterable of ndarray (d,)
            Walker positions.

        Returns
        -------
        list
            One result per position, in order.

        Raises
        ------
        TypeError
            ``func`` is not the function the pool scattered.
        """
        if _unwrap(func) is not self.func:
            raise TypeError("WalkerPool.map evaluates only the function it scattered")
        thetas = [np.asarray(x) for x in iterable]
        if not thetas:
            return []
        t = time.perf_counter()
        edges = np.linspace(0, len(thetas), min(self.n_chunks, len(thetas)) + 1).astype(int)
        futures = [self.client.submit(_evaluate_chunk, self._remote, thetas[a:b], pure=False)
                   for a, b in zip(edges[:-1], edges[1:])]
        out: list = []
        for res, n, dt in self.client.gather(futures):
            out.extend(res)
            self.n_evaluations += n
            self.eval_time_s += dt
        self.n_maps += 1
        self.map_time_s += time.perf_counter() - t
        return out

    def summary(self) -> dict:
        """The pool's numbers for the report: chunks, maps, wall time in maps and the scatter (s)."""
        return {"chunks_per_map": self.n_chunks, "maps": self.n_maps, "map_time_s": self.map_time_s,
                "scatter_time_s": self.scatter_time_s, "worker_evaluations": self.n_evaluations,
                "worker_eval_time_s": self.eval_time_s}
