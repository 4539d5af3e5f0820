#!/usr/bin/env python
"""The calibration chain serially and on a Dask LocalCluster: wall time, and the chains compared.

Usage::

    python benchmarks/calibrate_dask.py [--scene room|office] [--quality draft] [--steps 100]
                                        [--walkers 8] [--workers 2 | --scheduler ADDRESS] [--seed 3]

``room``: the calibration tests' 4 x 3 x 2.8 m room (tests/calibration_rooms.py, two materials, one
panel, 6 sensors); ``office``: the shipped office example (luxsim/examples/office.usda, 55 sensors).
The scene is prepared once at ``--quality`` (no nominal anchor); the parameters are a global flux
scale (log-uniform) and one reflectance scale per material (normal, 5 %), the readings the
prediction at known parameters plus 1 % noise.  The same chain (``--steps`` x ``--walkers``, seed)
runs serially and on a ``--workers`` LocalCluster (or ``--scheduler ADDRESS``'s workers); it prints both wall times, the time per
likelihood evaluation in each, the pool's wall time per map, and whether the chains are identical.
Not in the cluster's time: its start and luxsim's import on the workers (``luxsim calibrate``
starts the cluster before it prepares the scene, and its workers import luxsim as they start);
the scatter is in it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


def _problem(scene: str, quality: str):
    from luxsim.calibration.model import ParameterModel
    from luxsim.calibration.predictor import Predictor
    from luxsim.calibration.priors import Parameter, Prior
    from luxsim.pipeline import prepare

    if scene == "room":
        from calibration_rooms import scene_room

        sc = scene_room()[0]
    else:
        from importlib import resources

        from luxsim.usd.read import read_stage

        sc = read_stage(str(resources.files("luxsim.examples").joinpath("office.usda")))
    fast = prepare(sc, quality, seed=1)
    n_lum = len(sc.luminaires)
    params = [Parameter("flux", "flux_scale", Prior("loguniform", 0.1, 10.0), 1.0, tuple(range(n_lum)))]
    params += [Parameter(f"rho{k}", "reflectance_scale", Prior("normal", 1, 0.05, lower=0), 1.0, (k,))
               for k in range(len(sc.materials))]
    model = ParameterModel(params, fast.reflectance_81, n_lum)
    pred = Predictor(fast)
    truth = np.array([0.9] + [1.03] * len(sc.materials))
    R, f, _ = model.inputs(truth)
    E = pred(R, f)
    sg = 0.01 * E + 1e-3
    y = E + np.random.default_rng(4).normal(size=E.shape) * sg
    return fast, model, np.arange(len(E)), y, sg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="room", choices=("room", "office"))
    ap.add_argument("--quality", default="draft", help="preset of the chain's re-solves (default draft)")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--walkers", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers (default 2)")
    ap.add_argument("--scheduler", default=None, help="a running Dask scheduler instead of a LocalCluster")
    ap.add_argument("--seed", type=int, default=3)
    args = ap.parse_args(argv)

    from luxsim.calibration.posterior import calibrate
    from luxsim.calibration.predictor import Predictor
    from luxsim.dask_client import dask_client

    fast, model, sel, y, sg = _problem(args.scene, args.quality)
    print(f"{args.scene} at {args.quality}: {fast.patches.n} patches, {len(sel)} sensors, {model.ndim} parameters; "
          f"chain {args.steps} steps x {args.walkers} walkers, seed {args.seed}")
    kw = dict(seed=args.seed, n_walkers=args.walkers, max_steps=args.steps, n_ppc=200)
    p_s = Predictor(fast)
    t = time.perf_counter()
    serial = calibrate(p_s, model, sel, y, sg, **kw)
    t_s = time.perf_counter() - t
    print(f"serial:             {t_s:7.2f} s  ({p_s.n_evaluations} evaluations, "
          f"{1e3 * p_s.eval_time_s / p_s.n_evaluations:.1f} ms each)")
    t = time.perf_counter()
    with dask_client(args.scheduler, args.workers) as (client, info):
        t_c = time.perf_counter() - t
        t = time.perf_counter()
        client.run(importlib.import_module, "luxsim.calibration.posterior")
        t_i = time.perf_counter() - t
        p_d = Predictor(fast)
        t = time.perf_counter()
        dask = calibrate(p_d, model, sel, y, sg, client=client, **kw)
        t_d = time.perf_counter() - t
    pool = dask["pool"]
    where = f"{info['scheduler']}({info['workers']})"
    print(f"{where}: {t_d:7.2f} s  (not included: cluster start {t_c:.1f} s, luxsim imported on "
          f"the workers {t_i:.1f} s; scatter "
          f"{pool['scatter_time_s']:.2f} s; {pool['worker_evaluations']} evaluations on the workers, "
          f"{1e3 * pool['worker_eval_time_s'] / max(pool['worker_evaluations'], 1):.1f} ms each; "
          f"{pool['maps']} maps, {1e3 * pool['map_time_s'] / pool['maps']:.1f} ms each)")
    a, b = serial["chain"], dask["chain"]
    same = (np.array_equal(a.chain, b.chain) and np.array_equal(a.log_prob, b.log_prob)
            and np.array_equal(a.blobs, b.blobs, equal_nan=True))
    print(f"speed-up {t_s / t_d:.2f}x; chains identical: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
