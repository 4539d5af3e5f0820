"""Write a luxsim scene for Radiance, so both codes can be run side by side on the same input.

``export_radiance(scene, out_dir)`` writes, into ``out_dir``:

==================  ============================================================================
file                contents
==================  ============================================================================
``materials.rad``   one ``plastic`` per material, grey reflectance ``Material.reflectance``,
                    specularity 0 and roughness 0 (Radiance's plastic then reflects exactly ``r``
                    diffusely); one-sided surfaces get a ``mixfunc`` that is that plastic seen
                    from the front and black from the back (luxsim absorbs at a one-sided back)
``luminaires.rad``  every luminaire, same flux, distribution and orientation (below)
``geometry.rad``    every triangle of ``Scene.surfaces`` as one ``polygon`` (corners in luxsim's
                    counter-clockwise order, so Radiance's right-hand normal is luxsim's front)
``luxsim.cal``      the luminaire frame -> (C, gamma) of a photometric web, the flat-source
                    correction and the front/back switch of one-sided materials
``web<k>.dat``      the candela table of each distinct photometric web (Radiance data file)
``sensors.pts``     ``x y z nx ny nz`` per sensor, grids in Scene order (``manifest.json`` says
                    which lines are which grid)
``run.sh``          ``oconv`` + ``rtrace -I -h`` + the lux conversion; ``RTRACE_OPTS`` and
                    ``RTRACE_PROCS`` override the options and the number of processes
``manifest.json``   what was written: grids, luminaires (how each is represented, its radiance),
                    counts, options, warnings; the run id and every other file with its SHA-256
==================  ============================================================================

The files are one output set (:mod:`luxsim.output_set`): staged beside ``out_dir`` and swapped in
whole, ``manifest.json`` its manifest.  The ``.rad`` files, ``luxsim.cal`` and ``run.sh`` carry the
run id in a first comment line; ``sensors.pts`` and the web data files are plain numbers for
rtrace and carry it only through the manifest's hashes.

Units.  Radiance radiance is in W sr^-1 m^-2 with its luminous efficacy of white light,
:data:`RADIANCE_EFFICACY_LM_PER_W` = 179 lm/W: a luminance ``L`` cd/m^2 is written as ``L / 179``
in all three channels, and an ``rtrace -I`` irradiance ``(R, G, B)`` W/m^2 is
``179 (0.265 R + 0.670 G + 0.065 B)`` lx (:func:`illuminance_lux`).  Lengths stay in metres.

Luminaires (classified as luxsim does, :func:`luxsim.luminaires.model_name`) are Radiance
``illum`` surfaces: light sources for the direct calculation; a ray reaching one from behind
passes to its alternate material -- ``void`` (invisible) for UsdLux lights, the mesh's own
plastic for a mesh light -- and an inter-reflected (ambient) ray reaching one on its emitting side
gets nothing (Radiance counts sources in the direct part only): Radiance's emitters are black to
light arriving at their front.

Luminous openings are written as luxsim models them (docs/luminaire-openings.md): the scene is
first passed through :func:`luxsim.luminaires.openings.with_openings`, so each opening is a
two-sided surface of reflectance ``luxsim:reflectance`` (default 0, black) a gap g behind its
emitter, and luminaires that luxsim moves off a coplanar surface are written where luxsim puts
them.  Its back (the housing) is then that grey plastic, as in luxsim; its front is hidden by the
``illum`` in front of it, black, which is luxsim's default.  An opening (or mesh light) whose
reflectance ``rho`` is not 0 also gets a *cover*: a ``trans`` polygon :data:`COVER_OFFSET_M` in
front of each emitting polygon that reflects ``rho`` diffusely and transmits ``tau`` straight
through (colour ``c``, transmissivity ``t``, no specularity, all transmission specular:
``c (1 - t) = rho``, ``tau = c t``; ``c = 1, t = 1 - rho`` for ``rho <= 1/2``, else ``t = 1/2, c =
2 rho``), and the emitter's radiance is divided by ``tau``: the direct light through the cover is
unchanged (exactly: the shadow ray passes the cover with coefficient ``tau``), the light the room
sends onto the opening is reflected with ``rho`` and the rest goes into the black source, absorbed.
Luminaires that luxsim does not make geometry (``reflectance=None``, two-sided area emitters,
photometric webs lighting backwards) stay transparent in luxsim but are black-fronted sources in
Radiance: the export warns.

* **Lambertian area emitters** (rect, disk, cylinder and mesh lights): polygons of radiance
  ``L / 179`` with ``L = Phi / (pi A)``, ``A`` the emitting area (x 2 when two-sided).  A rect
  light is written as its quadrilateral, a disk as its polygon (luxsim's equal-area 64-gon),
  others as their triangles; a mesh light's triangles (in ``geometry.rad``) get the illum
  instead of their plastic.  Two-sided emitters get a reversed twin :data:`TWIN_OFFSET_M`
  behind each polygon (Radiance's sources emit forwards only).
* **Isotropic points and spheres**: a sphere (radius ``radius_m``, or :data:`POINT_RADIUS_M`
  for a true point) of radiance ``Phi / (4 pi^2 r^2) / 179``: its intensity ``L pi r^2`` is
  ``Phi / (4 pi)`` in every direction.
* **Photometric luminaires** (IES / EULUMDAT webs): a ``brightdata`` of the web's own candela
  table (no ``ies2rad``: luxsim's webs also come from EULUMDAT and types A/B, and the frame must
  be luxsim's -- nadir local -Z, C = 0 along local +X -- whatever the luminaire's rotation).
  Type C webs are written on their native (C, gamma) nodes, so Radiance's linear interpolation
  is luxsim's bilinear interpolant; other webs are sampled on a 1 deg (C) x 0.5 deg (gamma)
  grid.  When the luminaire has a flat luminous opening facing local -Z and the web sends
  nothing above gamma = 90 deg, the opening is written as polygons of radiance
  ``I(C, gamma) / (A cos gamma) / 179`` (Radiance samples the opening, as luxsim subdivides it
  in the near field); otherwise as a sphere at the luminaire origin (far field only, like a
  point) of radiance ``I / (pi r^2) / 179``.

Not exported (said in ``manifest.json`` ``warnings``): spectra -- every light is white and every
material grey, so a scene whose luxsim solve needs several spectral bands differs.
"""

