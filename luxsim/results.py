"""Results of a solve: per-grid lux with statistics and uncertainties, and their files.

A run's files are one set (:mod:`luxsim.output_set`): written into a staging folder beside the
output folder and moved into place together; results.json lists the other files with their SHA-256
and every file carries the run id.
"""

from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .luminaires import luminaire_model
from .isolux import write_isolux
from .output_set import OutputSet
from .render import write_luxmap
from .usd.bake import write_result_layer
from .error_budget import Z95
from .spectral import chromaticity
from .stat_intervals import grid_stat_intervals

if TYPE_CHECKING:
    from .mesh import Patches
    from .prepared import Evaluation
    from .scene import Scene
    from .spectral import SpectralSetup

__all__ = ["GridResult", "Results", "grid_stats", "atomic_write_text", "surface_photometry", "grid_results",
           "worst_interval"]

#: Scene files that get a result layer written back.
USD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")

UNITS = {
    "length": "m",
    "illuminance": "lx",
    "luminous_flux": "lm",
    "luminance": "cd/m^2",
    "exitance": "lm/m^2",
    "time": "s",
    "cct": "K",
}


def grid_stats(E_lux: np.ndarray) -> dict:
    """E_avg, E_min, E_max (lx) and uniformity U0 = E_min / E_avg (EN 12464-1) of a grid."""
    E = np.asarray(E_lux, dtype=np.float64)
    if E.size == 0:
        return {"E_avg_lux": 0.0, "E_min_lux": 0.0, "E_max_lux": 0.0, "U0": None}
    avg = float(E.mean())
    return {"E_avg_lux": avg, "E_min_lux": float(E.min()), "E_max_lux": float(E.max()),
            "U0": float(E.min() / avg) if avg > 0 else None}


@dataclass
class GridResult:
    """Illuminance on one calculation grid.

    Attributes
    ----------
    path : str
        Grid prim path.
    points_m, normals : ndarray (S, 3)
    illuminance_lux : ndarray (S,)
        Total illuminance = direct + indirect, lx.
    direct_lux, indirect_lux : ndarray (S,)
    ci95_lux : ndarray (S,)
        Half-width of the 95 % Monte Carlo interval of the total, lx.
    generated : bool
        luxsim made this grid (the stage had none).
    extra : dict
        Per-sensor extras (chromaticity...), each a list of length S.
    """

    path: str
    points_m: np.ndarray
    normals: np.ndarray
    illuminance_lux: np.ndarray
    direct_lux: np.ndarray
    indirect_lux: np.ndarray
    ci95_lux: np.ndarray
    generated: bool = False
    extra: dict = field(default_factory=dict)

    @property
    def stats(self) -> dict:
        return grid_stats(self.illuminance_lux)

    def to_dict(self) -> dict:
        return {
            "path": self.path,
            "generated": self.generated,
            "points_m": self.points_m.tolist(),
            "normals": self.normals.tolist(),
            "illuminance_lux": self.illuminance_lux.tolist(),
            "illuminance_direct_lux": self.direct_lux.tolist(),
            "illuminance_indirect_lux": self.indirect_lux.tolist(),
            "ci95_lux": self.ci95_lux.tolist(),
            "stats": self.stats,
            "stats_ci95": {k: v for k, v in grid_stat_intervals(self).items()
                           if k in ("E_avg_ci95_lux", "E_min_ci95_lux", "U0_ci95")},
            **{k: _jsonable(v) for k, v in self.extra.items()},
        }


def _jsonable(v):
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (np.floating, np.integer)):
        return _jsonable(v.item())
    return v


