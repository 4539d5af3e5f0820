"""``luxsim export radiance SCENE DIR``: write the same scene for Radiance (see
:mod:`luxsim.export.radiance`).  Exit status: 0 written, 2 bad input (one line naming the file or
prim)."""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``export`` subcommand (with its ``radiance`` format) on an argparse subparsers object."""
    from luxsim.export.radiance import DEFAULT_RTRACE_OPTIONS
    p = sub.add_parser("export", help="write a stage for another lighting code (radiance)")
    fmt = p.add_subparsers(dest="format", required=True)
    r = fmt.add_parser("radiance", help="Radiance scene, sensors.pts and run.sh (oconv + rtrace -I)")
    r.add_argument("scene", help="USD stage (.usda/.usdc/.usdz)")
    r.add_argument("dir", help="output folder (created; replaced as a whole by the new export, so it must be new, "
                               "empty or a previous export)")
    r.add_argument("--rtrace-options", default=DEFAULT_RTRACE_OPTIONS,
                   help=f"rtrace options written into run.sh (default: {DEFAULT_RTRACE_OPTIONS})")
    return p


def run(args) -> int:
    """Run ``luxsim export radiance`` with parsed arguments; returns the exit status (0)."""
    from luxsim.export import export_radiance
    from luxsim.export.radiance import EXPORT_LEGACY, EXPORT_MANIFEST

    from .outdir import check_output_dir

    check_output_dir(args.dir, replaceable=True, manifest=EXPORT_MANIFEST, legacy=EXPORT_LEGACY, flag="DIR")
    e = export_radiance(args.scene, args.dir, rtrace_options=args.rtrace_options)
    print(f"wrote {e.out_dir}: {e.n_polygons} polygons, {e.n_light_polygons} light polygons, "
          f"{e.n_light_spheres} light spheres, {e.n_webs} photometric webs, {e.n_sensors} sensors "
          f"({', '.join(f'{p} {n}' for p, n in e.grids)})")
    print(f"run: sh {e.files['run']}   (illuminance_lux.txt: one line per sensors.pts line)")
    for w in e.warnings:
        print(f"warning: {w}")
    return 0
