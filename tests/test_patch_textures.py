"""Per-patch texture lookup (issue 11, item 4: ``--texture-lookup patch``).

A 2 m x 2 m floor, one-sided and alone (no inter-reflection: its patches are coplanar), under an
isotropic point source high above it: each patch's direct illuminance is the closed form
E = I h / r^3 (I = Phi / 4 pi) and its reflected luminance is L = rho E / pi exactly.  The
texture is a 64 x 64 8-bit PNG, left half (s < 0.5) one value, right half another; bilinear
between texel centres, so the texture ramps over half a texel on each side of s = 0.5.  On a
0.25 m mesh (8 x 8 cells) the patches next to the edge have the closed-form mean
rho_side -+ (rho_w - rho_b) / 64 (the ramp covers 1/16 of their width at 1/4 of the step on
average); the others are exactly their side's value.  The 2-per-texel lattice has its lines on
every texel-centre kink here, so the lookup itself is exact (to rounding).
"""

import csv
import math

import numpy as np
import OpenImageIO as oiio
import pytest
from pxr import Gf, Sdf, UsdGeom, UsdLux, UsdShade

import luxsim
import luxsim.patch_textures
from luxsim.patch_textures import patch_texture_rgb
from luxsim.mesh import mesh_scene, refine_patches
from luxsim.usd.read import read_stage

from usdtools import bind, box_room, mesh, new_stage, rect_light, sensors

H_M = 40.0          # light height, m
FLUX = 4 * math.pi * H_M ** 2 * 100.0  # 100 lx straight below
WHITE, BLACK = 230, 20  # 8-bit code values


def _srgb(code: int) -> float:
    """IEC 61966-2-1 decoding, written out here (not luxsim's)."""
    c = code / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def _png(path, left=WHITE, right=BLACK, n=64, colour=None):
    img = np.full((n, n, 3), right / 255.0)
    img[:, : n // 2] = left / 255.0
    if colour is not None:
        img[:, : n // 2] = np.asarray(colour) / 255.0
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(n, n, 3, oiio.UINT8))
    out.write_image(np.ascontiguousarray(img, dtype=np.float32))
    out.close()
    return path


def _material(stage, path, file, space=None):
    mat = UsdShade.Material.Define(stage, path)
    sh = UsdShade.Shader.Define(stage, path + "/Surface")
    sh.CreateIdAttr("UsdPreviewSurface")
    tex = UsdShade.Shader.Define(stage, path + "/Tex")
    tex.CreateIdAttr("UsdUVTexture")
    tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(str(file)))
    tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set("clamp")
    tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set("clamp")
    if space:
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(space)
    reader = UsdShade.Shader.Define(stage, path + "/St")
    reader.CreateIdAttr("UsdPrimvarReader_float2")
    reader.CreateInput("varname", Sdf.ValueTypeNames.Token).Set("st")
    tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(reader.CreateOutput("result", Sdf.ValueTypeNames.Float2))
    sh.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
    mat.CreateSurfaceOutput().ConnectToSource(sh.ConnectableAPI(), "surface")
    return mat


def _floor_stage(tmp_path, space=None, uv="vertex", colour=None, with_st=True, room=False):
    png = _png(tmp_path / "checker.png", colour=colour)
    st = new_stage(tmp_path / "floor.usda")
    if room:  # a closed 2 m box, walls and ceiling grey 0.5, a ceiling panel and a sensor grid
        box_room(st, "/World/Room", (2, 2, 2), rho=0.5)
        st.RemovePrim("/World/Room/Floor")
        rect_light(st, "/World/Panel", (1, 1, 1.99), 0.6, 0.6, flux=2000.0)
        xs = np.linspace(0.25, 1.75, 4)
        sensors(st, "/World/Grid", [(x, y, 0.8) for x in xs for y in xs])
    m = mesh(st, "/World/Floor", [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)], [4], [0, 1, 2, 3])
    if with_st:
        quad = [(0, 0), (1, 0), (1, 1), (0, 1)]
        if uv == "vertex":
            pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex")
            pv.Set([Gf.Vec2f(*t) for t in quad])
        elif uv == "uniform":  # one st per face: the whole quad reads the texture at (0.25, 0.5)
            pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "uniform")
            pv.Set([Gf.Vec2f(0.25, 0.5)])
        else:  # faceVarying, indexed
            pv = UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "faceVarying")
            pv.Set([Gf.Vec2f(*t) for t in reversed(quad)])
            pv.SetIndices([3, 2, 1, 0])
    bind(m, _material(st, "/World/Looks/Checker", png, space))
    if not room:
        light = UsdLux.SphereLight.Define(st, "/World/Lamp")
        light.CreateRadiusAttr(0.0)
        light.GetPrim().CreateAttribute("luxsim:luminousFlux", Sdf.ValueTypeNames.Float, custom=True).Set(FLUX)
        UsdGeom.Xformable(light.GetPrim()).AddTranslateOp().Set(Gf.Vec3d(1.0, 1.0, H_M))
    st.GetRootLayer().Save()
    return str(tmp_path / "floor.usda")


