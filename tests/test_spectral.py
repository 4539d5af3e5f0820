"""Tests of luxsim.spectral against published CIE values and colour-science's own references."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    import colour

from luxsim import spectral as sp
from luxsim.errors import InputError
from luxsim.scene import Spectrum

WL = sp.REFERENCE_WAVELENGTHS_NM


def planck_xy(T: float) -> np.ndarray:
    """colour-science's Planckian locus chromaticity (full 360-830 nm CMF integration)."""
    return np.asarray(colour.UCS_uv_to_xy(colour.temperature.CCT_to_uv_Planck1900(T)))


def spd81(spectrum: Spectrum) -> np.ndarray:
    return sp.to_reference_grid(spectrum)


def xy_of(spd: np.ndarray) -> np.ndarray:
    XYZ = spd @ colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"][WL]
    return XYZ[:2] / XYZ.sum()


# ------------------------------------------------------------------ CIE tables


def test_grid_and_constants():
    assert WL.shape == (81,) and WL[0] == 380.0 and WL[-1] == 780.0
    assert np.all(np.diff(WL) == 5.0)
    assert sp.K_M == 683.002


def test_photopic_v_published_values():
    v = sp.photopic_v()
    assert v.shape == (81,)
    assert abs(v[WL == 555][0] - 1.0) < 1e-4
    assert WL[np.argmax(v)] == 555.0
    # CIE 1924 table: V(500) = 0.323, V(600) = 0.631, V(650) = 0.107
    assert v[WL == 500][0] == pytest.approx(0.323, abs=1e-6)
    assert v[WL == 600][0] == pytest.approx(0.631, abs=1e-6)
    assert v[WL == 650][0] == pytest.approx(0.107, abs=1e-6)
    v[0] = 99.0  # a copy: mutation must not leak
    assert sp.photopic_v()[0] != 99.0


def test_cmfs_published_values():
    c = sp.cmfs_xyz()
    assert c.shape == (81, 3)
    # CIE 1931 2 deg at 600 nm: 1.0622, 0.631, 0.0008; at 450 nm: 0.3362, 0.038, 1.77211
    np.testing.assert_allclose(c[WL == 600][0], [1.0622, 0.631, 0.0008], atol=1e-6)
    np.testing.assert_allclose(c[WL == 450][0], [0.3362, 0.038, 1.77211], atol=1e-6)
    np.testing.assert_array_equal(c[:, 1], sp.photopic_v())


# ------------------------------------------------------------------ calibration


@pytest.mark.parametrize("spectrum", [sp.blackbody(2700), sp.d65(), sp.named_illuminant("FL2"),
                                      sp.named_illuminant("LED-B3")])
@pytest.mark.parametrize("flux", [1.0, 1234.5, 1e-3])
def test_km_round_trip(spectrum, flux):
    phi_e = sp.radiant_spectrum_W_per_nm(flux, spd81(spectrum))
    assert phi_e.shape == (81,)
    back = sp.illuminance_from_irradiance(phi_e)
    assert abs(back - flux) <= 1e-12 * flux
    # closed form with the documented rectangle rule
    assert sp.K_M * np.sum(phi_e * sp.photopic_v()) * 5.0 == pytest.approx(flux, rel=1e-12)


def test_km_definition_monochromatic_555():
    # 1 W of 555 nm radiation is 683.002 lm (V(555) = 1); on the grid: Phi_e[555] * 5 nm = 1 W
    s = np.zeros(81)
    s[WL == 555] = 3.0
    phi_e = sp.radiant_spectrum_W_per_nm(683.002, s)
    assert phi_e[WL == 555][0] * 5.0 == pytest.approx(1.0, rel=1e-12)
    assert np.count_nonzero(phi_e) == 1


def test_illuminance_batch_shape():
    e = np.ones((4, 5, 81))
    lux = sp.illuminance_from_irradiance(e)
    assert lux.shape == (4, 5)
    np.testing.assert_allclose(lux, 683.002 * 5.0 * sp.photopic_v().sum())


