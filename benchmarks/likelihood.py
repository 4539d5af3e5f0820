#!/usr/bin/env python
"""Likelihood-evaluation throughput on the Cornell box: PreparedScene.evaluate re-solves per second.

Usage::

    python benchmarks/likelihood.py [--preset draft] [--n 40] [--repeats 7] [--seed 2]

The emcee checks (``luxsim validate``) and ``luxsim calibrate`` call
:meth:`luxsim.pipeline.PreparedScene.evaluate` once per likelihood evaluation: geometry (mesh, form
factors, direct light, gather rays) is computed once by ``prepare``, each evaluation re-solves the
radiosity for new reflectance spectra and flux scales.  This script prepares the validation Cornell
box (``validation/scenes/cornell_box.usda``, 60 sensors) at the MCMC preset, then times batches of
``n`` evaluations with randomly perturbed reflectances (+-2 %) and fluxes (+-5 %) and prints every
batch's rate and their median.  Target: >= 100 evaluations/s.

It also prints the single-solve time split (solve, gather) so that a slow part can be named.
"""

from __future__ import annotations

import argparse
import sys
import time



def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="draft", help="quality preset of the prepared scene (default draft: the MCMC preset)")
    ap.add_argument("--n", type=int, default=40, help="evaluations per timed batch")
    ap.add_argument("--repeats", type=int, default=7, help="timed batches (the median is reported)")
    ap.add_argument("--seed", type=int, default=2)
    args = ap.parse_args(argv)

    from importlib import resources

    from luxsim.pipeline import prepare
    from luxsim.calibration.throughput import evals_per_second

    scene = resources.files("luxsim_validation").joinpath("scenes", "cornell_box.usda")
    t = time.perf_counter()
    prep = prepare(str(scene), args.preset, seed=args.seed)
    t_prep = time.perf_counter() - t
    print(f"Cornell box at {args.preset}: {prep.patches.n} patches, {prep.spectral.K} bands, "
          f"{prep.form_factors.nnz} form-factor non-zeros, {len(prep.gather_hits)} sensors; prepare {t_prep:.2f} s")
    b = evals_per_second(prep, n=args.n, repeats=args.repeats, seed=args.seed)
    print("batches (evals/s): " + ", ".join(f"{r:.0f}" for r in b["runs"]))
    print(f"median: {b['evals_per_s_median']:.0f} evaluations/s  (target >= 100)")
    # where a single evaluation spends its time
    from luxsim.gather import gather_from_hits
    from luxsim.radiosity import solve_radiosity
    ev = prep.evaluate(tol=1e-6)
    rho, E0 = ev.rho, ev.E0
    reps = 20
    t = time.perf_counter()
    for _ in range(reps):
        sol = solve_radiosity(prep.form_factors.matrix, rho, E0, prep.patches.areas_m2, method=prep.quality.solver,
                              tol=1e-6)
    t_solve = (time.perf_counter() - t) / reps
    t = time.perf_counter()
    for _ in range(reps):
        gather_from_hits(prep.gather_hits, sol.radiosity)
    t_gather = (time.perf_counter() - t) / reps
    print(f"per evaluation: radiosity solve {1e3 * t_solve:.2f} ms ({sol.method}, {sol.iterations} iterations), "
          f"final gather {1e3 * t_gather:.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
