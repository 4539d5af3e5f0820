"""Quality presets and knob overrides: every bad value is an InputError naming the flag."""

import math

import pytest

from luxsim.errors import InputError
from luxsim.quality import FORM_FACTOR_METHOD_NAMES, PRESETS, SOLVER_NAMES, get_quality
from luxsim.radiosity import METHODS
from luxsim.transport.formfactors import FORM_FACTOR_METHODS


@pytest.mark.parametrize("knob, value, flag", [
    ("patch_edge_m", 0.0, "--patch-edge"), ("patch_edge_m", -1.0, "--patch-edge"),
    ("patch_edge_m", math.nan, "--patch-edge"), ("patch_edge_m", math.inf, "--patch-edge"),
    ("gather_rays", 0, "--gather-rays"), ("gather_rays", -5, "--gather-rays"), ("gather_rays", 2.5, "--gather-rays"),
    ("rays_per_patch", 0, "--rays-per-patch"), ("tolerance", -1.0, "--tolerance"),
    ("tolerance", math.nan, "--tolerance"), ("tolerance", 2.0, "--tolerance"),
    ("solver", "magic", "--solver"), ("form_factor_method", "radiosity-by-magic", "--form-factors"),
    ("adaptive_levels", -1, "--adaptive-levels"), ("sensor_shadow_rays", True, "--sensor-shadow-rays"),
])
def test_bad_knob_values_are_input_errors_naming_the_flag(knob, value, flag):
    with pytest.raises(InputError) as err:
        get_quality("draft", **{knob: value})
    assert flag in str(err.value), str(err.value)


def test_good_overrides_pass_and_presets_are_valid():
    q = get_quality("standard", patch_edge_m=0.3, gather_rays=4096, tolerance=1e-8, solver="jacobi")
    assert (q.patch_edge_m, q.gather_rays, q.tolerance, q.solver) == (0.3, 4096, 1e-8, "jacobi")
    for name, preset in PRESETS.items():  # every preset passes its own domain checks
        get_quality(preset, **{k: v for k, v in preset.to_dict().items() if k != "name"})


def test_name_lists_match_the_registries():
    assert set(SOLVER_NAMES) == set(METHODS) | {"auto"}
    assert set(FORM_FACTOR_METHOD_NAMES) == set(FORM_FACTOR_METHODS)


def test_a_knob_out_of_its_domain_names_its_flag_and_the_domain_it_has():
    """0 is a valid light_cull / light_roulette (off), so the message says >= 0, not > 0."""
    from luxsim.errors import InputError
    from luxsim.quality import get_quality
    with pytest.raises(InputError) as e:
        get_quality("draft", light_roulette=2.0)
    assert "--light-roulette" in str(e.value) and ">= 0 and <= 1" in str(e.value)
    with pytest.raises(InputError) as e:
        get_quality("draft", tolerance=0.0)
    assert "> 0 and <= 1" in str(e.value)
    assert get_quality("draft", light_roulette=0.0).light_roulette == 0.0
