"""The Scene model: what the rest of luxsim knows about a stage after it has been read.

Everything here is in SI units (metres, lumens, candela) and in the *stage's own world frame*
scaled to metres; ``Scene.up`` says which world axis is up.  Nothing in this module (or
downstream of it) imports ``pxr``: a Scene can be built in ten lines of Python for a test.

Arrays are structure-of-arrays, float64 for geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = [
    "Spectrum",
    "Material",
    "MaterialTexture",
    "Surfaces",
    "IntensityDistribution",
    "Luminaire",
    "SensorGrid",
    "ObserverSet",
    "Scene",
]


@dataclass(frozen=True)
class Spectrum:
    """A sampled spectral quantity (relative SPD or reflectance).

    Attributes
    ----------
    wavelengths_nm : ndarray, shape (M,)
        Strictly increasing sample wavelengths, nm.
    values : ndarray, shape (M,)
        Values at those wavelengths (dimensionless: relative power or reflectance).
    name : str
        Where it came from (a CIE illuminant name, ``"blackbody 2700 K"``, a prim path...).
    """

    wavelengths_nm: np.ndarray
    values: np.ndarray
    name: str = ""


@dataclass
class Material:
    """A Lambertian surface material.

    Attributes
    ----------
    name : str
        Material prim path (or a descriptive name for built-in defaults).
    reflectance : float
        Grey (luminous-weighted) hemispherical reflectance in [0, 1] used when the solve runs
        on one band.
    reflectance_spectrum : Spectrum or None
        Spectral reflectance, if the material defines one; ``None`` means spectrally flat.
    """

    name: str
    reflectance: float
    reflectance_spectrum: Spectrum | None = None
    texture: "MaterialTexture | None" = None
    """The texture its diffuse colour comes from, for the per-patch lookup
    (``--texture-lookup patch``, :mod:`luxsim.patch_textures`); ``reflectance`` stays the
    prim's area-weighted mean.  None: untextured, or not looked up per patch."""
    texture_note: str = ""
    """Why a textured material has no ``texture`` (no UVs, two textures, ...): the per-patch
    lookup falls back to the mean and warns with this."""


@dataclass(eq=False)
class MaterialTexture:
    """A diffuse-colour texture as the per-patch lookup needs it: linear RGB
    ``rgb(st) = scale * T(st) + bias`` with T bilinear in the texels
    (:mod:`luxsim.texture_sampling` conventions).

    Attributes
    ----------
    image : ndarray (H, W, 3)
        Linear texels (colour space already decoded), row 0 = the top of the image.
    wrap_s, wrap_t : str
        ``repeat``, ``clamp``, ``mirror`` or ``black``.
    scale, bias : ndarray (3,)
        Affine map from texel to linear reflectance (UsdUVTexture scale/bias, a surface
        weight such as standard_surface ``base``).
    primvar : str
        The texture-coordinate primvar read (``Surfaces.uv`` holds it).
    source : str
        The image file (for messages).
    """

    image: np.ndarray
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    primvar: str = "st"
    source: str = ""


@dataclass
class Surfaces:
    """All reflecting geometry as one triangle soup (world frame, metres).

    Attributes
    ----------
    vertices_m : ndarray, shape (V, 3), float64
    triangles : ndarray, shape (T, 3), int64
        Vertex indices, counter-clockwise about the front-facing normal.
    material_index : ndarray, shape (T,), int64
        Index into ``Scene.materials``.
    prim_index : ndarray, shape (T,), int64
        Index into ``prim_paths``: the USD prim each triangle came from.
    prim_paths : list of str
    two_sided : ndarray, shape (T,), bool
        Whether the triangle reflects from both sides (UsdGeom ``doubleSided``).  Radiosity is
        carried on the front side only; back-side hits of one-sided triangles absorb.
    prim_vertex_start : ndarray, shape (n_prims + 1,), int64, or None
        When known (the USD reader): prim k's source points, in their authored order, are
        ``vertices_m[prim_vertex_start[k]:prim_vertex_start[k + 1]]`` (used to write per-vertex
        results back onto the prim).
    """

    vertices_m: np.ndarray
    triangles: np.ndarray
    material_index: np.ndarray
    prim_index: np.ndarray
    prim_paths: list[str]
    two_sided: np.ndarray | None = None
    prim_vertex_start: np.ndarray | None = None
    uv: np.ndarray | None = None
    """(T, 3, 2) texture coordinates of each triangle's corners (the primvar its material's
    texture reads), NaN where there are none; None: no triangle has any."""

    def __post_init__(self) -> None:
        self.vertices_m = np.asarray(self.vertices_m, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.asarray(self.triangles, dtype=np.int64).reshape(-1, 3)
        self.material_index = np.asarray(self.material_index, dtype=np.int64).reshape(-1)
        self.prim_index = np.asarray(self.prim_index, dtype=np.int64).reshape(-1)
        if self.two_sided is None:
            self.two_sided = np.zeros(len(self.triangles), dtype=bool)
        self.two_sided = np.asarray(self.two_sided, dtype=bool).reshape(-1)

    @property
    def n_triangles(self) -> int:
        return int(len(self.triangles))

    def corners(self) -> np.ndarray:
        """Triangle corners, shape (T, 3, 3), metres."""
        return self.vertices_m[self.triangles]

    @staticmethod
    def empty() -> "Surfaces":
        return Surfaces(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64),
                        np.zeros(0, np.int64), [])