def _closed_form_E(c):
    r = np.sqrt((c[:, 0] - 1.0) ** 2 + (c[:, 1] - 1.0) ** 2 + H_M ** 2)
    return FLUX / (4 * math.pi) * H_M / r ** 3


def _expected_rho(corners, rw, rb):
    """Closed-form patch mean of the bilinear texture on the 8 x 8 grid of cells (1/8 in s each).

    Within a cell next to s = 0.5 (x = 1 m) the texture departs from its side's value by
    (rw - rb)/2 (1 - d/a) at the distance d from the edge (cell-local, a = half a texel = 1/16
    of the cell).  The cell's triangle with an edge on x = 1 m has area density 2 (1 - d), the
    other 2 d: their means depart by (rw - rb)(a/2 - a^2/6) and (rw - rb) a^2/6 (together a/2,
    the cell's mean (rw - rb)/64)."""
    cx = corners.mean(axis=1)[:, 0]
    rho = np.where(cx < 1.0, rw, rb)
    a = 1.0 / 16
    on_edge = (np.abs(corners[:, :, 0] - 1.0) < 1e-9).sum(axis=1)
    dep = np.where(on_edge == 2, a / 2 - a * a / 6, a * a / 6) * (rw - rb)
    next_to_edge = np.abs(cx - 1.0) < 0.25
    return np.where(next_to_edge, rho - np.sign(rho - (rw + rb) / 2) * dep, rho)


def _solve(path, lookup, **kw):
    return luxsim.solve(path, quality="draft", patch_edge_m=0.25, adaptive_levels=0, mesh_error=False,
                        texture_lookup=lookup, make_default_grid=False, **kw)


@pytest.mark.parametrize("uv", ["vertex", "faceVarying"])
def test_patch_luminance_is_rho_E_over_pi_on_each_half(tmp_path, uv):
    res = _solve(_floor_stage(tmp_path, uv=uv), "patch")
    t = res.patch_table
    c = t["centroid_m"]
    E = _closed_form_E(c)
    rw, rb = _srgb(WHITE), _srgb(BLACK)
    rho = _expected_rho(res.internals["patches"].corners_m, rw, rb)
    assert len(c) == 128 and res.patches["texture_lookup"]["textured_patches"] == 128
    # direct light: the patch mean of I h / r^3 (4 points per patch at draft) vs its centroid value:
    # second order in (patch / h), < 1e-5 here
    np.testing.assert_allclose(t["illuminance_lux"], E, rtol=1e-5)
    np.testing.assert_allclose(t["luminance_cd_m2"], rho * E / np.pi, rtol=1e-5)
    white = c[:, 0] < 0.75
    black = c[:, 0] > 1.25
    assert white.sum() == 48 and black.sum() == 48
    np.testing.assert_allclose(t["reflectance"][white], rw, rtol=1e-6)  # texels are read as float32
    np.testing.assert_allclose(t["reflectance"][black], rb, rtol=1e-6)
    # the energy balance closes: emitted = absorbed + escaped (open scene)
    assert abs(res.error["energy_balance_residual"]) < 1e-3
    assert "ci95_texture_lux" not in res.grids  # no grid asked; the error is per patch
    # the lookup is exact here (lattice lines on every kink); its estimate (from the half lattice,
    # which does not resolve the half-texel ramp) is conservative and only next to the edge
    pt = res.internals["patches"]
    est = luxsim.patch_textures.patch_texture_rgb(res.internals["scene"], pt).rgb_error[:, 0]
    assert np.all(est[white | black] < 1e-12) and np.all(est >= np.abs(t["reflectance"] - rho) - 1e-6)
    assert 0 < res.patches["texture_lookup"]["rgb_error_estimate_max"] < 0.01


