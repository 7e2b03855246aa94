"""The controller-simulation stage as a function of values: pressures, cycles, statistics (no files)."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from fit.gas_fit import fit_f1_stroke
from fit.model import IdentifiedModel
from lpm.forms import form_of
from lpm.gas import TESTBENCH_F1, GasParams
from lpm.mechanics import TABLE_B2
from lpm.published import EXHAUST_VALVES_PER_CYLINDER

from .config import CONTROLLERS, ESTIMATORS, SENSING, STIFFNESS_ESTIMATES, SimConfig
from .cycle import CycleSimulation
from .landing import NOMINAL_REFERENCE_LAWS, nominal_references
from .models import ControllerModel, PlantModel, control_magnets
from .release import seat_push_N
from .stats import energy_per_cycle, summarise

__all__ = ["Scenario", "pressure_sequence", "parse_pressure_spec", "run_simulation", "simulate_cycles",
           "PRESSURE_RANGE_BAR"]


@dataclass(frozen=True)
class Scenario:
    """How the plant differs from the controller's model: the mismatch a controller figure is measured under.

    The controller never sees these values; it keeps its model (mechanics of Table B.2, the identified
    magnets, its gas shape, a 42 V supply).

    Attributes
    ----------
    rpm : float
        Engine speed [1/min]: the piston motion and both exhaust valves (0: the testbench's fixed volume).
    stiffness_scale, damping_scale, plant_resistance_scale : float
        The plant's spring, damping and coil resistance times these.
    preload_sigma, damping_sigma, evo_sigma_bar : float
        Per-cycle spread (normal, from the seed) of the preload and damping (relative) and of the EVO pressure
        [bar].
    plant_supply_V : float or None
        The bridge's actual supply [V] (a sag the controller does not know); None: the controller's.
    discharge_scale : float
        The plant's blowdown discharge coefficient C_d times this (a gas-model error).
    evo_crank_offset_deg : float
        The plant's crank angle at EVO shifted by this [deg] (matters at engine speed only).
    restitution : float
        The stops' coefficient of restitution (0: plastic; the controller's model has none).
    flux_sensor_gain : float
        The flux integrators' gain over the nominal (RC tolerance; 1.03: they read 3 % high).
    """

    rpm: float = 0.0
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0
    plant_resistance_scale: float = 1.0
    preload_sigma: float = 0.0
    damping_sigma: float = 0.0
    evo_sigma_bar: float = 0.0
    plant_supply_V: float | None = None
    discharge_scale: float = 1.0
    evo_crank_offset_deg: float = 0.0
    restitution: float = 0.0
    flux_sensor_gain: float = 1.0


#: EVO gauge pressures of the study: 1-5 bar (Sec. 7.4); a spec may span 0-10 bar.
PRESSURE_RANGE_BAR = (0.0, 10.0)


def parse_pressure_spec(spec: str) -> tuple[str, float, float]:
    """(kind, low, high) of 'P', 'random:LO:HI' or 'alternate:LO:HI' [bar gauge]; ValueError if malformed."""
    parts = str(spec).split(":")
    try:
        if parts[0] in ("random", "alternate") and len(parts) == 3:
            kind, lo, hi = parts[0], float(parts[1]), float(parts[2])
        elif len(parts) == 1:
            kind, lo = "constant", float(parts[0])
            hi = lo
        else:
            raise ValueError
    except ValueError:
        raise ValueError(f"pressure spec {spec!r}: use P, random:LO:HI or alternate:LO:HI (bar)") from None
    a, b = PRESSURE_RANGE_BAR
    if not (math.isfinite(lo) and math.isfinite(hi) and a <= lo <= b and a <= hi <= b):
        raise ValueError(f"pressure spec {spec!r}: pressures must lie in [{a:g}, {b:g}] bar")
    if kind == "random" and hi < lo:
        raise ValueError(f"pressure spec {spec!r}: random:LO:HI needs LO <= HI")
    return kind, lo, hi


def pressure_sequence(spec: str, n: int, seed: int) -> list[float]:
    """EVO gauge pressures [bar] per cycle: 'P', 'random:LO:HI' or 'alternate:LO:HI'."""
    kind, lo, hi = parse_pressure_spec(spec)
    if kind == "random":
        return list(np.random.default_rng(seed).uniform(lo, hi, n))
    if kind == "alternate":
        return [lo if k % 2 == 0 else hi for k in range(n)]
    return [lo] * n


def _rename(rec):
    out = {"cycle": rec["cycle"], "evo_bar": rec["evo_bar"], "opener": rec["open"], "closer": rec["close"],
           "controller_stiffness_N_per_m": rec["controller_stiffness_N_per_m"]}
    if "plant_mechanics" in rec:
        out["plant_mechanics"] = rec["plant_mechanics"]
    return out


def _hysteresis(cycles: list[dict], curves: dict | None) -> None:
    """Fill each stroke's ``hysteresis_J``: the landing coil's loop at its peak flux linkage (docs/theory.md §5).

    An estimate beside the plant's energy books, not in them (the plant's flux-current law is single-valued);
    ``curves`` per magnet {"lambda_Wb", "hysteresis_J"} from the model's FEA (None: left None).
    """
    if not curves:
        return
    for c in cycles:
        for d, m in (("open", "opener"), ("close", "closer")):
            if m in curves:
                cv = curves[m]
                c[d]["energy"]["hysteresis_J"] = float(np.interp(c[d]["peak_flux_linkage_Wb"], cv["lambda_Wb"],
                                                                 cv["hysteresis_J"]))


def _scaled_resistance(mags: dict, scale: float) -> dict:
    """Return copies of the plant's magnets with the coil resistance times ``scale`` (a hot coil)."""
    if scale == 1.0:
        return mags
    out = {}
    for m, mag in mags.items():
        c = copy.copy(mag)
        c.R = mag.R * scale
        out[m] = c
    return out


