"""The controller sees nothing of the plant but its sensors.

A spy on the plant's magnet models and on the plant's state records which function of the project asked;
the controller's code (the mode machine's decisions, the laws, the feedforward, the observer) must never be
among them. The sensors (the physics of the Hall sensor and the flux-coil integrator), the H-bridge's own
current limit, the plant and the bookkeeping of what happened (records, traces, the seat watch) may.
"""

import sys

import numpy as np
import pytest

from clapper_control.config import SimConfig
from clapper_control.cycle import CycleSimulation
from clapper_control.models import ControllerModel, PlantModel
from clapper_control.plant import MagnetChannel, Plant
from clapper_control.sensors import PositionTable
from clapper_control.simulation import simulate_cycles
from lpm.gas import GasParams
from lpm.magnets import GapTables, SaturableMagnet, TableMagnet
from lpm.mechanics import TABLE_B2
from lpm.saturable import TABLE_B1

#: (module, function) pairs that may read the plant: sensor physics, the bridge's current limit, the plant
#: itself, the scenario's initial state, and bookkeeping of the measured outcome.
ALLOWED = {
    ("clapper_control.sensors", "sensed"), ("clapper_control.sensors", "read"), ("clapper_control.sensors", "reset"),
    ("clapper_control.cycle", "_advance"), ("clapper_control.cycle", "_book"), ("clapper_control.cycle", "_record"),
    ("clapper_control.cycle", "_seat_watch"), ("clapper_control.cycle", "__init__"),
    ("clapper_control.cycle", "initialise"), ("clapper_control.initialise", "swing_closed"),
    ("clapper_control.records", "stroke_record"), ("clapper_control.cycle", "_finish_stroke"),
}
PLANT_MODULES = ("clapper_control.plant", "clapper_control.plant_kernel", "lpm.")


def _consumer():
    """The first frame outside the plant, the magnet models and this file: who asked."""
    f = sys._getframe(2)
    while f is not None:
        mod = f.f_globals.get("__name__", "")
        if not mod.startswith(PLANT_MODULES) and mod != __name__:
            return mod, f.f_code.co_name
        f = f.f_back
    return None


class Spy:
    def __init__(self):
        self.seen = set()

    def note(self):
        who = _consumer()
        if who is not None:
            self.seen.add(who)


def _spied_magnet(cls, spy):
    """A subclass of the magnet model ``cls`` whose every model method tells ``spy`` who called it."""
    def spied(name):
        def method(self, *a):
            spy.note()
            return getattr(super(Spied, self), name)(*a)
        return method

    Spied = type("Spied", (cls,), {n: spied(n) for n in ("current", "force", "flux", "sense", "coenergy",
                                                             "current_force")})
    return Spied


def _lpm_lookup(name):
    """The lookup tables of the published LPM of ``name`` (the controller's model of an identification)."""
    from fit.lookup import LookupResolution, build_lookup
    from lpm.saturable import flux_linkage, force

    p = TABLE_B1[name]
    gap = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0, 8.0]) * 1e-3
    cur = np.linspace(0.5, 40.0, 40)
    X, Ic = np.meshgrid(gap, cur, indexing="ij")
    off = p.kappa_m - 4e-3
    return build_lookup(name, gap, cur, flux_linkage(p, X, Ic), force(p, X, Ic), gap_offset_m=off,
                        resolution=LookupResolution(n_gap=41, n_cur=41, n_lam=81, pos_n_cur=313, pos_n_lam=60))


def _sampled(lpm, scale):
    """An FEA-like table plant sampled from ``lpm`` with its flux ``scale`` d (a different identification)."""
    off = 20e-6
    lg = np.linspace(np.log(off), np.log(8e-3 + off), 60)
    g = np.exp(lg) - off
    ci = np.linspace(0.0, 40.0, 121)
    lam = scale * np.array([[lpm.flux(gg, i) for i in ci] for gg in g])
    F = scale * np.array([[lpm.force(gg, i) for i in ci] for gg in g])
    lam_ax = np.linspace(0.0, lam.max(), 121)
    cur = np.array([np.interp(lam_ax, row, ci) for row in lam])
    return GapTables(0.0, lg[0], float(lg[1] - lg[0]), ci[1], lam_ax[1], lam, F, cur, sense=lam, gap_offset_m=off)


@pytest.fixture
def spy(monkeypatch):
    s = Spy()
    for name in ("x", "v", "P"):
        prop = getattr(Plant, name)

        def getter(self, _p=prop):
            s.note()
            return _p.fget(self)
        monkeypatch.setattr(Plant, name, property(getter, prop.fset))
    lam = MagnetChannel.lam

    def lam_get(self):
        s.note()
        return lam.fget(self)
    monkeypatch.setattr(MagnetChannel, "lam", property(lam_get, lam.fset))
    return s