def test_prim_mode_gives_the_mean_everywhere(tmp_path):
    res = _solve(_floor_stage(tmp_path), "prim")
    t = res.patch_table
    E = _closed_form_E(t["centroid_m"])
    mean = (_srgb(WHITE) + _srgb(BLACK)) / 2  # bilinear area mean over [0, 1]^2 (symmetric ramp)
    np.testing.assert_allclose(t["luminance_cd_m2"], mean * E / np.pi, rtol=1e-5)
    assert res.patches["texture_lookup"] == {"lookup": "prim"}
    # the prim's mean of the per-patch values is the prim mean (area-weighted; equal areas)
    res_p = _solve(_floor_stage(tmp_path), "patch")
    assert np.mean(res_p.patch_table["reflectance"]) == pytest.approx(mean, rel=1e-6)


def test_colour_space_is_honoured_per_patch(tmp_path):
    """The same PNG read as sRGB (decoded) and as raw (code / 255)."""
    for space, decode in (("sRGB", _srgb), ("raw", lambda c: c / 255.0)):
        d = tmp_path / space
        d.mkdir()
        sc = read_stage(_floor_stage(d, space=space))
        p = mesh_scene(sc, 0.25)
        pt = patch_texture_rgb(sc, p)
        np.testing.assert_allclose(pt.rgb[:, 0], _expected_rho(p.corners_m, decode(WHITE), decode(BLACK)), rtol=1e-6)


def test_coloured_texture_becomes_the_materials_spectrum_per_patch(tmp_path):
    """A red-orange left half: the patch's luminous reflectance under the source's SPD (D65) is
    sum rho(l) S V / sum S V with rho(l) the spectrum luxsim makes of that linear RGB for a
    material (single bounce: exact for any band set)."""
    from luxsim import spectral
    colour = (220, 90, 40)
    res = _solve(_floor_stage(tmp_path, colour=colour), "patch")
    rgb = np.array([_srgb(v) for v in colour])
    rho_l = spectral.reflectance_from_rgb(rgb).values
    S = spectral.to_reference_grid(spectral.d65()) * spectral.photopic_v()
    rho_v = float((rho_l * S).sum() / S.sum())
    t = res.patch_table
    left = t["centroid_m"][:, 0] < 0.75
    np.testing.assert_allclose(t["reflectance"][left], rho_v, rtol=1e-4)
    np.testing.assert_allclose(t["luminance_cd_m2"][left], rho_v * _closed_form_E(t["centroid_m"][left]) / np.pi,
                               rtol=1e-4)
    assert res.spectral["bands"] > 1


def test_adaptive_children_get_their_own_footprint(tmp_path):
    """Splitting the patches that straddle... (here: next to the edge) gives each child its own
    mean: the four children of a cell's triangle average to their parent (equal areas)."""
    sc = read_stage(_floor_stage(tmp_path))
    p = mesh_scene(sc, 0.25)
    parent = patch_texture_rgb(sc, p).rgb[:, 0]
    split = np.abs(p.centroids_m[:, 0] - 1.0) < 0.25
    child = refine_patches(sc, p, split)
    got = patch_texture_rgb(sc, child).rgb[:, 0]
    n_keep = int((~split).sum())
    np.testing.assert_allclose(got[:n_keep], parent[~split], rtol=1e-12)
    np.testing.assert_allclose(got[n_keep:].reshape(-1, 4).mean(axis=1), parent[split], rtol=1e-9)
    assert np.ptp(got[n_keep:].reshape(-1, 4), axis=1).max() > 1e-3  # the children differ


