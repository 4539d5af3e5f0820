"""``luxsim.bake``: solve a USD stage and write the result layer over it (:mod:`luxsim.usd.bake`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import InputError
from .output_set import new_run_id
from .pipeline import solve
from .results import USD_SUFFIXES, Results
from .usd.bake import check_result_paths, write_result_layer
from .usd.read import RENDER_PURPOSES, read_stage

__all__ = ["bake", "Baked"]


@dataclass
class Baked:
    """What :func:`bake` produced.

    Attributes
    ----------
    layer : pathlib.Path
        The result layer written (it sublayers the input).
    results : Results
        The solve behind it (grids, patches, errors), as :func:`luxsim.solve` returns it.
    """

    layer: Path
    results: Results


def bake(stage_path: str | os.PathLike, out_path: str | os.PathLike, quality: str = "standard", seed: int = 0,
         *, purposes: tuple[str, ...] | list[str] = RENDER_PURPOSES, variants: tuple[str, ...] = (),
         time: str | float | None = None, **solve_options: Any) -> Baked:
    """Solve a USD stage and write a layer over it with the results (the input is not modified).

    Parameters
    ----------
    stage_path : path
        The stage to solve (``.usd``/``.usda``/``.usdc``/``.usdz``, on disk: the new layer
        sublayers it by a relative path).
    out_path : path
        The layer to write (``.usda``, ``.usdc`` or ``.usd``), e.g. ``OUT.usda``.
    quality : str
        Preset (``draft``, ``standard``, ``high``, ``reference``).
    seed : int
        The same seed writes the same bytes, apart from the run id (``customLayerData.luxsim.run_id``).
    purposes : sequence of str
        UsdGeom purposes lit (default ``default`` and ``render``).
    variants, time
        Variant selections and time code, as :func:`luxsim.usd.read.read_stage` takes them.
    **solve_options
        Any other keyword of :func:`luxsim.solve` (``patch_edge_m``, ``gather_rays``, ``bands``,
        ``mesh_error``, ``target_error``, ``progress`` ...).

    Returns
    -------
    Baked

    Raises
    ------
    InputError
        The stage is not a USD file on disk, or the output path is not a layer luxsim can write
        (see :func:`luxsim.usd.bake.write_result_layer`).
    """
    src = Path(stage_path)
    if src.suffix.lower() not in USD_SUFFIXES or not src.is_file():
        raise InputError(str(stage_path), f"bake needs a USD file on disk ({', '.join(USD_SUFFIXES)})")
    check_result_paths(src, Path(out_path))  # before the solve, not after
    scene = read_stage(src, purposes=tuple(purposes), variants=tuple(variants), time=time)
    res = solve(scene, quality=quality, seed=seed, **solve_options)
    res.run_id = new_run_id()  # a one-file set: the id is in the layer's customLayerData.luxsim.run_id
    return Baked(layer=write_result_layer(res, src, out_path), results=res)
