"""Lambertian area emitters: UsdLux rect, disk and cylinder lights and emissive meshes.

Uniform luminance ``L = Phi / (pi A)`` over the emitting triangles, front side only unless
two-sided (then ``A`` counts both sides).  The direct illuminance is the *exact* unoccluded value
of every emitting triangle (Lambert's contour integral, clipped to the receiver's horizon,
:mod:`luxsim.transport.analytic`) times the visible fraction of ``n`` area-stratified shadow
rays, each weighted by its ``cos cos / r^2`` contribution (a ratio estimator: exact when the
emitter is fully visible or fully hidden, at any distance).
"""

from __future__ import annotations

import numpy as np

from ..raycast import RayCaster
from ..sampling import cosine_hemisphere, stratified_unit_square, triangle_areas
from ..scene import Luminaire
from ..transport.analytic import triangle_irradiance_factor
from .base import PAIR_CHUNK, LuminaireModel

__all__ = ["AreaModel", "emitter_samples"]


def emitter_samples(lum: Luminaire, n_points: int, n_samples: int, rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stratified random points on an area emitter's triangles, for shadow rays.

    With few emitting triangles (a rectangle's two) each triangle gets ceil(n / M) points on a
    2-D stratified pattern; with many (a 64-segment disk) the strata are 1-D over the cumulative
    area.  Consecutive samples lie in neighbouring strata (used by the variance estimate).

    Parameters
    ----------
    lum : Luminaire
        Emitter with ``M >= 1`` triangles ``triangles_m``.
    n_points : int
        Number of independent sets (one per receiver).
    n_samples : int
        Samples wanted per set; the 2-D pattern rounds it up to a multiple of ``M``.
    rng : numpy.random.Generator

    Returns
    -------
    points : ndarray (n_points, S, 3)
        An independent stratified set for each receiver, metres.
    normals : ndarray (n_points, S, 3)
        Emitting (front) unit normal of the triangle each point lies on.
    area_weight : ndarray (S,)
        Area each sample stands for, m^2: sums to the area of ``triangles_m`` (one side; a
        two-sided emitter's point stands for both faces).
    """
    tri = lum.triangles_m
    area = triangle_areas(tri)
    M = len(tri)
    if M * 4 <= n_samples:
        k = -(-n_samples // M)
        u = stratified_unit_square(n_points * M, k, rng).reshape(n_points, M * k, 2)
        tri_idx = np.repeat(np.arange(M), k)
        wgt = np.repeat(area / k, k)
        su = np.sqrt(u[..., 0])
        b0 = 1.0 - su
        b1 = u[..., 1] * su
    else:
        cdf = np.cumsum(area) / area.sum()
        uu = (np.arange(n_samples)[None] + rng.random((n_points, n_samples))) / n_samples  # 1-D strata
        k = np.minimum(np.searchsorted(cdf, uu, side="right"), M - 1)
        lo = np.where(k > 0, cdf[k - 1], 0.0)
        frac = np.clip((uu - lo) / np.maximum(cdf[k] - lo, 1e-300), 0.0, 1.0)  # reuse the remainder
        su = np.sqrt(frac)
        b1 = rng.random((n_points, n_samples)) * su
        b0 = 1.0 - su
        tri_idx = k
        wgt = np.full(n_samples, area.sum() / n_samples)
    c = tri[tri_idx]
    pts = b0[..., None] * c[..., 0, :] + b1[..., None] * c[..., 1, :] + (1 - b0 - b1)[..., None] * c[..., 2, :]
    m = np.cross(c[..., 1, :] - c[..., 0, :], c[..., 2, :] - c[..., 0, :])
    m = m / np.maximum(np.linalg.norm(m, axis=-1, keepdims=True), 1e-300)
    if m.ndim == 2:
        m = np.broadcast_to(m, pts.shape)
    return pts, m, wgt


class AreaModel(LuminaireModel):
    """A Lambertian area emitter of uniform luminance over ``triangles_m``.

    The front normal of each triangle (corners counter-clockwise about it) is its emitting
    direction; a ``two_sided`` emitter radiates from both faces with the same luminance.
    """

    name = "area"

    @property
    def emitting_area_m2(self) -> float:
        """Area of the emitting triangles, m^2 (times 2 when two-sided)."""
        return self.luminaire.emitting_area_m2

    @property
    def luminance_cd_m2(self) -> float:
        """Uniform luminance, cd/m^2: ``L = Phi / (pi A)`` (0 for a zero-area emitter)."""
        a = self.emitting_area_m2
        return self.flux_lm / (np.pi * a) if a > 0 else 0.0

    def intensity_cd(self, world_directions: np.ndarray) -> np.ndarray:
        """Far-field intensity ``L * sum_i A_i max(n_i . d, 0)`` (two-sided: ``|n_i . d|``), cd.

        Parameters
        ----------
        world_directions : ndarray (N, 3)
            Unit directions, world frame (memory ~ N x triangles).

        Returns
        -------
        ndarray (N,)
            Intensity, cd.
        """
        tri = self.luminaire.triangles_m
        m = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted normals
        proj = np.asarray(world_directions, dtype=np.float64).reshape(-1, 3) @ m.T
        proj = np.abs(proj) if self.luminaire.two_sided else np.maximum(proj, 0.0)
        return self.luminance_cd_m2 * proj.sum(axis=1)

    def sample_points(self, n_receivers: int, n_samples: int, rng: np.random.Generator,
                      towards: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stratified points on the emitting triangles (see :func:`emitter_samples`).

        ``towards`` is not needed (the emitter looks the same from every receiver).
        """
        return emitter_samples(self.luminaire, n_receivers, n_samples, rng)

    @property
    def surface_prim(self) -> str | None:
        """An emissive mesh (``kind == "mesh"``) is also reflecting geometry: its own prim."""
        return self.luminaire.path if self.luminaire.kind == "mesh" else None

    def emission_rays(self, n_rays: int, rng: np.random.Generator
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stratified points on the emitter, cosine-distributed directions about their normal
        (Lambertian); a two-sided emitter sends every other ray from its back face.  Each ray
        carries Phi * (its point's area share), so the weights sum to Phi exactly."""
        pts, nrm, wgt = emitter_samples(self.luminaire, 1, n_rays, rng)
        pts, nrm = pts[0], np.array(nrm[0])
        if self.luminaire.two_sided:
            nrm[1::2] *= -1.0
        dirs = cosine_hemisphere(nrm, 1, rng)[:, 0]
        return pts, dirs, self.flux_lm * wgt / wgt.sum(), nrm

    def direct_illuminance(self, points_m: np.ndarray, normals: np.ndarray, caster: RayCaster | None,
                           rng: np.random.Generator, *, shadow_rays: int, shadow_samples: int = 0,
                           near_field_sides: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact unoccluded illuminance times the visible fraction of ``shadow_rays`` rays.

        The standard error is the ratio estimator's, by the collapsed-strata estimator over
        neighbouring sample pairs.  ``shadow_samples`` and ``near_field_sides`` are unused
        (there is no near field: the contour integral is exact at any distance).  See
        :meth:`LuminaireModel.direct_illuminance` for the parameters and returns.
        """
        lum = self.luminaire
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        tri = lum.triangles_m
        if lum.two_sided:
            tri = np.concatenate([tri, tri[:, ::-1]])
        L = self.luminance_cd_m2
        P, M = len(points), len(tri)
        out = np.zeros(P)
        err = np.zeros(P)
        near = np.zeros(P, dtype=bool)
        if M == 0 or L == 0:
            return out, near, err
        rows_per_chunk = max(1, PAIR_CHUNK // max(M, shadow_rays))
        for s in range(0, P, rows_per_chunk):  # chunks of receivers, each vectorised
            e = min(s + rows_per_chunk, P)
            p = np.repeat(points[s:e], M, axis=0)
            n = np.repeat(normals[s:e], M, axis=0)
            g = triangle_irradiance_factor(p, n, np.tile(tri, (e - s, 1, 1))).reshape(e - s, M).sum(axis=1)
            rel = np.zeros(e - s)
            g0 = g.copy()
            if caster is not None and caster.n_triangles and shadow_rays > 0:
                lit = np.flatnonzero(g > 0)
                if len(lit):
                    frac, rel[lit] = self._visible_fraction(points[s:e][lit], normals[s:e][lit],
                                                            caster, rng, shadow_rays)
                    g[lit] *= frac
            out[s:e] = L * g
            err[s:e] = L * g0 * rel
        return out, near, err

    def _visible_fraction(self, x: np.ndarray, nx: np.ndarray, caster: RayCaster, rng: np.random.Generator,
                          n_shadow: int) -> tuple[np.ndarray, np.ndarray]:
        """Contribution-weighted visible fraction of the emitter from receivers ``x`` (Q, 3)
        with normals ``nx``, by ``n_shadow`` stratified shadow rays each; returns the fraction
        (Q,) and its standard error (Q,), both dimensionless."""
        y, m, a = self.sample_points(len(x), n_shadow, rng)
        S = y.shape[1]
        x = x[:, None]
        d = y - x
        r2 = np.einsum("psc,psc->ps", d, d)
        cos_r = np.maximum(np.einsum("psc,pc->ps", d, nx), 0.0)
        cos_e = np.einsum("psc,psc->ps", -d, m)
        cos_e = np.abs(cos_e) if self.luminaire.two_sided else np.maximum(cos_e, 0.0)
        w = a[None] * cos_r * cos_e / np.maximum(r2, 1e-300) ** 2  # dA cos cos / r^2 (d unnormalised)
        origin = np.repeat(x, S, axis=1).reshape(-1, 3)
        nrm = np.repeat(nx[:, None], S, axis=1).reshape(-1, 3)
        vis = (~caster.occluded(origin, y.reshape(-1, 3), normals=nrm,
                                target_normals=m.reshape(-1, 3))).reshape(len(x), S)
        wsum = w.sum(axis=1)
        ok = wsum > 0
        frac = np.where(ok, (w * vis).sum(axis=1) / np.where(ok, wsum, 1.0), vis.mean(axis=1))
        dev = w * (vis - frac[:, None])
        half = S - S % 2
        pair = dev[:, 0:half:2] - dev[:, 1:half:2]
        var = np.sum(pair * pair, axis=1) / np.where(ok, wsum, 1.0) ** 2
        return frac, np.sqrt(var)
