"""Discomfort glare: the CIE Unified Glare Rating at observers, and the tabular UGR of a luminaire.

UGR (CIE 117:1995, "Discomfort glare in interior lighting", eq. 4.1)::

    UGR = 8 log10( 0.25 / L_b * sum_i L_i^2 omega_i / p_i^2 )

* ``L_i``: luminance of luminaire i's luminous area in the direction of the eye, cd/m^2 =
  I(towards the eye) / A_p, the intensity from its photometry (:mod:`luxsim.luminaires`) over the
  luminous area projected towards the eye (a Lambertian emitter: its own luminance Phi / (pi A)).
* ``omega_i``: solid angle of the luminous area at the eye, sr = A_p / d^2 (CIE 117's small-source
  definition) times the fraction of the luminous area visible from the eye (shadow rays to 16
  points on it).
* ``p_i``: the Guth position index, from the closed form of Levin (R. E. Levin, "Position index
  in VCP calculations", J. IES 4 (1975) 99-105; also IESNA Lighting Handbook, 9th ed., ch. 4)::

      ln p = (35.2 - 0.31889 tau - 1.22 exp(-2 tau / 9)) 1e-3 sigma
             + (21 + 0.26667 tau - 0.002963 tau^2) 1e-5 sigma^2

  tau = angle (deg) of the plane through the line of sight and the source from the vertical,
  sigma = angle (deg) between the line of sight and the direction of the source.  CIE 117 tabulates
  p (its Table 4.1, over H/R 0..1.9 and T/R 0..3); Levin's fit of Guth's plot differs from it by at
  most about 12 % in p (0.8 UGR at worst for a single source).  As CIE 117 sec. 4.5 recommends,
  sources outside the table's range (T/R > 3, H/R > 1.9) and below the line of sight are ignored;
  the table's voids (sources hidden by brows) are not modelled.
* ``L_b``: background luminance, cd/m^2 = E_ind / pi, with E_ind the inter-reflected (not the
  direct) illuminance at the eye on the plane facing the view direction (the solved gather,
  :mod:`luxsim.observers`).

The 95 % interval of UGR is that of E_ind (UGR(E_ind -+ ci95), half-width the larger side) plus
the position-index bound (Levin's fit vs CIE 117's table: 0.89 UGR, :data:`POSITION_INDEX_UGR_BOUND`);
L and omega are closed forms of the photometry and the geometry.

Tabular UGR (:func:`tabular_ugr`): the standard room of CIE 190:2010 ("Calculation and
presentation of unified glare rating tables for indoor lighting luminaires"): a room 4H x 8H,
H = 2 m between the eye plane and the luminaire plane (the table is scale-free in H), reflectances
ceiling 0.7 / walls 0.5 / floor cavity (the eye plane) 0.2, luminaires at spacing-to-height ratio
1 centred in H x H cells, the observer at the middle of a wall looking horizontally along the
room, viewed crosswise (the luminaire's C0 axis, local X, across the line of sight) and endwise
(local X along it).  The background comes from luxsim's own radiosity solve of that room
(:func:`_room_background`: unoccluded direct light, Monte Carlo form factors, Krylov, a final
gather at the eye) instead of CIE 190's flux-transfer formulae (both assume Lambertian surfaces;
the solve does not assume uniform walls).
"""

from __future__ import annotations

import numpy as np

from .luminaires import luminaire_model, opening_subsources
from .raycast import RayCaster
from .scene import Luminaire, Material, Scene, Surfaces

__all__ = ["guth_position_index", "ugr_from_terms", "glare_terms", "observer_results", "tabular_ugr",
           "TABULAR_ROOM", "T_OVER_R_MAX", "H_OVER_R_MAX"]

#: CIE 117:1995 sec. 4.5: sources with T/R beyond 3 are ignored; Table 4.1 ends at H/R = 1.9.
T_OVER_R_MAX = 3.0
H_OVER_R_MAX = 1.9
_VIS_SIDE = 4  # 4 x 4 visibility points per luminous area


