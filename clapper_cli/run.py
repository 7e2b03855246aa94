"""``pipeline.py run``: the main job, composed of the stage functions with values passed in memory.

geometry -> meshes -> FEA tables -> fits and lookup tables -> validation -> transient check ->
controller simulations on the identified and the published model -> Sec. 5.4.6 comparison -> export of the
identified model (FMU, Simscape, Modelica) -> report.
Each stage records the hash of its inputs (:class:`~clapper_cli.stages.Stages`) and is skipped when they are
unchanged and its outputs exist — then its value is read back from its files; a failing stage stops
the run and leaves the earlier stages' results in place.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable

from clapper_control.config import SimConfig
from clapper_control.fmu import CompilerError
from fem.cache import materials_digest
from fem.driver import materials_for
from fem.grids import GRIDS
from fem.io import read_tables
from fem.sweep import process_pool, stop_pool
from fit.csvio import read_force_csv
from fit.identify import fea_table
from fit.io import load_identified, read_gas_shape, read_lookup, write_transient_summary
from fit.model import IdentifiedModel, eddy_resistance_of, hysteresis_of, identified_magnet
from fit.validate import example_path
from geometry import as_dict
from lpm import strict_json
from lpm.circuit import thesis_waveform
from lpm.published import MAGNETS

from .common import connect, refuse_hinged_options, stderr_line, writable_dir
from .config import Config, family_geometry, load_config
from .errors import UsageError
from .export import FORMATS, export_stage
from .fit import fit_stage
from .ranges import check
from .report import write_report
from .run_plunger import run_plunger
from .simulate import comparison_stage, simulate_stage
from .stages import Stages, file_digest, stage_hash
from .tables import make_tables
from .transient import (
    IRON_LOSS_CURRENTS_A,
    eddy_map_case,
    eddy_map_jobs,
    eddy_map_summary,
    iron_loss_case,
    transient_case,
    transient_jobs,
    transient_summary,
)
from .validate import validate_stage

__all__ = ["command", "run_all"]


def _tables(cfg, grid, out, mats, stages, workers, client, scheduler, quick, pool, quiet):
    inputs = stage_hash({m: as_dict(cfg.actuator.magnet(m)) for m in MAGNETS}, as_dict(cfg.actuator.mesh),
                        dataclasses.asdict(cfg.solver), {m: materials_digest(mats[m]) for m in MAGNETS},
                        dataclasses.asdict(grid))

    def compute():
        summary, datasets = make_tables(cfg, grid, out, mats, workers=workers, client=client, scheduler=scheduler,
                                        quiet=quiet,
                                        field_points=[(0.5, 500.0)] if quick else [(0.49, 1000.0), (1.98, 1000.0)],
                                        pool=pool)
        if any(v["unconverged"] or v["failed"] for v in summary["magnets"].values()):
            raise UsageError("stage tables: some points did not converge (see the table's 'converged')")
        return _paths([v["files"] for v in summary["magnets"].values()]), summary, datasets

    rec, datasets = stages.run("tables", inputs, compute,
                               lambda: {m: read_tables(os.path.join(out, f"fea_{m}.nc")) for m in MAGNETS})
    return inputs, rec, {m: fea_table(ds) for m, ds in datasets.items()}, datasets


def _paths(files) -> list[str]:
    """Every path in ``files`` (a path, or lists and dicts of them, nested)."""
    if isinstance(files, str):
        return [files]
    items = files.values() if isinstance(files, dict) else files
    return [p for f in items for p in _paths(f)]


def _fit(out, stages, datasets):
    fea_files = [os.path.join(out, f"fea_{m}.nc") for m in MAGNETS]

    def compute():
        summary, idents, _, gas = fit_stage(datasets, out)
        files = _paths([v["lookup"]["files"] for v in summary["magnets"].values()])
        value = ({m: (idents[m].controller_params, idents[m].lookup) for m in MAGNETS},
                 (gas["c1"], gas["c2_per_m"], gas["c3_per_m2"]))
        return files + [os.path.join(out, "gas_f1.json")], summary, value

    def load():
        return ({m: (load_identified(out, m)[0], read_lookup(os.path.join(out, f"lookup_{m}.nc"))) for m in MAGNETS},
                read_gas_shape(os.path.join(out, "gas_f1.json")))

    return stages.run("fit", stage_hash([file_digest(f) for f in fea_files]), compute, load)


def _validate(cfg, out, stages, tables):
    files = [os.path.join(out, f) for f in [f"fea_{m}.nc" for m in MAGNETS] + [f"lpm_{m}.json" for m in MAGNETS]]
    inputs = stage_hash([file_digest(f) for f in files + [example_path()]])

    def compute():
        pts = read_force_csv(example_path(), None, {m: cfg.actuator.magnet(m).turns for m in MAGNETS})
        name = os.path.splitext(os.path.basename(example_path()))[0]
        lpm = {m: load_identified(out, m) for m in MAGNETS}
        summary = {"measured": example_path(), **validate_stage(cfg, pts, name, out, tables=tables, lpm=lpm)}
        return list(summary["files"].values()), summary, None

    rec, _ = stages.run("validate", inputs, compute)
    return rec


def _transient_config(cfg, quick):
    tcfg = cfg.transient
    if quick:
        tcfg = dataclasses.replace(tcfg, gaps_mm=tcfg.gaps_mm[:1], dt_us=max(tcfg.dt_us, 20.0),
                                   eddy_gaps_mm=(0.5,), eddy_bias_A=(3.0,))
    return tcfg


def _simulate_settings(cfg, quick):
    s = cfg.simulate
    if quick:
        s = dataclasses.replace(s, cycles=min(s.cycles, 10))
    return s, SimConfig(supply_V=s.supply_V, controller=s.controller, sensing=s.sensing, seed=s.seed)


def _submit_ahead(cfg, out, stages, fea_inputs, quick, tasks) -> dict:
    """Start the stages that need no fit: the transient cases, the published-model simulation, Sec. 5.4.6.

    They run in the pool while this process fits and validates; stages that are current are not started.
    """
    tcfg = _transient_config(cfg, quick)
    s, sim = _simulate_settings(cfg, quick)
    ahead = {}
    if not stages.is_current("transient", _transient_inputs(fea_inputs, tcfg)):
        wf = thesis_waveform(tcfg.voltage_V, tcfg.on_ms * 1e-3, tcfg.end_ms * 1e-3)
        jobs = transient_jobs(cfg, tcfg.magnet, list(tcfg.gaps_mm), wf, tcfg.dt_us * 1e-6,
                              0.5 if tcfg.scheme == "cn" else 1.0, out)
        ahead["transient"] = [tasks.submit(transient_case, j) for j in jobs]
        ahead["eddy_map"] = [tasks.submit(eddy_map_case, j) for j in
                             eddy_map_jobs(cfg, MAGNETS, tcfg.eddy_gaps_mm, tcfg.eddy_bias_A, tcfg.eddy_freq_Hz)]
        ahead["iron_loss"] = [tasks.submit(iron_loss_case, (cfg, m, min(tcfg.eddy_gaps_mm), IRON_LOSS_CURRENTS_A))
                              for m in MAGNETS]
    if not stages.is_current("simulate_published", _published_inputs(s)):
        job = (sim, s.cycles, s.evo_bar, os.path.join(out, "simulate_published"), None, False)
        ahead["simulate_published"] = tasks.submit(_simulate_job, job)
    if not stages.is_current("thesis_comparison", _COMPARISON_INPUTS):
        ahead["thesis_comparison"] = tasks.submit(_comparison_job, out)
    return ahead


def _transient_inputs(fea_inputs, tcfg):
    return stage_hash(fea_inputs, dataclasses.asdict(tcfg))


def _published_inputs(s):
    return stage_hash("table_B1", dataclasses.asdict(s))


_COMPARISON_INPUTS = stage_hash("table_B1", "5.4.6")


def _transient(cfg, out, stages, fea_inputs, quick, ahead):
    tcfg = _transient_config(cfg, quick)
    path = os.path.join(out, "transient_summary.json")

    def compute():
        s = transient_summary([f.result() for f in ahead["transient"]], tcfg.magnet, out)
        cases = s["cases"] if "cases" in s else [s]
        info = {"magnet": tcfg.magnet, "cases": [
            {k: c[k] for k in ("gap_mm", "peak_current_A", "peak_force_valve_N", "eddy_loss_J",
                               "energy_balance_error", "hysteresis_J")} | {
                "hybrid": c["hybrid"]["relative_to_fea"], "lpm": c["lpm"]["relative_to_fea"],
                "R_e_from_loss_ohm": c["eddy_lpm"]["R_e_from_loss_ohm"], "R_e_trace_ohm": c["eddy_lpm"]["R_e_ohm"],
                "R_e_trace_note": c["eddy_lpm"]["identification_note"]} for c in cases]}
        info["eddy_map"] = eddy_map_summary([f.result() for f in ahead["eddy_map"]], out)
        info["iron_loss"] = {r["magnet"]: r for r in (f.result() for f in ahead["iron_loss"]) if r["lambda_Wb"]}
        write_transient_summary(path, info)
        return ([path] + ([s["table"]] if "table" in s else [])
                + [c["files"][k] for c in cases for k in ("netcdf", "png")]
                + [os.path.join(out, f) for f in ("eddy_map.nc", "eddy_map.md")]), info, None

    rec, _ = stages.run("transient", _transient_inputs(fea_inputs, tcfg), compute)
    return rec, tcfg


#: The identified model's files (what the stages after it depend on).
MODEL_FILES = ("lookup_opener.nc", "lookup_closer.nc", "lpm_opener.json", "lpm_closer.json", "gas_f1.json",
               "transient_summary.json")


def _simulate_job(job):
    """One simulation stage's work (in a worker process when run has one; a progress bar only in this one)."""
    sim, cycles, evo_bar, sub, model, progress = job
    doc = simulate_stage(sim, cycles, evo_bar, writable_dir(sub), model=model, progress=progress)
    return list(doc["files"].values()), {"summary": doc["summary"], "model": doc["config"]["model"],
                                         "wall_time_s": doc["config"]["wall_time_s"], "files": doc["files"],
                                         "energy_per_cycle_J": doc["energy_per_cycle_J"]}, None


