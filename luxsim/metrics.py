"""The lighting engineer's numbers after a solve: maintained values, verdicts, UGR, E_z, walls.

:func:`engineering_metrics` is called once by :func:`luxsim.pipeline.solve` and returns the
grids the table shows (observers' eyes taken out) plus the top-level results.json entries
``maintenance_factor``, ``maintenance_factor_source``, ``observers``, ``luminaire_schedule`` and
``room_surfaces``; each grid gains ``stats_maintained``, ``illuminance_maintained_lux``,
``ci95_maintained_lux``, ``requirement``, ``verdict`` and (on request) ``cylindrical``.
What each number means and how it is obtained: docs/engineering-metrics.md.
"""

from __future__ import annotations

import numpy as np

from .cylindrical import FACINGS, cylindrical_direct, cylindrical_indirect
from .error_budget import Z95
from .glare import observer_results, tabular_ugr
from .maintenance import maintained_evaluation, maintenance_factors
from .prepared import Evaluation, PreparedScene
from .results import grid_results, grid_stats
from .room_surfaces import room_surfaces
from .seeds import stage_rng
from .spectral import chromaticity

__all__ = ["engineering_metrics", "luminaire_schedule"]


def luminaire_schedule(prep: PreparedScene, mf: np.ndarray, tabular: bool = True) -> list[dict]:
    """One row per kind of luminaire (same file, flux, kind and CCT): count, lumens, file, CCT, tabular UGR."""
    scene, setup = prep.scene, prep.spectral
    cct = np.zeros(len(scene.luminaires))
    if len(scene.luminaires):
        _, cct = chromaticity(np.asarray(setup.luminaire_xyz_per_lux, float).reshape(len(scene.luminaires), 3))
    rows: dict[tuple, dict] = {}
    for j, lum in enumerate(scene.luminaires):  # few luminaires
        src = getattr(lum.distribution, "source", None) if lum.distribution is not None else None
        key = (src, round(lum.flux_lm, 3), lum.kind, round(float(cct[j]), 0), float(mf[j]))
        if key not in rows:
            rows[key] = {"path": lum.path, "paths": [], "count": 0, "lumens": float(lum.flux_lm), "file": src,
                         "kind": lum.kind, "cct_K": float(cct[j]) if np.isfinite(cct[j]) else None,
                         "maintenance_factor": float(mf[j]),
                         "tabular_ugr": tabular_ugr(lum) if tabular else None}  # a property of the file: one seed
        rows[key]["count"] += 1
        rows[key]["paths"].append(lum.path)
    return list(rows.values())


def _cylindrical(prep: PreparedScene, grid, gres, radiosity_m: np.ndarray, mf: np.ndarray,
                 E_h_m: np.ndarray) -> dict:
    scene = prep.scene
    up = scene.up / np.linalg.norm(scene.up)
    opt = grid.cylindrical or {}
    fac = FACINGS(up) if opt.get("direction") is None else np.asarray(opt["direction"], float)[None]
    pts = grid.points_m
    ez_d, esz_d = cylindrical_direct(pts, up, fac, scene.luminaires, prep.caster, flux_scale=mf)
    ez_i, se_z, esz_i, se_sz = cylindrical_indirect(pts, up, fac, prep.patches, prep.caster, radiosity_m,
                                                    prep.quality.gather_rays, stage_rng(prep.seed, "cylindrical"))
    ez = ez_d + ez_i
    esz = esz_d + esz_i
    ind_h = np.asarray(gres.indirect_lux, float)
    bound_rel = np.where(ind_h > 0, (np.asarray(gres.extra.get("ci95_mesh_lux", 0 * ind_h))
                                     + np.asarray(gres.extra.get("ci95_band_lux", 0 * ind_h))) / np.maximum(ind_h, 1e-300), 0.0)
    ci = Z95 * se_z + bound_rel * ez_i
    k_worst = np.argmin(esz, axis=1)
    rows = np.arange(len(pts))
    worst = esz[rows, k_worst]
    esz_ind = esz_i[rows, k_worst]
    ci_sz = Z95 * se_sz[rows, k_worst] + bound_rel * esz_ind
    lo, hi = scene.bounds_m()
    floor = min(float(lo @ up), float(hi @ up))
    eh = float(np.mean(E_h_m)) if len(E_h_m) else 0.0
    horizontal = bool(np.all(grid.normals @ up > 0.999))
    return {"E_z_avg_lux": float(ez.mean()), "E_z_min_lux": float(ez.min()),
            "modelling_index": float(ez.mean() / eh) if eh > 0 and horizontal else None,
            "height_m": float(np.mean(pts @ up) - floor),
            "semi_cylindrical_avg_lux": float(worst.mean()),
            "semi_cylindrical_facing": "worst of the four principal horizontal directions at each point"
            if opt.get("direction") is None else [float(x) for x in fac[0]],
            "E_z_lux": ez, "E_z_direct_lux": ez_d, "E_z_indirect_lux": ez_i, "E_z_ci95_lux": ci,
            "semi_cylindrical_lux": worst, "semi_cylindrical_ci95_lux": ci_sz, "maintained": True,
            "ci95_note": "E_z_ci95_lux: 1.96 x the collapsed-strata error of the inter-reflected part + the grid's "
                         "patch-size and band bounds in proportion; direct part exact (points) or midpoint rule "
                         "(area emitters and near photometric openings: pieces <= 1/20 of the distance)"}


