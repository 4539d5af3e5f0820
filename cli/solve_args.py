"""The solve flags every solving command takes (``luxsim solve``, ``bake``, ``render``), and the grid table."""

from __future__ import annotations

import argparse
import math
import os
import sys

__all__ = ["add_solve_knobs", "solve_options", "purposes_option", "read_options_from", "print_table"]


def _seed(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _relative(text: str) -> float:
    """``0.002`` or ``0.2%`` -> 0.002."""
    t = text.strip()
    try:
        value = float(t[:-1]) / 100.0 if t.endswith("%") else float(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0 < value < 1):
        raise argparse.ArgumentTypeError(f"must be in (0, 1) (or 0 %% .. 100 %%), got {text!r}")
    return value


def add_solve_knobs(p: argparse.ArgumentParser) -> None:
    """The solve flags (``--quality``, ``--seed``, ``--patch-edge`` ...), shared by every command that solves."""
    p.add_argument("--quality", default="standard", help="draft | standard | high | reference")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, an integer >= 0 (default 0)")
    p.add_argument("--bands", type=int, default=None, help="force the number of spectral bands")
    p.add_argument("--solver", default=None, help="auto | krylov | gauss-seidel | jacobi | progressive | hierarchical "
                   "(cluster links instead of the flat matrix: docs/hierarchical.md)")
    p.add_argument("--patch-edge", type=float, default=None, dest="patch_edge_m", help="largest patch edge, m")
    p.add_argument("--rays-per-patch", type=int, default=None, help="form-factor rays per patch")
    p.add_argument("--gather-rays", type=int, default=None,
                   help="final-gather rays per sensor, at least (see --gather-ray-share)")
    p.add_argument("--gather-ray-share", type=float, default=None, dest="gather_ray_share",
                   help="a small grid's gather rays are x4 or x16 while they stay within this share of the "
                        "form-factor rays (default 1; 0 = exactly --gather-rays)")
    p.add_argument("--tolerance", type=float, default=None, help="solver residual tolerance")
    p.add_argument("--cluster-max-angle", type=float, default=None, dest="cluster_max_angle_deg",
                   help="cluster input triangles much smaller than the patch edge into patches whose "
                        "normals spread at most this, degrees (0: off; default 25, reference 0; docs/clustering.md)")
    p.add_argument("--light-cull", type=float, default=None, dest="light_cull",
                   help="many-light culling: skip the luminaires whose influence bounds sum to at most this "
                        "fraction of a receiver's direct light (a bound in ci95); 0 = every luminaire everywhere")
    p.add_argument("--light-roulette", type=float, default=None, dest="light_roulette",
                   help="with culling: Russian roulette of the patches' minor luminaires below this share of "
                        "a patch's largest (unbiased, sampled; draft 0.125, other presets 0 = off)")
    p.add_argument("--form-factors", default=None, dest="form_factor_method",
                   help="monte-carlo (default) | hemicube | analytic")
    p.add_argument("--target-error", type=_relative, default=None, dest="target_error",
                   help="relative 95 %% half-width wanted at every sensor, e.g. 0.002 or 0.2%%: refine "
                        "(rays, patch size, bands) until met")
    p.add_argument("--target-on", default="sensors", choices=("sensors", "grid-stats"), dest="target_on",
                   help="what --target-error applies to: every sensor (default) or each grid's E_avg and E_min")
    p.add_argument("--max-time", type=float, default=None, dest="max_time_s",
                   help="with --target-error: wall-time budget, s")
    p.add_argument("--purpose", default=None,
                   help="UsdGeom purposes to light, comma-separated (default: default,render; proxy and guide skipped)")
    p.add_argument("--variant", action="append", default=[], metavar="[PRIM:]SET=NAME",
                   help="select a variant before reading (repeatable): SET=NAME on every prim with that set, "
                        "or /Prim/Path:SET=NAME on one prim")
    p.add_argument("--time", default=None, metavar="T",
                   help="time code to read the stage at: a number, 'default', 'start' or 'end' "
                        "(default: the stage's startTimeCode if it authors one, else the default values)")
    p.add_argument("--max-memory", default=None, dest="max_memory",
                   help="refuse a solve estimated to need more memory than this, before allocating "
                        "(e.g. 8G, 512M, 60%%; default 75%% of the available memory)")
    p.add_argument("--texture-lookup", default="prim", choices=("prim", "patch"), dest="texture_lookup",
                   help="a textured diffuse colour as each prim's area-weighted mean (prim, default) or "
                        "per patch over its own UV footprint (patch; its estimated error is in ci95)")
    p.add_argument("--no-mesh-error", action="store_false", dest="mesh_error",
                   help="skip the second (coarser) solve that puts the patch-size error into ci95")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--progress", action="store_true", help="print one progress line per stage even when not on a terminal")


def _memory(text: str | None) -> int | None:
    if not text:
        return None
    from luxsim.memory_guard import parse_memory
    return parse_memory(text)


def solve_options(args) -> dict:
    """The :func:`luxsim.solve` keywords of the flags :func:`add_solve_knobs` added."""
    return dict(quality=args.quality, seed=args.seed, bands=args.bands, solver=args.solver,
                patch_edge_m=args.patch_edge_m, rays_per_patch=args.rays_per_patch, gather_rays=args.gather_rays,
                tolerance=args.tolerance, form_factor_method=args.form_factor_method, mesh_error=args.mesh_error,
                light_cull=args.light_cull, light_roulette=args.light_roulette, gather_ray_share=args.gather_ray_share,
                target_error=args.target_error, max_time_s=args.max_time_s, target_on=args.target_on,
                max_memory_bytes=_memory(args.max_memory), texture_lookup=getattr(args, "texture_lookup", "prim"),
                cluster_max_angle_deg=args.cluster_max_angle_deg)


def purposes_option(args) -> tuple[str, ...] | None:
    """``--purpose a,b`` as a tuple (None: the reader's default)."""
    if args.purpose is None:
        return None
    return tuple(t.strip() for t in args.purpose.split(",") if t.strip())


def read_options_from(args) -> dict:
    """``read_stage`` keywords from the reading flags (``--purpose``, ``--variant``, ``--time``)."""
    opts: dict = {}
    if getattr(args, "purpose", None) is not None:
        opts["purposes"] = tuple(t.strip() for t in args.purpose.split(",") if t.strip())
    if getattr(args, "variant", None):
        opts["variants"] = tuple(args.variant)
    if getattr(args, "time", None) is not None:
        opts["time"] = args.time
    return opts


def print_table(results, out=sys.stdout) -> None:
    """The per-grid table (points, E_avg, E_m, E_min, E_max, U0, largest ci95, verdict) and the engineering
    lines (verdict reasons, E_z, UGR, luminaire schedule, walls and ceiling) printed after a solve."""
    eng = results.engineering
    if eng:
        print(f"maintenance factor: {eng['maintenance_factor']:g} ({eng['maintenance_factor_source']}); "
              f"E_m/lx = maintained mean", file=out)
    head = (f"{'grid':<34s} {'points':>6s} {'E_avg/lx':>9s} {'E_m/lx':>8s} {'E_min/lx':>9s} {'E_max/lx':>9s} "
            f"{'U0':>6s} {'ci95/lx':>8s}  verdict")
    print(head, file=out)
    print("-" * len(head), file=out)
    for g in results.grids:
        s = g.stats
        sm = g.extra.get("stats_maintained", s)
        u0 = f"{s['U0']:.3f}" if s["U0"] is not None else "  -  "
        ci = float(g.ci95_lux.max()) if len(g.ci95_lux) else 0.0
        v = g.extra.get("verdict")
        print(f"{g.path:<34s} {g.points_m.shape[0]:>6d} {s['E_avg_lux']:>9.1f} {sm['E_avg_lux']:>8.1f} "
              f"{s['E_min_lux']:>9.1f} {s['E_max_lux']:>9.1f} {u0:>6s} {ci:>8.2f}  "
              f"{v['overall'] if v else '(no requirement)'}", file=out)
    for g in results.grids:
        v = g.extra.get("verdict")
        if v:
            print(f"  {g.path}: {v['reason']}", file=out)
        c = g.extra.get("cylindrical")
        if c:
            mi = f"{c['modelling_index']:.2f}" if c["modelling_index"] is not None else "-"
            print(f"  {g.path}: E_z {c['E_z_avg_lux']:.1f} lx (min {c['E_z_min_lux']:.1f}), semi-cylindrical "
                  f"{c['semi_cylindrical_avg_lux']:.1f} lx, modelling index {mi} at {c['height_m']:.2f} m", file=out)
    for o in eng.get("observers", []):
        u = f"{o['ugr']:.1f} +- {o['ugr_ci95']:.1f}" if o["ugr"] is not None else "- (no luminaire in view)"
        print(f"UGR {u} at {o['path']}[{o['index']}] ({', '.join(f'{x:.2f}' for x in o['position_m'])}) m, "
              f"L_b {o['background_luminance_cd_m2']:.1f} cd/m^2, {len(o['luminaires'])} luminaire(s) in view", file=out)
    for row in eng.get("luminaire_schedule", []):
        t = row.get("tabular_ugr")
        tab = (f"tabular UGR (CIE 190 4Hx8H 0.7/0.5/0.2) {t['ugr_crosswise']:.1f} crosswise / "
               f"{t['ugr_endwise']:.1f} endwise" if t and t.get("ugr_crosswise") is not None else "no tabular UGR")
        cct = f"{row['cct_K']:.0f} K" if row.get("cct_K") else "- K"
        name = os.path.basename(row["file"]) if row["file"] else row["kind"]
        print(f"luminaire {row['count']} x {row['lumens']:.0f} lm, {cct}, {name}: {tab}", file=out)
    rs = eng.get("room_surfaces") or {}
    for k, v in rs.items():
        if v.get("E_avg_lux") is not None:
            print(f"{k}: E_m {v['E_avg_lux']:.1f} lx vs >= {v['requirement_lux']:g} lx (EN 12464-1:2021): "
                  f"{v['verdict']}", file=out)
