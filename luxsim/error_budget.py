"""What a reported 95 % interval contains: the one place that says it.

Every sensor's ``ci95_lux`` is

    ci95 = 1.96 * sqrt(sigma_gather^2 + sigma_FF^2 + sigma_shadow^2)
           + mesh bound + band bound + direct quadrature bound + reflected quadrature bound
           + texture-lookup estimate (``--texture-lookup patch`` only)
           + light-culling bound

* **sampled** parts (Monte Carlo standard errors, combined in quadrature):

  - ``sigma_gather``: the final gather's stratified cosine-weighted rays, by the
    collapsed-strata estimator (:func:`luxsim.gather.gather_from_hits`); the patches' own
    independent noise (shadow rays, and at draft the Russian roulette of their minor
    luminaires, ``Quality.light_roulette``) reaches a sensor through the patches its rays hit,
    each ray a different patch, so it is part of this sample variance;
  - ``sigma_FF``: the form factors' ray sampling, from two independent half-ray solves
    (:func:`pooled_half_sigma`: the relative error pooled over each grid);
  - ``sigma_shadow``: the sensors' shadow rays where a penumbra was sampled: the pieces of an
    area emitter still mixed after adaptive refinement, rays to a partly hidden sphere (per
    sensor, results.json lists these luminaires as ``direct_sampled_luminaires``;
    ``direct_exact`` is True where there are none).

* **exact** parts add nothing: direct light from Lambertian area emitters and point sources
  wherever visibility was decided (unoccluded, fully blocked, or every shadow ray of every
  emitter piece agreeing: each visible piece then contributes its exact contour integral).

* **bounded** parts, added to 1.96 sigma: band averaging (the bands' worst inter-reflection
  proxy error, :attr:`luxsim.spectral.BandSet.proxy_error`, times the inter-reflected
  illuminance; 0 when one band is exact); the discretisation (patch-size) error of the
  inter-reflected light, estimated by Richardson from a second solve on a mesh of twice the
  patch edge, checked by a third on four times the edge (where the two steps disagree in sign
  the larger is taken: :func:`mesh_error_bound`; ``luxsim.solve(mesh_error=False)`` leaves it
  out and the note says so); the quadrature of photometric luminaires over their luminous opening
  (:func:`luxsim.luminaires.photometric.quadrature_bound`: the far-field rule where its
  bound is within the tolerance, 1e-3 at sensors, else the opening integrated piecewise until
  it is), at the sensors (``ci95_direct_bound_lux``) and, carried through the
  inter-reflection by one more solve with the patches' bounds (tolerance 1e-2) as its source,
  in the reflected light (``ci95_reflected_bound_lux``); with the per-patch texture lookup
  (:mod:`luxsim.patch_textures`), each patch's estimated lookup error (its lattice mean against
  the half lattice's) carried through the inter-reflection by one more solve
  (:meth:`luxsim.prepared.PreparedScene.evaluate`, ``ci95_texture_lux``; an estimate, as the
  mesh error is);
  light culling
  (:mod:`luxsim.transport.light_culling`, the ``light_cull`` knob): the influence bounds of the
  luminaires skipped at the sensor plus the patches' skipped bounds carried through the
  inter-reflection by one more solve (``ci95_culling_lux``; 0 with ``light_cull = 0``).

* **hierarchical solver** (``solver="hierarchical"``, :mod:`luxsim.hierarchy`): the form factors
  are links between clusters, so there are no half-ray estimates and no ``sigma_FF``; instead the
  sum of the refinement oracle's link errors at each patch (:meth:`HierarchicalOperator.estimate`,
  first order in a link's size over its distance; the range bound where its shadow rays
  disagreed), carried through the inter-reflection by one more solve and gathered at the
  sensors (:func:`luxsim.hierarchy.sensor_bound`), is added as a bounded part
  (``CI95_HIERARCHICAL``).  Measured on the CIE 171 5.8 cube and the open-plan office it is
  10-100x the actual error (docs/hierarchical.md).
* **not included** (known, reported elsewhere, or the subject of open work): the solver
  residual (reported as ``solver.error_bound``, at most the preset's tolerance, far below the
  sampled part); the form factors' closure (every row at most
  ``error.form_factor_correction.row_sum_error`` below its target, none above: a flux error of at
  most that x q / (1 - q), 1e-3 of the solver's, :func:`luxsim.transport.ff_correction.closure_tolerance`);
  the shadow resolution of a split photometric opening (one shadow ray per
  sub-source, the quadrature bound covers the emission, not the shadow's edge).

``CI95_CONTENTS`` repeats this in one sentence for results.json and the command line; the
README and docs/architecture.md link here instead of restating it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CI95_CONTENTS", "CI95_HIERARCHICAL", "Z95", "pooled_half_sigma", "combined_sigma", "mesh_error_bound", "ci95_half_width",
           "MESH_ORDER"]

#: Two-sided 95 % quantile of the normal distribution.
Z95 = 1.96

CI95_CONTENTS = (
    "ci95_lux = 1.96 x sqrt(final-gather variance + form-factor variance (two independent half-ray "
    "solves, relative error pooled per grid) + shadow-ray variance of the direct light where a penumbra "
    "was sampled (per sensor: direct_sampled_luminaires)) + the estimated "
    "patch-size (discretisation) error of the inter-reflected light (Richardson from a second solve "
    "on a mesh of twice the patch edge, order 1; where a third on four times the edge shows the error "
    "not yet converging, the larger step) + the band-averaging bound (spectral proxy error x "
    "inter-reflected) + the bound of the photometric openings' quadrature (far-field rule or opening "
    "integrated piecewise; at the sensors: ci95_direct_bound_lux, through the inter-reflection: "
    "ci95_reflected_bound_lux) + with --texture-lookup patch, the estimated per-patch texture-lookup "
    "error through the inter-reflection (ci95_texture_lux) + the light-culling bound (influence bounds of the luminaires skipped at "
    "the sensor + the patches' skipped bounds through the inter-reflection: ci95_culling_lux); direct "
    "light from area emitters and point sources is exact where its visibility was decided and no "
    "luminaire of positive bound was culled (per sensor: direct_exact); NOT included: the solver residual "
    "(see solver.error_bound), the form factors' closure (rows at most "
    "error.form_factor_correction.row_sum_error below their targets, 1e-3 of the solver's tolerance) "
    "and the shadow resolution of a split photometric opening. Defined in "
    "luxsim/error_budget.py")

#: Appended to the note when the hierarchical solver ran (see the module docstring).
CI95_HIERARCHICAL = (
    " Hierarchical solver: no form-factor variance (links, not half-ray estimates); instead + the sum of "
    "the refinement oracle's link errors at each patch carried through the inter-reflection to the sensors "
    "(bounded part; conservative, docs/hierarchical.md); the leaf-level pair quadrature and its shadow rays "
    "are not included.")

CI95_WITHOUT_MESH = CI95_CONTENTS.replace(
    " + the estimated patch-size (discretisation) error of the inter-reflected light (Richardson from "
    "a second solve on a mesh of twice the patch edge, order 1; where a third on four times the edge "
    "shows the error not yet converging, the larger step)", "").replace(
    "NOT included: ", "NOT included: the patch-size (discretisation) error (mesh_error=False), ")


def pooled_half_sigma(Ea: np.ndarray, Eb: np.ndarray, E: np.ndarray, grid_sizes: list[int]) -> np.ndarray:
    """Form-factor standard error of E = (Ea + Eb)/2 from two independent half estimates.

    One pair gives one degree of freedom per sensor, far too few for an interval, so the
    *relative* error is pooled over each grid (over all sensors when a grid has fewer than 8):
    sigma_rel^2 = mean(((Ea - Eb) / 2)^2 / E^2), sigma = sigma_rel * E.

    Parameters
    ----------
    Ea, Eb : ndarray (S,)
        Sensor illuminance from each half, lx.
    E : ndarray (S,)
        Sensor illuminance from the mean, lx.
    grid_sizes : list of int
        Sensors per grid, in order (they sum to S).

    Returns
    -------
    ndarray (S,)
        lx.
    """
    d2 = ((Ea - Eb) / 2.0) ** 2
    rel = np.divide(d2, E ** 2, out=np.zeros_like(E), where=E > 0)
    out = np.zeros_like(E)
    pooled_all = float(rel.mean()) if len(rel) else 0.0
    start = 0
    for n in grid_sizes:  # a few grids
        sl = slice(start, start + n)
        start += n
        r = float(rel[sl].mean()) if n >= 8 else pooled_all
        out[sl] = np.sqrt(r) * E[sl]
    return out


def combined_sigma(*sigmas_lux: np.ndarray | None) -> np.ndarray:
    """Quadrature sum of independent standard errors (``None`` entries skipped), lx."""
    parts = [np.asarray(s, dtype=np.float64) for s in sigmas_lux if s is not None]
    return np.sqrt(sum(p ** 2 for p in parts))


#: Convergence order assumed for the patch-size error of the inter-reflected light, E(h) - E(0)
#: ~ C h^p.  p = 1 (piecewise-constant radiosity) is the conservative choice: with p = 2 the
#: estimate below would be 3x smaller.
MESH_ORDER = 1


def mesh_error_bound(E_fine_lux: np.ndarray, E_coarse_lux: np.ndarray, order: int = MESH_ORDER,
                     E_coarser_lux: np.ndarray | None = None) -> np.ndarray:
    """Discretisation (patch-size) error of the inter-reflected illuminance, by Richardson.

    With E(h) = E + C h^p, two meshes of edge h and 2h give E(h) - E = (E(h) - E(2h)) / (2^p - 1).
    That assumes the error shrinks monotonically with h.  Where shadow and object edges do not
    line up with the patch grid it may not (docs/architecture.md, "Known gap in the interval"), so
    with a third mesh of edge 4h (``E_coarser_lux``) a sensor whose two differences
    d1 = E(h) - E(2h) and d2 = E(2h) - E(4h) disagree in sign -- not yet converging -- gets the
    larger of |d1| and |d2| instead (the Cornell box's floor_centre at high: d1 = -0.25 %,
    d2 = +0.66 % of E, actual error -0.54 %).  Where they agree, the estimate is the two-mesh one.
    (A variant that counted the sign of d1 only where it stood out of the two solves' Monte Carlo
    noise, |d1| > 1.96 sigma, let 1 of 12 sensors of a ``--target-error`` test fall outside in a CI
    run, tests/test_target_error.py; it was removed: the plain sign rule is the more conservative.)
    The difference also carries both runs' Monte Carlo noise (the gather rays share their stream,
    the form-factor rays do not); it is kept in the estimate, which makes it conservative -- on the
    Cornell box, removing the noise part (1.96 sigma of the difference) lowered the coverage at
    `high` from 85 % to 72 % (tests/test_uncertainty_coverage.py prints the table).

    Parameters
    ----------
    E_fine_lux, E_coarse_lux : ndarray (S,)
        Inter-reflected illuminance on the mesh used (edge h) and on one of edge 2h, lx.
    order : int
        Assumed convergence order p.
    E_coarser_lux : ndarray (S,), optional
        The same on a mesh of edge 4h.

    Returns
    -------
    ndarray (S,)
        The bound, lx (>= 0).
    """
    d1 = np.asarray(E_fine_lux, dtype=np.float64) - np.asarray(E_coarse_lux, dtype=np.float64)
    bound = np.abs(d1) / (2.0 ** order - 1.0)
    if E_coarser_lux is None:
        return bound
    d2 = np.asarray(E_coarse_lux, dtype=np.float64) - np.asarray(E_coarser_lux, dtype=np.float64)
    oscillating = d1 * d2 < 0.0
    return np.where(oscillating, np.maximum(np.abs(d1), np.abs(d2)), bound)


def ci95_half_width(sigma_lux: np.ndarray, *bounds_lux: np.ndarray | None) -> np.ndarray:
    """ci95 = 1.96 sigma (sampled parts) + the bounded parts (``None`` skipped), lx."""
    out = Z95 * np.asarray(sigma_lux, dtype=np.float64)
    for b in bounds_lux:
        if b is not None:
            out = out + b
    return out
