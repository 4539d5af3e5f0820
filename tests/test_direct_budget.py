"""What results.json says about the direct light (issue 9, item 1): per sensor what was exact,
what was sampled, and the bound of the photometric quadrature, all inside ci95.

Scene: a black-floored 4 x 4 x 3 m room (rho 0.5 walls), a 0.5 m Lambertian square 2 m above
the floor, a 0.2 m x 2 m x 0.5 m box on the floor beside it, and a 0.2 m disk downlight with the
Lambertian IES file 1.5 m above the floor.  Seen from the floor at x, the box's top edge
(x = 0.7 m, z = 0.5 m) hides the emitter's points with x_e <= 2.8 - 3 x (similar triangles):
x = 0.80 m is in the umbra, x = 0.93 m in the penumbra (about half the square hidden),
x = 1.60 m sees it all.  One more sensor 0.3 m (1.5 opening sizes) below the downlight.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

import luxsim
from luxsim.error_budget import CI95_CONTENTS, CI95_WITHOUT_MESH
from luxsim.luminaires.photometric import FAR_FIELD_TOLERANCE
from luxsim.photometry import read_photometry
from luxsim.scene import Luminaire, Surfaces
from luxsim.seeds import stage_rng
from luxsim.transport.patch_direct import patch_direct_illuminance
from scenes import box_surfaces, disk_emitter, grid, rect_emitter, scene

ROOT = Path(__file__).resolve().parents[1]
PHOT = ROOT / "luxsim" / "examples" / "photometry"
SENSORS = np.array([[0.80, 0.0, 1e-3], [0.93, 0.0, 1e-3], [1.60, 0.0, 1e-3], [-1.2, 0.3, 1e-3], [-1.2, 0.0, 1.2]])
UMBRA, PENUMBRA, LIT, UNDER_DOWNLIGHT, NEAR_DOWNLIGHT = range(5)


def _two_boxes() -> Surfaces:
    room = box_surfaces((4.0, 4.0, 3.0), origin=(-2.0, -2.0, 0.0))
    block = box_surfaces((0.2, 2.0, 0.5), origin=(0.5, -1.0, 0.0), inward=False)
    return Surfaces(np.concatenate([room.vertices_m, block.vertices_m]),
                    np.concatenate([room.triangles, block.triangles + len(room.vertices_m)]),
                    np.concatenate([room.material_index, block.material_index]),
                    np.concatenate([room.prim_index, block.prim_index + 1]), ["/Room", "/Block"])


def _scene(block: bool = True):
    web = read_photometry(PHOT / "downlight_lambertian.ies")
    disk = disk_emitter((-1.2, 0.0, 1.5), 0.1, 3000.0)
    ies = Luminaire("/Downlight", "disk", 3000.0, position_m=np.array([-1.2, 0.0, 1.5]),
                    triangles_m=disk.triangles_m, distribution=web)
    square = rect_emitter((0.0, 0.0, 2.0), (0.5, 0.5), flux_lm=2000.0, path="/Square")
    surfaces = _two_boxes() if block else box_surfaces((4.0, 4.0, 3.0), origin=(-2.0, -2.0, 0.0))
    return scene(surfaces, [square, ies], [grid(SENSORS, np.tile([0, 0, 1.0], (len(SENSORS), 1)))], rho=0.5)


def test_results_say_what_was_exact_sampled_and_bounded():
    """Per sensor: ``direct_exact`` False only in the penumbra, which names the square as
    sampled; the downlight's quadrature bound is stated (> 0, <= 1e-3 of the direct light, also
    at 1.5 opening sizes at draft);
    ci95 is exactly the pooled noise plus the bound terms; results.json validates."""
    jsonschema = __import__("pytest").importorskip("jsonschema")
    res = luxsim.solve(_scene(), "draft", seed=2, mesh_error=False)
    g = res.grids[0]
    d = res.to_dict()
    gd = d["grids"][0]
    print("direct_exact", gd["direct_exact"], "sampled", gd["direct_sampled_luminaires"])
    print("direct bound", np.round(gd["ci95_direct_bound_lux"], 4), "reflected bound",
          np.round(gd["ci95_reflected_bound_lux"], 4), "ci95", np.round(g.ci95_lux, 3))
    assert gd["direct_exact"] == [True, False, True, True, True]
    assert gd["direct_sampled_luminaires"] == [[], ["/Square"], [], [], []]
    assert g.extra["ci95_shadow_lux"][PENUMBRA] > 0 and not np.delete(g.extra["ci95_shadow_lux"], PENUMBRA).any()
    # the downlight's bound: stated where it lights the floor, within the sensors' tolerance
    assert g.extra["near_field_luminaires"][UNDER_DOWNLIGHT] == ["/Downlight"]
    b = g.extra["ci95_direct_bound_lux"]
    assert 0 < b[UNDER_DOWNLIGHT] <= FAR_FIELD_TOLERANCE * g.direct_lux[UNDER_DOWNLIGHT]
    # 1.5 opening sizes away: sensors split deeper than draft's patches may (32 pieces per side)
    assert 0 < b[NEAR_DOWNLIGHT] <= FAR_FIELD_TOLERANCE * g.direct_lux[NEAR_DOWNLIGHT]
    assert b[UMBRA] == 0  # the box hides the downlight too: exactly 0, nothing to bound
    assert np.all(g.extra["ci95_reflected_bound_lux"] > 0)
    # ci95 = noise terms pooled + bound terms added (error_budget.ci95_half_width)
    e = g.extra
    noise = np.sqrt(e["ci95_gather_lux"] ** 2 + e["ci95_form_factor_lux"] ** 2 + e["ci95_shadow_lux"] ** 2)
    bounds = e["ci95_mesh_lux"] + e["ci95_band_lux"] + e["ci95_direct_bound_lux"] + e["ci95_reflected_bound_lux"]
    np.testing.assert_allclose(g.ci95_lux, noise + bounds, rtol=1e-12)
    assert d["error"]["ci95_note"] == CI95_WITHOUT_MESH  # defined once, in luxsim/error_budget.py
    assert "Richardson" in CI95_CONTENTS and "Richardson" not in CI95_WITHOUT_MESH
    assert "NOT included: the patch-size (discretisation) error (mesh_error=False)" in CI95_WITHOUT_MESH
    for word in ("direct_exact", "direct_sampled_luminaires", "ci95_direct_bound_lux", "ci95_reflected_bound_lux"):
        assert word in CI95_CONTENTS
    jsonschema.validate(json.loads(json.dumps(d)), json.loads((ROOT / "schemas" / "results.schema.json").read_text()))


def test_reflected_bound_contains_the_patch_quadrature_error():
    """The patches' far-field tolerance (1e-2) moves the inter-reflected light by no more than
    the bound carried through the inter-reflection: against the same solve with the patches'
    openings integrated to 1e-5 (same points, same rays: only the quadrature differs; without
    the box, so no shadow edge crosses the patches: the bound covers the quadrature of the
    emission, not the resolution of a split opening's shadow), |E_ind(1e-2) - E_ind(1e-5)| <=
    bound(1e-2) + bound(1e-5) at every sensor."""
    prep = luxsim.prepare(_scene(block=False), "draft", seed=2)
    q = prep.quality
    fine, fine_bound = patch_direct_illuminance(prep.patches, prep.scene.luminaires, prep.caster,
                                                stage_rng(2, "patch_direct"), q.direct_points_per_patch,
                                                q.emitter_subdivision, q.shadow_samples, far_field_tolerance=1e-5,
                                                return_bound=True)
    prep_fine = dataclasses.replace(prep, patch_direct_lux=fine, patch_direct_bound_lux=fine_bound)
    a, b = prep.evaluate(direct_bound=True), prep_fine.evaluate(direct_bound=True)
    Ea, Eb = a.gather.illuminance_lux.sum(axis=1), b.gather.illuminance_lux.sum(axis=1)
    diff = np.abs(Ea - Eb)
    print("|dE_ind| / E_ind", np.round(diff / Ea, 6), "bound / E_ind", np.round(a.reflected_direct_bound_lux / Ea, 6))
    assert np.all(diff <= a.reflected_direct_bound_lux + b.reflected_direct_bound_lux)
    # it shrinks with the tolerance (down to what the finest split, 2^2 pieces per side at draft, reaches)
    assert np.all(b.reflected_direct_bound_lux < 0.25 * a.reflected_direct_bound_lux)
    assert np.all(a.reflected_direct_bound_lux <= 1e-2 * Ea)  # the patches' tolerance, carried linearly
    assert np.all(a.ci95_lux >= a.reflected_direct_bound_lux + a.direct_bound_lux)
