"""Cylindrical and semi-cylindrical illuminance at grid points (EN 12464-1:2021 sec. 4.6 / 5.3).

Definitions (the mean illuminance on the curved surface of a vanishingly small vertical cylinder,
or of its half facing the horizontal direction f; e.g. CIE S 017 / ILV 17-21-053 and 17-21-084):

    E_z       = 1/pi   * integral L(w) sin(theta) dw
    E_sz(f)   = 1/pi   * integral L(w) (sin(theta) + w.f) dw        (w.f = sin(theta) cos(alpha))

over the whole sphere of incident directions w, theta from the vertical, alpha the azimuth from f.
Derivation: a cylinder of radius r and height h presents 2 r h sin(theta) to a parallel beam
from theta, its curved surface has area 2 pi r h: E_z = (2 r h / 2 pi r h) integral L sin(theta)
dw.  For the half cylinder the lit strip over normals beta in [-pi/2, pi/2] integrates
cos(beta - alpha) to 1 + cos(alpha) over the area pi r h.

* Direct light: a point-like luminaire (point, sphere, photometric web) at distance d in direction
  u gives E_z = I sin(theta) / (pi d^2) and E_sz = I (sin(theta) + u.f) / (pi d^2) -- exact, with
  one shadow ray to the centre; within :data:`CYL_NEAR_FACTOR` (20) opening sizes the photometric
  opening is split into sub-sources (each <= 1/20 of the distance, at most 32 per side), each
  with its own shadow ray.  A Lambertian area emitter is integrated by the same midpoint rule (a
  deterministic quadrature, no Monte Carlo).
* Inter-reflected light: directions drawn over the sphere with pdf sin(theta) / pi^2 (stratified
  in theta and azimuth); then E_z = E[B] and E_sz = E[B (1 + cos alpha)] with B the reflected
  exitance of the patch hit (L = B / pi), so the estimate is a mean of hit exitances like the
  final gather.  Its standard error is the collapsed-strata estimate; ci95 adds the grid's own
  patch-size and band bounds in proportion (same radiosity field).

Modelling index = mean E_z / mean E_h over the grid (EN 12464-1:2021 recommends 0.3 .. 0.6), with
E_h the grid's horizontal illuminance at the same points.
"""

from __future__ import annotations

import numpy as np

from .gather import stratified_stderr
from .luminaires import luminaire_model, opening_size_m, opening_subsources
from .mesh import Patches
from .raycast import RayCaster, resolve_hits
from .scene import Luminaire

__all__ = ["sin_weighted_sphere", "cylindrical_direct", "cylindrical_indirect", "FACINGS", "CYL_NEAR_FACTOR"]

_SIN2_TABLE = np.linspace(0.0, np.pi, 4097)
_SIN2_CDF = (_SIN2_TABLE - np.sin(_SIN2_TABLE) * np.cos(_SIN2_TABLE)) / np.pi  # CDF of (2/pi) sin^2 theta
_MAX_SIDE = 32
#: Closer than this many opening sizes a luminous area is split into pieces no larger than
#: 1/CYL_NEAR_FACTOR of the distance.  Stricter than the horizontal illuminance's 5: sin(theta)
#: has a kink on the vertical through the point, so right below a panel the midpoint rule
#: converges only linearly (0.6 m panel 1.6 m above: 3 % low with pieces of d/5, < 0.5 % with d/20;
#: tests/test_cylindrical.py).
CYL_NEAR_FACTOR = 20.0


def _horizontal_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    z = np.asarray(up, float) / np.linalg.norm(up)
    a = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return x, np.cross(z, x), z


def FACINGS(up: np.ndarray) -> np.ndarray:
    """The four principal horizontal facing directions (+X', +Y', -X', -Y') about ``up``, (4, 3)."""
    x, y, _ = _horizontal_basis(up)
    return np.stack([x, y, -x, -y])