def engineering_metrics(prep: PreparedScene, ev: Evaluation, grids_all: list, coarse: tuple | None,
                        tabular: bool = True, coarser: PreparedScene | None = None) -> tuple[list, dict]:
    """Maintained values, verdicts, UGR, cylindrical illuminance, walls and ceiling.

    Parameters
    ----------
    prep, ev : PreparedScene, Evaluation
        The solve (initial values).
    grids_all : list of GridResult
        :func:`luxsim.results.grid_results` of every solved grid, observers' eyes included, in the
        order of ``prep.grids``.
    coarse : (PreparedScene, Evaluation) or None
        The mesh-error companion (edge 2h).
    coarser : PreparedScene or None
        The mesh-error estimate's third mesh (edge 4h).
    tabular : bool
        Compute the tabular UGR (CIE 190 standard room) of each photometric file.

    Returns
    -------
    grids : list of GridResult
        The calculation grids (observers removed), with their new extras.
    top : dict
        The new top-level results.json entries.
    """
    scene = prep.scene
    mf, mf_summary, mf_source = maintenance_factors(scene)
    ev_m, radiosity_m, coarse_inc_m = maintained_evaluation(prep, ev, mf, coarse, coarser)
    maint = grid_results(prep.grids, ev_m, prep.spectral, prep.near_field, [l.path for l in scene.luminaires]) \
        if ev_m is not ev else grids_all
    grids, observers = [], []
    for sg, g, gm in zip(prep.grids, grids_all, maint):  # a few grids
        if sg.observer:
            observers.append(g)
            continue
        g.extra["illuminance_maintained_lux"] = gm.illuminance_lux
        g.extra["ci95_maintained_lux"] = gm.ci95_lux
        g.extra["stats_maintained"] = grid_stats(gm.illuminance_lux)
        g.extra["requirement"] = sg.requirement
        if sg.cylindrical is not None and len(g.points_m):
            g.extra["cylindrical"] = _cylindrical(prep, sg, gm, radiosity_m, mf, gm.illuminance_lux)
        grids.append(g)
    up = scene.up / np.linalg.norm(scene.up)
    incident_m = (ev_m.E0 + prep.form_factors.matrix @ radiosity_m).sum(axis=1)
    top = {
        "maintenance_factor": mf_summary,
        "maintenance_factor_source": mf_source,
        "observers": observer_results(observers, scene.luminaires, up, prep.caster),
        "luminaire_schedule": luminaire_schedule(prep, mf, tabular),
        "room_surfaces": room_surfaces(scene, prep.patches, incident_m,
                                       (coarse[0].patches, coarse_inc_m) if coarse is not None else None),
        "ugr_note": "UGR at initial (new-installation) values, CIE 117:1995 formula, Levin position index; "
                    "verdicts on maintained illuminance (docs/engineering-metrics.md)",
    }
    return grids, top