def test_the_controller_reads_only_its_sensors_with_a_plant_unlike_its_model(spy, monkeypatch):
    """A table plant whose flux is 3 % above the controller's LPM (another identification), flux sensing,
    noise and delay: one cycle at 3 bar, then every consumer of plant data is an allowed one."""
    monkeypatch.setenv("CLAPPER_PLANT", "python")
    ctrl = {n: SaturableMagnet(TABLE_B1[n], 0.51 if n == "opener" else 0.46) for n in ("opener", "closer")}
    Spied = _spied_magnet(TableMagnet, spy)
    plant = {n: Spied(_sampled(m, 1.03), m.R) for n, m in ctrl.items()}
    cfg = SimConfig(current_noise_A=0.05, flux_noise_Wb=2e-5, adc_bits=12, flux_drift_Wb_per_s=1e-3,
                    sensor_delay_s=20e-6)
    positions = {n: PositionTable(_lpm_lookup(n)) for n in ctrl}  # the controller's own position tables
    cycles, _ = simulate_cycles(PlantModel(plant), ControllerModel(ctrl, positions=positions), [3.0], cfg,
                                initialise=True)
    assert cycles and spy.seen, "the spy saw nothing: it is not wired in"
    leaks = sorted(spy.seen - ALLOWED)
    assert not leaks, f"the controller read the plant in {leaks}"


def test_the_seated_flux_belief_comes_from_the_controllers_position_table_not_the_plants():
    """The integrator's reset value at a hold: the seat row of the controller's own position table, whatever the
    plant's tables say."""
    from lpm.saturable import flux_linkage

    p = TABLE_B1["opener"]
    lt = _lpm_lookup("opener")
    pos = PositionTable(lt)
    ctrl = SaturableMagnet(p, 0.51)
    for scale in (1.0, 1.05):
        plant = TableMagnet(_sampled(ctrl, scale), 0.51)
        closer = SaturableMagnet(TABLE_B1["closer"], 0.46)
        sim = CycleSimulation(PlantModel({"opener": plant, "closer": closer}),
                              ControllerModel({"opener": ctrl, "closer": closer}, positions={"opener": pos},
                                              nominal={}),
                              SimConfig.noise_free())
        for i in (1.0, 4.0, 7.0):
            # the controller's LPM at the seat within the table's interpolation (10 gaps x 40 currents: 0.7 % at
            # 1 A); the plant's tables are 5 % off in the second case
            assert sim.sensors.seated_flux(sim.o, i) == pytest.approx(float(flux_linkage(p, 0.0, i)), rel=1e-2)


def test_a_supply_sag_reaches_the_plant_and_not_the_controller():
    """The bridge's actual supply scales what the plant gets (its PWM duty is the controller's u / 42 V): with
    36 V a +42 V command raises the flux at (36 V - R i), the controller's own command stays 42 V."""
    from lpm.published import HALF_STROKE_M

    R = 0.46
    ch_o = MagnetChannel(SaturableMagnet(TABLE_B1["opener"], 0.51), 1)
    ch_c = MagnetChannel(SaturableMagnet(TABLE_B1["closer"], R), -1)
    p = Plant(TABLE_B2, ch_o, ch_c, GasParams())
    p.x = -HALF_STROKE_M  # held on the closer's poles by the spring and preload
    rate = {}
    for scale in (1.0, 36.0 / 42.0):
        p.s[3], p.supply_scale = 0.0, scale
        p.step(1e-6, 0.0, 42.0)
        rate[scale] = p.c.lam / 1e-6
    # over 1 us the coil current is still tiny: R i costs 1e-4 of the rate at most
    assert rate[1.0] == pytest.approx(42.0, rel=1e-4) and rate[36.0 / 42.0] == pytest.approx(36.0, rel=1e-4)


def test_at_engine_speed_the_observer_keeps_the_nominal_gas_model_whatever_the_plants_blowdown():
    """A gas-model error (the plant's discharge coefficient x 0.8, EVO 5 degrees late) changes the plant's
    blowdown but not the observer's gas shape, which is fitted from the controller's nominal gas model."""
    from clapper_control.simulation import Scenario, run_simulation

    shapes = []
    for sc in (Scenario(rpm=3000.0), Scenario(rpm=3000.0, discharge_scale=0.8, evo_crank_offset_deg=5.0)):
        doc, _ = run_simulation(SimConfig.noise_free(), 1, "3", scenario=sc)
        shapes.append(doc["config"]["observer_gas_shape_at_speed"])
        assert doc["config"]["scenario"]["discharge_scale"] == sc.discharge_scale
    assert shapes[0] == shapes[1]


@pytest.mark.parametrize("ctrl_eddy", [None, {"closer": 3000.0}])
def test_the_controller_believes_only_its_own_models_eddy_branch(ctrl_eddy):
    """The Hall reading is corrected by the eddy branch of the controller's model, never the plant's: a controller
    model without one (another identification that has no transient run) corrects nothing."""
    mags = {n: SaturableMagnet(TABLE_B1[n], 0.51 if n == "opener" else 0.46) for n in ("opener", "closer")}
    plant = PlantModel(mags, eddy_R_ohm={"opener": 4275.0, "closer": 4000.0})
    sim = CycleSimulation(plant, ControllerModel(mags, eddy_R_ohm=ctrl_eddy, nominal={}), SimConfig.noise_free())
    assert (sim.o.R_e, sim.c.R_e) == (4275.0, 4000.0)
    expected = ctrl_eddy or {}
    assert (sim.views[1].R_e, sim.views[-1].R_e) == (expected.get("opener", 0.0), expected.get("closer", 0.0))
