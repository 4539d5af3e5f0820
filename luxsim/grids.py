"""Calculation grids luxsim makes itself when a stage has none (EN 12464-1 work plane)."""

from __future__ import annotations

import math

import numpy as np

from .scene import Scene, SensorGrid

__all__ = ["en12464_spacing_m", "workplane_grid", "grids_to_solve"]


def en12464_spacing_m(longer_side_m: float) -> float:
    """Maximum grid spacing p = 0.2 * 5^log10(d), metres (EN 12464-1:2011, Annex/4.4).

    Parameters
    ----------
    longer_side_m : float
        Longer dimension d of the calculation area, metres.
    """
    return 0.2 * 5.0 ** math.log10(max(longer_side_m, 1e-9))


def workplane_grid(scene: Scene, height_m: float = 0.75, margin_m: float = 0.5) -> SensorGrid:
    """A horizontal work-plane grid over the room's bounding box.

    The grid is ``height_m`` above the lowest point of the geometry along ``scene.up``, inset
    ``margin_m`` from the bounding box on each side (less if the room is smaller than 2 x margin),
    with points at the centres of square-ish cells whose size does not exceed the EN 12464-1
    spacing of the longer side.  Normals point up.
    """
    lo, hi = scene.bounds_m()
    up_axis = int(np.argmax(np.abs(scene.up)))
    axes = [a for a in range(3) if a != up_axis]
    ext = [hi[a] - lo[a] for a in axes]
    m = [min(margin_m, 0.25 * e) for e in ext]
    size = [e - 2 * mm for e, mm in zip(ext, m)]
    p = en12464_spacing_m(max(size))
    counts = [max(1, math.ceil(s / p - 1e-9)) for s in size]
    coords = [lo[a] + mm + (np.arange(n) + 0.5) * s / n for a, mm, n, s in zip(axes, m, counts, size)]
    g0, g1 = np.meshgrid(coords[0], coords[1], indexing="ij")
    pts = np.zeros((g0.size, 3))
    pts[:, axes[0]] = g0.ravel()
    pts[:, axes[1]] = g1.ravel()
    floor = lo[up_axis] if scene.up[up_axis] > 0 else hi[up_axis]
    pts[:, up_axis] = floor + np.sign(scene.up[up_axis]) * height_m
    return SensorGrid("/luxsim/Workplane", pts, scene.up[None], generated=True)


def grids_to_solve(scene: Scene, make_default_grid: bool = True) -> tuple[list[SensorGrid], list[str]]:
    """The scene's calculation grids, or the generated work plane when it has none.

    Parameters
    ----------
    scene : Scene
    make_default_grid : bool
        Add :func:`workplane_grid` when the scene has no grid.

    Returns
    -------
    grids : list of SensorGrid
    warnings : list of str
        Says so when a grid was generated.
    """
    grids = list(scene.grids)
    if grids or not make_default_grid:
        return grids, []
    g = workplane_grid(scene)
    return [g], [f"the stage has no calculation grid: made {g.path}, {g.n_points} points 0.75 m above "
                 f"the floor, 0.5 m in from the walls (EN 12464-1 spacing)"]
