"""``luxsim calibrate SCENE --measurements readings.csv``: commissioning from measured illuminances.

The chain's likelihood evaluations run in this process, or with ``--workers N`` on a Dask
LocalCluster of N workers, or with ``--scheduler ADDRESS`` on a running Dask cluster: the same
chain bit for bit (docs/batch.md).

Exit status: 0 the readings are consistent with the calibrated model (and the chain converged),
1 inconsistent or not converged, 2 bad input (stage, CSV -- the message names file and line --
or uncertainty attributes, a bad ``--workers``, an unreachable ``--scheduler``).
"""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``calibrate`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("calibrate", help="infer the stage's declared uncertain parameters (reflectances, fluxes, "
                                         "maintenance factor) from illuminance readings (emcee)")
    p.add_argument("scene", help="USD stage declaring luxsim:reflectance:sigma / luxsim:luminousFlux:sigma / "
                                 "luxsim:maintenanceFactor(:sigma)")
    p.add_argument("--measurements", required=True, help="CSV of readings (schemas/measurements.schema.json)")
    p.add_argument("--out", default="calibration-out", help="output folder (default: calibration-out/)")
    p.add_argument("--quality", default="standard", help="nominal preset for the predictions (default standard)")
    p.add_argument("--mcmc-quality", default="draft", help="preset whose re-solves the chain uses (default draft)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--model-discrepancy", type=float, default=0.02,
                   help="relative 1-sigma model error added to every reading (default 0.02)")
    p.add_argument("--p-threshold", type=float, default=0.05,
                   help="verdict 'consistent' when the posterior predictive p-value >= this (default 0.05)")
    p.add_argument("--walkers", type=int, default=None, help="emcee walkers (default max(12, 2 d + 4))")
    p.add_argument("--tau-factor", type=float, default=50.0,
                   help="run the chain to this many integrated autocorrelation times (default 50)")
    p.add_argument("--max-time", type=float, default=900.0, help="stop the chain after this many seconds")
    p.add_argument("--workers", type=int, default=None,
                   help="evaluate the chain's likelihood on a Dask LocalCluster of this many workers "
                        "(default: in this process); the chain is the same bit for bit")
    p.add_argument("--scheduler", default=None,
                   help="evaluate it on the workers of this running Dask scheduler (tcp://host:8786) instead")
    return p


def run(args) -> int:
    """Run ``luxsim calibrate`` with parsed arguments; returns the exit status (0 or 1)."""
    from luxsim.calibration.run import run_calibration
    from luxsim.errors import InputError
    from luxsim.quality import get_quality

    from .flags import check_number

    # every knob before any work (the CSV, the stage and the solves come after)
    for flag, name in (("--quality", args.quality), ("--mcmc-quality", args.mcmc_quality)):
        try:
            get_quality(name)
        except InputError as err:
            raise InputError(f"{flag} {name}", err.what) from None
    check_number("--seed", args.seed, 0, integer=True)
    check_number("--model-discrepancy", args.model_discrepancy, 0)
    check_number("--p-threshold", args.p_threshold, 0, 1, lo_open=True, hi_open=True)
    check_number("--walkers", args.walkers, 2, integer=True, allow_none=True)
    check_number("--tau-factor", args.tau_factor, 0, lo_open=True)
    check_number("--max-time", args.max_time, 0, lo_open=True)
    check_number("--workers", args.workers, 1, integer=True, allow_none=True)
    return run_calibration(args.scene, args.measurements, args.out, quality=args.quality,
                           mcmc_quality=args.mcmc_quality, seed=args.seed,
                           model_discrepancy_rel=args.model_discrepancy, p_threshold=args.p_threshold,
                           n_walkers=args.walkers, tau_factor=args.tau_factor, max_time_s=args.max_time,
                           scheduler=args.scheduler, n_workers=args.workers)
