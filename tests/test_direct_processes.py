"""Forked workers for the per-luminaire direct-light calls (luxsim/processes.py): the same bits as
one process, results in order, a worker's error reaches the caller."""

import os

import numpy as np
import pytest

import luxsim
import luxsim.transport.light_culling as lc
from luxsim.processes import default_processes, map_in_processes
from scenes import box_surfaces, grid, merge_surfaces, rect_emitter, scene

#: Only where the platform cannot fork (Windows): luxsim then keeps every call in one process
#: (default_processes() == 1), so there are no workers to test; the tests without it run everywhere.
needs_fork = pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(),
                                reason="no fork on this platform: luxsim runs the direct light in one process, no workers to test")


def _square(x, y):
    return (x * x + y, os.getpid())


@needs_fork
def test_map_in_processes_keeps_the_order_and_runs_in_workers():
    items = [(i, 3) for i in range(40)]
    out = map_in_processes(_square, items, processes=2, min_tasks=2)
    assert [r[0] for r in out] == [i * i + 3 for i in range(40)]
    assert os.getpid() not in {r[1] for r in out}  # every call ran in a worker
    serial = map_in_processes(_square, items, processes=1)
    assert {r[1] for r in serial} == {os.getpid()}


def _boom(i):
    if i == 7:
        raise ValueError("luminaire 7 failed")
    return i


@needs_fork
def test_a_workers_error_reaches_the_caller():
    with pytest.raises(ValueError, match="luminaire 7"):
        map_in_processes(_boom, [(i,) for i in range(20)], processes=2, min_tasks=2)


@needs_fork
def test_env_sets_the_number_of_workers(monkeypatch):
    monkeypatch.setenv("LUXSIM_PROCESSES", "3")
    assert default_processes() == 3
    monkeypatch.setenv("LUXSIM_PROCESSES", "1")
    assert default_processes() == 1


def test_a_daemonic_process_runs_the_calls_itself(monkeypatch):
    """A Dask worker (luxsim batch) is daemonic: multiprocessing refuses it children, so the calls
    stay in it whatever LUXSIM_PROCESSES says."""
    import multiprocessing
    monkeypatch.setenv("LUXSIM_PROCESSES", "2")
    monkeypatch.setattr(multiprocessing.current_process(), "_config",
                        dict(multiprocessing.current_process()._config, daemon=True))
    assert multiprocessing.current_process().daemon
    assert default_processes() == 1
    out = map_in_processes(_square, [(i, 0) for i in range(80)], min_tasks=2)
    assert {r[1] for r in out} == {os.getpid()}


def _room():
    lights = [rect_emitter((x, y, 2.79), (0.4, 0.4), flux_lm=1500.0, path=f"/L{i}{j}")
              for i, x in enumerate((0.7, 2.0, 3.3)) for j, y in enumerate((0.7, 2.0, 3.3))]
    pts = [[x, y, 0.8] for x in (0.5, 1.5, 2.5, 3.5) for y in (0.5, 1.5, 2.5, 3.5)]
    desks = [box_surfaces((1.2, 0.6, 0.05), (x, y, 1.2), inward=False) for x, y in ((0.4, 1.0), (2.2, 2.6))]
    return scene(merge_surfaces(box_surfaces((4.0, 4.0, 2.8)), *desks), lights,  # desks cast penumbrae
                 [grid(pts, [[0, 0, 1]] * len(pts))], rho=0.5)


@needs_fork
def test_a_solve_gives_the_same_bits_in_workers_and_in_one_process(monkeypatch):
    """Nine luminaires at draft (culling and roulette on): every per-luminaire call in two forked
    workers (MIN_TASKS lowered so this small room uses them) against all in this process."""
    monkeypatch.setattr(lc, "MIN_TASKS", 1)
    calls = []
    real = lc.map_in_processes
    monkeypatch.setattr(lc, "map_in_processes", lambda *a, **k: calls.append(len(a[1])) or real(*a, **k))
    monkeypatch.setenv("LUXSIM_PROCESSES", "2")
    a = luxsim.solve(_room(), quality="draft", seed=5, mesh_error=False)
    assert calls and max(calls) >= 9  # the workers did run the calls
    monkeypatch.setenv("LUXSIM_PROCESSES", "1")
    b = luxsim.solve(_room(), quality="draft", seed=5, mesh_error=False)
    for ga, gb in zip(a.grids, b.grids):
        assert np.array_equal(ga.illuminance_lux, gb.illuminance_lux)
        assert np.array_equal(ga.ci95_lux, gb.ci95_lux)
    assert np.array_equal(a.internals["direct_lux"], b.internals["direct_lux"])
    sampled = np.concatenate([g.extra["ci95_shadow_lux"] for g in a.grids])
    assert np.count_nonzero(sampled) >= 4  # some penumbrae were sampled: the streams matter


_THREADED_CHILD_SCRIPT = r"""
import sys
sys.path.insert(0, {tests!r})
import numpy as np
import luxsim, luxsim.raycast as rc, luxsim.transport.light_culling as lc
from test_direct_processes import _room
rc._MIN_BATCH = 8   # every shadow-ray query is cut into several batches: the pool is used
lc.MIN_TASKS = 1    # and this small room's calls run in workers
[f.result() for f in [rc.thread_pool(2).submit(abs, -k) for k in range(4)]]  # the parent's pool has threads
r = luxsim.solve(_room(), quality="draft", seed=5, mesh_error=False)
print("ok", float(np.concatenate([g.illuminance_lux for g in r.grids]).sum()))
"""


@needs_fork
def test_workers_cast_their_rays_themselves_not_on_the_parents_pool_threads():
    """A forked worker has no pool threads: a caster built with 2 threads must cast in the
    worker's own thread (luxsim.raycast.forked_worker_reset), or the query waits for ever.  Run in
    a subprocess with a timeout, so a regression fails instead of hanging the suite."""
    import subprocess
    import sys
    from pathlib import Path
    env = dict(os.environ, LUXSIM_THREADS="2", LUXSIM_PROCESSES="2")
    code = _THREADED_CHILD_SCRIPT.format(tests=str(Path(__file__).parent))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, env=env)
    assert r.returncode == 0 and r.stdout.startswith("ok"), r.stderr[-2000:]
