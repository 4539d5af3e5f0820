"""The uncertain parameters a stage declares (``luxsim:*:sigma`` and maintenance-factor attributes,
read by :mod:`luxsim.usd.calibration_attrs`), as :class:`~luxsim.calibration.priors.Parameter` objects.

Each declared sigma becomes one parameter with a normal prior (truncated to keep reflectances in
[0, 1] and fluxes >= 0); a maintenance factor without a sigma is a fixed flux factor.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..scene import Scene
from ..usd.calibration_attrs import read_uncertainty_attributes
from .priors import Parameter, Prior

__all__ = ["stage_parameters"]


def stage_parameters(stage_path: str, scene: Scene) -> tuple[list[Parameter], np.ndarray, list[str]]:
    """Uncertain parameters declared on a stage (see :mod:`luxsim.usd.calibration_attrs`).

    Parameters
    ----------
    stage_path : str
        The USD file.
    scene : luxsim.scene.Scene
        The Scene read from it (material and luminaire order).

    Returns
    -------
    params : list of Parameter
    flux_base : ndarray (n_luminaires,)
        Fixed flux factors (maintenance factors without a sigma; 1 elsewhere).
    notes : list of str
        What was found, for the report.

    Raises
    ------
    InputError
        A malformed attribute, a sigma on a prim with no material, or no uncertain parameter at all.
    """
    mat_names = [m.name for m in scene.materials]
    lum_paths = [l.path for l in scene.luminaires]
    refl_sigma: dict[int, tuple[float, str]] = {}
    flux_sigma: dict[int, float] = {}
    mf_global: list[tuple[str, float, float | None]] = []
    mf_light: dict[int, tuple[float, float | None]] = {}
    notes = []
    for rec in read_uncertainty_attributes(stage_path):
        path, s = rec.path, rec.reflectance_sigma
        if s is not None:
            owner = rec.reflectance_owner
            if owner not in mat_names:
                notes.append(f"{path}: luxsim:reflectance:sigma ignored (material {owner} is not used by any geometry)")
            else:
                k = mat_names.index(owner)
                if k in refl_sigma and abs(refl_sigma[k][0] - s) > 1e-12:
                    raise InputError(path, f"luxsim:reflectance:sigma = {s} conflicts with {refl_sigma[k][0]} "
                                     f"declared on {refl_sigma[k][1]} for the same material {owner}")
                refl_sigma[k] = (s, path)
        if rec.flux_sigma is not None:
            if not rec.is_light or path not in lum_paths:
                raise InputError(path, "luxsim:luminousFlux:sigma on a prim that is not a light luxsim reads")
            flux_sigma[lum_paths.index(path)] = rec.flux_sigma
        mf, mfs = rec.maintenance_factor, rec.maintenance_factor_sigma
        if mf is not None or mfs is not None:
            val = 1.0 if mf is None else mf
            if rec.is_light and path in lum_paths:
                mf_light[lum_paths.index(path)] = (val, mfs)
            else:
                mf_global.append((path, val, mfs))
    if len(mf_global) > 1:
        raise InputError(mf_global[1][0], f"a second global luxsim:maintenanceFactor (first on {mf_global[0][0]})")
    n_lum = len(scene.luminaires)
    flux_base = np.ones(n_lum)
    params: list[Parameter] = []
    for k, (s, where) in sorted(refl_sigma.items()):
        if s == 0:
            continue
        rho = float(scene.materials[k].reflectance)
        if rho <= 0:
            raise InputError(where, "luxsim:reflectance:sigma on a material of reflectance 0 (nothing to scale)")
        spec = scene.materials[k].reflectance_spectrum
        peak = float(np.max(spec.values)) if spec is not None else rho
        name = mat_names[k].rsplit("/", 1)[-1] or mat_names[k]
        params.append(Parameter(f"rho:{name}", "reflectance_scale",
                                Prior("normal", 1.0, s / rho, lower=0.0, upper=1.0 / peak), 1.0, (k,),
                                display_factor=rho,
                                description=f"reflectance of {mat_names[k]}: nominal {rho:.4g}, sigma {s:g} (absolute)"))
    for j, s in sorted(flux_sigma.items()):
        if s == 0:
            continue
        phi = float(scene.luminaires[j].flux_lm)
        params.append(Parameter(f"flux:{lum_paths[j].rsplit('/', 1)[-1]}", "flux_scale",
                                Prior("normal", 1.0, s / phi, lower=0.0), 1.0, (j,), display_factor=phi,
                                description=f"flux of {lum_paths[j]}: nominal {phi:.6g} lm, sigma {s:g} lm"))
    for j, (val, s) in sorted(mf_light.items()):
        if s:
            params.append(Parameter(f"MF:{lum_paths[j].rsplit('/', 1)[-1]}", "flux_scale",
                                    Prior("normal", val, s, lower=0.0), val, (j,),
                                    description=f"maintenance factor of {lum_paths[j]}: {val:g} +- {s:g}"))
        else:
            flux_base[j] *= val
            notes.append(f"{lum_paths[j]}: fixed maintenance factor {val:g}")
    for where, val, s in mf_global:
        if s:
            params.append(Parameter("MF", "flux_scale", Prior("normal", val, s, lower=0.0), val, tuple(range(n_lum)),
                                    description=f"global maintenance factor ({where}): {val:g} +- {s:g}"))
        else:
            flux_base *= val
            notes.append(f"{where}: fixed global maintenance factor {val:g}")
    if not params:
        raise InputError(stage_path, "declares no uncertain parameter: author luxsim:reflectance:sigma, "
                         "luxsim:luminousFlux:sigma or luxsim:maintenanceFactor:sigma")
    return params, flux_base, notes