def _cycle_mechanics(plant_mech, sc: Scenario, rng, n_cycles: int):
    """Return the plant's mechanics of cycle n with the scenario's spread of preload and damping, or None."""
    if not (sc.preload_sigma or sc.damping_sigma):
        return None
    draws = rng.standard_normal((n_cycles, 2))

    def per_cycle(n: int):
        return dataclasses.replace(plant_mech, F_v_N=plant_mech.F_v_N * (1 + sc.preload_sigma * draws[n, 0]),
                                   b_N_s_per_m=plant_mech.b_N_s_per_m * max(1 + sc.damping_sigma * draws[n, 1], 0.0))
    return per_cycle


def simulate_cycles(plant: PlantModel, controller: ControllerModel, pressures_bar: Sequence[float],
                    cfg: SimConfig | None = None, *, trace: bool = False, progress: Callable[[int], None] | None = None,
                    initialise: bool = False):
    """Run one open-close cycle per entry of ``pressures_bar`` (EVO gauge pressure [bar]).

    ``plant``: the simulated actuator; ``controller``: what the controller knows of it.  ``initialise``:
    start from rest at the spring equilibrium and swing the armature closed first (its record is the first
    cycle's ``initialisation``).  ``progress(n)`` after each cycle.  Returns (per-cycle records, trace dict
    or None).  The trace has one row per control period, taken at its end ``t``: the plant's ``x``, ``v``,
    currents, commands, pressure and the mode.  ``x_est`` and ``v_est`` are the estimate the controller used in
    that period, of the instant at its start (t - dt; without the delay prediction, of its readings' instant),
    and ``x_meas`` is the position measured from readings ``delay`` periods before that start.  So compare
    ``x_est[k]`` with ``x[k - 1]`` and ``x_meas[k]`` with ``x[k - 1 - delay]``: at 2 m/s one period is 40 um.
    """
    cfg = cfg or SimConfig()
    for name, value, choices in (("controller", cfg.controller, CONTROLLERS), ("sensing", cfg.sensing, SENSING),
                                 ("stiffness_estimate", cfg.stiffness_estimate, STIFFNESS_ESTIMATES),
                                 ("estimator", cfg.estimator, ESTIMATORS)):
        if value not in choices:
            raise ValueError(f"{name} {value!r}: choose one of {', '.join(choices)}")
    if not 0.0 <= cfg.seat_confirm_s < cfg.hold_s:
        raise ValueError(f"seat_confirm_s {cfg.seat_confirm_s:g} s: the first part of the hold, in [0, hold_s "
                         f"{cfg.hold_s:g} s)")
    sim = CycleSimulation(plant, controller, cfg, trace)
    cycles = []
    init = sim.initialise() if initialise else None
    # the closer's integrator was last reset at zero current (at the swing's start, or the simulation starts
    # as if it had been): with the seat calibration this first hold calibrates the closer before its stroke
    first = sim.seatcal.settings.enabled and (init is None or init["initialised"])
    sim.hold(sim.c, sim.o, cfg.hold_s, after_stroke=first)
    if first:
        sim._reset_seated(sim.c)
    for n, p_bar in enumerate(pressures_bar):
        rec = {"cycle": n, "evo_bar": float(p_bar)}
        if plant.cycle_mechanics is not None:
            mech_n = plant.cycle_mechanics(n)
            sim.plant.set_mechanics(mech_n)
            rec["plant_mechanics"] = {"F_v_N": mech_n.F_v_N, "b_N_s_per_m": mech_n.b_N_s_per_m}
        if n == 0 and init is not None:
            rec["initialisation"] = init
        rec["open"] = sim.stroke(sim.o, sim.c, p_bar)
        rec["close"] = sim.stroke(sim.c, sim.o, 0.0)
        rec["controller_stiffness_N_per_m"] = sim.mech.k_N_per_m
        cycles.append(rec)
        if progress is not None:
            progress(n)
    return cycles, sim.tr


