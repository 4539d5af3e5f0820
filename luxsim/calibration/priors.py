"""Priors and uncertain parameters: what a calibration or an uncertainty check samples.

A :class:`Parameter` is one scalar (a flux scale, a reflectance scale or a Legendre coefficient of
a reflectance perturbation: see :mod:`luxsim.calibration.model`) with a one-dimensional
:class:`Prior`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Prior", "Parameter"]


@dataclass(frozen=True)
class Prior:
    """A one-dimensional prior.

    Attributes
    ----------
    kind : str
        ``"normal"`` (``a`` = mean, ``b`` = standard deviation, optionally truncated to
        ``[lower, upper]``), ``"loguniform"`` (density 1/x on ``[a, b]``, 0 < a < b) or
        ``"uniform"`` (on ``[a, b]``).
    a, b : float
        In the unit of the parameter (dimensionless for scales and coefficients).
    lower, upper : float
        Truncation of a normal prior (``-inf``/``inf`` = none).
    """

    kind: str
    a: float
    b: float
    lower: float = -math.inf
    upper: float = math.inf

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        """Log density (unnormalised for truncated normals), ``-inf`` outside the support.

        Parameters
        ----------
        x : array_like
            Parameter values.

        Returns
        -------
        ndarray
            Same shape as ``x``.
        """
        x = np.asarray(x, dtype=np.float64)
        if self.kind == "normal":
            out = -0.5 * ((x - self.a) / self.b) ** 2
            return np.where((x >= self.lower) & (x <= self.upper), out, -np.inf)
        if self.kind == "loguniform":
            with np.errstate(divide="ignore", invalid="ignore"):
                out = -np.log(np.where(x > 0, x, 1.0))
            return np.where((x >= self.a) & (x <= self.b), out, -np.inf)
        if self.kind == "uniform":
            return np.where((x >= self.a) & (x <= self.b), 0.0, -np.inf)
        raise ValueError(f"unknown prior kind {self.kind!r}")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent draws.

        Parameters
        ----------
        rng : numpy.random.Generator
        n : int

        Returns
        -------
        ndarray (n,)
        """
        if self.kind == "normal":
            out = rng.normal(self.a, self.b, n)
            bad = (out < self.lower) | (out > self.upper)
            while bad.any():  # rejection for the (rare) truncated tail
                out[bad] = rng.normal(self.a, self.b, int(bad.sum()))
                bad = (out < self.lower) | (out > self.upper)
            return out
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(self.a), math.log(self.b), n))
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        raise ValueError(f"unknown prior kind {self.kind!r}")

    def describe(self) -> str:
        """One line for reports, e.g. ``normal(mean 1, sd 0.05) truncated to [0, 1.5]``.

        Returns
        -------
        str
        """
        if self.kind == "normal":
            t = "" if (self.lower == -math.inf and self.upper == math.inf) else \
                f" truncated to [{self.lower:g}, {self.upper:g}]"
            return f"normal(mean {self.a:g}, sd {self.b:g}){t}"
        return f"{self.kind}[{self.a:g}, {self.b:g}]"

    def to_dict(self) -> dict:
        """JSON-ready description (``kind``, ``a``, ``b``, ``description``, truncation if any).

        Returns
        -------
        dict
        """
        d = {"kind": self.kind, "a": self.a, "b": self.b, "description": self.describe()}
        if self.lower != -math.inf:
            d["lower"] = self.lower
        if self.upper != math.inf:
            d["upper"] = self.upper
        return d


@dataclass
class Parameter:
    """One uncertain parameter.

    Attributes
    ----------
    name : str
        Short name (used in plots and tables).
    kind : str
        ``"flux_scale"``, ``"reflectance_scale"`` or ``"legendre"`` (see :mod:`luxsim.calibration.model`).
    prior : Prior
    nominal : float
        Value at which the nominal scene is recovered (1 for scales, 0 for Legendre coefficients).
    targets : tuple of int
        Luminaire indices (``flux_scale``) or one material index.
    order : int
        Legendre order (``legendre`` only).
    display_factor : float
        Multiply the parameter by this for display (e.g. a material's luminous reflectance, so a
        reflectance scale is shown as a reflectance).
    description : str
    """

    name: str
    kind: str
    prior: Prior
    nominal: float
    targets: tuple[int, ...]
    order: int = 0
    display_factor: float = 1.0
    description: str = ""
