"""Energy accounting of a solve: where the emitted flux went.

emitted = absorbed by the patches + lost (escaped, or absorbed by the backs of one-sided
surfaces), with every term in lumens and the residual divided by the emitted flux.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .transport.formfactors import FormFactors

__all__ = ["EnergyBalance", "energy_balance"]


@dataclass(frozen=True)
class EnergyBalance:
    """Flux bookkeeping of one solve, lm (residual dimensionless).

    Attributes
    ----------
    emitted_lm : float
    absorbed_lm : float
        Sum over patches of A (1 - rho) H, H the total incident illuminance.
    escaped_direct_lm : float
        Direct flux that reached no patch.
    escaped_reflected_lm : float
        Reflected flux that reached no patch.
    residual : float
        (emitted - absorbed - escaped) / emitted.
    """

    emitted_lm: float
    absorbed_lm: float
    escaped_direct_lm: float
    escaped_reflected_lm: float
    residual: float


def energy_balance(emitted_lm: float, areas_m2: np.ndarray, rho: np.ndarray, direct_lux: np.ndarray,
                   radiosity: np.ndarray, incident_lux: np.ndarray, form_factors: "FormFactors"
                   ) -> EnergyBalance:
    """Where the emitted flux went.

    Parameters
    ----------
    emitted_lm : float
        Sum of the luminaires' flux, lm.
    areas_m2 : ndarray (N,)
    rho : ndarray (N, K)
    direct_lux : ndarray (N, K)
    radiosity : ndarray (N, K)
        Reflected exitance, lm/m^2.
    incident_lux : ndarray (N, K)
    form_factors : FormFactors

    Returns
    -------
    EnergyBalance
    """
    A = areas_m2
    absorbed = float(np.sum(A[:, None] * (1 - rho) * incident_lux))
    escaped_direct = emitted_lm - float(np.sum(A * direct_lux.sum(axis=1)))
    rows = np.asarray(form_factors.matrix.sum(axis=1)).ravel()
    escaped_reflected = float(np.sum(A * radiosity.sum(axis=1) * (1 - rows)))
    residual = ((emitted_lm - absorbed - escaped_direct - escaped_reflected) / emitted_lm
                if emitted_lm > 0 else 0.0)
    return EnergyBalance(emitted_lm, absorbed, escaped_direct, escaped_reflected, residual)
