"""Legal but suspicious scenes: warnings before the solve (issue 13, docs/error-contract.md).

* luminaires that emit nothing: an area light with zero area is dropped (it is not listed with
  lumens), a light with 0 lm is warned about;
* placement, by casting :data:`N_DIRECTIONS` rays from every sensor and luminaire against the
  scene's own triangles (sensors and luminaires pushed 1 mm, at most 1e-4 of the scene, off their
  surface along their normal / emitting direction): a point is *enclosed* when every ray hits something, *outside* when more
  than half of them escape (from outside a closed convex room at most half of all directions meet
  it), and *behind back faces* when it is enclosed and every ray meets the back of a one-sided
  surface.  Then

  - luminaires behind back faces: the room's one-sided walls face outward (inverted); its light
    is absorbed at the first bounce (``--flip-inverted`` / :func:`flip_prims` reverses them);
  - sensors behind back faces, in an enclosure no luminaire shares: inside a solid;
  - sensors / luminaires outside, while other points are enclosed: outside every room.

  Limits: a point is judged by 14 directions; an opening larger than a hemisphere's worth of the
  view is "outside"; an open scene (no point enclosed) gets no placement warning; a solid made of
  two-sided surfaces cannot be told from a room.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import InputError
from .raycast import RayCaster
from .scene import Scene, SensorGrid, Surfaces

__all__ = ["check_scene", "placement", "flip_prims", "inverted_prims", "N_DIRECTIONS"]

AREA_KINDS = ("rect", "disk", "cylinder", "mesh")


def _directions() -> np.ndarray:
    """6 axes + 8 diagonals, turned by a fixed irrational rotation so no ray runs along an edge."""
    d = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    d += [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    v = np.asarray(d, dtype=np.float64)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    a, b, c = 0.1234, 0.2345, 0.3456  # radians
    Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    Ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    Rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    return v @ (Rz @ Ry @ Rx).T


DIRECTIONS = _directions()
N_DIRECTIONS = len(DIRECTIONS)


def _normals(corners: np.ndarray) -> np.ndarray:
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(ln > 0, ln, 1.0)


def placement(surfaces: Surfaces, points_m: np.ndarray, caster: RayCaster | None = None) -> dict:
    """Classify points against the scene's triangles.

    Parameters
    ----------
    surfaces : Surfaces
    points_m : ndarray (P, 3)
        World metres.
    caster : RayCaster, optional
        Built over ``surfaces.corners`` (made here when not given).

    Returns
    -------
    dict
        ``enclosed`` (P,) bool: every ray hit; ``outside`` (P,) bool: more than half escaped;
        ``back`` (P,) bool: enclosed and every hit is the back of a one-sided triangle;
        ``back_prims`` list of sets: prim indices whose backs point p sees (for ``back`` points).
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    P, D = len(pts), N_DIRECTIONS
    corners = surfaces.corners()
    if caster is None:
        caster = RayCaster(corners)
    o = np.repeat(pts, D, axis=0)
    d = np.tile(DIRECTIONS, (P, 1))
    tri, _ = caster.intersect(o, d) if P else (np.zeros(0, np.int64), np.zeros(0))
    tri = tri.reshape(P, D)
    hit = tri >= 0
    safe = np.where(hit, tri, 0)
    nrm = _normals(corners)
    facing_away = np.einsum("pdk,pdk->pd", DIRECTIONS[None].repeat(P, 0), nrm[safe]) > 0  # hit its back
    one_sided = ~np.asarray(surfaces.two_sided, dtype=bool)[safe]
    back_hit = hit & facing_away & one_sided
    enclosed = hit.all(axis=1)
    back = enclosed & back_hit.all(axis=1)
    outside = (~hit).sum(axis=1) * 2 > D
    prim = np.asarray(surfaces.prim_index)[safe]
    back_prims = [set(prim[i][back_hit[i]].tolist()) if back[i] else set() for i in np.flatnonzero(back)]
    full = [set() for _ in range(P)]
    for i, s in zip(np.flatnonzero(back), back_prims):  # few flagged points
        full[i] = s
    return {"enclosed": enclosed, "outside": outside, "back": back, "back_prims": full}


def _probe_points(scene: Scene, offset_m: float = 1e-3) -> np.ndarray:
    """One point per luminaire, ``offset_m`` in front of its emitting side (off a ceiling it sits on)."""
    out = []
    for lum in scene.luminaires:  # few luminaires
        if len(lum.triangles_m) and lum.kind in AREA_KINDS:
            t = lum.triangles_m
            n = _normals(t)
            a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
            c = t.mean(axis=1)
            w = a / a.sum() if a.sum() > 0 else np.full(len(a), 1.0 / len(a))
            centre, normal = (w[:, None] * c).sum(0), (w[:, None] * n).sum(0)
        else:
            centre, normal = lum.position_m, -lum.frame[:, 2]  # UsdLux lights emit towards local -Z
        ln = np.linalg.norm(normal)
        out.append(centre + (normal / ln if ln > 0 else 0.0) * offset_m)
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)


def _zero_area(t: np.ndarray) -> bool:
    """No emitting area: empty, or every triangle's area below 1e-9 of its longest edge squared."""
    if len(t) == 0:
        return True
    a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    e2 = np.max([((t[:, i] - t[:, (i + 1) % 3]) ** 2).sum(axis=1) for i in range(3)], axis=0)
    return bool(np.all(a <= 1e-9 * e2))


def _names(paths: list[str], k: int = 5) -> str:
    return ", ".join(paths[:k]) + (" ..." if len(paths) > k else "")


