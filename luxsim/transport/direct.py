"""Direct illuminance from luminaires at receiving points, with shadow rays.

A thin loop over the luminaires: each is classified by :func:`luxsim.luminaires.luminaire_model`
and its model computes its own contribution (vectorised over the points):

* Lambertian **area emitters** (:mod:`luxsim.luminaires.area`): the *exact* unoccluded
  illuminance of every emitting triangle (Lambert's contour integral, clipped to the receiver's
  horizon); with occluders the emitter is split adaptively where shadow rays disagree, every
  piece whose rays agree contributes its exact contour integral (or nothing), and only the
  pieces still mixed at the finest level are sampled (``exact`` False, their noise in
  ``stderr``).
* **Point-like emitters** (:mod:`luxsim.luminaires.point`: points, spheres;
  :mod:`luxsim.luminaires.photometric`: photometric webs) contribute I(direction) cos / d^2
  with visibility from shadow rays to points on the luminous sphere (spheres) or to the centre.
  A photometric luminaire's far-field rule has a stated error bound
  (:func:`luxsim.luminaires.photometric.quadrature_bound`); wherever it exceeds
  ``far_field_tolerance`` the web is integrated over the luminous opening (split into pieces
  until the bound is within it), and the bound that remains is returned (``return_bound``).

With ``light_cull > 0`` and more than one luminaire, each receiver evaluates only the luminaires
that matter (:mod:`luxsim.transport.light_culling`: influence bounds, grouped by luminaire,
shadow rays only for the kept pairs); the skipped ones' bounds are returned
(``return_culling``) and go into ci95.  The kept pairs are evaluated exactly as above.

Illuminance in lux for a luminaire whose flux is in lumens.
"""

from __future__ import annotations

import numpy as np

from ..luminaires import luminaire_model
from ..luminaires.photometric import FAR_FIELD_TOLERANCE, PhotometricModel
from ..raycast import RayCaster
from ..scene import Luminaire
from .light_culling import culled_direct

__all__ = ["PAIR_BLOCK", "direct_illuminance", "FAR_FIELD_TOLERANCE", "PATCH_FAR_FIELD_TOLERANCE", "PROBE_FAR_FIELD_TOLERANCE",
           "SENSOR_NEAR_FIELD_SIDES", "PROBE_LIGHT_CULL", "MINOR_PAIR_MIN_RAYS",
           "ROULETTE_MIN_LUMINAIRES"]

PATCH_FAR_FIELD_TOLERANCE = 1e-2
"""Far-field tolerance for patch receivers (dimensionless): their direct term only feeds the
inter-reflection, and the bound they keep is propagated into the sensors' interval
(:meth:`luxsim.prepared.PreparedScene.evaluate`); sensors use :data:`FAR_FIELD_TOLERANCE`."""

SENSOR_NEAR_FIELD_SIDES = 32
"""Most pieces per side a photometric opening is split into for a sensor (levels up to 5):
sensors are few, so they reach :data:`FAR_FIELD_TOLERANCE` at any preset (patches stop at
``2 * emitter_subdivision``, e.g. 8 at standard, and report the bound that remains)."""

PROBE_FAR_FIELD_TOLERANCE = 0.1
"""Far-field tolerance of the adaptive-subdivision probe (dimensionless): its values only decide
which patches to split (corners differing from the centre by more than ``adaptive_threshold``,
15 % at standard) and are never reported; the bound is 4-9x the actual error, so its values are
within ~2 %, as good as the former 5x rule's."""

MINOR_PAIR_MIN_RAYS = 9
"""Fewest shadow rays a minor pair (``minor_budgets``) of an area emitter gets: the draft patches'
budget, enough for a rectangle's four corner rays, two test rays and a verifying sample."""

ROULETTE_MIN_LUMINAIRES = 16
"""The patches' Russian roulette (``Quality.light_roulette``) runs only in scenes with at least
this many luminaires: below it a patch keeps few pairs anyway, and an exact result (a furnace, a
room of a few panels) is worth more than the saving."""

