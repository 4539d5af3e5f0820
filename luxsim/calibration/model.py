"""The parameter model: a parameter vector -> the reflectance spectra and flux scales that
:meth:`luxsim.pipeline.PreparedScene.evaluate` takes.

Parameter kinds
---------------
``flux_scale``
    multiplies the flux of the luminaires listed in ``targets`` (all of them for a global factor
    such as a maintenance factor).
``reflectance_scale``
    multiplies one material's reflectance spectrum (all wavelengths) by the parameter.
``legendre``
    adds ``c * P_k(x)`` to the material's relative perturbation ``(1 + sum_k c_k P_k(x))``, with
    ``x = (lambda - 550 nm) / 150 nm`` clipped to [-1, 1] (so the perturbation is held constant
    outside 400-700 nm, like the data).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .. import spectral
from ..scene import Spectrum
from .priors import Parameter

__all__ = ["ParameterModel", "legendre_basis", "native_interpolation", "LEGENDRE_CENTRE_NM",
           "LEGENDRE_HALF_WIDTH_NM"]

LEGENDRE_CENTRE_NM = 550.0
LEGENDRE_HALF_WIDTH_NM = 150.0


def legendre_basis(orders: int) -> np.ndarray:
    """Legendre polynomials P_0..P_{orders-1} on the reference grid.

    ``x = (lambda - 550 nm) / 150 nm`` clipped to [-1, 1] (400 nm -> -1, 700 nm -> +1).

    Parameters
    ----------
    orders : int
        Number of polynomials.

    Returns
    -------
    ndarray (orders, 81)
        Dimensionless, on :data:`luxsim.spectral.REFERENCE_WAVELENGTHS_NM`.
    """
    x = np.clip((spectral.REFERENCE_WAVELENGTHS_NM - LEGENDRE_CENTRE_NM) / LEGENDRE_HALF_WIDTH_NM, -1, 1)
    return np.stack([np.polynomial.legendre.legval(x, np.eye(orders)[k]) for k in range(orders)]) \
        if orders else np.zeros((0, x.size))


def native_interpolation(spec: Spectrum) -> np.ndarray:
    """Matrix mapping a spectrum's native samples onto the reference grid.

    :func:`luxsim.spectral.to_reference_grid` is linear in the values, so its matrix is built from
    unit vectors (n_native calls, once); afterwards noise on the native samples maps with one
    matrix product.

    Parameters
    ----------
    spec : luxsim.scene.Spectrum
        Wavelengths in nm.

    Returns
    -------
    ndarray (81, n_native)
    """
    wl = np.asarray(spec.wavelengths_nm, dtype=np.float64)
    eye = np.eye(len(wl))
    return np.stack([spectral.to_reference_grid(Spectrum(wl, eye[k], spec.name)) for k in range(len(wl))], axis=1)


class ParameterModel:
    """Maps a parameter vector to :meth:`PreparedScene.evaluate` inputs.

    Parameters
    ----------
    params : sequence of Parameter
    base_reflectance_81 : ndarray (n_materials, 81)
        The scene's reflectance spectra on the reference grid (dimensionless).
    n_luminaires : int
    flux_base : array_like (n_luminaires,), optional
        Fixed flux factors (>= 0) applied on top of the parameters, e.g. maintenance factors
        declared without an uncertainty (default: none, i.e. 1).
    """

    def __init__(self, params: Sequence[Parameter], base_reflectance_81: np.ndarray, n_luminaires: int,
                 flux_base: np.ndarray | None = None) -> None:
        self.params = list(params)
        self.base_81 = np.asarray(base_reflectance_81, dtype=np.float64)
        self.n_luminaires = int(n_luminaires)
        self.flux_base = None if flux_base is None else np.asarray(flux_base, dtype=np.float64)
        orders = max([p.order + 1 for p in self.params if p.kind == "legendre"], default=0)
        self._P = legendre_basis(orders)

    @property
    def ndim(self) -> int:
        """Number of parameters."""
        return len(self.params)

    @property
    def names(self) -> list[str]:
        """Parameter names, in order."""
        return [p.name for p in self.params]

    @property
    def nominal(self) -> np.ndarray:
        """Nominal parameter vector, shape (d,)."""
        return np.array([p.nominal for p in self.params], dtype=np.float64)

    def log_prior(self, theta: np.ndarray) -> np.ndarray | float:
        """Sum of the parameters' log prior densities.

        Parameters
        ----------
        theta : ndarray (n, d) or (d,)

        Returns
        -------
        ndarray (n,) or float
        """
        t = np.atleast_2d(theta)
        lp = np.zeros(len(t))
        for k, p in enumerate(self.params):
            lp = lp + p.prior.logpdf(t[:, k])
        return lp if np.ndim(theta) == 2 else float(lp[0])

    def sample_prior(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent draws of every parameter from its prior, as rows ``(n, d)``."""
        return np.stack([p.prior.sample(rng, n) for p in self.params], axis=1) if self.params \
            else np.zeros((n, 0))

    def inputs(self, theta: np.ndarray, base_81: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
        """Reflectance spectra and flux scales for one parameter vector.

        Parameters
        ----------
        theta : ndarray (d,)
        base_81 : ndarray (n_materials, 81), optional
            Replaces the scene's spectra (e.g. with white noise added).

        Returns
        -------
        reflectance_81 : ndarray (n_materials, 81)
        flux_scale : ndarray (n_luminaires,)
            Including ``flux_base``.
        valid : bool
            Every reflectance within [0, 1] and every flux scale >= 0.
        """
        R = np.array(self.base_81 if base_81 is None else base_81, dtype=np.float64, copy=True)
        pert = np.zeros_like(R)
        flux = np.ones(self.n_luminaires)
        for v, p in zip(np.asarray(theta, dtype=np.float64), self.params):
            if p.kind == "flux_scale":
                flux[list(p.targets)] *= v
            elif p.kind == "reflectance_scale":
                R[p.targets[0]] *= v
            elif p.kind == "legendre":
                pert[p.targets[0]] += v * self._P[p.order]
            else:
                raise ValueError(f"unknown parameter kind {p.kind!r}")
        R *= 1.0 + pert
        valid = bool(np.all(R >= 0.0) and np.all(R <= 1.0) and np.all(flux >= 0.0))
        if self.flux_base is not None:
            flux = flux * self.flux_base
        return R, flux, valid

    def describe(self) -> list[dict]:
        """JSON-ready description of every parameter (name, kind, targets, prior, ...).

        Returns
        -------
        list of dict
        """
        return [{"name": p.name, "kind": p.kind, "targets": list(p.targets), "order": p.order,
                 "nominal": p.nominal, "prior": p.prior.to_dict(), "display_factor": p.display_factor,
                 "description": p.description} for p in self.params]