@dataclass
class Results:
    """Everything a solve produced.  ``to_dict`` matches ``schemas/results.schema.json``."""

    luxsim_version: str
    scene: str
    quality: dict
    seed: int
    grids: list[GridResult]
    solver: dict
    timings_s: dict
    warnings: list[str]
    spectral: dict = field(default_factory=dict)
    error: dict = field(default_factory=dict)
    luminaires: list[dict] = field(default_factory=list)
    patches: dict = field(default_factory=dict)
    surfaces: list[dict] = field(default_factory=list)
    patch_table: dict = field(default_factory=dict, repr=False)
    internals: dict = field(default_factory=dict, repr=False)
    """In-memory extras not written to JSON: ``patches`` (:class:`luxsim.mesh.Patches`),
    ``radiosity_lm_m2`` (N, K) reflected exitance, ``direct_lux`` (N, K), ``irradiance_lux``
    (N, K) total incident on each patch, ``rho`` (N, K), ``form_factor_halves`` (the two half-ray
    form-factor estimates, or empty)."""
    engineering: dict = field(default_factory=dict)
    """Top-level entries of :func:`luxsim.metrics.engineering_metrics` (maintenance factor,
    observers, luminaire schedule, room surfaces), merged into results.json."""
    target: dict | None = None
    """With ``--target-error``: the target, what was achieved, why it stopped, every step."""
    run_id: str = ""
    """Id of the output set the results were last written as (:func:`luxsim.output_set.new_run_id`)."""

    def grid(self, path: str) -> GridResult:
        for g in self.grids:
            if g.path == path:
                return g
        raise KeyError(path)

    def to_dict(self) -> dict:
        return _jsonable({
            "luxsim_version": self.luxsim_version,
            "scene": self.scene,
            "quality": self.quality,
            "seed": self.seed,
            "units": UNITS,
            "grids": [g.to_dict() for g in self.grids],
            "solver": self.solver,
            "error": self.error,
            "spectral": self.spectral,
            "luminaires": self.luminaires,
            "patches": self.patches,
            "surfaces": self.surfaces,
            "timings_s": self.timings_s,
            "warnings": self.warnings,
            **self.engineering,
            "warning_count": len(self.warnings),
            **({"run_id": self.run_id} if self.run_id else {}),
            **({"target": self.target} if self.target is not None else {}),
        })

    # ---------------------------------------------------------------- files
    def sensors_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["grid", "x_m", "y_m", "z_m", "E_lux", "E_direct_lux", "E_indirect_lux", "ci95_lux", "run_id"])
        for g in self.grids:
            for p, e, d, i, c in zip(g.points_m, g.illuminance_lux, g.direct_lux, g.indirect_lux, g.ci95_lux):
                w.writerow([g.path, f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}", f"{e:.6g}", f"{d:.6g}",
                            f"{i:.6g}", f"{c:.3g}", self.run_id])
        return buf.getvalue()

    def patches_csv(self) -> str:
        """One row per patch: prim, centroid, normal, area, illuminance, exitance, luminance
        (and its luminous reflectance ``rho``, when known: per patch with ``--texture-lookup patch``)."""
        t = self.patch_table
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        has_rho = bool(t) and "reflectance" in t
        w.writerow(["prim", "x_m", "y_m", "z_m", "nx", "ny", "nz", "area_m2", "E_lux", "M_lm_m2", "L_cd_m2"]
                   + (["rho"] if has_rho else []) + ["run_id"])
        if t:
            rho = t["reflectance"] if has_rho else [None] * len(t["area_m2"])
            for row in zip(t["prim"], t["centroid_m"], t["normal"], t["area_m2"], t["illuminance_lux"],
                           t["exitance_lm_m2"], t["luminance_cd_m2"], rho):
                p, c, n, a, e, m, l, r = row
                w.writerow([p, f"{c[0]:.5f}", f"{c[1]:.5f}", f"{c[2]:.5f}", f"{n[0]:.4f}", f"{n[1]:.4f}",
                            f"{n[2]:.4f}", f"{a:.6g}", f"{e:.6g}", f"{m:.6g}", f"{l:.6g}"]
                           + ([f"{r:.6g}"] if has_rho else []) + [self.run_id])
        return buf.getvalue()

    def add_to(self, out: OutputSet) -> dict[str, Path]:
        """Add ``sensors.csv``, ``patches.csv``, a ``luxmap_<grid>.png`` and ``isolux_<grid>.png`` /
        ``.svg`` (:mod:`luxsim.isolux`) per regular grid and, when
        the scene was a USD file, ``luxsim_results.usda`` (a layer that sublayers it,
        :mod:`luxsim.usd.bake`) to an output set; sets :attr:`run_id` to the set's.

        Returns
        -------
        dict
            Role (``sensors``, ``patches``, the PNG's name, ``usd_layer``) -> final path.
        """
        self.run_id = out.run_id
        paths = {"sensors": out.add_text("sensors.csv", self.sensors_csv()),
                 "patches": out.add_text("patches.csv", self.patches_csv())}
        for g in self.grids:
            name = "luxmap_" + g.path.strip("/").replace("/", "_") + ".png"
            if len(g.points_m) and write_luxmap(g, out.path(name), run_id=self.run_id):
                paths[name] = out.add_written(name)
            if len(g.points_m):
                stem = name.replace("luxmap_", "isolux_")[:-4]
                for f in write_isolux(g.points_m, g.normals, g.illuminance_lux, out.path(stem + ".png").with_suffix(""),
                                      f"{g.path}  isolux / lx", g.stats, _patch_corners(self.internals),
                                      _luminaire_positions(self.luminaires)):
                    paths[f.name] = out.add_written(f.name)
        src = Path(self.scene)
        if src.suffix.lower() in USD_SUFFIXES and src.is_file() and "patches" in self.internals:
            write_result_layer(self, src, out.path("luxsim_results.usda"))
            paths["usd_layer"] = out.add_written("luxsim_results.usda")
        return paths

    def write(self, out_dir: str | os.PathLike, extra=None) -> dict[str, Path]:
        """Write the results into ``out_dir`` as one output set (:mod:`luxsim.output_set`):
        ``results.json`` (the manifest: run id, every other file with its SHA-256) and the files of
        :meth:`add_to`.

        Parameters
        ----------
        out_dir : path
            Absent, empty or holding a previous luxsim set (replaced as a whole).
        extra : callable, optional
            ``extra(output_set)`` adds more files to the same set (bake, render, report, ...).

        Returns
        -------
        dict
            ``results`` and each role of :meth:`add_to` (plus what ``extra`` returns, a dict) -> path.
        """
        with OutputSet(out_dir) as out:
            paths = self.add_to(out)
            if extra is not None:
                paths.update(extra(out) or {})
            final = out.commit(self.to_dict(), "results.json")
        return {"results": final["results.json"], **paths}


