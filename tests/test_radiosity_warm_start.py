"""A Krylov solve started from a nearby solution (``solve_radiosity(..., initial=B)``).

The form-factor error of a solve comes from two more solves, one per half-ray estimate of F,
whose solutions lie within the form-factor noise of the mean's; started there they need fewer
iterations.  The stopping rule is the same residual recomputed from scratch, so the warm result
meets the same tolerance and differs from the cold one by at most the solver's error bounds.
"""

from __future__ import annotations

import numpy as np
import pytest

import luxsim
from luxsim.radiosity import solve_radiosity
from scenes import box_surfaces, grid, point_source, scene


def _prepared():
    sc = scene(box_surfaces((4.0, 3.0, 2.8)), [point_source((2.0, 1.5, 2.0), 5000.0)],
               [grid([[2.0, 1.5, 0.75], [1.0, 1.0, 0.75]], [[0, 0, 1]] * 2)], rho=0.8)
    return luxsim.prepare(sc, quality="draft", seed=2, rays_per_patch=16)


def test_a_half_started_from_the_mean_solution_needs_fewer_iterations_and_meets_the_tolerance():
    prep = _prepared()
    rho = prep.patch_reflectance()
    E0 = prep.patch_direct_lux @ prep.spectral.luminaire_fractions
    A = prep.patches.areas_m2
    tol = 1e-8
    mean = solve_radiosity(prep.form_factors.matrix, rho, E0, A, method="krylov", tol=tol)
    for half in prep.form_factor_halves:
        cold = solve_radiosity(half.matrix, rho, E0, A, method="krylov", tol=tol)
        warm = solve_radiosity(half.matrix, rho, E0, A, method="krylov", tol=tol, initial=mean.radiosity)
        assert cold.converged and warm.converged and warm.residual <= tol
        assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)
        scale = np.abs(cold.radiosity).max()
        assert np.abs(warm.radiosity - cold.radiosity).max() <= (cold.error_bound + warm.error_bound) * scale + 1e-12
        assert np.abs(warm.radiosity - mean.radiosity).max() > 1e3 * tol * scale  # it did move from the start


def test_the_exact_solution_as_start_takes_no_iteration():
    prep = _prepared()
    rho = prep.patch_reflectance()
    E0 = prep.patch_direct_lux @ prep.spectral.luminaire_fractions
    F, A = prep.form_factors.matrix, prep.patches.areas_m2
    exact = solve_radiosity(F, rho, E0, A, method="krylov", tol=1e-12)
    again = solve_radiosity(F, rho, E0, A, method="krylov", tol=1e-6, initial=exact.radiosity)
    assert again.iterations == 0 and again.converged


def test_a_bad_start_is_refused():
    prep = _prepared()
    rho = prep.patch_reflectance()
    E0 = prep.patch_direct_lux @ prep.spectral.luminaire_fractions
    bad = np.full_like(E0, np.nan)
    with pytest.raises(ValueError, match="finite"):
        solve_radiosity(prep.form_factors.matrix, rho, E0, prep.patches.areas_m2, method="krylov", initial=bad)