def test_radiant_spectrum_errors():
    with pytest.raises(InputError):
        sp.radiant_spectrum_W_per_nm(100.0, np.zeros(81))
    with pytest.raises(InputError):
        sp.radiant_spectrum_W_per_nm(-1.0, np.ones(81))
    with pytest.raises(InputError):
        sp.radiant_spectrum_W_per_nm(1.0, np.ones(80))
    with pytest.raises(InputError):
        sp.radiant_spectrum_W_per_nm(1.0, np.full(81, np.nan))


def test_weighting_spd_is_flux_weighted_sum():
    a, b = spd81(sp.blackbody(2700)), spd81(sp.d65())
    W = sp.weighting_spd([100.0, 300.0], [a, b])
    assert sp.illuminance_from_irradiance(W) == pytest.approx(400.0, rel=1e-12)
    np.testing.assert_allclose(W, sp.radiant_spectrum_W_per_nm(100, a)
                               + sp.radiant_spectrum_W_per_nm(300, b), rtol=1e-14)


# ------------------------------------------------------------------ acceptance: Planckian CCT


@pytest.mark.parametrize("T", [2700.0, 4000.0, 6500.0])
@pytest.mark.parametrize("K", [1, 81])
def test_planckian_sensor_cct_and_xy(T, K):
    """Sensor lit by a Planckian through flat surfaces: CCT within 20 K, xy within 0.001."""
    S = spd81(sp.blackbody(T))
    W = sp.weighting_spd([1000.0], [S])
    bands = sp.make_bands(K, W)
    E_direct = 250.0 * sp.band_flux_fractions(S, bands)  # lux per band
    rho = sp.band_reflectance(np.full(81, 0.6), W, bands)  # flat white-ish wall
    E = E_direct + E_direct * rho  # direct + one reflection
    XYZ = E @ sp.band_xyz_per_lux(W, bands)
    assert XYZ[1] == pytest.approx(250.0 * 1.6, rel=1e-12)
    xy, cct = sp.chromaticity(XYZ)
    assert abs(cct - T) < 20.0
    np.testing.assert_allclose(xy, planck_xy(T), atol=1e-3)
    # also agrees with colour's own Ohno 2013 CCT of the exact Planckian chromaticity
    ref_cct = colour.temperature.XYZ_to_CCT_Ohno2013(colour.xy_to_XYZ(planck_xy(T)))[0]
    assert abs(cct - ref_cct) < 20.0


def test_d65_illuminant_a_and_f2_published_chromaticity():
    # CIE 15: D65 (0.31271, 0.32902), A (0.44757, 0.40745) at 2856 K, F2 (0.37208, 0.37529)
    np.testing.assert_allclose(xy_of(spd81(sp.d65())), [0.31271, 0.32902], atol=1e-3)
    np.testing.assert_allclose(xy_of(spd81(sp.named_illuminant("a"))), [0.44757, 0.40745],
                               atol=1e-3)
    np.testing.assert_allclose(xy_of(spd81(sp.named_illuminant("fl2"))), [0.37208, 0.37529],
                               atol=1e-3)
    np.testing.assert_allclose(xy_of(spd81(sp.d65())),
                               colour.temperature.CCT_to_xy_CIE_D(6500 * 1.4388 / 1.4380),
                               atol=1e-3)
    xyz_a = spd81(sp.named_illuminant("A")) @ sp.cmfs_xyz()
    assert abs(sp.chromaticity(xyz_a)[1] - 2856.0) < 20.0


def test_chromaticity_zero_and_vectorised():
    XYZ = np.zeros((2, 3, 3))
    XYZ[0, 1] = [0.95047, 1.0, 1.08883]
    xy, cct = sp.chromaticity(XYZ)
    assert xy.shape == (2, 3, 2) and cct.shape == (2, 3)
    assert np.all(np.isnan(xy[1])) and np.all(np.isnan(cct[1]))
    assert np.isnan(cct[0, 0]) and np.isnan(xy[0, 0]).all()
    np.testing.assert_allclose(xy[0, 1], [0.3127, 0.3290], atol=2e-4)
    assert abs(cct[0, 1] - 6504.0) < 20.0