class IntensityDistribution(Protocol):
    """A luminous intensity distribution (photometric web) in the luminaire's local frame.

    Local frame: the photometric nadir (gamma = 0) is local -Z, C = 0 is along local +X and
    C = 90 deg along local +Y.
    """

    flux_lm: float

    def intensity_cd(self, directions_local: np.ndarray) -> np.ndarray:
        """Luminous intensity, cd, towards unit ``directions_local`` of shape (N, 3)."""
        ...


@dataclass
class Luminaire:
    """One light source, as data; how it emits is its model's business.

    :func:`luxsim.luminaires.luminaire_model` classifies it (see :mod:`luxsim.luminaires`):

    * **area emitters** (``kind`` in ``rect, disk, cylinder, mesh`` without a photometric web):
      Lambertian emission of uniform luminance from ``triangles_m``, front side only unless
      ``two_sided``; the front normal is the emitting direction.
    * **point-like emitters** (``kind`` in ``point, sphere``, or any light with a photometric
      ``distribution``): intensity ``I(direction)`` from ``position_m``; ``radius_m`` / the
      triangles give the luminous size for shadow sampling and the near field.

    Attributes
    ----------
    path : str
        Source prim path.
    kind : str
        ``"rect" | "disk" | "sphere" | "point" | "cylinder" | "mesh"``.
    flux_lm : float
        Total luminous flux leaving the luminaire, lm (after all multipliers).
    position_m : ndarray (3,)
        World position of the luminaire's origin, metres.
    frame : ndarray (3, 3)
        Columns are the luminaire's local X, Y, Z axes in world space (unit vectors).
    triangles_m : ndarray (M, 3, 3)
        Emitting (or luminous-opening) triangles in world space, metres; empty for points.
    radius_m : float
        Sphere radius (0 for a true point).
    two_sided : bool
        Area emitter emits from both sides.
    distribution : IntensityDistribution or None
        Photometric web; ``None`` means Lambertian (area) or isotropic (point/sphere).
    spectrum : Spectrum or None
        Relative spectral power distribution; ``None`` means the UsdLux default (CIE D65).
    reflectance : float or None
        Reflectance of the luminous opening, in [0, 1], all bands (USD ``luxsim:reflectance`` on
        the light; default 0: a black opening, as in Radiance).  The opening is geometry: it
        shades and reflects inter-reflected light (:mod:`luxsim.luminaires.openings`).  ``None``:
        the luminaire is not geometry (neither shades nor absorbs; for scenes built in Python).
    """

    path: str
    kind: str
    flux_lm: float
    position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))
    triangles_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    radius_m: float = 0.0
    two_sided: bool = False
    distribution: IntensityDistribution | None = None
    spectrum: Spectrum | None = None
    maintenance_factor: float | None = None
    """``luxsim:maintenanceFactor`` authored on this light (None: not authored); see
    :mod:`luxsim.maintenance` (docs/engineering-metrics.md)."""
    reflectance: float | None = 0.0
    """Grey reflectance of the luminous opening (``luxsim:reflectance``; default 0, black); None: the
    luminaire is not geometry (docs/luminaire-openings.md)."""

    def __post_init__(self) -> None:
        self.position_m = np.asarray(self.position_m, dtype=np.float64).reshape(3)
        self.frame = np.asarray(self.frame, dtype=np.float64).reshape(3, 3)
        self.triangles_m = np.asarray(self.triangles_m, dtype=np.float64).reshape(-1, 3, 3)

    @property
    def emitting_area_m2(self) -> float:
        """Area of the emitting triangles, m^2 (times 2 when two-sided)."""
        t = self.triangles_m
        if len(t) == 0:
            return 0.0
        a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
        return float(a * (2.0 if self.two_sided else 1.0))