def guth_position_index(tau_deg: np.ndarray, sigma_deg: np.ndarray) -> np.ndarray:
    """Guth position index p (Levin 1975 closed form; CIE 117:1995, IESNA Handbook).

    Parameters
    ----------
    tau_deg : array_like
        Angle from the vertical of the plane containing the line of sight and the source, degrees.
    sigma_deg : array_like
        Angle between the line of sight and the line from the eye to the source, degrees.

    Returns
    -------
    ndarray
        p (dimensionless, 1 on the line of sight).
    """
    t = np.asarray(tau_deg, dtype=np.float64)
    s = np.asarray(sigma_deg, dtype=np.float64)
    return np.exp((35.2 - 0.31889 * t - 1.22 * np.exp(-2.0 * t / 9.0)) * 1e-3 * s
                  + (21.0 + 0.26667 * t - 0.002963 * t * t) * 1e-5 * s * s)


def ugr_from_terms(background_cd_m2: float, luminance_cd_m2: np.ndarray, solid_angle_sr: np.ndarray,
                   position_index: np.ndarray) -> float | None:
    """UGR = 8 log10(0.25 / L_b sum L^2 omega / p^2) (CIE 117:1995 eq. 4.1).

    Returns None when no source is in the field of view (the sum is 0) or L_b <= 0.
    """
    L = np.asarray(luminance_cd_m2, float)
    w = np.asarray(solid_angle_sr, float)
    p = np.asarray(position_index, float)
    total = float(np.sum(L * L * w / (p * p)))
    if total <= 0 or not (background_cd_m2 > 0) or not np.isfinite(background_cd_m2):
        return None
    return float(8.0 * np.log10(0.25 / background_cd_m2 * total))


def _luminous_area(lum: Luminaire, to_eye: np.ndarray) -> np.ndarray:
    """Luminous area projected towards unit directions ``to_eye`` (E, 3) from the luminaire, m^2."""
    model = luminaire_model(lum)
    t = lum.triangles_m
    if len(t):
        cr = 0.5 * np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])  # area x emitting normal (front)
        proj = to_eye @ cr.T                                       # (E, M)
        if model.name == "area":
            ap = (np.abs(proj) if lum.two_sided else np.maximum(proj, 0.0)).sum(axis=1)
        else:  # a photometric opening: a flat luminous area seen from either side, + its height
            ap = np.abs(proj).sum(axis=1)
            web = lum.distribution
            h = abs(float(getattr(web, "opening_m", (0, 0, 0))[2])) if web is not None else 0.0
            if h > 0:
                ext = np.ptp(t.reshape(-1, 3) @ lum.frame, axis=0)  # extents along local X, Y
                loc = to_eye @ lum.frame
                ap = ap + h * (ext[1] * np.abs(loc[:, 0]) + ext[0] * np.abs(loc[:, 1]))
        return ap
    if lum.radius_m > 0:
        return np.full(len(to_eye), np.pi * lum.radius_m ** 2)
    return np.zeros(len(to_eye))


def _centre(lum: Luminaire) -> np.ndarray:
    t = lum.triangles_m
    if not len(t):
        return lum.position_m
    a = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    return (a[:, None] * t.mean(axis=1)).sum(axis=0) / max(a.sum(), 1e-300)