from __future__ import annotations

import hashlib
import io
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..grids import grids_to_solve
from ..luminaires import model_name
from ..luminaires.openings import with_openings
from ..mesh import find_parallelograms
from ..output_set import OutputSet
from ..sampling import triangle_areas, triangle_normals
from ..scene import Luminaire, Scene

__all__ = [
    "RADIANCE_EFFICACY_LM_PER_W",
    "RGB_LUMINANCE_WEIGHTS",
    "POINT_RADIUS_M",
    "TWIN_OFFSET_M",
    "COVER_OFFSET_M",
    "DIRECT_OPTIONS",
    "DEFAULT_RTRACE_OPTIONS",
    "RadianceExport",
    "radiance_value",
    "illuminance_lux",
    "export_radiance",
    "cover_coefficients",
    "radiance_environment",
    "run_radiance",
]

#: Radiance's luminous efficacy of its white light, lm/W (W sr^-1 m^-2 <-> cd/m^2).
RADIANCE_EFFICACY_LM_PER_W = 179.0
#: Luminance weights of Radiance's RGB primaries (rayinit.cal ``grey``).
RGB_LUMINANCE_WEIGHTS = (0.265, 0.670, 0.065)
#: Radius of the light sphere standing for a true point source, metres.
POINT_RADIUS_M = 0.005
#: Distance behind a two-sided emitter's polygon of its reversed twin, metres.
TWIN_OFFSET_M = 1e-4
#: Distance in front of an emitting polygon of the ``trans`` cover that gives a reflecting
#: opening its reflection (Radiance's source is black to light arriving at its front), metres.
COVER_OFFSET_M = 1e-4
#: rtrace direct-light options used by every export: no jitter, sources subdivided to 1/50 of
#: their distance, every source tested (no threshold), no virtual sources.
DIRECT_OPTIONS = "-dj 0 -ds 0.02 -dt 0 -dc 1 -dr 0"
#: Default rtrace options written into run.sh (5 bounces, no ambient cache).
DEFAULT_RTRACE_OPTIONS = f"-ab 5 -ad 2048 -aa 0 -lw 1e-5 -lr 0 {DIRECT_OPTIONS}"

_FLAT_COS_TOL = 1e-6       # opening triangles must face local -Z within this (1 - cos)
_UPWARD_REL_TOL = 1e-9     # a web "sends nothing above 90 deg" below this fraction of its peak
_REGULAR_C_STEP_DEG = 1.0
_REGULAR_GAMMA_STEP_DEG = 0.5
_MIN_NODE_STEP_DEG = 1e-3  # closest data-file nodes Radiance (float32) keeps apart

_CAL = """\
{ luxsim.cal -- written by luxsim export radiance.
  Photometric webs (brightdata): A1 = multiplier, A2..A4 / A5..A7 / A8..A10 = world components
  of the luminaire's local X / Y / Z axes.  D points from the receiver towards the source, so
  the emitted direction is -D; gamma is measured from local -Z (nadir), C from local +X
  towards local +Y, in degrees. }
lux_lx = -(Dx*A2 + Dy*A3 + Dz*A4);
lux_ly = -(Dx*A5 + Dy*A6 + Dz*A7);
lux_lz = -(Dx*A8 + Dy*A9 + Dz*A10);
lux_gamma = Acos(-lux_lz / Sqrt(lux_lx*lux_lx + lux_ly*lux_ly + lux_lz*lux_lz)) / DEGREE;
lux_c = mod(Atan2(lux_ly, lux_lx) / DEGREE, 360);
{ sphere source: radiance = A1 * I (A1 = 1 / (179 pi r^2)) }
lux_sphere(v) = A1 * v;
{ flat opening: radiance = A1 * I / cos(emission angle) (A1 = 1 / (179 A)) }
lux_flat(v) = A1 * v / max(Rdot, 1e-3);
{ one-sided materials: the front material where the ray hits the front (Rdot > 0), else black }
lux_front = if(Rdot, 1, 0);
"""

_RUN_SH = """\
#!/bin/sh
# Radiance side by side of {source}
# written by luxsim export radiance.  Usage: sh run.sh   (writes irradiance_rgb.txt, illuminance_lux.txt)
#   RTRACE_OPTS   rtrace options (default below), e.g. "-ab 0 {direct}" for direct light only
#   RTRACE_PROCS  rtrace processes (default 1)
# Radiance: oconv/rtrace/rcalc on PATH, else the binaries inside the pyradiance package
# (pip install -e '.[bench]'), found with $PYTHON (default: the Python that wrote this file).
set -e
cd "$(dirname "$0")"
if ! command -v rtrace >/dev/null 2>&1; then
    PR=$("${{PYTHON:-{python}}}" -c 'import os, pyradiance; print(os.path.dirname(pyradiance.__file__))' 2>/dev/null) || {{
        echo "run.sh: rtrace not found: install Radiance or pyradiance (pip install pyradiance)" >&2; exit 2; }}
    PATH="$PR/bin:$PATH"
    RAYPATH=".:$PR/lib${{RAYPATH:+:$RAYPATH}}"
    export PATH RAYPATH
fi
OPTS="${{RTRACE_OPTS:-{options}}}"
oconv materials.rad luminaires.rad geometry.rad > scene.oct
# -I: irradiance at each (point, normal) of sensors.pts, in W/m^2 per channel
rtrace -I -h -n "${{RTRACE_PROCS:-1}}" $OPTS scene.oct < sensors.pts > irradiance_rgb.txt
# illuminance, lx = 179 (0.265 R + 0.670 G + 0.065 B)
rcalc -e '$1={k}*({wr}*$1+{wg}*$2+{wb}*$3)' irradiance_rgb.txt > illuminance_lux.txt
"""


