"""Luminous openings as geometry: a luminaire's opening shades and reflects inter-reflected light.

A real luminaire is not transparent: the light that other surfaces reflect back onto its
luminous opening is absorbed (a black opening, as Radiance's light sources are) or reflected
by it.  :func:`with_openings` turns the openings of a Scene's luminaires into reflecting
surfaces -- one extra prim per luminaire, named by the luminaire's path, with a grey material of
reflectance ``Luminaire.reflectance`` (USD ``luxsim:reflectance`` on the light, default 0, all
bands) -- so the mesher makes patches of them and the form-factor, gather and shadow rays hit
them like any surface.

Which luminaires, and where their opening lies
----------------------------------------------
The opening is the luminaire's emitting (or luminous-opening) triangles, each moved a gap g =
:func:`opening_gap_m` *behind* its own emitting face (against its normal; a cylinder light's
prism shrinks by g).  Then no ray of the luminaire itself can reach it: its shadow rays end at
(or, pushed off by the ray caster, just in front of) the emitting surface, its emission rays
leave that surface forwards, and its own direct light on the opening's patches is exactly 0 (they
lie behind it).  No change to the direct-light code is needed.

``area`` models (rect, disk, cylinder lights)
    One-sided emitters.  A two-sided area emitter has no side to hide an opening behind: it is
    left out with a warning.  Emissive meshes (``MeshLightAPI``) are not added: their own mesh
    always was a surface, with ``luxsim:reflectance`` on the prim, else its bound material, else
    0 (:mod:`luxsim.usd.read`).
``photometric`` models with a luminous opening of non-zero area
    The opening must be flat and face the nadir (local -Z), and the web must send no light behind
    it (gamma >= 90.5 deg, above :data:`BACK_LIGHT_TOLERANCE` of the peak): the opening behind the
    centre would shadow light sent backwards.  Otherwise it is left out with a warning (a
    direct/indirect pendant has no single opening).
``point`` models (points, spheres, webs without an opening)
    No opening: nothing is added.

Every opening is two-sided: its back stands for the luminaire's housing and reflects with the
same reflectance (black by default).  A one-sided back would absorb as well, but the form-factor
rays reaching it would count as leaving the scene, so a closed room (the office's ceiling above
its panels) would no longer count as closed and lose the exact closure of its form-factor rows
(:mod:`luxsim.transport.formfactors`).

When a flat opening lies in a surface (a panel authored in the ceiling plane without a hole
cut for it), the opening and the surface would be coplanar and rays would hit either at random.
Then the whole luminaire (emitter, centre, opening) is moved :data:`SHIFT_GAPS` gaps forward
along its emitting normal, in front of the surface, and a warning says by how much.  The gap is
:data:`GAP_FACTOR` ray-origin offsets (4e-6 of the scene's extent: 0.03 mm in a 6 x 4 x 2.8 m
room), so the direct light changes by at most 2 x shift / distance (bounded; 1e-4 at 1.5 m for
that room) and only where a move was needed.

A Luminaire with ``reflectance=None`` is left out (not geometry: the behaviour before issue 9), and
so is one of ``kind == "mesh"``: an emissive mesh's triangles are the scene's own surfaces (the USD
reader adds them; a Scene built in Python must hold them, under any prim path).
:func:`with_openings` is idempotent: a luminaire whose path is already a surface prim (a mesh
light, or an opening added before) is not added again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..mesh import subdivide_triangles
from ..raycast import RayCaster, origin_offset_m
from ..sampling import triangle_areas, triangle_normals
from ..scene import Luminaire, Material, Scene, Surfaces

__all__ = ["Opening", "plan_openings", "with_openings", "opening_gap_m", "GAP_FACTOR", "SHIFT_GAPS",
           "COPLANAR_GAPS", "BACK_LIGHT_TOLERANCE", "OPENING_MATERIAL_SUFFIX"]

GAP_FACTOR = 4.0
"""Distance of an opening behind its emitting surface, in ray-origin offsets (:func:`origin_offset_m`)."""

COPLANAR_GAPS = 3.0
"""A surface closer than this many gaps to a flat opening's plane (either side) is coplanar with it."""

SHIFT_GAPS = 5.0
"""How far a luminaire coplanar with a surface is moved forward, in gaps."""

BACK_LIGHT_TOLERANCE = 1e-6
"""Largest intensity behind a photometric opening (gamma > 90.5 deg), relative to the peak, for the
opening to be geometry."""

OPENING_MATERIAL_SUFFIX = " (luminous opening)"
"""Appended to the luminaire path to name the opening's material."""

_FLAT_COS_TOL = 1e-6  # triangle normals parallel within this (1 - cos)