def glare_terms(eyes_m: np.ndarray, view_dirs: np.ndarray, up: np.ndarray, luminaires: list[Luminaire],
                caster: RayCaster | None) -> dict[str, np.ndarray]:
    """Each luminaire's UGR terms at each eye (vectorised over eyes, a loop over luminaires).

    Parameters
    ----------
    eyes_m, view_dirs : ndarray (E, 3)
        Eye positions (world m) and unit lines of sight.
    up : ndarray (3,)
    luminaires : list of Luminaire
    caster : RayCaster or None
        Occluders between eye and luminaire (None: none).

    Returns
    -------
    dict of ndarray (E, n_luminaires)
        ``luminance_cd_m2``, ``solid_angle_sr``, ``guth_p``, ``tau_deg``, ``sigma_deg``,
        ``visible_fraction`` and ``in_field`` (bool: above the line of sight, in front, within
        CIE 117's T/R <= 3 and H/R <= 1.9, with a luminous area).
    """
    eyes = np.asarray(eyes_m, float).reshape(-1, 3)
    v = np.asarray(view_dirs, float).reshape(-1, 3)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    upv = np.asarray(up, float) / np.linalg.norm(up)
    u_up = upv[None] - (v @ upv)[:, None] * v            # up, made orthogonal to each line of sight
    nu = np.linalg.norm(u_up, axis=1, keepdims=True)
    alt = np.cross(v, np.array([1.0, 0.0, 0.0]) if abs(upv[0]) < 0.9 else np.array([0.0, 1.0, 0.0]))
    with np.errstate(invalid="ignore", divide="ignore"):  # alt is used only where the view is vertical
        u_up = np.where(nu > 1e-9, u_up / np.maximum(nu, 1e-300), alt / np.linalg.norm(alt, axis=1, keepdims=True))
    right = np.cross(v, u_up)
    E, J = len(eyes), len(luminaires)
    out = {k: np.zeros((E, J)) for k in ("luminance_cd_m2", "solid_angle_sr", "guth_p", "tau_deg",
                                         "sigma_deg", "visible_fraction")}
    out["guth_p"][:] = 1.0
    out["in_field"] = np.zeros((E, J), dtype=bool)
    for j, lum in enumerate(luminaires):  # few luminaires; vectorised over eyes
        model = luminaire_model(lum)
        c = _centre(lum)
        d = c[None] - eyes
        dist = np.linalg.norm(d, axis=1)
        u = d / np.maximum(dist, 1e-300)[:, None]
        R = np.einsum("ec,ec->e", u, v)
        H = np.einsum("ec,ec->e", u, u_up)
        T = np.abs(np.einsum("ec,ec->e", u, right))
        ap = _luminous_area(lum, -u)
        I = model.intensity_cd(-u) if model.name != "area" else None
        if model.name == "area":
            area = lum.emitting_area_m2
            L = np.full(E, lum.flux_lm / (np.pi * area) if area > 0 else 0.0)
            L = np.where(ap > 0, L, 0.0)
        else:
            L = np.where(ap > 0, I / np.maximum(ap, 1e-300), 0.0)
        ok = (R > 1e-9) & (H >= 0) & (T <= T_OVER_R_MAX * R) & (H <= H_OVER_R_MAX * R) & (ap > 0) & (L > 0)
        vis = np.ones(E)
        if caster is not None and caster.n_triangles and ok.any():
            idx = np.flatnonzero(ok)
            if len(lum.triangles_m):
                src, wt = opening_subsources(lum, _VIS_SIDE)
            else:
                src, wt = c[None], np.ones(1)
            o = np.repeat(eyes[idx], len(src), axis=0)
            tg = np.tile(src, (len(idx), 1))
            blocked = caster.occluded(o, tg).reshape(len(idx), len(src))
            vis[idx] = (~blocked * wt[None]).sum(axis=1)
        tau = np.degrees(np.arctan2(T, np.maximum(H, 0.0)))
        sigma = np.degrees(np.arccos(np.clip(R, -1.0, 1.0)))
        out["luminance_cd_m2"][:, j] = L
        out["solid_angle_sr"][:, j] = ap * vis / np.maximum(dist, 1e-300) ** 2
        out["guth_p"][:, j] = guth_position_index(tau, sigma)
        out["tau_deg"][:, j] = tau
        out["sigma_deg"][:, j] = sigma
        out["visible_fraction"][:, j] = vis
        out["in_field"][:, j] = ok & (vis > 0)
    return out


#: Relative error bound of Levin's closed form against CIE 117's Table 4.1 position index (module doc).
POSITION_INDEX_REL_BOUND = 0.12
#: Its bound on UGR: every p off by at most a factor (1 -+ 0.12) scales sum L^2 w / p^2 by at most
#: (1 - 0.12)^-2, so UGR = 8 log10(...) moves by at most -16 log10(0.88) = 0.89.
POSITION_INDEX_UGR_BOUND = float(-16.0 * np.log10(1.0 - POSITION_INDEX_REL_BOUND))