@dataclass
class RadianceExport:
    """What :func:`export_radiance` wrote.

    Attributes
    ----------
    out_dir : Path
        The folder written.
    files : dict of str to Path
        Written files by role (``materials``, ``luminaires``, ``geometry``, ``cal``, ``sensors``,
        ``run``, ``manifest``, ``web0``...).
    n_polygons : int
        Polygons in ``geometry.rad``: one per triangle of ``Scene.surfaces`` (a mesh light's
        triangle pairs that form a parallelogram count once).
    n_light_polygons, n_light_spheres : int
        Emitting polygons (a disk's ``ring`` counts as one; mesh lights' own are in
        ``n_polygons``) and spheres in ``luminaires.rad``.
    n_webs : int
        Distinct photometric tables written (``web<k>.dat``).
    grids : list of (str, int)
        Grid path and number of sensors, in the order of ``sensors.pts``.
    luminaires : list of dict
        Per luminaire: ``path``, ``model`` (luxsim's), ``radiance`` (how it is represented),
        ``flux_lm``, ``radiance_w_sr_m2`` (the light material's value, before any web).
    warnings : list of str
        What the export could not carry over exactly (plus the reader's warnings).
    run_id : str
        The output set's run id (``manifest.json``, first comment of the ``.rad`` files).
    n_cover_polygons : int
        ``trans`` covers in ``luminaires.rad`` (polygons and rings) in front of reflecting openings.
    """

    out_dir: Path
    files: dict[str, Path]
    n_polygons: int
    n_light_polygons: int
    n_light_spheres: int
    n_webs: int
    grids: list[tuple[str, int]]
    luminaires: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    run_id: str = ""
    n_cover_polygons: int = 0

    @property
    def n_sensors(self) -> int:
        """Lines in ``sensors.pts``."""
        return int(sum(n for _, n in self.grids))

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """Split one value per ``sensors.pts`` line into one array per grid (Scene order)."""
        ends = np.cumsum([n for _, n in self.grids])[:-1]
        return np.split(np.asarray(values), ends)


def radiance_value(luminance_cd_m2: float) -> float:
    """Radiance radiance of a luminance, W sr^-1 m^-2.

    Parameters
    ----------
    luminance_cd_m2 : float
        Luminance, cd/m^2.

    Returns
    -------
    float
        ``luminance_cd_m2 / 179`` (:data:`RADIANCE_EFFICACY_LM_PER_W`), the value written in
        each channel of a white ``light``.
    """
    return float(luminance_cd_m2) / RADIANCE_EFFICACY_LM_PER_W


def illuminance_lux(irradiance_rgb: np.ndarray) -> np.ndarray:
    """Illuminance of Radiance ``rtrace -I`` output.

    Parameters
    ----------
    irradiance_rgb : ndarray (N, 3)
        Irradiance per channel, W/m^2.

    Returns
    -------
    ndarray (N,)
        ``179 (0.265 R + 0.670 G + 0.065 B)``, lx.
    """
    rgb = np.asarray(irradiance_rgb, dtype=np.float64).reshape(-1, 3)
    return RADIANCE_EFFICACY_LM_PER_W * (rgb @ np.asarray(RGB_LUMINANCE_WEIGHTS))


# ------------------------------------------------------------------------------------ writing
def _savetxt(rows: np.ndarray, fmt: str) -> str:
    """``np.savetxt`` into a string (one formatted record per row)."""
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt=fmt)
    return buf.getvalue()


def _polygons(modifier: str, name: str, corners: np.ndarray, ids: np.ndarray | None = None) -> str:
    """``polygon`` primitives of one modifier.

    Parameters
    ----------
    modifier, name : str
        Modifier of every polygon and the prefix of their identifiers (no ``%``).
    corners : ndarray (P, K, 3)
        Corners in emitting (counter-clockwise about the front) order, metres.
    ids : ndarray (P,), optional
        Identifier numbers (default 0..P-1).
    """
    c = np.asarray(corners, dtype=np.float64)
    if len(c) == 0:
        return ""
    p, k = c.shape[:2]
    ids = np.arange(p) if ids is None else np.asarray(ids)
    rows = np.column_stack([ids, c.reshape(p, 3 * k)])
    return _savetxt(rows, f"{modifier} polygon {name}%d\n0\n0\n{3 * k}" + " %.12g" * (3 * k))


def _twins(corners: np.ndarray) -> np.ndarray:
    """Reversed copies of polygons (P, K, 3), :data:`TWIN_OFFSET_M` behind their front."""
    c = np.asarray(corners, dtype=np.float64)
    n = triangle_normals(c[:, :3])
    return c[:, ::-1] - TWIN_OFFSET_M * n[:, None]