def _comparison_job(out):
    res = comparison_stage(out)
    return [res["files"]["table"]], {"rows": res["rows"]}, None


def _simulations(cfg, out, stages, model, quick, ahead, quiet):
    s, sim = _simulate_settings(cfg, quick)
    model_files = [os.path.join(out, f) for f in MODEL_FILES]
    identified = stage_hash([file_digest(f) for f in model_files], dataclasses.asdict(s))
    job = (sim, s.cycles, s.evo_bar, os.path.join(out, "simulate_identified"), model, not quiet)
    recs = {"simulate_identified": stages.run("simulate_identified", identified, lambda: _simulate_job(job))[0]}
    recs["simulate_published"] = stages.run("simulate_published", _published_inputs(s),
                                            lambda: ahead["simulate_published"].result())[0]
    recs["comparison"] = stages.run("thesis_comparison", _COMPARISON_INPUTS,
                                    lambda: ahead["thesis_comparison"].result())[0]
    return recs, s


def _export(out, stages, model):
    """Export the identified model for other tools into ``out/export`` (without a C compiler: no FMU)."""
    model_files = [os.path.join(out, f) for f in MODEL_FILES]

    def compute():
        sub = writable_dir(os.path.join(out, "export"))
        try:
            s = export_stage(model, sub)
        except CompilerError as exc:
            s = export_stage(model, sub, tuple(f for f in FORMATS if f != "fmu"))
            s["fmu_skipped"] = str(exc)
        return _paths(s["files"]), s, None

    return stages.run("export", stage_hash([file_digest(f) for f in model_files], "export"), compute)[0]


