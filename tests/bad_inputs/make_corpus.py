"""Generate the bad-input corpus (issue 13): files and the exact outcome each must produce.

Every case is a ``luxsim`` command line, the exit status it must end with and a substring its
stderr must contain (an error's one line, or a warning).  Files are written by this script (text
USD, IES, EULUMDAT, CSV); nothing is hand-edited.  Run it to write a corpus folder and list it::

    python tests/bad_inputs/make_corpus.py /tmp/corpus

``tests/test_bad_input_corpus.py`` builds it into a temporary folder and runs every case in-process.
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PHOTOMETRY = ROOT / "luxsim" / "examples" / "photometry"

#: exit statuses (luxsim_cli.guard)
OK, BAD, NOT_CONVERGED = 0, 2, 3


@dataclass
class Case:
    """One corpus entry."""

    id: str
    group: str
    argv: list[str]
    status: int
    needle: str
    notes: str = ""
    forbid: list[str] = field(default_factory=list)


# ------------------------------------------------------------------------------------ stage text
ROOM_IDX = "[3, 2, 1, 0,  5, 6, 7, 4,  1, 5, 4, 0,  2, 6, 5, 1,  3, 7, 6, 2,  0, 4, 7, 3]"  # faces inward
INVERTED_IDX = "[0, 1, 2, 3,  4, 7, 6, 5,  0, 4, 5, 1,  1, 5, 6, 2,  2, 6, 7, 3,  3, 7, 4, 0]"
ROOM_POINTS = "[(0, 0, 0), (0, 2, 0), (2, 2, 0), (2, 0, 0), (0, 0, 2), (0, 2, 2), (2, 2, 2), (2, 0, 2)]"


def usda(body: str, up: str = "Z", mpu: str = "1", layer_meta: str = "") -> str:
    return f'#usda 1.0\n(\n    metersPerUnit = {mpu}\n    upAxis = "{up}"\n{layer_meta})\n\n{body}\n'


def room(idx: str = ROOM_IDX, points: str = ROOM_POINTS, props: str = "float luxsim:reflectance = 0.5",
         name: str = "Room", counts: str = "[4, 4, 4, 4, 4, 4]") -> str:
    return (f'def Mesh "{name}"\n{{\n    int[] faceVertexCounts = {counts}\n    int[] faceVertexIndices = {idx}\n'
            f'    point3f[] points = {points}\n    {props}\n}}\n')


def light(kind: str = "RectLight", props: str = "float inputs:width = 0.4\n    float inputs:height = 0.4",
          flux: str = "float luxsim:luminousFlux = 1000", translate: str = "(1, 1, 1.99)", name: str = "Lamp",
          ops: str = "") -> str:
    order = '"xformOp:translate"' + ("".join(f', "{o.split()[1].split("=")[0]}"' for o in ops.splitlines() if o.strip()))
    return (f'def {kind} "{name}"\n{{\n    {props}\n    {flux}\n    double3 xformOp:translate = {translate}\n'
            f'    {ops}\n    uniform token[] xformOpOrder = [{order}]\n}}\n')


def xform(name: str, op: str, child: str) -> str:
    opname = op.split()[1]
    inner = "\n".join("    " + line for line in child.splitlines())
    return f'def Xform "{name}"\n{{\n    {op}\n    uniform token[] xformOpOrder = ["{opname}"]\n{inner}\n}}\n'


def grid(points: str = "[(1, 1, 0.8)]", normals: str | None = "[(0, 0, 1)]", name: str = "Grid") -> str:
    n = f"    normal3f[] normals = {normals}\n" if normals is not None else ""
    return f'def Points "{name}"\n{{\n    point3f[] points = {points}\n{n}    bool luxsim:sensor = 1\n}}\n'


def photometric_light(file: str) -> str:
    return light("SphereLight", props=f'float inputs:radius = 0.05\n    asset luxsim:photometry:file = @{file}@',
                 flux="", translate="(1, 1, 1.9)")


# ------------------------------------------------------------------------------------ photometry
def ies_lines() -> list[str]:
    return (PHOTOMETRY / "downlight_lambertian.ies").read_text().splitlines()


def ldt_lines() -> list[str]:
    return (PHOTOMETRY / "downlight_lambertian.ldt").read_text().splitlines()


def _tilt(lines: list[str]) -> int:
    return next(i for i, l in enumerate(lines) if l.startswith("TILT="))


def ies_variants() -> dict[str, tuple[str, str]]:
    """name -> (file text, needle)."""
    L = ies_lines()
    t = _tilt(L)
    head = L[t + 1].split()   # lamps lumens mult nV nH type units w l h
    out = {}
    out["ies_empty"] = ("", "no 'TILT=' line found")
    out["ies_no_tilt"] = ("\n".join(L[:t] + L[t + 1:]) + "\n", "no 'TILT=' line found")
    out["ies_truncated_header"] = ("\n".join(L[:t + 1]) + "\n", "ies_truncated_header.ies:")
    out["ies_truncated_candela"] = ("\n".join(L[:-1]) + "\n", "ies_truncated_candela.ies:")
    neg = L[:-2] + [L[-2].replace("951.2959", "-951.2959")] + L[-1:]
    out["ies_negative_candela"] = ("\n".join(neg) + "\n", "negative")
    h = list(head)
    h[3] = "25"  # more vertical angles declared than given
    out["ies_wrong_count"] = ("\n".join(L[:t + 1] + [" ".join(h)] + L[t + 2:]) + "\n", "ies_wrong_count.ies:")
    h = list(head)
    h[1] = "-5"
    out["ies_negative_lumens"] = ("\n".join(L[:t + 1] + [" ".join(h)] + L[t + 2:]) + "\n",
                                  "lumens per lamp must be >= 0 or -1")
    h = list(head)
    h[2] = "-1"
    out["ies_negative_multiplier"] = ("\n".join(L[:t + 1] + [" ".join(h)] + L[t + 2:]) + "\n",
                                      "negative candela multiplier")
    h = list(head)
    h[2] = "1e308"
    out["ies_overflow"] = ("\n".join(L[:t + 1] + [" ".join(h)] + L[t + 2:]) + "\n", "overflow")
    ang = L[:t + 3] + [L[t + 3].replace("0 5 10", "0 10 5")] + L[t + 4:]
    out["ies_angles_not_increasing"] = ("\n".join(ang) + "\n", "not strictly increasing")
    txt = L[:-1] + [L[-1].replace("613.817", "abc")] if "613.817" in L[-1] else L[:-2] + [L[-2].replace("613.817", "abc")] + L[-1:]
    out["ies_not_a_number"] = ("\n".join(txt) + "\n", "expected a number")
    h = list(head)
    h[5] = "7"
    out["ies_bad_photometric_type"] = ("\n".join(L[:t + 1] + [" ".join(h)] + L[t + 2:]) + "\n", "unsupported")
    return out


def ldt_variants() -> dict[str, tuple[str, str]]:
    L = ldt_lines()
    out = {}
    out["ldt_empty"] = ("", "empty file")
    out["ldt_truncated_header"] = ("\n".join(L[:20]) + "\n", "truncated EULUMDAT header")
    out["ldt_truncated_intensities"] = ("\n".join(L[:-5]) + "\n", "ldt_truncated_intensities.ldt:")
    neg = list(L)
    neg[28] = "-3000"  # line 29: total lamp flux
    out["ldt_negative_flux"] = ("\n".join(neg) + "\n", "negative lamp flux")
    mc = list(L)
    mc[2], mc[3] = "2", "35"  # Isym 2 (symmetric about C0-C180) needs Mc a multiple of 2
    out["ldt_mc_not_multiple"] = ("\n".join(mc) + "\n", "must be a multiple")
    nn = list(L)
    nn[5] = "thirty-seven"
    out["ldt_not_a_number"] = ("\n".join(nn) + "\n", "expected a number")
    lor = list(L)
    lor[22] = "-50"
    out["ldt_negative_lor"] = ("\n".join(lor) + "\n", "negative light output ratio")
    return out


# ------------------------------------------------------------------------------------ CSV
CSV_HEAD = "label,x_m,y_m,z_m,nx,ny,nz,E_lux,sigma_lux,meter_class"
CSV_ROWS = ["M1,1.0,1.0,0.75,0.0,0.0,1.0,400.0,,B", "M2,0.6,0.6,0.75,0.0,0.0,1.0,350.0,,B"]


def csv_variants() -> dict[str, tuple[bytes, str]]:
    def c(lines):
        return ("\n".join(lines) + "\n").encode()
    r1, r2 = CSV_ROWS
    return {
        "csv_empty": (b"", "empty: expected a header row"),
        "csv_header_only": (c([CSV_HEAD]), "no readings after the header"),
        "csv_missing_column": (c(["label,x_m,y_m,z_m,E_lux,sigma_lux", "M1,1,1,0.75,400,5"]), "header lacks column(s)"),
        "csv_unknown_column": (c([CSV_HEAD + ",colour", r1 + ",red"]), "unknown column(s)"),
        "csv_no_sigma_column": (c(["x_m,y_m,z_m,nx,ny,nz,E_lux", "1,1,0.75,0,0,1,400"]),
                                "header needs a sigma_lux or a meter_class column"),
        "csv_not_a_number": (c([CSV_HEAD, r1.replace("0.75", "abc", 1)]), "csv_not_a_number.csv:2: column z_m"),
        "csv_nan": (c([CSV_HEAD, r1.replace("400.0", "nan")]), "is not finite"),
        "csv_zero_normal": (c([CSV_HEAD, r1.replace(",0.0,0.0,1.0,", ",0.0,0.0,0.0,")]), "the normal (nx, ny, nz) is zero"),
        "csv_negative_E": (c([CSV_HEAD, r1.replace("400.0", "-3")]), "E_lux must be >= 0"),
        "csv_zero_sigma": (c([CSV_HEAD, r1.replace(",,B", ",0,")]), "sigma_lux must be > 0"),
        "csv_bad_class": (c([CSV_HEAD, r1.replace(",B", ",Q")]), "meter_class must be one of L, A, B, C"),
        "csv_no_sigma_no_class": (c([CSV_HEAD, r1.replace(",B", ",")]), "needs sigma_lux or meter_class"),
        "csv_extra_field": (c([CSV_HEAD, r1 + ",extra", r2]), "fields, the header has"),
        "csv_not_utf8": (b"\xff\xfe\x00\x01" + bytes(range(128, 256)), "not a UTF-8 text file"),
    }


# ------------------------------------------------------------------------------------ the corpus
def build(folder: str | Path) -> list[Case]:
    """Write every file of the corpus into ``folder`` and return the cases."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    cases: list[Case] = []

    def write(name: str, text: str | bytes) -> str:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)
        return str(p)

    def out(case_id: str) -> str:
        return str(d / "out" / case_id)

    def solve(case_id, group, scene, status, needle, *flags, notes="", forbid=()):
        cases.append(Case(case_id, group, ["solve", scene, "--quality", "draft", "--no-mesh-error", "--quiet",
                                           "--out", out(case_id), *flags], status, needle, notes, list(forbid)))

    def stage(case_id, group, body, status, needle, *flags, up="Z", mpu="1", notes="", forbid=(), layer_meta=""):
        path = write(f"{case_id}.usda", usda(body, up=up, mpu=mpu, layer_meta=layer_meta))
        solve(case_id, group, path, status, needle, *flags, notes=notes, forbid=forbid)

    good_body = room() + light()
    good = write("good.usda", usda(good_body))

    # ---------------------------------------------------------------- stages
    solve("stage_missing", "stage", str(d / "missing.usda"), BAD, "missing.usda")
    solve("stage_not_usd", "stage", write("junk.usda", "#usda 1.0\n(((( not usd\n"), BAD, "junk.usda: not a readable USD file")
    solve("stage_empty_file", "stage", write("empty_file.usda", ""), BAD, "empty_file.usda")
    solve("stage_binary_junk", "stage", write("junk.usdc", bytes(range(256)) * 4), BAD, "junk.usdc")
    (d / "a_folder.usda").mkdir(exist_ok=True)
    solve("stage_is_a_folder", "stage", str(d / "a_folder.usda"), BAD, "a_folder.usda")
    solve("stage_wrong_suffix", "stage", write("scene.txt", "hello"), BAD, "scene.txt")
    stage("stage_no_geometry", "stage", light(), BAD, "no geometry")
    stage("stage_mpu_zero", "stage", good_body, BAD, "metersPerUnit must be > 0", mpu="0")
    stage("stage_mpu_negative", "stage", good_body, BAD, "metersPerUnit must be > 0", mpu="-1")
    stage("stage_missing_sublayer", "stage", good_body, BAD, "gone.usda",
          layer_meta='    subLayers = [@./gone.usda@]\n')
    stage("stage_missing_reference", "stage", good_body + 'def Xform "Ref" (\n    references = @./nowhere.usda@</X>\n)\n{\n}\n',
          BAD, "nowhere.usda")
    stage("stage_up_axis_x", "stage", good_body, OK, "upAxis 'X' is not \"Y\" or \"Z\"", up="X")
    stage("stage_no_luminaires", "stage", room(), OK, "the stage has no luminaires")

    # ---------------------------------------------------------------- meshes
    stage("mesh_nan_point", "mesh", room(points=ROOM_POINTS.replace("(2, 2, 2)", "(nan, 2, 2)")) + light(),
          BAD, "/Room: 1 point(s) are NaN or infinite")
    stage("mesh_inf_point", "mesh", room(points=ROOM_POINTS.replace("(2, 2, 2)", "(inf, 2, 2)")) + light(),
          BAD, "/Room: 1 point(s) are NaN or infinite")
    stage("mesh_index_out_of_range", "mesh", room(idx=ROOM_IDX.replace("[3, 2", "[9, 2")) + light(),
          BAD, "/Room: faceVertexCounts/faceVertexIndices are inconsistent")
    stage("mesh_negative_index", "mesh", room(idx=ROOM_IDX.replace("[3, 2", "[-1, 2")) + light(),
          BAD, "/Room: faceVertexCounts/faceVertexIndices are inconsistent")
    stage("mesh_counts_mismatch", "mesh", room(counts="[4, 4, 4, 4, 4, 5]") + light(),
          BAD, "/Room: faceVertexCounts/faceVertexIndices are inconsistent")
    stage("mesh_two_vertex_face", "mesh", room(counts="[4, 4, 4, 4, 4, 2, 2]") + light(),
          BAD, "/Room: faceVertexCounts/faceVertexIndices are inconsistent")
    stage("mesh_without_points", "mesh", good_body + 'def Mesh "Empty"\n{\n}\n', OK,
          "/Empty: mesh without points or faces, skipped")
    deg = room(name="Deg", counts="[3, 3]", idx="[0, 1, 2, 0, 0, 1]", points="[(0.5, 0.5, 0.5), (1, 1, 1), (1.5, 1.5, 1.5)]")
    stage("mesh_all_degenerate", "mesh", good_body + deg, OK, "skipped 2 degenerate (zero-area) triangle(s)")
    stage("mesh_only_degenerate_geometry", "mesh", deg + light(), BAD,
          "no geometry with area: all 2 triangle(s) are degenerate (zero area)",
          notes="the only mesh has no area: nothing to light, not a reshape traceback")
    stage("mesh_hole_out_of_range", "mesh", room(props="float luxsim:reflectance = 0.5\n    int[] holeIndices = [17]")
          + light(), BAD, "/Room.holeIndices: face index 17 out of range: the mesh has 6 faces")
    stage("material_reflectance_negative", "material", room(props="float luxsim:reflectance = -0.2") + light(),
          BAD, "/Room: luxsim:reflectance must be within [0, 1]")
    stage("material_reflectance_above_one", "material", room(props="float luxsim:reflectance = 1.5") + light(),
          BAD, "/Room: luxsim:reflectance must be within [0, 1]")
    stage("material_reflectance_nan", "material", room(props="float luxsim:reflectance = nan") + light(),
          BAD, "/Room: luxsim:reflectance must be within [0, 1]")
    spec = 'float[] luxsim:reflectance:wavelengths = [400, 500, 600]\n    float[] luxsim:reflectance:values = [0.5, 0.5]'
    stage("material_spectral_length_mismatch", "material", room(props=spec) + light(), BAD,
          "must have the same non-zero length")
    spec = 'float[] luxsim:reflectance:wavelengths = [400, 600, 500]\n    float[] luxsim:reflectance:values = [0.5, 0.5, 0.5]'
    stage("material_spectral_not_increasing", "material", room(props=spec) + light(), BAD, "strictly increasing")
    spec = 'float[] luxsim:reflectance:wavelengths = [400, 500, 600]\n    float[] luxsim:reflectance:values = [0.5, 1.5, 0.5]'
    stage("material_spectral_above_one", "material", room(props=spec) + light(), BAD, "/Room")
    stage("material_none", "material", room(props="") + light(), OK, "no material on 1 prim(s)")
    stage("stage_unsupported_gprim", "stage", good_body + 'def Sphere "Ball"\n{\n}\n', OK,
          "skipped 1 unsupported Sphere prim(s): /Ball")

    # ---------------------------------------------------------------- transforms
    stage("xform_nan_translate_mesh", "transform",
          xform("Shift", "double3 xformOp:translate = (nan, 0, 0)", room()) + light(), BAD,
          "/Shift/Room: world transform is not finite")
    stage("xform_zero_scale_mesh", "transform",
          good_body + xform("Flat", "double3 xformOp:scale = (0, 1, 1)", room(name="Box")), OK,
          "/Flat/Box: zero-scale (singular) world transform: skipped")
    stage("xform_inf_scale_light", "transform", room() + xform("Big", "double3 xformOp:scale = (inf, 1, 1)", light()),
          BAD, "/Big/Lamp: world transform is not finite")
    stage("xform_zero_scale_light", "transform", room() + xform("Gone", "double3 xformOp:scale = (1, 0, 1)", light()),
          BAD, "/Gone/Lamp: world transform is singular")
    stage("xform_singular_sensor_grid", "transform",
          good_body + xform("G", "double3 xformOp:scale = (1, 1, 0)", grid()), BAD,
          "/G/Grid: world transform is singular")
    stage("xform_nan_rotate_light", "transform",
          room() + light(ops="float xformOp:rotateX = nan"), BAD, "/Lamp: world transform is not finite")

    # ---------------------------------------------------------------- lights
    stage("light_width_zero", "light", room() + light(props="float inputs:width = 0\n    float inputs:height = 0.4"),
          OK, "/Lamp: zero emitting area (rect light, e.g. inputs:width, inputs:height or inputs:radius = 0): emits "
              "nothing; dropped (its 1000 lm are not counted)")
    stage("light_width_nan", "light", room() + light(props="float inputs:width = nan\n    float inputs:height = 0.4"),
          BAD, "/Lamp.inputs:width: must be a finite number")
    stage("light_width_negative", "light", room() + light(props="float inputs:width = -0.4\n    float inputs:height = 0.4"),
          BAD, "/Lamp.inputs:width: must be >= 0")
    stage("light_height_inf", "light", room() + light(props="float inputs:width = 0.4\n    float inputs:height = inf"),
          BAD, "/Lamp.inputs:height: must be a finite number")
    stage("light_disk_radius_zero", "light", room() + light("DiskLight", props="float inputs:radius = 0"),
          OK, "/Lamp: zero emitting area (disk light")
    stage("light_disk_radius_negative", "light", room() + light("DiskLight", props="float inputs:radius = -1"),
          BAD, "/Lamp.inputs:radius: must be >= 0")
    stage("light_sphere_radius_nan", "light", room() + light("SphereLight", props="float inputs:radius = nan"),
          BAD, "/Lamp.inputs:radius: must be a finite number")
    stage("light_cylinder_length_negative", "light",
          room() + light("CylinderLight", props="float inputs:length = -1\n    float inputs:radius = 0.02"),
          BAD, "/Lamp.inputs:length: must be >= 0")
    stage("light_nan_translate", "light", room() + light(translate="(nan, 1, 1.99)"), BAD,
          "/Lamp: world transform is not finite")
    stage("light_exposure_overflow", "light", room() + light(flux="float inputs:exposure = 1e6"), BAD,
          "/Lamp.inputs:exposure: = 1e+06 overflows")
    stage("light_exposure_nan", "light", room() + light(flux="float inputs:exposure = nan"), BAD,
          "/Lamp.inputs:exposure: must be a finite number")
    stage("light_exposure_extreme_high", "light",
          room() + light(flux="float luxsim:luminousFlux = 1000\n    float inputs:exposure = 30"), OK,
          "/Lamp: inputs:exposure = 30 is extreme")
    stage("light_exposure_extreme_low", "light",
          room() + light(flux="float inputs:intensity = 1000\n    float inputs:exposure = -40"), OK,
          "/Lamp: inputs:exposure = -40 is extreme")
    stage("light_intensity_negative", "light", room() + light(flux="float inputs:intensity = -5"), BAD,
          "/Lamp.inputs:intensity: must be >= 0")
    stage("light_intensity_nan", "light", room() + light(flux="float inputs:intensity = nan"), BAD,
          "/Lamp.inputs:intensity: must be a finite number")
    stage("light_flux_negative", "light", room() + light(flux="float luxsim:luminousFlux = -1"), BAD,
          "/Lamp: luxsim:luminousFlux must be a finite number >= 0 lm")
    stage("light_flux_nan", "light", room() + light(flux="float luxsim:luminousFlux = nan"), BAD,
          "/Lamp: luxsim:luminousFlux must be a finite number >= 0 lm")
    stage("light_flux_zero", "light", room() + light(flux="float luxsim:luminousFlux = 0"), OK,
          "/Lamp: luminous flux 0 lm: emits nothing")
    stage("light_outside_room", "light", room() + light(translate="(5, 5, 1)"), OK,
          "1 luminaire(s) outside every room (most rays from them escape the geometry): /Lamp")
    stage("room_inverted", "light", room(idx=INVERTED_IDX) + light(), OK,
          "inverted one-sided surfaces: 1 luminaire(s) (/Lamp) see only the back of 1 one-sided prim(s) (/Room)")
    stage("room_inverted_flipped", "light", room(idx=INVERTED_IDX) + light(), OK,
          "--flip-inverted: reversed the front side of 1 prim(s): /Room", "--flip-inverted",
          forbid=["inverted one-sided surfaces"])

    # ---------------------------------------------------------------- photometric files
    for name, (text, needle) in {**ies_variants(), **ldt_variants()}.items():
        suffix = ".ies" if name.startswith("ies") else ".ldt"
        write(name + suffix, text)
        stage(f"photometry_{name}", "photometry", room() + photometric_light(name + suffix), BAD, needle)
    stage("photometry_missing_file", "photometry", room() + photometric_light("nowhere.ies"), BAD, "nowhere.ies")
    write("lamp.txt", "not photometry")
    stage("photometry_wrong_suffix", "photometry", room() + photometric_light("lamp.txt"), BAD,
          "unsupported photometry file type")
    (d / "dir.ies").mkdir(exist_ok=True)
    stage("photometry_is_a_folder", "photometry", room() + photometric_light("dir.ies"), BAD, "dir.ies")

    # ---------------------------------------------------------------- sensors
    stage("sensor_nan_point", "sensor", good_body + grid("[(1, 1, 0.8), (nan, 1, 0.8)]", "[(0, 0, 1), (0, 0, 1)]"),
          BAD, "/Grid: 1 point(s) are NaN or infinite")
    stage("sensor_zero_normal", "sensor", good_body + grid(normals="[(0, 0, 0)]"), BAD,
          "/Grid: sensor normals must be finite and non-zero")
    stage("sensor_normal_count", "sensor", good_body + grid("[(1, 1, 0.8), (0.5, 0.5, 0.8), (1.5, 1.5, 0.8)]",
                                                            "[(0, 0, 1), (0, 0, 1)]"),
          OK, "/Grid: 2 normals for 3 points; using the up axis")
    stage("sensor_no_points", "sensor", good_body + 'def Points "Grid"\n{\n    bool luxsim:sensor = 1\n}\n', OK,
          "/Grid: luxsim:sensor grid without points, skipped")
    stage("sensor_outside_room", "sensor", good_body + grid("[(1, 1, 0.8), (5, 5, 0.8)]", "[(0, 0, 1), (0, 0, 1)]"),
          OK, "1 sensor(s) outside every room (most rays from them escape the geometry): /Grid[1]")
    solid = room(name="Desk", idx=INVERTED_IDX,
                 points="[(0.2, 0.2, 0.1), (0.2, 0.6, 0.1), (0.6, 0.6, 0.1), (0.6, 0.2, 0.1), "
                        "(0.2, 0.2, 0.7), (0.2, 0.6, 0.7), (0.6, 0.6, 0.7), (0.6, 0.2, 0.7)]")
    stage("sensor_inside_solid", "sensor",
          good_body + solid + grid("[(1.5, 1.5, 0.8), (0.4, 0.4, 0.4)]", "[(0, 0, 1), (0, 0, 1)]"), OK,
          "1 sensor(s) inside a solid (every direction meets the back of one-sided /Desk): /Grid[1]")

    # ---------------------------------------------------------------- measurements CSV (calibrate)
    for name, (data, needle) in csv_variants().items():
        f = write(name + ".csv", data)
        cases.append(Case(f"csv_{name[4:]}", "csv", ["calibrate", good, "--measurements", f, "--out", out(name)],
                          BAD, needle if name != "csv_not_a_number" else needle.replace("csv_not_a_number.csv", f)))
    cases.append(Case("csv_missing", "csv", ["calibrate", good, "--measurements", str(d / "nope.csv"), "--out",
                                             out("csv_missing")], BAD, "measurements file not found"))
    ok_csv = write("ok.csv", "\n".join([CSV_HEAD, *CSV_ROWS]) + "\n")

    # ---------------------------------------------------------------- command-line flags
    def flag(case_id, argv, status, needle, notes=""):
        cases.append(Case(case_id, "flag", argv, status, needle, notes))

    S = ["solve", good, "--quality", "draft", "--quiet"]
    flag("solve_quality_unknown", S[:2] + ["--quality", "ultra", "--out", out("q")], BAD, "ultra")
    flag("solve_seed_negative", S + ["--seed", "-1", "--out", out("seed")], BAD, "--seed")
    flag("solve_seed_text", S + ["--seed", "abc", "--out", out("seed2")], BAD, "--seed")
    flag("solve_bands_zero", S + ["--bands", "0", "--out", out("b0")], BAD, "--bands")
    flag("solve_bands_negative", S + ["--bands", "-3", "--out", out("b1")], BAD, "--bands")
    flag("solve_bands_text", S + ["--bands", "two", "--out", out("b2")], BAD, "--bands")
    flag("solve_solver_unknown", S + ["--solver", "magic", "--out", out("s")], BAD, "--solver")
    flag("solve_patch_edge_zero", S + ["--patch-edge", "0", "--out", out("pe0")], BAD, "--patch-edge")
    flag("solve_patch_edge_nan", S + ["--patch-edge", "nan", "--out", out("pe1")], BAD, "--patch-edge")
    flag("solve_patch_edge_negative", S + ["--patch-edge", "-1", "--out", out("pe2")], BAD, "--patch-edge")
    flag("solve_rays_per_patch_zero", S + ["--rays-per-patch", "0", "--out", out("r0")], BAD, "--rays-per-patch")
    flag("solve_gather_rays_zero", S + ["--gather-rays", "0", "--out", out("g0")], BAD, "--gather-rays")
    flag("solve_gather_rays_negative", S + ["--gather-rays", "-5", "--out", out("g1")], BAD, "--gather-rays")
    flag("solve_tolerance_negative", S + ["--tolerance", "-1", "--out", out("t0")], BAD, "--tolerance")
    flag("solve_tolerance_nan", S + ["--tolerance", "nan", "--out", out("t1")], BAD, "--tolerance")
    flag("solve_form_factors_unknown", S + ["--form-factors", "guess", "--out", out("ff")], BAD, "--form-factors")
    flag("solve_target_error_zero", S + ["--target-error", "0", "--out", out("te0")], BAD, "--target-error")
    flag("solve_target_error_above_100", S + ["--target-error", "150%", "--out", out("te1")], BAD, "--target-error")
    flag("solve_max_time_negative", S + ["--target-error", "5%", "--max-time", "-1", "--out", out("mt0")], BAD,
         "--max-time")
    flag("solve_max_time_nan", S + ["--target-error", "5%", "--max-time", "nan", "--out", out("mt1")], BAD,
         "--max-time")
    flag("solve_purpose_unknown", S + ["--purpose", "final", "--out", out("pu")], BAD, "--purpose")
    a_file = write("a_file", "x")
    flag("solve_out_is_a_file", S + ["--out", a_file], BAD, "--out exists and is not a folder")
    flag("solve_out_under_a_file", S + ["--out", a_file + "/sub"], BAD, "a_file")
    foreign = d / "foreign_out"
    foreign.mkdir(exist_ok=True)
    (foreign / "notes.txt").write_text("mine")
    flag("solve_out_foreign_files", S + ["--out", str(foreign)], BAD, "not part of a luxsim output set (notes.txt)")
    flag("solve_unknown_flag", S + ["--frobnicate", "--out", out("uf")], BAD, "unrecognized arguments: --frobnicate")
    flag("no_subcommand", [], BAD, "the following arguments are required")
    flag("unknown_subcommand", ["bake-a-cake"], BAD, "invalid choice")
    flag("solve_not_converged", ["solve", good, "--quality", "draft", "--no-mesh-error", "--quiet",
                                 "--tolerance", "1e-300", "--out", out("nc")], NOT_CONVERGED,
         "the solve did not converge")
    empty_cases = d / "empty_cases"
    empty_cases.mkdir(exist_ok=True)
    flag("validate_cases_dir_empty", ["validate", "--cases-dir", str(empty_cases), "--out", out("v0")], BAD,
         "no case files (*.json) in this folder")
    flag("validate_cases_dir_missing", ["validate", "--cases-dir", str(d / "nowhere"), "--out", out("v1")], BAD,
         "case folder not found")
    bad_cases = d / "bad_cases"
    bad_cases.mkdir(exist_ok=True)
    (bad_cases / "broken.json").write_text("{ not json")
    flag("validate_case_file_not_json", ["validate", "--cases-dir", str(bad_cases), "--out", out("v2")], BAD,
         "broken.json")
    flag("validate_suite_unknown", ["validate", "--suite", "huge", "--out", out("v3")], BAD, "invalid choice: 'huge'")
    flag("validate_case_unknown", ["validate", "--case", "NOPE-1", "--out", out("v4")], BAD, "unknown case id(s)")
    flag("validate_override_syntax", ["validate", "--case-override", "no-equals-sign", "--out", out("v5")], BAD,
         "--case-override")
    C = ["calibrate", good, "--measurements", ok_csv]
    flag("calibrate_quality_unknown", C + ["--quality", "ultra", "--out", out("c0")], BAD, "ultra")
    flag("calibrate_mcmc_quality_unknown", C + ["--mcmc-quality", "fast", "--out", out("c1")], BAD, "fast")
    flag("calibrate_seed_negative", C + ["--seed", "-1", "--out", out("c2")], BAD, "--seed")
    flag("calibrate_model_discrepancy_negative", C + ["--model-discrepancy", "-0.1", "--out", out("c3")], BAD,
         "--model-discrepancy")
    flag("calibrate_p_threshold_above_one", C + ["--p-threshold", "2", "--out", out("c4")], BAD, "--p-threshold")
    flag("calibrate_walkers_one", C + ["--walkers", "1", "--out", out("c5")], BAD, "--walkers")
    flag("calibrate_tau_factor_zero", C + ["--tau-factor", "0", "--out", out("c6")], BAD, "--tau-factor")
    flag("calibrate_max_time_negative", C + ["--max-time", "-5", "--out", out("c7")], BAD, "--max-time")
    flag("calibrate_out_is_a_file", C + ["--out", a_file], BAD, "a_file")
    flag("calibrate_workers_zero", C + ["--workers", "0", "--out", out("c8")], BAD, "--workers")
    flag("calibrate_workers_with_scheduler", C + ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1", "--out",
                                                  out("c9")], BAD, "not with --scheduler")
    flag("export_missing_scene", ["export", "radiance", str(d / "missing.usda"), out("e0")], BAD, "missing.usda")
    flag("export_dir_is_a_file", ["export", "radiance", good, a_file], BAD, "a_file")
    T = ["tradeoff", good, "--quiet"]
    flag("tradeoff_presets_unknown", T + ["--presets", "draft,ultra", "--out", out("to0")], BAD, "ultra")
    flag("tradeoff_runs_zero", T + ["--runs", "0", "--out", out("to1")], BAD, "--runs")
    flag("tradeoff_tolerance_negative", T + ["--tolerance", "-1", "--out", out("to2")], BAD, "--tolerance")
    flag("tradeoff_reference_unknown", T + ["--reference", "best", "--out", out("to3")], BAD, "best")
    flag("tradeoff_seed_negative", T + ["--seed", "-2", "--out", out("to4")], BAD, "--seed")
    return cases


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: make_corpus.py FOLDER", file=sys.stderr)
        return 2
    cases = build(argv[0])
    (Path(argv[0]) / "cases.json").write_text(json.dumps([asdict(c) for c in cases], indent=1))
    print(f"{len(cases)} cases written to {argv[0]} (cases.json)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
