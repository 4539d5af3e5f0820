"""A ray-traced view of the solution (luxsim.view, luxsim render): camera, pixels, EXR channels."""

import numpy as np
import pytest
from pxr import Gf, UsdGeom

import luxsim
from luxsim.camera import Camera, default_camera, primary_rays
from luxsim.errors import InputError
from luxsim.usd.camera import read_camera
from luxsim.view import CHANNELS, render_view

FLUX = 3000.0
W_LAMP, H_LAMP = 0.6, 0.6


@pytest.fixture(scope="module")
def floor_room(tmp_path_factory):
    """4 x 3 x 2.8 m room (rho 0.5), a 0.6 m square RectLight (3000 lm) under the ceiling, nine
    sensors lying on the floor and a camera 2 m above the first, looking straight down."""
    from usdtools import box_room, new_stage, rect_light, sensors
    path = tmp_path_factory.mktemp("view") / "room.usda"
    stage = new_stage(path)
    box_room(stage, "/World/Room", (4, 3, 2.8))
    rect_light(stage, "/World/Lamp", (2, 1.5, 2.7), W_LAMP, H_LAMP, flux=FLUX)
    pts = [(x, y, 0.0) for x in (0.7, 2.0, 3.3) for y in (0.6, 1.5, 2.4)]
    sensors(stage, "/World/Floor", pts, [(0, 0, 1)] * len(pts))
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(20.0)
    UsdGeom.Xformable(cam.GetPrim()).AddTranslateOp().Set(Gf.Vec3d(0.7, 0.6, 2.0))
    stage.GetRootLayer().Save()
    res = luxsim.solve(str(path), quality="draft", seed=2)
    return path, res