def _parallelograms(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Emitting triangles (T, 3, 3) as parallelograms (Q, 4, 3) where pairs form one, and the
    triangles left (R, 3, 3).

    Radiance samples a four-vertex source as the parallelogram of its first, second and fourth
    vertices -- exact for a parallelogram -- and any other polygon through a square of the same
    area, whose samples outside the polygon are lost (a 64-gon disk: -6 %, a triangle pair as two
    triangles: +1.3 %, measured).
    """
    zero = np.zeros(len(corners), np.int64)
    quads, _, used = find_parallelograms(corners, zero, zero)
    return quads, corners[~used]


def _disk(lum: Luminaire) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(centre, front normal, radius) of a disk light's triangle fan (same area), else None."""
    t = lum.triangles_m
    if (lum.kind == "disk" and len(t) >= 3 and np.allclose(t[:, 0], t[0, 0])
            and np.allclose(t[:, 2], np.roll(t[:, 1], -1, axis=0))):
        n = triangle_normals(t[:1])[0]
        return t[0, 0], n, float(np.sqrt(triangle_areas(t).sum() / np.pi))
    return None


def _ring(modifier: str, name: str, centre: np.ndarray, normal: np.ndarray, radius: float) -> str:
    return f"{modifier} ring {name}\n0\n0\n8 {_fmt(centre)} {_fmt(normal)} 0 {radius:.12g}\n"


def _web_table(dist, where: str) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Candela table of a distribution in the luminaire frame on (gamma, C) nodes, degrees.

    Type C webs keep their native nodes (plus C = 0 and 360), so Radiance's linear interpolation
    reproduces luxsim's bilinear one; anything else is sampled on a regular grid.  A table that
    does not vary with C is returned 1-D (``c_deg`` None).
    """
    if not callable(getattr(dist, "intensity_cd", None)):
        raise InputError(where, f"cannot export the intensity distribution {type(dist).__name__}: "
                                "it has no intensity_cd(directions)")
    if getattr(dist, "kind", None) == "C" and hasattr(dist, "polar_deg") and hasattr(dist, "azimuth_deg"):
        gamma = np.asarray(dist.polar_deg, dtype=np.float64)
        c = np.unique(np.concatenate([np.mod(np.asarray(dist.azimuth_deg, np.float64), 360.0), [0.0, 360.0]]))
    else:
        gamma = np.linspace(0.0, 180.0, int(round(180.0 / _REGULAR_GAMMA_STEP_DEG)) + 1)
        c = np.linspace(0.0, 360.0, int(round(360.0 / _REGULAR_C_STEP_DEG)) + 1)
    g, a = np.meshgrid(np.radians(gamma), np.radians(c), indexing="ij")
    d = np.stack([np.sin(g) * np.cos(a), np.sin(g) * np.sin(a), -np.cos(g)], axis=-1)
    cd = np.asarray(dist.intensity_cd(d.reshape(-1, 3)), dtype=np.float64).reshape(g.shape)
    if not np.all(np.isfinite(cd)) or np.any(cd < 0):
        raise InputError(where, "the photometric web has negative or non-finite intensities")
    if np.ptp(cd, axis=1).max() <= 1e-12 * max(cd.max(), 1e-300):
        return gamma, None, cd[:, 0]
    return gamma, c, cd


def _data_axis(x: np.ndarray) -> str:
    """One dimension of a Radiance data file: ``begin end n``, or ``0 0 n x1 .. xn`` if irregular.

    Radiance stores the nodes in single precision and needs them strictly increasing there, so
    nodes closer than :data:`_MIN_NODE_STEP_DEG` to the previous one (luxsim's 1e-6 deg ramps to
    zero) are moved to that distance: the ramp widens to 1e-3 deg.
    """
    i = np.arange(len(x)) * _MIN_NODE_STEP_DEG
    x = np.maximum.accumulate(np.asarray(x, dtype=np.float64) - i) + i
    if len(x) > 2 and np.allclose(np.diff(x), (x[-1] - x[0]) / (len(x) - 1), rtol=0, atol=1e-9):
        return f"{x[0]:.12g} {x[-1]:.12g} {len(x)}"
    return f"0 0 {len(x)}\n" + _savetxt(x[None], "%.12g").strip()


def _data_file(gamma: np.ndarray, c: np.ndarray | None, cd: np.ndarray) -> str:
    """Radiance data file of a candela table (dimensions gamma then C, C varying fastest; the
    format has no comments: the web's source is in luminaires.rad and manifest.json)."""
    head = ["1" if c is None else "2", _data_axis(gamma)]
    if c is not None:
        head.append(_data_axis(c))
    return "\n".join(head) + "\n" + _savetxt(np.atleast_2d(cd) if c is not None else cd[None], "%.9g")


def _frame_args(lum: Luminaire) -> str:
    """The local X, Y, Z axes in world components (9 reals, luxsim.cal A2..A10)."""
    return _fmt(lum.frame.T.ravel())


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.12g}" for v in np.asarray(values, dtype=np.float64).ravel())


def _light(mod: str, value: float, modifier: str = "void", alternate: str = "void") -> str:
    """An ``illum`` light material: a source for the direct calculation, ``alternate`` (``void``:
    invisible) for every other ray reaching it from behind; inter-reflected rays reaching its front
    get nothing (Radiance), which is luxsim's black opening (its back is the opening surface)."""
    return f"{modifier} illum {mod}\n1 {alternate}\n0\n3 {value:.12g} {value:.12g} {value:.12g}\n"


def _sphere(modifier: str, name: str, centre: np.ndarray, radius: float) -> str:
    return f"{modifier} sphere {name}\n0\n0\n4 {_fmt(centre)} {radius:.12g}\n"


def cover_coefficients(reflectance: float) -> tuple[float, float, float]:
    """Colour, transmissivity and transmission of the ``trans`` cover of a reflecting opening.

    Radiance's ``trans`` with colour ``c``, specularity 0, roughness 0, transmissivity ``t`` and
    transmitted specular fraction 1 reflects ``c (1 - t)`` diffusely and transmits ``c t`` straight
    through (Radiance's ``m_normal.c``).

    Parameters
    ----------
    reflectance : float
        The opening's grey reflectance ``rho``, in (0, 1].

    Returns
    -------
    c, t, tau : float
        ``c (1 - t) = rho`` and the transmission ``tau = c t``, by which the emitter's radiance is
        divided: ``c = 1, t = 1 - rho`` for ``rho <= 1/2``, else ``t = 1/2, c = 2 rho`` (so ``tau >=
        1/2``: the direct light needs no deep ray weights).
    """
    rho = float(reflectance)
    if not (np.isfinite(rho) and 0.0 < rho <= 1.0):
        raise ValueError(f"a cover needs a reflectance in (0, 1], got {rho}")
    c, t = (1.0, 1.0 - rho) if rho <= 0.5 else (2.0 * rho, 0.5)
    return c, t, c * t


def _forward(corners: np.ndarray, distance_m: float) -> np.ndarray:
    """Polygons (P, K, 3) moved ``distance_m`` along their own front normals."""
    c = np.asarray(corners, dtype=np.float64)
    if not len(c) or distance_m == 0.0:
        return c
    return c + distance_m * triangle_normals(c[:, :3])[:, None]


class _Writer:
    """Accumulates luminaires.rad, the web data files and the per-luminaire records."""

    def __init__(self) -> None:
        self.text: list[str] = []
        self.webs: dict[str, tuple[str, str]] = {}  # digest -> (file name, contents)
        self.records: list[dict] = []
        self.n_light_polygons = 0
        self.n_light_spheres = 0
        self.n_cover_polygons = 0
        self.warnings: list[str] = []

    def polygons(self, mod: str, name: str, corners: np.ndarray, two_sided: bool, forward_m: float = 0.0) -> None:
        """Emitting polygons (and their reversed twins), or with ``forward_m`` their covers."""
        c = np.concatenate([corners, _twins(corners)]) if two_sided else corners
        self.text.append(_polygons(mod, name, _forward(c, forward_m)))
        if forward_m:
            self.n_cover_polygons += len(c)
        else:
            self.n_light_polygons += len(c)

    def emitter(self, mod: str, lum: Luminaire, two_sided: bool, forward_m: float = 0.0) -> None:
        """The emitting surface: a disk's ``ring``, else parallelograms and triangles; with
        ``forward_m``, the same shapes that far in front of each emitting face (a cover)."""
        disk = _disk(lum)
        if disk is not None:
            c, n, r = disk
            self.text.append(_ring(mod, f"{mod}_disk", c + forward_m * n, n, r))
            if two_sided:
                self.text.append(_ring(mod, f"{mod}_back", c - (TWIN_OFFSET_M + forward_m) * n, -n, r))
            if forward_m:
                self.n_cover_polygons += 2 if two_sided else 1
            else:
                self.n_light_polygons += 2 if two_sided else 1
            return
        quads, tris = self.parallelograms(lum, warn=not forward_m)
        self.polygons(mod, f"{mod}_q", quads, two_sided, forward_m)
        self.polygons(mod, f"{mod}_t", tris, two_sided, forward_m)

    def cover(self, j: int, lum: Luminaire, reflectance: float, two_sided: bool) -> dict:
        """The ``trans`` cover of a reflecting opening (see the module docstring); its record."""
        c, t, tau = cover_coefficients(reflectance)
        mod = f"lux_cover{j}"
        self.text.append(f"# cover of {lum.path}'s opening: reflects {reflectance:.6g} (c (1 - t)), transmits "
                         f"tau = c t = {tau:.6g} straight through to the source, whose radiance is / tau\n"
                         f"void trans {mod}\n0\n0\n7 {c:.12g} {c:.12g} {c:.12g} 0 0 {t:.12g} 1\n")
        self.emitter(mod, lum, two_sided, forward_m=COVER_OFFSET_M)
        return {"reflectance": float(reflectance), "trans_colour": c, "trans_transmissivity": t,
                "transmission": tau, "offset_m": COVER_OFFSET_M}

    def parallelograms(self, lum: Luminaire, warn: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """:func:`_parallelograms` of an emitter, with a warning for the triangles left."""
        quads, tris = _parallelograms(lum.triangles_m)
        if len(tris) and warn:
            self.warnings.append(f"{lum.path}: {len(tris)} emitting triangle(s) are not parallelograms; Radiance "
                                 "samples them through squares of equal area (errors of a few %)")
        return quads, tris

    def area(self, j: int, lum: Luminaire, alternate: str = "void", reflectance: float = 0.0) -> None:
        """A Lambertian emitter; ``alternate`` is a mesh light's own reflecting material and
        ``reflectance`` that of its opening (a cover when > 0)."""
        mod = f"lux_lum{j}"
        area = lum.emitting_area_m2
        if lum.flux_lm > 0 and area <= 0:
            raise InputError(lum.path, "the emitting triangles have zero area: no luminance to export")
        L = lum.flux_lm / (np.pi * area) if area > 0 else 0.0  # luxsim's AreaModel.luminance_cd_m2
        tau = cover_coefficients(reflectance)[2] if reflectance > 0 else 1.0
        v = radiance_value(L) / tau
        self.text.append(f"\n# {lum.path}: Lambertian {lum.kind}, {lum.flux_lm:.6g} lm, A = "
                         f"{lum.emitting_area_m2:.6g} m^2, L = Phi/(pi A) = {L:.6g} cd/m^2"
                         f"{f' (/ {tau:.6g}: behind its cover)' if tau != 1.0 else ''}\n" + _light(mod, v, alternate=alternate))
        if lum.kind == "mesh":  # its front triangles are in geometry.rad with this modifier
            quads, tris = self.parallelograms(lum)
            if lum.two_sided:
                self.polygons(mod, f"{mod}_backq", _twins(quads), False)
                self.polygons(mod, f"{mod}_backt", _twins(tris), False)
            rep = f"illum on the mesh's own triangles (geometry.rad), reflecting as {alternate}"
        else:
            self.emitter(mod, lum, lum.two_sided)
            rep = "illum polygons"
        rec = {"path": lum.path, "model": "area", "radiance": rep, "flux_lm": lum.flux_lm,
               "luminance_cd_m2": L, "radiance_w_sr_m2": v}
        if reflectance > 0:
            rec["cover"] = self.cover(j, lum, reflectance, lum.two_sided)
        self.records.append(rec)

    def point(self, j: int, lum: Luminaire) -> None:
        mod = f"lux_lum{j}"
        r = lum.radius_m if lum.radius_m > 0 else POINT_RADIUS_M
        L = lum.flux_lm / (4.0 * np.pi ** 2 * r * r)
        v = radiance_value(L)
        self.text.append(f"\n# {lum.path}: isotropic {lum.kind}, {lum.flux_lm:.6g} lm, I = {lum.flux_lm / (4 * np.pi):.6g} cd; "
                         f"light sphere r = {r:.6g} m, L = I/(pi r^2) = {L:.6g} cd/m^2\n"
                         + _light(mod, v) + _sphere(mod, f"{mod}_sphere", lum.position_m, r))
        self.n_light_spheres += 1
        self.records.append({"path": lum.path, "model": "point", "radiance": f"illum sphere r = {r:g} m",
                             "flux_lm": lum.flux_lm, "luminance_cd_m2": L, "radiance_w_sr_m2": v})

    def photometric(self, j: int, lum: Luminaire, opening: float | None = None) -> None:
        """A photometric web; ``opening`` is the reflectance of the luminous opening luxsim made
        geometry (None: none), a cover when > 0."""
        dist = lum.distribution
        gamma, c, cd = _web_table(dist, lum.path)
        digest = hashlib.sha1(gamma.tobytes() + (b"" if c is None else c.tobytes()) + cd.tobytes()).hexdigest()
        if digest not in self.webs:
            self.webs[digest] = (f"web{len(self.webs)}.dat", _data_file(gamma, c, cd))
        data = self.webs[digest][0]
        dflux = float(dist.flux_lm)
        scale = lum.flux_lm / dflux if dflux > 0 else 0.0
        tris = lum.triangles_m
        flat = opening is not None or _as_opening(lum, gamma, cd)
        tau = cover_coefficients(opening)[2] if flat and opening else 1.0
        mod, dmod = f"lux_lum{j}", f"lux_web{j}"
        coords = "lux_gamma" if c is None else "lux_gamma lux_c"
        if flat:
            area = float(triangle_areas(tris).sum())
            mult = scale / (RADIANCE_EFFICACY_LM_PER_W * area * tau)
            func, rep = "lux_flat", "illum polygons of the luminous opening with the web (brightdata)"
        else:
            r = lum.radius_m if lum.radius_m > 0 else POINT_RADIUS_M
            mult = scale / (RADIANCE_EFFICACY_LM_PER_W * np.pi * r * r)
            func, rep = "lux_sphere", f"illum sphere r = {r:g} m with the web (brightdata), far field only"
            if len(tris):
                self.warnings.append(f"{lum.path}: exported as a point-like illum sphere (its web sends light "
                                     "above gamma = 90 deg or its opening is not flat): no near field in Radiance")
        n_str = 3 + (1 if c is None else 2)
        self.text.append(f"\n# {lum.path}: photometric {lum.kind}, {lum.flux_lm:.6g} lm = {scale:.9g} x "
                         f"{data} ({dflux:.6g} lm, {getattr(dist, 'source', '') or type(dist).__name__})\n"
                         f"void brightdata {dmod}\n{n_str} {func} {data} luxsim.cal {coords}\n0\n"
                         f"10 {mult:.12g} {_frame_args(lum)}\n" + _light(mod, 1.0, dmod))
        rec = {"path": lum.path, "model": "photometric", "radiance": rep, "flux_lm": lum.flux_lm,
               "web": data, "web_flux_lm": dflux, "radiance_w_sr_m2": mult}
        if flat:
            self.emitter(mod, lum, False)
            if tau != 1.0:
                rec["cover"] = self.cover(j, lum, opening, False)
        else:
            self.text.append(_sphere(mod, f"{mod}_sphere", lum.position_m, r))
            self.n_light_spheres += 1
        self.records.append(rec)


def _materials(scene: Scene, sides_used: set[tuple[int, bool]]) -> tuple[str, list[str]]:
    """materials.rad: a grey plastic per material (and its one-sided variant where used)."""
    out, warnings = ["# materials written by luxsim export radiance: grey Lambertian plastic\n"
                     "void plastic lux_black\n0\n0\n5 0 0 0 0 0\n"], []
    for k, m in enumerate(scene.materials):
        r = float(m.reflectance)
        if not (np.isfinite(r) and 0.0 <= r <= 1.0):
            raise InputError(m.name, f"reflectance must be in [0, 1], got {r}")
        if m.reflectance_spectrum is not None:
            warnings.append(f"{m.name}: spectral reflectance exported as its grey value {r:.6g}")
        out.append(f"\n# {m.name}\nvoid plastic mat{k}_2s\n0\n0\n5 {r:.9g} {r:.9g} {r:.9g} 0 0\n")
        if (k, False) in sides_used:
            out.append(f"void mixfunc mat{k}_1s\n4 mat{k}_2s lux_black lux_front luxsim.cal\n0\n0\n")
    return "".join(out), warnings


def _geometry(scene: Scene, light_of_prim: dict[int, str]) -> tuple[str, set[tuple[int, bool]], int]:
    """geometry.rad: one polygon per triangle, grouped by (prim, material, sidedness), except that
    a mesh light's triangle pairs forming parallelograms are one polygon (see
    :func:`_parallelograms`); returns the text, the (material, two-sided) pairs used and the
    number of polygons."""
    s = scene.surfaces
    corners = s.corners()
    n_mat = max(len(scene.materials), 1)
    key = (s.prim_index * n_mat + s.material_index) * 2 + s.two_sided.astype(np.int64)
    groups, inverse = np.unique(key, return_inverse=True)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(groups) + 1))
    out, used, count = ["# geometry written by luxsim export radiance: one polygon per luxsim triangle\n"], set(), 0
    for g, kk in enumerate(groups):  # one block per (prim, material, sides) group, not per triangle
        idx = order[bounds[g]:bounds[g + 1]]
        prim, rest = divmod(int(kk), 2 * n_mat)
        mat, two = divmod(rest, 2)
        if not 0 <= mat < len(scene.materials):
            raise InputError(s.prim_paths[prim], f"material index {mat} but the scene has {len(scene.materials)} materials")
        mod = light_of_prim.get(prim)
        if mod is None:
            mod = f"mat{mat}_{'2s' if two else '1s'}"
            used.add((mat, bool(two)))
        out.append(f"\n# {s.prim_paths[prim]}: {len(idx)} triangles, {scene.materials[mat].name}"
                   f"{'' if two else ', one-sided'}\n")
        if prim in light_of_prim:
            quads, tris = _parallelograms(corners[idx])
            out.append(_polygons(mod, f"{mod}_q", quads) + _polygons(mod, f"{mod}_t", tris))
            count += len(quads) + len(tris)
        else:
            out.append(_polygons(mod, "t", corners[idx], idx))
            count += len(idx)
    return "".join(out), used, count


