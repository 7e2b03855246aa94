"""``pipeline.py simulate``: the controller simulation on the identified (or published) model."""

from __future__ import annotations

import argparse
import os
import sys
import time

from tqdm import tqdm

from clapper_control.config import NOISE_FREE, SimConfig
from clapper_control.figures import simulation_figures
from clapper_control.simulation import Scenario, pressure_sequence, run_simulation
from clapper_control.study import thesis_comparison
from fit.io import ModelError, load_model, read_plunger_eddy_resistance, transient_file
from fit.model import IdentifiedModel
from geometry.families import family
from lpm import strict_json
from lpm.atomic import save_figure, write_text_atomic

from . import pullin
from .common import emit, refuse_plunger_options, writable_dir
from .errors import UsageError
from .parsers import build_parser
from .pullin import table_file
from .ranges import check

__all__ = ["command", "simulate_stage", "comparison_stage", "FIGURE_FILES"]

#: The options ``simulate --actuator plunger`` takes (every other one is the hinged simulation's).
PLUNGER_OPTIONS = ("actuator", "model", "eddy_R_ohm", "out", "json", "quiet", "func",
                   "voltage_V", "load_kg", "spring_N_per_m", "t_end_ms")

FIGURE_FILES = {"traces": "simulate_traces.png", "phase_plane": "simulate_phase_plane.png",
                "histograms": "simulate_impact_histograms.png"}


def simulate_stage(cfg: SimConfig, n_cycles: int, evo_spec: str, out: str, *, model: IdentifiedModel | None = None,
                   progress: bool = False, **options) -> dict:
    """Run the cycles on ``model`` (None: the published LPM), write ``simulate.json`` and the figures.

    ``options`` go to :func:`clapper_control.simulation.run_simulation`.  Returns the JSON document.
    """
    bar = tqdm(total=n_cycles, unit="cycle", desc="simulate", file=sys.stderr) if progress else None
    t0 = time.perf_counter()
    try:
        doc, tr = run_simulation(cfg, n_cycles, evo_spec, model=model, trace=True,
                                 progress=(lambda n: bar.update(1)) if bar else None, **options)
    finally:
        if bar:
            bar.close()
    files = {}
    for key, fig in simulation_figures(tr, doc["cycles"]).items():
        files[key] = os.path.join(out, FIGURE_FILES[key])
        save_figure(fig, files[key])
    doc["files"] = files
    doc["config"]["wall_time_s"] = round(time.perf_counter() - t0, 2)
    path = os.path.join(out, "simulate.json")
    write_text_atomic(path, strict_json.dumps(doc, indent=1, default=float))
    doc["files"]["json"] = path
    return doc


def comparison_stage(out: str, model: IdentifiedModel | None = None) -> dict:
    """Run the Sec. 5.4.6 study; write ``simulate_thesis_comparison.md`` and return the result."""
    res = thesis_comparison(model)
    path = os.path.join(out, "simulate_thesis_comparison.md")
    write_text_atomic(path, res["markdown"])
    res["files"] = {"table": path}
    return res


def _sim_config(args) -> SimConfig:
    check("--cycles", args.cycles, integer=True)
    check("--seed", args.seed, integer=True)
    for flag in ("--supply-V", "--stiffness-scale", "--damping-scale", "--rpm", "--current-noise-A", "--flux-noise-Wb",
                 "--flux-drift-Wb-per-s"):
        check(flag, getattr(args, flag[2:].replace("-", "_")))
    check("--adc-bits", args.adc_bits, integer=True)
    for flag in ("--plant-resistance-scale", "--sensor-delay-us", "--preload-sigma", "--damping-sigma",
                 "--evo-sigma-bar", "--restitution", "--discharge-scale", "--evo-crank-offset-deg", "--hold-ms",
                 "--pre-release-ms", "--pre-release-A", "--flux-sensor-gain", "--settle-ms", "--seat-confirm-ms",
                 "--unseat-gap-um"):
        check(flag, getattr(args, flag[2:].replace("-", "_")))
    if args.seat_confirm_ms >= args.hold_ms:
        raise UsageError(f"--seat-confirm-ms: {args.seat_confirm_ms:g} ms is not shorter than the hold "
                         f"(--hold-ms {args.hold_ms:g}), whose first part it is")
    if args.eddy_R_ohm is not None:
        check("--eddy-R-ohm", args.eddy_R_ohm)
    if args.plant_supply_V is not None:
        check("--plant-supply-V", args.plant_supply_V)
    if args.release_V is not None:
        check("--release-V", args.release_V)
    try:
        pressure_sequence(args.evo_bar, 1, 0)
    except ValueError as exc:
        raise UsageError(f"--evo-bar: {exc}") from None
    sensors = {"current_noise_A": args.current_noise_A, "flux_noise_Wb": args.flux_noise_Wb,
               "flux_drift_Wb_per_s": args.flux_drift_Wb_per_s, "adc_bits": args.adc_bits}
    if getattr(args, "noise_free", False):
        sensors = dict(NOISE_FREE)
    return SimConfig(supply_V=args.supply_V, controller=args.controller, sensing=args.sensing, seed=args.seed,
                     sensor_delay_s=args.sensor_delay_us * 1e-6,
                     hold_s=args.hold_ms * 1e-3, pre_release_s=args.pre_release_ms * 1e-3,
                     settle_s=args.settle_ms * 1e-3, seat_confirm_s=args.seat_confirm_ms * 1e-3,
                     unseat_gap_m=args.unseat_gap_um * 1e-6,
                     pre_release_A=args.pre_release_A, release_V=args.release_V,
                     stiffness_estimate=args.stiffness_estimate, estimator=args.estimator,
                     predict_delay=not args.no_delay_prediction, seat_calibrate=not args.no_seat_calibration,
                     landing_blowdown=not args.no_landing_blowdown, **sensors)


