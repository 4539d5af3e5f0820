"""Named quality presets: each is a set of knobs, every knob overridable.

The measured error and time of each preset are produced by ``benchmarks/presets.py`` and
tabulated in the README; the numbers here are settings, not claims.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .errors import InputError

__all__ = ["Quality", "PRESETS", "get_quality", "refine_quality", "part_costs", "CI95_PARTS"]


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
        Final-gather rays per sensor: the minimum; see ``gather_ray_share``.
    gather_ray_share : float
        Where the gather is cheap (few sensors) its rays are multiplied by 4 or 16 while the
        gather's rays in all stay within this share of the form-factor stage's rays
        (:func:`luxsim.gather.gather_rays_for`), dimensionless; 0 keeps ``gather_rays`` exactly.
        results.json gives the rays used (``quality.gather_rays``) and asked for
        (``quality.gather_rays_requested``).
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
    cluster_max_angle_deg : float
        Input triangles smaller than half the patch edge are clustered into patches of about the
        patch edge whose members' normals lie within this many degrees of the cluster's mean
        normal (docs/clustering.md); 0 turns clustering off (default 25; ``reference``: 0).
    light_cull : float
        Many-light culling (:mod:`luxsim.transport.light_culling`), dimensionless: at every patch
        point and sensor the luminaires whose influence bounds sum to at most this fraction of
        the computed direct illuminance are skipped (the skipped part is a bound in ci95_lux,
        ``ci95_culling_lux``); 0 evaluates every pair (``reference``).
    light_roulette : float
        With culling, Russian roulette of the patches' minor luminaires
        (:func:`luxsim.transport.light_culling.culled_direct`), dimensionless: a kept pair whose
        estimated value is ``rel`` < this share of the patch point's largest is evaluated with
        probability ``rel / share`` and weighted by its inverse -- unbiased, sampled, for the
        patches' direct term only (sensors never), in scenes of at least
        :data:`~luxsim.transport.direct.ROULETTE_MIN_LUMINAIRES` luminaires; 0 off (draft 0.125,
        every other preset 0).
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
    cluster_max_angle_deg: float = 25.0
    light_cull: float = 0.0
    light_roulette: float = 0.0
    gather_ray_share: float = 1.0

    def to_dict(self) -> dict:
        return asdict(self)


PRESETS: dict[str, Quality] = {
    "draft": Quality(
        name="draft", patch_edge_m=0.5, min_divisions=6, rays_per_patch=64, gather_rays=256,
        emitter_subdivision=3, shadow_samples=4, direct_points_per_patch=1, tolerance=1e-4,
        band_tolerance=0.02, sensor_shadow_rays=64, light_cull=2e-2, light_roulette=0.125),
    "standard": Quality(
        name="standard", patch_edge_m=0.25, min_divisions=10, rays_per_patch=256, gather_rays=1024,
        emitter_subdivision=4, shadow_samples=8, direct_points_per_patch=4, tolerance=1e-6,
        band_tolerance=0.005, adaptive_levels=1, sensor_shadow_rays=2048, light_cull=5e-3),
    "high": Quality(
        name="high", patch_edge_m=0.15, min_divisions=16, rays_per_patch=1024, gather_rays=4096,
        emitter_subdivision=6, shadow_samples=16, direct_points_per_patch=9, tolerance=1e-7,
        band_tolerance=0.002, adaptive_levels=2, sensor_shadow_rays=4096, light_cull=2e-3),
    "reference": Quality(
        name="reference", patch_edge_m=0.1, min_divisions=24, rays_per_patch=2048, gather_rays=16384,
        emitter_subdivision=8, shadow_samples=32, direct_points_per_patch=9, tolerance=1e-9,
        band_tolerance=0.0005, adaptive_levels=2, adaptive_threshold=0.1, sensor_shadow_rays=4096,
        cluster_max_angle_deg=0.0, light_cull=0.0),
}


#: Solver and form-factor method names a Quality may name (kept equal to the registries
#: luxsim.radiosity.METHODS + "auto" and luxsim.transport.formfactors.FORM_FACTOR_METHODS by a
#: test; this module sits below both and cannot import them).
SOLVER_NAMES = ("auto", "krylov", "gauss-seidel", "jacobi", "progressive", "hierarchical")
FORM_FACTOR_METHOD_NAMES = ("monte-carlo", "hemicube", "analytic")

#: knob -> (kind, lower bound, lower bound inclusive?, upper bound or None)
_DOMAINS: dict[str, tuple[str, float, bool, float | None]] = {
    "patch_edge_m": ("float", 0.0, False, None),
    "min_divisions": ("int", 1, True, None),
    "rays_per_patch": ("int", 1, True, None),
    "gather_rays": ("int", 1, True, None),
    "emitter_subdivision": ("int", 1, True, None),
    "shadow_samples": ("int", 1, True, None),
    "direct_points_per_patch": ("int", 1, True, None),
    "tolerance": ("float", 0.0, False, 1.0),
    "band_tolerance": ("float", 0.0, False, 1.0),
    "adaptive_levels": ("int", 0, True, 8),
    "adaptive_threshold": ("float", 0.0, False, None),
    "hemicube_resolution": ("int", 2, True, 4096),
    "sensor_shadow_rays": ("int", 1, True, None),
    "cluster_max_angle_deg": ("float", 0.0, True, 60.0),
    "light_cull": ("float", 0.0, True, 0.5),
    "light_roulette": ("float", 0.0, True, 1.0),
    "gather_ray_share": ("float", 0.0, True, None),
}


def _flag(knob: str) -> str:
    """The command-line flag of a knob (``patch_edge_m`` -> ``--patch-edge``)."""
    name = {"form_factor_method": "form-factors", "cluster_max_angle_deg": "cluster-max-angle"}.get(
        knob, knob.removesuffix("_m").replace("_", "-"))
    return f"--{name}"


def _check_knob(knob: str, value) -> None:
    if knob == "solver":
        if value not in SOLVER_NAMES:
            raise InputError(_flag(knob), f"unknown solver {value!r}; choose one of {', '.join(SOLVER_NAMES)}")
        return
    if knob == "form_factor_method":
        if value not in FORM_FACTOR_METHOD_NAMES:
            raise InputError(_flag(knob), f"unknown method {value!r}; choose one of {', '.join(FORM_FACTOR_METHOD_NAMES)}")
        return
    if knob not in _DOMAINS:
        return
    kind, lo, lo_incl, hi = _DOMAINS[knob]
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if ok and kind == "int":
        ok = float(value).is_integer()
    ok = ok and np.isfinite(float(value)) and (value >= lo if lo_incl else value > lo) and (hi is None or value <= hi)
    if not ok:
        op = ">=" if lo_incl else ">"
        want = (f"an integer {op} {lo:g}" if kind == "int" else f"a number {op} {lo:g}") + (f" and <= {hi:g}" if hi else "")
        raise InputError(_flag(knob), f"must be {want}, got {value!r}")


def get_quality(name: str | Quality = "standard", **overrides) -> Quality:
    """Look up a preset by name and apply knob overrides (``None`` values are ignored).

    Every override is checked against its domain (a ray count is an integer >= 1, a tolerance
    lies in (0, 1], a patch edge is a finite length > 0, names are known ones).

    Raises
    ------
    InputError
        Unknown preset or knob, or a value outside its domain (naming the command-line flag).
    """
    q = name if isinstance(name, Quality) else PRESETS.get(str(name))
    if q is None:
        raise InputError(f"--quality {name}", f"unknown quality preset; choose one of {', '.join(PRESETS)}")
    known = {f.name for f in fields(Quality)}
    bad = set(overrides) - known
    if bad:
        raise InputError("quality", f"unknown knob(s) {sorted(bad)}; known: {sorted(known - {'name'})}")
    ov = {k: v for k, v in overrides.items() if v is not None}
    for knob, value in ov.items():
        _check_knob(knob, value)
    return replace(q, **ov) if ov else q


#: The parts of a sensor's ci95 (relative to its illuminance) and the knob each one is refined by.
#: Sampled parts (combined in quadrature) shrink as 1/sqrt(rays); the mesh part as the patch edge
#: (order 1, luxsim.error_budget.MESH_ORDER); the band part with the band tolerance.
CI95_PARTS: dict[str, str] = {
    "gather": "gather_rays",
    "form_factor": "rays_per_patch",
    "shadow": "sensor_shadow_rays",
    "mesh": "patch_edge_m",
    "band": "band_tolerance",
    "culling": "light_cull",
}

#: Bound parts of ci95 no knob refines (the photometric quadrature, docs/direct-light.md): they
#: count in the total, so a target they alone exceed stops with "nothing left to refine".
UNREFINED_BOUNDS = ("direct_bound", "reflected_bound")

#: A refinement step multiplies a ray count by at most this (and divides the patch edge by at
#: most its square root), so one step never costs more than ~16x the last.
MAX_STEP = 16


def _pow4_at_least(x: float) -> int:
    """The smallest power of 4 >= x (>= 1): stratified patterns stay square."""
    k = 1
    while k < x:
        k *= 4
    return k


#: What each part's refinement costs, as stages of ``Results.timings_s`` whose time grows as
#: 1 / k^2 when the part is shrunk by k (rays x 1/k^2; patches x 1/k^2 for the mesh part).
PART_COST_STAGES: dict[str, tuple[str, ...]] = {
    "gather": ("gather_rays", "results"),
    "form_factor": ("form_factors",),
    "shadow": ("direct",),
    "mesh": ("mesh", "adaptive", "direct", "form_factors", "solve", "mesh_error", "gather_rays"),
    "band": ("spectral", "solve"),
    "culling": ("direct",),
}


def part_costs(timings_s: dict[str, float]) -> dict[str, float]:
    """Seconds each ci95 part's knob cost in a run (:data:`PART_COST_STAGES`), at least 1 % of the run."""
    total = float(sum(v for k, v in timings_s.items() if k != "total")) or 1.0
    return {p: max(float(sum(timings_s.get(s, 0.0) for s in stages)), 0.01 * total)
            for p, stages in PART_COST_STAGES.items()}


