"""A Dask ``distributed`` client for ``luxsim batch`` and ``luxsim calibrate``: a running scheduler or
a ``LocalCluster`` started for the run (the ``distributed`` extra)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from .errors import InputError

__all__ = ["dask_client", "CONNECT_TIMEOUT_S"]

#: How long to try to reach a running scheduler before giving up, s.
CONNECT_TIMEOUT_S = 30.0


@contextmanager
def dask_client(scheduler: str | None, n_workers: int, *, serial_hint: str = "(or run with --serial)"
                ) -> Iterator[tuple[object, dict]]:
    """A connected ``distributed.Client``, closed (with its ``LocalCluster``) on exit.

    Parameters
    ----------
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``); None starts a ``LocalCluster``.
    n_workers : int
        Workers of the ``LocalCluster`` (one process and one thread each); unused with ``scheduler``.
    serial_hint : str
        How to run without Dask, appended to the message when ``distributed`` is not installed.

    Yields
    ------
    (distributed.Client, dict)
        The client and where it runs: ``{"scheduler": ADDRESS, "workers": n}`` (the workers
        connected when the client was made) or ``{"scheduler": "LocalCluster", "workers": n}``.

    Raises
    ------
    InputError
        ``distributed`` is not installed (names ``--scheduler``), or the scheduler cannot be
        reached within :data:`CONNECT_TIMEOUT_S` (names the address).

    Notes
    -----
    The ``LocalCluster``'s workers start without the ``MALLOC_TRIM_THRESHOLD_=65536`` that Dask's
    nanny sets by default (its other variables, one BLAS / OpenMP thread, are kept): with it, glibc
    fixes its mmap threshold, so every array above 128 KiB is mapped and unmapped again, and a
    worker took 500-680 page faults and 1.8-2x the time of this process for one calibration
    re-solve of a small room (docs/batch.md); without it, < 1 fault and 1.0-1.2x.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - depends on the environment
        raise InputError("--scheduler", "Dask distributed is not installed: pip install 'luxsim[distributed]' "
                                        + serial_hint) from None
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as err:
            raise InputError(scheduler, f"cannot connect to the Dask scheduler: {err}") from None
        info = {"scheduler": scheduler, "workers": len(client.nthreads())}
    else:
        import dask

        env = {k: v for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
               if k != "MALLOC_TRIM_THRESHOLD_"}
        with dask.config.set({"distributed.nanny.pre-spawn-environ": env}):  # read when the nannies are made
            cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        info = {"scheduler": "LocalCluster", "workers": n_workers}
    try:
        yield client, info
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