def _ugr_with_interval(Lb: float, ci_Lb: float, L, w, p) -> tuple[float | None, float | None]:
    """UGR and its 95 % half-width: the background's interval (sampled) plus the position-index
    bound :data:`POSITION_INDEX_UGR_BOUND` (Levin's fit vs CIE 117's table)."""
    ugr = ugr_from_terms(Lb, L, w, p)
    if ugr is None:
        return None, None
    hi = ugr_from_terms(Lb - ci_Lb, L, w, p) if Lb - ci_Lb > 0 else None
    lo = ugr_from_terms(Lb + ci_Lb, L, w, p)
    if hi is None:
        return ugr, float("inf")
    return ugr, float(max(hi - ugr, ugr - lo)) + POSITION_INDEX_UGR_BOUND


def observer_results(observer_grids: list, luminaires: list[Luminaire], up: np.ndarray,
                     caster: RayCaster | None) -> list[dict]:
    """UGR at every observer eye (results.json ``observers``).

    Parameters
    ----------
    observer_grids : list of GridResult
        The observers' eyes solved as sensors facing the view direction (their indirect lux is
        E_ind; their ``ci95_*_lux`` extras give its interval).
    luminaires : list of Luminaire
    up : ndarray (3,)
    caster : RayCaster or None

    Returns
    -------
    list of dict
        One per eye: ``path``, ``index``, ``position_m``, ``view_dir``, ``ugr``, ``ugr_ci95``,
        ``background_luminance_cd_m2``, ``luminaires`` (those in the field of view: ``path``,
        ``luminance_cd_m2``, ``solid_angle_sr``, ``guth_p``).
    """
    out = []
    for g in observer_grids:  # a few observer prims
        terms = glare_terms(g.points_m, g.normals, up, luminaires, caster)
        ex = g.extra
        zero = np.zeros(len(g.points_m))
        ci_ind = (np.hypot(np.asarray(ex.get("ci95_gather_lux", zero)), np.asarray(ex.get("ci95_form_factor_lux", zero)))
                  + np.asarray(ex.get("ci95_mesh_lux", zero)) + np.asarray(ex.get("ci95_band_lux", zero)))
        for i in range(len(g.points_m)):  # one record per eye (few)
            Lb = float(g.indirect_lux[i]) / np.pi
            sel = terms["in_field"][i]
            ugr, ci = _ugr_with_interval(Lb, float(ci_ind[i]) / np.pi, terms["luminance_cd_m2"][i, sel],
                                         terms["solid_angle_sr"][i, sel], terms["guth_p"][i, sel])
            out.append({
                "path": g.path, "index": i, "position_m": g.points_m[i].tolist(), "view_dir": g.normals[i].tolist(),
                "ugr": ugr, "ugr_ci95": ci, "background_luminance_cd_m2": Lb,
                "background_luminance_ci95_cd_m2": float(ci_ind[i]) / np.pi,
                "luminaires": [{"path": luminaires[j].path,
                                "luminance_cd_m2": float(terms["luminance_cd_m2"][i, j]),
                                "solid_angle_sr": float(terms["solid_angle_sr"][i, j]),
                                "guth_p": float(terms["guth_p"][i, j])} for j in np.flatnonzero(sel)],
            })
    return out


#: Patch edge of the standard room's coarser solve, in units of H; a second solve at half of it
#: and order-1 Richardson extrapolation give the background (the office panel with
#: downlight_lambertian.ies, crosswise: UGR 21.79 / 21.97 / 22.05 at H/2, H/4, H/8; extrapolated
#: from (H/2, H/4) 22.15, from (H/4, H/8) 22.13).  The extrapolation step is added to the
#: interval as a bound.
TABULAR_PATCH_EDGE_H = 0.5

_TABULAR_CACHE: dict = {}  # per process: a photometric file's table is computed once
TABULAR_RAYS_PER_PATCH = 64
TABULAR_GATHER_RAYS = 4096
#: Far-field tolerance of the standard room's direct light to patches (as the scenes' patches).
#: The bound left is carried through the room's inter-reflection by one more solve and added to the
#: background's interval (office panel, crosswise: ci95 1.11 -> 1.28 UGR; it was left out before).
#: At 1e-1 the table costs 2.1 s instead of 3.2 s and moves by 0.004 UGR, but its stated bound
#: widens the ci95 to 1.90 UGR: not worth it.
TABULAR_FAR_FIELD_TOLERANCE = 1e-2

