"""Energy accounting of a solve: where the emitted flux went, with the escape counted independently.

    emitted = absorbed by the patches + lost (escaped, or absorbed by the backs of one-sided
              surfaces)

Every term is in lumens.  The losses are *counted*, not inferred: the direct flux that reaches
the patches is counted by tracing each luminaire's emission rays (:func:`direct_flux_by_rays`),
the reflected flux that leaves by each patch's form-factor rays that hit nothing (the sampled row
sums, before the closure correction).  The residual therefore tests the direct term E0 (its
flux ΣA·E0 against the rays), the closure correction and the solver together, and it is compared
with its own Monte Carlo noise; an energy balance defined as emitted - absorbed would be 0 by
construction.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from .luminaires import luminaire_model
from .raycast import RayCaster, resolve_hits

if TYPE_CHECKING:
    from .mesh import Patches
    from .scene import Luminaire
    from .transport.formfactors import FormFactors

__all__ = ["EnergyBalance", "energy_balance", "direct_flux_by_rays", "ENERGY_TOLERANCE", "ESCAPE_RAYS"]

#: Relative residual tolerated on top of 4 sigma: the patch-averaging of E0 (one to nine points
#: per patch) is a discretisation, not noise (0.1 % in the CIE 5.8 cube at draft).
ENERGY_TOLERANCE = 0.005
#: Emission rays per luminaire for the count (at least 1024 each, 2^19 in total).
ESCAPE_RAYS = 1 << 19


@dataclass(frozen=True)
class EnergyBalance:
    """Flux bookkeeping of one solve, lm (residual and sigma dimensionless).

    Attributes
    ----------
    emitted_lm : float
    absorbed_lm : float
        Sum over patches of A (1 - rho) H, H the total incident illuminance.
    direct_on_patches_lm : float
        Sum A E0: the direct flux the direct-light stage delivered to the patches.
    escaped_direct_lm : float
        Direct flux that reached no patch, counted with emission rays.
    escaped_reflected_lm : float
        Reflected flux that reached no patch, counted with the form-factor rays.
    residual : float
        (emitted - absorbed - escaped) / emitted.
    sigma : float
        Monte Carlo standard error of ``residual`` (the two counts).
    """

    emitted_lm: float
    absorbed_lm: float
    direct_on_patches_lm: float
    escaped_direct_lm: float
    escaped_reflected_lm: float
    residual: float
    sigma: float

    def to_dict(self) -> dict:
        return asdict(self)

    def warnings(self) -> list[str]:
        """A sentence when the residual exceeds 4 sigma + ENERGY_TOLERANCE."""
        limit = 4.0 * self.sigma + ENERGY_TOLERANCE
        if abs(self.residual) <= limit:
            return []
        reached = self.emitted_lm - self.escaped_direct_lm
        hint = ""
        if reached > 0 and abs(self.direct_on_patches_lm / reached - 1) > ENERGY_TOLERANCE:
            hint = ("; the patches' direct light is a mean over direct_points_per_patch points per patch: "
                    "raise it (or the quality preset) to shrink this")
        return [f"energy balance: {self.residual:+.2%} of the emitted flux is unaccounted for "
                f"(limit {limit:.2%}: 4 sigma + {ENERGY_TOLERANCE:.1%}); direct light on the patches "
                f"{self.direct_on_patches_lm:.6g} lm, counted by rays {reached:.6g} lm{hint}"]


def direct_flux_by_rays(luminaires: list["Luminaire"], patches: "Patches", caster: RayCaster,
                        rng: np.random.Generator, n_rays: int = ESCAPE_RAYS) -> tuple[np.ndarray, np.ndarray]:
    """Flux of each luminaire that reaches the front of a patch, counted with emission rays.

    Parameters
    ----------
    luminaires : list of Luminaire
    patches : Patches
    caster : RayCaster
        Built from the front patches.
    rng : numpy.random.Generator
    n_rays : int
        Total rays, shared equally (at least 1024 per luminaire).

    Returns
    -------
    reached_lm : ndarray (n_luminaires,)
        lm at each luminaire's stated flux.
    stderr_lm : ndarray (n_luminaires,)
        Standard error of each count (i.i.d. estimate, conservative for the stratified rays), lm.
    """
    n_lum = len(luminaires)
    reached = np.zeros(n_lum)
    err = np.zeros(n_lum)
    per = max(1024, n_rays // max(n_lum, 1))
    for j, lum in enumerate(luminaires):  # few luminaires; each is one batch of rays
        model = luminaire_model(lum)
        if model.flux_lm == 0 or not caster.n_triangles:
            continue
        o, d, w, on = model.emission_rays(per, rng)
        tri = caster.hit_triangles(o, d, normals=on)
        x = w * (resolve_hits(patches, tri, d) >= 0)
        reached[j] = float(x.sum())
        err[j] = float(np.sqrt(len(x) * x.var(ddof=1))) if len(x) > 1 else 0.0
    return reached, err


def energy_balance(emitted_lm: float, areas_m2: np.ndarray, rho: np.ndarray, direct_lux: np.ndarray,
                   radiosity: np.ndarray, incident_lux: np.ndarray, form_factors: "FormFactors",
                   direct_reached_lm: float, direct_reached_stderr_lm: float) -> EnergyBalance:
    """Where the emitted flux went.

    Parameters
    ----------
    emitted_lm : float
        Sum of the luminaires' flux, lm.
    areas_m2 : ndarray (N,)
    rho : ndarray (N, K)
    direct_lux : ndarray (N, K)
        E0.
    radiosity : ndarray (N, K)
        Reflected exitance, lm/m^2.
    incident_lux : ndarray (N, K)
        E0 + F B.
    form_factors : FormFactors
        ``raw_row_sums``: the share of each patch's rays that hit a front face.
    direct_reached_lm, direct_reached_stderr_lm : float
        From :func:`direct_flux_by_rays` (summed over luminaires, at the solved fluxes).

    Returns
    -------
    EnergyBalance
    """
    A = areas_m2
    absorbed = float(np.sum(A[:, None] * (1 - rho) * incident_lux))
    on_patches = float(np.sum(A * direct_lux.sum(axis=1)))
    escaped_direct = emitted_lm - direct_reached_lm
    out_flux = A * radiosity.sum(axis=1)
    lost = np.clip(1.0 - form_factors.raw_row_sums, 0.0, 1.0)
    escaped_reflected = float(np.sum(out_flux * lost))
    n = max(int(form_factors.rays_per_patch), 1)
    var_reflected = float(np.sum(out_flux ** 2 * lost * (1 - lost) / n))
    if emitted_lm <= 0:
        return EnergyBalance(emitted_lm, absorbed, on_patches, escaped_direct, escaped_reflected, 0.0, 0.0)
    residual = (emitted_lm - absorbed - escaped_direct - escaped_reflected) / emitted_lm
    sigma = float(np.sqrt(direct_reached_stderr_lm ** 2 + var_reflected)) / emitted_lm
    return EnergyBalance(emitted_lm, absorbed, on_patches, escaped_direct, escaped_reflected, residual, sigma)
