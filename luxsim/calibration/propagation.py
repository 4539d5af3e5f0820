"""Propagation of assumed input uncertainty to illuminance (a prior predictive): the
measured-input uncertainty check of the validation suite.

The low-order part of the model (Legendre coefficients of each material's reflectance, a flux
scale) is sampled with emcee from its prior; white noise and rounding of the individual published
spectral samples are drawn directly; each sample is propagated through a
:class:`~luxsim.calibration.predictor.Predictor`.
"""

from __future__ import annotations

import time

import numpy as np

from ..scene import Scene
from .mcmc import percentiles, run_emcee
from .model import ParameterModel, native_interpolation
from .predictor import Predictor
from .priors import Parameter, Prior

__all__ = ["input_uncertainty_check"]


def input_uncertainty_check(predictor: Predictor, scene: Scene, unc: dict, sel: np.ndarray, reference_lux: np.ndarray,
                            reference_sigma_lux: np.ndarray, *, n_samples: int, seed: int,
                            tau_factor: float = 50.0, max_time_s: float | None = None) -> dict:
    """Propagate the assumed measurement uncertainty of the inputs to the check points.

    The low-order part of the model (Legendre coefficients per material, flux scale) is sampled
    with emcee from its prior (the "posterior" with no data: a prior predictive); the white noise
    and rounding of the individual published samples are drawn directly for each retained sample.
    Each sample is propagated through :class:`Predictor` (one ``evaluate`` per sample).

    Parameters
    ----------
    predictor : Predictor
    scene : luxsim.scene.Scene
        For the materials' native spectra.
    unc : dict
        ``validation/cornell_box/input_uncertainty.json``.
    sel : ndarray of int
        Sensor indices of the check points (in the predictor's sensor order).
    reference_lux, reference_sigma_lux : ndarray (n,)
        The independent reference and its standard error, lx.
    n_samples : int
        Parameter samples propagated.
    seed : int
    tau_factor : float
        Run the prior chain to this many integrated autocorrelation times.
    max_time_s : float, optional
        Stop the prior chain after this wall time, s.

    Returns
    -------
    dict
        ``intervals`` (input uncertainty only) and ``intervals_total`` (also luxsim's own Monte
        Carlo error and the reference's stderr), ``inside95`` per point, widths, the chain.
    """
    r = unc["reflectance"]
    sig_default = [float(s) for s in r["legendre_sigma_relative"]]
    names = [m.name for m in scene.materials]
    params: list[Parameter] = []
    white = np.zeros(len(names))
    for mname, spec in r["materials"].items():
        if mname not in names:
            raise KeyError(f"input_uncertainty.json names material {mname!r}, not in the scene ({names})")
        m = names.index(mname)
        sig = [float(s) for s in spec.get("legendre_sigma_relative", sig_default)]
        for k in range(int(spec.get("legendre_orders", len(sig)))):
            params.append(Parameter(f"{mname.rsplit('/', 1)[-1]}:c{k}", "legendre", Prior("normal", 0.0, sig[k]),
                                    0.0, (m,), order=k, description=f"Legendre P{k} coefficient, relative"))
        white[m] = float(spec.get("white_sigma_absolute", r.get("white_sigma_absolute", 0.0)))
    s_flux = float(unc["flux_scale"]["sigma_relative"])
    params.append(Parameter("flux", "flux_scale", Prior("normal", 1.0, s_flux, lower=0.0), 1.0,
                            tuple(range(len(scene.luminaires))), description="luminous flux scale"))
    model = ParameterModel(params, predictor.fast.reflectance_81, len(scene.luminaires))
    rounding = float(r.get("rounding_half_width", 0.0))

    rng = np.random.default_rng(seed)
    nw = max(32, 2 * model.ndim + 2)
    chain = run_emcee(lambda t: model.log_prior(t), model.sample_prior(rng, nw), seed=seed, names=model.names,
                      tau_factor=tau_factor, vectorize=True, min_steps=500, max_time_s=max_time_s)
    post = chain.samples()
    take = post[np.linspace(0, len(post) - 1, min(n_samples, len(post))).astype(int)]

    # white noise + rounding on the native samples of every spectral material
    interp = {}
    for m, mat in enumerate(scene.materials):
        if mat.reflectance_spectrum is not None:
            interp[m] = (native_interpolation(mat.reflectance_spectrum),
                         np.asarray(mat.reflectance_spectrum.values, dtype=np.float64))
    E = np.empty((len(take), len(sel)))
    t0 = time.perf_counter()
    for i, th in enumerate(take):  # loop over samples (each one evaluate)
        base = np.array(model.base_81, copy=True)
        for m, (M, v) in interp.items():
            noisy = v + white[m] * rng.standard_normal(v.size) + rng.uniform(-rounding, rounding, v.size)
            base[m] = M @ np.clip(noisy, 0.0, 1.0)
        R, f, ok = model.inputs(th, base_81=base)
        R = np.clip(R, 0.0, 1.0)
        E[i] = predictor(R, f)[sel]
    t_prop = time.perf_counter() - t0
    num = predictor.nominal_sigma_lux[sel]
    tot_sd = np.sqrt(num ** 2 + np.asarray(reference_sigma_lux) ** 2)
    E_tot = E + rng.standard_normal(E.shape) * tot_sd[None]
    iv = percentiles(E)
    ivt = percentiles(E_tot)
    ref = np.asarray(reference_lux, dtype=np.float64)
    inside_input = (ref >= iv["p2.5"]) & (ref <= iv["p97.5"])
    inside = (ref >= ivt["p2.5"]) & (ref <= ivt["p97.5"])
    return {"model": model, "chain": chain, "samples": take, "E_samples": E, "intervals": iv,
            "intervals_total": ivt, "inside95_input_only": inside_input, "inside95": inside,
            "width95_rel": (iv["p97.5"] - iv["p2.5"]) / iv["p50"],
            "width95_total_rel": (ivt["p97.5"] - ivt["p2.5"]) / ivt["p50"],
            "width68_rel": (iv["p84"] - iv["p16"]) / iv["p50"],
            "luxsim_sigma_lux": num, "propagation_time_s": t_prop, "n_propagated": len(take)}
