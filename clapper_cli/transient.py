"""``pipeline.py transient``: transient eddy-current FEA at fixed gaps vs the hybrid and analytic LPMs.

``--small-signal``: the eddy branch R_e(gap, bias) of both magnets from a small sine about a bias current
(``fit.eddy.small_signal_eddy``), written as ``eddy_map.nc``; the run's plant takes its eddy branches from it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence

from tqdm import tqdm

from fem.driver import magnet_model, materials_for
from fem.io import WaveformError, read_waveform, write_trace
from fem.ironloss import hysteresis_curve
from fem.sweep import process_pool
from fit.eddy import compare_case, eddy_map, eddy_map_dataset, small_signal_eddy
from fit.figures import transient_comparison
from lpm.atomic import atomic_path, save_figure, write_text_atomic
from lpm.circuit import Waveform, constant_waveform, thesis_waveform
from lpm.published import THESIS_GAPS_MM

from .common import emit, gap_m, writable_dir
from .config import Config, family_geometry, load_config
from .errors import UsageError
from .plunger import plunger_transient_command
from .ranges import check
from .settings import TransientSettings

__all__ = ["command", "transient_stage", "transient_case", "transient_jobs", "transient_summary",
           "eddy_map_case", "eddy_map_jobs", "eddy_map_summary", "eddy_map_table", "iron_loss_case", "mJ",
           "IRON_LOSS_CURRENTS_A"]

#: The coil currents [A] of the hysteresis-loss curve of each magnet (static solves at the seated gap).
IRON_LOSS_CURRENTS_A = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 7.0, 10.0, 15.0, 20.0,
                        30.0, 40.0)



def _p1_model(cfg: Config, magnet: str, gap_mm: float):
    """Return (geometry, materials, P1 model) of one magnet at one held gap: what the transient FEA needs."""
    geom = cfg.actuator.magnet(magnet)
    mats = materials_for(geom, cfg.materials_dir)
    settings = dataclasses.replace(cfg.solver, element_order=1)
    return geom, mats, magnet_model(geom, gap_mm * 1e-3, cfg.actuator.mesh, settings, mats)


def transient_case(job: tuple) -> dict:
    """One transient comparison (a picklable job for the process pool); writes its netCDF trace and PNG."""
    cfg, magnet, gap_mm, waveform, dt_s, theta, out = job
    geom, mats, model = _p1_model(cfg, magnet, gap_mm)
    r, tr = compare_case(model, geom, magnet, waveform, dt_s=dt_s, theta=theta)
    fea = tr["fea"]
    peak = float(fea.i_A.max())
    hyst = hysteresis_curve(model, geom, mats, [peak / 4, peak / 2, peak]) if peak > 0 else None
    r["fea"]["hysteresis_J"] = hyst["hysteresis_J"][-1] if hyst else None
    stem = os.path.join(out, f"transient_{magnet}_{gap_mm:.2f}mm")
    write_trace(stem + ".nc", {"t_s": (fea.t_s, "s"), "voltage_V": (fea.v_V, "V"), "current_A": (fea.i_A, "A"),
                               "flux_linkage_Wb": (fea.lambda_Wb, "Wb"), "torque_Nm": (fea.torque_Nm, "N m"),
                               "force_valve_N": (fea.force_valve_N, "N"), "eddy_power_W": (fea.eddy_power_W, "W")},
                attrs={"magnet": magnet, "gap_mm": gap_mm, "waveform": waveform.label, "scheme": r["scheme"],
                       "dt_s": dt_s, "summary_json": json.dumps(r)})
    save_figure(transient_comparison(tr, f"{magnet}, gap {gap_mm:g} mm: {waveform.label}"), stem + ".png")
    r["files"] = {"netcdf": stem + ".nc", "png": stem + ".png"}
    flat = {"peak_current_A": r["fea"]["peak_current_A"], "peak_force_valve_N": r["fea"]["peak_force_valve_N"],
            "time_to_peak_current_s": r["fea"]["time_to_peak_current_s"], "eddy_loss_J": r["fea"]["eddy_loss_J"],
            "energy_balance_error": r["fea"]["energy_balance_error"], "hysteresis_J": r["fea"]["hysteresis_J"]}
    return {**flat, **r}


#: The thesis' transient figures in a table of their own: its models against its testbench measurement.
THESIS_MEASURED_TABLE = [
    "The thesis' own figures, in a table of their own: its models against its testbench *measurement*, not "
    "against an FEA, so they are not comparable with the table above (Sec. 7.2.2; the largest errors, both at "
    "0.50 mm, where the thesis suspects the armature deflecting):", "",
    "| thesis, against measurement | gap mm | hybrid (LPM-FEA) | LPM |", "|---|---|---|---|",
    "| peak current | 0.50 | +14 % | not given |", "| peak force | 0.50 | not given | -15 % |"]


def mJ(w) -> str:
    """Return an energy [J] in mJ for a table, or n/a."""
    return "n/a" if w is None else f"{w * 1e3:.2f}"


def _table(results) -> str:
    lines = ["Models against this project's transient FEA (hybrid: the static tables with the circuit ODE; LPM: the "
             "identified model):", "",
             "| gap mm | FEA peak i A | hybrid | LPM | FEA peak F N | hybrid | LPM | eddy loss mJ | hysteresis mJ "
             "| energy balance |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        lines.append(f"| {r['gap_mm']:.2f} | {r['peak_current_A']:.3f} | "
                     f"{r['hybrid']['relative_to_fea']['peak_current_A']:+.1%} | "
                     f"{r['lpm']['relative_to_fea']['peak_current_A']:+.1%} | {r['peak_force_valve_N']:.1f} | "
                     f"{r['hybrid']['relative_to_fea']['peak_force_valve_N']:+.1%} | "
                     f"{r['lpm']['relative_to_fea']['peak_force_valve_N']:+.1%} | "
                     f"{r['eddy_loss_J'] * 1e3:.2f} | {mJ(r.get('hysteresis_J'))} | {r['energy_balance_error']:.1e} |")
    lines += ["", *THESIS_MEASURED_TABLE]
    return "\n".join(lines) + "\n"


def transient_jobs(cfg: Config, magnet: str, gaps_mm: Sequence[float], waveform: Waveform, dt_s: float, theta: float,
                   out: str) -> list:
    """Return the picklable :func:`transient_case` jobs of ``transient_stage``, one per gap."""
    return [(cfg, magnet, g, waveform, dt_s, theta, out) for g in gaps_mm]


def transient_summary(results: list, magnet: str, out: str, table: bool = False) -> dict:
    """Return the JSON summary of finished :func:`transient_case` results.

    With several gaps (or ``table``) also write the markdown table ``transient_<magnet>_thesis_gaps.md``.
    """
    summary = results[0] if len(results) == 1 else {"magnet": magnet, "cases": results}
    if table or len(results) > 1:
        tp = os.path.join(out, f"transient_{magnet}_thesis_gaps.md")
        write_text_atomic(tp, _table(results))
        summary["table"] = tp
    return summary


def eddy_map_jobs(cfg: Config, magnets: Sequence[str], gaps_mm: Sequence[float], bias_A: Sequence[float],
                  freq_Hz: float) -> list:
    """Return the picklable :func:`eddy_map_case` jobs, one per magnet and gap (each meshes once)."""
    return [(cfg, m, g, tuple(bias_A), freq_Hz) for m in magnets for g in gaps_mm]


def eddy_map_case(job: tuple) -> list[dict]:
    """Return the small-signal eddy points of one magnet at one held gap, one per bias current."""
    cfg, magnet, gap_mm, biases, freq_Hz = job
    geom, _, model = _p1_model(cfg, magnet, gap_mm)
    return [{"magnet": magnet, **small_signal_eddy(model, geom, b, freq_Hz)} for b in biases]


def iron_loss_case(job: tuple) -> dict:
    """Return the hysteresis loss per pulse against the peak flux linkage of one magnet at one gap."""
    cfg, magnet, gap_mm, currents = job
    geom, mats, model = _p1_model(cfg, magnet, gap_mm)
    curve = hysteresis_curve(model, geom, mats, currents)
    return {"magnet": magnet, "gap_mm": gap_mm, "materials": sorted({c.name for c in mats.values()}),
            "model": "Tellinen pulse loops (0 <= B <= B_pk) on the Modelica library's Everett parameters "
                     "(fem/ironloss.py)",
            **(curve or {"lambda_Wb": None, "hysteresis_J": None})}


def eddy_map_table(emap: dict) -> str:
    """Return the markdown table of an eddy map (:func:`fit.eddy.eddy_map`)."""
    lines = ["Small-signal eddy branch R_e (kOhm) and incremental inductance (mH) about a bias current at a held gap "
             "(a 2 % sine; the plant uses one R_e per magnet, the map's log-mean):", ""]
    for m, e in emap.items():
        lines += [f"{m}, {e['freq_Hz']:g} Hz: plant R_e {e['R_e_plant_ohm'] / 1e3:.2f} kOhm (map "
                  f"{e['R_e_range_ohm'][0] / 1e3:.2f}-{e['R_e_range_ohm'][1] / 1e3:.2f} kOhm)", "",
                  "| gap mm | " + " | ".join(f"{b:g} A: R_e, L" for b in e["bias_A"]) + " |",
                  "|---|" + "---|" * len(e["bias_A"])]
        for gi, g in enumerate(e["gap_mm"]):
            cells = (f"{r / 1e3:.2f}, {L * 1e3:.2f}" for r, L in zip(e["R_e_ohm"][gi], e["L_inc_H"][gi], strict=True))
            lines.append(f"| {g:.2f} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def eddy_map_summary(results: list[list[dict]], out: str) -> dict:
    """Assemble finished :func:`eddy_map_case` results; write ``eddy_map.nc`` and ``eddy_map.md``."""
    emap = eddy_map([p for r in results for p in r])
    with atomic_path(os.path.join(out, "eddy_map.nc")) as tmp:
        eddy_map_dataset(emap).to_netcdf(tmp, engine="h5netcdf")
    write_text_atomic(os.path.join(out, "eddy_map.md"), eddy_map_table(emap))
    return emap


def transient_stage(cfg: Config, magnet: str, gaps_mm: Sequence[float], waveform: Waveform, dt_s: float, theta: float,
                    out: str, workers: int = 1, table: bool = False, progress: bool = False) -> dict:
    """Run every gap of ``gaps_mm`` (in parallel on ``workers`` processes); return :func:`transient_summary`.

    ``progress``: a bar over the gaps on stderr.
    """
    jobs = transient_jobs(cfg, magnet, gaps_mm, waveform, dt_s, theta, out)
    results = []
    with tqdm(total=len(jobs), desc="transient", unit="gap", file=sys.stderr, disable=not progress) as bar:
        if len(jobs) > 1 and workers > 1:
            with process_pool(min(workers, len(jobs))) as pool:
                for r in pool.map(transient_case, jobs):
                    results.append(r)
                    bar.update(1)
        else:
            for j in jobs:
                results.append(transient_case(j))
                bar.update(1)
    return transient_summary(results, magnet, out, table)


def command(args: argparse.Namespace) -> int:
    """Run ``transient``."""
    cfg = load_config(args.config)
    geom = family_geometry(args, cfg)
    if geom is not None:
        return plunger_transient_command(args, geom)
    d = TransientSettings()
    for name in ("voltage_V", "on_ms", "end_ms", "scheme", "dt_us"):  # the hinged pulse's defaults
        if getattr(args, name) is None:
            setattr(args, name, getattr(d, name))
    for flag, val in (("--dt-us", args.dt_us), ("--on-ms", args.on_ms), ("--end-ms", args.end_ms),
                      ("--voltage-V", args.voltage_V)):
        check(flag, val)
    if args.workers is not None:
        check("--workers", args.workers, integer=True)
    if args.small_signal:
        return _small_signal_command(args, cfg)
    if args.waveform:
        try:
            wf = read_waveform(args.waveform)
        except WaveformError as exc:
            raise UsageError(str(exc)) from None
    elif args.constant:
        wf = constant_waveform(args.voltage_V, args.end_ms * 1e-3)
    else:
        wf = thesis_waveform(args.voltage_V, args.on_ms * 1e-3, args.end_ms * 1e-3)
    theta = 0.5 if args.scheme == "cn" else 1.0
    magnet = args.magnet or "opener"
    if args.thesis_gaps:
        gaps = list(THESIS_GAPS_MM)
    elif args.gap_mm is None:
        raise UsageError("transient: give --gap-mm G or --thesis-gaps")
    else:
        gaps = [args.gap_mm]
    for g in gaps:
        gap_m(g)
    out = writable_dir(args.out)
    summary = transient_stage(cfg, magnet, gaps, wf, args.dt_us * 1e-6, theta, out,
                              workers=args.workers or os.cpu_count() or 1, table=args.thesis_gaps,
                              progress=not (args.json or args.quiet) and sys.stderr.isatty())
    results = summary["cases"] if "cases" in summary else [summary]
    if emit(summary, args.json):
        for r in results:
            print(f"{magnet} {r['gap_mm']:.2f} mm: peak i {r['peak_current_A']:.3f} A (hybrid "
                  f"{r['hybrid']['relative_to_fea']['peak_current_A']:+.1%}, LPM "
                  f"{r['lpm']['relative_to_fea']['peak_current_A']:+.1%}), peak F {r['peak_force_valve_N']:.1f} N "
                  f"(LPM {r['lpm']['relative_to_fea']['peak_force_valve_N']:+.1%}), eddy loss "
                  f"{r['eddy_loss_J'] * 1e3:.2f} mJ, energy balance {r['energy_balance_error']:.1e}")
    return 0


def _small_signal_command(args: argparse.Namespace, cfg: Config) -> int:
    tcfg = cfg.transient
    gaps = [args.gap_mm] if args.gap_mm is not None else list(tcfg.eddy_gaps_mm)
    biases = list(args.bias_A) if args.bias_A else list(tcfg.eddy_bias_A)
    freq = tcfg.eddy_freq_Hz if args.freq_Hz is None else args.freq_Hz
    for g in gaps:
        gap_m(g)
    for b in biases:
        check("--bias-A", b)
    check("--freq-Hz", freq)
    out = writable_dir(args.out)
    jobs = eddy_map_jobs(cfg, [args.magnet] if args.magnet else ["opener", "closer"], gaps, biases, freq)
    workers = min(args.workers or os.cpu_count() or 1, len(jobs))
    if workers > 1:
        with process_pool(workers) as pool:
            results = list(pool.map(eddy_map_case, jobs))
    else:
        results = [eddy_map_case(j) for j in jobs]
    emap = eddy_map_summary(results, out)
    if emit(emap, args.json):
        print(eddy_map_table(emap), end="")
    return 0