# ------------------------------------------------------------------ spectra


def test_named_illuminants_exist_and_case_insensitive():
    for name in ["LED-B3", "led-b3", "FL2", "fl2", "D65", "A", "LED-RGB1", "LED-V2", "FL12"]:
        s = sp.named_illuminant(name)
        assert s.name.casefold() == name.casefold()
        assert s.values.shape == s.wavelengths_nm.shape and s.values.size > 10
        assert sp.to_reference_grid(s).max() > 0


def test_named_illuminant_unknown():
    with pytest.raises(InputError) as ei:
        sp.named_illuminant("D66")
    assert ei.value.where == "D66"
    assert "D65" in ei.value.what and "LED-B3" in ei.value.what


@pytest.mark.parametrize("bad", [0.0, -100.0, float("nan"), float("inf"), "hot", 1.0])
def test_blackbody_invalid(bad):
    with pytest.raises(InputError):
        sp.blackbody(bad)


def test_blackbody_shape_is_planck():
    # closed form ratio of Planck's law between 500 and 700 nm at 3000 K
    s = sp.blackbody(3000.0)
    c2 = 1.4388e-2

    def planck(lam_nm):
        lam = lam_nm * 1e-9
        return lam ** -5 / np.expm1(c2 / (lam * 3000.0))

    r = sp.to_reference_grid(s)
    assert r[WL == 500][0] / r[WL == 700][0] == pytest.approx(planck(500) / planck(700),
                                                             rel=1e-6)
    assert s.name == "blackbody 3000 K"


def test_to_reference_grid_linear_and_end_hold():
    s = Spectrum(np.array([400.0, 500.0, 700.0]), np.array([1.0, 3.0, 2.0]), name="m")
    r = sp.to_reference_grid(s)
    assert np.all(r[WL <= 400] == 1.0)  # held below
    assert np.all(r[WL >= 700] == 2.0)  # held above
    assert r[WL == 450][0] == pytest.approx(2.0)
    assert r[WL == 600][0] == pytest.approx(2.5)
    assert r[WL == 500][0] == 3.0
    one = sp.to_reference_grid(Spectrum(np.array([550.0]), np.array([0.4]), "one"))
    assert np.all(one == 0.4)


@pytest.mark.parametrize("wl,val", [
    ([500.0, 400.0], [1.0, 1.0]),
    ([400.0, 400.0], [1.0, 1.0]),
    ([400.0, 500.0], [1.0, np.nan]),
    ([400.0, np.inf], [1.0, 1.0]),
    ([400.0, 500.0, 600.0], [1.0, 1.0]),
    ([], []),
])
def test_to_reference_grid_errors(wl, val):
    with pytest.raises(InputError) as ei:
        sp.to_reference_grid(Spectrum(np.array(wl), np.array(val), name="/World/Mat"))
    assert ei.value.where == "/World/Mat"


def srgb_under_d65(reflectance: np.ndarray) -> np.ndarray:
    d = spd81(sp.d65())
    cmf = sp.cmfs_xyz()
    XYZ = (reflectance * d) @ cmf / (d @ cmf[:, 1])
    return np.asarray(colour.XYZ_to_sRGB(XYZ, apply_cctf_encoding=False))


@pytest.mark.parametrize("g", [0.0, 0.18, 0.5, 0.8, 1.0])
def test_reflectance_from_rgb_grey_exactly_flat(g):
    r = sp.reflectance_from_rgb((g, g, g))
    np.testing.assert_array_equal(r.wavelengths_nm, WL)
    assert np.all(r.values == g)


@pytest.mark.parametrize("rgb", [(0.8, 0.05, 0.05), (0.05, 0.6, 0.1), (0.1, 0.2, 0.9),
                                 (1.0, 0.0, 0.0), (0.5, 0.4, 0.3)])