PROBE_LIGHT_CULL = 1e-2
"""Light-culling tolerance of the adaptive-subdivision probe when culling is on (the larger of
this and the preset's ``light_cull``): its values only decide which patches to split."""


#: Most (receiver, luminaire) pairs one direct-light call holds: callers that reduce the result
#: (the patches' means over their points, the subdivision probes' sums over the luminaires) call
#: :func:`direct_illuminance` on blocks of receivers of at most this many pairs, so its dense
#: (receiver, luminaire) arrays stay bounded (2^27 pairs: ~5 GiB of them at 40 B).  Up to this
#: many there is one block, and the result is the unblocked one bit for bit.  A count of pairs,
#: not of bytes available: the blocks, and so the random draws, depend on the scene only.
PAIR_BLOCK = 1 << 27


def direct_illuminance(points_m: np.ndarray, normals: np.ndarray, luminaires: list[Luminaire],
                       caster: RayCaster | None, rng: np.random.Generator,
                       emitter_subdivision: int = 8, shadow_samples: int = 4,
                       return_near_field: bool = False, shadow_rays: int | None = None,
                       return_stderr: bool = False, return_exact: bool = False, return_bound: bool = False,
                       far_field_tolerance: float = FAR_FIELD_TOLERANCE,
                       near_field_sides: int | None = None, light_cull: float = 0.0,
                       return_culling: bool = False, minor_budgets: bool = False,
                       roulette_share: float = 0.0) -> np.ndarray | tuple[np.ndarray, ...]:
    """Direct illuminance at points from each luminaire.

    Parameters
    ----------
    points_m : ndarray (P, 3)
        Receiving points, world metres.
    normals : ndarray (P, 3)
        Unit receiver normals.
    luminaires : list of Luminaire
    caster : RayCaster or None
        Occluding geometry; None means unoccluded.
    rng : numpy.random.Generator
    emitter_subdivision : int
        n: each receiver casts n^2 stratified shadow rays towards each Lambertian area emitter
        (unless ``shadow_rays`` is given); in the near field of a photometric luminaire its
        opening is split into 2^k <= 2n sub-sources per side, each no larger than 1/5 of the
        distance.
    shadow_samples : int
        Shadow rays per receiver towards a spherical luminaire.
    return_near_field : bool
        Also return which (point, luminaire) pairs were treated as near field.
    shadow_rays : int, optional
        Shadow rays per receiver towards each area emitter (overrides n^2).
    return_stderr : bool
        Also return the Monte Carlo standard error of each value (shadow-ray sampling), lx.
    return_exact : bool
        Also return whether each value's visibility was decided without a sampled fraction.
    return_bound : bool
        Also return the bound of each value's quadrature error (photometric openings), lx.
    far_field_tolerance : float
        Relative bound the quadrature of a photometric opening must reach (``inf``: the
        far-field point rule everywhere, its bound still returned), dimensionless.
    near_field_sides : int, optional
        Most pieces per side a photometric opening is split into (default
        ``2 * emitter_subdivision``); where even that split's bound exceeds the tolerance the
        bound that remains is returned.
    light_cull : float
        > 0 (and more than one luminaire): evaluate only the luminaires that matter at each
        receiver; the skipped ones' influence bounds sum to at most this fraction of the
        computed value (:func:`luxsim.transport.light_culling.culled_direct`), dimensionless.
        The kept pairs are evaluated exactly as without culling.  0: every pair.
    return_culling : bool
        Also return the :class:`~luxsim.transport.light_culling.CullReport` (None when nothing
        was culled).
    minor_budgets : bool
        With culling: a kept pair whose estimated unoccluded value is below 1/4 (1/16) of the
        receiver's largest pair gets 1/4 (1/16) of ``shadow_rays`` towards an area emitter, at
        least :data:`MINOR_PAIR_MIN_RAYS` (:func:`~luxsim.transport.light_culling.budget_class`:
        rays in proportion to the value, the variance-optimal allocation); their shadow-ray noise
        is in ``stderr`` as before.  For sensors, which carry many rays per pair.
    roulette_share : float
        With culling: Russian roulette of the minor kept pairs, unbiased and sampled
        (:func:`~luxsim.transport.light_culling.culled_direct`); for patches only (their noise
        reaches the sensors through the final gather's sample variance).  0: off.

    Returns
    -------
    E : ndarray (P, n_luminaires)
        Illuminance, lx.
    near : ndarray (P, n_luminaires), bool
        With ``return_near_field``: the pair was within NEAR_FIELD_FACTOR opening sizes of a
        photometric luminaire, so its opening was subdivided.
    stderr : ndarray (P, n_luminaires)
        With ``return_stderr``.
    exact : ndarray (P, n_luminaires), bool
        With ``return_exact``: True where no sampled visible fraction entered the value
        (unoccluded, or every shadow ray of every piece agreeing); False where a penumbra was
        sampled (its noise is in ``stderr``).
    bound : ndarray (P, n_luminaires)
        With ``return_bound``: ``|E - E_true| <= bound`` for the quadrature of the emission over
        the luminous opening (0 for area emitters, points and spheres, whose unoccluded value is
        exact), lx.
    culling : CullReport or None
        With ``return_culling``.

    Raises
    ------
    InputError
        A luminaire of unknown ``kind`` (see :func:`luxsim.luminaires.luminaire_model`).
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    n_area = shadow_rays if shadow_rays is not None else emitter_subdivision ** 2
    sides = 2 * emitter_subdivision if near_field_sides is None else int(near_field_sides)
    models = [luminaire_model(lum) for lum in luminaires]  # InputError for an unknown kind
    report = None
    if light_cull > 0 and len(models) > 1:  # many luminaires: only the pairs that matter

        def evaluate(j: int, idx: np.ndarray, budget_class: int = 0, rng: np.random.Generator = rng):
            kw = {"tolerance": far_field_tolerance} if isinstance(models[j], PhotometricModel) else {}
            rays = n_area
            if budget_class:
                rays = min(n_area, max(n_area // (4 ** budget_class), MINOR_PAIR_MIN_RAYS))
            return models[j].direct_illuminance_detailed(pts[idx], nrm[idx], caster, rng, shadow_rays=rays,
                                                         shadow_samples=shadow_samples, near_field_sides=sides,
                                                         **kw)

        out, near, err, exact, bound, report = culled_direct(pts, nrm, models, evaluate, light_cull,
                                                             budget_classes=minor_budgets,
                                                             roulette_share=roulette_share, rng=rng)
    else:
        out = np.zeros((len(pts), len(luminaires)))
        err = np.zeros_like(out)
        bound = np.zeros_like(out)
        near = np.zeros((len(pts), len(luminaires)), dtype=bool)
        exact = np.ones((len(pts), len(luminaires)), dtype=bool)
        for j, model in enumerate(models):  # few luminaires; each call is vectorised over points
            if model.flux_lm == 0:
                continue
            kw = {"tolerance": far_field_tolerance} if isinstance(model, PhotometricModel) else {}
            res = model.direct_illuminance_detailed(pts, nrm, caster, rng, shadow_rays=n_area,
                                                    shadow_samples=shadow_samples,
                                                    near_field_sides=sides, **kw)
            out[:, j], near[:, j], err[:, j], exact[:, j] = res.E_lux, res.near_field, res.stderr_lux, res.exact
            bound[:, j] = res.absolute_bound()
    res = (out,)
    if return_near_field:
        res += (near,)
    if return_stderr:
        res += (err,)
    if return_exact:
        res += (exact,)
    if return_bound:
        res += (bound,)
    if return_culling:
        res += (report,)
    return res if len(res) > 1 else out
