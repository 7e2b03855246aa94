"""``pipeline.py run --actuator plunger``: the plunger family end to end (docs/plunger.md).

validation against the Modelica library's stationary FEA (P2, its 20 positions) -> eddy-current transient at
1 mm and the eddy branch from it -> pull-in on the plunger's FEA tables against the library's FEA -> the LPM
fits and lookup tables of those tables (``fit --actuator plunger``) -> ``report_plunger.md`` / ``.html``.
The validation runs in a worker process while this process does the transient, the pull-in and the fits;
each stage is cached in ``OUT/.stages.json`` as the hinged run's stages are.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable

import numpy as np

from clapper_control.config import PULLIN_LOAD_KG, PULLIN_TIME_S
from clapper_control.pullin import PullInSettings
from fem.axisym import PLUNGER_TABLE_CURRENTS_A
from fem.sweep import process_pool, stop_pool
from fit.io import plunger_transient_document, transient_file
from fit.reference import plunger_fea_reference
from geometry.plunger import PlungerGeometry
from lpm import strict_json
from lpm.atomic import write_text_atomic

from .common import stderr_line
from .plunger import PLUNGER_CONDUCTIVITY_S_PER_M, fit_plunger_stage
from .pullin import identify_eddy, pullin_stage, read_table, table_file
from .report import markdown_to_html
from .stages import Stages, file_digest, stage_hash
from .validate import plunger_validation_stage
from .versioning import version

__all__ = ["run_plunger", "PLUNGER_RUN_STAGES"]

#: in the order they report (the validation runs ahead in a worker and is collected last)
PLUNGER_RUN_STAGES = ("plunger_transient", "plunger_pullin", "plunger_fit", "plunger_validation")


def _validation_job(job):
    out, rows, order = job
    t0 = time.perf_counter()
    s = plunger_validation_stage(out, np.asarray(rows), order)
    return list(s["files"].values()), {**s, "wall_time_s": round(time.perf_counter() - t0, 2)}, None


def _transient_job(out, geom, quick):
    info = identify_eddy(geom, PLUNGER_CONDUCTIVITY_S_PER_M, size_scale=2.0 if quick else 1.0,
                         t_end_s=2e-3 if quick else 4e-3)
    path = os.path.join(out, transient_file(geom.name))
    doc = plunger_transient_document([info], {"summary": path}, geom.name)
    write_text_atomic(path, strict_json.dumps(doc, indent=1))
    return [path], info, None


def _pullin_job(out, geom, n_gaps):
    settings = PullInSettings(mass_kg=geom.armature_mass_kg + PULLIN_LOAD_KG, t_end_s=PULLIN_TIME_S)
    doc = pullin_stage(out, settings, 1, n_gaps, None, geom)
    return list(doc["files"].values()), {k: doc[k] for k in ("ours", "reference", "relative_difference",
                                                              "energy_J", "current_at_0.1ms_A")}, None


def _fit_job(out, name):
    path = os.path.join(out, table_file(name))
    doc = fit_plunger_stage(read_table(path, name), path, out)
    info = {"selected": doc["selected"], "targets_met": doc["targets_met"],
            "forms": {k: {q: f[q] for q in ("lambda_rel_rms", "lambda_rel_max", "force_rel_rms", "force_rel_max",
                                            "bic")} for k, f in doc["forms"].items()}}
    return [*doc["files"].values(), *doc["lookup"]["files"]], info, None


def _fit_section(f: dict) -> list[str]:
    md = ["## LPM fits of the pull-in's tables (`fit --actuator plunger`)", "",
          "| form | λ RMS | λ max | force RMS | force max | BIC |", "|---|---|---|---|---|---|"]
    for k, v in f["forms"].items():
        md.append(f"| {k}{' (selected)' if k == f['selected'] else ''} | {v['lambda_rel_rms']:.1%} | "
                  f"{v['lambda_rel_max']:.1%} | {v['force_rel_rms']:.1%} | {v['force_rel_max']:.1%} | {v['bic']:.0f} |")
    missed = [k for k, ok in f["targets_met"].items() if not ok]
    return md + ["", "Targets of the selected form (λ RMS ≤ 4 %, max ≤ 10 %, force RMS ≤ 8 %): "
                 + ("met." if not missed else "missed: " + ", ".join(missed) + "."), ""]


def _validation_section(v: dict | None) -> list[str]:
    if v is None:
        return ["## Stationary characteristic against the library's FEA", "",
                "Not run: the config's [plunger] dimensions differ from the library's, whose FEA is the reference.",
                ""]
    md = [f"## Stationary characteristic at 1.2 A against the library's FEA (P{v['element_order']}, "
          f"{v['positions']} positions)", "", "| quantity | largest error | RMS error |", "|---|---|---|"]
    for key, label in (("inductance_H", "static inductance"), ("armature_flux_Wb", "armature flux"),
                       ("force_N", "force")):
        st = v["statistics"][key]
        md.append(f"| {label} | {st['max_abs_error']:.2%} | {st['rms_error']:.2%} |")
    return md + ["", f"Maxwell-stress and virtual-work forces agree within "
                     f"{v['statistics']['force_methods_max_rel_difference']:.1e}.", ""]


def _report(out: str, recs: dict, wall_s: float, geom: PlungerGeometry) -> dict:
    t, p = (recs[k]["info"] for k in ("plunger_transient", "plunger_pullin"))
    v = recs["plunger_validation"]["info"] if "plunger_validation" in recs else None
    md = ["# Plunger actuator: end-to-end run", "",
          f"This run: {wall_s:.1f} s. The reference is the Modelica Standard Library's own FEA of the same actuator "
          "(an independent FEA, not a measurement; fit/data/msl_solenoid_fea.md).", "",
          *_validation_section(v),
          "## Eddy-current transient at 1 mm (12 V step, Crank-Nicolson)", "",
           f"- conductivity {t['conductivity_S_per_m'] / 1e6:g} MS/m; eddy loss {t['eddy_loss_J'] * 1e3:.2f} mJ; "
           f"energy books closed to {t['energy_balance_error']:.1e}",
           f"- eddy branch R_e = {t['R_e_ohm']:.1f} ohm (coil-referred, from the loss)", "",
           f"## Pull-in from 5 mm (12 V, armature + {PULLIN_LOAD_KG:g} kg, P1 tables; no eddy branch: the library's "
           "FEA has none)",
           "",
           "| | this project | library FEA | difference |", "|---|---|---|---|"]
    o, r, d = p["ours"], p["reference"], p["relative_difference"]
    for key, label, scale, unit in (("first_contact_s", "first contact", 1e3, "ms"),
                                    ("peak_current_A", "peak current", 1.0, "A"),
                                    ("current_at_contact_A", "current at contact", 1.0, "A")):
        if o[key] is not None:
            md.append(f"| {label} | {o[key] * scale:.4g} {unit} | {r[key] * scale:.4g} {unit} | {d[key]:+.1%} |")
    figures = (["![validation against the library's FEA](validation_plunger_msl_fea.png)"] if v is not None else [])
    md += ["", *_fit_section(recs["plunger_fit"]["info"]), "## Figures", "", *figures,
           f"![pull-in against the library's FEA](pullin_{geom.name}.png)", "", "## Provenance", "",
           f"- tool: {version()}", f"- geometry: `{strict_json.dumps(dataclasses.asdict(geom))}`"]
    md_path, html_path = (os.path.join(out, f"report_{geom.name}.{ext}") for ext in ("md", "html"))
    write_text_atomic(md_path, "\n".join(md) + "\n")
    write_text_atomic(html_path, markdown_to_html(md, out))
    return {"markdown": md_path, "html": html_path}


def run_plunger(out: str, *, quick: bool = False, workers: int | None = None,
                log: Callable[[str], None] | None = stderr_line, geom: PlungerGeometry | None = None) -> dict:
    """Run the plunger's chain into ``out`` for ``geom`` (default: the library's dimensions).

    ``quick``: P1 and three validation positions (0.25, 1, 5 mm), a coarser transient over 2 ms, pull-in tables
    on 8 gaps (the tests' size).  The validation against the library's FEA runs only for the library's
    dimensions (its FEA is of those); another geometry's report says so.
    """
    t0 = time.perf_counter()
    geom = geom or PlungerGeometry()
    validate = geom == PlungerGeometry()
    order = 1 if quick else 2
    ref = plunger_fea_reference()
    rows = [0, 3, ref["x_m"].size - 1] if quick else list(range(ref["x_m"].size))
    base = stage_hash(dataclasses.asdict(geom), geom.name)
    stages = Stages(out, log=log, plan=PLUNGER_RUN_STAGES)
    workers = workers or os.cpu_count() or 1
    v_inputs = stage_hash(base, rows, order)
    pool = (process_pool(1) if validate and workers > 1 and not stages.is_current("plunger_validation", v_inputs)
            else None)
    try:
        ahead = pool.submit(_validation_job, (out, rows, order)) if pool is not None else None
        n_gaps = 8 if quick else 12
        t_inputs = stage_hash(base, PLUNGER_CONDUCTIVITY_S_PER_M, quick)
        recs = {"plunger_transient": stages.run("plunger_transient", t_inputs,
                                                lambda: _transient_job(out, geom, quick))[0],
                "plunger_pullin": stages.run("plunger_pullin",
                                             stage_hash(base, 1, n_gaps, PLUNGER_TABLE_CURRENTS_A.tolist()),
                                             lambda: _pullin_job(out, geom, n_gaps))[0]}
        table = os.path.join(out, table_file(geom.name))
        recs["plunger_fit"] = stages.run("plunger_fit", stage_hash(file_digest(table)),
                                         lambda: _fit_job(out, geom.name))[0]
        if validate:
            recs["plunger_validation"] = stages.run(
                "plunger_validation", v_inputs,
                lambda: ahead.result() if ahead is not None else _validation_job((out, rows, order)))[0]
    finally:
        if pool is not None:
            stop_pool(pool)
    report = _report(out, recs, time.perf_counter() - t0, geom)
    return {"out": out, "stages": stages.ran, "report": report, "wall_time_s": round(time.perf_counter() - t0, 2)}