def test_reflectance_from_rgb_valid_and_round_trips(rgb):
    r = sp.reflectance_from_rgb(rgb).values
    assert r.shape == (81,)
    assert r.min() >= 0.0 and r.max() <= 1.0
    np.testing.assert_allclose(srgb_under_d65(r), rgb, atol=0.02)


def test_reflectance_from_rgb_red_is_red():
    r = sp.reflectance_from_rgb((0.8, 0.05, 0.05)).values
    green = (WL >= 480) & (WL <= 560)
    assert r[WL >= 620].mean() > 5 * r[green].mean()


@pytest.mark.parametrize("bad", [(1.2, 0.5, 0.5), (-0.1, 0.5, 0.5), (0.5, 0.5), (np.nan, 0, 0),
                                 "red"])
def test_reflectance_from_rgb_errors(bad):
    with pytest.raises(InputError):
        sp.reflectance_from_rgb(bad)


def test_tint():
    d = sp.d65()
    same = sp.tint(d, (1.0, 1.0, 1.0))
    np.testing.assert_array_equal(same.values, d.values)
    np.testing.assert_array_equal(same.wavelengths_nm, d.wavelengths_nm)
    half = sp.tint(d, (0.5, 0.5, 0.5))
    np.testing.assert_array_equal(half.values, d.values * 0.5)
    red = sp.tint(d, (1.0, 0.1, 0.1))
    ratio = sp.to_reference_grid(red) / sp.to_reference_grid(d)
    assert np.all(ratio >= 0) and np.all(ratio <= 1)
    assert ratio[WL == 650][0] > 5 * ratio[WL == 450][0]
    np.testing.assert_allclose(ratio, sp.reflectance_from_rgb((1.0, 0.1, 0.1)).values,
                               rtol=1e-9)
    bright = sp.tint(d, (2.0, 0.2, 0.2))  # over-unity colours scale
    np.testing.assert_allclose(bright.values, 2.0 * red.values, rtol=1e-12)
    with pytest.raises(InputError):
        sp.tint(d, (-1.0, 0.0, 0.0))


def test_luminous_reflectance():
    assert sp.luminous_reflectance(0.37) == 0.37
    v = sp.photopic_v()
    step = np.where(WL < 600, 0.05, 0.7)
    expect = np.sum(step * v) / np.sum(v)
    assert sp.luminous_reflectance(step) == pytest.approx(expect, rel=1e-14)
    W = spd81(sp.blackbody(2700))
    expect_w = np.sum(step * v * W) / np.sum(v * W)
    assert sp.luminous_reflectance(Spectrum(WL, step, "step"), W) == pytest.approx(expect_w,
                                                                                  rel=1e-14)
    assert expect_w > expect  # warm light favours the red part
    assert sp.luminous_reflectance(np.full(81, 0.3), W) == 0.3
    assert sp.luminous_reflectance(step, np.zeros(81)) == pytest.approx(expect, rel=1e-14)


# ------------------------------------------------------------------ bands


def test_make_bands_all_K():
    W = spd81(sp.blackbody(4000))
    for K in range(1, 82):
        b = sp.make_bands(K, W)
        e = b.edges_index
        assert b.K == K and e.shape == (K + 1,)
        assert e[0] == 0 and e[-1] == 81 and np.all(np.diff(e) >= 1)
        assert b.edges_nm.shape == (K + 1,)
        assert b.edges_nm[0] == 377.5 and b.edges_nm[-1] == 782.5
        assert b.reason
    np.testing.assert_array_equal(sp.make_bands(81, W).edges_index, np.arange(82))
    np.testing.assert_array_equal(sp.make_bands(1, W).edges_index, [0, 81])


