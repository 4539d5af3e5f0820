"""The memory guard's estimate against the traced memory of each stage, on the open-plan office.

    python benchmarks/memory_model.py --n 1,2,4 --quality draft,standard [--mesh-error] [--json out.json]

For each scene and preset it solves in this process with ``tracemalloc`` on (every numpy and
scipy allocation is traced; Embree's BVH is not) and records, for each top-level stage, the
traced peak above what was alive when the stage began and what the stage left alive.  Beside
them it prints the guard's estimate of the same stage (:func:`luxsim.memory_guard.estimate_memory`
with the solve's exact patch count), and the whole solve's traced peak against the guard's
total (the largest ``kept before + stage peak``; with ``--mesh-error`` the companions' stages
follow the fine mesh's, as :func:`luxsim.memory_guard.check_memory` adds them).

The luminaires' evaluations run in threads here (``LUXSIM_PROCESSES=1`` is set before luxsim is
imported): a forked worker's memory is not traced by its parent.  The estimate counts one
evaluation workspace per worker either way.  Stage times are longer than untraced ones.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("LUXSIM_PROCESSES", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import luxsim  # noqa: E402
import luxsim.pipeline as pipeline  # noqa: E402
import luxsim.memory_guard as memory_guard  # noqa: E402
import luxsim.prepared as prepared  # noqa: E402
import numpy as np  # noqa: E402
from luxsim.grids import grids_to_solve  # noqa: E402
from luxsim.observers import observer_grids  # noqa: E402
from luxsim.luminaires.openings import with_openings  # noqa: E402
from luxsim.memory_guard import companion_estimates, estimate_memory, solve_peak_bytes  # noqa: E402
from luxsim.quality import PRESETS, get_quality  # noqa: E402
from openplan import build_openplan  # noqa: E402

#: pipeline function -> the guard's stage it is
TRACED = {"mesh_scene": "mesh", "adaptive_subdivision": "adaptive", "patch_direct_illuminance": "patch_direct",
          "direct_illuminance": "sensor_direct", "direct_flux_by_rays": "escape",
          "split_form_factors": "form_factors", "gather_hits": "gather", "grid_results": "results",
          "engineering_metrics": "results", "surface_photometry": "results", "energy_balance": "results"}
_MIB = float(1 << 20)


def traced_solve(stage: str, quality: str, mesh_error: bool) -> tuple[list[dict], object, float, int]:
    """Solve with every top-level stage traced: [{mesh, stage, peak, kept, base, s}], the results,
    the wall time (s) and the whole solve's traced peak (bytes)."""
    log: list[dict] = []
    depth = [0]
    mesh_index = [-1]
    prepared_ids: dict[int, int] = {}  # id(PreparedScene) -> its mesh (0 fine, 1 2h, 2 4h)

    def traced(f, label):
        @functools.wraps(f)
        def run(*a, **k):
            if depth[0]:  # a stage inside a stage (the probes' direct light): the outer one counts
                return f(*a, **k)
            depth[0] += 1
            base = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                depth[0] -= 1
                cur, peak = tracemalloc.get_traced_memory()
                if label == "solve":  # a prepared scene's own solves
                    mesh = prepared_ids.get(id(a[0]), mesh_index[0])
                else:  # the results are the fine mesh's
                    mesh = 0 if label == "results" else mesh_index[0]
                log.append({"mesh": mesh, "stage": label, "peak": peak - base, "kept": cur - base,
                            "base": base, "s": time.perf_counter() - t})
        return run

    def counting_prepare(f):
        @functools.wraps(f)
        def run(*a, **k):
            mesh_index[0] += 1
            prep = f(*a, **k)
            prepared_ids[id(prep)] = mesh_index[0]
            return prep
        return run

    saved_cluster = memory_guard.cluster_parts  # finding the clusters (the guard's count, cached for the mesher)
    saved = {name: getattr(pipeline, name) for name in list(TRACED) + ["prepare"]}
    saved_eval = prepared.PreparedScene.evaluate
    try:
        for name, label in TRACED.items():
            setattr(pipeline, name, traced(saved[name], label))
        pipeline.prepare = counting_prepare(saved["prepare"])
        memory_guard.cluster_parts = traced(saved_cluster, "clustering")
        prepared.PreparedScene.evaluate = traced(saved_eval, "solve")
        tracemalloc.start()
        t = time.perf_counter()
        res = luxsim.solve(stage, quality=quality, seed=1, mesh_error=mesh_error)
        wall = time.perf_counter() - t
        # the stages reset the peak: the solve's is the largest (alive at a stage's start + its peak)
        whole = max([tracemalloc.get_traced_memory()[1]] + [e["base"] + e["peak"] for e in log])
    finally:
        tracemalloc.stop()
        for name, f in saved.items():
            setattr(pipeline, name, f)
        prepared.PreparedScene.evaluate = saved_eval
        memory_guard.cluster_parts = saved_cluster
    return log, res, wall, whole