def _as_opening(lum: Luminaire, gamma_deg: np.ndarray, cd: np.ndarray) -> bool:
    """Whether a photometric luminaire is written as its luminous opening: it has one, flat and
    facing local -Z, and its web (``cd`` on ``gamma_deg`` rows) sends nothing above 90 deg."""
    up = cd[gamma_deg > 90.0 + 1e-9]
    downward = up.size == 0 or up.max() <= _UPWARD_REL_TOL * max(cd.max(), 1e-300)
    tris = lum.triangles_m
    return (len(tris) > 0 and downward
            and bool(np.all(triangle_normals(tris) @ -lum.frame[:, 2] >= 1.0 - _FLAT_COS_TOL)))


def _polygon_source(lum: Luminaire) -> bool:
    """Whether Radiance gets this luminaire as polygons (black to light arriving at their front)."""
    name = model_name(lum)
    if lum.kind == "mesh" or not len(lum.triangles_m) or name == "point":
        return False
    if name == "area":
        return True
    gamma, _, cd = _web_table(lum.distribution, lum.path)
    return _as_opening(lum, gamma, cd)


def export_radiance(scene: Scene | str | os.PathLike[str], out_dir: str | os.PathLike[str], *,
                    rtrace_options: str = DEFAULT_RTRACE_OPTIONS) -> RadianceExport:
    """Write a scene for Radiance (geometry, materials, luminaires, sensors, ``run.sh``).

    Parameters
    ----------
    scene : Scene, str or path-like
        A :class:`~luxsim.scene.Scene` (metres), or a USD stage read with
        :func:`luxsim.usd.read.read_stage`.
    out_dir : str or path-like
        Folder to write (created if needed; files in it are replaced).
    rtrace_options : str
        Default rtrace options written into ``run.sh`` (``RTRACE_OPTS`` overrides them).

    Returns
    -------
    RadianceExport
        Files, counts, grid order and warnings.

    Raises
    ------
    InputError
        Unreadable stage (naming the file), a luminaire or material that cannot be exported
        (naming the prim), or an ``out_dir`` that cannot be written.
    """
    if not isinstance(scene, Scene):
        from ..usd.read import read_stage
        scene = read_stage(scene)
    if scene.surfaces.n_triangles == 0:
        raise InputError(scene.source, "no geometry to export")
    if not np.all(np.isfinite(scene.surfaces.vertices_m)):
        raise InputError(scene.source, "non-finite vertex coordinates")
    grids, grid_warnings = grids_to_solve(scene)  # before the openings, as luxsim.pipeline does
    scene = with_openings(scene)  # luxsim's luminous openings as surfaces; luminaires moved where luxsim moves them
    w = _Writer()
    prim_of = {p: i for i, p in enumerate(scene.surfaces.prim_paths)}
    light_of_prim: dict[int, str] = {}
    mesh_materials: set[tuple[int, bool]] = set()
    for j, lum in enumerate(scene.luminaires):  # luminaires are few
        name = model_name(lum)
        if name == "area":
            if lum.kind == "mesh":
                if lum.path not in prim_of:
                    raise InputError(lum.path, "mesh light whose triangles are not in the scene's surfaces")
                p = prim_of[lum.path]
                light_of_prim[p] = f"lux_lum{j}"
                t = int(np.flatnonzero(scene.surfaces.prim_index == p)[0])
                mat, two = int(scene.surfaces.material_index[t]), bool(scene.surfaces.two_sided[t])
                mesh_materials.add((mat, two))
                w.area(j, lum, alternate=f"mat{mat}_{'2s' if two else '1s'}",
                       reflectance=float(scene.materials[mat].reflectance))
            else:
                w.area(j, lum, reflectance=float(lum.reflectance) if lum.path in prim_of else 0.0)
        elif name == "point":
            w.point(j, lum)
        else:
            w.photometric(j, lum, opening=float(lum.reflectance) if lum.path in prim_of else None)
    bare = [lum for lum in scene.luminaires if lum.path not in prim_of and _polygon_source(lum)]
    if bare:
        w.warnings.append(f"{len(bare)} luminaire(s) ({sum(l.emitting_area_m2 for l in bare):.3g} m^2: "
                          f"{', '.join(l.path for l in bare)}) are not geometry in luxsim (transparent) but sources "
                          "in Radiance, black to inter-reflected light reaching their emitting side")
    coloured = [lum.path for lum in scene.luminaires if lum.spectrum is not None]
    if coloured:
        w.warnings.append(f"luminaire spectra exported as white light: {', '.join(coloured)}")
    geometry, used, n_polygons = _geometry(scene, light_of_prim)
    materials, mat_warnings = _materials(scene, used | mesh_materials)
    pts = np.concatenate([np.column_stack([g.points_m, g.normals]) for g in grids]) if grids else np.zeros((0, 6))
    warnings = list(scene.warnings) + grid_warnings + mat_warnings + w.warnings
    out = Path(out_dir)
    files = {"materials": out / "materials.rad", "luminaires": out / "luminaires.rad",
             "geometry": out / "geometry.rad", "cal": out / "luxsim.cal", "sensors": out / "sensors.pts",
             "run": out / "run.sh", "manifest": out / "manifest.json"}
    texts = {"materials": materials, "geometry": geometry, "cal": _CAL,
             "luminaires": "# luminaires written by luxsim export radiance\n" + "".join(w.text),
             "sensors": _savetxt(pts, "%.12g") if len(pts) else "",
             "run": _RUN_SH.format(source=scene.source, options=rtrace_options, direct=DIRECT_OPTIONS,
                                   python=sys.executable or "python3",
                                   k=f"{RADIANCE_EFFICACY_LM_PER_W:g}", wr=RGB_LUMINANCE_WEIGHTS[0],
                                   wg=RGB_LUMINANCE_WEIGHTS[1], wb=RGB_LUMINANCE_WEIGHTS[2])}
    for k, (fname, text) in enumerate(w.webs.values()):
        files[f"web{k}"] = out / fname
        texts[f"web{k}"] = text
    result = RadianceExport(out_dir=out, files=files, n_polygons=n_polygons,
                            n_light_polygons=w.n_light_polygons, n_light_spheres=w.n_light_spheres,
                            n_webs=len(w.webs), grids=[(g.path, g.n_points) for g in grids],
                            luminaires=w.records, warnings=warnings, n_cover_polygons=w.n_cover_polygons)
    manifest = {
        "source": scene.source, "units": {"length": "m", "radiance": "W/sr/m^2 (179 lm/W)", "illuminance": "lx"},
        "illuminance_lux": "179 * (0.265 R + 0.670 G + 0.065 B) of rtrace -I",
        "rtrace_options": rtrace_options, "grids": [{"path": p, "sensors": n} for p, n in result.grids],
        "counts": {"polygons": result.n_polygons, "light_polygons": result.n_light_polygons,
                   "light_spheres": result.n_light_spheres, "cover_polygons": result.n_cover_polygons, "webs": result.n_webs, "sensors": result.n_sensors},
        "luminaires": w.records, "warnings": warnings}
    try:
        with OutputSet(out, flag="DIR", manifest=EXPORT_MANIFEST, legacy=EXPORT_LEGACY) as s:
            result.run_id = s.run_id
            for role, path in files.items():
                if role != "manifest":
                    s.add_text(path.name, _with_run_id(path.name, texts[role], s.run_id))
            (s.staging / "run.sh").chmod((s.staging / "run.sh").stat().st_mode | 0o111)
            s.commit(manifest)
    except OSError as err:
        raise InputError(str(out), f"cannot write the Radiance files: {err.strerror or err}") from None
    return result


