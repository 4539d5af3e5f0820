"""Spectra, wavelength bands and photometric calibration (built on colour-science).

Everything spectral in luxsim lives on one **reference grid**: 380-780 nm at 5 nm, 81 samples
(:data:`REFERENCE_WAVELENGTHS_NM`).  The CIE tables come from colour-science; none is re-typed
here.

Integration rule
----------------
Every spectral integral on the reference grid is the **rectangle sum** ``sum(f) * 5 nm`` (the
CIE 15 summation convention).  :func:`radiant_spectrum_W_per_nm` and
:func:`illuminance_from_irradiance` both use it, so that
``illuminance_from_irradiance(radiant_spectrum_W_per_nm(F, S)) == F`` to rounding.

Luminous-weighted bands
-----------------------
Radiosity is solved on K contiguous bands of the reference grid at once.  A *weighting SPD*
``W(lambda)`` -- the flux-weighted sum of every luminaire SPD in the scene, each normalised to
1 lm (:func:`weighting_spd`) -- defines the averages within a band:

* the solve carries **illuminance in lux** per band (the luminous part of the band);
* a luminaire of ``Phi_v`` lm and SPD ``S`` emits ``Phi_v * sum_k(S V) / sum_all(S V)`` lumens
  into band k (:func:`band_flux_fractions`);
* band reflectance is luminous-weighted,
  ``rho_k = sum_k(rho W V) / sum_k(W V)`` (:func:`band_reflectance`);
* colour is recovered per band as XYZ per lux,
  ``(sum_k(W xbar) / sum_k(W ybar), 1, sum_k(W zbar) / sum_k(W ybar))``
  (:func:`band_xyz_per_lux`), so sensor ``XYZ = sum_k E_k * xyz_per_lux_k``.

With K = 1 the answer is exact whenever all reflectances are spectrally flat; with K = 81 (one
sample per band) it is the full spectral answer.  **Approximation:** when luminaires have
different SPDs, all of them share the combined ``W`` for the within-band averages, which is
exact only when a band holds one sample (K = 81) or when reflectances are flat within the band.
Where a band has no luminous weight (``sum_k(W V) == 0``) the averages fall back to
``W``-weighted and then to unweighted means, so nothing is ever NaN; such a band carries no
lumens anyway.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Sequence

import numpy as np

with warnings.catch_warnings():
    # colour warns at import time that matplotlib (plotting only) is missing: not our concern.
    warnings.simplefilter("ignore")
    import colour
    from colour.colorimetry import SDS_LEFS_PHOTOPIC
    from colour.recovery import RGB_to_sd_Mallett2019
    from colour.temperature import XYZ_to_CCT_Ohno2013

from .errors import InputError
from .scene import Spectrum

if TYPE_CHECKING:
    from .scene import Luminaire, Scene

__all__ = [
    "K_M",
    "REFERENCE_WAVELENGTHS_NM",
    "REFERENCE_STEP_NM",
    "N_SAMPLES",
    "CANDIDATE_K",
    "photopic_v",
    "cmfs_xyz",
    "to_reference_grid",
    "named_illuminant",
    "blackbody",
    "d65",
    "tint",
    "rgb_reflectance_basis",
    "rgb_to_reflectance_81",
    "band_reflectance_rgb",
    "reflectance_from_rgb",
    "luminous_reflectance",
    "BandSet",
    "make_bands",
    "band_flux_fractions",
    "band_reflectance",
    "band_xyz_per_lux",
    "interreflection_proxy_error",
    "choose_bands",
    "radiant_spectrum_W_per_nm",
    "weighting_spd",
    "illuminance_from_irradiance",
    "chromaticity",
    "SpectralSetup",
    "spectral_setup",
]

K_M: float = 683.002
"""Maximum luminous efficacy of photopic vision, lm/W (CIE 1924 V, 683.002 lm/W)."""

REFERENCE_WAVELENGTHS_NM: np.ndarray = np.arange(380, 781, 5).astype(np.float64)
"""The reference grid, nm: 380, 385, ..., 780 (81 samples)."""
REFERENCE_WAVELENGTHS_NM.setflags(write=False)

REFERENCE_STEP_NM: float = 5.0
"""Sample spacing of the reference grid, nm (the ``d lambda`` of every integral)."""

N_SAMPLES: int = int(REFERENCE_WAVELENGTHS_NM.size)

CANDIDATE_K: tuple[int, ...] = (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 81)
"""Band counts :func:`choose_bands` tries, in order."""

_FLAT_ATOL = 1e-12
_MAX_PRODUCT = 1.0 - 1e-9  # cap on rho_a * rho_b in the inter-reflection proxy (avoids 1/0)

# --------------------------------------------------------------------------------------------
# CIE tables on the reference grid
# --------------------------------------------------------------------------------------------


def _sample_at(wavelengths: np.ndarray, values: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Values at ``where``: exact table entries when present, else linear interpolation."""
    wavelengths = np.asarray(wavelengths, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    idx = np.searchsorted(wavelengths, where)
    idx = np.clip(idx, 0, len(wavelengths) - 1)
    exact = np.isclose(wavelengths[idx], where, rtol=0.0, atol=1e-9)
    if values.ndim == 1:
        out = np.interp(where, wavelengths, values)
        out[exact] = values[idx[exact]]
        return out
    out = np.stack([np.interp(where, wavelengths, values[:, j]) for j in range(values.shape[1])],
                   axis=1)
    out[exact] = values[idx[exact]]
    return out


@lru_cache(maxsize=1)
def _v() -> np.ndarray:
    sd = SDS_LEFS_PHOTOPIC["CIE 1924 Photopic Standard Observer"]
    out = _sample_at(sd.wavelengths, sd.values, REFERENCE_WAVELENGTHS_NM)
    out.setflags(write=False)
    return out


@lru_cache(maxsize=1)
def _cmfs() -> np.ndarray:
    msd = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    out = _sample_at(msd.wavelengths, msd.values, REFERENCE_WAVELENGTHS_NM)
    out.setflags(write=False)
    return out


def photopic_v() -> np.ndarray:
    """CIE 1924 photopic luminous efficiency V(lambda) on the reference grid.

    Returns
    -------
    ndarray, shape (81,)
        Dimensionless, peak 1.0 at 555 nm (``colour.colorimetry.SDS_LEFS_PHOTOPIC['CIE 1924
        Photopic Standard Observer']``, the tabulated 5 nm values).  A fresh copy.
    """
    return _v().copy()


def cmfs_xyz() -> np.ndarray:
    """CIE 1931 2 degree colour-matching functions on the reference grid.

    Returns
    -------
    ndarray, shape (81, 3)
        Columns xbar, ybar, zbar (dimensionless).  ``ybar`` equals :func:`photopic_v`.  A fresh
        copy.
    """
    return _cmfs().copy()


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _grid_array(x: object, what: str, *, nonnegative: bool = True,
                allow_batch: bool = False) -> np.ndarray:
    """``x`` as float64 of shape (81,) (or (..., 81) if ``allow_batch``), finite, else InputError."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(what, f"not a numeric array ({exc})") from None
    if allow_batch:
        if a.ndim < 1 or a.shape[-1] != N_SAMPLES:
            raise InputError(what, f"expected shape (..., {N_SAMPLES}) on the 380-780 nm / 5 nm "
                                   f"reference grid, got {a.shape}")
    elif a.shape != (N_SAMPLES,):
        raise InputError(what, f"expected shape ({N_SAMPLES},) on the 380-780 nm / 5 nm "
                               f"reference grid, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(what, "contains non-finite values")
    if nonnegative and np.any(a < 0):
        raise InputError(what, f"contains negative values (min {a.min():g})")
    return a


def _check_reflectance(a: np.ndarray, what: str) -> None:
    if np.any(a < 0) or np.any(a > 1):
        raise InputError(what, f"reflectance outside [0, 1] (min {a.min():g}, max {a.max():g})")


def _luminous_weights(weighting: np.ndarray | None) -> np.ndarray:
    """Per-sample weights ``W V``; falls back to ``V`` if that is all zero (never all zero)."""
    v = _v()
    if weighting is None:
        return v.copy()
    w = weighting * v
    if not np.any(w > 0):
        return v.copy()
    return w


def _weighted_band_mean(values: np.ndarray, weighting: np.ndarray, bands: "BandSet"
                        ) -> np.ndarray:
    """Per-band mean of ``values`` (..., 81) with weights ``W V``, fallback ``W``, then flat."""
    starts = bands.edges_index[:-1]
    v = _v()
    w_lum = weighting * v
    num_lum = np.add.reduceat(values * w_lum, starts, axis=-1)
    den_lum = np.add.reduceat(w_lum, starts)
    num_w = np.add.reduceat(values * weighting, starts, axis=-1)
    den_w = np.add.reduceat(weighting, starts)
    num_u = np.add.reduceat(values, starts, axis=-1)
    den_u = np.diff(bands.edges_index).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den_lum > 0, num_lum / np.where(den_lum > 0, den_lum, 1.0),
                       np.where(den_w > 0, num_w / np.where(den_w > 0, den_w, 1.0),
                                num_u / den_u))
    return out


# --------------------------------------------------------------------------------------------
# Spectra
# --------------------------------------------------------------------------------------------


def to_reference_grid(spectrum: Spectrum) -> np.ndarray:
    """Resample a :class:`~luxsim.scene.Spectrum` onto the reference grid.

    Linear interpolation between samples; **outside the sampled range the end values are held**
    (constant extrapolation -- the convention of MDL spectral data, also used by the Cornell box
    data).  A one-sample spectrum is therefore flat.

    Parameters
    ----------
    spectrum : Spectrum
        ``wavelengths_nm`` strictly increasing (nm), ``values`` finite, same length, >= 1
        sample.

    Returns
    -------
    ndarray, shape (81,)
        Values at 380, 385, ..., 780 nm (same units as ``spectrum.values``).

    Raises
    ------
    InputError
        ``where=spectrum.name``: shapes disagree, empty, non-finite, or wavelengths not strictly
        increasing.
    """
    where = spectrum.name or "<unnamed spectrum>"
    try:
        wl = np.asarray(spectrum.wavelengths_nm, dtype=np.float64)
        val = np.asarray(spectrum.values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(where, f"spectrum is not numeric ({exc})") from None
    if wl.ndim != 1 or val.ndim != 1 or wl.shape != val.shape:
        raise InputError(where, f"spectrum wavelengths {wl.shape} and values {val.shape} must be "
                                "1-D arrays of the same length")
    if wl.size == 0:
        raise InputError(where, "spectrum has no samples")
    if not (np.all(np.isfinite(wl)) and np.all(np.isfinite(val))):
        raise InputError(where, "spectrum contains non-finite wavelengths or values")
    if wl.size > 1 and not np.all(np.diff(wl) > 0):
        raise InputError(where, "spectrum wavelengths must be strictly increasing")
    return _sample_at(wl, val, REFERENCE_WAVELENGTHS_NM)


def named_illuminant(name: str) -> Spectrum:
    """A CIE / ISO illuminant from ``colour.SDS_ILLUMINANTS``, looked up case-insensitively.

    Parameters
    ----------
    name : str
        Any key of ``colour.SDS_ILLUMINANTS``: ``"D65"``, ``"A"``, ``"FL1"`` ... ``"FL12"``,
        ``"FL3.1"`` ..., ``"HP1"`` ..., ``"LED-B1"`` ... ``"LED-B5"``, ``"LED-BH1"``,
        ``"LED-RGB1"``, ``"LED-V1"``, ``"LED-V2"``, ...

    Returns
    -------
    Spectrum
        Relative SPD on colour's native sampling for that illuminant; ``name`` is the canonical
        key.

    Raises
    ------
    InputError
        ``where=name`` if the name is not known (the message lists some valid names).
    """
    key_in = str(name).strip().casefold()
    for key, sd in colour.SDS_ILLUMINANTS.items():
        if key.casefold() == key_in:
            return Spectrum(np.array(sd.wavelengths, dtype=np.float64),
                            np.array(sd.values, dtype=np.float64), name=key)
    examples = ", ".join(["D65", "D50", "A", "E", "FL2", "FL11", "LED-B3", "LED-BH1", "LED-RGB1",
                          "LED-V1"])
    raise InputError(str(name), f"unknown illuminant name; valid names include {examples} "
                                f"(any of the {len(colour.SDS_ILLUMINANTS)} keys of "
                                "colour.SDS_ILLUMINANTS, case-insensitive)")


def blackbody(temperature_K: float) -> Spectrum:
    """Planckian radiator SPD (``colour.sd_blackbody``), 360-830 nm at 1 nm.

    Parameters
    ----------
    temperature_K : float
        Temperature, K; finite and > 0 (and warm enough to emit in the visible).

    Returns
    -------
    Spectrum
        Relative SPD normalised to 100 at 560 nm (the CIE convention for relative SPDs); name
        ``"blackbody <T> K"``.

    Raises
    ------
    InputError
        Non-numeric, non-finite or non-positive temperature, or one so low that the visible
        spectrum underflows to zero.
    """
    where = f"blackbody {temperature_K!r} K"
    try:
        t = float(temperature_K)
    except (TypeError, ValueError):
        raise InputError(where, "temperature is not a number") from None
    if not math.isfinite(t) or t <= 0:
        raise InputError(where, "blackbody temperature must be finite and > 0 K")
    shape = colour.SpectralShape(360, 830, 1)
    with np.errstate(over="ignore", under="ignore"):
        sd = colour.sd_blackbody(t, shape)
    wl = np.array(sd.wavelengths, dtype=np.float64)
    val = np.array(sd.values, dtype=np.float64)
    ref = val[np.searchsorted(wl, 560.0)]
    if not (np.all(np.isfinite(val)) and ref > 0 and np.isfinite(ref)):
        raise InputError(where, "blackbody temperature too low (or too high) to give a usable "
                                "visible spectrum")
    return Spectrum(wl, val * (100.0 / ref), name=f"blackbody {t:g} K")


def d65() -> Spectrum:
    """CIE standard illuminant D65 (the UsdLux default light colour)."""
    return named_illuminant("D65")


def _rgb3(rgb: Sequence[float], where: str) -> np.ndarray:
    try:
        a = np.asarray(rgb, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(where, f"colour {rgb!r} is not three numbers") from None
    if a.shape != (3,):
        raise InputError(where, f"colour must be three numbers (r, g, b), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(where, f"colour {tuple(a)} contains non-finite values")
    return a


def _uplift(rgb: np.ndarray) -> np.ndarray:
    """Mallett-Yuksel 2019 reflectance (81,) for linear sRGB in [0, 1]; grey -> exactly flat."""
    if rgb[0] == rgb[1] == rgb[2]:
        return np.full(N_SAMPLES, rgb[0])
    sd = RGB_to_sd_Mallett2019(rgb)
    vals = _sample_at(sd.wavelengths, sd.values, REFERENCE_WAVELENGTHS_NM)
    return np.clip(vals, 0.0, 1.0)


def reflectance_from_rgb(rgb: Sequence[float]) -> Spectrum:
    """Smooth reflectance spectrum for a linear-sRGB ``diffuseColor`` (Mallett & Yuksel 2019).

    Uses ``colour.recovery.RGB_to_sd_Mallett2019`` (a convex combination of three sRGB basis
    spectra, so the result is a physically valid reflectance whose sRGB under D65 reproduces the
    input).

    Parameters
    ----------
    rgb : sequence of 3 float
        Linear (not gamma-encoded) sRGB / Rec. 709 components, each in [0, 1].

    Returns
    -------
    Spectrum
        Reflectance on the reference grid, clipped to [0, 1].  A grey input (r == g == b)
        returns an exactly flat spectrum of that value.

    Raises
    ------
    InputError
        Not three finite numbers, or a component outside [0, 1].
    """
    where = f"diffuseColor {rgb!r}"
    a = _rgb3(rgb, where)
    if np.any(a < 0) or np.any(a > 1):
        raise InputError(where, "linear sRGB reflectance components must lie in [0, 1]")
    return Spectrum(REFERENCE_WAVELENGTHS_NM.copy(), _uplift(a),
                    name=f"reflectance from linear sRGB ({a[0]:g}, {a[1]:g}, {a[2]:g})")


def rgb_reflectance_basis() -> np.ndarray:
    """The three spectra (3, 81) :func:`reflectance_from_rgb` combines: for linear sRGB ``c`` in
    [0, 1]^3 its result is ``c @ basis`` (Mallett-Yuksel 2019 is linear in RGB; grey inputs are
    made exactly flat there, here within 1e-5)."""
    return np.stack([_uplift(np.eye(3)[i]) for i in range(3)])


def rgb_to_reflectance_81(rgb: np.ndarray) -> np.ndarray:
    """Reflectance spectra (N, 81) of linear-sRGB colours (N, 3) in [0, 1], as
    :func:`reflectance_from_rgb` gives them (grey rows exactly flat), vectorised."""
    c = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    out = np.clip(c @ rgb_reflectance_basis(), 0.0, 1.0)
    grey = (c[:, 0] == c[:, 1]) & (c[:, 1] == c[:, 2])
    out[grey] = c[grey, :1]
    return out


def band_reflectance_rgb(rgb: np.ndarray, weighting: np.ndarray, bands: "BandSet") -> np.ndarray:
    """Band reflectances (N, K) of linear-sRGB colours (N, 3): :func:`band_reflectance` of
    :func:`rgb_to_reflectance_81`, by linearity ``rgb @ band_reflectance(basis)`` (grey rows
    exactly their value in every band, as grey materials)."""
    c = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    out = np.clip(c @ band_reflectance(rgb_reflectance_basis(), weighting, bands), 0.0, 1.0)
    grey = (c[:, 0] == c[:, 1]) & (c[:, 1] == c[:, 2])
    out[grey] = c[grey, :1]
    return out


def tint(spectrum: Spectrum, rgb: Sequence[float]) -> Spectrum:
    """Apply a UsdLux ``inputs:color`` tint to an SPD.

    The SPD is multiplied by the same smooth spectrum :func:`reflectance_from_rgb` recovers from
    the linear-sRGB colour.  Components above 1 are allowed: the colour is divided by its largest
    component, uplifted, and the spectrum multiplied back by that component.  White
    ``(1, 1, 1)`` returns the values exactly unchanged; any grey ``(g, g, g)`` scales exactly by
    ``g``.  The tint changes the absolute level as well as the shape; callers that then
    normalise the SPD to the luminaire's lumens discard the level.

    Parameters
    ----------
    spectrum : Spectrum
        SPD on any sampling (the tint is interpolated onto its wavelengths, end values held).
    rgb : sequence of 3 float
        Linear sRGB colour, components >= 0.

    Returns
    -------
    Spectrum
        On ``spectrum.wavelengths_nm``.

    Raises
    ------
    InputError
        Invalid colour (``where`` names the spectrum), or invalid spectrum.
    """
    where = spectrum.name or "<unnamed spectrum>"
    a = _rgb3(rgb, where)
    if np.any(a < 0):
        raise InputError(where, f"light colour {tuple(a)} has negative components")
    to_reference_grid(spectrum)  # validation only
    wl = np.asarray(spectrum.wavelengths_nm, dtype=np.float64)
    val = np.asarray(spectrum.values, dtype=np.float64)
    name = f"{spectrum.name} tinted ({a[0]:g}, {a[1]:g}, {a[2]:g})"
    if a[0] == a[1] == a[2]:
        return Spectrum(wl.copy(), val * a[0], name=name)
    scale = float(a.max())
    curve = _uplift(a / scale) * scale
    return Spectrum(wl.copy(), val * np.interp(wl, REFERENCE_WAVELENGTHS_NM, curve), name=name)


def luminous_reflectance(reflectance: Spectrum | np.ndarray | float,
                         weighting: np.ndarray | None = None) -> float:
    """Grey (luminous-weighted) equivalent of a reflectance.

    ``sum(rho W V) / sum(W V)`` over the reference grid.

    Parameters
    ----------
    reflectance : Spectrum, ndarray (81,) or float
        A :class:`Spectrum` (resampled with :func:`to_reference_grid`), an array already on the
        reference grid, or a plain number meaning *spectrally flat* -- returned unchanged.  So a
        caller with ``Material(reflectance=g, reflectance_spectrum=None)`` passes ``g``.
    weighting : ndarray (81,), optional
        Weighting SPD ``W`` (see :func:`weighting_spd`); ``None`` means equal-energy (pure V
        weighting).  If ``sum(W V) == 0`` the V-weighted mean is used.

    Returns
    -------
    float
        Dimensionless, in [0, 1] for a valid reflectance.
    """
    if isinstance(reflectance, Spectrum):
        rho = to_reference_grid(reflectance)
    elif np.ndim(reflectance) == 0:
        r = float(reflectance)  # type: ignore[arg-type]
        if not math.isfinite(r):
            raise InputError("reflectance", "reflectance is not finite")
        return r
    else:
        rho = _grid_array(reflectance, "reflectance", nonnegative=False)
    if rho.max() - rho.min() <= 0.0:
        return float(rho[0])
    w_in = None if weighting is None else _grid_array(weighting, "spectral weighting")
    w = _luminous_weights(w_in)
    return float(np.dot(rho, w) / w.sum())


# --------------------------------------------------------------------------------------------
# Bands
# --------------------------------------------------------------------------------------------


@dataclass
class BandSet:
    """A partition of the 81-sample reference grid into K contiguous, non-empty bands.

    Attributes
    ----------
    edges_index : ndarray of int, shape (K + 1,)
        Band k holds samples ``edges_index[k] : edges_index[k + 1]``; ``edges_index[0] == 0``,
        ``edges_index[-1] == 81``, strictly increasing.
    reason : str
        Why this K (for the run report).
    proxy_error : float
        Worst relative inter-reflection proxy error of these bands against K = 81
        (:func:`interreflection_proxy_error`; 0 when one band is exact, NaN when not evaluated):
        the bound on the band-averaging error of the inter-reflected light that ci95 carries.
    """

    edges_index: np.ndarray
    reason: str = ""
    proxy_error: float = float("nan")

    def __post_init__(self) -> None:
        e = np.asarray(self.edges_index, dtype=np.int64).reshape(-1)
        if (e.size < 2 or e[0] != 0 or e[-1] != N_SAMPLES or np.any(np.diff(e) <= 0)):
            raise InputError("BandSet", f"edges_index must increase strictly from 0 to "
                                        f"{N_SAMPLES}, got {e.tolist()}")
        self.edges_index = e

    @property
    def K(self) -> int:
        """Number of bands."""
        return int(self.edges_index.size - 1)

    @property
    def edges_nm(self) -> np.ndarray:
        """Band boundaries, nm, shape (K + 1,): half-way between samples, 377.5 ... 782.5.

        Band k covers ``[edges_nm[k], edges_nm[k + 1])``, i.e. the 5 nm cells of its samples.
        """
        return REFERENCE_WAVELENGTHS_NM[0] - 0.5 * REFERENCE_STEP_NM \
            + REFERENCE_STEP_NM * self.edges_index.astype(np.float64)

    @property
    def sizes(self) -> np.ndarray:
        """Number of reference samples in each band, shape (K,)."""
        return np.diff(self.edges_index)


def _check_K(K: object) -> int:
    try:
        k = int(K)  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise InputError("band count", f"K={K!r} is not an integer") from None
    if k != K or not 1 <= k <= N_SAMPLES:
        raise InputError("band count", f"K={K!r} must be an integer in 1..{N_SAMPLES}")
    return k


def make_bands(K: int, weighting: np.ndarray) -> BandSet:
    """Split the reference grid into K contiguous bands of about equal luminous weight.

    Cuts are placed where the cumulative ``W V`` is nearest to ``j / K`` (j = 1..K-1), then
    nudged so every band holds at least one sample.  K = 81 gives one sample per band, K = 1 one
    band.  If ``sum(W V) == 0`` the split uses V alone.

    Parameters
    ----------
    K : int
        Number of bands, 1..81.
    weighting : ndarray (81,)
        Weighting SPD ``W`` (non-negative, any scale).

    Returns
    -------
    BandSet
    """
    k = _check_K(K)
    w = _luminous_weights(_grid_array(weighting, "spectral weighting"))
    cum = np.cumsum(w) / w.sum()  # cum[i] = weight of samples 0..i
    # candidate cut positions b in 1..80 (band boundary after sample b-1): weight below = cum[b-1]
    cuts = np.empty(k + 1, dtype=np.int64)
    cuts[0], cuts[k] = 0, N_SAMPLES
    below = cum[:-1]  # weight below cut b = 1..80
    for j in range(1, k):
        cuts[j] = 1 + int(np.argmin(np.abs(below - j / k)))
    for j in range(1, k):  # forward: strictly increasing, room for the bands after
        cuts[j] = min(max(cuts[j], cuts[j - 1] + 1), N_SAMPLES - (k - j))
    for j in range(k - 1, 0, -1):  # backward (only needed if the forward clamp bit)
        cuts[j] = min(cuts[j], cuts[j + 1] - 1)
    return BandSet(cuts, reason=f"K={k} bands of approximately equal luminous weight (requested)")


def band_flux_fractions(spd: np.ndarray, bands: BandSet) -> np.ndarray:
    """Fraction of a luminaire's lumens emitted into each band.

    ``f_k = sum_k(S V) / sum_all(S V)``.

    Parameters
    ----------
    spd : ndarray (81,)
        Luminaire SPD ``S`` on the reference grid (non-negative, any scale).
    bands : BandSet

    Returns
    -------
    ndarray (K,)
        Dimensionless, non-negative, summing to 1.

    Raises
    ------
    InputError
        The SPD has no luminous content (``sum(S V) == 0``).
    """
    s = _grid_array(spd, "luminaire SPD")
    per = np.add.reduceat(s * _v(), bands.edges_index[:-1])
    total = per.sum()
    if not total > 0:
        raise InputError("luminaire SPD", "SPD has no power where V(lambda) > 0 (380-780 nm), "
                                          "so it cannot emit lumens")
    return per / total


def band_reflectance(reflectance: np.ndarray, weighting: np.ndarray, bands: BandSet
                     ) -> np.ndarray:
    """Luminous-weighted band reflectances ``rho_k = sum_k(rho W V) / sum_k(W V)``.

    Bands with ``sum_k(W V) == 0`` fall back to the ``W``-weighted, then unweighted mean.  A
    one-sample band returns that sample exactly and a flat reflectance returns its value exactly.

    Parameters
    ----------
    reflectance : ndarray (..., 81)
        Reflectance(s) on the reference grid, in [0, 1].
    weighting : ndarray (81,)
        Weighting SPD ``W``.
    bands : BandSet

    Returns
    -------
    ndarray (..., K)
        Dimensionless.
    """
    rho = _grid_array(reflectance, "reflectance", nonnegative=False, allow_batch=True)
    w = _grid_array(weighting, "spectral weighting")
    out = _weighted_band_mean(rho, w, bands)
    single = bands.sizes == 1
    if np.any(single):
        out[..., single] = rho[..., bands.edges_index[:-1][single]]
    flat = (rho.max(axis=-1) - rho.min(axis=-1)) <= 0.0
    if np.any(flat):
        out[flat] = rho[flat][..., :1]
    return out


def band_xyz_per_lux(weighting: np.ndarray, bands: BandSet) -> np.ndarray:
    """CIE 1931 XYZ carried by one lux of each band.

    ``(sum_k(W xbar) / sum_k(W ybar), 1, sum_k(W zbar) / sum_k(W ybar))``; sensor
    ``XYZ = sum_k E_k * xyz[k]`` with ``E_k`` in lux gives Y in lux.  Bands with
    ``sum_k(W ybar) == 0`` use unweighted sums of the CMFs instead.

    Parameters
    ----------
    weighting : ndarray (81,)
        Weighting SPD ``W``.
    bands : BandSet

    Returns
    -------
    ndarray (K, 3)
        XYZ per lux (Y column exactly 1).
    """
    w = _grid_array(weighting, "spectral weighting")
    cmf = _cmfs()
    starts = bands.edges_index[:-1]
    num = np.add.reduceat(cmf * w[:, None], starts, axis=0)
    num_u = np.add.reduceat(cmf, starts, axis=0)
    use = num[:, 1] > 0
    num = np.where(use[:, None], num, num_u)
    y = num[:, 1]
    out = np.zeros((bands.K, 3))
    ok = y > 0
    out[ok, 0] = num[ok, 0] / y[ok]
    out[ok, 2] = num[ok, 2] / y[ok]
    out[:, 1] = 1.0
    return out


def _proxy(rho_a: np.ndarray, rho_b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Inter-reflection proxy: sum_k w_k [rho_a,k + rho_a,k rho_b,k / (1 - rho_a,k rho_b,k)].

    ``rho_a`` (K,) against ``rho_b`` (M, K), ``w`` (K,) summing to 1 -> (M,).
    """
    p = np.minimum(rho_a[None, :] * rho_b, _MAX_PRODUCT)
    return (w[None, :] * (rho_a[None, :] + p / (1.0 - p))).sum(axis=1)


def _distinct_reflectances(reflectances: Sequence[np.ndarray]) -> np.ndarray:
    rows = []
    for i, r in enumerate(reflectances):
        a = _grid_array(r, f"reflectance #{i}", nonnegative=False)
        _check_reflectance(a, f"reflectance #{i}")
        rows.append(a)
    if not rows:
        return np.zeros((0, N_SAMPLES))
    return np.unique(np.stack(rows), axis=0)


def _proxy_error(R: np.ndarray, w81: np.ndarray, W: np.ndarray, bands: BandSet) -> float:
    """Worst relative proxy error of ``bands`` versus per-sample, over all ordered pairs."""
    if R.shape[0] == 0:
        return 0.0
    w81n = w81 / w81.sum()
    wk = np.add.reduceat(w81n, bands.edges_index[:-1])
    RK = band_reflectance(R, W, bands)
    worst = 0.0
    for a in range(R.shape[0]):
        ref = _proxy(R[a], R, w81n)
        got = _proxy(RK[a], RK, wk)
        diff = np.abs(got - ref)
        rel = np.where(ref > 0, diff / np.where(ref > 0, ref, 1.0), diff)
        worst = max(worst, float(rel.max()))
    return worst


def interreflection_proxy_error(reflectances: Sequence[np.ndarray], weighting: np.ndarray,
                                bands: BandSet) -> float:
    """Worst relative change of the inter-reflection proxy between ``bands`` and K = 81.

    For each ordered pair of materials (a, b) -- including a == b, i.e. each material alone --
    the proxy is ``P = sum_k w_k [rho_a,k + rho_a,k rho_b,k / (1 - rho_a,k rho_b,k)]`` with
    ``w_k`` the band's share of ``sum(W V)`` and ``rho_k`` from :func:`band_reflectance`; the
    reference is the same sum over the 81 samples.  (The single-bounce term is exact for any
    band set because the band reflectance is luminous-weighted; the error comes from the
    multiple-bounce term.)  ``rho_a rho_b`` is capped at ``1 - 1e-9``.

    Parameters
    ----------
    reflectances : list of ndarray (81,)
        Material reflectances on the reference grid, in [0, 1].
    weighting : ndarray (81,)
        Weighting SPD ``W``.
    bands : BandSet

    Returns
    -------
    float
        ``max |P_bands - P_81| / P_81`` (absolute difference where ``P_81 == 0``).
    """
    W = _grid_array(weighting, "spectral weighting")
    return _proxy_error(_distinct_reflectances(reflectances), _luminous_weights(W), W, bands)


def choose_bands(reflectances: Sequence[np.ndarray], weighting: np.ndarray, tolerance: float,
                 max_K: int = 81) -> BandSet:
    """The smallest band count whose inter-reflection proxy is within ``tolerance`` of K = 81.

    Tries K in :data:`CANDIDATE_K` (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 81; those <= ``max_K``,
    plus ``max_K`` itself) with :func:`make_bands`, and returns the first whose
    :func:`interreflection_proxy_error` is <= ``tolerance``.  If none qualifies, ``max_K`` is
    returned and the reason says the tolerance was not met.  If every reflectance is flat
    (max - min <= 1e-12) -- or there are none -- K = 1 is returned: one band is exact.

    Parameters
    ----------
    reflectances : list of ndarray (81,)
        Every distinct material reflectance in the scene, on the reference grid, in [0, 1].
    weighting : ndarray (81,)
        Weighting SPD ``W`` (:func:`weighting_spd`).
    tolerance : float
        Relative tolerance (e.g. 0.005 for 0.5 %), >= 0.
    max_K : int
        Largest K allowed, 1..81.

    Returns
    -------
    BandSet
        ``reason`` states K, the tolerance and the worst proxy error.
    """
    W = _grid_array(weighting, "spectral weighting")
    try:
        tol = float(tolerance)
    except (TypeError, ValueError):
        raise InputError("band tolerance", f"{tolerance!r} is not a number") from None
    if not math.isfinite(tol) or tol < 0:
        raise InputError("band tolerance", f"tolerance {tolerance!r} must be finite and >= 0")
    kmax = _check_K(max_K)
    R = _distinct_reflectances(reflectances)
    if R.shape[0] == 0 or np.all(R.max(axis=1) - R.min(axis=1) <= _FLAT_ATOL):
        return BandSet(np.array([0, N_SAMPLES]),
                       reason="all reflectances spectrally flat: one band is exact", proxy_error=0.0)
    w81 = _luminous_weights(W)
    candidates = [k for k in CANDIDATE_K if k <= kmax]
    if kmax not in candidates:
        candidates.append(kmax)
    n = R.shape[0]
    err = math.inf
    bands = None
    for k in candidates:
        bands = make_bands(k, W)
        err = _proxy_error(R, w81, W, bands)
        bands.proxy_error = err
        if err <= tol:
            bands.reason = (f"K={bands.K}: worst inter-reflection proxy error {err:.3g} <= "
                            f"tolerance {tol:g} (relative, vs K=81, over {n} distinct "
                            f"reflectances and all {n * n} ordered pairs)")
            return bands
    assert bands is not None
    bands.reason = (f"K={bands.K} (max_K): tolerance {tol:g} not met; worst inter-reflection "
                    f"proxy error {err:.3g} (relative, vs K=81, over {n} distinct reflectances)")
    return bands


# --------------------------------------------------------------------------------------------
# Photometric calibration
# --------------------------------------------------------------------------------------------


def radiant_spectrum_W_per_nm(flux_lm: float, spd: np.ndarray) -> np.ndarray:
    """Spectral radiant flux of a luminaire of given lumens and relative SPD.

    ``Phi_e(lambda) = Phi_v S(lambda) / (K_m sum(S V) * 5 nm)`` -- the rectangle-sum integral on
    the 5 nm grid, so ``K_m * sum(Phi_e V) * 5 nm == Phi_v``.

    Parameters
    ----------
    flux_lm : float
        Luminous flux ``Phi_v``, lm, finite, >= 0.
    spd : ndarray (81,)
        Relative SPD ``S`` on the reference grid (non-negative, any scale).

    Returns
    -------
    ndarray (81,)
        W/nm at each reference wavelength.

    Raises
    ------
    InputError
        Invalid flux, or an SPD with no luminous content.
    """
    try:
        f = float(flux_lm)
    except (TypeError, ValueError):
        raise InputError("luminous flux", f"{flux_lm!r} is not a number") from None
    if not math.isfinite(f) or f < 0:
        raise InputError("luminous flux", f"flux {flux_lm!r} lm must be finite and >= 0")
    s = _grid_array(spd, "luminaire SPD")
    lum = K_M * float(np.dot(s, _v())) * REFERENCE_STEP_NM
    if not lum > 0:
        raise InputError("luminaire SPD", "SPD has no power where V(lambda) > 0 (380-780 nm), "
                                          "so it cannot be scaled to lumens")
    return s * (f / lum)


def weighting_spd(fluxes_lm: Sequence[float], spds: Sequence[np.ndarray]) -> np.ndarray:
    """The scene's weighting SPD ``W``: sum over luminaires of their spectral radiant flux.

    ``W = sum_i radiant_spectrum_W_per_nm(Phi_i, S_i)`` -- each SPD normalised to 1 lm and
    weighted by its lumens.  An empty scene gives equal-energy ``W = 1`` (pure V weighting).

    Parameters
    ----------
    fluxes_lm : sequence of float
        Luminous flux of each luminaire, lm.
    spds : sequence of ndarray (81,)
        Relative SPD of each luminaire on the reference grid.

    Returns
    -------
    ndarray (81,)
        W/nm.
    """
    if len(fluxes_lm) != len(spds):
        raise InputError("spectral weighting", f"{len(fluxes_lm)} fluxes for {len(spds)} SPDs")
    if len(spds) == 0:
        return np.ones(N_SAMPLES)
    return np.sum([radiant_spectrum_W_per_nm(f, s) for f, s in zip(fluxes_lm, spds)], axis=0)


def illuminance_from_irradiance(E_e_W_m2_nm: np.ndarray) -> np.ndarray:
    """Illuminance from spectral irradiance: ``K_m * sum(E_e V) * 5 nm``.

    Parameters
    ----------
    E_e_W_m2_nm : ndarray (..., 81)
        Spectral irradiance, W m^-2 nm^-1, on the reference grid.

    Returns
    -------
    ndarray (...)
        Illuminance, lux (a 0-d array for a single spectrum).
    """
    e = _grid_array(E_e_W_m2_nm, "spectral irradiance", nonnegative=False, allow_batch=True)
    return K_M * (e @ _v()) * REFERENCE_STEP_NM


#: Decimals kept in a CCT (K): far below its meaning (~1 K), above colour-science's run-to-run jitter.
CCT_DECIMALS = 6


def chromaticity(XYZ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CIE 1931 xy chromaticity and correlated colour temperature (Ohno 2013).

    Parameters
    ----------
    XYZ : ndarray (..., 3)
        Tristimulus values (any scale, e.g. lux for Y).

    Returns
    -------
    xy : ndarray (..., 2)
    cct_K : ndarray (...)
        CCT, K, rounded to ``CCT_DECIMALS`` (1e-6 K), by ``colour.temperature.XYZ_to_CCT_Ohno2013`` (CIE 1931 2 degree observer).
        Where ``X + Y + Z == 0`` (an unlit sensor) or XYZ is non-finite, xy and CCT are NaN --
        callers write ``null``.  CCT is only meaningful near the Planckian locus (|Duv| small).
    """
    a = np.asarray(XYZ, dtype=np.float64)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise InputError("XYZ", f"expected shape (..., 3), got {a.shape}")
    s = a.sum(axis=-1)
    ok = np.isfinite(s) & (s != 0) & np.all(np.isfinite(a), axis=-1)
    xy = np.full(a.shape[:-1] + (2,), np.nan)
    cct = np.full(a.shape[:-1], np.nan)
    if np.any(ok):
        good = a[ok]
        xy[ok] = good[:, :2] / good.sum(axis=1, keepdims=True)
        # Ohno's table search is refined from a table colour-science caches per process, so the
        # last ~1e-12 K depend on what was computed before; rounded to CCT_DECIMALS the value depends
        # only on XYZ (a batch on a cluster gives the serial run's bytes)
        # colour-science searches its Planckian table one chromaticity at a time (~0.1 ms each): each
        # distinct chromaticity (xy to 1e-14, far below CCT_DECIMALS) is computed once -- a scene of
        # one spectrum and grey surfaces has a single one for all its sensors
        key = np.round(xy[ok], 14)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        cct_u = np.round(np.asarray(XYZ_to_CCT_Ohno2013(good[first])).reshape(-1, 2)[:, 0], CCT_DECIMALS)
        cct[ok] = cct_u[inverse.reshape(-1)]
    return xy, cct


# --------------------------------------------------------------------------- bands of a scene
class SpectralSetup:
    """Bands, per-band reflectances and per-luminaire band fractions for one scene.

    Made by :func:`spectral_setup`.

    Attributes
    ----------
    bands : BandSet
    material_rho : ndarray (n_materials, K)
        Luminous-weighted band reflectances.
    luminaire_fractions : ndarray (n_luminaires, K)
        Share of each luminaire's lumens in each band.
    band_xyz_per_lux : ndarray (K, 3)
        CIE XYZ per lux of reflected light in each band.
    luminaire_xyz_per_lux : ndarray (n_luminaires, 3)
        CIE XYZ per lux of each luminaire's direct light.
    """

    def __init__(self, bands, material_rho, luminaire_fractions, band_xyz, lum_xyz):
        self.bands = bands
        self.material_rho = material_rho
        self.luminaire_fractions = luminaire_fractions
        self.band_xyz_per_lux = band_xyz
        self.luminaire_xyz_per_lux = lum_xyz

    @property
    def K(self) -> int:
        return self.bands.K


def _luminaire_spd(lum: "Luminaire") -> np.ndarray:
    """A luminaire's relative SPD on the reference grid (CIE D65 when it has none)."""
    return to_reference_grid(lum.spectrum if lum.spectrum is not None else d65())


def spectral_setup(scene: "Scene", tolerance: float, bands: int | None = None, return_inputs: bool = False,
                   extra_reflectances: np.ndarray | None = None
                   ) -> "SpectralSetup | tuple[SpectralSetup, np.ndarray, np.ndarray]":
    """Choose the computation bands for a scene ("model only what the scene requires").

    Parameters
    ----------
    scene : Scene
    tolerance : float
        Largest relative change of the inter-reflection proxy band-averaging may cause.
    bands : int, optional
        Force this many bands (``--bands``).
    return_inputs : bool
        Also return the weighting SPD W (81,) and the materials' reflectances (n_materials, 81).
    extra_reflectances : ndarray (M, 81), optional
        More reflectances the band choice must represent (textured patches' colours,
        :mod:`luxsim.patch_textures`); they get no row in ``material_rho``.

    Returns
    -------
    SpectralSetup, or (SpectralSetup, W, reflectances) with ``return_inputs``.

    Raises
    ------
    InputError
        ``bands`` outside [1, 81].
    """
    spds = [_luminaire_spd(l) for l in scene.luminaires]
    W = weighting_spd([l.flux_lm for l in scene.luminaires], spds)
    refl = [to_reference_grid(m.reflectance_spectrum) if m.reflectance_spectrum is not None
            else np.full(N_SAMPLES, m.reflectance) for m in scene.materials]
    choose = refl + ([np.asarray(r, dtype=np.float64) for r in extra_reflectances]
                     if extra_reflectances is not None else [])
    if bands is not None:
        if not 1 <= int(bands) <= N_SAMPLES:
            raise InputError("--bands", f"must be between 1 and {N_SAMPLES}, got {bands}")
        bs = make_bands(int(bands), W)
        bs.reason = f"K = {bs.K} set by the user (--bands)"
        bs.proxy_error = interreflection_proxy_error(choose, W, bs) if choose else 0.0
    else:
        bs = choose_bands(choose, W, tolerance)
    rho = np.array([band_reflectance(r, W, bs) for r in refl]).reshape(len(refl), bs.K)
    # grey materials are exactly their stated value in every band
    for i, m in enumerate(scene.materials):
        if m.reflectance_spectrum is None:
            rho[i] = m.reflectance
    frac = np.array([band_flux_fractions(s, bs) for s in spds]).reshape(len(spds), bs.K)
    xyz_b = band_xyz_per_lux(W, bs)
    one = make_bands(1, W)
    xyz_l = np.array([band_xyz_per_lux(s, one)[0] for s in spds]).reshape(len(spds), 3)
    setup = SpectralSetup(bs, rho, frac, xyz_b, xyz_l)
    if return_inputs:
        return setup, W, np.asarray(refl, dtype=np.float64).reshape(len(refl), N_SAMPLES)
    return setup
