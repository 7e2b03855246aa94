"""The release delay: how soon after the command the armature leaves its seat, against the flux bound.

The bound (``clapper_control.release``) is the holding coil's flux that must go at -V before the pull falls to the
seat's push.  The simulated delay must fall between the bounds (plus the control period the bookkeeping
samples at) for both strokes and two gas loads; a second hold current checks that the agreement follows
the physics, not a coincidence of one operating point.
"""

import dataclasses

import numpy as np
import pytest

from clapper_control.config import SimConfig
from clapper_control.release import release_delay_bounds, seat_push_N
from clapper_control.simulation import run_simulation
from lpm.gas import GasParams, gas_force_N
from lpm.magnets import SaturableMagnet
from lpm.mechanics import TABLE_B2
from lpm.published import HALF_STROKE_M, RESISTANCE_OHM
from lpm.saturable import TABLE_B1


def _gas_force_N(p_bar):
    return gas_force_N(GasParams(), p_bar * 1e5)


@pytest.mark.parametrize("i_hold_A", [4.0, 2.5])
@pytest.mark.parametrize("p_bar", [1.0, 5.0])
def test_simulated_release_lies_between_the_flux_bounds(p_bar, i_hold_A):
    cfg = dataclasses.replace(SimConfig.noise_free(), i_hold_A=i_hold_A)
    doc, _ = run_simulation(cfg, 2, str(p_bar))
    band, dt = cfg.hold_band_A, cfg.dt_control_s
    for stroke, holder, opening in (("opener", "closer", True), ("closer", "opener", False)):
        mag = SaturableMagnet(TABLE_B1[holder], RESISTANCE_OHM[holder])
        push = seat_push_N(TABLE_B2, opening, _gas_force_N(p_bar) if opening else 0.0)
        # the on-off hold leaves the current anywhere in its band at the command
        lo = release_delay_bounds(mag, push, i_hold_A - band, cfg.supply_V)["t_min_s"]
        hi = release_delay_bounds(mag, push, i_hold_A + band, cfg.supply_V)["t_max_s"]
        for c in doc["cycles"][1:]:  # the first opening starts from the initial hold, not a landed one
            t = c[stroke]["release_s"]
            assert lo <= t <= hi + dt, (stroke, p_bar, i_hold_A, t, lo, hi)


def test_release_bounds_follow_the_gas_load_and_reject_a_push_that_never_releases():
    mag = SaturableMagnet(TABLE_B1["closer"], RESISTANCE_OHM["closer"])
    b1 = release_delay_bounds(mag, seat_push_N(TABLE_B2, True, _gas_force_N(1.0)), 4.0, 42.0)
    b5 = release_delay_bounds(mag, seat_push_N(TABLE_B2, True, _gas_force_N(5.0)), 4.0, 42.0)
    # more gas holds the valve shut: less pull may remain, more flux must go, the release is later
    assert b5["i_release_A"] < b1["i_release_A"] and b5["t_min_s"] > b1["t_min_s"]
    assert b1["t_min_s"] < b1["t_max_s"]
    # the pull at the release current equals the push
    assert mag.force(0.0, b5["i_release_A"]) == pytest.approx(seat_push_N(TABLE_B2, True, _gas_force_N(5.0)),
                                                              rel=1e-9)
    # a push above the hold pull releases at once
    assert release_delay_bounds(mag, 1e5, 4.0, 42.0)["t_max_s"] == 0.0
    with pytest.raises(ValueError, match="never releases"):
        release_delay_bounds(mag, -1.0, 4.0, 42.0)


def test_a_faster_discharge_path_shortens_the_release_in_proportion():
    """--release-V: the holding coil's flux falls at the discharge voltage, so at 84 V the 5-bar release takes about
    half the 42 V one (the bound scales as 1/V; measured within 15 %); the landing is unaffected."""
    rel = {}
    for v in (None, 84.0):
        doc, _ = run_simulation(dataclasses.replace(SimConfig.noise_free(), release_V=v), 1, "5")
        rel[v] = doc["cycles"][0]["opener"]["release_s"]
        assert doc["cycles"][0]["opener"]["landed"]
    assert rel[84.0] / rel[None] == pytest.approx(0.5, abs=0.075), rel


def test_the_holding_margin_is_the_pull_at_the_lowest_hold_current_over_the_springs_push():
    """simulate.json's holding_margin_N: the controller model's seat pull at the bottom of the hold band (or of the
    pre-release level) less k S/2 -/+ F_v; at 1.2 A pre-release the published closer could no longer hold."""
    from clapper_control.release import seat_push_N
    from lpm.magnets import SaturableMagnet
    from lpm.mechanics import TABLE_B2
    from lpm.saturable import TABLE_B1

    for level, holds in ((2.0, True), (1.2, False)):
        cfg = SimConfig.noise_free(pre_release_s=0.5e-3, pre_release_A=level)
        doc, _ = run_simulation(cfg, 1, "3")
        margin = doc["config"]["holding_margin_N"]["closer"]
        pull = SaturableMagnet(TABLE_B1["closer"], 0.46).force(0.0, level - cfg.hold_band_A)
        assert margin == pytest.approx(pull - seat_push_N(TABLE_B2, True), rel=1e-12)
        assert (margin > 0) == holds, margin


def test_the_pre_release_holds_the_last_part_of_a_hold_at_its_own_level():
    """A 2 ms hold with pre_release 0.5 ms at 2 A: the on-off band sits at 4.0 A before; from 1.5 ms the coil
    discharges at -V (0.4 ms at the seat's inductance) and then stays in the band at 2.0 A; the armature stays
    seated."""
    from clapper_control.cycle import CycleSimulation
    from clapper_control.models import ControllerModel, PlantModel

    mags = {n: SaturableMagnet(TABLE_B1[n], 0.51 if n == "opener" else 0.46) for n in ("opener", "closer")}
    cfg = SimConfig.noise_free(pre_release_s=0.5e-3, pre_release_A=2.0)
    sim = CycleSimulation(PlantModel(mags), ControllerModel(mags, nominal={}), cfg, trace=True)
    sim.hold(sim.c, sim.o, 2e-3)
    t, ic = np.array(sim.tr["t"]), np.array(sim.tr["ic"])
    band = cfg.hold_band_A + 0.1  # the band plus one 20 us period of rise
    early = ic[(t > 0.5e-3) & (t <= 1.5e-3)]
    assert np.all(np.abs(early - cfg.i_hold_A) < band), (early.min(), early.max())
    pre = ic[t > 1.5e-3 + 1e-9]
    assert np.all(np.diff(pre[:5]) < 0)  # discharging from the start of the pre-release
    reached = np.flatnonzero(pre <= 2.0 + band)
    assert reached.size and reached[0] < pre.size - 3
    late = pre[reached[0]:]
    assert np.all(np.abs(late - 2.0) < band), (late.min(), late.max())
    assert sim.plant.x == -HALF_STROKE_M