class _Deferred:
    """The executor of a run without worker processes: a task runs when its result is asked for."""

    class _Task:
        def __init__(self, fn: Callable, args: tuple):
            self.fn, self.args, self.done = fn, args, None

        def result(self):
            if self.done is None:
                self.done = (self.fn(*self.args),)
            return self.done[0]

    def submit(self, fn: Callable, *args):
        return self._Task(fn, args)


#: The stages of ``run`` in the order they report.
RUN_STAGES = ("tables", "fit", "validate", "transient", "simulate_identified", "simulate_published",
              "thesis_comparison", "export")
#: what each stage does, said on the line that starts it
RUN_STAGE_ABOUT = {
    "tables": "static FEA of both magnets over the air-gap x MMF grid",
    "fit": "LPM forms, lookup tables and C headers from the tables",
    "validate": "the example force data against the tables and the LPM",
    "transient": "eddy-current FEA: the pulse at the thesis gaps, the small-signal eddy map, the iron loss",
    "simulate_identified": "closed-loop cycles on the identified model",
    "simulate_published": "closed-loop cycles on the published Table B.1 model",
    "thesis_comparison": "the landing laws of Sec. 5.4.6 beside the thesis",
    "export": "FMU, Simscape, Modelica and python-control files of the identified model",
}


