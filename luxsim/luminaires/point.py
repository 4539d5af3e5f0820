"""Point-like sources: isotropic points and spheres (UsdLux SphereLight, ``treatAsPoint``).

Far field from the centre: ``E = I(direction) cos(incidence) / d^2`` with ``I = Phi / (4 pi)``.
Shadows: a sphere of radius ``r > 0`` gets ``shadow_samples`` stratified shadow rays to points
on the hemisphere of the sphere facing each receiver (cosine-distributed about the direction
to the receiver, i.e. uniform over the silhouette disk it sees); a true point (or one sample)
gets one ray to the centre.  :class:`luxsim.luminaires.photometric.PhotometricModel` extends
this class with a photometric web and the near field of its opening.
"""

from __future__ import annotations

import numpy as np

from ..raycast import RayCaster
from ..sampling import cosine_hemisphere, uniform_sphere
from .base import LuminaireModel

__all__ = ["PointModel"]


class PointModel(LuminaireModel):
    """An isotropic point or sphere at ``position_m`` (radius ``radius_m``, 0 for a point)."""

    name = "point"

    def intensity_cd(self, world_directions: np.ndarray) -> np.ndarray:
        """Isotropic intensity ``Phi / (4 pi)``, cd, towards each of ``world_directions`` (N, 3)."""
        return np.full(len(world_directions), self.flux_lm / (4.0 * np.pi))

    def sample_points(self, n_receivers: int, n_samples: int, rng: np.random.Generator,
                      towards: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stratified points on the sphere's hemisphere facing each receiver.

        The points are cosine-distributed about ``towards`` (required for ``radius_m > 0``), so
        they are uniform over the silhouette disk a distant receiver sees: each stands for
        ``pi r^2 / n_samples`` of projected area.  A true point (``radius_m == 0``) returns its
        centre ``n_samples`` times with zero normals and weights, consuming no random numbers.

        See :meth:`LuminaireModel.sample_points` for the parameters and returns.
        """
        lum = self.luminaire
        if lum.radius_m <= 0:
            pts = np.broadcast_to(lum.position_m, (n_receivers, n_samples, 3))
            return pts, np.zeros_like(pts), np.zeros(n_samples)
        if towards is None:
            raise ValueError("sampling a sphere needs the directions towards the receivers")
        dirs = cosine_hemisphere(towards, n_samples, rng)  # (P, S, 3) outward from the centre
        return lum.position_m + lum.radius_m * dirs, dirs, np.full(n_samples, np.pi * lum.radius_m ** 2 / n_samples)

    def _near_field(self, points: np.ndarray, normals: np.ndarray, dist: np.ndarray, E: np.ndarray,
                    caster: RayCaster | None, near_field_sides: int) -> np.ndarray:
        """Hook for sources with a near field: overwrite ``E`` where it applies and return the
        near-field mask (P,).  An isotropic point has none."""
        return np.zeros(len(points), dtype=bool)

    def emission_rays(self, n_rays: int, rng: np.random.Generator
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
        """Stratified uniform directions from the centre, each carrying 4 pi I(direction) / n
        (an importance weight: unbiased for any intensity distribution, exact in sum for an
        isotropic one); rays start at the centre (a sphere's own surface is not geometry)."""
        dirs = uniform_sphere(n_rays, rng)
        origins = np.broadcast_to(self.luminaire.position_m, dirs.shape).copy()
        return origins, dirs, 4.0 * np.pi * self.intensity_cd(dirs) / n_rays, None

    def direct_illuminance(self, points_m: np.ndarray, normals: np.ndarray, caster: RayCaster | None,
                           rng: np.random.Generator, *, shadow_rays: int = 0, shadow_samples: int,
                           near_field_sides: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Far-field ``I cos / d^2`` from the centre (near field via :meth:`_near_field`), times
        the visible fraction of ``shadow_samples`` rays to the sphere (or one to the centre).

        The standard error (spheres only) is the collapsed-strata estimate over neighbouring
        ray pairs; near-field receivers carry their own visibility and no error.
        ``shadow_rays`` is unused.  See :meth:`LuminaireModel.direct_illuminance`.
        """
        lum = self.luminaire
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        d = lum.position_m[None] - points
        dist2 = np.einsum("ij,ij->i", d, d)
        dist = np.sqrt(dist2)
        w = d / np.maximum(dist, 1e-300)[:, None]
        cos_r = np.maximum(np.einsum("ij,ij->i", w, normals), 0.0)
        E = self.intensity_cd(-w) * cos_r / np.maximum(dist2, 1e-300)
        near = self._near_field(points, normals, dist, E, caster, near_field_sides)
        err = np.zeros(len(points))
        if caster is None or not caster.n_triangles:
            return E, near, err
        lit = np.flatnonzero((E > 0) & ~near)
        if lum.radius_m > 0 and shadow_samples > 1:
            targets, dirs, _ = self.sample_points(len(lit), shadow_samples, rng, towards=-w[lit])
            origins = np.repeat(points[lit][:, None], shadow_samples, axis=1)
            nrm = np.repeat(normals[lit][:, None], shadow_samples, axis=1)
            vis = ~caster.occluded(origins.reshape(-1, 3), targets.reshape(-1, 3), normals=nrm.reshape(-1, 3),
                                   target_normals=dirs.reshape(-1, 3))
            v = vis.reshape(-1, shadow_samples).astype(float)
            f = v.mean(axis=1)
            half = shadow_samples - shadow_samples % 2
            pair = v[:, 0:half:2] - v[:, 1:half:2]
            err[lit] = E[lit] * np.sqrt(np.sum(pair * pair, axis=1)) / shadow_samples
            E[lit] *= f
        else:
            vis = ~caster.occluded(points[lit], np.repeat(lum.position_m[None], len(lit), 0), normals=normals[lit])
            E[lit] *= vis
        return E, near, err
