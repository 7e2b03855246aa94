"""Whether the hinged cross-section could be built (geometry/buildability.py): the closed forms against the
meshed regions, and the refusal of a constraint without the refit it constrains."""

import numpy as np
import pytest

import pipeline
from geometry import MeshSettings, build_mesh, default_opener
from geometry import regions as R
from geometry.buildability import (
    STACKING_FACTOR,
    STEEL_DENSITY_KG_M3,
    armature_inertia,
    copper_fill,
    least_plate_inertia,
)
from lpm.published import LEVER_VALVE_M

GAUSS = (np.array([[1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]), np.full(3, 1 / 3))  # exact for quadratics


@pytest.fixture(scope="module")
def opener_mesh():
    g = default_opener()
    return g, build_mesh(g, 2.0e-3, MeshSettings(scale=1.6))


def _integrate(md, region, f):
    t = md.t[:, md.subdomains[region]]
    a, b, c = (md.p[:, t[k]] for k in range(3))
    area = 0.5 * np.abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))
    pts, w = GAUSS
    total = 0.0
    for (u, v), wk in zip(pts.T, w, strict=True):
        x = a + u * (b - a) + v * (c - a)
        total += np.sum(wk * area * f(x[0], x[1]))
    return total


def test_the_plate_inertia_is_the_meshed_armature_s_about_the_pivot(opener_mesh):
    """The closed form against the armature region gmsh meshed (rotated to the 2 mm gap: the inertia about
    the pivot does not change), by quadrature exact for r^2 on each triangle."""
    g, md = opener_mesh
    rho = STEEL_DENSITY_KG_M3 * STACKING_FACTOR * g.depth_m
    meshed = rho * _integrate(md, R.ARMATURE, lambda x, y: x * x + y * y)
    assert armature_inertia(g) == pytest.approx(meshed, rel=1e-3)


def test_the_copper_fill_is_over_the_meshed_coil_side(opener_mesh):
    """The fill's window is the coil side the mesh carries the current in; its copper the published
    resistance's cross-section for N turns."""
    g, md = opener_mesh
    side = _integrate(md, R.COIL_POS, lambda x, y: np.ones_like(x))
    offset = 2 * g.clearance_m + g.sense_height_m + g.coil_height_m / 2
    l_mean = 2 * (g.depth_m + g.root_thickness_m) + 2 * np.pi * offset
    rho_cu = 1.72e-8
    assert copper_fill(g, rho_cu) == pytest.approx(g.turns ** 2 * rho_cu * l_mean / g.resistance_ohm / side, rel=1e-9)


def test_no_uniform_plate_that_carries_the_published_flux_has_the_identified_inertia():
    """The bound the report quotes: a plate carrying Table B.1's saturation flux at 1.6 T and reaching the
    valve contact has at least twice the inertia Table B.2's moving mass allows."""
    from geometry.buildability import allowed_inertia

    assert least_plate_inertia(1.6) > 2.0 * allowed_inertia()
    assert least_plate_inertia(1.6, LEVER_VALVE_M) < least_plate_inertia(1.6)  # it grows with the reach


def test_buildable_without_fit_is_one_line_exit_2(capsys):
    rc = pipeline.main(["calibrate", "--buildable"])
    err = capsys.readouterr().err
    assert rc == 2 and "--buildable" in err and err.count("\n") == 1
