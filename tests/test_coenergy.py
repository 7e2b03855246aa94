"""The plant's one coenergy (fit/coenergy.py): flux linkage and force from one W'(gap, i), against an analytic
coenergy, and the plant's tables conservative around closed paths."""

import dataclasses

import numpy as np
import pytest

from fit.coenergy import CoenergyInterpolant
from fit.identify import fea_table
from fit.lookup import TableInterpolant
from fit.model import plant_tables
from lpm.magnets import TableMagnet
from lpm.saturable import coenergy, flux_linkage, force
from tests.test_fit import shifted_b1, synthetic_table

P = shifted_b1("opener")


@pytest.fixture(scope="module")
def table():
    return fea_table(synthetic_table("opener", params=P))


@pytest.fixture(scope="module")
def one(table):
    gap, cur, lam, F, _ = table.converged_block()
    return CoenergyInterpolant(gap, cur, lam, F, table.converged_coenergy(), table.seat_residual_gap_m)


def test_the_fea_values_are_kept_at_the_nodes(one, table):
    gap, cur, lam, F, _ = table.converged_block()
    lam_n, F_n = one.grid(gap, cur)
    assert np.allclose(lam_n, lam, rtol=1e-12, atol=1e-15) and np.allclose(F_n, F, rtol=1e-9, atol=1e-9)
    assert np.allclose(one.coenergy(gap, cur), table.converged_coenergy(), rtol=1e-12, atol=1e-15)


def test_flux_linkage_and_force_are_the_derivatives_of_one_coenergy(one):
    """lambda = dW'/di and F = -dW'/dg by central differences of the interpolated W' itself, between the
    nodes of both axes (the property the plant's energy books stand on)."""
    g = np.array([0.06e-3, 0.4e-3, 1.2e-3, 3.1e-3])
    i = np.array([1.3, 2.9, 6.1, 17.0])
    lam, F = one.grid(g, i)
    h_i, h_g = 1e-4, 1e-9
    dW_di = (one.coenergy(g, i + h_i) - one.coenergy(g, i - h_i)) / (2 * h_i)
    dW_dg = (one.coenergy(g + h_g, i) - one.coenergy(g - h_g, i)) / (2 * h_g)
    assert np.allclose(lam, dW_di, rtol=1e-6)
    assert np.allclose(F, -dW_dg, rtol=1e-4)


def test_between_the_nodes_it_follows_an_analytic_coenergy(one):
    """On the thesis grid through the saturable LPM (whose W', lambda and F are one coenergy): off-grid flux
    linkage within 1 % and force within 2 % over the control region."""
    g = np.geomspace(0.03e-3, 2e-3, 23)
    i = np.linspace(1.1, 19.7, 19)
    lam, F = one.grid(g, i)
    G, C = np.meshgrid(g, i, indexing="ij")
    assert np.max(np.abs(lam / flux_linkage(P, G, C) - 1)) < 0.01
    assert np.max(np.abs(F / force(P, G, C) - 1)) < 0.02
    assert np.allclose(one.coenergy(g, i), coenergy(P, G, C), rtol=0.01)


def test_the_plant_is_conservative_around_closed_paths(table):
    """The plant's bilinear tables: the coenergy change lambda di - F dg summed around rectangles in (gap,
    current) vanishes to 0.1 % of the work on the way, even from an FEA table whose force is 3 % off the gap
    derivative of its coenergy (a discretisation error of the FEA): the plant's force is its coenergy's, by
    construction.  Interpolated separately, the force would leave that 3 % in every loop."""
    off = dataclasses.replace(table, force_N=table.force_N * 1.03)
    mag = TableMagnet(plant_tables(off), table.resistance_ohm, 0.0)
    for g0, g1, i0, i1 in ((0.05e-3, 0.8e-3, 2.0, 9.0), (0.3e-3, 2.0e-3, 5.0, 20.0), (0.01e-3, 0.2e-3, 1.0, 4.0)):
        n = 4000
        ups = np.linspace(0, 1, n + 1)
        path = ([(g0, i0 + (i1 - i0) * s) for s in ups] + [(g0 + (g1 - g0) * s, i1) for s in ups[1:]]
                + [(g1, i1 - (i1 - i0) * s) for s in ups[1:]] + [(g1 - (g1 - g0) * s, i0) for s in ups[1:]])
        total = scale = 0.0
        for (ga, ia), (gb, ib) in zip(path[:-1], path[1:], strict=True):
            gm, im = 0.5 * (ga + gb), 0.5 * (ia + ib)
            d = mag.flux(gm, im) * (ib - ia) - mag.force(gm, im) * (gb - ga)
            total += d
            scale += abs(d)
        assert abs(total) < 1e-3 * scale, (g0, g1, i0, i1, total, scale)