@dataclass
class SensorGrid:
    """A calculation grid: illuminance is reported at each point, on the plane of its normal.

    Attributes
    ----------
    path : str
        Source prim path (or a synthetic path such as ``/luxsim/workplane`` when generated).
    points_m : ndarray (N, 3)
        Sensor positions, world frame, metres.
    normals : ndarray (N, 3)
        Unit facing direction of each sensor.
    generated : bool
        True when luxsim made the grid (no grid in the stage).
    """

    path: str
    points_m: np.ndarray
    normals: np.ndarray
    generated: bool = False
    requirement: dict | None = None
    """``{"illuminance_lux", "uniformity", "ugr"}`` (each a float or None), or None when the grid
    states no requirement (:mod:`luxsim.requirements`)."""
    cylindrical: dict | None = None
    """Cylindrical illuminance requested (``luxsim:cylindrical = true``): ``{"direction": None or a
    horizontal unit vector the semi-cylinder faces}`` (:mod:`luxsim.cylindrical`)."""
    observer: bool = False
    """The points are observers' eyes (:mod:`luxsim.observers`), solved like sensors facing the
    view direction; their results feed the glare rating, not the lux table."""

    def __post_init__(self) -> None:
        self.points_m = np.asarray(self.points_m, dtype=np.float64).reshape(-1, 3)
        n = np.asarray(self.normals, dtype=np.float64).reshape(-1, 3)
        if len(n) == 1 and len(self.points_m) != 1:
            n = np.repeat(n, len(self.points_m), axis=0)
        self.normals = n / np.linalg.norm(n, axis=1, keepdims=True)

    @property
    def n_points(self) -> int:
        return int(len(self.points_m))


@dataclass
class ObserverSet:
    """Observer points for the glare rating (a ``UsdGeom.Points`` with ``luxsim:observer = true``).

    Attributes
    ----------
    path : str
        Source prim path.
    points_m : ndarray (N, 3)
        Authored positions, world metres (on the floor: raised to ``eye_height_m``, see
        :func:`luxsim.observers.observer_eyes`).
    view_dirs : ndarray (N, 3) or None
        Unit view directions (None: horizontal, towards the room centre).
    eye_height_m : float
        Eye height above the floor for points authored on the floor, m (1.2 seated).
    """

    path: str
    points_m: np.ndarray
    view_dirs: np.ndarray | None = None
    eye_height_m: float = 1.2

    def __post_init__(self) -> None:
        self.points_m = np.asarray(self.points_m, dtype=np.float64).reshape(-1, 3)
        if self.view_dirs is not None:
            v = np.asarray(self.view_dirs, dtype=np.float64).reshape(-1, 3)
            if len(v) == 1 and len(self.points_m) != 1:
                v = np.repeat(v, len(self.points_m), axis=0)
            self.view_dirs = v / np.linalg.norm(v, axis=1, keepdims=True)


@dataclass
class Scene:
    """A whole lighting scene in SI units.

    Attributes
    ----------
    surfaces : Surfaces
    materials : list of Material
    luminaires : list of Luminaire
    grids : list of SensorGrid
    up : ndarray (3,)
        World up axis (unit vector): (0, 0, 1) for Z-up stages, (0, 1, 0) for Y-up.
    source : str
        File (or description) the scene was read from.
    warnings : list of str
        Non-fatal problems found while reading; carried into the results.
    closed : bool or None
        Whether the geometry is known to be a closed enclosure (None: unknown, decided from
        the fraction of escaping rays).
    """

    surfaces: Surfaces
    materials: list[Material]
    luminaires: list[Luminaire]
    grids: list[SensorGrid]
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    source: str = "<memory>"
    warnings: list[str] = field(default_factory=list)
    closed: bool | None = None
    observers: list[ObserverSet] = field(default_factory=list)
    maintenance_factor: float | None = None
    """Stage-wide ``luxsim:maintenanceFactor`` (default prim, any non-light prim or the root
    layer's customLayerData); None: not authored."""
    maintenance_factor_source: str = ""

    def __post_init__(self) -> None:
        self.up = np.asarray(self.up, dtype=np.float64).reshape(3)

    def bounds_m(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi) of the reflecting geometry, metres."""
        v = self.surfaces.vertices_m[np.unique(self.surfaces.triangles)] if self.surfaces.n_triangles else None
        if v is None or len(v) == 0:
            pts = [l.position_m[None] for l in self.luminaires] + [g.points_m for g in self.grids]
            v = np.concatenate(pts) if pts else np.zeros((1, 3))
        return v.min(axis=0), v.max(axis=0)
