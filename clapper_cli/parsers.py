"""The argparse tree of every subcommand, built without importing what the commands run.

Each subcommand names the module whose ``command(args)`` runs it (:class:`Command`); the module, and with it
the numerical stack, is imported only when the command runs, so ``--help`` and a refused option cost the
parser alone.  This module imports only settings and published constants.
"""

from __future__ import annotations

import argparse
import importlib
from dataclasses import dataclass

from clapper_control.config import (
    CONTROLLERS,
    ESTIMATORS,
    LEVER_CONVENTIONS,
    PULLIN_LOAD_KG,
    PULLIN_TIME_S,
    PULLIN_VOLTAGE_V,
    SENSING,
    STIFFNESS_ESTIMATES,
    SimConfig,
)
from fem.grids import GRIDS, MAX_POINTS
from geometry.families import family_names
from lpm.published import CONTROL_PERIOD_S, TABLE_B2_VALUES, THESIS_GAPS_MM

from .errors import UsageError
from .settings import SimulateSettings, TransientSettings

__all__ = ["Command", "HelpFormatter", "Parser", "build_parser", "DESCRIPTION", "has_default", "real", "whole"]

DESCRIPTION = "Command line of the hinged-actuator toolchain."
#: The start of every ``--actuator`` help: where the family comes from when the option is not given.
FAMILY_HELP = "the family (default: the config's [actuator] family, else hinged); "
#: The field plots of ``tables`` by default (GAP_MM:MMF_AT pairs).
DEFAULT_FIELD_POINTS = "0.49:1000,1.98:1000"


def real(text: str) -> float:
    """Read an option's number as ``float`` does, but refuse digit-group underscores (``0_5`` would be 5)."""
    if "_" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (an underscore is not a decimal point)")
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def whole(text: str) -> int:
    """Read an option's whole number as ``int`` does, but refuse digit-group underscores (``1_5`` would be 15)."""
    if "_" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number (no underscores)")
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None


@dataclass(frozen=True)
class Command:
    """The function that runs a subcommand: ``command(args)`` of ``module``, imported when it is called."""

    module: str

    def __call__(self, args: argparse.Namespace) -> int:
        """Run the command."""
        return importlib.import_module(self.module).command(args)


def has_default(action: argparse.Action) -> bool:
    """Whether an option has a default worth showing (not None, not a flag's False, not suppressed).

    Identity, not equality: a default of 0 is shown (``0 == False``).
    """
    d = action.default
    return not (d is None or d is False or d is argparse.SUPPRESS)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's help with every option's default shown, unless its help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if not has_default(action) or not action.option_strings or "default" in text:
            return text
        return text + " (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse with its errors as :class:`UsageError` (one line, exit 2), showing every option's default."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, exit 2
        """Raise the argparse error as a :class:`UsageError`."""
        raise UsageError(f"{self.prog}: {message}")


def build_parser(prog: str = "pipeline.py", version_action: type[argparse.Action] | None = None) -> Parser:
    """Build the argparse tree of all subcommands (``version_action``: the ``--version`` action, if any)."""
    p = Parser(prog=prog, description=DESCRIPTION)
    if version_action is not None:
        p.add_argument("--version", action=version_action, help="print the version (and the git commit) and exit")
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for add in (_static, _calibrate, _tables, _fit, _validate, _mechanics, _transient, _simulate, _pullin, _export,
                _run):
        add(sub)
    return p