def guard_estimates(stage: str, scene, q, res, mesh_error: bool) -> list:
    """The guard's estimates of a solve's meshes, as its last check before the direct light made
    them: the exact patch count, the culling's sampled shares (here at the subdivided mesh's
    centroids) and, with the mesh-error estimate, its companions."""
    grids, _ = grids_to_solve(scene, True)
    grids = grids + observer_grids(scene)  # the sensors the pipeline solves
    pts = np.concatenate([g.points_m for g in grids])
    nrm = np.concatenate([g.normals for g in grids])
    share = pipeline.culling_kept_share(scene, q, res.internals["patches"], pts, nrm, res.seed)
    print(f"  culling's sampled share of evaluated pairs (patches, sensors): {share}")
    edge, bands = res.patches["edge_m"], res.spectral["bands"]
    est = estimate_memory(scene, q, edge, len(pts), bands, n_patches=res.patches["count"],
                          n_uniform=res.patches["uniform_count"], kept_share=share)
    if not (mesh_error and res.error.get("mesh_error")):
        return [est]
    return [est] + companion_estimates(scene, q, est, (2 * edge, 4 * edge), len(pts), bands, kept_share=share)


def merged(log: list[dict]) -> dict:
    """(mesh, stage) -> the largest peak and the summed kept of its calls."""
    out: dict = {}
    for e in log:
        key = (e["mesh"], e["stage"])
        m = out.setdefault(key, {"peak": 0, "kept": 0, "s": 0.0})
        m["peak"] = max(m["peak"], e["peak"])
        m["kept"] += e["kept"]
        m["s"] += e["s"]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1,2,4", help="bays per side, comma-separated")
    ap.add_argument("--quality", default="draft,standard", help="presets, comma-separated")
    ap.add_argument("--mesh-error", action="store_true", help="also the mesh-error companions (as luxsim solve)")
    ap.add_argument("--desk", default="box", choices=("box", "rounded"),
                    help="box desks or 20 164-triangle rounded ones (clustered into patches)")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args(argv)
    try:
        ns = [int(v) for v in args.n.split(",")]
        if any(v < 1 for v in ns):
            raise ValueError
    except ValueError:
        print(f"memory_model.py: --n must be positive integers, got {args.n!r}", file=sys.stderr)
        return 2
    presets = args.quality.split(",")
    bad = [p for p in presets if p not in PRESETS]
    if bad:
        print(f"memory_model.py: unknown preset(s) {', '.join(bad)}; choose from {', '.join(PRESETS)}", file=sys.stderr)
        return 2
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            stage = str(build_openplan(n, Path(tmp) / f"openplan_{n}.usda", desk=args.desk))
            for name in presets:
                log, res, wall, whole = traced_solve(stage, name, args.mesh_error)
                scene = with_openings(pipeline.load_scene(stage))
                q = get_quality(name)
                sensors = sum(len(g.illuminance_lux) for g in res.grids)
                estimates = guard_estimates(stage, scene, q, res, args.mesh_error)
                total = solve_peak_bytes(estimates)
                print(f"\nn = {n}, {name}: {res.patches['count']:,} patches, {len(scene.luminaires)} luminaires, "
                      f"{sensors:,} sensors, {wall:.1f} s traced")
                print(f"  {'mesh':>4} {'stage':14} {'traced peak':>12} {'estimate':>9} {'ratio':>6} "
                      f"{'traced kept':>12} {'estimate':>9}  (MiB)")
                stages = []
                for (mesh, stage_name), m in sorted(merged(log).items(), key=lambda kv: kv[0][0]):
                    e = estimates[mesh] if mesh < len(estimates) else None
                    ep = e.bytes_by_stage.get(stage_name, 0) if e else 0
                    ek = e.kept_by_stage.get(stage_name, 0) if e else 0
                    ratio = ep / m["peak"] if m["peak"] > 0 else float("inf")
                    flag = "  UNDER" if ep < m["peak"] else ""
                    print(f"  {['h', '2h', '4h'][min(mesh, 2)]:>4} {stage_name:14} {m['peak'] / _MIB:12.1f} {ep / _MIB:9.1f} "
                          f"{ratio:6.2f} {m['kept'] / _MIB:12.1f} {ek / _MIB:9.1f}{flag}")
                    stages.append({"mesh": mesh, "stage": stage_name, "traced_peak": m["peak"], "estimate_peak": ep,
                                   "traced_kept": m["kept"], "estimate_kept": ek, "s": round(m["s"], 2)})
                print(f"  whole solve: traced peak {whole / _MIB:.1f} MiB, estimate {total / _MIB:.1f} MiB "
                      f"({total / max(whole, 1):.2f} x)")
                rows.append({"n": n, "desk": args.desk, "quality": name, "patches": res.patches["count"], "luminaires": len(scene.luminaires),
                             "sensors": sensors, "mesh_error": bool(args.mesh_error), "wall_s": round(wall, 1),
                             "traced_peak": whole, "estimate": total, "stages": stages})
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
