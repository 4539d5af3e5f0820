"""The bundled example stages: office.usda (make_office.py) and cornell_box.usda (build_usd.py)."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from pxr import Usd, UsdGeom, UsdLux, UsdShade

from luxsim.errors import InputError
from luxsim.examples import example_path

REPO = Path(__file__).resolve().parent.parent
CORNELL_DIR = REPO / "validation" / "cornell_box"
SHARED_CORNELL = Path("/work/shared/data/cornell_box")
DATA_FILES = ["README.md", "camera.json", "crosscheck.json", "emission.csv", "geometry.json",
              "light.json", "light_reflectance.csv", "reflectance.csv"]


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------

def read_csv(path: Path) -> dict[str, list[str]]:
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r]
    return {name: [r[i] for r in rows[1:]] for i, name in enumerate(rows[0])}


def shoelace(poly2d) -> float:
    p = np.asarray(poly2d, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def faces_of(mesh: UsdGeom.Mesh) -> list[list[int]]:
    counts = list(mesh.GetFaceVertexCountsAttr().Get())
    idx = list(mesh.GetFaceVertexIndicesAttr().Get())
    out, k = [], 0
    for c in counts:
        out.append(idx[k:k + c])
        k += c
    assert k == len(idx)
    return out


def newell(poly: np.ndarray) -> np.ndarray:
    """Right-handed (counter-clockwise = front) area-weighted normal of a polygon."""
    return 0.5 * np.cross(poly, np.roll(poly, -1, axis=0)).sum(axis=0)


def mesh_points(mesh: UsdGeom.Mesh) -> np.ndarray:
    return np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)


def face_normals_and_centroids(mesh: UsdGeom.Mesh):
    pts = mesh_points(mesh)
    for f in faces_of(mesh):
        poly = pts[f]
        yield newell(poly), poly.mean(axis=0), poly


def bound_material(prim) -> UsdShade.Material:
    mat, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    assert mat, f"{prim.GetPath()} has no bound material"
    return mat


def check_mesh_basics(mesh: UsdGeom.Mesh) -> None:
    assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
    assert mesh.GetDoubleSidedAttr().Get() is False
    assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
    assert not mesh.GetHoleIndicesAttr().HasAuthoredValue()


def check_grid(stage, path: str, n_min: int) -> tuple[np.ndarray, np.ndarray]:
    prim = stage.GetPrimAtPath(path)
    assert prim and prim.IsA(UsdGeom.Points), path
    assert prim.GetAttribute("luxsim:sensor").Get() is True
    pts = UsdGeom.Points(prim)
    p = np.asarray(pts.GetPointsAttr().Get(), dtype=np.float64)
    n = np.asarray(pts.GetNormalsAttr().Get(), dtype=np.float64)
    assert pts.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
    assert len(p) >= n_min and n.shape == p.shape
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=0, atol=1e-7)
    w = np.asarray(pts.GetWidthsAttr().Get(), dtype=np.float64)
    assert len(w) == len(p) and np.all(w > 0)
    return p, n


def run_generator(script: Path, out: Path) -> None:
    res = subprocess.run([sys.executable, str(script), str(out)], cwd=REPO,
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr


@pytest.fixture(scope="module")
def office():
    return Usd.Stage.Open(str(example_path("office")))


@pytest.fixture(scope="module")
def cornell():
    return Usd.Stage.Open(str(example_path("cornell_box")))


@pytest.fixture(scope="module")
def geometry():
    return json.loads((CORNELL_DIR / "geometry.json").read_text())


@pytest.fixture(scope="module")
def surfaces(geometry):
    return {s["name"]: s for s in geometry["surfaces"]}


# ------------------------------------------------------------------------------------------------
# example_path
# ------------------------------------------------------------------------------------------------

def test_example_path():
    for name, fname in (("office", "office.usda"), ("cornell_box", "cornell_box.usda")):
        p = example_path(name)
        assert isinstance(p, Path) and p.is_file() and p.name == fname
        assert p.parent == REPO / "luxsim" / "examples"
    with pytest.raises(InputError, match="unknown example"):
        example_path("nope")


# ------------------------------------------------------------------------------------------------
# office
# ------------------------------------------------------------------------------------------------

ROOM_MESHES = ["Floor", "Ceiling", "WallSouth", "WallNorth", "WallWest", "WallEast"]


def test_office_stage_metadata(office):
    assert office.HasAuthoredMetadata("metersPerUnit") and office.HasAuthoredMetadata("upAxis")
    assert UsdGeom.GetStageMetersPerUnit(office) == 1.0
    assert UsdGeom.GetStageUpAxis(office) == UsdGeom.Tokens.z
    cld = office.GetRootLayer().customLayerData
    assert "generated by luxsim/examples/make_office.py" in cld["generator"]
    assert cld["description"]
    assert office.GetDefaultPrim().GetPath() == "/World"


def test_office_room_normals_point_inside(office):
    centre = np.array([3.0, 2.0, 1.4])
    lo, hi = [], []
    for name in ROOM_MESHES:
        mesh = UsdGeom.Mesh(office.GetPrimAtPath(f"/World/Room/{name}"))
        assert mesh, name
        check_mesh_basics(mesh)
        faces = list(face_normals_and_centroids(mesh))
        assert len(faces) == 1, f"{name}: one quad face expected"
        for n, c, poly in faces:
            assert len(poly) == 4
            assert np.dot(n, centre - c) > 0, f"{name} faces away from the room"
            lo.append(poly.min(axis=0)), hi.append(poly.max(axis=0))
    np.testing.assert_allclose(np.min(lo, axis=0), [0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(np.max(hi, axis=0), [6.0, 4.0, 2.8], atol=1e-6)
    # the six quads together have the room's surface area
    total = sum(np.linalg.norm(n) for name in ROOM_MESHES
                for n, _, _ in face_normals_and_centroids(UsdGeom.Mesh(office.GetPrimAtPath(f"/World/Room/{name}"))))
    assert total == pytest.approx(2 * (6 * 4 + 6 * 2.8 + 4 * 2.8), rel=1e-6)


def test_office_desk(office):
    mesh = UsdGeom.Mesh(office.GetPrimAtPath("/World/Furniture/Desk"))
    check_mesh_basics(mesh)
    pts = mesh_points(mesh)
    np.testing.assert_allclose(pts.min(axis=0), [2.2, 1.6, 0.695], atol=1e-6)
    np.testing.assert_allclose(pts.max(axis=0), [3.8, 2.4, 0.72], atol=1e-6)
    centre = pts.mean(axis=0)
    normals = []
    for n, c, _ in face_normals_and_centroids(mesh):
        assert np.dot(n, c - centre) > 0, "desk face points into the desk"
        normals.append(n / np.linalg.norm(n))
    assert any(np.allclose(n, [0, 0, 1]) for n in normals)  # the top
    assert len(normals) == 6


def test_office_materials(office):
    expected = {"Room/Floor": 0.2, "Room/Ceiling": 0.8, "Room/WallSouth": 0.5, "Room/WallNorth": 0.5,
                "Room/WallWest": 0.5, "Room/WallEast": 0.5, "Furniture/Desk": 0.5}
    for path, rho in expected.items():
        mat = bound_material(office.GetPrimAtPath(f"/World/{path}"))
        assert str(mat.GetPath()).startswith("/World/Looks/")
        assert mat.GetPrim().GetAttribute("luxsim:reflectance").Get() == pytest.approx(rho, abs=1e-7)
        shader = mat.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        assert tuple(shader.GetInput("diffuseColor").Get()) == pytest.approx((rho,) * 3, abs=1e-7)


def test_office_lights(office):
    lights = [p for p in office.Traverse() if p.IsA(UsdLux.RectLight) and p.GetName().startswith("Panel")]
    assert len(lights) == 4
    centres = []
    for prim in lights:
        light = UsdLux.RectLight(prim)
        assert prim.GetAttribute("luxsim:luminousFlux").Get() == 3600.0
        assert prim.GetAttribute("luxsim:spectrum").Get() == "LED-B3"
        assert light.GetWidthAttr().Get() == pytest.approx(0.6) and light.GetHeightAttr().Get() == pytest.approx(0.6)
        xf = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        emit = np.array(xf.TransformDir((0, 0, -1)))  # UsdLux lights emit along local -Z
        np.testing.assert_allclose(emit / np.linalg.norm(emit), [0, 0, -1], atol=1e-12)
        centres.append(tuple(round(c, 9) for c in xf.ExtractTranslation()))
        # plausible UsdLux luminance for other renderers: Phi / (pi A)
        assert light.GetIntensityAttr().Get() == pytest.approx(3600 / (math.pi * 0.36), rel=1e-6)
    assert sorted(centres) == sorted((x, y, 2.79) for x in (1.5, 4.5) for y in (1.0, 3.0))


def test_office_grids(office):
    p, n = check_grid(office, "/World/Grids/Workplane", 1)
    spacing = 0.2 * 5 ** math.log10(6.0)
    nx, ny = math.ceil(5.0 / spacing), math.ceil(3.0 / spacing)
    assert (nx, ny) == (8, 5) and len(p) == nx * ny
    xs, ys = np.unique(np.round(p[:, 0], 6)), np.unique(np.round(p[:, 1], 6))
    assert len(xs) == nx and len(ys) == ny
    np.testing.assert_allclose(np.diff(xs), 5.0 / nx, atol=1e-6)
    np.testing.assert_allclose(np.diff(ys), 3.0 / ny, atol=1e-6)
    assert np.diff(xs).max() <= spacing and np.diff(ys).max() <= spacing
    np.testing.assert_allclose([xs[0], xs[-1]], [0.5 + 2.5 / nx, 5.5 - 2.5 / nx], atol=1e-6)
    np.testing.assert_allclose([ys[0], ys[-1]], [0.5 + 1.5 / ny, 3.5 - 1.5 / ny], atol=1e-6)
    np.testing.assert_allclose(p[:, 2], 0.75, atol=1e-7)
    np.testing.assert_allclose(n, np.tile([0, 0, 1], (len(p), 1)))

    p, n = check_grid(office, "/World/Grids/DeskTop", 15)
    assert len(p) == 15
    assert len(np.unique(np.round(p[:, 0], 6))) == 5 and len(np.unique(np.round(p[:, 1], 6))) == 3
    assert np.all((p[:, 0] > 2.2) & (p[:, 0] < 3.8) & (p[:, 1] > 1.6) & (p[:, 1] < 2.4))
    np.testing.assert_allclose(p[:, 2], 0.721, atol=1e-7)
    np.testing.assert_allclose(n, np.tile([0, 0, 1], (len(p), 1)))


# ------------------------------------------------------------------------------------------------
# Cornell box: data copies
# ------------------------------------------------------------------------------------------------

def test_cornell_data_copies_match_their_provenance():
    """Every copied file has the md5 recorded in PROVENANCE.md (runs on every machine)."""
    prov = (CORNELL_DIR / "PROVENANCE.md").read_text()
    for f in DATA_FILES:
        digest = hashlib.md5((CORNELL_DIR / f).read_bytes()).hexdigest()
        assert f"`{f}` | `{digest}`" in prov, f"PROVENANCE.md md5 for {f} is stale"


@pytest.mark.skipif(not SHARED_CORNELL.is_dir(), reason=f"{SHARED_CORNELL} (the shared data folder) is not on this machine")
def test_cornell_data_copies_are_byte_identical_to_the_shared_folder():
    for f in DATA_FILES:
        assert (SHARED_CORNELL / f).read_bytes() == (CORNELL_DIR / f).read_bytes(), f
    assert sorted(p.name for p in SHARED_CORNELL.iterdir()) == sorted(DATA_FILES)


# ------------------------------------------------------------------------------------------------
# Cornell box: stage
# ------------------------------------------------------------------------------------------------

ROOM = {"floor": "Floor", "ceiling": "Ceiling", "back_wall": "BackWall", "right_wall": "RightWall",
        "left_wall": "LeftWall"}
BLOCKS = {"short_block": "ShortBlock", "tall_block": "TallBlock"}
BOX_CENTRE = np.array([556.0, 548.8, 559.2]) / 2


def test_cornell_stage_metadata(cornell):
    assert cornell.HasAuthoredMetadata("metersPerUnit") and cornell.HasAuthoredMetadata("upAxis")
    assert UsdGeom.GetStageMetersPerUnit(cornell) == 0.001
    assert UsdGeom.GetStageUpAxis(cornell) == UsdGeom.Tokens.y
    cld = cornell.GetRootLayer().customLayerData
    urls = list(cld["provenance"]["sourceUrls"])
    assert "https://bowers.cornell.edu/computer-graphics/data" in urls
    assert "http://www.graphics.cornell.edu/online/box/data.html" in urls
    assert "geometry as published, mm" in cld["geometry"]
    conv = cld["emissionConvention"]
    assert "radiant exitance" in conv and "not established" in conv and "pi times more" in conv
    assert "generated by validation/cornell_box/build_usd.py" in cld["generator"]
    for f, digest in cld["provenance"]["inputMd5"].items():
        assert hashlib.md5((CORNELL_DIR / f).read_bytes()).hexdigest() == digest


def published_points(s) -> list:
    return list(s["vertices_mm"]) + [v for h in s.get("holes_mm", []) for v in h]


def test_cornell_vertices_as_published(cornell, surfaces, geometry):
    for name, prim_name in {**ROOM, "light": "Light"}.items():
        mesh = UsdGeom.Mesh(cornell.GetPrimAtPath(f"/World/{prim_name}"))
        check_mesh_basics(mesh)
        pts = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float32)
        np.testing.assert_array_equal(pts, np.asarray(published_points(surfaces[name]), dtype=np.float32))
    # the red wall stays one (non-planar) quad
    assert list(UsdGeom.Mesh(cornell.GetPrimAtPath("/World/LeftWall")).GetFaceVertexCountsAttr().Get()) == [4]
    for obj, prim_name in BLOCKS.items():
        mesh = UsdGeom.Mesh(cornell.GetPrimAtPath(f"/World/{prim_name}"))
        check_mesh_basics(mesh)
        pts = mesh_points(mesh)
        published = [s["vertices_mm"] for s in geometry["surfaces"] if s["object"] == obj]
        got = [pts[f].tolist() for f in faces_of(mesh)]
        assert len(got) == 5  # top + 4 sides, no bottom
        # every face is the published polygon, same vertex order, float32-exact
        for g, p in zip(got, published):
            np.testing.assert_array_equal(np.float32(g), np.float32(p))


def test_cornell_room_normals_point_into_box(cornell):
    for prim_name in list(ROOM.values()) + ["Light"]:
        mesh = UsdGeom.Mesh(cornell.GetPrimAtPath(f"/World/{prim_name}"))
        for n, c, poly in face_normals_and_centroids(mesh):
            assert np.dot(n, BOX_CENTRE - c) > 0, f"{prim_name}: a face points out of the box"
            if len(poly) == 4:  # non-planar quad: both triangulations must face inward too
                for tri in (poly[[0, 1, 2]], poly[[0, 2, 3]], poly[[0, 1, 3]], poly[[1, 2, 3]]):
                    assert np.dot(newell(tri), BOX_CENTRE - tri.mean(axis=0)) > 0, prim_name
    # the red wall really is non-planar (3.2 mm, per the data README)
    p = mesh_points(UsdGeom.Mesh(cornell.GetPrimAtPath("/World/LeftWall")))
    n = np.cross(p[1] - p[0], p[2] - p[0])
    assert abs(np.dot(n / np.linalg.norm(n), p[3] - p[0])) == pytest.approx(3.2, abs=0.05)


def test_cornell_block_normals_point_out(cornell):
    for prim_name in BLOCKS.values():
        mesh = UsdGeom.Mesh(cornell.GetPrimAtPath(f"/World/{prim_name}"))
        centre = mesh_points(mesh).mean(axis=0)
        normals = []
        for n, c, _ in face_normals_and_centroids(mesh):
            assert np.dot(n, c - centre) > 0, f"{prim_name}: a face points into the block"
            normals.append(n / np.linalg.norm(n))
        assert sum(np.allclose(n, [0, 1, 0], atol=1e-9) for n in normals) == 1  # top faces up
        assert not any(n[1] < -0.5 for n in normals)  # no bottom face


def _triangles_2d(mesh, published) -> np.ndarray:
    """Triangles of a mesh as (x, z) corners taken from the published double-precision vertices."""
    pub = np.asarray(published, dtype=np.float64)[:, [0, 2]]
    faces = faces_of(mesh)
    assert all(len(f) == 3 for f in faces)
    return pub[np.asarray(faces)]


def inside_polygon(q: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon for many points (x, z)."""
    res = np.zeros(len(q), dtype=bool)
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        crosses = (a[1] > q[:, 1]) != (b[1] > q[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            x = a[0] + (q[:, 1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
        res ^= crosses & (x > q[:, 0])
    return res


def count_in_triangles(q: np.ndarray, tris: np.ndarray) -> np.ndarray:
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]

    def orient(p0, p1, pts):
        return ((p1[:, 0] - p0[:, 0])[None] * (pts[:, 1, None] - p0[:, 1][None])
                - (p1[:, 1] - p0[:, 1])[None] * (pts[:, 0, None] - p0[:, 0][None]))

    o = np.sign(((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])))[None]
    w0, w1, w2 = orient(a, b, q) * o, orient(b, c, q) * o, orient(c, a, q) * o
    return ((w0 > 0) & (w1 > 0) & (w2 > 0)).sum(axis=1)


@pytest.mark.parametrize("name,prim_name,up_sign", [("floor", "Floor", +1), ("ceiling", "Ceiling", -1)])
def test_cornell_holes_are_cut(cornell, surfaces, name, prim_name, up_sign):
    s = surfaces[name]
    mesh = UsdGeom.Mesh(cornell.GetPrimAtPath(f"/World/{prim_name}"))
    outline = np.asarray(s["vertices_mm"], dtype=np.float64)[:, [0, 2]]
    holes = [np.asarray(h, dtype=np.float64)[:, [0, 2]] for h in s["holes_mm"]]
    expected = abs(shoelace(outline)) - sum(abs(shoelace(h)) for h in holes)

    tris = _triangles_2d(mesh, published_points(s))
    assert len(tris) == len(published_points(s)) + 2 * len(holes) - 2
    # all triangles wound like the outline; in (x, z) a +Y normal is a negative signed area
    signed = np.array([shoelace(t) for t in tris])
    assert np.all(np.sign(signed) == -up_sign)
    assert abs(signed.sum()) == pytest.approx(expected, rel=1e-9)
    # the same from the stage's own float32 points (float32 rounding of the coordinates)
    usd_area = 0.0
    for n, _, _ in face_normals_and_centroids(mesh):
        assert np.sign(n[1]) == up_sign
        assert abs(n[0]) <= 1e-9 * abs(n[1]) and abs(n[2]) <= 1e-9 * abs(n[1])
        usd_area += np.linalg.norm(n)
    assert usd_area == pytest.approx(expected, rel=1e-6)

    # no overlap, no gap: sample points (offset so that none lies on an edge) lie in exactly one
    # triangle when inside the region and in none when in a hole or outside the outline
    gx, gz = np.arange(0.37, 556.0, 3.1), np.arange(0.53, 559.2, 2.9)
    X, Z = np.meshgrid(gx, gz)
    q = np.column_stack([X.ravel(), Z.ravel()])
    in_region = inside_polygon(q, outline)
    for h in holes:
        in_region &= ~inside_polygon(q, h)
    counts = count_in_triangles(q, tris)
    assert in_region.sum() > 1000
    np.testing.assert_array_equal(counts, in_region.astype(int))


def test_cornell_light(cornell, surfaces):
    prim = cornell.GetPrimAtPath("/World/Light")
    assert prim.IsA(UsdGeom.Mesh) and prim.HasAPI(UsdLux.MeshLightAPI)
    mesh = UsdGeom.Mesh(prim)
    pts = mesh_points(mesh)
    np.testing.assert_array_equal(pts[:, 1], np.float32(548.8))
    # fills the ceiling's hole exactly and is coplanar with the ceiling
    hole = np.float32(surfaces["ceiling"]["holes_mm"][0])
    assert {tuple(v) for v in np.float32(pts)} == {tuple(v) for v in hole}
    ceiling = mesh_points(UsdGeom.Mesh(cornell.GetPrimAtPath("/World/Ceiling")))
    assert np.all(ceiling[:, 1] == pts[0, 1])
    (n, _, _), = face_normals_and_centroids(mesh)
    np.testing.assert_allclose(n / np.linalg.norm(n), [0, -1, 0], atol=1e-12)
    mat = bound_material(prim)
    assert mat.GetPrim().GetAttribute("luxsim:reflectance").Get() == pytest.approx(0.78, abs=1e-7)
    # spectrum attributes = emission.csv
    em = read_csv(CORNELL_DIR / "emission.csv")
    np.testing.assert_array_equal(np.asarray(prim.GetAttribute("luxsim:spectrum:wavelengths").Get()),
                                  np.float32([float(w) for w in em["wavelength_nm"]]))
    np.testing.assert_array_equal(np.asarray(prim.GetAttribute("luxsim:spectrum:values").Get()),
                                  np.float32([float(v) for v in em["emission"]]))


def test_cornell_light_flux_independent_recomputation(cornell):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from colour.colorimetry import SDS_LEFS_PHOTOPIC
    em = read_csv(CORNELL_DIR / "emission.csv")
    light = json.loads((CORNELL_DIR / "light.json").read_text())
    wl = np.arange(380.0, 781.0, 1.0)
    m_e = np.interp(wl, [float(w) for w in em["wavelength_nm"]], [float(v) for v in em["emission"]])
    V = np.asarray(SDS_LEFS_PHOTOPIC["CIE 1924 Photopic Standard Observer"][wl], dtype=np.float64)
    integral = np.sum(0.5 * (m_e[1:] * V[1:] + m_e[:-1] * V[:-1]) * np.diff(wl))  # trapezoid, W/m^2
    xz = np.asarray(light["vertices_mm"], dtype=np.float64)[:, [0, 2]]
    area_m2 = abs(shoelace(xz)) * 1e-6
    assert area_m2 == pytest.approx(0.01365, rel=1e-12)
    flux = 683.002 * integral * area_m2
    assert flux == pytest.approx(12331.704, rel=1e-7)  # the number quoted in PROVENANCE.md

    prim = cornell.GetPrimAtPath("/World/Light")
    attr = prim.GetAttribute("luxsim:luminousFlux")
    # authored as float (the luxsim convention): exactly the float32 rounding of the flux ...
    assert attr.GetTypeName() == "float"
    assert attr.Get() == float(np.float32(flux))
    # ... and the full-precision value in customLayerData agrees to 1e-9
    cld = cornell.GetRootLayer().customLayerData
    assert cld["lightLuminousFlux_lm"] == pytest.approx(flux, rel=1e-9)
    assert f"{flux:.10g}" in cld["lightFluxDerivation"]
    prov = (CORNELL_DIR / "PROVENANCE.md").read_text()
    assert "12 331.704 lm" in prov and "π×" in prov


def test_cornell_materials(cornell):
    refl = read_csv(CORNELL_DIR / "reflectance.csv")
    assert len(refl["wavelength_nm"]) == 76
    wl = np.float32([float(w) for w in refl["wavelength_nm"]])
    expected_binding = {"Floor": "white", "Ceiling": "white", "BackWall": "white", "RightWall": "green",
                        "LeftWall": "red", "ShortBlock": "white", "TallBlock": "white"}
    for prim_name, col in expected_binding.items():
        mat = bound_material(cornell.GetPrimAtPath(f"/World/{prim_name}")).GetPrim()
        assert str(mat.GetPath()).startswith("/World/Looks/")
        w = np.asarray(mat.GetAttribute("luxsim:reflectance:wavelengths").Get())
        v = np.asarray(mat.GetAttribute("luxsim:reflectance:values").Get())
        assert w.dtype == np.float32 and v.dtype == np.float32
        np.testing.assert_array_equal(w, wl)
        np.testing.assert_array_equal(v, np.float32([float(x) for x in refl[col]]))
        shader = UsdShade.Material(mat).ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        rgb = np.asarray(shader.GetInput("diffuseColor").Get())
        assert np.all((rgb >= 0) & (rgb <= 1))
    # viewer colours are plausible: green is green, red is red, white is near-grey
    rgb = {c: np.asarray(UsdShade.Material(cornell.GetPrimAtPath(f"/World/Looks/{c}"))
                         .ComputeSurfaceSource()[0].GetInput("diffuseColor").Get())
           for c in ("White", "Green", "Red")}
    assert np.argmax(rgb["Green"]) == 1 and np.argmax(rgb["Red"]) == 0
    assert np.ptp(rgb["White"]) < 0.05


def test_cornell_grids(cornell, surfaces):
    p, n = check_grid(cornell, "/World/Grids/Floor", 12)
    assert len(p) <= 25
    np.testing.assert_allclose(p[:, 1], 1.0)
    np.testing.assert_allclose(n, np.tile([0, 1, 0], (len(p), 1)))
    q = p[:, [0, 2]]
    assert np.all(inside_polygon(q, np.asarray(surfaces["floor"]["vertices_mm"])[:, [0, 2]]))
    for h in surfaces["floor"]["holes_mm"]:
        assert not np.any(inside_polygon(q, np.asarray(h)[:, [0, 2]])), "floor sensor inside a block"

    p, n = check_grid(cornell, "/World/Grids/BackWall", 16)
    assert len(p) == 16
    np.testing.assert_allclose(p[:, 2], 559.2 - 1.0, atol=1e-4)
    np.testing.assert_allclose(n, np.tile([0, 0, -1], (len(p), 1)))
    assert np.all((p[:, 0] > 0) & (p[:, 0] < 549.6) & (p[:, 1] > 0) & (p[:, 1] < 548.8))


# ------------------------------------------------------------------------------------------------
# the generators reproduce the committed files byte for byte
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("script,committed", [
    ("luxsim/examples/make_office.py", "luxsim/examples/office.usda"),
    ("validation/cornell_box/build_usd.py", "luxsim/examples/cornell_box.usda"),
])
def test_generators_reproduce_committed_files(tmp_path, script, committed):
    out = tmp_path / Path(committed).name
    run_generator(REPO / script, out)
    assert out.read_bytes() == (REPO / committed).read_bytes(), (
        f"{committed} is stale: rerun `python {script}`")
    assert not list(tmp_path.glob("*.tmp"))