@pytest.mark.parametrize("case", ["no st", "wrap"])
def test_fallback_to_the_prim_mean_with_a_warning_naming_the_prim(tmp_path, case):
    path = _floor_stage(tmp_path, with_st=case != "no st")
    if case == "wrap":  # a wrap mode luxsim does not support
        from pxr import Usd
        st = Usd.Stage.Open(path)
        UsdShade.Shader.Get(st, "/World/Looks/Checker/Tex").GetInput("wrapS").Set("useMetadata")
        st.Save()
    res = _solve(path, "patch")
    msg = [w for w in res.warnings if w.startswith("/World/Floor: per-patch texture lookup not possible")]
    assert len(msg) == 1 and ("no primvars:st" if case == "no st" else "'useMetadata'") in msg[0]
    assert res.patches["texture_lookup"]["textured_patches"] == 0
    L = res.patch_table["luminance_cd_m2"]
    assert np.ptp(L / _closed_form_E(res.patch_table["centroid_m"])) < 1e-9  # one reflectance: the mean


def test_bad_texture_lookup_is_an_input_error(tmp_path):
    with pytest.raises(luxsim.errors.InputError, match="--texture-lookup"):
        luxsim.solve(_floor_stage(tmp_path), quality="draft", texture_lookup="texel")


def test_cli_flag_and_patches_csv(tmp_path):
    from luxsim_cli.main import main
    out = tmp_path / "out"
    rc = main(["solve", _floor_stage(tmp_path), "--out", str(out), "--quality", "draft", "--patch-edge", "0.25",
               "--texture-lookup", "patch", "--no-mesh-error", "--quiet"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "patches.csv")))
    rho = np.array([float(r["rho"]) for r in rows])
    assert rho.max() == pytest.approx(_srgb(WHITE), rel=1e-5) and rho.min() == pytest.approx(_srgb(BLACK), rel=1e-5)


def test_bake_carries_the_per_patch_luminance_and_colour(tmp_path):
    """The result layer's per-vertex luminance comes from the patch solution: with the lookup,
    the vertices deep in the white half are rho_w E / pi, those in the black half rho_b E / pi;
    displayColor follows (the white half brighter)."""
    from pxr import Usd
    path = _floor_stage(tmp_path, colour=(220, 90, 40))
    baked = luxsim.bake(path, tmp_path / "out.usda", quality="draft", patch_edge_m=0.25, adaptive_levels=0,
                        mesh_error=False, texture_lookup="patch", make_default_grid=False)
    st = Usd.Stage.Open(str(baked.layer))
    meshes = [p for p in st.Traverse() if p.GetAttribute("primvars:luxsim:luminance").HasAuthoredValue()]
    assert len(meshes) == 1
    m = meshes[0]
    pts = np.asarray(m.GetAttribute("points").Get(), dtype=np.float64)
    L = np.asarray(m.GetAttribute("primvars:luxsim:luminance").Get(), dtype=np.float64)
    col = np.asarray(m.GetAttribute("primvars:displayColor").Get(), dtype=np.float64)
    left, right = pts[:, 0] < 0.7, pts[:, 0] > 1.3
    rho_l = baked.results.patch_table["reflectance"][baked.results.patch_table["centroid_m"][:, 0] < 0.75][0]
    np.testing.assert_allclose(L[left], rho_l * _closed_form_E(pts[left]) / np.pi, rtol=1e-3)
    np.testing.assert_allclose(L[right], _srgb(BLACK) * _closed_form_E(pts[right]) / np.pi, rtol=1e-3)
    assert col[left, 0].min() > col[right, 0].max()          # the orange half is brighter
    assert (col[left, 0] / col[left, 2]).min() > 2.0          # and orange, not grey