def _table_plant_books(refine: int = 1, substeps: int = 1, separate_force: bool = False):
    """(supply [J], the books' residual [J]) of a hold and two strokes on a table plant whose FEA force is 3 % off
    its coenergy: tables ``refine`` times denser on each axis, ``substeps`` RK4 steps per 20 us period."""
    from clapper_control.config import SimConfig
    from clapper_control.cycle import CycleSimulation
    from clapper_control.models import ControllerModel, PlantModel
    from lpm.magnets import SaturableMagnet
    from lpm.published import RESISTANCE_OHM
    from lpm.saturable import TABLE_B1
    from tests.test_landing import cycle_energy_books

    plant = {}
    for m in ("opener", "closer"):
        t = fea_table(synthetic_table(m, params=TABLE_B1[m]))
        t = dataclasses.replace(t, force_N=t.force_N * 1.03)
        tabs = plant_tables(t, n_gap=320 * refine + 1, n_cur=400 * refine + 1, n_lam=1600 * refine + 1)
        if separate_force:  # the force interpolated apart from the flux, as before the one coenergy
            tabs = dataclasses.replace(tabs, force=TableInterpolant(t.gap_m, t.current_A, t.force_N).grid(
                np.exp(tabs.log_gap0 + tabs.log_gap_step * np.arange(tabs.flux.shape[0])) - tabs.gap_offset_m,
                np.arange(tabs.flux.shape[1]) * tabs.current_step_A))
        plant[m] = TableMagnet(tabs, RESISTANCE_OHM[m])
    ctrl = {m: SaturableMagnet(TABLE_B1[m], RESISTANCE_OHM[m]) for m in ("opener", "closer")}
    cfg = SimConfig.noise_free(substeps=substeps)
    sim = CycleSimulation(PlantModel(plant), ControllerModel(ctrl, nominal={}), cfg)
    supply, balance, E = cycle_energy_books(sim, cfg)
    assert supply > 0.1 and abs(E["work_on_armature_J"]) > 1e-3
    return supply, balance


def test_a_table_plant_closes_its_energy_books_over_a_cycle():
    """Supply = copper + change of the stored magnetic energy (lambda i - W' of the plant's own tables) +
    work on the armature, over a hold and two strokes of a plant on tables from FEA-like data whose force is
    3 % off its coenergy: 4.5e-5 of the supply with the default tables and the 20 us step (measured); what is
    left is discretisation, ~2e-5 from the tables' resolution and ~2.5e-5 from the step (tables x2 at 20 us:
    2.5e-5; x1 at 5 us: 2.0e-5; x2 at 5 us: 1.7e-6): with the tables twice as dense on each axis and 2.5 us
    steps the books close to 5.8e-7 (x4 tables: 4.7e-7).  With the force interpolated apart from the flux they
    miss by ~2e-2 however fine the steps, the FEA's 3 % in the work on the armature."""
    supply, balance = _table_plant_books()
    assert abs(balance) <= 1e-4 * supply, (balance, supply)
    supply, balance = _table_plant_books(refine=2, substeps=8)
    assert abs(balance) <= 1e-6 * supply, (balance, supply)


def test_with_the_force_apart_from_the_flux_no_refinement_closes_the_books():
    """Negative control of the refinement above: the same dense tables and fine steps, the force interpolated
    apart from the flux: the books stay open by the FEA force's 3 % of the work."""
    supply, balance = _table_plant_books(refine=2, substeps=8, separate_force=True)
    assert abs(balance) > 1e-3 * supply, (balance, supply)
