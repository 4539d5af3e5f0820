"""Radiance side by side: error against wall time of luxsim presets, --target-error and Radiance settings, in one run.

Usage::

    python benchmarks/vs_radiance.py --quick            # about 2 min (see docs/radiance.md)
    python benchmarks/vs_radiance.py --runs 3           # the full comparison (about 70 min on 2 shared cores)
    python benchmarks/vs_radiance.py --scenes cube --rhos 0.9 --runs 3     # one cube (docs/radiance.md)
    python benchmarks/vs_radiance.py --scenes office --radiance-reference "-aa 0 -ad 8192 -ab 300 -lw 1e-8 -lr 0"

Scenes: (a) the closed 4 m cube with an isotropic 10 000 lm point at its centre, rho = 0.5, 0.9
and 0.95 (``--rhos``), sensors 1 mm above the floor facing up (10 x 10 cell centres; 4 x 4 with
--quick); (b) the office example as it is: its five photometric panels have luxsim's black
luminous openings (docs/luminaire-openings.md), and the exporter writes the same openings for
Radiance (docs/radiance.md).  Each scene is exported once with ``luxsim.export.export_radiance``,
so both codes see the same triangles, reflectances, luminaires, openings and sensors.

References (an error is ``|E / E_ref - 1|`` per sensor, max and mean over the scene's sensors):

* Radiance at its most accurate setting, by default ``rtrace -I -aa 0 -ad 2048 -ab 300 -lw 1e-8
  -lr 0`` (no ambient cache, 300 bounces; ``--radiance-reference``) with exact direct-light options
  (always computed);
* luxsim's ``reference`` preset, seed 9999 (not with --quick or --no-luxsim-reference: 80 s for the
  cube, 330 s and 6.6 GiB for the office).  Each reference is also scored against the other;
  references are timed once (single runs).

In the cube both references are averaged over the floor grid's eight symmetries (D4 about the
centre: the cube, the source and the grid have them, the exact answer does too), which divides
their sampling noise by about sqrt(8) and leaves their bias; the errors of the rows are taken
against these symmetrised references.  The cube also gets its closed form: every face of the cube
receives the same flux, so the floor-average inter-reflected illuminance is ``rho Phi / (S (1 -
rho))`` exactly; the mean over the sensors of ``E - E_direct`` (``E_direct = Phi / (4 pi) cos /
d^2``, exact, no occluder) is compared with it.  The sensors sample the floor at cell centres (a
midpoint rule), which has an error of its own that both codes share (rho = 0.5: +1.4 % with 4 x 4
sensors, +0.14 % with 20 x 20): a code is right when it deviates as much as the other reference does.

Direct light: Radiance ``-ab 0`` against luxsim's ``direct_lux`` (sensor by sensor), printed per
luxsim row.  Coverage: the share of sensors whose ``|E - E_ref| <= ci95`` (luxsim's own interval)
against each reference.

luxsim runs in this process after one warm-up solve, as ``luxsim solve`` does (``mesh_error=True``,
the Richardson mesh-error estimate included; ``--no-mesh-error``: the solve only), seeds 1..runs.
The luminaire schedule's tabular UGR (CIE 190 standard room, :func:`luxsim.glare.tabular_ugr`: a
property of each photometric file, computed once per file per process and which Radiance has no
counterpart of) is computed before the timed runs and its time printed on its own line, so every
preset row times the same work: the sensors' illuminance, its interval and the other engineering
metrics;
``--target-error`` rows (:data:`LUXSIM_TARGETS`) run ``luxsim.solve(target_error=...)``.  Radiance
runs the export's ``run.sh`` (oconv + rtrace with ``-n procs``); with ``-n 2`` its results are not
repeatable either (the office at ``-ad 8192 -ab 300``: 0.24 % max, 0.08 % mean between two runs;
``-ad 2048 -ab 100``: 0.45 % max), so a Radiance reference carries that noise.  Times are medians of
``--runs`` runs (``--radiance-runs`` for Radiance).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import luxsim  # noqa: E402
import luxsim.glare  # noqa: E402
from luxsim.examples import example_path  # noqa: E402
from luxsim.export.radiance import DIRECT_OPTIONS, export_radiance, run_radiance  # noqa: E402
from scenes import closed_cube  # noqa: E402

RADIANCE_REFERENCE = "-aa 0 -ad 2048 -ab 300 -lw 1e-8 -lr 0"
#: (label, rtrace options without the direct-light ones, in --quick?), cheapest first
RADIANCE_LADDER = [
    ("ab2", "-ab 2 -ad 512 -aa 0 -lw 1e-3 -lr 0", True),
    ("ab8", "-ab 8 -ad 1024 -aa 0 -lw 1e-5 -lr 0", True),
    ("ab30", "-ab 30 -ad 1024 -aa 0 -lw 1e-6 -lr 0", True),
    ("ab5 cached", "-ab 5 -ad 512 -aa 0.2 -ar 64 -lw 1e-4", False),  # 70 s on the office: the cache does not pay for 55 points
    ("ab100", "-ab 100 -ad 2048 -aa 0 -lw 1e-7 -lr 0", False),
    ("ab100 ad4096", "-ab 100 -ad 4096 -aa 0 -lw 1e-7 -lr 0", False),
]
LUXSIM_PRESETS = [("draft", True), ("standard", True), ("high", False)]
#: (label, --target-error, in --quick?): luxsim.solve(quality="standard", target_error=...), cube scenes only
LUXSIM_TARGETS = [("target 0.2%", 0.002, True)]
CUBE_RHOS = (0.5, 0.9, 0.95)
FLUX_LM = 10000.0
CUBE_M = 4.0


def errors(E: np.ndarray, ref: np.ndarray | None) -> tuple[float, float] | None:
    """(max, mean) relative error of E against ref, or None without a reference."""
    if ref is None:
        return None
    e = np.abs(E / ref - 1.0)
    return float(e.max()), float(e.mean())


def cube_direct(points: np.ndarray) -> np.ndarray:
    """Exact direct illuminance of the centred isotropic point on upward sensors, lx."""
    d = np.array([CUBE_M / 2] * 3) - points
    r2 = np.einsum("ij,ij->i", d, d)
    return FLUX_LM / (4 * np.pi) * d[:, 2] / np.sqrt(r2) / r2


def time_luxsim(scene, preset: str, runs: int, mesh_error: bool = True, target_error: float | None = None):
    """Median wall time, sensor lux, direct lux and ci95 (first run) and the run times of a luxsim setting."""
    walls, first = [], None
    for seed in range(1, runs + 1):
        t0 = time.perf_counter()
        r = luxsim.solve(scene, quality=preset, seed=seed, mesh_error=mesh_error or target_error is not None,
                         target_error=target_error)
        walls.append(time.perf_counter() - t0)
        if first is None:
            first = r
    cat = lambda attr: np.concatenate([getattr(g, attr) for g in first.grids])  # noqa: E731
    return statistics.median(walls), cat("illuminance_lux"), cat("direct_lux"), cat("ci95_lux"), walls, first


def symmetrise_floor(E: np.ndarray | None, n: int) -> np.ndarray | None:
    """Mean of an n x n floor grid's values (meshgrid "ij" order) over the square's 8 symmetries."""
    if E is None:
        return None
    g = np.asarray(E, dtype=np.float64).reshape(n, n)
    ops = [g, g[::-1], g[:, ::-1], g[::-1, ::-1]]
    return np.mean(ops + [o.T for o in ops], axis=0).ravel()


def coverage(E: np.ndarray, ci95: np.ndarray | None, ref: np.ndarray | None) -> float | None:
    """Share of sensors with |E - ref| <= ci95."""
    if ci95 is None or ref is None:
        return None
    return float(np.mean(np.abs(E - ref) <= ci95))


def time_radiance(export, options: str, runs: int, procs: int) -> tuple[float, np.ndarray, list[float]]:
    walls, E = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        E = run_radiance(export, rtrace_options=f"{options} {DIRECT_OPTIONS}", processes=procs)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls), E, walls


def bench_scene(name: str, scene, out: Path, args, log) -> dict:
    t0 = time.perf_counter()
    exp = export_radiance(scene, out / f"radiance_{name.replace(' ', '_')}")
    export_s = time.perf_counter() - t0
    log(f"\n== {name}: exported in {export_s:.2f} s ({exp.n_polygons} polygons, {exp.n_sensors} sensors)")
    cube_n = int(round(np.sqrt(exp.n_sensors))) if name.startswith("cube") else None
    sym = (lambda E: symmetrise_floor(E, cube_n)) if cube_n else (lambda E: E)  # noqa: E731
    t0 = time.perf_counter()
    rad_direct = run_radiance(exp, rtrace_options=f"-ab 0 {DIRECT_OPTIONS}", processes=args.procs)
    log(f"   Radiance direct (-ab 0): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    rad_ref_raw = run_radiance(exp, rtrace_options=f"{args.radiance_reference} {DIRECT_OPTIONS}", processes=args.procs)
    rad_ref_s = time.perf_counter() - t0
    rad_ref = sym(rad_ref_raw)
    log(f"   Radiance reference {args.radiance_reference}: {rad_ref_s:.1f} s")
    lux_ref, lux_ref_s, lux_ref_raw = None, None, None
    if not (args.quick or args.no_luxsim_reference):
        t0 = time.perf_counter()
        try:
            r = luxsim.solve(scene, quality="reference", seed=9999, mesh_error=False)
        except luxsim.InputError as err:  # the memory guard on a loaded machine: the best that fits
            log(f"   luxsim reference refused ({err}); using high with 16384 gather rays instead")
            t0 = time.perf_counter()
            r = luxsim.solve(scene, quality="high", seed=9999, mesh_error=False, gather_rays=16384)
        lux_ref_s = time.perf_counter() - t0
        lux_ref_raw = np.concatenate([g.illuminance_lux for g in r.grids])
        lux_ref = sym(lux_ref_raw)
        log(f"   luxsim reference: {lux_ref_s:.1f} s, {r.patches['count']} patches")

    def row(code, setting, label, wall, E, walls=None, E_direct=None, ci95=None, extra=None):
        d = {"code": code, "setting": setting, "label": label, "time_s": wall, "walls": walls,
             "vs_radiance": errors(E, rad_ref), "vs_luxsim": errors(E, lux_ref), "E": E,
             "direct_vs_radiance": errors(E_direct, rad_direct) if E_direct is not None else None,
             "coverage_vs_radiance": coverage(E, ci95, rad_ref), "coverage_vs_luxsim": coverage(E, ci95, lux_ref)}
        if ci95 is not None:
            d["ci95_rel_max"] = float(np.max(ci95 / E))
        return d | (extra or {})

    rows = [row("Radiance", "reference " + args.radiance_reference, "R ref", rad_ref_s, rad_ref)]
    rows[0]["vs_luxsim_unsymmetrised"] = errors(rad_ref_raw, lux_ref)
    if lux_ref is not None:
        rows.append(row("luxsim", "reference", "reference", lux_ref_s, lux_ref))
        rows[-1]["vs_radiance_unsymmetrised"] = errors(lux_ref_raw, rad_ref)
    me = not args.no_mesh_error
    t0 = time.perf_counter()
    tables = [luxsim.glare.tabular_ugr(lum) for lum in getattr(scene, "luminaires", [])
              if lum.distribution is not None and len(lum.triangles_m)]
    if tables:
        log(f"   luxsim tabular UGR of the photometric luminaires ({len(tables)}, once per file per process, "
            f"not in the rows' times): {time.perf_counter() - t0:.2f} s")
    for preset, in_quick in LUXSIM_PRESETS:
        if args.quick and not in_quick:
            continue
        wall, E, Ed, ci, walls, _ = time_luxsim(scene, preset, args.runs, mesh_error=me)
        rows.append(row("luxsim", preset, preset, wall, E, walls, Ed, ci))
        log(f"   luxsim {preset}: {wall:.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)})")
    for label, target, in_quick in LUXSIM_TARGETS:
        if (args.quick and not in_quick) or not name.startswith("cube"):  # the acceptance's cube; the office: presets
            continue
        wall, E, Ed, ci, walls, res = time_luxsim(scene, "standard", args.runs, target_error=target)
        steps = [{k: st.get(k) for k in ("patches", "time_s", "worst_ci95_rel", "refined")} for st in res.target["steps"]]
        rows.append(row("luxsim", f"--target-error {target:g}", label, wall, E, walls, Ed, ci,
                        {"target": {"achieved_rel": res.target["achieved_rel"], "met": res.target["met"], "steps": steps}}))
        log(f"   luxsim {label}: {wall:.2f} s (runs {', '.join(f'{w:.2f}' for w in walls)}), "
            f"{len(steps)} steps, achieved ci95 {res.target['achieved_rel']:.3%}")
    for label, opts, in_quick in RADIANCE_LADDER:
        if args.quick and not in_quick:
            continue
        wall, E, walls = time_radiance(exp, opts, args.radiance_runs, args.procs)
        rows.append(row("Radiance", opts, "R " + label, wall, E, walls))
        log(f"   Radiance {label}: {wall:.2f} s")
    result = {"scene": name, "sensors": exp.n_sensors, "export_s": export_s, "rows": rows,
              "radiance_direct_lux": rad_direct.tolist(), "symmetrised": bool(cube_n)}
    if name.startswith("cube"):
        rho = float(name.split("=")[1])
        pts = np.concatenate([g.points_m for g in scene.grids])
        closed = rho * FLUX_LM / (6 * CUBE_M ** 2 * (1 - rho))
        direct = cube_direct(pts)
        result["closed_form"] = {"indirect_lux": closed, "codes": {
            row["label"]: float(np.mean(row["E"] - direct) / closed - 1) for row in rows}}
        result["radiance_direct_vs_exact"] = errors(rad_direct, direct)
    return result


def _pct(e: tuple[float, float] | None) -> tuple[str, str]:
    return ("-", "-") if e is None else (f"{e[0]:.2%}", f"{e[1]:.2%}")


def table(results: list[dict], markdown: bool) -> str:
    head = ["scene", "code", "setting", "time (s, median)", "max err vs Radiance ref", "mean err vs Radiance ref",
            "max err vs luxsim ref", "mean err vs luxsim ref", "direct max / mean vs Radiance -ab 0",
            "widest ci95", "in ci95 (R ref / l ref)"]
    body = []
    for res in results:
        for row in res["rows"]:
            d = row.get("direct_vs_radiance")
            cov = [row.get("coverage_vs_radiance"), row.get("coverage_vs_luxsim")]
            body.append([res["scene"], row["code"], row["setting"], f"{row['time_s']:.2f}",
                         *_pct(row["vs_radiance"]), *_pct(row["vs_luxsim"]),
                         "-" if d is None else f"{d[0]:.3%} / {d[1]:.3%}",
                         f"{row['ci95_rel_max']:.2%}" if "ci95_rel_max" in row else "-",
                         " / ".join("-" if c is None else f"{c:.0%}" for c in cov) if any(c is not None for c in cov) else "-"])
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    width = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i < 3 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, width)))  # noqa: E731
    return "\n".join([fmt(head), "-" * (sum(width) + 2 * (len(width) - 1))] + [fmt(b) for b in body])


def closed_form_lines(results: list[dict]) -> list[str]:
    out = []
    for res in results:
        cf = res.get("closed_form")
        if cf:
            devs = ", ".join(f"{k} {v:+.2%}" for k, v in cf["codes"].items())
            out.append(f"{res['scene']}: rho Phi / (S (1 - rho)) = {cf['indirect_lux']:.1f} lx; mean over the "
                       f"{res['sensors']} sensors (a midpoint rule over the floor) of E - E_direct vs it: {devs}")
        rd = res.get("radiance_direct_vs_exact")
        if rd:
            out.append(f"{res['scene']}: Radiance -ab 0 vs the exact direct light: max {rd[0]:.3%}, mean {rd[1]:.3%}")
        for row in res["rows"]:
            if row["label"] == "R ref" and row.get("vs_luxsim_unsymmetrised"):
                u = row["vs_luxsim_unsymmetrised"]
                out.append(f"{res['scene']}: Radiance reference before symmetrising vs luxsim reference: max {u[0]:.2%}, "
                           f"mean {u[1]:.2%}")
            if "target" in row:
                t = row["target"]
                out.append(f"{res['scene']}: {row['label']}: achieved ci95 {t['achieved_rel']:.3%} (met: {t['met']}); steps: "
                           + "; ".join(f"{st['patches']} patches {st['time_s']:.2f} s worst {st['worst_ci95_rel']:.3%}"
                                       for st in t["steps"]))
    return out


def equal_error_lines(results: list[dict]) -> list[str]:
    """Per luxsim row: the cheapest Radiance setting (the reference excluded) whose max and mean
    error against the Radiance reference are both at most luxsim's, and the time ratio; when no
    setting reaches it, the ratio to the most accurate one tried (least max error) is a lower
    bound (">")."""
    out = []
    for res in results:
        rad = [r for r in res["rows"] if r["code"] == "Radiance" and r["label"] != "R ref" and r["vs_radiance"]]
        for row in res["rows"]:
            if row["code"] != "luxsim" or not row["vs_radiance"] or row["label"] == "reference":
                continue
            mx, mean = row["vs_radiance"]
            ok = [r for r in rad if r["vs_radiance"][0] <= mx and r["vs_radiance"][1] <= mean]
            if ok:
                r = min(ok, key=lambda r: r["time_s"])
                out.append(f"{res['scene']}: luxsim {row['label']} ({row['time_s']:.2f} s, max {mx:.2%} / mean {mean:.2%}) "
                           f"vs Radiance {r['label']} ({r['time_s']:.2f} s, {r['vs_radiance'][0]:.2%} / "
                           f"{r['vs_radiance'][1]:.2%}), the cheapest at most as far off: {r['time_s'] / row['time_s']:.1f}x")
            elif rad:
                r = min(rad, key=lambda r: r["vs_radiance"][0])
                out.append(f"{res['scene']}: luxsim {row['label']} ({row['time_s']:.2f} s, max {mx:.2%} / mean {mean:.2%}): "
                           f"no Radiance setting but the reference is as close; the most accurate tried, {r['label']} "
                           f"({r['time_s']:.2f} s, {r['vs_radiance'][0]:.2%} / {r['vs_radiance'][1]:.2%}), "
                           f"is > {r['time_s'] / row['time_s']:.1f}x")
    return out


def plot(results: list[dict], path: Path) -> str:
    """One log-log chart (time, max error vs the Radiance reference) per scene, stacked; PNG."""
    try:
        from luxsim.plot_png import ChartPoint, loglog_chart, write_png
    except ImportError as err:
        return f"no plot ({err})"
    charts = []
    for res in results:
        pts = [ChartPoint(row["time_s"], max(row["vs_radiance"][0], 1e-5), row["label"], marked=row["code"] == "Radiance")
               for row in res["rows"] if row["vs_radiance"] is not None]
        charts.append(loglog_chart(pts, title=f"{res['scene']}: error vs wall time ({res['sensors']} sensors)",
                                   xlabel="wall time, s (median)", ylabel="max error vs Radiance -ab 300",
                                   note="blue: luxsim presets; green, ringed: Radiance settings",
                                   y_format=lambda v: f"{v:.2%}", height=420))
    write_png(path, np.concatenate(charts, axis=0))
    return f"wrote {path}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="4 x 4 cube sensors, draft/standard and 3 Radiance settings, 1 run, no luxsim reference")
    ap.add_argument("--runs", type=int, default=None, help="runs per setting (median time); default 3, 1 with --quick")
    ap.add_argument("--procs", type=int, default=os.cpu_count() or 1, help="rtrace processes (-n), default: all cores")
    ap.add_argument("--out", default=None, help="folder for vs_radiance.png/.json and the exports (default: a temp folder)")
    ap.add_argument("--markdown", action="store_true", help="print the table as markdown")
    ap.add_argument("--scenes", default="cube,office", help="cube, office or both (default)")
    ap.add_argument("--rhos", default=",".join(map(str, CUBE_RHOS)), help="cube reflectances (default 0.5,0.9,0.95)")
    ap.add_argument("--radiance-reference", default=RADIANCE_REFERENCE,
                    help=f"rtrace options of the Radiance reference (default {RADIANCE_REFERENCE})")
    ap.add_argument("--no-luxsim-reference", action="store_true", help="skip luxsim's reference preset")
    ap.add_argument("--radiance-runs", type=int, default=None,
                    help="runs per Radiance setting (its median time; the values of the first); default --runs")
    ap.add_argument("--no-mesh-error", action="store_true",
                    help="preset rows without the Richardson mesh-error solve (the solve only)")
    args = ap.parse_args(argv)
    args.runs = args.runs or (1 if args.quick else 3)
    args.radiance_runs = args.radiance_runs or args.runs
    out = Path(args.out or tempfile.mkdtemp(prefix="vs-radiance-"))
    out.mkdir(parents=True, exist_ok=True)
    log = lambda s: print(s, flush=True)  # noqa: E731
    luxsim.solve(closed_cube(0.5, n_side=2), quality="draft", seed=0, mesh_error=False)  # warm-up
    scenes: list[tuple[str, object]] = []
    if "cube" in args.scenes:
        rhos = [float(x) for x in args.rhos.split(",") if x.strip()]
        scenes += [(f"cube rho={rho}", closed_cube(rho, n_side=4 if args.quick else 10)) for rho in rhos]
    if "office" in args.scenes:
        scenes.append(("office", luxsim.read_stage(example_path("office"))))
    results = [bench_scene(name, sc, out, args, log) for name, sc in scenes]
    log(f"\nruns per setting: luxsim {args.runs}, Radiance {args.radiance_runs}; rtrace -n {args.procs}; luxsim: in-process, mesh_error={not args.no_mesh_error}; "
        f"every Radiance setting adds: {DIRECT_OPTIONS}\n")
    log(table(results, args.markdown))
    for line in closed_form_lines(results) + equal_error_lines(results):
        log(line)
    (out / "vs_radiance.json").write_text(json.dumps(
        [{**r, "rows": [{k: v for k, v in row.items() if k != "E"} | {"E_lux": np.asarray(row["E"]).tolist()} for row in r["rows"]]}
         for r in results], indent=1))
    log(plot(results, out / "vs_radiance.png"))
    log(f"wrote {out / 'vs_radiance.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