def run_simulation(cfg: SimConfig, n_cycles: int, evo_spec: str, *, model: IdentifiedModel | None = None,
                   controller_model: IdentifiedModel | None = None, scenario: Scenario = Scenario(),
                   lever_convention: str = "energy", eddy_R_ohm: float | dict | None = None,
                   progress: Callable[[int], None] | None = None, trace: bool = False, initialise: bool = False):
    """Run the cycles; returns (the JSON document, the time series for the figures or None).

    ``model``: the identified model (plant from its FEA tables, the identified LPM in the controller), or
    None for the published LPM as both.  ``controller_model``: the controller from another identification.
    ``scenario``: how the plant differs from the controller's model (:class:`Scenario`).  ``eddy_R_ohm``: a
    resistance [Ω] for both magnets, a dict per magnet, or None for the model's own (none for the published
    LPM).  At engine speed the observer's gas shape is refitted over the whole stroke from the *nominal* gas
    model (the controller's), not the plant's.  ``progress(n)`` after each cycle.
    """
    sc = scenario
    pressures = pressure_sequence(evo_spec, n_cycles, cfg.seed)
    var_rng = np.random.default_rng([cfg.seed, 1])  # variability: its own stream, the pressures unchanged
    if sc.evo_sigma_bar:
        lo, hi = PRESSURE_RANGE_BAR
        pressures = [float(min(max(p + sc.evo_sigma_bar * var_rng.standard_normal(), lo), hi)) for p in pressures]
    mags = control_magnets(model, lever_convention, controller_model)
    if eddy_R_ohm is None:
        eddy_R_ohm = mags.eddy_R_ohm
    eddy = {m: eddy_R_ohm for m in ("opener", "closer")} if isinstance(eddy_R_ohm, (int, float)) else eddy_R_ohm
    ctrl_eddy = mags.ctrl_eddy_R_ohm if controller_model is not None else eddy
    nominal_gas = GasParams(rpm=sc.rpm, exhaust_valves=EXHAUST_VALVES_PER_CYLINDER if sc.rpm > 0 else 1)
    gas = dataclasses.replace(nominal_gas, C_d=nominal_gas.C_d * sc.discharge_scale,
                              theta0_rad=nominal_gas.theta0_rad + math.radians(sc.evo_crank_offset_deg))
    gas_shape, f1 = None, mags.f1 or TESTBENCH_F1
    if sc.rpm > 0:  # the controller's gas shape over the whole stroke, from its (nominal) gas model
        gas_shape = fit_f1_stroke(nominal_gas)
        f1 = (gas_shape["c1"], gas_shape["c2_per_m"], gas_shape["c3_per_m2"])
    mech = TABLE_B2
    plant_mech = dataclasses.replace(mech, k_N_per_m=mech.k_N_per_m * sc.stiffness_scale,
                                     b_N_s_per_m=mech.b_N_s_per_m * sc.damping_scale)
    tracks_nominal = cfg.controller in NOMINAL_REFERENCE_LAWS
    nominal = nominal_references(mags.ctrl, mech, cfg.reference) if tracks_nominal else {}
    plant = PlantModel(_scaled_resistance(mags.plant, sc.plant_resistance_scale), plant_mech, gas, eddy,
                       (sc.plant_supply_V or cfg.supply_V) / cfg.supply_V, sc.restitution,
                       _cycle_mechanics(plant_mech, sc, var_rng, n_cycles), sc.flux_sensor_gain)
    controller = ControllerModel(mags.ctrl, mech, mags.positions, mags.observer_forces, f1, ctrl_eddy,
                                 {k: v[0] for k, v in nominal.items()}, nominal_gas)
    cycles, tr = simulate_cycles(plant, controller, pressures, cfg, trace=trace, progress=progress,
                                 initialise=initialise)
    _hysteresis(cycles, model.hysteresis if model is not None else None)
    summary = summarise(cycles)
    energy = energy_per_cycle(cycles)
    config = {"model": mags.description, "model_dir": model.source if model is not None else None,
              "controller_model_dir": controller_model.source if controller_model is not None else None,
              "cycles": n_cycles, "evo_bar": evo_spec, "evo_sigma_bar": sc.evo_sigma_bar, "rpm": sc.rpm,
              "exhaust_valves": gas.exhaust_valves, "observer_gas_shape_at_speed": gas_shape,
              "observer_gas_shape": list(f1), "controller_gas_model": dataclasses.asdict(nominal_gas),
              "initialisation": cycles[0].get("initialisation") if cycles else None,
              "eddy_current_lpm_R_ohm": eddy, "controller_eddy_R_ohm": ctrl_eddy,
              "stiffness_scale": sc.stiffness_scale, "damping_scale": sc.damping_scale,
              "plant_resistance_scale": sc.plant_resistance_scale, "preload_sigma": sc.preload_sigma,
              "damping_sigma": sc.damping_sigma, "scenario": dataclasses.asdict(sc),
              "plant_mechanics": dataclasses.asdict(plant_mech),
              "controller_mechanics": dataclasses.asdict(mech),
              "controller_model": {m: {"form": form_of(mags.ctrl[m].p), **dataclasses.asdict(mags.ctrl[m].p)}
                                   for m in mags.ctrl},
              "sim": dataclasses.asdict(cfg),
              # the controller model's pull at the seat at the lowest hold current over the spring's push off it
              # (without gas): below 0 the armature would leave the seat before the release
              "holding_margin_N": {m: mags.ctrl[m].force(0.0, min(cfg.i_hold_A, cfg.pre_release_A) - cfg.hold_band_A)
                                   - seat_push_N(mech, m == "closer") for m in mags.ctrl},
              "nominal_references": {m: {k: v for k, v in nominal[m][1].items() if k != "end_residuals"}
                                     for m in nominal} or None,  # None: the landing law plans its own
              "pwm": "H-bridge averaged over the 50 kHz PWM period",
              "force_convention": "energy-consistent (docs/theory.md §3)" if lever_convention == "energy" else
              "thesis (4.19)-(4.20): magnet forces x l_m/l_v (energy-inconsistent, for comparison only)"}
    return {"config": config, "cycles": [_rename(c) for c in cycles], "summary": summary,
            "energy_per_cycle_J": energy}, tr
