"""``luxsim render SCENE [--camera PRIM] -o view.exr``: solve a stage and ray-trace a view of the
solution (:mod:`luxsim.view`): a float EXR with named channels (R, G, B and luminance in cd/m^2,
illuminance and its stated error in lx), a tone-mapped sRGB PNG and the manifest ``<name>.json``
beside it, moved in together as one set (docs/output-set.md).  Takes every solve flag of ``luxsim solve``.

Exit status: 0 written, 2 bad input (one line naming the file, prim or flag).
"""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "run"]


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``render`` subcommand on an argparse subparsers object."""
    from .solve_args import add_solve_knobs
    p = sub.add_parser("render", help="solve a stage and ray-trace a view of the solution (EXR + PNG)")
    p.add_argument("scene", nargs="?", help="USD stage (.usda/.usdc/.usdz); default: the built-in office example")
    p.add_argument("-o", "--out", default="view.exr", help="the EXR to write (default view.exr); the PNG goes beside it")
    p.add_argument("--camera", default=None, help="a UsdGeom.Camera prim (default: the stage's only camera, else a "
                                                   "view from a top corner of the scene towards its centre)")
    p.add_argument("--width", type=int, default=320, help="pixels across (default 320)")
    p.add_argument("--height", type=int, default=None, help="pixels down (default: from the camera's apertures)")
    p.add_argument("--interpolation", default="gouraud", help="inter-reflected light at a pixel: gouraud "
                                                              "(per-vertex, default) | patch (patch-constant)")
    p.add_argument("--shadow-rays", type=int, default=16, dest="shadow_rays",
                   help="shadow rays per pixel and area luminaire (default 16)")
    p.add_argument("--camera-time", type=float, default=None, dest="camera_time",
                   help="time code of the camera (default: the default time)")
    add_solve_knobs(p)
    return p


def run(args) -> int:
    """Run ``luxsim render`` with parsed arguments; returns the exit status (0)."""
    import numpy as np

    import luxsim
    from luxsim.camera import default_camera
    from luxsim.examples import example_path
    from luxsim.usd.camera import read_camera, stage_cameras
    from luxsim.view import check_view_path, render_view

    from .solve_args import read_options_from, solve_options
    from .progress import StageProgress

    scene_path = args.scene or str(example_path("office"))
    check_view_path(args.out)  # before any work
    camera_path = args.camera
    if camera_path is None:
        found = stage_cameras(scene_path)
        camera_path = found[0] if len(found) == 1 else None
    camera = read_camera(scene_path, camera_path, time=args.camera_time) if camera_path else None
    scene = luxsim.read_stage(scene_path, **read_options_from(args))
    if camera is None:
        lo, hi = scene.bounds_m()
        camera = default_camera(lo, hi, scene.up)
    bar = StageProgress(enabled=not args.quiet, log_stages=args.progress)
    try:
        res = luxsim.solve(scene, progress=bar, **solve_options(args))
        bar("render", 0.99)
        img = render_view(res, camera, args.width, args.height, interpolation=args.interpolation,
                          shadow_rays=args.shadow_rays)
    except BaseException:
        bar.close(clear=True)
        raise
    bar.close()
    paths = img.write(args.out, {"scene": str(res.scene), "quality": res.quality["name"], "seed": res.seed,
                                 "luxsim_version": res.luxsim_version})
    H, W = img.shape
    surf = img.patch >= 0
    print(f"scene: {res.scene}")
    print(f"camera: {camera.name}  {W} x {H} px  interpolation: {img.interpolation}")
    if surf.any():
        e, de = img.illuminance_lux[surf], img.illuminance_error_lux[surf]
        print(f"surfaces seen: illuminance {e.min():.0f} .. {e.max():.0f} lx (median {np.median(e):.0f}); stated "
              f"error median {np.median(de):.1f} lx, 95th percentile {np.percentile(de, 95):.1f} lx")
    print(f"note: {img.note}")
    print(f"wrote {paths['exr']} (channels R G B luminance [cd/m^2], illuminance illuminance_error [lx]), {paths['png']}, "
          f"{paths['manifest']}")
    return 0