@dataclass(frozen=True)
class Opening:
    """One luminaire's opening as it is added to the scene.

    Attributes
    ----------
    path : str
        The luminaire's prim path (also the new surface prim's path).
    corners_m : ndarray (T, 3, 3)
        Triangles, counter-clockwise about the front normal (the emitting side), metres.
    two_sided : bool
        The opening reflects on both sides (always: the back is the luminaire's housing).
    reflectance : float
        Grey reflectance, all bands.
    shift_m : float
        How far the luminaire was moved forward off a coplanar surface, metres (0: not moved).
    """

    path: str
    corners_m: np.ndarray
    two_sided: bool
    reflectance: float
    shift_m: float = 0.0


def _extent_m(scene: Scene) -> float:
    """Bounding-box diagonal of the surfaces and the luminaires' triangles, metres."""
    s = scene.surfaces
    pts = [s.vertices_m[np.unique(s.triangles)]] if s.n_triangles else []
    pts += [lum.triangles_m.reshape(-1, 3) for lum in scene.luminaires if len(lum.triangles_m)]
    if not pts:
        return 1.0
    p = np.concatenate(pts)
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def opening_gap_m(scene: Scene) -> float:
    """The gap g between an emitting surface (or photometric centre) and its opening, metres.

    Parameters
    ----------
    scene : Scene

    Returns
    -------
    float
        ``GAP_FACTOR`` x the origin offset of a ray caster over the scene (the surfaces and the
        luminaires' triangles): well above float32 round-off, far below any modelled gap.
    """
    return GAP_FACTOR * origin_offset_m(_extent_m(scene))


def _flat_normal(tris: np.ndarray) -> np.ndarray | None:
    """The common unit normal of coplanar, equally oriented triangles, else None."""
    n = triangle_normals(tris)
    a = triangle_areas(tris)
    if not len(tris) or a.sum() <= 0:
        return None
    m = (n * a[:, None]).sum(axis=0)
    m = m / max(np.linalg.norm(m), 1e-300)
    good = a > 0
    if np.any(n[good] @ m < 1.0 - _FLAT_COS_TOL):
        return None
    size = float(np.ptp(tris.reshape(-1, 3), axis=0).max())
    heights = (tris.reshape(-1, 3) - tris[0, 0]) @ m
    if np.ptp(heights) > 1e-9 * max(size, 1e-9):
        return None
    return m


def _back_light_fraction(lum: Luminaire) -> float:
    """Largest intensity behind the opening (gamma >= 90.5 deg from the nadir), / the peak."""
    from .photometric import PhotometricModel
    model = PhotometricModel(lum)
    g = np.radians(np.concatenate([np.linspace(0.0, 90.0, 91), np.linspace(90.5, 180.0, 180)]))
    c = np.radians(np.arange(0.0, 360.0, 2.5))
    G, C = np.meshgrid(g, c, indexing="ij")
    local = np.stack([np.sin(G) * np.cos(C), np.sin(G) * np.sin(C), -np.cos(G)], axis=-1).reshape(-1, 3)
    I = model.intensity_cd(local @ lum.frame.T).reshape(G.shape)
    peak = float(I.max())
    if peak <= 0:
        return 0.0
    return float(I[91:].max()) / peak


def _coplanar(caster: RayCaster | None, tris: np.ndarray, normal: np.ndarray, gap_m: float) -> bool:
    """Whether a reflecting surface lies within COPLANAR_GAPS gaps of a flat opening's plane.

    Probes from the centres of an 8 x 8 subdivision of the opening (inner points: an opening
    filling a hole cut in a ceiling is not coplanar with the hole's rim)."""
    if caster is None or not caster.n_triangles:
        return False
    size = float(np.ptp(tris.reshape(-1, 3), axis=0).max())
    sub, _ = subdivide_triangles(tris, max(size / 8.0, 1e-12))
    p = sub.mean(axis=1)
    reach = COPLANAR_GAPS * gap_m
    _, dist = caster.intersect(p + normal * reach, np.broadcast_to(-normal, p.shape))
    return bool(np.any(dist <= 2.0 * reach))


def _shift(lum: Luminaire, normal: np.ndarray, shift_m: float) -> Luminaire:
    d = normal * shift_m
    return dataclasses.replace(lum, position_m=lum.position_m + d, triangles_m=lum.triangles_m + d)