@pytest.mark.parametrize("K", [2, 3, 4, 6])
def test_make_bands_equal_luminous_weight(K):
    W = spd81(sp.d65())
    b = sp.make_bands(K, W)
    wv = W * sp.photopic_v()
    share = np.array([wv[i:j].sum() for i, j in zip(b.edges_index[:-1], b.edges_index[1:])])
    share /= share.sum()
    # a 5 nm sample near 555 nm holds up to ~4 % of the luminous weight
    np.testing.assert_allclose(share, 1.0 / K, atol=0.04)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 81), st.lists(st.floats(0, 1e3), min_size=81, max_size=81))
def test_make_bands_any_weighting(K, w):
    b = sp.make_bands(K, np.array(w))
    assert b.K == K and np.all(np.diff(b.edges_index) >= 1)
    assert b.edges_index[0] == 0 and b.edges_index[-1] == 81


@pytest.mark.parametrize("K", [0, 82, 2.5, -1, "3"])
def test_make_bands_bad_K(K):
    with pytest.raises(InputError):
        sp.make_bands(K, np.ones(81))


def test_band_flux_fractions():
    S = spd81(sp.named_illuminant("LED-B3"))
    for K in (1, 3, 12, 81):
        b = sp.make_bands(K, S)
        f = sp.band_flux_fractions(S, b)
        assert f.shape == (K,) and np.all(f >= 0)
        assert f.sum() == pytest.approx(1.0, abs=1e-14)
    f81 = sp.band_flux_fractions(S, sp.make_bands(81, S))
    sv = S * sp.photopic_v()
    np.testing.assert_allclose(f81, sv / sv.sum(), rtol=1e-13)
    with pytest.raises(InputError):
        sp.band_flux_fractions(np.zeros(81), sp.make_bands(1, S))


def test_band_reflectance_exactness_and_fallback():
    W = spd81(sp.blackbody(2700))
    step = np.where(WL < 600, 0.05, 0.7)
    b81 = sp.make_bands(81, W)
    np.testing.assert_array_equal(sp.band_reflectance(step, W, b81), step)
    b1 = sp.make_bands(1, W)
    assert sp.band_reflectance(step, W, b1)[0] == pytest.approx(
        sp.luminous_reflectance(step, W), rel=1e-14)
    for K in (1, 4, 16):
        np.testing.assert_array_equal(sp.band_reflectance(np.full(81, 0.42), W,
                                                          sp.make_bands(K, W)), 0.42)
    # batch
    both = sp.band_reflectance(np.stack([step, np.full(81, 0.3)]), W, sp.make_bands(4, W))
    assert both.shape == (2, 4) and np.all(both[1] == 0.3)
    # zero weighting below 600 nm: bands there fall back to plain means, never NaN
    Wz = np.where(WL < 600, 0.0, 1.0)
    bands = sp.BandSet(np.array([0, 10, 40, 81]))
    ramp = np.linspace(0.1, 0.9, 81)
    r = sp.band_reflectance(ramp, Wz, bands)
    assert np.all(np.isfinite(r))
    assert r[0] == pytest.approx(ramp[:10].mean()) and r[1] == pytest.approx(ramp[10:40].mean())
    x = sp.band_xyz_per_lux(Wz, bands)
    assert np.all(np.isfinite(x)) and np.all(x[:, 1] == 1.0)


def test_band_xyz_per_lux_consistent_across_K():
    W = spd81(sp.named_illuminant("FL2"))
    total = None
    for K in (1, 2, 6, 81):
        b = sp.make_bands(K, W)
        xyz = sp.band_flux_fractions(W, b) @ sp.band_xyz_per_lux(W, b)
        total = xyz if total is None else total
        np.testing.assert_allclose(xyz, total, rtol=1e-12)
    np.testing.assert_allclose(total[:2] / total.sum(), xy_of(W), atol=1e-12)


def test_bandset_validation():
    for bad in ([0, 40], [1, 81], [0, 40, 40, 81], [0]):
        with pytest.raises(InputError):
            sp.BandSet(np.array(bad))


# ------------------------------------------------------------------ choose_bands