def _models(args):
    """(plant model, controller model) of ``--model`` / ``--controller-model`` (None: the published LPM)."""
    try:
        model = load_model(args.model) if args.model is not None else None
    except ModelError as exc:
        raise UsageError(f"--model {exc}") from None
    if args.controller_model is None:
        return model, None
    if model is None:
        raise UsageError("--controller-model needs --model (the plant's identified model)")
    try:
        ctrl = load_model(args.controller_model)
    except ModelError as exc:
        raise UsageError(f"--controller-model {exc}") from None
    return model, ctrl


def _plunger(args: argparse.Namespace, name: str) -> int:
    """Run ``simulate --actuator NAME`` (axisymmetric): ``pull-in``'s stroke on ``--model``'s tables and eddy branch."""
    tree = build_parser()
    hinged = vars(tree.parse_args(["simulate"]))
    given = ["--" + k.replace("_", "-") for k, v in vars(args).items() if k not in PLUNGER_OPTIONS and v != hinged[k]]
    if given:
        raise UsageError(f"simulate --actuator {name}: {', '.join(given)} belongs to the hinged actuator")
    stroke = tree.parse_args(["pull-in"])
    for k in ("voltage_V", "load_kg", "spring_N_per_m", "t_end_ms", "eddy_R_ohm"):
        if getattr(args, k) is not None:
            setattr(stroke, k, getattr(args, k))
    stroke.out, stroke.json, stroke.family = args.out, args.json, name
    if args.model is not None:
        stroke.tables = os.path.join(args.model, table_file(name))
        if not os.path.isfile(stroke.tables):
            raise UsageError(f"--model {args.model}: no {table_file(name)} (run tables --actuator {name} first)")
        summary = os.path.join(args.model, transient_file(name))
        if args.eddy_R_ohm is None and os.path.isfile(summary):
            try:
                stroke.eddy_R_ohm = read_plunger_eddy_resistance(summary, name)
            except ModelError as exc:
                raise UsageError(f"--model {exc}") from None
    return pullin.command(stroke)


def command(args: argparse.Namespace) -> int:
    """Run ``simulate`` (or, with ``--thesis-comparison``, the Sec. 5.4.6 study; the plunger: its pull-in)."""
    if args.actuator is not None and family(args.actuator).symmetry == "axisymmetric":
        return _plunger(args, args.actuator)
    refuse_plunger_options(args, "simulate", "voltage_V", "load_kg", "spring_N_per_m", "t_end_ms")
    cfg = _sim_config(args)
    model, ctrl_model = _models(args)
    out = writable_dir(args.out)
    if args.thesis_comparison:
        res = comparison_stage(out, model)
        if emit(res, args.json):
            print(res["markdown"])
        return 0
    scenario = Scenario(rpm=args.rpm, stiffness_scale=args.stiffness_scale, damping_scale=args.damping_scale,
                        plant_resistance_scale=args.plant_resistance_scale, preload_sigma=args.preload_sigma,
                        damping_sigma=args.damping_sigma, evo_sigma_bar=args.evo_sigma_bar,
                        plant_supply_V=args.plant_supply_V, discharge_scale=args.discharge_scale,
                        evo_crank_offset_deg=args.evo_crank_offset_deg, restitution=args.restitution,
                        flux_sensor_gain=args.flux_sensor_gain)
    doc = simulate_stage(cfg, args.cycles, args.evo_bar, out, model=model,
                         progress=not (args.json or args.quiet) and sys.stderr.isatty(),
                         scenario=scenario, initialise=args.initialise, lever_convention=args.lever_convention,
                         eddy_R_ohm=args.eddy_R_ohm, controller_model=ctrl_model)
    if emit(doc, args.json):
        for m, s in doc["summary"].items():
            iv = s["impact_velocity_m_per_s"]
            t98 = s["transition_98_s"]
            if iv["max"] is None:
                print(f"{m}: no stroke reached the seat")
                continue
            print(f"{m}: landed {s['landed_fraction']:.1%}, impact velocity mean {iv['mean']:.3f} / max "
                  f"{iv['max']:.3f} m/s, 98-98 transition mean {t98['mean'] * 1e3:.2f} ms, peak current max "
                  f"{s['peak_current_A']['max']:.1f} A, bounces {s['bounces']}, lift-offs {s['lift_offs']}")
        e = doc["energy_per_cycle_J"]
        print(f"energy per cycle: {e['supply_J']:.3f} J drawn, {e['returned_J']:.3f} J returned, copper "
              f"{e['copper_J']:.3f} J, eddy {e['eddy_J']:.3f} J, work on the armature {e['work_on_armature_J']:.3f} J, "
              + ("hysteresis n/a (no loop data)" if e["hysteresis_J"] is None else
                 f"hysteresis {e['hysteresis_J'] * 1e3:.2f} mJ (estimated, outside the plant's balance)"))
        print(f"wrote {doc['files']['json']} in {doc['config']['wall_time_s']:.1f} s")
    return 0