def test_usd_camera_is_read_in_metres_looking_down_its_minus_z(floor_room):
    path, _ = floor_room
    cam = read_camera(str(path), "/World/Cam")
    np.testing.assert_allclose(cam.position_m, [0.7, 0.6, 2.0], atol=1e-9)
    np.testing.assert_allclose(cam.forward, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(cam.up, [0, 1, 0], atol=1e-12)
    assert cam.tan_half_h == pytest.approx(10.0 / 50.0)  # aperture / (2 focal length)
    with pytest.raises(InputError, match="/World/Nope"):
        read_camera(str(path), "/World/Nope")
    with pytest.raises(InputError, match="not a UsdGeom.Camera"):
        read_camera(str(path), "/World/Lamp")


def test_camera_in_a_centimetre_y_up_stage_is_read_in_metres(tmp_path):
    """metersPerUnit 0.01, Y up, the camera rotated -90 deg about X (looking down -Y); apertures
    in tenths of a scene unit (UsdGeomCamera): an orthographic 20 x 10 aperture is 2 x 1 cm."""
    from usdtools import new_stage
    stage = new_stage(tmp_path / "cm.usda", mpu=0.01, up="Y")
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.CreateFocalLengthAttr(25.0)
    cam.CreateHorizontalApertureAttr(20.0)
    cam.CreateVerticalApertureAttr(10.0)
    x = UsdGeom.Xformable(cam.GetPrim())
    x.AddTranslateOp().Set(Gf.Vec3d(100, 150, 200))
    x.AddRotateXOp().Set(-90.0)
    stage.GetRootLayer().Save()
    c = read_camera(str(tmp_path / "cm.usda"), "/World/Cam")
    np.testing.assert_allclose(c.position_m, [1.0, 1.5, 2.0], atol=1e-12)
    np.testing.assert_allclose(c.forward, [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(c.up, [0, 0, -1], atol=1e-12)
    assert (c.tan_half_h, c.tan_half_v) == pytest.approx((0.4, 0.2))
    cam.CreateProjectionAttr(UsdGeom.Tokens.orthographic)
    stage.GetRootLayer().Save()
    o = read_camera(str(tmp_path / "cm.usda"), "/World/Cam")
    assert o.projection == "orthographic"
    assert (o.tan_half_h, o.tan_half_v) == pytest.approx((0.01, 0.005))  # half of 2 cm x 1 cm, in m
    origins, dirs = primary_rays(o, 2, 1)
    np.testing.assert_allclose(dirs, [[0, -1, 0]] * 2, atol=1e-12)
    np.testing.assert_allclose(origins[:, 0], [0.995, 1.005], atol=1e-12)


def _pixels_above_sensors(res, g, height_m: float, tan_half: float) -> np.ndarray:
    """(S, 4): a 1-pixel camera ``height_m`` above each sensor of grid ``g`` looking straight down:
    its illuminance, its stated error, the sensor's illuminance and ci95, lx (printed with |diff|)."""
    rows = []
    for k, p in enumerate(g.points_m):  # one tiny render per sensor (a few dozen)
        cam = Camera(position_m=p + [0, 0, height_m], forward=[0, 0, -1], up=[0, 1, 0], tan_half_h=tan_half,
                     tan_half_v=tan_half)
        one = render_view(res, cam, 1, 1)
        rows.append((one.illuminance_lux[0, 0], one.illuminance_error_lux[0, 0], g.illuminance_lux[k], g.ci95_lux[k]))
    rows = np.array(rows)
    print("\npixel lx, stated error lx, sensor lx, sensor ci95 lx, |diff| lx:")
    print(np.column_stack([rows, np.abs(rows[:, 0] - rows[:, 2])]).round(2))
    return rows


def test_pixels_looking_at_floor_sensors_report_their_illuminance_within_the_stated_error(floor_room):
    """The centre pixel of the stage's camera, and a 1-pixel camera straight above each floor
    sensor, see the sensor's point: the pixel's illuminance must equal the sensor's within the
    pixel's stated error (interpolation estimate + shadow-ray noise) + the sensor's ci95."""
    path, res = floor_room
    g = res.grid("/World/Floor")
    img = render_view(res, read_camera(str(path), "/World/Cam"), 5, 5)
    assert img.shape == (5, 5) and img.patch[2, 2] >= 0
    rows = np.vstack([[(img.illuminance_lux[2, 2], img.illuminance_error_lux[2, 2], g.illuminance_lux[0], g.ci95_lux[0])],
                      _pixels_above_sensors(res, g, 1.5, 0.1)])
    diff = np.abs(rows[:, 0] - rows[:, 2])
    assert np.all(diff <= rows[:, 1] + rows[:, 3])
    assert np.all(rows[:, 0] > 0)


def test_a_pixel_seeing_the_lamp_shows_its_luminance(floor_room):
    """Lambertian square emitter: L = Phi / (pi A) (one-sided, facing down)."""
    _, res = floor_room
    up = Camera(position_m=[2.0, 1.5, 1.0], forward=[0, 0, 1], up=[0, 1, 0], tan_half_h=0.01, tan_half_v=0.01)
    img = render_view(res, up, 3, 3)
    assert img.luminaire[1, 1] == 0 and img.patch[1, 1] == -1
    # rel 1e-6: the lamp's width and height are authored as float32
    assert img.luminance_cd_m2[1, 1] == pytest.approx(FLUX / (np.pi * W_LAMP * H_LAMP), rel=1e-6)
    # from above, a one-sided lamp shows its dark back
    down = Camera(position_m=[2.0, 1.5, 2.75], forward=[0, 0, -1], up=[0, 1, 0], tan_half_h=0.01, tan_half_v=0.01)
    assert render_view(res, down, 1, 1).luminance_cd_m2[0, 0] == 0.0


def test_exr_channels_are_named_and_hold_the_values(floor_room, tmp_path):
    import OpenImageIO as oiio
    path, res = floor_room
    img = render_view(res, read_camera(str(path), "/World/Cam"), 9, 7)
    paths = img.write(tmp_path / "view.exr")
    assert paths["png"] == tmp_path / "view.png" and paths["png"].is_file()
    buf = oiio.ImageBuf(str(paths["exr"]))
    spec = buf.spec()
    assert set(spec.channelnames) == set(CHANNELS) and spec.format == oiio.FLOAT
    px = buf.get_pixels(oiio.FLOAT)
    by_name = {name: px[:, :, i] for i, name in enumerate(spec.channelnames)}
    np.testing.assert_allclose(by_name["illuminance"], img.illuminance_lux, rtol=1e-6)
    np.testing.assert_allclose(by_name["luminance"], img.luminance_cd_m2, rtol=1e-6)
    np.testing.assert_allclose(by_name["G"], img.rgb[..., 1], rtol=1e-6)
    assert "illuminance_error" in spec.get_string_attribute("luxsim:units")
    import os
    umask = os.umask(0)
    os.umask(umask)
    assert paths["exr"].stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
    png = oiio.ImageBuf(str(paths["png"])).spec()
    assert (png.width, png.height, png.nchannels) == (9, 7, 3)
    with pytest.raises(InputError, match="exr"):
        img.write(tmp_path / "view.tif")
    flat = render_view(res, read_camera(str(path), "/World/Cam"), 9, 7, interpolation="patch")
    np.testing.assert_allclose(flat.illuminance_error_lux, img.illuminance_error_lux)  # same stated error
    with pytest.raises(InputError, match="--interpolation"):
        render_view(res, read_camera(str(path), "/World/Cam"), 9, 7, interpolation="phong")


def test_default_camera_looks_from_a_top_corner_at_the_centre():
    cam = default_camera(np.zeros(3), np.array([4.0, 3.0, 2.8]), np.array([0, 0, 1.0]))
    centre = np.array([2.0, 1.5, 1.4])
    np.testing.assert_allclose(cam.forward, (centre - cam.position_m) / np.linalg.norm(centre - cam.position_m))
    assert cam.position_m[2] == pytest.approx(0.8 * 2.8)
    o, d = primary_rays(cam, 4, 3)
    assert o.shape == d.shape == (12, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)


def test_render_cli_writes_exr_and_png(floor_room, tmp_path, capsys):
    from luxsim_cli.main import main
    path, _ = floor_room
    out = tmp_path / "v.exr"
    assert main(["render", str(path), "--camera", "/World/Cam", "-o", str(out), "--width", "8",
                 "--quality", "draft", "--no-mesh-error", "--quiet"]) == 0
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert main(["render", str(path), "--camera", "/World/Lamp", "-o", str(out), "--quiet"]) == 2
    assert "/World/Lamp" in capsys.readouterr().err


def test_office_view_pixels_above_the_desk_sensors_report_their_illuminance():
    """Issue 11's acceptance on the shipped office: a 1-pixel camera 1 m above each of the 15
    desk-top sensors (1 mm above the desk) sees the desk at that point; its illuminance must equal
    the sensor's within the pixel's stated error (interpolation estimate + sampled parts) + the
    sensor's ci95."""
    from pathlib import Path
    office = Path(luxsim.__file__).resolve().parent / "examples" / "office.usda"
    res = luxsim.solve(str(office), quality="draft", seed=0)
    g = res.grid("/World/Grids/DeskTop")
    rows = _pixels_above_sensors(res, g, 1.0, 0.01)
    diff = np.abs(rows[:, 0] - rows[:, 2])
    assert len(rows) == 15 and np.all(rows[:, 2] > 400)
    assert np.all(diff <= rows[:, 1] + rows[:, 3])