def proxy_reference(rhos, W, edges):
    """Independent loop implementation of the documented inter-reflection proxy error."""
    v = sp.photopic_v()
    wv = W * v
    wv = wv / wv.sum()

    def band_mean(rho):
        return [np.sum(rho[i:j] * wv[i:j]) / np.sum(wv[i:j]) for i, j in zip(edges[:-1],
                                                                                edges[1:])]

    wk = [np.sum(wv[i:j]) for i, j in zip(edges[:-1], edges[1:])]
    worst = 0.0
    for a, b in itertools.product(rhos, repeat=2):
        full = np.sum(wv * (a + a * b / (1 - a * b)))
        ak, bk = band_mean(a), band_mean(b)
        band = sum(w * (x + x * y / (1 - x * y)) for w, x, y in zip(wk, ak, bk))
        worst = max(worst, abs(band - full) / full)
    return worst


def test_choose_bands_flat():
    W = spd81(sp.blackbody(2700))
    b = sp.choose_bands([np.full(81, 0.8), np.full(81, 0.2), np.full(81, 0.0)], W, 0.005)
    assert b.K == 1
    assert b.reason == "all reflectances spectrally flat: one band is exact"
    assert sp.choose_bands([], W, 0.005).K == 1


def test_choose_bands_cornell_red():
    W = sp.weighting_spd([1000.0], [spd81(sp.blackbody(2700))])
    red = np.where(WL < 600, 0.05, 0.7)
    white = np.full(81, 0.75)
    tol = 0.005
    b = sp.choose_bands([red, white], W, tol)
    assert b.K > 1
    assert b.K in sp.CANDIDATE_K
    err = proxy_reference([red, white], W, b.edges_index)
    assert err <= tol
    assert sp.interreflection_proxy_error([red, white], W, b) == pytest.approx(err, abs=1e-12)
    # minimal: the previous candidate does not meet the tolerance
    prev = sp.CANDIDATE_K[sp.CANDIDATE_K.index(b.K) - 1]
    assert proxy_reference([red, white], W, sp.make_bands(prev, W).edges_index) > tol
    assert f"K={b.K}" in b.reason and "0.005" in b.reason
    # K=1 is far off for this material (red-red inter-reflection)
    assert proxy_reference([red], W, np.array([0, 81])) > 0.1


def test_choose_bands_max_K_and_errors():
    W = spd81(sp.d65())
    rng = np.random.default_rng(1)
    rhos = [rng.uniform(0, 1, 81) for _ in range(5)]
    b = sp.choose_bands(rhos, W, 1e-6, max_K=10)
    assert b.K == 10 and "not met" in b.reason
    assert sp.choose_bands(rhos, W, 0.0).K == 81
    with pytest.raises(InputError):
        sp.choose_bands([np.full(81, 1.5)], W, 0.01)
    with pytest.raises(InputError):
        sp.choose_bands([np.full(81, 0.5)], W, -0.01)
    with pytest.raises(InputError):
        sp.choose_bands([np.full(80, 0.5)], W, 0.01)


def test_chromaticity_of_many_sensors_equals_colour_science_one_by_one():
    """chromaticity() computes each distinct chromaticity once: 2 000 proportional XYZ (one
    spectrum, grey surfaces) and 50 different ones give colour-science's Ohno 2013 CCT of each
    row to 1e-6 K."""
    import colour
    from luxsim.spectral import chromaticity
    rng = np.random.default_rng(1)
    base = np.array([95.047, 100.0, 108.883])
    xyz = np.concatenate([base * rng.uniform(0.1, 1e4, (2000, 1)),
                          base * (1 + 0.05 * rng.normal(size=(50, 3)))])
    xy, cct = chromaticity(xyz)
    ref = np.array([colour.temperature.XYZ_to_CCT_Ohno2013(row)[0] for row in xyz[::37]])
    np.testing.assert_allclose(cct[::37], ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(xy, xyz[:, :2] / xyz.sum(axis=1, keepdims=True), rtol=1e-15)