def test_closed_room_the_patch_reflectances_are_in_the_radiosity_system(tmp_path):
    """With inter-reflection (the textured floor in a closed grey box): every floor patch reflects
    its own texture reflectance of what reaches it (B = rho_tex H, H = E0 + F B), the energy
    balance closes, and the lookup's estimated error is a part of ci95 at the sensors."""
    res = luxsim.solve(_floor_stage(tmp_path, room=True), quality="draft", texture_lookup="patch",
                       mesh_error=False, patch_edge_m=0.25, adaptive_levels=0, tolerance=1e-12,
                       direct_points_per_patch=9)
    t = res.patch_table
    B = res.internals["radiosity_lm_m2"].sum(axis=1)
    H = res.internals["irradiance_lux"].sum(axis=1)
    floor = t["prim"] == "/World/Floor"
    c = t["centroid_m"]
    rho = _expected_rho(res.internals["patches"].corners_m, _srgb(WHITE), _srgb(BLACK))
    # to the solver's residual (tolerance 1e-12 asked) and float32 texels (1e-7)
    np.testing.assert_allclose(B[floor], rho[floor] * H[floor], rtol=1e-6)
    room = np.array([str(x).startswith("/World/Room/") for x in t["prim"]])   # (the panel's opening is black)
    np.testing.assert_allclose(B[room], 0.5 * H[room], rtol=1e-6)
    # closed: what the patches absorb, sum A (1 - rho) H with the per-patch rho, is what reached
    # them directly (the reflected flux is conserved); the residual left is E0's patch averaging
    # (9 points per patch; 0.5 % with 4) against the counted emission rays
    bal = res.error["energy_balance"]
    assert bal["absorbed_lm"] == pytest.approx(bal["direct_on_patches_lm"], rel=1e-9)
    assert abs(bal["residual"]) < 1e-3
    g = res.grids[0]
    part = g.extra["ci95_texture_lux"]
    assert part.max() > 0 and np.all(g.ci95_lux >= part)
    # prim mode: the same room, the floor at its mean, gives another answer within the stated error?
    # (not required: the lookup changes the light's distribution, not only its error)
    assert (c[floor, 0] < 1).sum() == (c[floor, 0] > 1).sum()


def test_parallelogram_patches_use_the_triangle_they_lie_in(tmp_path):
    """A square quad whose UVs are not affine over it (a trapezoid in st), so the texture
    coordinate is piecewise linear with a kink on the quad's diagonal.  A ramp texture (value = s
    between texel centres) makes the patch mean the mean of s over the patch; the reference is
    a 300 x 300 lattice per patch, each point mapped through the source triangle that contains
    it (computed here).  Without the partner triangle the patches across the diagonal would be
    mapped by the first triangle's plane, far off."""
    from luxsim.texture_sampling import lattice
    W = 64
    ramp = np.repeat(((np.arange(W) + 0.5) / W)[None, :, None], 2, axis=0).repeat(3, axis=2)
    exr = tmp_path / "ramp.exr"
    out = oiio.ImageOutput.create(str(exr))
    out.open(str(exr), oiio.ImageSpec(W, 2, 3, oiio.FLOAT))
    out.write_image(np.ascontiguousarray(ramp, dtype=np.float32))
    out.close()
    st = new_stage()
    q = mesh(st, "/World/Q", [(0, 0, 0), (2, 0, 0), (2, 2, 0), (0, 2, 0)], [4], [0, 1, 2, 3])
    uv = np.array([(0.1, 0.0), (0.9, 0.0), (0.6, 1.0), (0.3, 1.0)])
    pv = UsdGeom.PrimvarsAPI(q).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex")
    pv.Set([Gf.Vec2f(*t) for t in uv])
    bind(q, _material(st, "/World/Looks/Ramp", exr, "raw"))
    sc = read_stage(st)
    p = mesh_scene(sc, 0.5)
    assert p.surface_partner is not None and (p.surface_partner >= 0).all()
    got = patch_texture_rgb(sc, p)
    # reference: which USD triangle each point is in (the reader splits the square on 0-2)
    P = np.array([(0, 0), (2, 0), (2, 2), (0, 2)], float)
    tris = [(0, 1, 2), (0, 2, 3)]
    bc = lattice(300)
    c = p.corners_m[:, :, :2]
    pts = c[:, None, 0] + bc[None, :, 0, None] * (c[:, None, 1] - c[:, None, 0]) + bc[None, :, 1, None] * (c[:, None, 2] - c[:, None, 0])
    s_ref = np.zeros(pts.shape[:2])
    for a, b, d in tris:  # two triangles
        T = np.stack([P[b] - P[a], P[d] - P[a]], axis=1)
        l = np.linalg.solve(T, (pts - P[a]).reshape(-1, 2).T).T.reshape(pts.shape)
        inside = (l >= -1e-12).all(axis=-1) & (l.sum(axis=-1) <= 1 + 1e-12)
        s_val = uv[a, 0] + l[..., 0] * (uv[b, 0] - uv[a, 0]) + l[..., 1] * (uv[d, 0] - uv[a, 0])
        s_ref = np.where(inside, s_val, s_ref)
    ref = s_ref.mean(axis=1)
    err = np.abs(got.rgb[:, 0] - ref)
    across = np.abs(err) > 0  # all patches compared; the kink costs the lattice little
    assert across.any()
    assert err.max() < 2e-3
    assert np.all(err <= got.rgb_error[:, 0] + 2e-4)  # the stated estimate covers it (+ the reference's own error)


