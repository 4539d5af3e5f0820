"""luxsim export radiance: the files it writes (always run), and Radiance against closed forms and
luxsim's direct light in a black world (run only where pyradiance is installed: the bench extra).

Closed forms (one luminaire, no reflection, ``-ab 0``):

* isotropic point: ``E = Phi / (4 pi) cos(theta) / d^2``;
* Lambertian rectangle parallel to the receiver: ``E = L/2 sum_corners s [A/sqrt(1+A^2)
  atan(B/sqrt(1+A^2)) + B/sqrt(1+B^2) atan(A/sqrt(1+B^2))]``, A, B the corner offsets over the
  height (the differential-area-to-rectangle form factor times pi L);
* Lambertian disk of radius R straight above the receiver: ``E = Phi / (pi (h^2 + R^2))``;
* a rotated photometric web seen as a point: ``E = I(frame^T (-w)) cos(theta) / d^2``;
* inter-reflection (``-ab 50``) in a closed cube of uniform rho with a point at its centre: every
  face receives the same flux, so the floor-average inter-reflected illuminance is
  ``rho Phi / (S (1 - rho))``;
* luminous openings (docs/luminaire-openings.md, docs/radiance.md): a panel of reflectance
  rho_o hanging in a closed cube of reflectance rho: every lumen is absorbed once, so
  ``rho Phi = (1 - rho) int_walls E_ind + (1 - rho_o) int_opening E_ind`` (both sides of the opening;
  exact, a 5 x 5 Gauss rule per face); with rho_o = rho the mean inter-reflected illuminance over
  walls and opening is ``rho Phi / (A (1 - rho))``; a reflecting opening's cover leaves the
  direct light of its luminaire exact.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scenes import box_surfaces, disk_emitter, point_source, rect_emitter, scene

from luxsim.errors import InputError
from luxsim.export import export_radiance, radiance_value, run_radiance
from luxsim.export.radiance import (COVER_OFFSET_M, DIRECT_OPTIONS, POINT_RADIUS_M, RADIANCE_EFFICACY_LM_PER_W,
                                    cover_coefficients)
from luxsim.luminaires.openings import with_openings
from luxsim.scene import Luminaire, SensorGrid

EXAMPLES = Path(__file__).resolve().parents[1] / "luxsim" / "examples"

#: Radiance, direct light only, deterministic (no jitter), sources subdivided to 1/50 of their distance.
DIRECT_ONLY = f"-ab 0 {DIRECT_OPTIONS}"
#: Radiance against the closed forms (relative).  Measured with pyradiance 1.3.1 (Radiance 6.0a):
#: point 1.0e-4, rectangle 3.8e-4, rotated web 1.0e-4.  The floor of ~1e-4 at 2 m is Radiance's:
#: rtrace -I evaluates a sensor ~0.1 mm along its normal (the error grows as 1/distance: 1e-3 at
#: 0.2 m), and -ds 0.02 splits the rectangle into pieces of 1/50 of their distance.
TOL_POINT = 5e-4
TOL_RECT = 2e-3
TOL_WEB = 5e-4
#: Radiance's ring source (a disk light) on its axis: measured -0.20 % whatever -ds (Radiance's own
#: sampling of a circle; a 64-gon polygon would be sampled through an equal-area square: -6 %).
TOL_DISK = 5e-3
#: luxsim's direct light against the closed forms: the contour integral and I cos / d^2 are exact
#: (measured 1.4e-14 and 0).
TOL_LUXSIM = 1e-9
#: Office panels: Radiance vs a 200 x 200 midpoint rule over each opening; measured max 3.1e-4.
TOL_OFFICE = 1e-3
#: Closed cube, floor-average inter-reflected light vs rho Phi / (S (1 - rho)), 16 x 16 floor
#: sensors (a midpoint rule over the floor): measured Radiance +0.19 %, luxsim draft +0.41 %.
TOL_CUBE = 1e-2
#: Hanging panel in a closed cube, the absorption balance (module docstring): a 5 x 5 Gauss rule per
#: face and 4 x 4 on each side of the opening; measured +0.14 % (black opening), +0.20 % (rho_o = rho)
#: at -ab 20 -ad 256.  The black opening's back alone absorbs 2.1 % of rho Phi, its front 10.6 %.
TOL_OPENING = 7.5e-3

SENSORS = np.array([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.5, 0.4, 0.0], [1.2, -0.7, 0.0], [-2.0, 1.5, 0.0]])
HEIGHT = 2.0


def primitives(text: str) -> list[tuple[str, str, str, list[str], list[float]]]:
    """(modifier, type, identifier, string args, real args) of each primitive in a Radiance file."""
    tok = " ".join(line.split("#", 1)[0] for line in text.splitlines()).split()
    out, i = [], 0
    while i < len(tok):
        mod, typ, name = tok[i:i + 3]
        ns = int(tok[i + 3])
        sargs = tok[i + 4:i + 4 + ns]
        i += 4 + ns
        ni = int(tok[i])
        i += 1 + ni
        nr = int(tok[i])
        rargs = [float(x) for x in tok[i + 1:i + 1 + nr]]
        i += 1 + nr
        out.append((mod, typ, name, sargs, rargs))
    return out


def black_world(luminaire: Luminaire):
    """A black (rho = 0) 8 m box around one luminaire 2 m above five upward-facing sensors."""
    box = box_surfaces((8.0, 8.0, 8.0), origin=(-4.0, -4.0, -3.0))
    return scene(box, [luminaire], [SensorGrid("/Grid", SENSORS, [[0.0, 0.0, 1.0]])], rho=0.0, closed=True)


def point_closed_form(flux_lm: float, position: np.ndarray, intensity=None) -> np.ndarray:
    d = position[None] - SENSORS
    r2 = np.einsum("ij,ij->i", d, d)
    w = d / np.sqrt(r2)[:, None]
    I = flux_lm / (4 * np.pi) if intensity is None else intensity(-w)
    return I * w[:, 2] / r2


def rect_closed_form(L: float, x: tuple[float, float], y: tuple[float, float], h: float) -> np.ndarray:
    def corner(u, v):
        A, B = np.abs(u) / h, np.abs(v) / h
        a, b = np.sqrt(1 + A * A), np.sqrt(1 + B * B)
        return np.sign(u) * np.sign(v) * 0.5 * L * (A / a * np.arctan(B / a) + B / b * np.arctan(A / b))
    px, py = SENSORS[:, 0], SENSORS[:, 1]
    return (corner(x[1] - px, y[1] - py) - corner(x[0] - px, y[1] - py)
            - corner(x[1] - px, y[0] - py) + corner(x[0] - px, y[0] - py))


def luxsim_direct(sc) -> np.ndarray:
    import luxsim
    return luxsim.solve(sc, quality="draft", seed=1).grids[0].direct_lux


# ------------------------------------------------------------------------------------ always run
def test_exported_files_parse_and_carry_the_scene(tmp_path):
    flux, w, h = 1000.0, 0.2, 0.3
    rect = rect_emitter((0.0, 0.0, HEIGHT), (w, h), flux_lm=flux, path="/Rect")
    pt = point_source((1.0, 1.0, HEIGHT), 500.0, path="/Point")
    sc = scene(box_surfaces((8.0, 8.0, 8.0), origin=(-4.0, -4.0, -3.0)), [rect, pt],
               [SensorGrid("/Grid", SENSORS, [[0.0, 0.0, 1.0]])], rho=0.35)
    e = export_radiance(sc, tmp_path / "rad")
    # the box's 12 triangles and the rect's black opening (2 triangles, luxsim's own surfaces)
    opened = with_openings(sc)
    assert sc.surfaces.n_triangles == 12 and e.n_polygons == opened.surfaces.n_triangles == 14
    assert e.n_light_polygons == 1 and e.n_light_spheres == 1 and e.n_cover_polygons == 0

    geo = primitives((tmp_path / "rad" / "geometry.rad").read_text())
    assert len(geo) == 14 and all(p[1] == "polygon" for p in geo)
    corners = np.array([p[4] for p in geo]).reshape(-1, 3, 3)
    assert np.allclose(np.sort(corners.reshape(-1, 9), axis=0), np.sort(opened.surfaces.corners().reshape(-1, 9), axis=0))
    mats = {p[2]: p for p in primitives((tmp_path / "rad" / "materials.rad").read_text())}
    assert mats["mat0_1s"][1] == "mixfunc" and mats["mat0_2s"][4] == [0.35, 0.35, 0.35, 0.0, 0.0]
    assert mats["mat1_2s"][4] == [0.0] * 5  # the opening: two-sided, black (luxsim:reflectance default 0)

    lums = primitives((tmp_path / "rad" / "luminaires.rad").read_text())
    by_name = {p[2]: p for p in lums}
    L_rect = flux / (np.pi * w * h)  # cd/m^2, by hand
    assert by_name["lux_lum0"][1] == "illum" and by_name["lux_lum0"][3] == ["void"]
    assert by_name["lux_lum0"][4] == pytest.approx([L_rect / 179.0] * 3, rel=1e-9)
    assert radiance_value(L_rect) == pytest.approx(L_rect / 179.0, rel=1e-15) and RADIANCE_EFFICACY_LM_PER_W == 179.0
    quad = np.array(by_name["lux_lum0_q0"][4]).reshape(4, 3)  # the rect as one parallelogram
    assert np.cross(quad[1] - quad[0], quad[2] - quad[0])[2] < 0  # emits down, as the luxsim rect
    assert np.allclose(quad[:, 2], HEIGHT) and np.ptp(quad[:, 0]) == pytest.approx(w) and np.ptp(quad[:, 1]) == pytest.approx(h)
    L_pt = 500.0 / (4 * np.pi ** 2 * POINT_RADIUS_M ** 2)
    assert by_name["lux_lum1"][4] == pytest.approx([L_pt / 179.0] * 3, rel=1e-9)
    assert by_name["lux_lum1_sphere"][4] == pytest.approx([1.0, 1.0, HEIGHT, POINT_RADIUS_M])

    pts = np.loadtxt(tmp_path / "rad" / "sensors.pts")
    assert np.allclose(pts, np.column_stack([SENSORS, np.tile([0.0, 0.0, 1.0], (len(SENSORS), 1))]))
    run_sh = (tmp_path / "rad" / "run.sh").read_text()
    assert "oconv materials.rad luminaires.rad geometry.rad" in run_sh and "rtrace -I -h" in run_sh
    assert "179*(0.265*$1+0.67*$2+0.065*$3)" in run_sh
    man = json.loads((tmp_path / "rad" / "manifest.json").read_text())
    assert man["grids"] == [{"path": "/Grid", "sensors": 5}] and man["counts"]["polygons"] == 14


def test_photometric_web_is_written_on_its_own_nodes(tmp_path):
    import luxsim
    sc = luxsim.read_stage(EXAMPLES / "office.usda")
    e = export_radiance(sc, tmp_path / "rad")
    assert e.n_webs == 2 and e.n_light_polygons == 5 and e.n_light_spheres == 0
    lum = sc.luminaires[0]
    web = lum.distribution
    tok = (tmp_path / "rad" / "web0.dat").read_text().split()
    assert tok[0] == "1" and tok[1:3] == ["0", "0"]  # 1-D (rotationally symmetric), irregular gamma nodes
    n = int(tok[3])
    nodes = np.array(tok[4:4 + n], float)
    values = np.array(tok[4 + n:], float)
    assert len(values) == n and len(web.polar_deg) == n and np.all(np.diff(nodes) >= 1e-3)
    g = np.radians(web.polar_deg)
    expect = web.intensity_cd(np.column_stack([np.sin(g), 0 * g, -np.cos(g)]))
    assert np.allclose(values, expect, rtol=1e-8)
    bd = {p[2]: p for p in primitives((tmp_path / "rad" / "luminaires.rad").read_text())}["lux_web0"]
    area = lum.emitting_area_m2
    assert bd[3] == ["lux_flat", "web0.dat", "luxsim.cal", "lux_gamma"]
    assert bd[4][0] == pytest.approx(lum.flux_lm / web.flux_lm / (179.0 * area), rel=1e-9)
    assert bd[4][1:] == pytest.approx(list(lum.frame.T.ravel()))


def test_unknown_luminaire_kind_is_an_input_error_naming_the_prim(tmp_path):
    bad = Luminaire("/World/Lights/Laser", "laser", 100.0)
    with pytest.raises(InputError, match="/World/Lights/Laser"):
        export_radiance(black_world(bad), tmp_path / "rad")
    assert not (tmp_path / "rad").exists()


def test_openings_are_written_as_luxsim_models_them(tmp_path):
    """The office's five photometric panels: each opening a two-sided black polygon pair a gap
    behind its emitter, exactly luxsim's opening surfaces; no cover, no warning about openings."""
    import luxsim
    sc = luxsim.read_stage(EXAMPLES / "office.usda")
    e = export_radiance(sc, tmp_path / "rad")
    opened = with_openings(sc)
    assert sc.surfaces.n_triangles == 24 and e.n_polygons == opened.surfaces.n_triangles == 24 + 2 * len(sc.luminaires)
    assert e.n_cover_polygons == 0 and not any("not geometry" in w for w in e.warnings)
    text = (tmp_path / "rad" / "geometry.rad").read_text()
    mats = {p[2]: p for p in primitives((tmp_path / "rad" / "materials.rad").read_text())}
    for lum in opened.luminaires:
        k = next(i for i, m in enumerate(opened.materials) if m.name.startswith(lum.path + " "))
        block = text.split(f"# {lum.path}: ", 1)[1].split("\n#", 1)[0]
        polys = [p for p in primitives(block.split("\n", 1)[1]) if p[1] == "polygon"]
        assert {p[0] for p in polys} == {f"mat{k}_2s"} and mats[f"mat{k}_2s"][4] == [0.0] * 5
        got = np.array([p[4] for p in polys]).reshape(-1, 3, 3)
        gap = float(np.mean(got[..., 2] - lum.triangles_m[..., 2]))  # the office's panels emit down
        assert 0 < gap < 1e-4 and np.allclose(got, lum.triangles_m + [0.0, 0.0, gap], atol=1e-12)


