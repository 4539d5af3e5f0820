"""luxsim.calibration.model: the Legendre basis, native-grid interpolation, parameter vector -> evaluate inputs."""

from __future__ import annotations

import numpy as np
import pytest

from luxsim import spectral
from luxsim.calibration.model import ParameterModel, legendre_basis, native_interpolation
from luxsim.calibration.priors import Parameter, Prior
from luxsim.scene import Spectrum
from calibration_rooms import scene_room


@pytest.fixture()
def room():
    return scene_room()


def test_legendre_and_native_interpolation():
    P = legendre_basis(4)
    assert P.shape == (4, spectral.N_SAMPLES) and np.allclose(P[0], 1)
    wl = spectral.REFERENCE_WAVELENGTHS_NM
    assert P[1][wl <= 400].tolist() == [-1.0] * int((wl <= 400).sum())  # held constant outside 400-700
    spec = Spectrum(np.arange(400, 701, 4.0), np.random.default_rng(1).uniform(0.1, 0.9, 76), "t")
    M = native_interpolation(spec)
    assert np.allclose(M @ spec.values, spectral.to_reference_grid(spec), atol=1e-13)


def test_parameter_model_maps_to_evaluate_inputs(room):
    sc, fast, _ = room
    params = [Parameter("flux", "flux_scale", Prior("normal", 1, 0.1), 1.0, (0,)),
              Parameter("walls", "reflectance_scale", Prior("normal", 1, 0.05), 1.0, (0,)),
              Parameter("floor:c1", "legendre", Prior("normal", 0, 0.01), 0.0, (1,), order=1)]
    m = ParameterModel(params, fast.reflectance_81, 1)
    R, f, ok = m.inputs(m.nominal)
    assert ok and np.allclose(R, fast.reflectance_81) and f.tolist() == [1.0]
    R, f, ok = m.inputs(np.array([2.0, 1.1, 0.02]))
    assert f.tolist() == [2.0] and np.allclose(R[0], 1.1 * fast.reflectance_81[0])
    assert np.allclose(R[1], fast.reflectance_81[1] * (1 + 0.02 * legendre_basis(2)[1]))
    assert not m.inputs(np.array([1.0, 1.8, 0.0]))[2]  # 0.6 * 1.8 > 1


def test_fixed_flux_factors_multiply_the_flux_scales(room):
    """``flux_base`` (maintenance factors without a sigma) is applied after the validity check."""
    _, fast, _ = room
    params = [Parameter("flux", "flux_scale", Prior("normal", 1, 0.1), 1.0, (0,))]
    m = ParameterModel(params, fast.reflectance_81, 1, flux_base=np.array([0.8]))
    R, f, ok = m.inputs(np.array([1.5]))
    assert ok and f.tolist() == [1.5 * 0.8] and np.allclose(R, fast.reflectance_81)
    assert ParameterModel(params, fast.reflectance_81, 1).inputs(np.array([1.5]))[1].tolist() == [1.5]
