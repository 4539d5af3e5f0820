"""Composition errors are errors (issue 11, item 1): a missing sublayer, reference or payload, or a
sublayer cycle, stops the read with one InputError naming the layer and prim; payloads are loaded."""

from pathlib import Path

import pytest

from luxsim.errors import InputError
from luxsim.usd.read import read_stage
from luxsim_cli.main import main

ROOM = """
def Xform "World" {
    def Mesh "Floor" {
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(0, 0, 0), (4, 0, 0), (4, 3, 0), (0, 3, 0)]
        custom float luxsim:reflectance = 0.5
    }
    def RectLight "Lamp" {
        float inputs:width = 0.5
        float inputs:height = 0.5
        custom float luxsim:luminousFlux = 1000
        double3 xformOp:translate = (2, 1.5, 2.5)
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }
    def Points "Grid" {
        point3f[] points = [(2, 1.5, 0.8)]
        custom bool luxsim:sensor = true
    }
"""


def _write(path: Path, text: str) -> Path:
    path.write_text("#usda 1.0\n" + text)
    return path


@pytest.mark.parametrize("arc, needle", [
    ('(\n    subLayers = [@missing_sub.usda@]\n)\n' + ROOM + "}\n", "missing_sub.usda"),
    (ROOM + '    def "Chair" (references = @missing_ref.usda@</Chair>) {}\n}\n', "missing_ref.usda"),
    (ROOM + '    def "Desk" (payload = @missing_payload.usda@</Desk>) {}\n}\n', "missing_payload.usda"),
])
def test_missing_layer_reference_or_payload_is_an_error_naming_it(tmp_path, arc, needle):
    stage = _write(tmp_path / "room.usda", arc)
    with pytest.raises(InputError) as err:
        read_stage(stage)
    msg = str(err.value)
    print("\n" + msg)
    assert "composition error" in msg and needle in msg and "room.usda" in msg


def test_sublayer_cycle_is_an_error(tmp_path):
    _write(tmp_path / "b.usda", "(\n    subLayers = [@c.usda@]\n)\n")
    _write(tmp_path / "c.usda", "(\n    subLayers = [@b.usda@]\n)\n")
    with pytest.raises(InputError, match="cycle"):
        read_stage(tmp_path / "b.usda")


def test_cli_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys):
    stage = _write(tmp_path / "room.usda", ROOM + '    def "Chair" (references = @gone.usda@</Chair>) {}\n}\n')
    out = tmp_path / "out"
    assert main(["solve", str(stage), "--out", str(out), "--quiet", "--quality", "draft"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gone.usda" in err[0] and "</World/Chair>" in err[0], err
    assert not out.exists()


def test_payloads_are_loaded(tmp_path):
    """Geometry that only a payload brings in is lit (Usd.Stage.LoadAll)."""
    _write(tmp_path / "desk.usda", '''def Mesh "Desk" {
    int[] faceVertexCounts = [4]
    int[] faceVertexIndices = [0, 1, 2, 3]
    point3f[] points = [(1, 1, 0.7), (2, 1, 0.7), (2, 2, 0.7), (1, 2, 0.7)]
    custom float luxsim:reflectance = 0.5
}
''')
    stage = _write(tmp_path / "room.usda", ROOM + '    def "Desk" (payload = @desk.usda@</Desk>) {}\n}\n')
    scene = read_stage(stage)
    assert "/World/Desk" in scene.surfaces.prim_paths, scene.surfaces.prim_paths


def test_proxy_and_guide_prims_are_not_lit_unless_asked(tmp_path):
    """What a final render shows: a proxy twin beside its render twin is skipped by default."""
    stage = _write(tmp_path / "room.usda", ROOM + '''    def Mesh "DeskProxy" {
        uniform token purpose = "proxy"
        int[] faceVertexCounts = [4]
        int[] faceVertexIndices = [0, 1, 2, 3]
        point3f[] points = [(1, 1, 0.7), (2, 1, 0.7), (2, 2, 0.7), (1, 2, 0.7)]
        custom float luxsim:reflectance = 0.5
    }
}
''')
    assert "/World/DeskProxy" not in read_stage(stage).surfaces.prim_paths
    assert "/World/DeskProxy" in read_stage(stage, purposes=("default", "proxy")).surfaces.prim_paths
    with pytest.raises(InputError, match="purpose"):
        read_stage(stage, purposes=("preview",))