#: A gather-only step is planned when it is predicted to bring ci95 within this share of the target
#: (the full plan aims at 0.8): its prediction is close (the mesh part does not change, the gather
#: part shrinks as 1 / sqrt(m)), and a miss costs one more cheap step.
GATHER_ONLY_MARGIN = 0.95


def _gather_only_factor(parts_rel: dict[str, float], budget_rel: float) -> int | None:
    """The smallest gather-ray multiplier m (4 or 16) that is predicted to bring ci95 within
    ``budget_rel``, or None.

    The gather part shrinks as 1 / sqrt(m); the form-factor and shadow parts and the bounds stay.
    So does the mesh part: a gather-only step compares the fine mesh with its 2h and 4h companions
    along the rays they were gathered with (:attr:`luxsim.prepared.PreparedScene.mesh_gather_hits`),
    so its patch-size estimate is the last step's exactly.  A prediction only: the step's own ci95
    decides whether the target is met.
    """
    g = float(parts_rel.get("gather", 0.0))
    if g <= 0:
        return None
    other2 = sum(float(parts_rel.get(p, 0.0)) ** 2 for p in ("form_factor", "shadow"))
    fixed = sum(float(parts_rel.get(p, 0.0)) for p in ("mesh", "band") + UNREFINED_BOUNDS)
    for mult in (4, MAX_STEP):
        if np.sqrt(g * g / mult + other2) + fixed <= budget_rel:
            return mult
    return None