def sin_weighted_sphere(n_points: int, n: int, up: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stratified unit directions over the sphere with pdf sin(theta) / pi^2 (theta from ``up``).

    theta has pdf (2/pi) sin^2(theta) on [0, pi] (inverted from a 4097-point table of its CDF),
    the azimuth is uniform; a sqrt(n) x sqrt(n) jittered grid of (theta, azimuth) strata, ordered
    so neighbouring samples are neighbouring strata (for the collapsed-strata error).

    Returns
    -------
    ndarray (n_points, m, 3) with m = floor(sqrt(n))^2
    """
    k = max(1, int(np.sqrt(n)))
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    u1 = (i.ravel()[None] + rng.random((n_points, k * k))) / k
    u2 = (j.ravel()[None] + rng.random((n_points, k * k))) / k
    theta = np.interp(u1, _SIN2_CDF, _SIN2_TABLE)
    phi = 2.0 * np.pi * u2
    x, y, z = _horizontal_basis(up)
    st = np.sin(theta)
    return (st * np.cos(phi))[..., None] * x + (st * np.sin(phi))[..., None] * y + np.cos(theta)[..., None] * z


def _point_terms(points, up, facings, src, I, caster, target_normals=None):
    """E_z and E_sz (per facing) from point sources ``src`` (P, S, 3) of intensities I (P, S)."""
    d = src - points[:, None]
    r2 = np.einsum("psc,psc->ps", d, d)
    u = d / np.sqrt(np.maximum(r2, 1e-300))[..., None]
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - np.einsum("psc,c->ps", u, up) ** 2))
    base = I / (np.pi * np.maximum(r2, 1e-300))
    if caster is not None and caster.n_triangles:
        P, S = I.shape
        o = np.repeat(points, S, axis=0)
        vis = ~caster.occluded(o, src.reshape(-1, 3)).reshape(P, S)
        base = base * vis
    ez = (base * sin_t).sum(axis=1)
    esz = np.stack([(base * np.maximum(sin_t + np.einsum("psc,c->ps", u, f), 0.0)).sum(axis=1) for f in facings], 1)
    return ez, esz


def cylindrical_direct(points_m: np.ndarray, up: np.ndarray, facings: np.ndarray, luminaires: list[Luminaire],
                       caster: RayCaster | None, flux_scale: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Direct cylindrical and semi-cylindrical illuminance at points, lx.

    Parameters
    ----------
    points_m : ndarray (P, 3)
    up : ndarray (3,)
    facings : ndarray (F, 3)
        Horizontal unit directions the semi-cylinders face.
    luminaires : list of Luminaire
    caster : RayCaster or None
    flux_scale : ndarray (n_luminaires,), optional
        Multiplies each luminaire (e.g. its maintenance factor).

    Returns
    -------
    E_z : ndarray (P,)
    E_sz : ndarray (P, F)
    """
    pts = np.asarray(points_m, float).reshape(-1, 3)
    upv = np.asarray(up, float) / np.linalg.norm(up)
    fac = np.asarray(facings, float).reshape(-1, 3)
    ez = np.zeros(len(pts))
    esz = np.zeros((len(pts), len(fac)))
    scale = np.ones(len(luminaires)) if flux_scale is None else np.asarray(flux_scale, float)
    for j, lum in enumerate(luminaires):  # few luminaires; vectorised over points
        model = luminaire_model(lum)
        if lum.flux_lm == 0 or scale[j] == 0:
            continue
        size = opening_size_m(lum) if len(lum.triangles_m) else 0.0
        centre = lum.position_m if model.name != "area" else lum.triangles_m.reshape(-1, 3).mean(axis=0)
        dist = np.linalg.norm(pts - centre, axis=1)
        need = np.where(dist < CYL_NEAR_FACTOR * size, CYL_NEAR_FACTOR * size / np.maximum(dist, 1e-12), 1.0)
        level = np.minimum(np.ceil(np.log2(np.maximum(need, 1.0))), np.log2(_MAX_SIDE)) if size > 0 else np.zeros(len(pts))
        if model.name == "area":  # midpoint rule: at least 1 piece per triangle side
            level = np.maximum(level, 0)
        for k in np.unique(level):  # a few distance bins, each vectorised
            sel = level == k
            p = pts[sel]
            if model.name == "area" or (size > 0 and k > 0):
                src, wt = opening_subsources(lum, int(2 ** k))
                s3 = np.broadcast_to(src, (len(p),) + src.shape)
                if model.name == "area":
                    area = lum.emitting_area_m2 / (2.0 if lum.two_sided else 1.0)
                    Lum = lum.flux_lm / (np.pi * lum.emitting_area_m2)
                    piece_normals = _subtriangle_normals(lum, int(2 ** k))
                    dv = p[:, None] - src[None]                        # sub-source -> point
                    r = np.linalg.norm(dv, axis=2)
                    cos_e = np.einsum("psc,sc->ps", dv, piece_normals) / np.maximum(r, 1e-300)
                    cos_e = np.abs(cos_e) if lum.two_sided else np.maximum(cos_e, 0.0)
                    I = Lum * cos_e * (wt * area)[None]
                else:
                    I = model.intensity_cd(-(s3 - p[:, None]).reshape(-1, 3) /
                                           np.linalg.norm((s3 - p[:, None]).reshape(-1, 3), axis=1, keepdims=True)
                                           ).reshape(len(p), len(src)) * wt[None]
            else:
                s3 = np.broadcast_to(lum.position_m, (len(p), 1, 3))
                dv = s3[:, 0] - p
                I = model.intensity_cd(-dv / np.maximum(np.linalg.norm(dv, axis=1, keepdims=True), 1e-300))[:, None]
            a, b = _point_terms(p, upv, fac, np.ascontiguousarray(s3), I, caster)
            ez[sel] += scale[j] * a
            esz[sel] += scale[j] * b
    return ez, esz


def _subtriangle_normals(lum: Luminaire, n_side: int) -> np.ndarray:
    """Unit emitting normals (M, 3) of the pieces :func:`opening_subsources` makes (same order)."""
    from .mesh import subdivide_triangles
    size = opening_size_m(lum)
    sub, _ = subdivide_triangles(lum.triangles_m, max(size / max(n_side, 1), 1e-12))
    n = np.cross(sub[:, 1] - sub[:, 0], sub[:, 2] - sub[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def cylindrical_indirect(points_m: np.ndarray, up: np.ndarray, facings: np.ndarray, patches: Patches,
                         caster: RayCaster, radiosity: np.ndarray, n_rays: int, rng: np.random.Generator
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Inter-reflected cylindrical and semi-cylindrical illuminance (sampled), lx.

    Parameters
    ----------
    points_m : ndarray (P, 3)
    up : ndarray (3,)
    facings : ndarray (F, 3)
    patches : Patches
    caster : RayCaster
    radiosity : ndarray (N, K)
        Reflected exitance per patch and band, lm/m^2.
    n_rays : int
        Rays per point (rounded down to a square).
    rng : numpy.random.Generator

    Returns
    -------
    E_z, stderr_z : ndarray (P,)
    E_sz, stderr_sz : ndarray (P, F)
    """
    pts = np.asarray(points_m, float).reshape(-1, 3)
    upv = np.asarray(up, float) / np.linalg.norm(up)
    fac = np.asarray(facings, float).reshape(-1, 3)
    dirs = sin_weighted_sphere(len(pts), n_rays, upv, rng)            # (P, m, 3)
    P, m = dirs.shape[:2]
    o = np.repeat(pts, m, axis=0)
    tri = caster.hit_triangles(o, dirs.reshape(-1, 3))
    hit = resolve_hits(patches, tri, dirs.reshape(-1, 3)).reshape(P, m)
    B = np.append(radiosity.sum(axis=1), 0.0)[hit]                     # index -1 -> 0
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - (dirs @ upv) ** 2))
    w = [np.where(sin_t > 1e-12, 1.0 + (dirs @ f) / np.maximum(sin_t, 1e-12), 1.0) for f in fac]
    ez = B.mean(axis=1)
    se_z = stratified_stderr(B)
    esz = np.stack([(B * wf).mean(axis=1) for wf in w], 1)
    se_sz = np.stack([stratified_stderr(B * wf) for wf in w], 1)
    return ez, se_z, esz, se_sz