def test_reflecting_opening_gets_a_trans_cover_and_a_brighter_source(tmp_path):
    import dataclasses
    for rho_o, (c, t) in ((0.3, (1.0, 0.7)), (0.8, (1.6, 0.5))):
        assert cover_coefficients(rho_o) == pytest.approx((c, t, c * t))
        rect = dataclasses.replace(rect_emitter((0.0, 0.0, HEIGHT), (0.2, 0.3), flux_lm=1000.0, path="/Rect"), reflectance=rho_o)
        e = export_radiance(black_world(rect), tmp_path / f"rad{rho_o}")
        by = {p[2]: p for p in primitives((tmp_path / f"rad{rho_o}" / "luminaires.rad").read_text())}
        L = 1000.0 / (np.pi * 0.2 * 0.3)
        assert by["lux_lum0"][4] == pytest.approx([L / 179.0 / (c * t)] * 3, rel=1e-9)
        assert by["lux_cover0"][1] == "trans" and by["lux_cover0"][4] == pytest.approx([c, c, c, 0, 0, t, 1])
        cover = np.array(by["lux_cover0_q0"][4]).reshape(4, 3)
        light = np.array(by["lux_lum0_q0"][4]).reshape(4, 3)
        assert np.allclose(cover, light - [0.0, 0.0, COVER_OFFSET_M])  # in front of the down-facing emitter
        assert e.n_cover_polygons == 1 and e.luminaires[0]["cover"]["transmission"] == pytest.approx(c * t)
        assert c * (1 - t) == pytest.approx(rho_o)
    with pytest.raises(ValueError):
        cover_coefficients(0.0)