#: The manifest of an export set, and the names of the files an export (and its run.sh) writes.
EXPORT_MANIFEST = "manifest.json"
EXPORT_LEGACY = ("materials.rad", "luminaires.rad", "geometry.rad", "luxsim.cal", "sensors.pts", "run.sh",
                 "manifest.json", "web*.dat", "scene.oct", "irradiance_rgb.txt", "illuminance_lux.txt", ".*.tmp*")


def _with_run_id(name: str, text: str, run_id: str) -> str:
    """``text`` with the run id in a first comment line where the format has comments."""
    if name.endswith(".rad"):
        return f"# luxsim run {run_id}\n" + text
    if name.endswith(".cal"):
        return f"{{ luxsim run {run_id} }}\n" + text
    if name == "run.sh":
        head, rest = text.split("\n", 1)
        return f"{head}\n# luxsim run {run_id}\n{rest}"
    return text  # sensors.pts, web<k>.dat: numbers only (rtrace, Radiance data files)


# ------------------------------------------------------------------------------------ running
def radiance_environment() -> dict[str, str]:
    """Environment in which ``oconv`` and ``rtrace`` run.

    Returns
    -------
    dict of str to str
        ``os.environ`` as is when ``rtrace`` is on ``PATH``; else with pyradiance's ``bin`` folder
        prepended to ``PATH`` and ``.`` and its ``lib`` folder to ``RAYPATH``.

    Raises
    ------
    InputError
        Neither ``rtrace`` on ``PATH`` nor the pyradiance package (``pip install -e '.[bench]'``).
    """
    import shutil
    env = dict(os.environ)
    if shutil.which("rtrace"):
        return env
    try:
        import pyradiance
    except ImportError:
        raise InputError("rtrace", "Radiance not found: put rtrace on PATH or pip install -e '.[bench]' "
                                   "(pyradiance)") from None
    root = Path(pyradiance.__file__).parent
    env["PATH"] = os.pathsep.join([str(root / "bin"), env.get("PATH", "")])
    env["RAYPATH"] = os.pathsep.join(["."] + [str(root / "lib")] + [p for p in env.get("RAYPATH", "").split(os.pathsep) if p])
    return env