def test_other_material_reflectances_keep_the_texture_pattern(tmp_path):
    """PreparedScene.evaluate with other reflectances (the calibration's path): a textured patch is
    its texture value times the material's new / original reflectance."""
    prep = luxsim.prepare(_floor_stage(tmp_path), quality="draft", patch_edge_m=0.25, adaptive_levels=0,
                          make_default_grid=False, texture_lookup="patch")
    base = prep.evaluate().rho[:, 0]
    half = prep.evaluate(reflectance_81=0.5 * prep.reflectance_81).rho[:, 0]
    t = prep.patch_textures.textured
    assert t.sum() == 128 and np.ptp(base[t]) > 0.7
    np.testing.assert_allclose(half[t], 0.5 * base[t], rtol=1e-12)


def test_uniform_texture_coordinates(tmp_path):
    sc = read_stage(_floor_stage(tmp_path, uv="uniform"))
    pt = patch_texture_rgb(sc, mesh_scene(sc, 0.25))
    assert pt.textured.all()
    np.testing.assert_allclose(pt.rgb, _srgb(WHITE), rtol=1e-6)



def test_clustered_fine_floor_gets_its_members_area_mean(tmp_path):
    """A 2 m floor of 40 x 40 quads (3 200 triangles, far smaller than the 0.5 m patch edge) is
    clustered into patches of several triangles (docs/clustering.md); each cluster's reflectance
    is the area mean over its members.  The texture is a float ramp in s (raw colour space), the
    floor spans s = 0.25 .. 0.75 (no clamped ends), so bilinear lookup is linear in x and the
    mean over any set of triangles is the ramp at their area centroid: rho(x) = 0.2 + 0.3 x / 2."""
    W = 256
    ramp = (np.arange(W) + 0.5) / W                                  # texel centres' s
    img = np.repeat((0.2 + 0.3 * (ramp - 0.25) / 0.5)[None, :, None], 8, axis=0).repeat(3, axis=2)
    exr = str(tmp_path / "ramp.exr")
    out = oiio.ImageOutput.create(exr)
    out.open(exr, oiio.ImageSpec(W, 8, 3, oiio.FLOAT))
    out.write_image(np.ascontiguousarray(img, dtype=np.float32))
    out.close()
    st = new_stage(tmp_path / "fine.usda")
    k = 40
    xs = np.linspace(0.0, 2.0, k + 1)
    pts = [(x, y, 0.0) for y in xs for x in xs]
    idx = [v for j in range(k) for i in range(k)
           for v in (j * (k + 1) + i, j * (k + 1) + i + 1, (j + 1) * (k + 1) + i + 1, (j + 1) * (k + 1) + i)]
    m = mesh(st, "/World/Floor", pts, [4] * (k * k), idx)
    UsdGeom.PrimvarsAPI(m).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray, "vertex").Set(
        [Gf.Vec2f(0.25 + x / 4.0, 0.25 + y / 4.0) for (x, y, _) in pts])
    bind(m, _material(st, "/World/Looks/Ramp", exr, space="raw"))
    st.GetRootLayer().Save()
    scene = read_stage(str(tmp_path / "fine.usda"))
    patches = mesh_scene(scene, 0.5, cluster_max_angle_deg=25.0)
    cl = patches.is_cluster
    assert cl.sum() >= 4, "the fine floor must be clustered for this test"
    pt = patch_texture_rgb(scene, patches)
    assert pt.textured[: patches.n_front].all()
    expected = 0.2 + 0.3 * patches.centroids_m[cl, 0] / 2.0
    np.testing.assert_allclose(pt.rgb[cl, 0], expected, rtol=1e-5)  # float32 texels
