"""The run's report: ``report.md`` and a self-contained ``report.html``, built from the stage records and the config."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import os
from urllib.parse import quote, unquote

from clapper_control.config import SimConfig
from fem.grids import Grid
from fem.tables import software_versions
from geometry.buildability import buildability
from lpm.atomic import write_text_atomic
from lpm.saturable import TABLE_B1

from .config import Config, SimulateSettings, TransientSettings
from .stages import Stages
from .transient import THESIS_MEASURED_TABLE, eddy_map_table, mJ
from .versioning import version as tool_version

__all__ = ["write_report", "markdown_to_html"]


def _figures(out: str, rec_t: dict, rec_v: dict, rec_tr: dict | None = None) -> list:
    """Return the figures of this run: named by the stage records (what the stages wrote), not by the directory.

    ``rec_t``, ``rec_v``, ``rec_tr``: the records of the tables, validate and transient stages.
    """
    written = sorted({os.path.basename(p) for p in rec_t.get("outputs", []) if isinstance(p, str)})
    figs = []
    for m in ("opener", "closer"):
        figs += [(f"{m}: force vs gap (Fig. 7.1/7.3 style)", f"fea_{m}_force_vs_gap.png"),
                 (f"{m}: magnet pull against the spring over the stroke (Fig. 7.4 style)",
                  f"fea_{m}_force_vs_spring.png"),
                 (f"{m}: flux linkage vs current", f"fea_{m}_flux_vs_current.png"),
                 (f"{m}: LPM fit residuals", f"lpm_{m}_residuals.png")]
    figs = [(f"geometry and mesh: {p[5:-4].replace('_', ' at ')}", p) for p in written
            if p.startswith("mesh_") and p.endswith(".png")] + figs
    figs += [(p, p) for p in written if p.startswith("field_") and p.endswith(".png")]
    figs.append(("validation error map (Fig. 7.5 style) on the example dataset",
                 os.path.basename(rec_v["info"]["files"]["error_map"])))
    pulses = sorted(os.path.basename(p) for p in (rec_tr or {}).get("outputs", [])
                    if isinstance(p, str) and os.path.basename(p).startswith("transient_") and p.endswith(".png"))
    figs += [(f"transient FEA against the hybrid and LPM models: {p[10:-4].replace('_', ' at ')}", p) for p in pulses]
    return figs


def _buildability(cfg: Config) -> list:
    """Whether the geometry could be built with the published mechanics and winding (docs/calibration.md)."""
    b = buildability(cfg.actuator)
    fill, fill_b1 = b["copper_fill"], b["copper_fill_table_b1_resistivity"]
    return ["## Could this armature and these coils be built? (geometry/buildability.py)", "",
            f"- armature plate: {b['armature_mass_kg']:.3f} kg, inertia about the pivot "
            f"{b['armature_inertia_kg_m2']:.3g} kg m², {b['inertia_ratio']:.2f} x what Table B.2's identified "
            f"moving mass allows ({b['allowed_inertia_kg_m2']:.3g} kg m²); the plant uses Table B.2's mass, so "
            "mechanics and magnetics describe different armatures by that factor. No uniform plate that carries "
            "Table B.1's saturation flux at 1.6 T and reaches the valve can be below "
            f"{b['least_uniform_plate_inertia_kg_m2']['1.6 T']:.3g} kg m².",
            "- copper fill of a coil side for the published resistance (annealed copper): opener "
            f"{fill['opener']:.2f}, closer {fill['closer']:.2f} (with Table B.1's copper resistivity "
            f"{fill_b1['opener']:.2f} / {fill_b1['closer']:.2f})",
            f"- the opener's outer pole edge {'clears' if b['stem_clearance_m'] >= 0 else 'overlaps'} the valve "
            f"stem's allowance by {abs(b['stem_clearance_m']) * 1e3:.1f} mm", ""]


def _fea_and_fit(recs: dict) -> list:
    md = ["## FEA tables", ""]
    for m, v in recs["tables"]["info"]["magnets"].items():
        md.append(f"- {m}: {v['points']} points ({v['computed']} computed, {v['reused']} reused), "
                  f"unconverged {len(v['unconverged'])}, mesh {v['mesh_nodes'][0]}-{v['mesh_nodes'][1]} nodes, "
                  f"geometry hash `{v['geometry_hash']}`")
    md += ["", "## Saturable LPM fit (control region, gap <= 2 mm) beside Table B.1", "",
           "| magnet | parameter | fitted | std. error | Table B.1 | rel. to B.1 |", "|---|---|---|---|---|---|"]
    for m, v in recs["fit"]["info"]["magnets"].items():
        f = v["fits"]["control_region"]
        for k, val in f["parameters"].items():
            md.append(f"| {m} | {k} | {val:.5g} | {f['standard_errors'][k]:.2g} | {getattr(TABLE_B1[m], k):.5g} | "
                      f"{f['relative_to_published'][k]:+.1%} |")
        r = f["residuals"]
        md.append(f"| {m} | lambda residual | RMS {r['lambda_rms_Wb']:.3g} Wb | max {r['lambda_max_abs_Wb']:.3g} Wb | "
                  f"| RMS rel {r['lambda_rms_relative']:.1%} |")
    md += ["", "## LPM family over the control region (gap <= 2 mm, 0.5-40 A)", "",
           "| magnet | form | lambda rel RMS | lambda rel max | force rel RMS (F > 20 N) | force rel max | AIC | BIC |",
           "|---|---|---|---|---|---|---|---|"]
    for m, v in recs["fit"]["info"]["magnets"].items():
        for name, f in v.get("forms", {}).items():
            mark = " (selected)" if name == v.get("selected") else ""
            md.append(f"| {m} | {name}{mark} | {f['lambda_rel_rms']:.1%} | {f['lambda_rel_max']:.1%} | "
                      f"{f['force_rel_rms']:.1%} | {f['force_rel_max']:.1%} | {f['aic']:.0f} | {f['bic']:.0f} |")
    g = recs["fit"]["info"]["gas_f1"]
    md += ["", f"Gas f1 refit: c1 = {g['c1']:.4g}, c2 = {g['c2_per_m']:.4g} 1/m, c3 = {g['c3_per_m2']:.4g} 1/m^2 "
           f"(Table B.2: 0.997, 31.875, -11437.5); f1(4 mm) = {g['f1_at_4mm']:.3f} "
           f"(Table B.2's: {g['table_B2']['f1_at_4mm']:.3f}). {g['note']}", "",
           "## Validation on the example dataset (published LPM on the Table 6.1 grid, NOT measurements)", "",
           "| magnet | model | region | n | RMS [N] | max [N] | RMS rel | max rel |",
           "|---|---|---|---|---|---|---|---|"]
    info = recs["validate"]["info"]
    # per magnet (a stage record of an older run has the overall statistics only)
    for mag, stats in info.get("statistics_by_magnet", {"both": info["statistics"]}).items():
        for w, st in stats.items():
            for region, b in st.items():
                if b["n"]:
                    md.append(f"| {mag} | {w.upper()} | {region} | {b['n']} | {b['rms_abs_N']:.1f} | "
                              f"{b['max_abs_N']:.1f} | {b['rms_rel']:.3f} | {b['max_rel']:.3f} |")
    return md


def _sensors_line() -> str:
    """Describe the sensors the controller figures are with (the defaults: a real Hall sensor and integrator)."""
    c = SimConfig()
    return (f"Sensors: Hall current noise {c.current_noise_A:g} A, flux-integrator noise {c.flux_noise_Wb:g} Wb and "
            f"drift {c.flux_drift_Wb_per_s:g} Wb/s, {c.adc_bits}-bit ADCs over +-{c.current_range_A:g} A and "
            f"+-{c.flux_range_Wb:g} Wb (the defaults; `simulate --noise-free` is the noise-free reference).")


def _stats_row(name, s):
    iv, t98, tc = s["impact_velocity_m_per_s"], s["transition_98_s"], s["transition_command_s"]

    def f(d: dict, k: str, scale: float = 1.0, fmt: str = ".3f"):
        return "-" if d[k] is None else format(d[k] * scale, fmt)

    return (f"| {name} | {s['landed_fraction']:.1%} | {f(iv, 'mean')} | {f(iv, 'std')} | {f(iv, 'max')} | "
            f"{f(tc, 'mean', 1e3, '.2f')} | {f(t98, 'mean', 1e3, '.2f')} / {f(t98, 'max', 1e3, '.2f')} | "
            f"{f(s['energy_J'], 'mean')} | {f(s['peak_current_A'], 'max', 1, '.1f')} |")


def _downstream(out, recs, figs, tcfg, scfg) -> list:
    """Report sections of the transient check and the controller simulation."""
    md = ["", f"## Transient eddy-current FEA vs hybrid and LPM ({tcfg.magnet}, {tcfg.voltage_V:g} V for "
              f"{tcfg.on_ms:g} ms with reversal)", "",
          "Models against this project's transient FEA (relative to the FEA):", "",
          "| gap mm | FEA peak i A | hybrid | LPM | FEA peak F N | LPM | eddy loss mJ | hysteresis mJ "
          "| energy balance |",
          "|---|---|---|---|---|---|---|---|---|"]
    for c in recs["transient"]["info"]["cases"]:
        md.append(f"| {c['gap_mm']:.2f} | {c['peak_current_A']:.3f} | {c['hybrid']['peak_current_A']:+.1%} | "
                  f"{c['lpm']['peak_current_A']:+.1%} | {c['peak_force_valve_N']:.1f} | "
                  f"{c['lpm']['peak_force_valve_N']:+.1%} | {c['eddy_loss_J'] * 1e3:.2f} | "
                  f"{mJ(c.get('hysteresis_J'))} | {c['energy_balance_error']:.1e} |")
    emap = recs["transient"]["info"].get("eddy_map")
    if emap:
        md += ["", "### The eddy branch from a small sine (both magnets)", "", eddy_map_table(emap).rstrip()]
    md += ["", *THESIS_MEASURED_TABLE,
           "", f"## Controller simulation ({scfg.controller} landing, observer, energy feedforward, {scfg.sensing} "
               f"sensing, {scfg.supply_V:g} V)",
           "", _sensors_line(), "",
           f"EVO gauge pressure {scfg.evo_bar} bar, {scfg.cycles} cycles, seed {scfg.seed}. Thesis testbench "
               "(Sec. 7.4): mean impact < 0.1 m/s, sigma 0.06 m/s over 200 cycles, worst 0.17 m/s (alternating "
               "1/5 bar); command-to-impact 4.1-6.2 ms; 98 %-98 % 3.0-4.5 ms; energy not reported.", "",
           "| plant / magnet | landed | impact mean m/s | std | max | command-impact ms | 98-98 mean / max ms "
           "| energy J | peak i A |", "|---|---|---|---|---|---|---|---|---|"]
    for k in ("simulate_identified", "simulate_published"):
        rec = recs[k]
        # the plant's description names its directory: this run's, which the report travels with
        model = rec["info"]["model"].replace(os.path.abspath(out), "this run's directory").replace(out, "this run's "
                                                                                                      "directory")
        md.append(f"| **{model}** | | | | | | | | |")
        for m, s in rec["info"]["summary"].items():
            md.append(_stats_row(m, s))
        for name, key in (("traces", "traces"), ("phase plane", "phase_plane"), ("impact histograms", "histograms")):
            p = rec["info"]["files"].get(key)
            if p and os.path.exists(p):
                figs.append((f"{k.replace('_', ' ')}: {name}", os.path.relpath(p, out)))
    md += ["", "Energy per cycle (both strokes with their holds; hysteresis: the iron's loops estimated from the "
               "peak flux of each pulse, outside the plant's energy balance):", "",
           "| plant | drawn J | returned J | copper J | eddy mJ | hysteresis mJ | work on the armature J |",
           "|---|---|---|---|---|---|---|"]
    for k in ("simulate_identified", "simulate_published"):
        e = recs[k]["info"].get("energy_per_cycle_J")
        if e:
            md.append(f"| {k.replace('simulate_', '')} | {e['supply_J']:.3f} | {e['returned_J']:.3f} | "
                      f"{e['copper_J']:.3f} | {e['eddy_J'] * 1e3:.2f} | {mJ(e.get('hysteresis_J'))} | "
                      f"{e['work_on_armature_J']:.3f} |")
    md += ["", "## Sec. 5.4.6 landing-law comparison (published model, full state, no gas)", "",
           "| supply | case | controller | impact velocity m/s | thesis |", "|---|---|---|---|---|"]
    for r in recs["comparison"]["info"]["rows"]:
        iv = f"{r['impact_velocity_m_per_s']:.3f}" if r["landed"] else f"no landing ({r['stall_gap_mm']:.2f} mm short)"
        md.append(f"| {r['supply_V']:g} V | {r['case']} | {r['controller']} | {iv} | {r['thesis']} |")
    return md


def _export_section(out: str, rec: dict | None) -> list:
    """Report lines of the export stage: what it wrote and how the exported plant replays recorded strokes."""
    if not rec:
        return []
    info = rec["info"]
    md = ["", "## The identified model for other tools (`export`)", ""]
    for kind, paths in info["files"].items():
        paths = paths if isinstance(paths, list) else [paths]
        md.append(f"- {kind}: " + ", ".join(f"`{os.path.relpath(p, out)}`" for p in paths))
    if "fmu_skipped" in info:
        md.append(f"- FMU not written: {info['fmu_skipped']}")
    if "fmu" in info:
        f = info["fmu"]
        md.append(f"- FMU: FMI 2.0 co-simulation, {f['fmu_bytes'] / 1e6:.1f} MB, compiled in {f['compile_s']:.1f} s; "
                  f"internal step {f['internal_step_s'] * 1e6:g} us")
    c = info.get("checks", {})
    rows = [(name, c[key]) for name, key in (("FMU (fmpy)", "fmu_vs_plant"),
                                             ("FMU, inputs held over the communication step",
                                              "fmu_vs_plant_at_communication_step"),
                                             ("python-control system", "python_control_vs_plant")) if key in c]
    if rows:
        valid = c.get("fmpy_validate_fmu")
        md += ["", "Replay of two recorded closed-loop cycles (EVO " + " and ".join(f"{p:g}" for p in
                                                                              c["recorded"]["evo_bar"])
               + " bar) against the project's plant; fmpy's validation of the FMU: "
               + ("no problems" if valid == [] else str(valid)), "",
               "| replayed through | x | v | i opener | i closer | largest impact difference |",
               "|---|---|---|---|---|---|"]
        for name, a in rows:
            d = a["max_difference_over_range"]
            imp = a["impact_relative_difference"]
            md.append(f"| {name} | {d['x_m']:.1e} | {d['v_m_per_s']:.1e} | {d['i_opener_A']:.1e} | "
                      f"{d['i_closer_A']:.1e} | {max(imp) if imp else float('nan'):.1e} |")
        md += ["", "(largest difference over each signal's range)"]
    return md


#: The report's stylesheet: readable type, tables with rules, figures at the page's width.
STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, Helvetica, Arial, sans-serif; max-width: 60rem;
       margin: 2rem auto; padding: 0 1rem; line-height: 1.45; color: #1b1f24; }
h1, h2, h3 { line-height: 1.2; } h2 { border-bottom: 1px solid #d0d7de; padding-bottom: .2rem; margin-top: 2rem; }
table { border-collapse: collapse; margin: .8rem 0; font-size: .9rem; }
th, td { border: 1px solid #d0d7de; padding: .25rem .5rem; text-align: right; }
th { background: #f6f8fa; } td:first-child, th:first-child { text-align: left; }
code { font-family: ui-monospace, Menlo, Consolas, monospace; font-size: .85em; background: #f6f8fa;
       padding: .05rem .25rem; border-radius: 3px; word-break: break-all; }
figure { margin: 1rem 0; } figure img { max-width: 100%; } figcaption { font-size: .9rem; color: #57606a; }
"""


