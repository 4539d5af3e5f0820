"""A two-fidelity illuminance predictor: sensor lux for given reflectances and flux scales.

Every call is one :meth:`luxsim.pipeline.PreparedScene.evaluate` on a scene whose geometry was
prepared once (mesh, form factors, direct light, gather rays), i.e. one radiosity re-solve.

Two fidelities
--------------
The MCMC runs on a *fast* preparation (a coarse preset, e.g. ``draft``: hundreds of evaluations
per second) and is anchored to a *nominal* preparation (the preset of the validation case, e.g.
``high``) by

    E(theta) = sum_l s_l(theta) * D_nom_l  +  I_nom(theta0) * I_fast(theta) / I_fast(theta0)

per sensor, where ``D_nom_l`` is the nominal preparation's direct illuminance from luminaire l
(exact in the flux scales ``s_l``: direct light does not depend on reflectances) and ``I`` is the
inter-reflected part.  The fast preset's discretisation bias cancels in the ratio to first order;
what it carries is the *response* of the indirect light to the parameters.  Without a nominal
preparation, ``E(theta)`` is simply the fast evaluation.
"""

from __future__ import annotations

import copy
import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..prepared import PreparedScene

__all__ = ["Predictor"]


class Predictor:
    """Sensor illuminance (lx) for given reflectances and flux scales (see the module docstring).

    Parameters
    ----------
    fast : luxsim.pipeline.PreparedScene
        Evaluated at every call (one radiosity re-solve).
    nominal : luxsim.pipeline.PreparedScene, optional
        Same scene and sensors at the validation preset; anchors the prediction.
    tol : float
        Relative residual of the re-solves (default 1e-6: far below every other error here).

    Attributes
    ----------
    nominal_lux : ndarray (S,)
        Illuminance at the nominal parameters (from ``nominal`` when given), lx.
    nominal_sigma_lux : ndarray (S,)
        luxsim's own Monte Carlo standard error there (gather and form factors), lx.
    n_evaluations : int
    eval_time_s : float
        Time spent in ``evaluate`` calls, s.
    """

    def __init__(self, fast: PreparedScene, nominal: PreparedScene | None = None, tol: float = 1e-6) -> None:
        self.fast = fast
        self.nominal = nominal
        self._anchored = nominal is not None
        self.tol = float(tol)
        self.n_evaluations = 0
        self.eval_time_s = 0.0
        n_lum = len(fast.scene.luminaires)
        ev0 = fast.evaluate(flux_scale=np.ones(n_lum), tol=self.tol)
        self._ind_fast0 = ev0.gather.illuminance_lux.sum(axis=1)
        if nominal is not None:
            if len(nominal.gather_hits) != len(fast.gather_hits):
                raise ValueError("fast and nominal preparations have different sensors")
            evn = nominal.evaluate(form_factor_error=True)
            self._direct_nom = np.asarray(nominal.sensor_direct_lux, dtype=np.float64)
            self._ind_nom0 = evn.gather.illuminance_lux.sum(axis=1)
            self._ratio = np.divide(self._ind_nom0, self._ind_fast0, out=np.ones_like(self._ind_nom0),
                                    where=self._ind_fast0 > 0)
            self.nominal_lux = evn.illuminance_lux
            self.nominal_sigma_lux = evn.sigma_lux
        else:
            self.nominal_lux = ev0.illuminance_lux
            self.nominal_sigma_lux = fast.evaluate(form_factor_error=True).sigma_lux

    @property
    def n_sensors(self) -> int:
        """Number of sensors S (every grid of the scene, in order)."""
        return int(len(self.fast.gather_hits))

    def for_workers(self) -> "Predictor":
        """A copy that predicts exactly as this one and pickles small: what a Dask worker is sent.

        It drops what a prediction does not use: the nominal preparation (its anchor, the direct
        illuminance per luminaire and the indirect ratio, is kept), and of the fast preparation the
        ray caster (an Embree scene, which does not pickle; ``evaluate`` traces no rays) and the
        form-factor halves (used only by ``evaluate(form_factor_error=True)``).  Its counters start
        at zero.

        Returns
        -------
        Predictor
        """
        out = copy.copy(self)
        fast = copy.copy(self.fast)
        fast.caster = None
        fast.form_factor_halves = ()
        out.fast, out.nominal = fast, None
        out.n_evaluations, out.eval_time_s = 0, 0.0
        return out

    def __call__(self, reflectance_81: np.ndarray, flux_scale: np.ndarray) -> np.ndarray:
        """Predicted illuminance at every sensor.

        Parameters
        ----------
        reflectance_81 : ndarray (n_materials, 81)
            Reflectance spectra on the reference grid.
        flux_scale : ndarray (n_luminaires,)

        Returns
        -------
        ndarray (S,)
            lx.
        """
        t = time.perf_counter()
        ev = self.fast.evaluate(reflectance_81=reflectance_81, flux_scale=flux_scale, tol=self.tol)
        self.eval_time_s += time.perf_counter() - t
        self.n_evaluations += 1
        if not self._anchored:
            return ev.illuminance_lux
        ind = ev.gather.illuminance_lux.sum(axis=1)
        return self._direct_nom @ np.asarray(flux_scale, dtype=np.float64) + self._ratio * ind