def plan_openings(scene: Scene) -> tuple[list[Opening], list[Luminaire], list[str]]:
    """Which luminaires get an opening, where it lies, and the luminaires as they end up.

    Parameters
    ----------
    scene : Scene
        Not modified.

    Returns
    -------
    openings : list of Opening
        In luminaire order.
    luminaires : list of Luminaire
        ``scene.luminaires`` with the moved ones replaced (copies; unchanged ones are the same
        objects).
    warnings : list of str
        Openings left out or luminaires moved, each naming the luminaire.

    Raises
    ------
    InputError
        A reflectance outside [0, 1] (naming the luminaire and ``luxsim:reflectance``).
    """
    from . import model_name
    gap = opening_gap_m(scene)
    have = set(scene.surfaces.prim_paths)
    caster = None
    openings: list[Opening] = []
    lums: list[Luminaire] = []
    warnings: list[str] = []
    for lum in scene.luminaires:  # few luminaires
        lums.append(lum)
        if lum.reflectance is None or lum.kind == "mesh" or lum.path in have or len(lum.triangles_m) == 0:
            continue  # not geometry, an emissive mesh (its surface is in the scene), or done before
        rho = float(lum.reflectance)
        if not np.isfinite(rho) or not 0.0 <= rho <= 1.0:
            raise InputError(lum.path, f"luxsim:reflectance must be within [0, 1], got {rho}")
        name = model_name(lum)
        if name == "point" or triangle_areas(lum.triangles_m).sum() <= 0:
            continue
        normal = _flat_normal(lum.triangles_m)
        if name == "area" and lum.two_sided:
            warnings.append(f"{lum.path}: a two-sided area emitter has no side to hide its opening behind: "
                            f"it is not geometry (it neither shades nor absorbs)")
            continue
        if name == "photometric":
            nadir = lum.frame @ np.array([0.0, 0.0, -1.0])
            if normal is None or normal @ nadir < 1.0 - _FLAT_COS_TOL:
                warnings.append(f"{lum.path}: the luminous opening is not flat or does not face the photometric "
                                f"nadir (local -Z): it is not geometry (it neither shades nor absorbs)")
                continue
            back = _back_light_fraction(lum)
            if back > BACK_LIGHT_TOLERANCE:
                warnings.append(f"{lum.path}: the web sends light behind its opening (gamma > 90 deg, up to "
                                f"{back:.3g} of the peak): the opening is not geometry (it neither shades nor absorbs)")
                continue
        shift = 0.0
        if normal is not None:
            if caster is None and scene.surfaces.n_triangles:
                caster = RayCaster(scene.surfaces.corners())
            if _coplanar(caster, lum.triangles_m, normal, gap):
                shift = SHIFT_GAPS * gap
                lum = _shift(lum, normal, shift)
                lums[-1] = lum
                warnings.append(f"{lum.path}: the luminous opening lies in a surface; the luminaire was moved "
                                f"{shift:.3g} m forward (along its emitting normal) to lie in front of it")
        # each triangle a gap behind its own emitting face (a cylinder's prism shrinks by g)
        behind = lum.triangles_m - gap * triangle_normals(lum.triangles_m)[:, None, :]
        openings.append(Opening(lum.path, behind, True, rho, shift))
    return openings, lums, warnings


def with_openings(scene: Scene) -> Scene:
    """The scene with every luminaire's luminous opening added as a reflecting surface.

    Parameters
    ----------
    scene : Scene
        Not modified.

    Returns
    -------
    Scene
        ``scene`` itself when nothing is added; else a copy whose surfaces have one more prim per
        opening (path = the luminaire's path; material ``<path> (luminous opening)`` of the
        luminaire's reflectance, spectrally flat), whose luminaires are those of
        :func:`plan_openings`, and whose warnings include its warnings.

    Raises
    ------
    InputError
        See :func:`plan_openings`.
    """
    openings, lums, warnings = plan_openings(scene)
    warnings = [w for w in warnings if w not in scene.warnings]
    if not openings and not warnings:
        return scene
    s = scene.surfaces
    verts, tris, mats, prims, two = [s.vertices_m], [s.triangles], [s.material_index], [s.prim_index], [s.two_sided]
    paths = list(s.prim_paths)
    materials = list(scene.materials)
    starts = None if s.prim_vertex_start is None else list(s.prim_vertex_start)
    n_v = len(s.vertices_m)
    for op in openings:
        t = len(op.corners_m)
        verts.append(op.corners_m.reshape(-1, 3))
        tris.append(n_v + np.arange(3 * t).reshape(t, 3))
        n_v += 3 * t
        mats.append(np.full(t, len(materials)))
        materials.append(Material(op.path + OPENING_MATERIAL_SUFFIX, op.reflectance, None))
        prims.append(np.full(t, len(paths)))
        paths.append(op.path)
        two.append(np.full(t, op.two_sided))
        if starts is not None:
            starts.append(n_v)
    surfaces = Surfaces(np.concatenate(verts), np.concatenate(tris), np.concatenate(mats), np.concatenate(prims),
                        paths, np.concatenate(two),
                        None if starts is None else np.asarray(starts, dtype=np.int64))
    if s.uv is not None:  # openings have no texture coordinates
        n_new = surfaces.n_triangles - s.n_triangles
        surfaces.uv = np.concatenate([s.uv, np.full((n_new, 3, 2), np.nan)])
    return dataclasses.replace(scene, surfaces=surfaces, materials=materials, luminaires=lums,
                               warnings=list(scene.warnings) + warnings)