#: The standard room of the tabular UGR (CIE 190:2010), in units of H.
TABULAR_ROOM = {"X_H": 4.0, "Y_H": 8.0, "H_m": 2.0, "spacing_to_height": 1.0,
                "reflectance_ceiling": 0.7, "reflectance_walls": 0.5, "reflectance_floor_cavity": 0.2}


def _room_surfaces(X: float, Y: float, H: float) -> Surfaces:
    v = np.array([[x, y, z] for x in (0, X) for y in (0, Y) for z in (0, H)], float)
    quads = np.array([[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]])
    mat = np.array([2, 2, 2, 2, 0, 1])  # walls, walls, walls, walls, floor cavity, ceiling
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return Surfaces(v, tri, np.concatenate([mat, mat]), np.concatenate([np.arange(6)] * 2),
                    ["/UGRRoom/WallX0", "/UGRRoom/WallX1", "/UGRRoom/WallY0", "/UGRRoom/WallY1",
                     "/UGRRoom/FloorCavity", "/UGRRoom/Ceiling"])


def _copies(lum: Luminaire, X: float, Y: float, H: float, S: float, endwise: bool) -> list[Luminaire]:
    F = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) if endwise else np.eye(3)
    local_tris = (lum.triangles_m - lum.position_m) @ lum.frame  # world -> the luminaire's frame
    zmax = float(local_tris[..., 2].max()) if len(local_tris) else 0.0
    out = []
    for i, x in enumerate(np.arange(S / 2, X, S)):  # 32 copies
        for k, y in enumerate(np.arange(S / 2, Y, S)):
            p = np.array([x, y, H - 1e-3 - max(zmax, 0.0)])
            out.append(Luminaire(f"/UGRRoom/L_{i}_{k}", lum.kind, lum.flux_lm, position_m=p, frame=F,
                                 triangles_m=local_tris @ F.T + p if len(local_tris) else np.zeros((0, 3, 3)),
                                 radius_m=lum.radius_m, two_sided=lum.two_sided, distribution=lum.distribution))
    return out


def _room_background(scene: Scene, eye: np.ndarray, view: np.ndarray, edge_m: float, seed: int
                     ) -> tuple[float, float, float]:
    """Inter-reflected illuminance at the eye of the empty standard room, its standard error and
    the bound of its quadrature error, lx.

    A lean solve (the room is an empty box: unoccluded direct light, Monte Carlo form factors made
    reciprocal and closed, Krylov): mesh, direct light on the patches (far-field tolerance
    :data:`TABULAR_FAR_FIELD_TOLERANCE`; its bound solved for as a source of its own, which bounds
    what it does to the eye since the transport is linear and positive), form factors, radiosity,
    final gather at the eye facing the view.
    """
    from .gather import gather_from_hits, gather_hits
    from .mesh import mesh_scene
    from .radiosity import solve_radiosity
    from .seeds import stage_rng
    from .transport.formfactors import compute_form_factors
    from .transport.patch_direct import patch_direct_illuminance
    patches = mesh_scene(scene, edge_m)
    caster = RayCaster(patches.ray_triangles())
    E0, bound = patch_direct_illuminance(patches, scene.luminaires, None, stage_rng(seed, "patch_direct"), 1, 2, 1,
                                         far_field_tolerance=TABULAR_FAR_FIELD_TOLERANCE, return_bound=True)
    E0, bound = E0.sum(axis=1, keepdims=True), bound.sum(axis=1, keepdims=True)
    ff = compute_form_factors(patches, caster, "monte-carlo", rays_per_patch=TABULAR_RAYS_PER_PATCH,
                              rng=stage_rng(seed, "form_factors_a"), closed=True, near_field=False)
    rho = np.array([m.reflectance for m in scene.materials])[patches.material_index][:, None]
    sol = solve_radiosity(ff.matrix, rho, E0, patches.areas_m2, method="krylov", tol=1e-6)
    hits = gather_hits(eye, view, patches, caster, TABULAR_GATHER_RAYS, stage_rng(seed, "gather"))
    g = gather_from_hits(hits, sol.radiosity)
    b = 0.0
    if bound.any():
        b = float(gather_from_hits(hits, solve_radiosity(ff.matrix, rho, bound, patches.areas_m2, method="krylov",
                                                         tol=1e-6).radiosity).illuminance_lux.sum())
    return float(g.illuminance_lux.sum()), float(g.stderr_total_lux[0]), b