def _static(sub: argparse._SubParsersAction) -> None:
    """Add the ``static`` subcommand."""
    s = sub.add_parser("static", help="one nonlinear magnetostatic solve")
    s.add_argument("--actuator", choices=family_names(),
                   help=FAMILY_HELP + "hinged or the axisymmetric plunger (docs/plunger.md)")
    s.add_argument("--magnet", choices=["opener", "closer"], help="hinged: the magnet (required)")
    s.add_argument("--gap-mm", type=real, required=True,
                   help="hinged: valve gap [mm], 0 (the seat) to 8; plunger: working gap [mm], 0.25 to 5")
    s.add_argument("--mmf-At", type=real, help="hinged: ampere-turns N i [A] (required)")
    s.add_argument("--current-A", type=real, help="plunger: coil current [A] (required)")
    s.add_argument("--config", help="TOML config file (default: the built-in model)")
    s.add_argument("--boundary", choices=["kelvin", "dirichlet"],
                   help="outer boundary: Kelvin transformation (open space) or A = 0 on the box "
                        "(default: the config's)")
    s.add_argument("--element-order", type=whole, choices=[1, 2], help="default: the config's (hinged), 2 (plunger)")
    s.add_argument("--mesh-scale", type=real, default=1.0, help="multiplies every element size")
    s.add_argument("--export", metavar="DIR", help="write mesh.msh, problem.json, solution.vtu (and field.png, "
                                                   "hinged)")
    s.add_argument("--json", action="store_true", help="print the result as JSON instead of text")
    s.set_defaults(func=Command("clapper_cli.static"))


def _calibrate(sub: argparse._SubParsersAction) -> None:
    """Add the ``calibrate`` subcommand."""
    c = sub.add_parser("calibrate", help="default geometry vs the published LPM (docs/theory.md §3)")
    c.add_argument("--config", help="TOML config file (default: the built-in model)")
    c.add_argument("--fit", action="store_true",
                   help="refit the default geometry (one armature plate for both magnets: depth and thickness; per "
                        "magnet: inner pole edge, pole width, window, root, pole-shoe overhang and height) under the "
                        "pivot-clearance, resultant-radius and one-plate constraints (docs/calibration.md)")
    c.add_argument("--max-evaluations", type=whole, default=450,
                   help="FEA evaluations the --fit optimiser may use (the default run converged in 220)")
    c.add_argument("--buildable", action="store_true",
                   help="with --fit: also the armature inertia within 15 %% of what Table B.2's mass allows, a "
                        "copper fill <= 0.6 and the stem-side pole edge clear of the valve stem "
                        "(geometry/buildability.py)")
    c.add_argument("--json", action="store_true", help="print the result as JSON instead of text")
    c.set_defaults(func=Command("clapper_cli.calibrate"))


def _tables(sub: argparse._SubParsersAction) -> None:
    """Add the ``tables`` subcommand."""
    t = sub.add_parser("tables", help="regenerate the static FEA tables over an air-gap x MMF grid")
    t.add_argument("--actuator", choices=family_names(),
                   help=FAMILY_HELP + "hinged: both magnets over the air-gap x MMF grid; plunger: the axisymmetric "
                        "solenoid over gap x current into fea_plunger.nc (docs/plunger.md)")
    t.add_argument("--magnet", choices=["opener", "closer", "both"],
                   help="hinged: which magnet's tables (default: both)")
    g = t.add_mutually_exclusive_group()
    g.add_argument("--grid", choices=sorted(GRIDS),
                   help="hinged (default: thesis): thesis: Table 4.1 and the seat, refined across the saturation knee; "
                        "table-4.1: as published; measurement: Table 6.1; quick: 6 gaps x 4 MMFs for checks")
    g.add_argument("--grid-file", help="TOML with arrays gap_mm = [...] and mmf_At = [...]")
    t.add_argument("--config", help="TOML config file")
    t.add_argument("--workers", type=whole,
                   help="local worker processes (default: all cores, or in process when the job is too small to "
                        "pay for starting them; 1 = in process)")
    t.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT (runs the tasks there)")
    t.add_argument("--connect-timeout-s", type=real, default=10.0, help="how long to try the scheduler")
    t.add_argument("--verbose", action="store_true", help="with --scheduler: Dask distributed's own log lines too")
    t.add_argument("--max-points", type=whole, default=MAX_POINTS,
                   help="refuse a grid of more points per magnet than this before any work (default %(default)s)")
    t.add_argument("--out", default="out", help="output directory (fea_<magnet>.nc and the solve cache)")
    t.add_argument("--field-points",
                   help="hinged: GAP_MM:MMF_AT,... points whose flux lines and |B| are plotted ('' for none; default: "
                        f"{DEFAULT_FIELD_POINTS})")
    t.add_argument("--gaps", type=whole,
                   help="plunger: gaps log-spaced from 0.25 to 5 mm, 4..60 (default 12)")
    t.add_argument("--order", type=whole, choices=[1, 2], help="plunger: element order (default 2)")
    t.add_argument("--vtu", action="store_true",
                   help="export VTU + problem.json of the field points instead of their figures")
    t.add_argument("--json", action="store_true", help="print a JSON summary; no progress bar")
    t.add_argument("--quiet", action="store_true", help="no progress bar (warnings and errors still print)")
    t.set_defaults(func=Command("clapper_cli.tables"))


