"""Named quality presets: each is a set of knobs, every knob overridable.

The measured error and time of each preset are produced by ``benchmarks/presets.py`` and
tabulated in the README; the numbers here are settings, not claims.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

from .errors import InputError

__all__ = ["Quality", "PRESETS", "get_quality"]


@dataclass(frozen=True, kw_only=True)
class Quality:
    """Knobs of one solve.

    Attributes
    ----------
    name : str
    patch_edge_m : float
        Largest patch size, metres: the cell side where a surface is a parallelogram (rooms:
        walls, floors, ceilings are gridded into cells of two triangles), the longest edge for
        other triangles.
    min_divisions : int
        The patch edge is also at most (scene bounding-box diagonal) / min_divisions, so small
        scenes (a Cornell box) are not left with one patch per wall.
    rays_per_patch : int
        Form-factor rays per patch.
    gather_rays : int
        Final-gather rays per sensor.
    emitter_subdivision : int
        Area emitters are split n per side for direct light (penumbra resolution).
    shadow_samples : int
        Shadow rays per receiver towards a spherical luminaire.
    direct_points_per_patch : int
        Receiver points per patch for its direct illuminance (1 = centroid).
    solver : str
        Radiosity solver name (``auto``, ``krylov``, ``gauss-seidel``, ``jacobi``, ``progressive``).
    tolerance : float
        Relative residual (unshot reflected flux) at which the solver stops.
    band_tolerance : float
        Largest relative change of an inter-reflection proxy that band-averaging may cause.
    adaptive_levels : int
        Rounds of adaptive subdivision at illuminance gradients (0 = uniform mesh only).
    adaptive_threshold : float
        A patch is split when the direct illuminance at its corners differs from its centre by
        more than this fraction of (its illuminance + 5 % of the scene mean).
    form_factor_method : str
        ``monte-carlo`` (default), ``hemicube`` or ``analytic`` (small scenes only).
    hemicube_resolution : int
        Hemicube top-face resolution (pixels per side) for ``hemicube``.
    sensor_shadow_rays : int
        Shadow rays from each sensor towards each area or spherical luminaire (sensors are few,
        so they get many more than patches: penumbrae at sensors are resolved, and their noise
        is part of ci95_lux).
    """

    name: str
    patch_edge_m: float
    min_divisions: int
    rays_per_patch: int
    gather_rays: int
    emitter_subdivision: int
    shadow_samples: int
    direct_points_per_patch: int
    solver: str = "auto"
    tolerance: float = 1e-6
    band_tolerance: float = 0.005
    adaptive_levels: int = 0
    adaptive_threshold: float = 0.15
    form_factor_method: str = "monte-carlo"
    hemicube_resolution: int = 64
    sensor_shadow_rays: int = 256

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Quality] = {
    "draft": Quality(
        name="draft", patch_edge_m=0.5, min_divisions=6, rays_per_patch=64, gather_rays=256,
        emitter_subdivision=3, shadow_samples=4, direct_points_per_patch=1, tolerance=1e-4,
        band_tolerance=0.02, sensor_shadow_rays=64),
    "standard": Quality(
        name="standard", patch_edge_m=0.25, min_divisions=10, rays_per_patch=256, gather_rays=1024,
        emitter_subdivision=4, shadow_samples=8, direct_points_per_patch=4, tolerance=1e-6,
        band_tolerance=0.005, adaptive_levels=1),
    "high": Quality(
        name="high", patch_edge_m=0.15, min_divisions=16, rays_per_patch=1024, gather_rays=4096,
        emitter_subdivision=6, shadow_samples=16, direct_points_per_patch=9, tolerance=1e-7,
        band_tolerance=0.002, adaptive_levels=2, sensor_shadow_rays=1024),
    "reference": Quality(
        name="reference", patch_edge_m=0.1, min_divisions=24, rays_per_patch=2048, gather_rays=16384,
        emitter_subdivision=8, shadow_samples=32, direct_points_per_patch=9, tolerance=1e-9,
        band_tolerance=0.0005, adaptive_levels=2, adaptive_threshold=0.1, sensor_shadow_rays=4096),
}


def get_quality(name: str | Quality = "standard", **overrides) -> Quality:
    """Look up a preset by name and apply knob overrides (``None`` values are ignored).

    Raises
    ------
    InputError
        Unknown preset or knob.
    """
    q = name if isinstance(name, Quality) else PRESETS.get(str(name))
    if q is None:
        raise InputError(f"--quality {name}", f"unknown quality preset; choose one of {', '.join(PRESETS)}")
    known = {f.name for f in fields(Quality)}
    bad = set(overrides) - known
    if bad:
        raise InputError("quality", f"unknown knob(s) {sorted(bad)}; known: {sorted(known - {'name'})}")
    ov = {k: v for k, v in overrides.items() if v is not None}
    return replace(q, **ov) if ov else q
