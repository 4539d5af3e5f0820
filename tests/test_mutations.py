"""Mutation tests: a deliberately wrong F and a deliberately wrong direct term must each make at
least one check of the quick validation suite fail.

The mutations are injected where the pipeline wires the stages (``luxsim.pipeline``), so every
case sees them exactly as it would see a bug in the owning module.  The cheap quick cases run
(the Cornell and emcee cases would only add time: the ones below already catch both mutations).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import luxsim.pipeline as pipeline
from luxsim.transport.formfactors import FormFactors
from luxsim_validation.context import Context
from luxsim_validation.loading import load_cases
from luxsim_validation.runners import run_case

CASES = ["CIE171-5.2-diffuse", "CIE171-5.3-diffuse", "CIE171-5.8", "furnace", "form-factors-cube",
         "lumen-round-trip"]


def _run_quick() -> dict[str, bool]:
    """case id -> passed, for the cheap quick cases."""
    ctx = Context("quick")
    return {c["id"]: run_case(c, ctx).status == "pass" for c in load_cases(suite="quick", only=CASES)}


def _misroute(ff: FormFactors, share: float = 0.02) -> FormFactors:
    """Move ``share`` of every row of F to a wrong patch (a fixed random derangement); rows still
    sum to what they did, the matrix stays non-negative."""
    F = sp.csr_matrix(ff.matrix)
    n = F.shape[0]
    rng = np.random.default_rng(0)
    perm = rng.permutation(n)
    perm = np.where(perm == np.arange(n), (perm + 1) % n, perm)
    rows = np.asarray(F.sum(axis=1)).ravel()
    wrong = sp.csr_matrix((share * rows, (np.arange(n), perm)), shape=(n, n))
    bad = ((1 - share) * F + wrong).tocsr()
    assert np.allclose(np.asarray(bad.sum(axis=1)).ravel(), rows, rtol=1e-12, atol=0)
    return FormFactors(bad, ff.raw_row_sums, ff.rays_per_patch, ff.n_rays, ff.escape_fraction, ff.method,
                       ff.memory_bytes, ff.near_field_pairs, ff.closed, ff.correction)


def test_unmutated_cases_pass():
    status = _run_quick()
    assert all(status.values()), status


def test_misrouted_form_factors_are_caught(monkeypatch):
    real = pipeline.split_form_factors

    def mutated(*args, **kwargs):
        ff, halves = real(*args, **kwargs)
        return _misroute(ff), tuple(_misroute(h) for h in halves)

    monkeypatch.setattr(pipeline, "split_form_factors", mutated)
    status = _run_quick()
    print(f"\nF with 2 % of every row misrouted: {status}")
    assert not status["form-factors-cube"]
    # what the furnace and the 5.8 average really check: flux conservation, blind to where a row goes
    assert status["furnace"] and status["CIE171-5.8"]


@pytest.mark.parametrize("stage", ["patch_direct_illuminance", "direct_illuminance"])
def test_wrong_direct_term_is_caught(monkeypatch, stage):
    """2 % too much direct light on the patches (E0, the radiosity source) or at the sensors."""
    real = getattr(pipeline, stage)

    def mutated(*args, **kwargs):
        out = real(*args, **kwargs)
        return tuple([1.02 * out[0], *out[1:]]) if isinstance(out, tuple) else 1.02 * out

    monkeypatch.setattr(pipeline, stage, mutated)
    status = _run_quick()
    print(f"\n{stage} x 1.02: {status}")
    assert not all(status.values())