def _fit(sub: argparse._SubParsersAction) -> None:
    """Add the ``fit`` subcommand."""
    f = sub.add_parser("fit", help="refit the LPM to the FEA tables; lookup tables and C header; gas f1 fit")
    f.add_argument("--tables", default="out", help="directory with fea_<magnet>.nc")
    f.add_argument("--out", help="output directory (default: the tables directory)")
    f.add_argument("--actuator", choices=family_names(),
                   help=FAMILY_HELP + "hinged: both magnets' fea_<magnet>.nc; plunger: fea_plunger.nc, every plunger "
                        "form (lpm.forms.PLUNGER_FORMS) into lpm_plunger.json and lookup_plunger.nc")
    f.add_argument("--magnet", choices=["opener", "closer", "both"], help="hinged: which magnet to fit (default: both)")
    f.add_argument("--config", help="TOML config file: only its [actuator] family is read here")
    f.add_argument("--lookup-scale", type=real, default=1.0,
                   help="points per axis of the lookup tables and C header times this (default 1: 201 x 201 "
                        "(gap, current), 313 x 800 position; the accuracy against the FEA table is in lpm_*.json)")
    f.add_argument("--header-float32", action="store_true",
                   help="store the C header's tables as float (half the size; lookups in double)")
    f.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    f.set_defaults(func=Command("clapper_cli.fit"))