def refine_quality(q: Quality, parts_rel: dict[str, float], target_rel: float, patch_edge_used_m: float,
                   costs_s: dict[str, float] | None = None) -> tuple[Quality, dict[str, tuple[float, float]]]:
    """The next settings for ``--target-error``: shrink the parts of the widest interval at least cost.

    ci95 = sqrt(gather^2 + form_factor^2 + shadow^2) + mesh + band + culling + the bounds no knob refines
    (:data:`UNREFINED_BOUNDS`; all relative at the worst sensor).  The plan shrinks each part ``p``
    of size ``v_p`` by a factor ``k_p <= 1`` so that ``sum k_p v_p`` (the parts added linearly, an
    upper bound of the quadrature) is 0.8 x the target, at the least cost ``sum c_p / k_p^2``
    (``c_p`` the time the part's knob cost in the run just made, :func:`part_costs`; rays and
    patches grow as 1 / k^2): Lagrange gives ``k_p = mu (c_p / v_p)^(1/3)``, so a cheap part (a
    few gather rays) is shrunk more than an expensive one (the mesh).  Parts under 5 % of the
    whole, and the unrefined bounds, keep their size (unless they alone exceed the budget: then
    every part is refined).  Ray counts x (1 / k)^2 (a power of 4, at
    most ``MAX_STEP``), the patch edge halved (whatever k: the last step's mesh and its 2h companion are
    then the new 2h and 4h companions, so the step prepares one mesh, not three), the band tolerance and light_cull x k;
    a part with k > 0.9 is left alone.  Without ``costs_s`` every part costs the same.

    First, though, a gather-only step is tried: when more final-gather rays alone (x4 or x16, the
    fewer the better) are predicted to bring the ci95 as it is computed -- the sampled parts in
    quadrature, the rest added, the mesh part unchanged
    (:func:`_gather_only_factor`) -- within :data:`GATHER_ONLY_MARGIN` x the target, only ``gather_rays`` changes.  Such a step reuses the mesh,
    the direct light and the form factors (:mod:`luxsim.regather`), so it costs a fraction of any
    step that touches them.

    Parameters
    ----------
    q : Quality
        The settings of the run just made.
    parts_rel : dict
        Keys of :data:`CI95_PARTS` -> that part's size at the worst sensor, relative.
    target_rel : float
        The target relative 95 % half-width.
    patch_edge_used_m : float
        The patch edge that run used, metres (may be below ``q.patch_edge_m`` for small scenes).
    costs_s : dict, optional
        Part -> seconds its knob cost in that run (:func:`part_costs` of its ``timings_s``).

    Returns
    -------
    Quality
        The refined settings (``q`` itself when nothing is worth refining).
    changes : dict
        knob -> (old, new).
    """
    sampled = float(np.sqrt(sum(parts_rel.get(p, 0.0) ** 2 for p in ("gather", "form_factor", "shadow"))))
    total = sampled + sum(parts_rel.get(p, 0.0) for p in ("mesh", "band", "culling") + UNREFINED_BOUNDS)
    if total <= target_rel or total <= 0:
        return q, {}
    gather_only = _gather_only_factor(parts_rel, GATHER_ONLY_MARGIN * target_rel)
    if gather_only:
        value = int(q.gather_rays) * gather_only
        return replace(q, gather_rays=value), {"gather_rays": (float(q.gather_rays), float(value))}
    budget = 0.8 * target_rel - sum(parts_rel.get(p, 0.0) for p in UNREFINED_BOUNDS)
    active = {p: float(parts_rel.get(p, 0.0)) for p in CI95_PARTS if parts_rel.get(p, 0.0) >= 0.05 * total}
    rest = budget - sum(float(parts_rel.get(p, 0.0)) for p in CI95_PARTS if p not in active)
    if rest <= 0:  # the small parts alone exceed the budget (a very small target): refine them too
        active = {p: float(parts_rel.get(p, 0.0)) for p in CI95_PARTS if parts_rel.get(p, 0.0) > 0}
        rest = budget
    budget = rest
    if budget <= 0 or not active:
        return q, {}
    cost = {p: max(float((costs_s or {}).get(p, 1.0)), 1e-9) for p in active}
    k: dict[str, float] = {}
    for _ in range(len(active)):  # parts that need no shrinking (k >= 1) keep their size and budget
        free = [p for p in active if p not in k]
        mu = budget / sum(active[p] * (cost[p] / active[p]) ** (1 / 3) for p in free)
        trial = {p: mu * (cost[p] / active[p]) ** (1 / 3) for p in free}
        done = {p: 1.0 for p, v in trial.items() if v >= 1.0}
        if not done:
            k.update(trial)
            break
        k.update(done)
        budget -= sum(active[p] for p in done)
    changes: dict[str, tuple[float, float]] = {}
    new: dict[str, float] = {}
    for part, kp in k.items():
        if kp > 0.9:
            continue
        knob = CI95_PARTS[part]
        old = getattr(q, knob)
        if part == "mesh":  # halved, whatever k: the last two meshes are then the next companions
            value = 0.5 * patch_edge_used_m  # (luxsim.regather.halves_the_mesh), so a step costs one mesh
            new[knob] = value
            new["min_divisions"] = 1  # the edge is now set explicitly
        elif part in ("band", "culling"):
            value = old * kp
            new[knob] = value
        else:
            value = int(old) * min(_pow4_at_least(1.0 / kp ** 2), MAX_STEP)
            new[knob] = value
        changes[knob] = (float(old if part != "mesh" else patch_edge_used_m), float(value))
    return (replace(q, **new) if new else q), changes