def inverted_prims(scene: Scene, caster: RayCaster | None = None) -> tuple[list[str], list[str]]:
    """Luminaires enclosed by back faces, and the one-sided prims whose backs they see.

    Returns
    -------
    luminaires, prims : list of str
    """
    if not scene.luminaires or not scene.surfaces.n_triangles:
        return [], []
    pl = placement(scene.surfaces, _probe_points(scene), caster)
    lums = [scene.luminaires[i].path for i in np.flatnonzero(pl["back"])]
    prims = sorted({scene.surfaces.prim_paths[k] for s in pl["back_prims"] for k in s})
    return lums, prims


def flip_prims(scene: Scene, prims: list[str]) -> Scene:
    """A copy of ``scene`` whose triangles of ``prims`` have their winding (front side) reversed."""
    if not prims:
        return scene
    s = scene.surfaces
    idx = np.flatnonzero(np.isin(np.asarray(s.prim_paths, dtype=object), np.asarray(prims, dtype=object)))
    sel = np.isin(s.prim_index, idx)
    tri = s.triangles.copy()
    tri[sel] = tri[sel][:, ::-1]
    uv = None
    if s.uv is not None:  # corner texture coordinates follow their corners
        uv = s.uv.copy()
        uv[sel] = uv[sel][:, ::-1]
    return dataclasses.replace(scene, surfaces=dataclasses.replace(s, triangles=tri, uv=uv),
                               warnings=list(scene.warnings) + [f"--flip-inverted: reversed the front side of "
                                                                f"{len(prims)} prim(s): {_names(prims)}"])


def check_scene(scene: Scene, grids: list[SensorGrid]) -> tuple[Scene, list[str]]:
    """The warnings of this module, and the scene without luminaires that have no emitting area.

    Parameters
    ----------
    scene : Scene
        Not modified.
    grids : list of SensorGrid
        The grids that will be solved (the stage's, or the generated work plane).

    Returns
    -------
    scene : Scene
        ``scene`` itself, or a copy without the dropped luminaires.
    warnings : list of str

    Raises
    ------
    InputError
        Every triangle of the scene is degenerate (nothing to light).
    """
    if scene.surfaces.n_triangles and _zero_area(scene.surfaces.corners()):
        raise InputError(scene.source, f"no geometry with area: all {scene.surfaces.n_triangles} triangle(s) are "
                                       f"degenerate (zero area)")
    warnings: list[str] = []
    keep = []
    for lum in scene.luminaires:  # few luminaires
        if lum.kind in AREA_KINDS and lum.distribution is None and _zero_area(lum.triangles_m):
            warnings.append(f"{lum.path}: zero emitting area ({lum.kind} light, e.g. inputs:width, inputs:height or "
                            f"inputs:radius = 0): emits nothing; dropped (its {lum.flux_lm:.6g} lm are not counted)")
            continue
        if lum.flux_lm == 0:
            warnings.append(f"{lum.path}: luminous flux 0 lm: emits nothing")
        keep.append(lum)
    if len(keep) != len(scene.luminaires):
        scene = dataclasses.replace(scene, luminaires=keep)
    if not scene.surfaces.n_triangles:
        return scene, warnings
    caster = RayCaster(scene.surfaces.corners())
    sensor_pts = np.concatenate([g.points_m for g in grids]) if grids else np.zeros((0, 3))
    sensor_nrm = np.concatenate([g.normals for g in grids]) if grids else np.zeros((0, 3))
    sensor_pts = sensor_pts + min(1e-3, 1e-4 * caster.extent_m) * sensor_nrm  # off a surface they lie on
    where = [f"{g.path}[{i}]" for g in grids for i in range(g.n_points)]
    lum_pts = _probe_points(scene, min(1e-3, 1e-4 * caster.extent_m))
    ps = placement(scene.surfaces, sensor_pts, caster)
    pl = placement(scene.surfaces, lum_pts, caster)
    paths = scene.surfaces.prim_paths
    inv_lums = [scene.luminaires[i].path for i in np.flatnonzero(pl["back"])]
    if inv_lums:
        prims = sorted({paths[k] for s in pl["back_prims"] for k in s})
        warnings.append(f"inverted one-sided surfaces: {len(inv_lums)} luminaire(s) ({_names(inv_lums)}) see only the "
                        f"back of {len(prims)} one-sided prim(s) ({_names(prims)}): a closed room whose walls face "
                        f"outward absorbs all inter-reflected light; fix the winding or orientation, or solve with "
                        f"--flip-inverted")
    lum_back_prims = set().union(*pl["back_prims"]) if len(pl["back_prims"]) else set()
    solid = [i for i in np.flatnonzero(ps["back"]) if not (ps["back_prims"][i] & lum_back_prims)]
    if solid:
        prims = sorted({paths[k] for i in solid for k in ps["back_prims"][i]})
        warnings.append(f"{len(solid)} sensor(s) inside a solid (every direction meets the back of one-sided "
                        f"{_names(prims)}): {_names([where[i] for i in solid])}")
    if ps["enclosed"].any() or pl["enclosed"].any():
        out_s = np.flatnonzero(ps["outside"])
        if len(out_s):
            warnings.append(f"{len(out_s)} sensor(s) outside every room (most rays from them escape the geometry): "
                            f"{_names([where[i] for i in out_s])}")
        out_l = [scene.luminaires[i].path for i in np.flatnonzero(pl["outside"])]
        if out_l:
            warnings.append(f"{len(out_l)} luminaire(s) outside every room (most rays from them escape the "
                            f"geometry): {_names(out_l)}")
    return scene, warnings
