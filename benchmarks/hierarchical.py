"""Hierarchical vs flat radiosity on the open-plan office of issue 10, at equal work-plane error.

Usage::

    python benchmarks/hierarchical.py [--n 2,4,8] [--quality draft] [--flat-rays 16,64,256]
        [--epsilons 0.05,0.01,0.002] [--reference-rays 1024] [--seed 1] [--out DIR]

``--cube 0.5,0.25`` runs the CIE 171 5.8 cube (rho 0.5, 100 floor sensors) at those patch
edges instead of the office.  For each n the stage (:mod:`openplan`) is prepared once in a fresh process (mesh, Embree scene,
direct light, gather rays: the parts both solvers share), then the transport is computed and
solved in the same process for every setting, so all ratios come from one run on one (shared)
machine:

* ``flat r``: Monte Carlo form factors with ``r`` rays per patch (two half-ray estimates,
  reciprocity and closure correction, the near field analytic) + the Krylov solve;
* ``hier e``: the cluster tree and oracle-refined links at ``epsilon = e`` + the Jacobi gather;
* ``reference``: flat with ``--reference-rays`` rays per patch, the yardstick.

Printed per setting: transport time (build + solve, wall s), links or non-zeros, the peak of
numpy memory traced during the transport (``tracemalloc``: the matrix or the links, the rays
and the correction's work arrays; Embree's own buffers are not traced), and the largest and mean
relative error of the work-plane illuminance (direct + gathered inter-reflection, the same direct
light and gather rays for all) and of the patches' irradiance (area-weighted mean) against the
reference -- plus, for the hierarchical runs, the
stated error (the oracle's sum, through the inter-reflection, at the sensors) relative to
the illuminance.  Writes ``DIR/hierarchical_<quality>.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def worker(stage: str, quality: str, seed: int, flat_rays: list[int], epsilons: list[float],
           reference_rays: int) -> dict:
    """All settings on one prepared stage, in this process."""
    from luxsim.gather import gather_from_hits
    from luxsim.hierarchy import hierarchy_for_scene, sensor_bound
    from luxsim.pipeline import prepare
    from luxsim.radiosity import solve_radiosity
    from luxsim.seeds import stage_rng
    from luxsim.transport.formfactors import split_form_factors

    if stage.startswith("cube:"):  # the CIE 171 5.8 cube (benchmarks/scenes.py), rho 0.5, patch edge given
        from scenes import closed_cube
        edge = float(stage.split(":", 1)[1])
        stage_obj, extra = closed_cube(0.5), {"patch_edge_m": edge, "min_divisions": 1}
    else:
        stage_obj, extra = stage, {}
    t0 = time.perf_counter()
    prep = prepare(stage_obj, quality, seed, rays_per_patch=1, **extra)  # shared geometry; its 1-ray flat F is discarded
    shared_s = time.perf_counter() - t0 - prep.timings_s.get("form_factors", 0.0)
    p, q = prep.patches, prep.quality
    rho = prep.spectral.material_rho[p.material_index]
    E0 = prep.patch_direct_lux @ prep.spectral.luminaire_fractions
    Ed = prep.sensor_direct_lux.sum(axis=1)
    closed = prep.scene.closed
    prep.form_factors = prep.form_factor_halves = None

    A = p.areas_m2

    def work_plane(F, B):
        return Ed + gather_from_hits(prep.gather_hits, B).illuminance_lux.sum(axis=1)

    def patch_irradiance(F, B):
        return (E0 + F @ B).sum(axis=1)

    def patch_errors(F, B):
        e = np.abs(patch_irradiance(F, B) / ref_patch - 1)
        return {"patch_max_err": float(e.max()), "patch_mean_err": float(A @ e / A.sum())}

    def flat(rays):
        ff, _ = split_form_factors(p, prep.caster, "monte-carlo", rays_per_patch=rays, hemicube_resolution=64,
                                   closed=closed, rng_a=stage_rng(seed, "form_factors_a"),
                                   rng_b=stage_rng(seed, "form_factors_b"), rng_near=stage_rng(seed, "near_field"))
        t1 = time.perf_counter()
        B = solve_radiosity(ff.matrix, rho, E0, p.areas_m2, method="krylov", tol=q.tolerance).radiosity
        return ff, B, time.perf_counter() - t1

    rows = []
    tracemalloc.start()
    t0 = time.perf_counter()
    ff, B, solve_s = flat(reference_rays)
    ref = work_plane(ff.matrix, B)
    ref_patch = patch_irradiance(ff.matrix, B)
    rows.append({"setting": f"reference {reference_rays}", "kind": "reference", "time_s": time.perf_counter() - t0,
                 "solve_s": solve_s, "links": int(ff.nnz), "peak_MiB": tracemalloc.get_traced_memory()[1] / 2 ** 20})
    del ff, B
    for rays in flat_rays:
        tracemalloc.reset_peak()
        t0 = time.perf_counter()
        ff, B, solve_s = flat(rays)
        E = work_plane(ff.matrix, B)
        rows.append({"setting": f"flat {rays}", "kind": "flat", "rays_per_patch": rays,
                     "time_s": time.perf_counter() - t0, "solve_s": solve_s, "links": int(ff.nnz),
                     "peak_MiB": tracemalloc.get_traced_memory()[1] / 2 ** 20,
                     "max_err": float(np.max(np.abs(E / ref - 1))), "mean_err": float(np.mean(np.abs(E / ref - 1))),
                     **patch_errors(ff.matrix, B)})
        del ff, B
    for eps in epsilons:
        tracemalloc.reset_peak()
        t0 = time.perf_counter()
        ff, info = hierarchy_for_scene(p, prep.caster, prep.spectral, prep.patch_direct_lux, closed,
                                       stage_rng(seed, "hierarchy"), epsilon=eps)
        t1 = time.perf_counter()
        B = solve_radiosity(ff.matrix, rho, E0, p.areas_m2, method="hierarchical", tol=q.tolerance).radiosity
        solve_s = time.perf_counter() - t1
        total = time.perf_counter() - t0
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        E = work_plane(ff.matrix, B)
        stated = sensor_bound(ff.matrix, rho, B, p.areas_m2, prep.gather_hits, q.tolerance)
        rows.append({"setting": f"hier {eps:g}", "kind": "hierarchical", "epsilon": eps, "time_s": total,
                     "solve_s": solve_s, "links": int(info.n_links), "cluster_links": int(info.n_cluster_links),
                     "peak_MiB": peak, "operator_MiB": ff.matrix.memory_bytes / 2 ** 20,
                     "max_err": float(np.max(np.abs(E / ref - 1))), "mean_err": float(np.mean(np.abs(E / ref - 1))),
                     "stated_max_rel": float(np.max(stated / E)), "stated_mean_rel": float(np.mean(stated / E)),
                     "covered": float(np.mean(np.abs(E - ref) <= stated)), "rounds": info.rounds,
                     **patch_errors(ff.matrix, B)})
        del ff, B
    tracemalloc.stop()
    return {"patches": p.n, "sensors": int(len(Ed)), "shared_s": shared_s, "E_avg_lux": float(ref.mean()),
            "rows": rows}


def equal_error(rows: list[dict]) -> list[str]:
    """Where each hierarchical setting sits on the flat error-vs-time curve (log-log interpolation)."""
    fl = sorted((r for r in rows if r["kind"] == "flat"), key=lambda r: r["max_err"])
    out = []
    for h in (r for r in rows if r["kind"] == "hierarchical"):
        e = h["max_err"]
        if len(fl) < 2 or not (fl[0]["max_err"] <= e <= fl[-1]["max_err"]):
            best = min(fl, key=lambda r: abs(np.log(r["max_err"] / e))) if fl else None
            side = "below" if fl and e < fl[0]["max_err"] else "above"
            out.append(f"  {h['setting']}: max error {e:.2%} is {side} the flat range "
                       f"({fl[0]['max_err']:.2%} .. {fl[-1]['max_err']:.2%}); nearest {best['setting']}: "
                       f"time x{h['time_s'] / best['time_s']:.2f}, links x{h['links'] / best['links']:.2f}"
                       if best else f"  {h['setting']}: no flat runs")
            continue
        for a, b in zip(fl, fl[1:]):
            if a["max_err"] <= e <= b["max_err"]:
                w = np.log(e / a["max_err"]) / np.log(b["max_err"] / a["max_err"]) if b["max_err"] > a["max_err"] else 0
                t = np.exp(np.log(a["time_s"]) + w * np.log(b["time_s"] / a["time_s"]))
                nz = np.exp(np.log(a["links"]) + w * np.log(b["links"] / a["links"]))
                mem = np.exp(np.log(a["peak_MiB"]) + w * np.log(b["peak_MiB"] / a["peak_MiB"]))
                out.append(f"  {h['setting']}: at its max error {e:.2%} flat needs ~{t:.1f} s, ~{nz:.3g} non-zeros, "
                           f"~{mem:.0f} MiB: hierarchical time x{h['time_s'] / t:.2f}, links x{h['links'] / nz:.2f}, "
                           f"memory x{h['peak_MiB'] / mem:.2f}")
                break
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="2,4,8")
    ap.add_argument("--cube", default="", help="instead of the office: the CIE 171 5.8 cube at these patch edges (m)")
    ap.add_argument("--quality", default="draft")
    ap.add_argument("--flat-rays", default="16,64,256")
    ap.add_argument("--epsilons", default="0.05,0.01,0.002")
    ap.add_argument("--reference-rays", type=int, default=1024)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "out_hierarchical"))
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    flat_rays = [int(v) for v in args.flat_rays.split(",") if v]
    eps = [float(v) for v in args.epsilons.split(",") if v]
    if args.worker:
        print(json.dumps(worker(args.worker, args.quality, args.seed, flat_rays, eps, args.reference_rays)))
        return 0
    from openplan import build_openplan, counts

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for n in ([f"cube:{v}" for v in args.cube.split(",") if v] if args.cube else
              [int(v) for v in args.n.split(",")]):
        if isinstance(n, str):
            stage = n
        else:
            stage = out / f"openplan_{n}.usda"
            if not stage.exists():
                build_openplan(n, stage)
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(stage), "--quality", args.quality,
               "--seed", str(args.seed), "--flat-rays", args.flat_rays, "--epsilons", args.epsilons,
               "--reference-rays", str(args.reference_rays)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"n = {n}: error: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        r |= counts(n) if not isinstance(n, str) else {"n": n, "floor_m2": 16.0}
        results.append(r)
        print(f"\n{'n = ' if not isinstance(n, str) else ''}{n}: {r['floor_m2']:.0f} m² floor, {r['patches']} patches, "
              f"{r['sensors']} sensors, quality {args.quality}, E_avg {r['E_avg_lux']:.0f} lx; shared stages "
              f"{r['shared_s']:.1f} s")
        print(f"{'setting':>16} {'time s':>7} {'solve s':>7} {'links/nnz':>10} {'per patch':>9} {'peak MiB':>8} "
              f"{'max err':>8} {'mean err':>8} {'stated max':>10} {'stated mean':>11} {'covered':>7} {'patch max':>9} "
              f"{'patch mean':>10}")
        for row in r["rows"]:
            st = (f"{row['stated_max_rel']:>10.2%} {row['stated_mean_rel']:>11.2%} {row['covered']:>7.3f}"
                  if row["kind"] == "hierarchical" else f"{'':>10} {'':>11} {'':>7}")
            err = (f"{row['max_err']:>8.2%} {row['mean_err']:>8.2%}" if "max_err" in row else f"{'-':>8} {'-':>8}")
            pe = (f"{row['patch_max_err']:>9.2%} {row['patch_mean_err']:>10.2%}" if "patch_max_err" in row else "")
            print(f"{row['setting']:>16} {row['time_s']:>7.1f} {row['solve_s']:>7.2f} {row['links']:>10} "
                  f"{row['links'] / r['patches']:>9.1f} {row['peak_MiB']:>8.0f} {err} {st} {pe}", flush=True)
        for line in equal_error(r["rows"]):
            print(line)
    path = out / f"hierarchical_{args.quality}{'_cube' if args.cube else ''}.json"
    path.write_text(json.dumps(results, indent=1))
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
