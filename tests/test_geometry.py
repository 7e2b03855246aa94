import dataclasses

import numpy as np
import pytest

from geometry import GeometryError, MeshSettings, actuator_from_dict, build_mesh, default_closer, default_opener
from geometry import regions as R


@pytest.mark.parametrize("geom", [default_opener(), default_closer()], ids=["opener", "closer"])
def test_small_and_large_gaps_mesh_to_similar_node_counts(geom):
    n = {g: build_mesh(geom, g * 1e-3).nodes for g in (0.02, 0.1, 1.0, 8.0)}
    # structured gap band: no isotropic blow-up at small gaps (a trial reached 3.7e5 nodes)
    assert max(n.values()) < 1.5 * min(n.values()), n
    assert max(n.values()) < 8000, n


def test_gap_band_is_a_structured_wedge():
    g = default_opener()
    md = build_mesh(g, 0.5e-3)
    th = md.theta_rad
    assert th == pytest.approx((0.5e-3 + g.seat_residual_gap_m) / g.lever_valve_m, rel=1e-12)  # seated: residual gap
    n = md.n_layers
    # every node of layer k lies at fraction k/n between the pole face (y=0) and the armature face
    for k, nodes in md.gap_layer_nodes.items():
        x, y = md.p[:, nodes]
        np.testing.assert_allclose(y, k / n * x * np.tan(th), atol=1e-12)
    # the armature face is the line through the pivot: gap at radius r equals r * gap / l_v
    arm = np.unique(md.t[:, md.subdomains[R.ARMATURE]])
    x, y = md.p[:, arm]
    face = np.abs(y - x * np.tan(th)) < 1e-12
    assert face.sum() > 50
    all_names = {R.ARMATURE, R.CORE_LEGS, R.CORE_ROOT, R.COIL_POS, R.COIL_NEG, R.SENSE_POS, R.SENSE_NEG,
                 R.GAP, R.AIR, R.AIR_EXTERIOR}
    assert set(md.subdomains) == all_names
    assert md.infinity_node is not None


@pytest.mark.parametrize("change,msg", [
    (dict(pole_center_radius_m=8e-3), "closer to the pivot than the clearance"),
    (dict(armature_end_m=36e-3), "beyond the armature end|must reach"),
    (dict(coil_height_m=12e-3), "does not fit"),
    (dict(depth_m=-0.1), "positive"),
    (dict(turns=0), "must lie in"),
])
def test_inconsistent_dimensions_are_rejected(change, msg):
    with pytest.raises(GeometryError, match=msg):
        dataclasses.replace(default_opener(), **change).validate()


def test_gap_outside_stroke_is_rejected():
    with pytest.raises(GeometryError, match="outside"):
        build_mesh(default_opener(), 8.5e-3)


def test_config_overrides_and_unknown_keys():
    a = actuator_from_dict({"opener": {"depth_m": 0.15}, "mesh": {"scale": 0.8}})
    assert a.opener.depth_m == 0.15 and a.mesh.scale == 0.8 and a.closer == default_closer()
    with pytest.raises(GeometryError, match="unknown config key opener.depht_m"):
        actuator_from_dict({"opener": {"depht_m": 0.15}})
    with pytest.raises(GeometryError, match="must be a number"):
        actuator_from_dict({"opener": {"depth_m": "wide"}})
    assert MeshSettings().scale == 1.0


def test_the_default_actuator_is_buildable():
    """docs/theory.md §3's buildability constraints on the calibrated defaults: pivot clearance, one armature plate
    for both magnets reaching past the outer poles and the valve lever."""
    from fit.calibration import LEVER_OVERHANG_M, PLATE_OVERHANG_M

    op, cl = default_opener(), default_closer()
    for g in (op, cl):
        g.validate()
        assert g.pole_edges_m[0] >= g.pivot_clearance_m - 1e-12, g.name
        assert g.armature_end_m >= g.pole_edges_m[3] + PLATE_OVERHANG_M - 1e-12, g.name
        assert g.armature_end_m >= g.lever_valve_m + LEVER_OVERHANG_M - 1e-12, g.name
        assert g.pole_shoe_height_m > 0.5e-3 and g.pole_shoe_m < g.window_width_m / 2, g.name
    for k in ("depth_m", "armature_thickness_m", "armature_end_m"):
        assert getattr(op, k) == getattr(cl, k), k


def test_a_lever_that_needs_a_large_armature_angle_is_refused_before_gmsh():
    g = dataclasses.replace(default_opener(), lever_valve_m=0.002)
    with pytest.raises(GeometryError, match="small-angle"):
        g.validate()
    default_opener().validate()  # the default needs 12 deg


def test_a_mesher_failure_is_a_geometry_error_naming_the_magnet_and_gap(monkeypatch):
    import gmsh

    def fail(dim):
        raise Exception("Can't find periodic counterpart of mesh edge 570-571 on curve 54\nmore")

    build_mesh(default_opener(), 1e-3)  # gmsh initialised
    monkeypatch.setattr(gmsh.model.mesh, "generate", fail)
    with pytest.raises(GeometryError, match=r"opener: gmsh cannot mesh the section at gap 1 mm \(Can't find periodic"):
        build_mesh(default_opener(), 1e-3)