def _patch_corners(internals: dict):
    """Corners of the solved patches (for the plan under the isolux plots), or None."""
    patches = internals.get("patches")
    return None if patches is None else patches.as_elements()[0].corners_m  # clusters: their triangles


def _luminaire_positions(luminaires: list[dict]):
    """Luminaire positions, metres, from the results' luminaire list (None when not recorded)."""
    pos = [l["position_m"] for l in luminaires if l.get("position_m") is not None]
    return np.asarray(pos, dtype=np.float64).reshape(-1, 3) if pos else None


def surface_photometry(scene: "Scene", patches: "Patches", incident: np.ndarray, radiosity: np.ndarray,
                       direct: np.ndarray, rho: np.ndarray | None = None) -> tuple[list[dict], dict]:
    """Per-patch exitance and luminance, and their area-weighted means per source prim.

    Exitance M = reflected radiosity + emission (mesh emitters' front side), lm/m^2; a
    Lambertian surface's luminance is L = M / pi, cd/m^2.

    Parameters
    ----------
    scene : Scene
    patches : Patches
    incident : ndarray (N, K)
        Total illuminance arriving at each patch (direct + inter-reflected), lx.
    radiosity : ndarray (N, K)
        Reflected exitance, lm/m^2.
    direct : ndarray (N, K)
        Direct illuminance, lx.
    rho : ndarray (N, K), optional
        Patch band reflectances: adds the column ``reflectance``, the luminous reflectance
        under the patch's incident light, sum_k rho_k E_k / sum_k E_k (reflected luminance =
        reflectance x illuminance / pi; the band mean where unlit).

    Returns
    -------
    surfaces : list of dict
        One row per source prim (area-weighted means).
    table : dict of arrays
        One entry per patch (what ``patches.csv`` holds).
    """
    prim_paths = np.asarray(scene.surfaces.prim_paths, dtype=object)
    emitted = np.zeros(patches.n)
    front = np.arange(patches.n) < patches.n_front
    for lum in scene.luminaires:  # few luminaires
        if luminaire_model(lum).surface_prim is not None and lum.emitting_area_m2 > 0:
            sel = (prim_paths[patches.prim_index] == lum.path) & (front | lum.two_sided)
            emitted[sel] += lum.flux_lm / lum.emitting_area_m2
    M = radiosity.sum(axis=1) + emitted
    E = incident.sum(axis=1)
    Ed = direct.sum(axis=1)
    A = patches.areas_m2
    surfaces = []
    for k in np.unique(patches.prim_index):  # one row per prim (few), sums vectorised
        sel = patches.prim_index == k
        a = A[sel].sum()
        surfaces.append({"path": str(prim_paths[k]), "area_m2": float(a), "patches": int(sel.sum()),
                         "illuminance_avg_lux": float((A[sel] * E[sel]).sum() / a),
                         "illuminance_direct_avg_lux": float((A[sel] * Ed[sel]).sum() / a),
                         "exitance_avg_lm_m2": float((A[sel] * M[sel]).sum() / a),
                         "luminance_avg_cd_m2": float((A[sel] * M[sel]).sum() / a / np.pi)})
    table = {"prim": prim_paths[patches.prim_index], "centroid_m": patches.centroids_m,
             "normal": patches.normals, "area_m2": A, "illuminance_lux": E, "exitance_lm_m2": M,
             "luminance_cd_m2": M / np.pi}
    if rho is not None:
        r = np.asarray(rho, dtype=np.float64)
        table["reflectance"] = np.where(E > 0, (r * incident).sum(axis=1) / np.where(E > 0, E, 1.0), r.mean(axis=1))
    return surfaces, table


