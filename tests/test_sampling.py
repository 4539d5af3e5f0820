"""Sample patterns (luxsim/sampling.py): the closed-form moments of the cosine hemisphere,
stratification, and the float32 / shuffled variants the form-factor and gather rays use."""

from __future__ import annotations

import numpy as np
import pytest

from luxsim.sampling import _combine3, cosine_hemisphere, points_on_triangles, stratified_unit_square


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_combine3_is_the_broadcast_expression_bit_for_bit(dtype):
    rng = np.random.default_rng(3)
    w = [rng.random((50, 7)).astype(dtype) for _ in range(3)]
    v = [rng.normal(size=(50, 3)).astype(dtype) for _ in range(3)]
    want = w[0][..., None] * v[0][:, None] + w[1][..., None] * v[1][:, None] + w[2][..., None] * v[2][:, None]
    got = _combine3(w[0], v[0], w[1], v[1], w[2], v[2])
    assert got.dtype == want.dtype and got.flags.c_contiguous
    assert np.array_equal(got, want)


@pytest.mark.parametrize("shuffle,dtype", [(False, np.float64), (True, np.float64), (True, np.float32),
                                           (False, np.float32)])
def test_cosine_hemisphere_moments_and_unit_length(shuffle, dtype):
    """Under the pdf cos(theta) / pi: E[cos] = 2/3, E[cos^2] = 1/2, E[sin cos phi] = 0
    (closed forms); every direction is unit (float32: to 1e-6) and in the front hemisphere."""
    rng = np.random.default_rng(11)
    n = rng.normal(size=(4000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = cosine_hemisphere(n, 32, rng, shuffle=shuffle, dtype=dtype)
    assert d.shape == (4000, 32, 3) and d.dtype == dtype
    assert np.abs(np.linalg.norm(d.astype(np.float64), axis=2) - 1.0).max() < (1e-6 if dtype == np.float32 else 1e-12)
    c = np.einsum("pnk,pk->pn", d.astype(np.float64), n)
    assert (c > 0).all()
    # 128 000 directions: i.i.d. standard errors 0.236 / 358 = 6.6e-4 for cos (var 1/2 - 4/9)
    # and 0.289 / 358 = 8.1e-4 for cos^2 (uniform on [0, 1]); stratification only tightens them
    assert abs(c.mean() - 2.0 / 3.0) < 2.5e-3
    assert abs((c * c).mean() - 0.5) < 2.5e-3
    t = np.cross(n, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    assert abs(np.einsum("pnk,pk->pn", d.astype(np.float64), t).mean()) < 2e-3


def test_shuffled_strata_are_a_permutation_per_item_in_random_order():
    """With shuffle, each item still has one sample in every grid stratum (stratification kept),
    but the k-th sample's stratum varies between items (so origin and direction strata drawn
    alike are not paired index for index); without, the k-th sample is always in stratum k."""
    rng = np.random.default_rng(5)
    for shuffle in (False, True):
        u = stratified_unit_square(3000, 16, rng, shuffle=shuffle)
        cell = (np.floor(u[..., 0] * 4) * 4 + np.floor(u[..., 1] * 4)).astype(int)
        assert (np.sort(cell, axis=1) == np.arange(16)).all()
        same = (cell == np.arange(16)).mean()
        if shuffle:
            assert abs(same - 1.0 / 16.0) < 0.01  # a uniform random permutation: 1/16 fixed points
        else:
            assert same == 1.0
    u = stratified_unit_square(1000, 20, rng, shuffle=True, dtype=np.float32)  # 4 x 4 grid + 4 random
    assert u.dtype == np.float32 and 0.0 <= u.min() and u.max() < 1.0


def test_points_on_triangles_are_uniform_inside():
    """Barycentric moments of a uniform point on a triangle: E[b_i] = 1/3, E[b_i^2] = 1/6."""
    rng = np.random.default_rng(2)
    c = np.array([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    p = points_on_triangles(np.repeat(c, 500, axis=0), 64, rng).reshape(-1, 3)
    b1, b2 = p[:, 0] / 2.0, p[:, 1]
    b0 = 1.0 - b1 - b2
    assert (b0 >= -1e-12).all() and (b1 >= 0).all() and (b2 >= 0).all()
    for b in (b0, b1, b2):
        assert abs(b.mean() - 1.0 / 3.0) < 2e-3
        assert abs((b * b).mean() - 1.0 / 6.0) < 2e-3