def _validate(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    v = sub.add_parser("validate", help="force data vs FEA tables and LPM")
    v.add_argument("--measured", help="CSV: gap_mm, current_A or mmf_At, force_N[, magnet] "
                                      "(default: the example generated from the published LPM, NOT measured)")
    v.add_argument("--magnet", choices=["opener", "closer"],
                   help="hinged: the magnet of a CSV without a magnet column (default: the opener)")
    v.add_argument("--actuator", choices=family_names(),
                   help=FAMILY_HELP + "hinged: force data against the tables and the LPM; plunger: the axisymmetric "
                        "FEA against the Modelica library's FEA at 1.2 A (about 2 s per position at P2)")
    v.add_argument("--order", type=whole, choices=[1, 2], help="plunger: element order (default 2)")
    v.add_argument("--positions-mm", help="plunger: reference positions to solve, e.g. 0.25,1,5 (default all 20)")
    v.add_argument("--tables", help="directory with fea_<magnet>.nc (and lpm_<magnet>.json) (default out)")
    v.add_argument("--config", help="TOML config file (with --solve; default: the built-in model)")
    v.add_argument("--solve", action="store_true", help="new static solves instead of table interpolation")
    v.add_argument("--out", help="output directory (default: the tables directory)")
    v.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    v.set_defaults(func=Command("clapper_cli.validate"))


def _mechanics(sub: argparse._SubParsersAction) -> None:
    """Add the ``identify-mechanics`` subcommand."""
    im = sub.add_parser("identify-mechanics", help="m, b, F_v from free-release records (k given)")
    im.add_argument("--data", required=True, help="CSV: t_s, x_m[, v_m_per_s][, record]")
    im.add_argument("--k-N-per-m", type=real, default=TABLE_B2_VALUES["k_N_per_m"],
                    help="spring stiffness from a static test")
    im.add_argument("--json", action="store_true", help="print the result as JSON instead of text")
    im.set_defaults(func=Command("clapper_cli.mechanics"))


def _transient(sub: argparse._SubParsersAction) -> None:
    """Add the ``transient`` subcommand."""
    d = TransientSettings()
    tr = sub.add_parser("transient", help="transient eddy-current FEA at a fixed gap vs hybrid and LPM")
    tr.add_argument("--actuator", choices=family_names(),
                    help=FAMILY_HELP + "hinged: the thesis pulse on one magnet; plunger: a voltage step at 0.25, 1 and "
                         "5 mm (or --gap-mm), energy books and the eddy branch R_e of each (docs/plunger.md)")
    tr.add_argument("--magnet", choices=["opener", "closer"],
                    help="the magnet (default: the opener; both with --small-signal)")
    tr.add_argument("--gap-mm", type=real,
                    help="fixed valve gap [mm] (the pulse needs it or --thesis-gaps; --small-signal default: the "
                         "config's eddy_gaps_mm)")
    tr.add_argument("--thesis-gaps", action="store_true",
                    help=f"the thesis gaps {', '.join(f'{g:.2f}' for g in THESIS_GAPS_MM)} mm")
    tr.add_argument("--voltage-V", type=real,
                    help=f"pulse (plunger: step) voltage [V] (default: {d.voltage_V:g}; plunger 12)")
    tr.add_argument("--on-ms", type=real, help=f"hinged: time at +V before the reversal (default {d.on_ms:g})")
    tr.add_argument("--end-ms", type=real, help=f"simulated time (default: {d.end_ms:g}; plunger 4)")
    tr.add_argument("--constant", action="store_true", help="hold the voltage (no reversal)")
    tr.add_argument("--waveform", help="CSV t_s,v_V: piecewise-linear voltage")
    tr.add_argument("--scheme", choices=["be", "cn"],
                    help=f"time integration: backward Euler (be) or Crank-Nicolson (cn) (default: {d.scheme})")
    tr.add_argument("--dt-us", type=real, help=f"time step [us] (default: {d.dt_us:g}; plunger 20)")
    tr.add_argument("--small-signal", action="store_true",
                    help="instead of the pulse: the eddy branch R_e(gap, bias) of both magnets (or --magnet) from a "
                         "small sine about each bias current, at --gap-mm or the config's eddy_gaps_mm; writes "
                         "eddy_map.nc and eddy_map.md")
    tr.add_argument("--bias-A", type=real, nargs="+",
                    help=f"--small-signal bias currents (default {' '.join(f'{b:g}' for b in d.eddy_bias_A)})")
    tr.add_argument("--freq-Hz", type=real, help=f"--small-signal sine frequency (default {d.eddy_freq_Hz:g})")
    tr.add_argument("--workers", type=whole, help="local worker processes for --thesis-gaps (default: all cores)")
    tr.add_argument("--config", help="TOML config file (default: the built-in model)")
    tr.add_argument("--out", default="out", help="output directory")
    tr.add_argument("--json", action="store_true", help="print a JSON summary instead of text")
    tr.add_argument("--quiet", action="store_true", help="no progress bar (errors still print)")
    tr.set_defaults(func=Command("clapper_cli.transient"))


def _simulate(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` subcommand (defaults from ``clapper_cli.config.SimulateSettings`` and ``SimConfig``)."""
    d, c = SimulateSettings(), SimConfig()
    sm = sub.add_parser("simulate", help="controller simulation: cycles with gas disturbance, statistics, figures "
                                         "(plunger: its pull-in stroke)")
    sm.add_argument("--actuator", choices=family_names(),
                    help="the family (default hinged): the hinged valve's controlled cycles, or the plunger's pull-in "
                         "stroke on its FEA tables (as pull-in runs it; docs/plunger.md)")
    sm.add_argument("--model", help="directory from 'fit' (FEA tables as plant, identified LPM as controller); "
                                    "default: the published Table B.1 LPM for both. Plunger: the directory of "
                                    "tables --actuator plunger (its fea_plunger.nc; default: solve the tables)")
    _stroke_options(sm, "plunger: ", with_defaults=False)
    sm.add_argument("--cycles", type=whole, default=d.cycles, help="engine cycles (an opening and a closing each)")
    sm.add_argument("--evo-bar", default=d.evo_bar, help="P, random:LO:HI or alternate:LO:HI [bar gauge]")
    sm.add_argument("--rpm", type=real, default=0.0, help="engine speed for the piston motion (0: fixed volume)")
    sm.add_argument("--seed", type=whole, default=d.seed,
                    help="seed of the random EVO pressures, sensor noise and spreads")
    sm.add_argument("--controller", choices=list(CONTROLLERS), default=d.controller,
                    help="landing law (docs/simulate.md compares them)")
    sm.add_argument("--supply-V", type=real, default=d.supply_V, help="H-bridge supply [V] as the controller knows it")
    sm.add_argument("--stiffness-scale", type=real, default=1.0, help="plant spring stiffness x this")
    sm.add_argument("--damping-scale", type=real, default=1.0, help="plant damping x this")
    sm.add_argument("--sensing", choices=list(SENSING), default=d.sensing,
                    help="what the controller measures: the coil currents and flux integrators (flux), or the plant's "
                         "state (ideal, a reference only)")
    sm.add_argument("--lever-convention", choices=list(LEVER_CONVENTIONS), default="energy",
                    help="'thesis' multiplies the magnet forces by l_m/l_v as (4.19)-(4.20) do (not energy-consistent)")
    _sensor_options(sm, c)
    sm.add_argument("--eddy-R-ohm", type=real,
                    help="eddy-current LPM in the plant: parallel resistance [ohm] (default: from "
                         "DIR/transient_summary.json with --model, plunger DIR/transient_plunger.json, else none)")
    sm.add_argument("--controller-model", metavar="DIR2",
                    help="the controller's model from another identification (another mesh, geometry or steel); "
                         "the plant stays --model's")
    sm.add_argument("--plant-resistance-scale", type=real, default=1.0,
                    help="plant coil resistance x this (hot coil: ~1.4 at 120 C); the controller keeps its nominal R")
    sm.add_argument("--sensor-delay-us", type=real, default=0.0,
                    help="the controller uses samples this late (rounded to whole 20 us control periods)")
    sm.add_argument("--flux-sensor-gain", type=real, default=1.0,
                    help="the plant's flux integrators read this times the flux change (an RC tolerance the "
                         "controller does not know; 0.97: 3 %% low)")
    sm.add_argument("--no-seat-calibration", action="store_true",
                    help="do not calibrate the flux sensing at the seat during each hold (default: calibrate)")
    sm.add_argument("--no-delay-prediction", action="store_true",
                    help="use the delayed estimate as it is (default: predicted over the known sensor delay)")
    sm.add_argument("--no-landing-blowdown", action="store_true",
                    help="hold the opening landing's frozen gas estimate along the gas shape f1 in lift, as the thesis "
                         "does (default: propagated by the controller's own blowdown model in time)")
    sm.add_argument("--estimator", choices=list(ESTIMATORS), default=c.estimator,
                    help="state estimator: fixed-pole nonlinear observer (poles) or an extended Kalman filter "
                         "weighted by the sensors' noise (kalman); docs/simulate.md compares them")
    sm.add_argument("--preload-sigma", type=real, default=0.0, help="per-cycle relative spread of the spring preload")
    sm.add_argument("--damping-sigma", type=real, default=0.0, help="per-cycle relative spread of the damping")
    sm.add_argument("--evo-sigma-bar", type=real, default=0.0, help="per-cycle spread of the EVO pressure [bar]")
    sm.add_argument("--restitution", type=real, default=0.0, help="stops' coefficient of restitution (0: plastic)")
    _hold_options(sm, c)
    sm.add_argument("--plant-supply-V", type=real, default=None,
                    help="the bridge's actual supply [V], unknown to the controller (a sag); default: --supply-V")
    sm.add_argument("--discharge-scale", type=real, default=1.0,
                    help="the plant's blowdown discharge coefficient x this; the observer keeps its gas shape")
    sm.add_argument("--evo-crank-offset-deg", type=real, default=0.0,
                    help="the plant's crank angle at EVO shifted by this [deg] (engine speed); the observer keeps its")
    sm.add_argument("--stiffness-estimate", choices=STIFFNESS_ESTIMATES, default="landing",
                    help="the controller's spring stiffness: moved by each opener landing's force bias at the seat "
                         "(landing, default), identified from each closing flight (flight), or the model's (off)")
    sm.add_argument("--initialise", action="store_true",
                    help="start from rest at the spring equilibrium: the initialisation swing first (Fig. 5.2)")
    sm.add_argument("--thesis-comparison", action="store_true", help="the Sec. 5.4.6 study beside the thesis")
    sm.add_argument("--out", default="out", help="output directory (simulate.json, figures)")
    sm.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    sm.add_argument("--quiet", action="store_true", help="no progress bar (errors still print)")
    sm.set_defaults(func=Command("clapper_cli.simulate"))


def _hold_options(sm: argparse.ArgumentParser, c: SimConfig) -> None:
    """Add ``simulate``'s options of the holds, the seat confirmation and the release (defaults: ``c``)."""
    sm.add_argument("--hold-ms", type=real, default=c.hold_s * 1e3,
                    help="each hold (the dwell between strokes) this long [ms]; the lift-off watch covers all of it")
    sm.add_argument("--settle-ms", type=real, default=c.settle_s * 1e3,
                    help="seated by the measurement, the landing law keeps the coil this long before the hold's "
                         "regulation to 4 A [ms] (docs/simulate.md: a false seat is pulled in gently, at a cost)")
    sm.add_argument("--seat-confirm-ms", type=real, default=c.seat_confirm_s * 1e3,
                    help="the hold's first part watches the measured position and hands a stroke that reads "
                         "unseated back to the landing law [ms] (0: off; docs/simulate.md)")
    sm.add_argument("--unseat-gap-um", type=real, default=c.unseat_gap_m * 1e6,
                    help="... unseated: the mean of three measured gaps beyond this [um]")
    sm.add_argument("--pre-release-ms", type=real, default=c.pre_release_s * 1e3,
                    help="the last part of each hold before the next (known) event held at --pre-release-A [ms]")
    sm.add_argument("--pre-release-A", type=real, default=c.pre_release_A,
                    help="the hold current of that last part [A]; its pull must still beat the spring's push")
    sm.add_argument("--release-V", type=real, default=None,
                    help="a separate discharge path: the releasing coil discharges at this voltage [V] "
                         "(default: the bridge's -V, the supply)")


def _sensor_options(sm: argparse.ArgumentParser, c: SimConfig) -> None:
    """Add ``simulate``'s sensor options (their defaults: ``c``, the realistic sensors)."""
    sm.add_argument("--current-noise-A", type=real, default=c.current_noise_A,
                    help="Hall sensor noise (standard deviation)")
    sm.add_argument("--flux-noise-Wb", type=real, default=c.flux_noise_Wb,
                    help="flux integrator noise (standard deviation)")
    sm.add_argument("--flux-drift-Wb-per-s", type=real, default=c.flux_drift_Wb_per_s,
                    help="flux integrator drift c_fd")
    sm.add_argument("--adc-bits", type=whole, default=c.adc_bits, help="ADC resolution of both sensors (0: none)")
    sm.add_argument("--noise-free", action="store_true",
                    help="noise-free sensors, the reference case: no noise, quantisation or drift (overrides the "
                         "four sensor flags above)")


def _stroke_options(p: argparse.ArgumentParser, prefix: str, with_defaults: bool) -> None:
    """Add the plunger's pull-in stroke options (``pull-in``, and ``simulate --actuator plunger`` with ``prefix``).

    ``with_defaults`` False: they default to None (given or not: the hinged simulation refuses them).
    """
    def default(v):
        return v if with_defaults else None
    p.add_argument("--voltage-V", type=real, default=default(PULLIN_VOLTAGE_V),
                   help=prefix + f"voltage step on the 10 ohm coil (default {PULLIN_VOLTAGE_V:g})")
    p.add_argument("--load-kg", type=real, default=default(PULLIN_LOAD_KG),
                   help=prefix + f"load mass on the armature (default {PULLIN_LOAD_KG:g})")
    p.add_argument("--spring-N-per-m", type=real, default=default(0.0), help=prefix + "return spring (default none)")
    p.add_argument("--t-end-ms", type=real, default=default(PULLIN_TIME_S * 1e3),
                   help=prefix + f"simulated time (default {PULLIN_TIME_S * 1e3:g} ms)")


def _pullin(sub: argparse._SubParsersAction) -> None:
    """Add the ``pull-in`` subcommand."""
    p = sub.add_parser("pull-in", help="the plunger's pull-in stroke on its FEA tables vs the Modelica library's FEA")
    _stroke_options(p, "", with_defaults=True)
    p.add_argument("--config", help="TOML config file: its [plunger] dimensions (with --tables: the table's own)")
    p.add_argument("--order", type=whole, choices=[1, 2], default=2, help="element order of the tables (default 2)")
    p.add_argument("--gaps", type=whole, default=12, help="gaps of the tables, log-spaced 0.25-5 mm (default 12)")
    p.add_argument("--tables", help="read the tables from this fea_plunger.nc instead of solving them")
    p.add_argument("--eddy-R-ohm", type=real, default=0.0, help="eddy-current branch, coil-referred (default none)")
    p.add_argument("--identify-eddy", action="store_true",
                   help="identify the eddy branch from the transient FEA at 1 mm first (about 20 s)")
    p.add_argument("--conductivity-MS-per-m", type=real, default=6.0,
                   help="the steel's conductivity for --identify-eddy (default 6; 9SMnPb28 is 5-7 MS/m)")
    p.add_argument("--out", default="out", help="output directory")
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of text")
    p.set_defaults(func=Command("clapper_cli.pullin"))


def _export(sub: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    e = sub.add_parser("export", help="the identified actuator for other tools: FMU (FMI 2.0 co-simulation), "
                                      "Simscape .mat, Modelica package, python-control example")
    e.add_argument("--model", required=True, help="directory with the identified model (what fit and transient "
                                                  "wrote; a run's --out)")
    e.add_argument("--out", help="output directory (default: MODEL/export)")
    e.add_argument("--fmu", action="store_true", help="the FMU (needs a C compiler: gcc or clang, or CC)")
    e.add_argument("--simscape", action="store_true", help="simscape_<magnet>.mat for the FEM-Parameterized "
                                                           "Linear Actuator block")
    e.add_argument("--modelica", action="store_true", help="the Modelica package ClapperValve/")
    e.add_argument("--python-control", dest="python_control", action="store_true",
                   help="python_control_example.py (needs the [export] extra)")
    e.add_argument("--magnet", choices=["opener", "closer", "both"], default="both",
                   help="magnets of the Simscape files (default both; the FMU always has both)")
    e.add_argument("--communication-step-us", type=real, default=CONTROL_PERIOD_S * 1e6,
                   help="the FMU's default communication step and the one its check replays at: a whole multiple "
                        "of the 20 us internal step (default 20)")
    e.add_argument("--no-check", action="store_true", help="skip the replay checks (about 10 s)")
    e.add_argument("--json", action="store_true", help="print the export summary as JSON instead of text")
    e.set_defaults(func=Command("clapper_cli.export"))


def _run(sub: argparse._SubParsersAction) -> None:
    """Add the ``run`` subcommand."""
    r = sub.add_parser("run", help="main job on the default model: tables -> fits -> validation -> transient -> "
                                   "controller simulations -> report")
    r.add_argument("--actuator", choices=family_names(),
                   help=FAMILY_HELP + "hinged: the thesis actuator; plunger: the Modelica library's solenoid, "
                        "validated against its FEA (docs/plunger.md)")
    r.add_argument("--config", help="TOML config file (default: the built-in model)")
    r.add_argument("--quick", action="store_true",
                   help="the quick grid (6 gaps x 4 MMFs), one transient gap, 10 cycles per simulation "
                        "(CI; about 40 s)")
    r.add_argument("--out", default="out", help="output directory (every stage's files and report.html)")
    r.add_argument("--workers", type=whole, help="local worker processes (default: all cores)")
    r.add_argument("--scheduler", help="Dask scheduler address for the FEA tables")
    r.add_argument("--verbose", action="store_true", help="with --scheduler: Dask distributed's own log lines too")
    r.add_argument("--quiet", action="store_true",
                   help="no stage lines and no progress bars on stderr (errors still print)")
    r.add_argument("--json", action="store_true", help="print the stages' summary as JSON instead of text")
    r.set_defaults(func=Command("clapper_cli.run"))
