"""One random stream per pipeline stage, all derived from the run's seed.

Every Monte Carlo stage draws from its own :class:`numpy.random.Generator`, made from
``SeedSequence(seed, spawn_key=(crc32(stage name),))``: the streams are statistically
independent, and the numbers one stage draws do not depend on what any other stage drew.
Changing the gather rays therefore leaves the form factors bit-identical and the other way
round; adding a stage does not reshuffle the others.  (Stages that consume *geometry* made by
an earlier stage, e.g. everything after adaptive subdivision, naturally change when that
geometry changes.)

The stage names are the keys of :data:`STAGES`; the seed is recorded in the results.
"""

from __future__ import annotations

import zlib

import numpy as np

from .errors import InputError

__all__ = ["STAGES", "stage_rng", "require_rng"]

#: Stage name -> what it samples.  The name (not its position) keys the stream.
STAGES: dict[str, str] = {
    "adaptive": "shadow rays of the adaptive-subdivision probes",
    "patch_direct": "receiver points and shadow rays of the patches' direct light",
    "sensor_direct": "shadow rays of the sensors' direct light",
    "near_field": "shadow rays of the analytic near-field form factors (rings >= 2)",
    "form_factors_a": "rays of the first half-ray form-factor estimate (or the only one)",
    "form_factors_b": "rays of the second half-ray form-factor estimate",
    "gather": "final-gather rays from the sensors",
    "escape": "emission rays counting the flux that leaves the scene (energy check)",
    "cylindrical": "sphere rays of the inter-reflected cylindrical illuminance (luxsim/cylindrical.py)",
    "hierarchy": "link samples and shadow rays of hierarchical radiosity (luxsim/hierarchy/)",
    "view": "shadow rays of the direct light at the pixels of a rendered view (luxsim.view)",
    "memory_guard": "receivers sampled for the light culling's share of evaluated pairs (luxsim.memory_guard)",
}


def stage_rng(seed: int, stage: str) -> np.random.Generator:
    """The random generator of one pipeline stage.

    Parameters
    ----------
    seed : int
        The run's seed (>= 0).
    stage : str
        A key of :data:`STAGES`.

    Returns
    -------
    numpy.random.Generator
        PCG64 seeded from ``SeedSequence(seed, spawn_key=(crc32(stage),))``.

    Raises
    ------
    InputError
        ``seed`` is not an integer >= 0.
    KeyError
        Unknown stage name (a typo would otherwise silently share nothing and test nothing).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError("seed", f"must be an integer >= 0, got {seed!r}")
    if stage not in STAGES:
        raise KeyError(f"unknown stage {stage!r}; known: {', '.join(STAGES)}")
    key = zlib.crc32(stage.encode("ascii"))
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(key,))))


def require_rng(rng: np.random.Generator | None, what: str) -> np.random.Generator:
    """Return ``rng``, refusing ``None``: a sampling step never invents its own seed.

    Parameters
    ----------
    rng : numpy.random.Generator or None
    what : str
        The step that needs it (for the message).

    Raises
    ------
    TypeError
        ``rng`` is None.
    """
    if rng is None:
        raise TypeError(f"{what} samples random numbers: pass rng= (a stage stream from luxsim.seeds)")
    return rng