def run_radiance(export: RadianceExport | str | os.PathLike[str], *, rtrace_options: str | None = None,
                 processes: int = 1, timeout_s: float | None = None) -> np.ndarray:
    """Run an export's ``run.sh`` (oconv + rtrace) and read the illuminance back.

    Parameters
    ----------
    export : RadianceExport, str or path-like
        An export, or its folder.
    rtrace_options : str, optional
        rtrace options (``RTRACE_OPTS``); default: those written into ``run.sh``.
    processes : int
        rtrace processes (``-n``).
    timeout_s : float, optional
        Wall-time limit, s.

    Returns
    -------
    ndarray (S,)
        Illuminance at each line of ``sensors.pts``, lx (from the full-precision
        ``irradiance_rgb.txt``, :func:`illuminance_lux`).

    Raises
    ------
    InputError
        Radiance not found, or ``run.sh`` failed (its last error line is in the message).
    """
    folder = Path(export.out_dir if isinstance(export, RadianceExport) else export)
    env = radiance_environment()
    if rtrace_options is not None:
        env["RTRACE_OPTS"] = rtrace_options
    env["RTRACE_PROCS"] = str(int(processes))
    proc = subprocess.run(["sh", str(folder / "run.sh")], env=env, capture_output=True, text=True,
                          timeout=timeout_s, check=False)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["(no message)"])[-1]
        raise InputError(str(folder / "run.sh"), f"Radiance failed (exit {proc.returncode}): {last}")
    rgb = np.loadtxt(folder / "irradiance_rgb.txt", ndmin=2)
    return illuminance_lux(rgb[:, :3]) if rgb.size else np.zeros(0)

