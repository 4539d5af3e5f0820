"""Scale benchmark: the open-plan office of issue 10 (n x n bays of 6 m x 6 m), per stage.

Usage::

    python benchmarks/scale.py [--n 1,2,4,8] [--quality draft] [--runs 1] [--out DIR] [--seed 1]
                               [--desk box|rounded] [--cluster-max-angle DEG]

For each n the stage is written by :mod:`openplan` (``DIR/openplan_<n>.usda``) and solved in a
fresh Python process (so peak memory is that run's): ``luxsim.solve(..., mesh_error=False)``.
Printed per n: floor area, luminaires, sensors, patches, wall and CPU time (all threads; on a
shared machine CPU time is the robust measure), every stage's time and the
peak RSS at the end of each stage (``resource.getrusage``; a stage's peak is the largest RSS
seen up to its end), form-factor non-zeros, luminaires evaluated per receiver (patch and
sensor, after light culling; ``-`` when the code has no culling), and the form-factor stage's
rays/s next to the raw embreex intersect rate on the same patches: ``raw1t`` one thread and
``rawNt`` all threads on random rays from random patch centroids (the yardstick of ``ff/rawNt``),
``castNt`` luxsim's threaded caster on those same rays, ``rawFFNt`` raw embreex on all threads on
rays made as the form-factor stage makes them (64 per patch, consecutive patches: more coherent,
so faster; the stage's time beyond ``rays / rawFFNt`` is its non-ray work).  Then the growth exponents:
least-squares slope of log(time) against log(patches) for the wall time and each stage.  Medians
of ``--runs`` runs (seeds seed .. seed + runs - 1).  Writes ``DIR/scale_<quality>.json`` and
``DIR/scale_<quality>.png`` (wall time and the direct stage against patches, log-log).
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

STAGES = ["read", "spectral", "mesh", "visibility_build", "adaptive", "direct", "form_factors", "gather_rays",
          "solve", "results"]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def raw_embree_rate(patches, rays: int = 1_000_000, seed: int = 0) -> dict:
    """Raw embreex closest-hit rate on the front patches: one Embree call, one thread; one call
    per thread on all threads at once; and (when available) the threaded caster -- rays from
    random patch centroids in random hemisphere directions, float32 arrays prepared outside the
    timing.  The raw rates are the best of three (noise on a shared machine only slows them)."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    corners = patches.ray_triangles()
    centre = 0.5 * (corners.reshape(-1, 3).min(0) + corners.reshape(-1, 3).max(0))
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, (corners - centre).astype(np.float32))
    rng = np.random.default_rng(seed)
    k = rng.integers(0, patches.n_front, rays)
    n = patches.normals[k]
    o = (patches.centroids_m[k] - centre + 1e-5 * n).astype(np.float32)
    d = rng.normal(size=(rays, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    d = np.where((np.einsum("ij,ij->i", d, n) < 0)[:, None], -d, d).astype(np.float32)
    scene.run(o[:1000], d[:1000], output=1)  # warm-up

    def best_of_3(cast) -> float:  # the yardstick: the fastest of three (a shared machine only slows it)
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            cast()
            times.append(time.perf_counter() - t0)
        return rays / min(times)

    one = best_of_3(lambda: scene.run(o, d, output=1))
    out = {"raw_embree_1thread_rays_per_s": one}
    # raw embreex on every core: the same rays cut in one contiguous part per thread, one
    # scene.run per part, all parts at once (embreex releases the GIL): the yardstick "using
    # both cores" of the form-factor stage's rate
    import os
    from concurrent.futures import ThreadPoolExecutor
    n_threads = max(1, os.cpu_count() or 1)
    cuts = np.linspace(0, rays, n_threads + 1).astype(int)
    with ThreadPoolExecutor(max_workers=n_threads) as ex:
        out["raw_embree_all_threads_rays_per_s"] = best_of_3(lambda: list(ex.map(
            lambda ab: scene.run(o[ab[0]:ab[1]], d[ab[0]:ab[1]], output=1), zip(cuts[:-1], cuts[1:]))))
    out["raw_threads"] = n_threads
    # raw embreex on the form-factor stage's own kind of rays (64 per patch from points on it,
    # cosine-distributed, patch after patch in mesh order: far more coherent than the random
    # rays above, so Embree runs faster on them): 16 runs of consecutive patches spread over the mesh
    from luxsim.sampling import cosine_hemisphere, points_on_triangles
    per, runs = 64, 16
    run_len = max(1, min(patches.n_front // runs, rays // (per * runs)))
    starts = np.linspace(0, max(patches.n_front - run_len, 0), runs).astype(int)
    sel = np.unique((starts[:, None] + np.arange(run_len)[None, :]).ravel())
    lifted = patches.corners_m[sel] - centre + 1e-5 * patches.normals[sel, None, :]
    of = points_on_triangles(lifted, per, rng).reshape(-1, 3).astype(np.float32)
    df = cosine_hemisphere(patches.normals[sel], per, rng, shuffle=True, dtype=np.float32).reshape(-1, 3)
    cf = np.linspace(0, len(of), n_threads + 1).astype(int)
    with ThreadPoolExecutor(max_workers=n_threads) as ex:
        out["raw_embree_ff_rays_all_threads_rays_per_s"] = best_of_3(lambda: list(ex.map(
            lambda ab: scene.run(of[ab[0]:ab[1]], df[ab[0]:ab[1]], output=1), zip(cf[:-1], cf[1:])))) * len(of) / rays
    try:
        from luxsim.raycast import RayCaster
        caster = RayCaster(corners)
        if getattr(caster, "threads", 1) > 1:  # the same rays as the raw rates (origins k)
            out["luxsim_caster_threaded_rays_per_s"] = best_of_3(
                lambda: caster.intersect(patches.centroids_m[k], d, normals=n))
            out["threads"] = caster.threads
    except Exception as exc:  # the benchmark reports, it does not stop
        out["caster_error"] = repr(exc)
    return out


def worker(stage: str, quality: str, seed: int, light_cull: float | None = None, save: str | None = None,
           cluster_max_angle_deg: float | None = None) -> dict:
    """One solve in this process; returns the measurements as a dict.

    ``light_cull`` overrides the preset's (None: keep it); ``save`` writes the first grid's
    illuminance, direct part, ci95 and culling part of ci95 to that ``.npz`` (for --compare-cull).
    """
    import luxsim

    marks: list[tuple[str, float, float]] = []

    def progress(name: str, frac: float) -> None:
        marks.append((name, time.process_time(), _rss_mib()))

    t0, c0 = time.perf_counter(), time.process_time()
    r = luxsim.solve(stage, quality=quality, seed=seed, mesh_error=False, progress=progress, light_cull=light_cull,
                     cluster_max_angle_deg=cluster_max_angle_deg)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    peak = _rss_mib()
    # CPU time of each stage (all threads of this process): robust against other load on the machine.
    cpu_by_stage: dict[str, float] = {}
    for (name, c_a, _), (_, c_b, _) in zip(marks, marks[1:] + [("end", time.process_time(), 0.0)]):
        cpu_by_stage[name] = cpu_by_stage.get(name, 0.0) + c_b - c_a
    # RSS peak at the end of each stage = the RSS seen at the next stage's start (monotone peak).
    rss_by_stage = {}
    for (name, _, _), (_, _, rss_next) in zip(marks, marks[1:] + [("end", 0.0, peak)]):
        rss_by_stage[name] = rss_next
    p = r.patches
    if save:
        g = r.grids[0]
        np.savez(save, E=g.illuminance_lux, Ed=g.direct_lux, ci95=g.ci95_lux,
                 cull=np.asarray(g.extra.get("ci95_culling_lux", np.zeros(len(g.ci95_lux)))))
    out = {"wall_s": wall, "cpu_s": cpu, "cpu_by_stage_s": cpu_by_stage, "timings_s": r.timings_s, "patches": p["count"], "nnz": p.get("form_factor_nnz"),
           "rays_per_patch": p.get("rays_per_patch"), "peak_rss_MiB": peak, "rss_by_stage_MiB": rss_by_stage,
           "luminaires": len(r.luminaires), "sensors": int(sum(len(g.illuminance_lux) for g in r.grids)),
           "culling": p.get("light_culling"), "E_avg_lux": float(np.mean(r.grids[0].illuminance_lux)),
           "ci95_max_rel": float(np.max(r.grids[0].ci95_lux / np.maximum(r.grids[0].illuminance_lux, 1e-9)))}
    try:  # the memory guard's estimate next to the measured peak
        from luxsim.memory_guard import estimate_memory
        from luxsim.quality import get_quality
        import luxsim.pipeline as pipeline
        q = get_quality(quality, cluster_max_angle_deg=cluster_max_angle_deg, light_cull=light_cull)
        share = {}
        if hasattr(pipeline, "culling_kept_share"):  # the culling's sampled share, as the guard's last check
            from luxsim.grids import grids_to_solve
            from luxsim.observers import observer_grids
            grids = grids_to_solve(r.internals["scene"], True)[0] + observer_grids(r.internals["scene"])
            share = {"kept_share": pipeline.culling_kept_share(
                r.internals["scene"], q, r.internals["patches"], np.concatenate([g.points_m for g in grids]),
                np.concatenate([g.normals for g in grids]), seed)}
        est = estimate_memory(r.internals["scene"], q, p["edge_m"], out["sensors"], n_patches=p["count"],
                              **share)  # what the guard's last check sees
        out["mem_estimate_MiB"] = est.total_bytes / 2 ** 20
        out["patches_estimate"] = est.patches
    except ImportError:
        pass
    ff = r.timings_s.get("form_factors", 0.0)
    if ff > 0 and p.get("rays_per_patch"):
        out["ff_rays_per_s"] = p["rays_per_patch"] * p["count"] / ff
        out.update(raw_embree_rate(r.internals["patches"], seed=seed))
    return out


def fit_exponent(x, y) -> float:
    """Least-squares slope of log y against log x (nan with fewer than two positive points)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def run_one(stage: Path, quality: str, seed: int, light_cull: float | None = None, save: Path | None = None,
            cluster_max_angle_deg: float | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(stage), "--quality", quality,
           "--seed", str(seed)]
    if light_cull is not None:
        cmd += ["--light-cull", repr(float(light_cull))]
    if save is not None:
        cmd += ["--save", str(save)]
    if cluster_max_angle_deg is not None:
        cmd += ["--cluster-max-angle", str(cluster_max_angle_deg)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def median_run(runs: list[dict]) -> dict:
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return runs[0]
    ok.sort(key=lambda r: r["wall_s"])
    med = dict(ok[len(ok) // 2])
    med["walls_s"] = [r["wall_s"] for r in ok]
    med["cpu_s"] = statistics.median(r["cpu_s"] for r in ok)
    med["cpu_by_stage_s"] = {k: statistics.median(r["cpu_by_stage_s"].get(k, 0.0) for r in ok)
                             for k in ok[0]["cpu_by_stage_s"]}
    med["timings_s"] = {k: statistics.median(r["timings_s"].get(k, 0.0) for r in ok) for k in STAGES}
    return med


def plot(rows: list[dict], quality: str, path: Path) -> None:
    from luxsim.plot_png import ChartPoint, loglog_chart, write_png

    pts = []
    for r in rows:
        if "error" in r:
            continue
        pts.append(ChartPoint(r["patches"], r["wall_s"], f"n={r['n']} wall {r['wall_s']:.1f}s", marked=True))
        d = r["timings_s"].get("direct", 0.0)
        if d > 0:
            pts.append(ChartPoint(r["patches"], d, f"direct {d:.1f}s"))
    if not pts:
        return
    img = loglog_chart(pts, title=f"open-plan office, {quality}: time vs patches", xlabel="patches",
                       ylabel="seconds", hline=60.0, hline_label="60 s target",
                       note="benchmarks/scale.py; green: wall time, blue: direct-light stage")
    write_png(path, img)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1,2,4,8", help="bays per side, comma-separated")
    ap.add_argument("--quality", default="draft")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "out_scale"))
    ap.add_argument("--tag", default="", help="suffix of the output files (e.g. before/after)")
    ap.add_argument("--desk", default="box", choices=("box", "rounded"),
                    help="box: a 12-triangle slab; rounded: a rounded slab of 20 164 triangles (docs/clustering.md)")
    ap.add_argument("--cluster-max-angle", type=float, default=None, dest="cluster_max_angle_deg",
                    help="luxsim's cluster_max_angle_deg (default: the preset's; 0: no clustering)")
    ap.add_argument("--light-cull", type=float, default=None,
                    help="override the preset's light_cull (0: every luminaire at every receiver)")
    ap.add_argument("--compare-cull", action="store_true",
                    help="per n: solve with light_cull = 0 and with the preset's (or --light-cull) in the same "
                         "run, print the direct stage's time ratio, luminaires per receiver and the largest "
                         "work-plane difference relative to the culled run's ci95")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--save", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker, args.quality, args.seed, args.light_cull, args.save,
                                args.cluster_max_angle_deg)))
        return 0
    if args.compare_cull:
        return compare_cull(args)

    from openplan import build_openplan, counts

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ns = [int(v) for v in args.n.split(",")]
    rows = []
    hdr = (f"{'n':>3} {'floor m2':>8} {'lum':>4} {'sensors':>7} {'patches':>8} {'wall s':>7} "
           f"{'cpu s':>7} {'dir cpu':>7} {'direct':>7} {'adapt':>6} {'ff':>7} {'gather':>6} {'solve':>6} {'peakMiB':>7} {'estMiB':>7} {'lum/patch':>9} "
           f"{'lum/sensor':>10} {'ffMray/s':>8} {'raw1t':>6} {'rawNt':>6} {'ff/rawNt':>8} {'castNt':>6} {'rawFFNt':>7}")
    print(f"open-plan office, quality {args.quality}, {args.desk} desks, cluster_max_angle_deg "
          f"{'preset' if args.cluster_max_angle_deg is None else args.cluster_max_angle_deg}, runs {args.runs} (median), "
          f"seed {args.seed}..")
    print(hdr)
    for n in ns:
        stage = out / (f"openplan_{n}.usda" if args.desk == "box" else f"openplan_{n}_{args.desk}.usda")
        if not stage.exists():
            build_openplan(n, stage, desk=args.desk)
        runs = [run_one(stage, args.quality, args.seed + k, args.light_cull, cluster_max_angle_deg=args.cluster_max_angle_deg)
                for k in range(args.runs)]
        r = median_run(runs) | counts(n)
        rows.append(r)
        if "error" in r:
            print(f"{n:>3} error: {r['error']}")
            continue
        t = r["timings_s"]
        c = r.get("culling") or {}
        lp = f"{c['luminaires_per_patch']:.1f}" if c else "-"
        ls = f"{c['luminaires_per_sensor']:.1f}" if c else "-"
        print(f"{n:>3} {r['floor_m2']:>8.0f} {r['luminaires']:>4} {r['sensors']:>7} {r['patches']:>8} "
              f"{r['wall_s']:>7.1f} {r['cpu_s']:>7.1f} {r['cpu_by_stage_s'].get('direct', 0):>7.1f} "
              f"{t.get('direct', 0):>7.1f} {t.get('adaptive', 0):>6.1f} "
              f"{t.get('form_factors', 0):>7.1f} {t.get('gather_rays', 0):>6.1f} {t.get('solve', 0):>6.1f} "
              f"{r['peak_rss_MiB']:>7.0f} {r.get('mem_estimate_MiB', 0):>7.0f} {lp:>9} {ls:>10} {r.get('ff_rays_per_s', 0) / 1e6:>8.2f} "
              f"{r.get('raw_embree_1thread_rays_per_s', 0) / 1e6:>6.2f} "
              f"{r.get('raw_embree_all_threads_rays_per_s', 0) / 1e6:>6.2f} "
              f"{100 * r.get('ff_rays_per_s', 0) / max(r.get('raw_embree_all_threads_rays_per_s', 0), 1e-9):>7.0f}% "
              f"{r.get('luxsim_caster_threaded_rays_per_s', 0) / 1e6:>6.2f} "
              f"{r.get('raw_embree_ff_rays_all_threads_rays_per_s', 0) / 1e6:>7.2f}", flush=True)
    ok = [r for r in rows if "error" not in r]
    if len(ok) >= 2:
        P = [r["patches"] for r in ok]
        exps = {"wall": fit_exponent(P, [r["wall_s"] for r in ok]), "cpu": fit_exponent(P, [r["cpu_s"] for r in ok])}
        for s in STAGES:
            exps[s] = fit_exponent(P, [r["timings_s"].get(s, 0.0) for r in ok])
        print("growth exponents d log(time) / d log(patches): " +
              ", ".join(f"{k} {v:.2f}" for k, v in exps.items() if np.isfinite(v)))
    else:
        exps = {}
    tag = f"_{args.tag}" if args.tag else ""
    (out / f"scale_{args.quality}{tag}.json").write_text(json.dumps({"rows": rows, "exponents": exps}, indent=1))
    plot(ok, args.quality, out / f"scale_{args.quality}{tag}.png")
    print(f"wrote {out / f'scale_{args.quality}{tag}.json'} and .png")
    return 0


def compare_cull(args) -> int:
    """``--compare-cull``: unculled and culled solves of each n, one after the other in this run."""
    from openplan import build_openplan, counts
    from luxsim.quality import get_quality

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tol = args.light_cull if args.light_cull is not None else get_quality(args.quality).light_cull
    rows = []
    print(f"open-plan office, quality {args.quality}: light_cull 0 vs {tol:g}, seed {args.seed}")
    print(f"{'n':>3} {'lum':>4} {'patches':>8} {'dir s off':>9} {'dir s on':>8} {'ratio':>6} {'dirCPU off':>10} "
          f"{'dirCPU on':>9} {'ratio':>6} {'wall off':>8} {'wall on':>7} {'lum/patch':>9} {'lum/sensor':>10} "
          f"{'max|dE|/ci95':>12} {'max|dE|/E':>9} {'max cull/E':>10} {'max ci95/E':>10}")
    for n in [int(v) for v in args.n.split(",")]:
        stage = out / (f"openplan_{n}.usda" if args.desk == "box" else f"openplan_{n}_{args.desk}.usda")
        if not stage.exists():
            build_openplan(n, stage, desk=args.desk)
        f_off, f_on = out / f"cull_off_{n}.npz", out / f"cull_on_{n}.npz"
        off = run_one(stage, args.quality, args.seed, 0.0, f_off, args.cluster_max_angle_deg)
        on = run_one(stage, args.quality, args.seed, tol, f_on, args.cluster_max_angle_deg)
        if "error" in off or "error" in on:
            print(f"{n:>3} error: {off.get('error') or on.get('error')}")
            continue
        a, b = np.load(f_off), np.load(f_on)
        dE = np.abs(a["E"] - b["E"])
        c = on.get("culling") or {}
        row = {"n": n, "tolerance": tol, "off": off, "on": on, **counts(n),
               "max_dE_over_ci95": float(np.max(dE / b["ci95"])), "max_dE_over_E": float(np.max(dE / b["E"])),
               "max_cull_over_E": float(np.max(b["cull"] / b["E"])), "max_ci95_over_E": float(np.max(b["ci95"] / b["E"])),
               "max_dE_over_cull": float(np.max(dE / np.maximum(b["cull"], 1e-300)))}
        rows.append(row)
        t0, t1 = off["timings_s"]["direct"], on["timings_s"]["direct"]
        c0, c1 = off["cpu_by_stage_s"].get("direct", 0.0), on["cpu_by_stage_s"].get("direct", 0.0)
        print(f"{n:>3} {on['luminaires']:>4} {on['patches']:>8} {t0:>9.1f} {t1:>8.1f} {t0 / max(t1, 1e-9):>6.2f} "
              f"{c0:>10.1f} {c1:>9.1f} {c0 / max(c1, 1e-9):>6.2f} {off['wall_s']:>8.1f} {on['wall_s']:>7.1f} "
              f"{c.get('luminaires_per_patch', 0):>9.1f} {c.get('luminaires_per_sensor', 0):>10.1f} "
              f"{row['max_dE_over_ci95']:>12.3f} {row['max_dE_over_E']:>9.2e} {row['max_cull_over_E']:>10.2e} "
              f"{row['max_ci95_over_E']:>10.2e}", flush=True)
    (out / f"cull_{args.quality}.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / f'cull_{args.quality}.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