def _figure_html(line: str, out: str) -> str:
    """One ``![caption](file)`` line as an embedded figure: only a plain file inside this run's directory."""
    cap, fn = line[2:].rsplit("](", 1)
    fn = unquote(fn[:-1] if fn.endswith(")") else fn)
    path = os.path.join(out, fn)
    inside = os.path.realpath(path).startswith(os.path.realpath(out) + os.sep)
    if os.path.islink(path) or not inside or not os.path.isfile(path):
        # only this run's own files are embedded: never a link, never a file outside the directory
        return f"<p>[figure {html.escape(fn)} not embedded: not a file of this run's directory]</p>"
    with open(path, "rb") as fh:
        b64 = base64.b64encode(fh.read()).decode()
    return (f'<figure><img src="data:image/png;base64,{b64}" alt="{html.escape(cap)}"><figcaption>'
            f"{html.escape(cap)}</figcaption></figure>")


def markdown_to_html(md: list, out: str) -> str:
    """Render the report's markdown lines as self-contained HTML (Python-Markdown; figures embedded as base64).

    Raw HTML in the text is escaped (the report's text quotes file names and settings, never markup), and
    a figure line is embedded by :func:`_figure_html`, so nothing outside the run's directory gets in.
    """
    import markdown

    conv = markdown.Markdown(extensions=["tables"], output_format="html")
    body, chunk = [], []

    def flush():
        if chunk:
            body.append(conv.reset().convert(html.escape("\n".join(chunk), quote=False)))
            chunk.clear()

    for line in md:
        if line.startswith("!["):
            flush()
            body.append(_figure_html(line, out))
        else:
            chunk.append(line)
    flush()
    return ("<!doctype html><html><head><meta charset='utf-8'><title>clapper-valve report</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def _file_index(out: str, recs: dict) -> list:
    """Markdown lines: every file the stage records name inside ``out``, with its size."""
    names = set()

    def walk(v):
        if isinstance(v, dict):
            for x in v.values():
                walk(x)
        elif isinstance(v, (list, tuple)):
            for x in v:
                walk(x)
        elif isinstance(v, str) and v and os.path.isfile(v):
            rel = os.path.relpath(os.path.realpath(v), os.path.realpath(out))
            if not rel.startswith(os.pardir) and not os.path.islink(v):
                names.add(rel)

    walk(recs)
    rows = [f"| `{n}` | {os.path.getsize(os.path.join(out, n)) / 1e3:.1f} |" for n in sorted(names)]
    return ["| file | kB |", "|---|---|", *rows] if rows else ["(no files recorded)"]


def write_report(out: str, cfg: Config, grid: Grid, stages: Stages, recs: dict, tcfg: TransientSettings,
                 scfg: SimulateSettings, wall_s: float) -> dict:
    """Write report.md and report.html from the run's stage records; returns their paths."""
    figs = _figures(out, recs["tables"], recs["validate"], recs.get("transient"))
    times = ", ".join(f"{k} {v.get('wall_time_s', 0)} s" for k, v in stages.done.items())
    md = ["# Hinged actuator: end-to-end run", "",
          f"Grid: **{grid.name}** ({len(grid.gap_mm)} gaps x {len(grid.mmf_At)} MMFs per magnet). "
          f"This run: {wall_s:.1f} s; stages " + ", ".join(f"{k} {v}" for k, v in stages.ran.items())
          + f" (wall time when each last ran: {times}).", ""]
    md += _buildability(cfg)
    md += _fea_and_fit(recs)
    md += _downstream(out, recs, figs, tcfg, scfg)
    md += _export_section(out, recs.get("export"))
    md += ["", "## Figures", ""]
    # the file names URL-quoted, as Markdown wants them: a name with brackets or spaces stays one link
    md += [f"![{cap}]({quote(fn)})" for cap, fn in figs if os.path.exists(os.path.join(out, fn))]
    md += ["", "## Files of this run", "", *_file_index(out, recs)]
    md += ["", "## Provenance", "", f"- tool: {tool_version()}", f"- software: `{json.dumps(software_versions())}`",
           f"- solver: `{json.dumps(dataclasses.asdict(cfg.solver))}`", f"- stage wall times: {times}"]
    md_path = os.path.join(out, "report.md")
    write_text_atomic(md_path, "\n".join(md) + "\n")
    html_path = os.path.join(out, "report.html")
    write_text_atomic(html_path, markdown_to_html(md, out))
    return {"markdown": md_path, "html": html_path}
