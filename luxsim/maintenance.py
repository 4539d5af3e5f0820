"""Maintenance factors: maintained values (E_m) beside the initial ones.

A luminaire's maintenance factor MF_j (``luxsim:maintenanceFactor`` on the light) times the
stage-wide one (on the default prim, any other non-light prim, or the root layer's
``customLayerData``; the two multiply, as in ``luxsim calibrate``) scales its flux; unauthored
factors are 1.  Radiosity is linear in the fluxes, so the maintained solution is exact:

* all MF_j equal (the usual case): every maintained value is MF times the initial one, and so is
  every part of its interval;
* otherwise the radiosity is re-solved with ``flux_scale = MF`` on the same geometry
  (:meth:`luxsim.prepared.PreparedScene.evaluate`; three sparse solves with the form-factor
  error), and the mesh-error companion is re-evaluated the same way: the maintained values get
  their own full error budget.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .error_budget import mesh_error_bound
from .gather import GatherResult
from .prepared import Evaluation, PreparedScene
from .scene import Scene

__all__ = ["maintenance_factors", "maintained_evaluation"]


def maintenance_factors(scene: Scene) -> tuple[np.ndarray, float, str]:
    """Each luminaire's effective maintenance factor, the summary value and where it came from.

    Returns
    -------
    mf : ndarray (n_luminaires,)
        Stage-wide factor x the light's own (each 1 when not authored).
    summary : float
        The common value when all are equal, else their flux-weighted mean.
    source : str
        For the table header and results.json.
    """
    g = 1.0 if scene.maintenance_factor is None else float(scene.maintenance_factor)
    own = np.array([1.0 if l.maintenance_factor is None else float(l.maintenance_factor) for l in scene.luminaires])
    mf = g * own
    per_light = [l.path for l in scene.luminaires if l.maintenance_factor is not None]
    parts = []
    if scene.maintenance_factor is not None:
        parts.append(f"stage-wide {g:g} on {scene.maintenance_factor_source}")
    if per_light:
        parts.append(f"per luminaire on {len(per_light)} light(s)")
    source = " x ".join(parts) if parts else "default: no luxsim:maintenanceFactor authored"
    if not len(mf):
        return mf, g, source
    if np.allclose(mf, mf[0], rtol=0, atol=1e-12):
        return mf, float(mf[0]), source
    flux = np.array([l.flux_lm for l in scene.luminaires])
    summary = float((mf * flux).sum() / flux.sum()) if flux.sum() > 0 else float(mf.mean())
    return mf, summary, source + f"; factors differ ({mf.min():g} .. {mf.max():g}): flux-weighted mean"


def _scaled(ev: Evaluation, c: float) -> Evaluation:
    g = ev.gather
    mul = (lambda a: None if a is None else c * a)
    return dataclasses.replace(
        ev, E0=c * ev.E0, sensor_direct_lux=c * ev.sensor_direct_lux,
        gather=GatherResult(c * g.illuminance_lux, c * g.stderr_lux, c * g.stderr_total_lux, g.rays_per_sensor),
        form_factor_sigma_lux=mul(ev.form_factor_sigma_lux), direct_sigma_lux=mul(ev.direct_sigma_lux),
        mesh_bound_lux=mul(ev.mesh_bound_lux), band_bound_lux=mul(ev.band_bound_lux))


def maintained_evaluation(prep: PreparedScene, ev: Evaluation, mf: np.ndarray,
                          coarse: tuple[PreparedScene, Evaluation] | None = None,
                          coarser: PreparedScene | None = None
                          ) -> tuple[Evaluation, np.ndarray, np.ndarray | None]:
    """The maintained evaluation, the maintained patch radiosity and the coarse mesh's one.

    Parameters
    ----------
    prep, ev : PreparedScene, Evaluation
        The initial solve.
    mf : ndarray (n_luminaires,)
        Effective maintenance factors.
    coarse : (PreparedScene, Evaluation), optional
        The mesh-error companion (edge 2h) and its evaluation, when the mesh error was estimated.
    coarser : PreparedScene, optional
        The third mesh (edge 4h) of that estimate (:func:`luxsim.error_budget.mesh_error_bound`).

    Returns
    -------
    ev_m : Evaluation
        Maintained sensor values with their interval (``ev`` itself when every MF is 1).
    radiosity_m : ndarray (N, K)
        Maintained reflected exitance, lm/m^2.
    coarse_incident_m : ndarray (N_coarse,) or None
        Maintained total incident illuminance on the coarse mesh's patches, lx.
    """
    B = ev.solution.radiosity
    inc_c = None
    if coarse is not None:
        cp, cev = coarse
        inc_c = (cev.E0 + cp.form_factors.matrix @ cev.solution.radiosity).sum(axis=1)
    if not len(mf) or np.all(mf == 1.0):
        return ev, B, inc_c
    if np.allclose(mf, mf[0], rtol=0, atol=1e-12):
        c = float(mf[0])
        return _scaled(ev, c), c * B, None if inc_c is None else c * inc_c
    ev_m = prep.evaluate(flux_scale=mf, form_factor_error=True)
    if coarse is not None:
        cp, _ = coarse
        cev_m = cp.evaluate(flux_scale=mf)
        E_4h = None if coarser is None else coarser.mesh_gather_lux(coarser.evaluate(flux_scale=mf).solution.radiosity)
        ev_m.mesh_bound_lux = mesh_error_bound(prep.mesh_gather_lux(ev_m.solution.radiosity),
                                               cp.mesh_gather_lux(cev_m.solution.radiosity), E_coarser_lux=E_4h)
        inc_c = (cev_m.E0 + cp.form_factors.matrix @ cev_m.solution.radiosity).sum(axis=1)
    return ev_m, ev_m.solution.radiosity, inc_c