def grid_results(grids: list, evaluation: "Evaluation", setup: "SpectralSetup", near_field: np.ndarray,
                 luminaire_paths: list[str], direct_exact: np.ndarray | None = None,
                 cull_bound_lux: np.ndarray | None = None) -> list[GridResult]:
    """Per-grid results of one evaluation: total, direct and indirect lux, ci95, colour.

    Parameters
    ----------
    grids : list of SensorGrid
        In the order their points were stacked for the solve.
    evaluation : Evaluation
        Sensor direct light per luminaire, the gather per band, the combined interval.
    setup : SpectralSetup
        XYZ per lux of each luminaire's direct light and of each band's reflected light.
    near_field : ndarray (S, n_luminaires), bool
        Pairs treated as near field of a photometric luminaire.
    luminaire_paths : list of str
    direct_exact : ndarray (S, n_luminaires), bool, optional
        Pairs whose direct light had no sampled visible fraction; the others are listed per
        sensor as ``direct_sampled_luminaires`` (sensor-level ``direct_exact``: none sampled
        and none culled with a positive bound).
    cull_bound_lux : ndarray (S, n_luminaires), optional
        Influence bounds of the pairs light culling skipped (0: evaluated or provably dark);
        counted per sensor as ``direct_culled_luminaires``.

    Returns
    -------
    list of GridResult
    """
    Ed_lum = evaluation.sensor_direct_lux
    gat = evaluation.gather
    Ed = Ed_lum.sum(axis=1)
    Ei = gat.illuminance_lux.sum(axis=1)
    ci95 = evaluation.ci95_lux
    zero = np.zeros(len(ci95))
    parts = {"gather": Z95 * gat.stderr_total_lux,
             "form_factor": Z95 * evaluation.form_factor_sigma_lux if evaluation.form_factor_sigma_lux is not None else zero,
             "shadow": Z95 * evaluation.direct_sigma_lux if evaluation.direct_sigma_lux is not None else zero,
             "mesh": evaluation.mesh_bound_lux if evaluation.mesh_bound_lux is not None else zero,
             "band": evaluation.band_bound_lux if evaluation.band_bound_lux is not None else zero,
             "direct_bound": evaluation.direct_bound_lux if evaluation.direct_bound_lux is not None else zero,
             "reflected_bound": (evaluation.reflected_direct_bound_lux
                                 if evaluation.reflected_direct_bound_lux is not None else zero),
             "texture": evaluation.texture_bound_lux if evaluation.texture_bound_lux is not None else zero,
             "culling": evaluation.cull_bound_lux if getattr(evaluation, "cull_bound_lux", None) is not None else zero}
    if direct_exact is None:
        direct_exact = np.ones(Ed_lum.shape, dtype=bool)
    culled = (np.asarray(cull_bound_lux) > 0 if cull_bound_lux is not None
              else np.zeros(Ed_lum.shape, dtype=bool))
    XYZ = Ed_lum @ setup.luminaire_xyz_per_lux + gat.illuminance_lux @ setup.band_xyz_per_lux
    xy, cct = chromaticity(XYZ) if len(XYZ) else (np.zeros((0, 2)), np.zeros(0))
    out, start = [], 0
    for g in grids:  # a few grids
        sl = slice(start, start + g.n_points)
        start += g.n_points
        out.append(GridResult(
            path=g.path, points_m=g.points_m, normals=g.normals,
            illuminance_lux=Ed[sl] + Ei[sl], direct_lux=Ed[sl], indirect_lux=Ei[sl],
            ci95_lux=ci95[sl], generated=g.generated,
            extra={"XYZ": XYZ[sl], "chromaticity_xy": xy[sl], "cct_K": cct[sl],
                   **{f"ci95_{name}_lux": v[sl] for name, v in parts.items()},
                   "near_field_luminaires": [[luminaire_paths[j] for j in np.flatnonzero(r)]
                                             for r in near_field[sl]],
                   "direct_exact": direct_exact[sl].all(axis=1) & ~culled[sl].any(axis=1),
                   "direct_culled_luminaires": culled[sl].sum(axis=1),
                   "direct_sampled_luminaires": [[luminaire_paths[j] for j in np.flatnonzero(~r)]
                                                 for r in direct_exact[sl]]}))
    return out


