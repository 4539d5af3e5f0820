"""luxsim.calibration.stage (and luxsim.usd.calibration_attrs): the parameters a stage declares."""

from __future__ import annotations

import numpy as np
import pytest

from luxsim.calibration.stage import stage_parameters
from luxsim.errors import InputError
from calibration_rooms import usd_room


def test_stage_parameters(tmp_path):
    from luxsim.usd.read import read_stage
    p = usd_room(tmp_path / "room.usda", mf=(0.8, 0.05))
    sc = read_stage(p)
    params, base, notes = stage_parameters(str(p), sc)
    names = {q.name: q for q in params}
    assert set(names) == {"rho:Walls", "rho:Floor", "flux:Panel", "MF"}
    assert names["rho:Walls"].prior.b == pytest.approx(0.05 / 0.6)
    assert names["flux:Panel"].prior.b == pytest.approx(0.1)
    assert names["MF"].nominal == pytest.approx(0.8) and names["MF"].targets == (0,)
    p2 = usd_room(tmp_path / "fixed.usda", mf=(0.8, None))
    params2, base2, notes2 = stage_parameters(str(p2), read_stage(p2))
    assert np.allclose(base2, 0.8) and any("fixed global maintenance factor" in n for n in notes2)
    p3 = usd_room(tmp_path / "none.usda", sigmas=False)
    with pytest.raises(InputError, match="no uncertain parameter"):
        stage_parameters(str(p3), read_stage(p3))


def test_stage_attributes_are_read_as_plain_data(tmp_path):
    from luxsim.usd.calibration_attrs import PrimUncertainty, read_uncertainty_attributes
    p = usd_room(tmp_path / "room.usda", mf=(0.8, None))
    recs = {r.path: r for r in read_uncertainty_attributes(str(p))}
    assert set(recs) == {"/World", "/World/Looks/Walls", "/World/Looks/Floor", "/World/Panel"}
    assert all(isinstance(r, PrimUncertainty) for r in recs.values())
    walls = recs["/World/Looks/Walls"]
    assert walls.reflectance_sigma == pytest.approx(0.05) and walls.reflectance_owner == "/World/Looks/Walls"
    assert recs["/World/Panel"].is_light and recs["/World/Panel"].flux_sigma == pytest.approx(300.0)
    world = recs["/World"]
    assert not world.is_light and world.maintenance_factor == pytest.approx(0.8)
    assert world.maintenance_factor_sigma is None


def test_malformed_sigma_names_the_prim(tmp_path):
    from pxr import Sdf, Usd
    p = usd_room(tmp_path / "room.usda")
    stage = Usd.Stage.Open(str(p))
    stage.GetPrimAtPath("/World/Panel").CreateAttribute("luxsim:luminousFlux:sigma", Sdf.ValueTypeNames.Float,
                                                        custom=True).Set(-1.0)
    stage.GetRootLayer().Save()
    from luxsim.usd.read import read_stage
    with pytest.raises(InputError, match="luxsim:luminousFlux:sigma must be finite and >= 0"):
        stage_parameters(str(p), read_stage(p))
