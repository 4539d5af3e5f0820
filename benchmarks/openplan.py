"""The open-plan office of issue 10: n x n bays of 6 m x 6 m, written as a USD stage.

Each bay (origin at its south-west floor corner; Z-up, metres):

* a desk: a closed slab 1.6 m x 0.8 m, 25 mm thick, top at 0.72 m, centred at (3.5, 3.0);
* a partition 1.2 m high, 3.0 m long (along y), 50 mm thick, centred at x = 1.0, y = 1.5 .. 4.5
  (between two work-plane rows, so no sensor lies inside it);
* two recessed 0.6 m x 0.6 m ``UsdLux.RectLight`` panels of 3600 lm (Lambertian), at
  (3.0, 1.5) and (3.0, 4.5), z = 2.79 m, emitting down.

The floor (rho 0.2), the ceiling (0.8, at 2.8 m) and the four outer walls (0.5) are one quad each
(the reader grids them); furniture rho 0.5.  One work-plane grid over the whole floor: 0.5 m
spacing at the cell centres (0.25, 0.75, ...) at z = 0.75 m, facing +Z -- 144 sensors per bay.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

BAY_M = 6.0
HEIGHT_M = 2.8
REFLECTANCE = {"Floor": 0.2, "Ceiling": 0.8, "Wall": 0.5, "Furniture": 0.5}
DESK_CENTRE = (3.5, 3.0)
DESK_SIZE = (1.6, 0.8)
DESK_TOP_Z = 0.72
DESK_THICKNESS = 0.025
PARTITION = (1.0, 3.0, 0.05, 3.0, 1.2)  # centre x, centre y, thickness (x), length (y), height
LIGHT_XY = [(3.0, 1.5), (3.0, 4.5)]
LIGHT_SIZE_M = 0.6
LIGHT_Z = 2.79
LIGHT_FLUX_LM = 3600.0
GRID_SPACING_M = 0.5
GRID_Z = 0.75

_BOX_FACES = [(4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7), (0, 3, 2, 1)]


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float):
    """Corners and quads of a closed box, normals outward."""
    pts = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
           (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    return pts, _BOX_FACES


def counts(n: int) -> dict:
    """Floor area (m^2), luminaires and sensors of the n x n floor."""
    per_side = round(n * BAY_M / GRID_SPACING_M)
    return {"n": n, "floor_m2": (n * BAY_M) ** 2, "luminaires": 2 * n * n, "sensors": per_side ** 2}


#: Rounded desks (``desk="rounded"``): a superellipsoid slab of 4 k^2 triangles (k = 71: 20 164,
#: of which 2 x 2k at the poles have zero area), the "20 000-triangle desk" of issue 10.
ROUNDED_K = 71
ROUNDED_EXPONENT = 0.15


def rounded_slab(centre, size, k: int = ROUNDED_K, exponent: float = ROUNDED_EXPONENT):
    """Points and triangles of a slab with rounded edges (a superellipsoid: k x 2k quads split
    into triangles, outward normals), metres."""
    import numpy as np

    th = np.linspace(0.0, np.pi, k + 1)
    ph = np.linspace(0.0, 2 * np.pi, 2 * k, endpoint=False)
    T_, P_ = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.sin(T_) * np.cos(P_), np.sin(T_) * np.sin(P_), np.cos(T_)], axis=-1)
    V = (np.asarray(centre) + 0.5 * np.asarray(size) * np.sign(unit) * np.abs(unit) ** exponent).reshape(-1, 3)
    m = 2 * k
    i, j = np.meshgrid(np.arange(k), np.arange(m), indexing="ij")
    a, b = i * m + j, i * m + (j + 1) % m
    c, d = a + m, b + m
    tri = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return V, tri


def build_openplan(n: int, out: str | os.PathLike, desk: str = "box") -> Path:
    """Write the n x n open-plan stage to ``out`` (a .usda/.usdc path) and return the path.

    Parameters
    ----------
    n : int
        Bays per side (>= 1).
    out : path
        Output stage; written under a temporary name and renamed into place.
    desk : {"box", "rounded"}
        Box desks (12 triangles each) or rounded ones of the same size (:func:`rounded_slab`,
        20 164 triangles each).

    Returns
    -------
    Path
    """
    from pxr import Gf, Sdf, UsdLux  # benchmarks may import pxr; luxsim/ outside usd/ may not

    from luxsim.usd import author

    if n < 1:
        raise ValueError("n must be >= 1")
    if desk not in ("box", "rounded"):
        raise ValueError("desk must be 'box' or 'rounded'")
    X = Y = n * BAY_M
    Z = HEIGHT_M
    layer, stage = author.new_stage(1.0, "Z", ("Looks", "Room", "Furniture", "Lights", "Grids"))
    layer.customLayerData = {"description": f"luxsim open-plan benchmark: {n} x {n} bays of 6 m x 6 m",
                             "generator": "benchmarks/openplan.py"}
    mats = {k: author.define_material(stage, k, (r, r, r), reflectance=r) for k, r in REFLECTANCE.items()}
    room = {
        "Floor": ([(0, 0, 0), (X, 0, 0), (X, Y, 0), (0, Y, 0)], "Floor"),
        "Ceiling": ([(0, 0, Z), (0, Y, Z), (X, Y, Z), (X, 0, Z)], "Ceiling"),
        "WallSouth": ([(0, 0, 0), (0, 0, Z), (X, 0, Z), (X, 0, 0)], "Wall"),
        "WallNorth": ([(0, Y, 0), (X, Y, 0), (X, Y, Z), (0, Y, Z)], "Wall"),
        "WallWest": ([(0, 0, 0), (0, Y, 0), (0, Y, Z), (0, 0, Z)], "Wall"),
        "WallEast": ([(X, 0, 0), (X, 0, Z), (X, Y, Z), (X, Y, 0)], "Wall"),
    }
    for name, (quad, mat) in room.items():
        author.define_mesh(stage, f"/World/Room/{name}", quad, [4], [0, 1, 2, 3], mats[mat])

    # All desks in one mesh, all partitions in another (a floor's furniture as a TD would merge it).
    for kind in ("Desks", "Partitions"):
        pts, idx = [], []
        for i in range(n):
            for j in range(n):
                ox, oy = i * BAY_M, j * BAY_M
                if kind == "Desks":
                    cx, cy = ox + DESK_CENTRE[0], oy + DESK_CENTRE[1]
                    hx, hy = DESK_SIZE[0] / 2, DESK_SIZE[1] / 2
                    p, faces = _box(cx - hx, cx + hx, cy - hy, cy + hy, DESK_TOP_Z - DESK_THICKNESS, DESK_TOP_Z)
                else:
                    px, py, t, length, h = PARTITION
                    p, faces = _box(ox + px - t / 2, ox + px + t / 2, oy + py - length / 2, oy + py + length / 2,
                                    0.0, h)
                base = len(pts)
                pts.extend(tuple(round(c, 9) for c in q) for q in p)
                idx.extend(base + k for f in faces for k in f)
        if kind == "Desks" and desk == "rounded":
            pts, idx = [], []
            for i in range(n):
                for j in range(n):
                    cx, cy = i * BAY_M + DESK_CENTRE[0], j * BAY_M + DESK_CENTRE[1]
                    V, tri = rounded_slab((cx, cy, DESK_TOP_Z - DESK_THICKNESS / 2),
                                          (DESK_SIZE[0], DESK_SIZE[1], DESK_THICKNESS))
                    base = len(pts)
                    pts.extend(tuple(round(float(c), 9) for c in q) for q in V)
                    idx.extend(int(base + v) for v in tri.ravel())
            author.define_mesh(stage, f"/World/Furniture/{kind}", pts, [3] * (len(idx) // 3), idx, mats["Furniture"])
            continue
        author.define_mesh(stage, f"/World/Furniture/{kind}", pts, [4] * (len(idx) // 4), idx, mats["Furniture"])

    luminance = LIGHT_FLUX_LM / (math.pi * LIGHT_SIZE_M ** 2)
    k = 0
    for i in range(n):
        for j in range(n):
            for lx, ly in LIGHT_XY:
                k += 1
                light = UsdLux.RectLight.Define(stage, f"/World/Lights/Panel{k}")
                light.CreateWidthAttr(LIGHT_SIZE_M)
                light.CreateHeightAttr(LIGHT_SIZE_M)
                light.CreateIntensityAttr(float(round(luminance, 3)))
                light.AddTranslateOp().Set(Gf.Vec3d(i * BAY_M + lx, j * BAY_M + ly, LIGHT_Z))
                light.GetPrim().CreateAttribute("luxsim:luminousFlux", Sdf.ValueTypeNames.Float,
                                                custom=True).Set(LIGHT_FLUX_LM)

    per_side = round(X / GRID_SPACING_M)
    cs = [round((a + 0.5) * GRID_SPACING_M, 9) for a in range(per_side)]
    author.define_grid(stage, "/World/Grids/Workplane", [(x, y, GRID_Z) for y in cs for x in cs],
                       (0.0, 0.0, 1.0), 0.02, doc="0.5 m work-plane grid at 0.75 m, x fastest then y")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp" + out.suffix)
    layer.Export(str(tmp))
    os.replace(tmp, out)
    return out