def run_all(cfg: Config, out: str, *, quick: bool = False, workers: int | None = None,
            scheduler: str | None = None, log: Callable[[str], None] | None = stderr_line,
            verbose: bool = False) -> dict:
    """Run the whole main job into ``out``; return the run's summary (stages, report files, wall time).

    ``log`` gets a line as each stage starts and ends (default: stderr; None: silent, and no progress bar).
    """
    t_start = time.perf_counter()
    grid = GRIDS["quick" if quick else "thesis"]
    mats = {m: materials_for(cfg.actuator.magnet(m), cfg.materials_dir) for m in MAGNETS}
    workers = workers or os.cpu_count() or 1
    client = connect(scheduler, verbose=verbose) if scheduler else None
    stages = Stages(out, log=log, plan=RUN_STAGES, about=RUN_STAGE_ABOUT)
    # one pool of worker processes for the whole run: the tables' points, then the transient cases and the
    # published-model simulation, which need no fit and run there while this process fits and validates
    pool = process_pool(workers) if workers > 1 else None
    quiet = log is None or not sys.stderr.isatty()  # progress bars on a terminal only, and not with --quiet
    try:
        try:
            fea_inputs, rec_t, tables, datasets = _tables(cfg, grid, out, mats, stages, workers, client, scheduler,
                                                          quick, pool, quiet)
        finally:
            if client is not None:
                client.close()
        ahead = _submit_ahead(cfg, out, stages, fea_inputs, quick, pool or _Deferred())
        rec_f, (fitted, f1) = _fit(out, stages, datasets)
        rec_v = _validate(cfg, out, stages, tables)
        rec_tr, tcfg = _transient(cfg, out, stages, fea_inputs, quick, ahead)
        model = IdentifiedModel(*(identified_magnet(*fitted[m], tables[m]) for m in MAGNETS), f1=f1,
                                eddy_R_ohm=eddy_resistance_of(rec_tr["info"]), source=out,
                                hysteresis=hysteresis_of(rec_tr["info"]))
        sims, scfg = _simulations(cfg, out, stages, model, quick, ahead, quiet)
        sims["export"] = _export(out, stages, model)
    finally:
        if pool is not None:
            stop_pool(pool)  # every task's result has been collected, unless a stage failed or Ctrl-C came
    report = write_report(out, cfg, grid, stages, {"tables": rec_t, "fit": rec_f, "validate": rec_v,
                                                   "transient": rec_tr, **sims}, tcfg, scfg,
                          time.perf_counter() - t_start)
    return {"out": out, "stages": stages.ran, "report": report, "wall_time_s": round(time.perf_counter() - t_start, 2)}


def command(args: argparse.Namespace) -> int:
    """Run ``run``."""
    if args.workers is not None:
        check("--workers", args.workers, integer=True)
    cfg = load_config(args.config)
    geom = family_geometry(args, cfg)
    if geom is not None:
        refuse_hinged_options(args, "run", "scheduler", family=geom.name)
        summary = run_plunger(writable_dir(args.out), quick=args.quick, workers=args.workers,
                              log=None if args.quiet else stderr_line, geom=geom)
    else:
        out = writable_dir(args.out)
        summary = run_all(cfg, out, quick=args.quick, workers=args.workers, scheduler=args.scheduler,
                          log=None if args.quiet else stderr_line, verbose=args.verbose)
    if args.json:
        print(strict_json.dumps(summary, indent=1))
    else:
        print(" ".join(f"{k}: {v};" for k, v in summary["stages"].items()) + f" wrote {summary['report']['markdown']} "
              f"and {summary['report']['html']} in {summary['wall_time_s']:.1f} s")
    return 0