def worst_interval(grids: list[GridResult], floor_rel: float = 1e-6) -> tuple[float, dict[str, float], str]:
    """The sensor with the widest relative 95 % interval, and the parts of its interval.

    Parameters
    ----------
    grids : list of GridResult
    floor_rel : float
        Sensors below this fraction of their grid's largest illuminance are skipped (a relative
        error of a sensor in full shadow means nothing).

    Returns
    -------
    worst_rel : float
        ci95 / E at that sensor (0 when no sensor qualifies).
    parts_rel : dict
        Each ``ci95_<part>_lux`` of that sensor divided by its E.
    where : str
        ``grid path [index]``.
    """
    best = (0.0, {}, "")
    for g in grids:  # a few grids
        E = g.illuminance_lux
        if not len(E) or E.max() <= 0:
            continue
        ok = E > floor_rel * E.max()
        rel = np.where(ok, g.ci95_lux / np.where(ok, E, 1.0), 0.0)
        i = int(np.argmax(rel))
        if rel[i] > best[0]:
            parts = {k[len("ci95_"):-len("_lux")]: float(np.asarray(v)[i] / E[i])
                     for k, v in g.extra.items() if k.startswith("ci95_") and k.endswith("_lux")}
            best = (float(rel[i]), parts, f"{g.path} [{i}]")
    return best


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder and an atomic rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a results file should be readable like any other
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