def tabular_ugr(lum: Luminaire, seed: int = 0) -> dict | None:
    """The CIE 190:2010 standard-room UGR of a luminaire (4H x 8H, 0.7 / 0.5 / 0.2, S/H = 1).

    Parameters
    ----------
    lum : Luminaire
        A luminaire with a photometric web and a luminous opening (others: None).
    seed : int
        The room solve's seed.  The table is a property of the photometric file, so a solve
        asks for it with the default seed whatever its own: every seed of a scene quotes the same
        table, and a process computes it once per file.

    Returns
    -------
    dict or None
        ``ugr_crosswise``, ``ugr_endwise``, their ``*_ci95``, the backgrounds, the room
        (``TABULAR_ROOM``) and ``method``; None for a luminaire without photometry or luminous area.
    """
    if lum.distribution is None or not len(lum.triangles_m):
        return None
    r = TABULAR_ROOM
    H = r["H_m"]
    X, Y, S = r["X_H"] * H, r["Y_H"] * H, r["spacing_to_height"] * H
    mats = [Material("floor cavity", r["reflectance_floor_cavity"]), Material("ceiling", r["reflectance_ceiling"]),
            Material("walls", r["reflectance_walls"])]
    eye = np.array([[X / 2, 1e-3, 1e-3]])
    view = np.array([[0.0, 1.0, 0.0]])
    key = (getattr(lum.distribution, "source", id(lum.distribution)), round(lum.flux_lm, 6), lum.kind,
           ((lum.triangles_m - lum.position_m) @ lum.frame).round(9).tobytes(), lum.radius_m, lum.two_sided, seed)
    if key in _TABULAR_CACHE:
        return dict(_TABULAR_CACHE[key])
    res = dict(r)
    for name, endwise in (("crosswise", False), ("endwise", True)):
        lums = _copies(lum, X, Y, H, S, endwise)
        scene = Scene(_room_surfaces(X, Y, H), mats, lums, [], source=f"CIE 190 standard room for {lum.path}",
                      closed=True)
        (E2, s2, b2), (E1, s1, b1) = (_room_background(scene, eye, view, e * H, seed)
                                      for e in (TABULAR_PATCH_EDGE_H, 0.5 * TABULAR_PATCH_EDGE_H))  # Richardson pair
        E_ind = 2.0 * E1 - E2  # order-1 Richardson extrapolation to patch edge 0
        ci = 1.96 * float(np.hypot(2 * s1, s2)) + abs(E1 - E2) + 2.0 * b1 + b2
        t = glare_terms(eye, view, np.array([0.0, 0.0, 1.0]), lums, None)
        sel = t["in_field"][0]
        ugr, uci = _ugr_with_interval(E_ind / np.pi, ci / np.pi, t["luminance_cd_m2"][0, sel],
                                      t["solid_angle_sr"][0, sel], t["guth_p"][0, sel])
        res[f"ugr_{name}"] = ugr
        res[f"ugr_{name}_ci95"] = uci
        res[f"background_luminance_{name}_cd_m2"] = E_ind / np.pi
    res["method"] = ("CIE 190:2010 standard room 4H x 8H (H = 2 m), reflectances 0.7/0.5/0.2, S/H = 1, observer "
                     "at the middle of the short wall looking along the room; background by luxsim radiosity "
                     "(patch edges H/2 and H/4, Richardson-extrapolated; the step is in the ci95), CIE 117 formula with Levin's position index; crosswise = the "
                     "luminaire's C0 axis (local X) across the line of sight")
    _TABULAR_CACHE[key] = dict(res)
    return res
