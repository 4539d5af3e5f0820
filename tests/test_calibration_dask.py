"""``luxsim calibrate`` on Dask: the chain evaluated on a 2-worker LocalCluster is the serial chain
bit for bit (chain, log probability, blobs, evaluations); the BLAS reductions agree between this
process and a worker; a bad ``--scheduler`` / ``--workers`` is exit 2 naming the flag or address.

The independent path is the serial chain (emcee's own ``map`` in this process); what is checked is
that distributing the evaluations changes nothing.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytest.importorskip("distributed")

from calibration_rooms import reading_points, room_model, scene_room, usd_room, write_readings_csv  # noqa: E402
from luxsim.calibration.pool import one_blas_thread  # noqa: E402
from luxsim.calibration.posterior import calibrate  # noqa: E402
from luxsim.calibration.predictor import Predictor  # noqa: E402
from luxsim.dask_client import dask_client  # noqa: E402
from luxsim_cli.main import main  # noqa: E402


_MALLOC_TRIM_AT_IMPORT = os.environ.get("MALLOC_TRIM_THRESHOLD_")


@pytest.fixture(scope="module")
def client():
    with dask_client(None, 2) as (c, info):
        assert info == {"scheduler": "LocalCluster", "workers": 2}
        yield c


def _problem():
    """The posterior test's room and readings: synthetic, from the predictor at known parameters + 1 % noise."""
    sc, fast, nom = scene_room()
    model = room_model(fast)
    pred = Predictor(fast, nom)
    R, f, _ = model.inputs(np.array([1.7, 1.06, 0.95]))
    E = pred(R, f)
    sg = 0.01 * E
    y = E + np.random.default_rng(4).normal(size=E.shape) * sg
    return fast, nom, model, np.arange(len(E)), y, sg


def test_chain_on_a_2_worker_local_cluster_equals_the_serial_chain(client):
    """40 steps x 8 walkers (320 likelihood evaluations, 81 maps of 4 walkers in 2 chunks)."""
    fast, nom, model, sel, y, sg = _problem()
    kw = dict(seed=5, n_walkers=8, max_steps=40, n_ppc=200)
    p_serial, p_dask = Predictor(fast, nom), Predictor(fast, nom)
    serial = calibrate(p_serial, model, sel, y, sg, **kw)
    dask = calibrate(p_dask, model, sel, y, sg, client=client, **kw)
    a, b = serial["chain"], dask["chain"]
    assert a.chain.shape == (40, 8, 3)
    assert np.array_equal(a.chain, b.chain)
    assert np.array_equal(a.log_prob, b.log_prob)
    assert np.array_equal(a.blobs, b.blobs, equal_nan=True)
    assert np.array_equal(a.acceptance, b.acceptance)
    assert serial["p_ppc"] == dask["p_ppc"] and serial["chi2_min"] == dask["chi2_min"]
    assert serial["pool"] is None
    pool = dask["pool"]
    assert pool["chunks_per_map"] == 2 and pool["maps"] >= 2 * 40
    # every evaluation of the chain ran on a worker and is counted once
    assert p_dask.n_evaluations == p_serial.n_evaluations
    assert pool["worker_evaluations"] == p_serial.n_evaluations - 8  # the 8 walkers' starting points ran here


def _dots(vs):
    with one_blas_thread():
        return [float(v @ v) for v in vs]


def test_blas_reductions_agree_between_this_process_and_a_worker(client):
    """OpenBLAS splits dot products above ~10^4 entries over its threads and the partial sums change
    the last bits; the chain's evaluations run with one BLAS thread here as on the workers."""
    from threadpoolctl import threadpool_info

    # (on a machine whose BLAS has one thread anyway the sums agree for that reason; the check stays)
    assert any(i["user_api"] == "blas" for i in threadpool_info())
    rng = np.random.default_rng(0)
    vs = [rng.standard_normal(n) for n in (20_000, 50_000, 100_000, 200_000) for _ in range(3)]
    here = _dots(vs)
    there = client.submit(_dots, vs, pure=False).result()
    assert here == there


def _worker_env():
    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OPENBLAS_NUM_THREADS")


def test_local_cluster_workers_start_without_dasks_malloc_trim_threshold(client):
    """With Dask's MALLOC_TRIM_THRESHOLD_=65536 a worker page-faults on every re-solve (docs/batch.md)."""
    # the workers inherit this process's environment as it was before any cluster started (a nanny
    # copies its variables into this process too): normally unset; Dask's 65536 must not be added
    assert set(client.run(_worker_env).values()) == {(_MALLOC_TRIM_AT_IMPORT, "1")}


def _stage_and_readings(tmp_path):
    pts, nrm = reading_points()
    stage = usd_room(tmp_path / "room.usda")
    csv_ = write_readings_csv(tmp_path / "readings.csv", pts, nrm, np.full(len(pts), 300.0), cls="B")
    return stage, csv_


def test_unreachable_scheduler_and_bad_workers_are_bad_input(tmp_path, capsys, monkeypatch):
    import luxsim.dask_client

    monkeypatch.setattr(luxsim.dask_client, "CONNECT_TIMEOUT_S", 2.0)
    stage, csv_ = _stage_and_readings(tmp_path)
    base = ["calibrate", str(stage), "--measurements", str(csv_), "--out", str(tmp_path / "o")]
    assert main(base + ["--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "tcp://127.0.0.1:1" in err and "cannot connect to the Dask scheduler" in err
    assert main(base + ["--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert main(base + ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "--workers" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_report_records_where_the_chain_ran(tmp_path):
    """``--workers 2``: report.json names the LocalCluster and counts the workers' evaluations."""
    stage, csv_ = _stage_and_readings(tmp_path)
    out = tmp_path / "cal"
    main(["calibrate", str(stage), "--measurements", str(csv_), "--out", str(out), "--quality", "draft",
          "--walkers", "6", "--max-time", "0.1", "--workers", "2"])
    rep = json.loads((out / "report.json").read_text())
    ex = rep["calibration"]["executor"]
    assert ex["scheduler"] == "LocalCluster" and ex["workers"] == 2 and ex["chunks_per_map"] == 2
    metrics = rep["cases"][0]["metrics"]
    assert metrics["executor"] == ex
    assert ex["worker_evaluations"] > 0 and metrics["evaluations"] >= ex["worker_evaluations"]