def test_luminaire_that_luxsim_does_not_make_geometry_is_warned_about(tmp_path):
    import dataclasses
    rect = dataclasses.replace(rect_emitter((0.0, 0.0, HEIGHT), (0.2, 0.3), path="/Ghost"), reflectance=None)
    e = export_radiance(black_world(rect), tmp_path / "rad")
    assert e.n_polygons == 12 and any("/Ghost" in w and "not geometry" in w for w in e.warnings)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "luxsim_cli.main", *args], capture_output=True, text=True, timeout=300)


def test_cli_bad_scene_path_exits_2_with_one_line(tmp_path):
    missing = tmp_path / "nope.usda"
    r = run_cli("export", "radiance", str(missing), str(tmp_path / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0] and lines[0].startswith("luxsim: error:")
    assert not (tmp_path / "out").exists()


def test_cli_unwritable_folder_exits_2_with_one_line(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    r = run_cli("export", "radiance", str(EXAMPLES / "office.usda"), str(blocker))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(blocker) in lines[0]


def test_cli_writes_the_office(tmp_path):
    r = run_cli("export", "radiance", str(EXAMPLES / "office.usda"), str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "34 polygons" in r.stdout and "55 sensors" in r.stdout  # 24 + the five openings' 10
    assert {"materials.rad", "luminaires.rad", "geometry.rad", "luxsim.cal", "sensors.pts", "run.sh", "manifest.json",
            "web0.dat", "web1.dat"} <= {p.name for p in (tmp_path / "out").iterdir()}


# ------------------------------------------------------------------------------------ Radiance
@pytest.fixture
def radiance():
    return pytest.importorskip("pyradiance")


def test_point_source_against_closed_form_and_luxsim(tmp_path, radiance):
    pos = np.array([0.0, 0.0, HEIGHT])
    sc = black_world(point_source(pos, 10000.0))
    E_rad = run_radiance(export_radiance(sc, tmp_path / "rad"), rtrace_options=DIRECT_ONLY)
    E_ref = point_closed_form(10000.0, pos)
    assert np.abs(E_rad / E_ref - 1).max() < TOL_POINT, (E_rad, E_ref)
    assert np.abs(luxsim_direct(sc) / E_ref - 1).max() < TOL_LUXSIM


def test_rect_light_against_closed_form_and_luxsim(tmp_path, radiance):
    flux, w, h = 2000.0, 0.6, 0.3
    sc = black_world(rect_emitter((0.0, 0.0, HEIGHT), (w, h), flux_lm=flux))
    E_rad = run_radiance(export_radiance(sc, tmp_path / "rad"), rtrace_options=DIRECT_ONLY)
    E_ref = rect_closed_form(flux / (np.pi * w * h), (-w / 2, w / 2), (-h / 2, h / 2), HEIGHT)
    assert np.abs(E_rad / E_ref - 1).max() < TOL_RECT, (E_rad, E_ref)
    assert np.abs(luxsim_direct(sc) / E_ref - 1).max() < TOL_LUXSIM


def test_disk_light_against_closed_form_and_luxsim(tmp_path, radiance):
    flux, R = 2000.0, 0.3
    sc = black_world(disk_emitter((0.0, 0.0, HEIGHT), R, flux))
    e = export_radiance(sc, tmp_path / "rad")
    ring = {p[1]: p for p in primitives((tmp_path / "rad" / "luminaires.rad").read_text())}["ring"]
    assert ring[4] == pytest.approx([0.0, 0.0, HEIGHT, 0.0, 0.0, -1.0, 0.0, R], abs=1e-12)
    E_rad = run_radiance(e, rtrace_options=DIRECT_ONLY)[0]
    E_ref = flux / (np.pi * (HEIGHT ** 2 + R ** 2))
    assert abs(E_rad / E_ref - 1) < TOL_DISK, (E_rad, E_ref)
    assert abs(luxsim_direct(sc)[0] / E_ref - 1) < 1e-6  # luxsim: the equal-area 64-gon, 1.1e-8


def test_rotated_photometric_point_against_closed_form_and_luxsim(tmp_path, radiance):
    """The asymmetric wall-washer web, turned 30 deg about Z and tilted 20 deg about X: Radiance's
    brightdata must see the web in luxsim's luminaire frame."""
    from luxsim.photometry import read_photometry
    web = read_photometry(EXAMPLES / "photometry" / "wallwasher_asymmetric.ldt")
    a, t = np.radians(30.0), np.radians(20.0)
    rz = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    frame = rz @ rx
    pos = np.array([0.2, -0.1, HEIGHT])
    lum = Luminaire("/Web", "point", 1500.0, position_m=pos, frame=frame, distribution=web)
    sc = black_world(lum)
    E_rad = run_radiance(export_radiance(sc, tmp_path / "rad"), rtrace_options=DIRECT_ONLY)
    E_ref = point_closed_form(1500.0, pos, lambda d: 1500.0 / web.flux_lm * web.intensity_cd(d @ frame))
    assert np.abs(E_rad / E_ref - 1).max() < TOL_WEB, (E_rad, E_ref)
    assert np.abs(luxsim_direct(sc) / E_ref - 1).max() < TOL_LUXSIM


def opening_integral(sc, points: np.ndarray, n: int = 200) -> np.ndarray:
    """Unoccluded direct light of rect photometric luminaires by an n x n midpoint rule over the
    opening: every element dA radiates I(u) dA / A (the model both codes approximate), lx."""
    E = np.zeros(len(points))
    u = (np.arange(n) + 0.5) / n
    a, b = (g.reshape(-1, 1) for g in np.meshgrid(u, u, indexing="ij"))
    for lum in sc.luminaires:
        t = lum.triangles_m
        q = np.concatenate([t[0], t[1, 2:]])
        y = q[0] + a * (q[3] - q[0]) + b * (q[1] - q[0])          # (n^2, 3)
        d = points[:, None] - y[None]                              # (S, n^2, 3)
        r2 = np.einsum("sqc,sqc->sq", d, d)
        w = d / np.sqrt(r2)[..., None]
        scale = lum.flux_lm / lum.distribution.flux_lm
        I = scale * lum.distribution.intensity_cd(w.reshape(-1, 3) @ lum.frame).reshape(r2.shape)
        E += (I * np.maximum(-w[..., 2], 0.0) / r2).mean(axis=1)
    return E


def test_office_photometric_panels_against_the_opening_integral(tmp_path, radiance):
    """The office's five photometric rect lights (a rotationally symmetric downlight web and an
    asymmetric wall-washer) seen by its 55 sensors, none of them shadowed: Radiance's flat-opening
    brightdata against the integral over the opening."""
    import luxsim
    sc = luxsim.read_stage(EXAMPLES / "office.usda")
    e = export_radiance(sc, tmp_path / "rad")
    E_rad = run_radiance(e, rtrace_options=DIRECT_ONLY)
    points = np.concatenate([g.points_m for g in sc.grids])
    E_ref = opening_integral(sc, points)
    assert [n for _, n in e.grids] == [g.n_points for g in sc.grids]
    assert np.abs(E_rad / E_ref - 1).max() < TOL_OFFICE


def test_interreflection_in_a_closed_cube_against_the_closed_form(tmp_path, radiance):
    rho, flux, side, n = 0.5, 10000.0, 4.0, 16
    c = (np.arange(n) + 0.5) * side / n
    gx, gy = np.meshgrid(c, c, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 1e-3)])
    centre = np.full(3, side / 2)
    sc = scene(box_surfaces((side, side, side)), [point_source(centre, flux)],
               [SensorGrid("/Floor", pts, [[0.0, 0.0, 1.0]])], rho=rho, closed=True)
    d = centre - pts
    r2 = np.einsum("ij,ij->i", d, d)
    direct = flux / (4 * np.pi) * d[:, 2] / np.sqrt(r2) / r2
    closed = rho * flux / (6 * side ** 2 * (1 - rho))
    E_rad = run_radiance(export_radiance(sc, tmp_path / "rad"), rtrace_options=f"-ab 50 -ad 256 -aa 0 -lw 1e-5 -lr 0 {DIRECT_OPTIONS}",
                         processes=2)
    assert abs(np.mean(E_rad - direct) / closed - 1) < TOL_CUBE
    import luxsim
    E_lux = luxsim.solve(sc, quality="draft", seed=1).grids[0].illuminance_lux
    assert abs(np.mean(E_lux - direct) / closed - 1) < TOL_CUBE


def test_reflecting_rect_light_direct_light_is_unchanged_by_its_cover(tmp_path, radiance):
    """rho_o = 0.8 (the c > 1 cover): the source behind a cover transmitting 0.8 is 1 / 0.8 brighter."""
    import dataclasses
    flux, w, h = 2000.0, 0.6, 0.3
    rect = dataclasses.replace(rect_emitter((0.0, 0.0, HEIGHT), (w, h), flux_lm=flux), reflectance=0.8)
    E_rad = run_radiance(export_radiance(black_world(rect), tmp_path / "rad"), rtrace_options=DIRECT_ONLY)
    E_ref = rect_closed_form(flux / (np.pi * w * h), (-w / 2, w / 2), (-h / 2, h / 2), HEIGHT)
    assert np.abs(E_rad / E_ref - 1).max() < TOL_RECT, (E_rad, E_ref)


def _gauss_face_grids(side: float, n: int, panel: float, z: float, n_panel: int):
    """Sensors at n x n Gauss-Legendre points on each inner face of a cube [0, side]^3 (1 mm in
    front, facing in) and n_panel x n_panel on each side of a horizontal panel at height z, with
    the quadrature weights (m^2) of each group."""
    x, w = np.polynomial.legendre.leggauss(n)
    u, v = (g.ravel() for g in np.meshgrid((x + 1) * side / 2, (x + 1) * side / 2, indexing="ij"))
    lo, hi = np.full(u.size, 1e-3), np.full(u.size, side - 1e-3)
    faces = [((lo, u, v), (1, 0, 0)), ((hi, u, v), (-1, 0, 0)), ((u, lo, v), (0, 1, 0)), ((u, hi, v), (0, -1, 0)),
             ((u, v, lo), (0, 0, 1)), ((u, v, hi), (0, 0, -1))]
    grids = [SensorGrid(f"/Face{k}", np.column_stack(p), [nn]) for k, (p, nn) in enumerate(faces)]
    xp, wp = np.polynomial.legendre.leggauss(n_panel)
    cp = (side - panel) / 2 + (xp + 1) * panel / 2
    a, b = (g.ravel() for g in np.meshgrid(cp, cp, indexing="ij"))
    grids += [SensorGrid("/Front", np.column_stack([a, b, np.full(a.size, z - 1e-3)]), [[0, 0, -1]]),
              SensorGrid("/Back", np.column_stack([a, b, np.full(a.size, z + 1e-3)]), [[0, 0, 1]])]
    return grids, np.outer(w, w).ravel() * (side / 2) ** 2, np.outer(wp, wp).ravel() * (panel / 2) ** 2


@pytest.mark.parametrize("rho_o", [0.0, 0.5])
def test_opening_absorbs_what_luxsim_says_in_a_closed_cube(tmp_path, radiance, rho_o):
    """A 1 m panel (1000 lm) 0.3 m under the ceiling of a closed 2 m cube of rho = 0.5, its opening
    black (luxsim's default) or of the walls' reflectance: Radiance's absorbed flux closes."""
    import dataclasses
    side, panel, z, flux, rho = 2.0, 1.0, 1.7, 1000.0, 0.5
    lum = dataclasses.replace(rect_emitter((side / 2, side / 2, z), (panel, panel), flux_lm=flux), reflectance=rho_o)
    grids, w_face, w_panel = _gauss_face_grids(side, 5, panel, z, 4)
    e = export_radiance(scene(box_surfaces((side, side, side)), [lum], grids, rho=rho, closed=True), tmp_path / "rad")
    direct = run_radiance(e, rtrace_options=DIRECT_ONLY, processes=2)
    total = run_radiance(e, rtrace_options=f"-ab 20 -ad 256 -aa 0 -lw 1e-5 -lr 0 {DIRECT_OPTIONS}", processes=2)
    ind = e.split(total - direct)
    assert max(np.abs(d).max() for d in e.split(direct)[6:]) == 0.0  # the panel does not light its own opening
    walls = sum(float((h * w_face).sum()) for h in ind[:6])
    opening = float(((ind[6] + ind[7]) * w_panel).sum())
    # absorbed = (1 - rho) (Phi + walls) + (1 - rho_o) opening = Phi (the direct light all lands on the walls)
    assert ((1 - rho) * walls + (1 - rho_o) * opening) / (rho * flux) - 1 == pytest.approx(0.0, abs=TOL_OPENING)
    if rho_o == rho:  # the opening is indistinguishable from wall: the uniform enclosure's mean
        mean = (walls + opening) / (6 * side ** 2 + 2 * panel ** 2)
        assert mean / (rho * flux / ((6 * side ** 2 + 2 * panel ** 2) * (1 - rho))) - 1 == pytest.approx(0.0, abs=TOL_OPENING)
