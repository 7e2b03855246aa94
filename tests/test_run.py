"""The end-to-end run: artefacts, consistency with the stage commands, stage caching."""

import importlib.util
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import pipeline
from clapper_cli import export as export_cli
from fem.grids import GRIDS


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    rc = pipeline.main(["run", "--quick", "--out", str(out), "--workers", "2"])
    assert rc == 0
    return out


def test_run_quick_writes_every_artefact(quick_run):
    for m in ("opener", "closer"):
        for f in (f"fea_{m}.nc", f"fea_{m}.csv", f"lpm_{m}.json", f"lookup_{m}.nc", f"fluxdat_{m}.h",
                  f"fea_{m}_force_vs_gap.png", f"lpm_{m}_residuals.png", f"mesh_{m}_0.5mm.png"):
            assert (quick_run / f).exists(), f
    assert (quick_run / "report.md").exists() and (quick_run / "report.html").exists()
    html = (quick_run / "report.html").read_text()
    assert "data:image/png;base64," in html and "<table" in html
    import html5lib  # a browser's parser, strict: the first parse error raises

    html5lib.HTMLParser(strict=True).parse(html)
    md = (quick_run / "report.md").read_text()
    for fig in ("transient_opener_0.50mm.png", "fea_opener_force_vs_spring.png", "simulate_traces.png"):
        assert f"{fig})" in md, fig  # every stage's figures are in the report
    assert "Table B.1" in md and "NOT measurements" in md and "Not built yet" not in md
    assert "Transient eddy-current FEA" in md and "Controller simulation" in md and "Sec. 5.4.6" in md
    assert "geometry and mesh" in md
    for f in ("transient_summary.json", "simulate_thesis_comparison.md", "eddy_map.nc", "eddy_map.md"):
        assert (quick_run / f).exists(), f
    # both magnets' eddy branches reach the identified plant, from the small-signal map
    emap = json.loads((quick_run / "transient_summary.json").read_text())["eddy_map"]
    plant = json.loads((quick_run / "simulate_identified" / "simulate.json").read_text())["config"]
    assert plant["eddy_current_lpm_R_ohm"] == {m: emap[m]["R_e_plant_ohm"] for m in ("opener", "closer")}
    assert "The eddy branch from a small sine" in md and "Could this armature and these coils be built" in md
    for tag in ("identified", "published"):
        for f in ("simulate.json", "simulate_traces.png", "simulate_phase_plane.png",
                  "simulate_impact_histograms.png"):
            assert (quick_run / f"simulate_{tag}" / f).exists(), (tag, f)
        doc = json.loads((quick_run / f"simulate_{tag}" / "simulate.json").read_text())
        assert len(doc["cycles"]) == 10


def test_run_artefacts_match_the_stage_commands(quick_run, tmp_path, capsys):
    rc = pipeline.main(["fit", "--tables", str(quick_run), "--out", str(tmp_path), "--json"])
    capsys.readouterr()
    assert rc == 0
    for m in ("opener", "closer"):
        a = json.loads((quick_run / f"lpm_{m}.json").read_text())
        b = json.loads((tmp_path / f"lpm_{m}.json").read_text())
        assert a["fits"] == b["fits"]
    rc = pipeline.main(["simulate", "--model", str(quick_run), "--cycles", "10", "--out", str(tmp_path), "--json"])
    doc = json.loads(capsys.readouterr().out)
    staged = json.loads((quick_run / "simulate_identified" / "simulate.json").read_text())
    assert rc == 0 and doc["summary"] == staged["summary"]  # seeded: the stage is the command


def test_second_run_reuses_every_stage_and_a_geometry_edit_reruns_from_the_tables(quick_run, tmp_path, capsys):
    # in one process (--workers 1: every stage in order, nothing ahead in a pool), after the fixture's pool run
    capsys.readouterr()
    rc = pipeline.main(["run", "--quick", "--out", str(quick_run), "--json", "--workers", "1"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(s["stages"].values()) == {"cached"}  # its speed is benchmarks/bench_run.py's business
    cfg = tmp_path / "edit.toml"
    cfg.write_text("[opener]\npole_width_m = 11.8e-3\n")
    rc = pipeline.main(["run", "--quick", "--config", str(cfg), "--out", str(quick_run), "--json", "--workers", "1"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["stages"] == {"tables": "ran", "fit": "ran", "validate": "ran", "transient": "ran",
                                       "simulate_identified": "ran", "simulate_published": "cached",
                                       "thesis_comparison": "cached", "export": "ran"}
    stages = json.loads((quick_run / ".stages.json").read_text())
    t = stages["tables"]["info"]["magnets"]
    quick = GRIDS["quick"]
    n_points = len(quick.gap_mm) * len(quick.mmf_At)
    assert t["opener"]["computed"] == n_points and t["closer"]["computed"] == 0  # only the edited magnet re-solved


@pytest.mark.parametrize("text, word", [("[simulate]\ncycles = 0\n", "simulate.cycles"),
                                        ("[simulate]\nfoo = 1\n", "simulate.foo"),
                                        ("[transient]\nscheme = \"rk4\"\n", "transient.scheme"),
                                        ("[simulate]\nevo_bar = \"lots\"\n", "simulate.evo_bar"),
                                        ("[simulate]\nsupply_V = \"high\"\n", "simulate.supply_V")])
def test_run_config_bad_downstream_keys_are_one_line_exit_2(tmp_path, capsys, text, word):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    rc = pipeline.main(["run", "--quick", "--config", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and err.count("\n") == 1
    assert not (tmp_path / "o" / "report.md").exists()


def test_run_with_an_unwritable_output_is_one_line_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc = pipeline.main(["run", "--quick", "--out", str(blocker / "sub")])
    err = capsys.readouterr().err
    assert rc == 2 and "--out" in err and err.count("\n") == 1


def test_ctrl_c_in_the_tables_stage_is_one_line_exit_130(tmp_path, capsys, monkeypatch):
    """The sweep's Interrupted (finished points kept) reaches the user as one line, not a traceback."""
    import clapper_cli.run
    from clapper_cli.tables import Interrupted

    def interrupted(*a, **k):
        raise Interrupted(str(tmp_path / "o" / ".cache" / "fea"))

    monkeypatch.setattr(clapper_cli.run, "make_tables", interrupted)
    rc = pipeline.main(["run", "--quick", "--out", str(tmp_path / "o"), "--workers", "1"])
    err = capsys.readouterr().err
    lines = err.splitlines()  # the stage lines of run, then the one error line
    assert rc == 130 and "run the same command to resume" in lines[-1] and lines[-1].startswith("error: ")
    assert all(line.startswith("[") for line in lines[:-1]), lines


def test_the_sensing_coil_links_the_excitation_coils_flux_less_its_end_windings(quick_run):
    """The sensing-flux identity on the run's real FEA tables: the flux-sensing coil, concentric with the
    excitation coil at the pole, links its flux, so N_ec/N_fc lambda_fc (what the position table and the
    plant's sensing table use) equals lambda - L_end i within 1 % at the seat at 1 A and within -5/+6 % up to
    10 A at every gap (leakage past the sensing coil, fringing at large gaps); saturation at 40 A and more
    only lowers it."""
    import xarray as xr

    from fit.identify import fea_table

    for m in ("opener", "closer"):
        with xr.open_dataset(quick_run / f"fea_{m}.nc") as ds:
            t = fea_table(ds)
        ratio = t.sense_Wb / (t.flux_linkage_Wb - t.end_winding_H * t.current_A[None, :])
        low = t.current_A <= 10.0
        assert ratio[0, 0] == pytest.approx(1.0, abs=0.01), (m, ratio[0, 0])
        assert np.all((ratio[:, low] > 0.95) & (ratio[:, low] < 1.06)), (m, ratio)
        assert np.all(ratio[:, ~low] < 1.06), (m, ratio)


def test_run_says_which_stage_it_is_in_on_stderr_and_keeps_stdout_for_the_result(tmp_path):
    """A new user must tell work from a hang: one line per stage start and end, numbered, on stderr."""
    from clapper_cli.stages import Stages

    lines = []
    st = Stages(str(tmp_path), log=lines.append, plan=("a", "b"))
    st.run("a", "h1", lambda: ([], {}, None))
    st.run("b", "h2", lambda: ([], {"wall_time_s": 3.0}, None))  # computed ahead in a worker
    Stages(str(tmp_path), log=lines.append, plan=("a", "b")).run("a", "h1", lambda: ([], {}, None))
    assert lines[0] == "[1/2] a ..." and lines[1].startswith("[1/2] a: done in ")
    assert lines[2] == "[2/2] b ..." and lines[3].startswith("[2/2] b: done in 3.0 s, in a worker")
    assert lines[4] == "[1/2] a: up to date, reused"
    (tmp_path / "said").mkdir()  # ... and what a stage does, where the run says it
    said = Stages(str(tmp_path / "said"), log=lines.append, plan=("a",), about={"a": "solves"})
    said.run("a", "h", lambda: ([], {}, None))
    assert lines[5] == "[1/1] a: solves ..."


def test_a_cached_stage_whose_output_reads_back_damaged_runs_again(tmp_path, capsys):
    from clapper_cli.stages import Stages
    from fit.io import ModelError

    def damaged():
        raise ModelError("out/gas_f1.json: not a gas shape")

    st = Stages(str(tmp_path), plan=("a",))
    st.run("a", "h", lambda: ([], {}, 1))
    again = Stages(str(tmp_path), plan=("a",))
    assert again.run("a", "h", lambda: ([], {}, 2), lambda: 1)[1] == 1 and again.ran["a"] == "cached"
    assert again.run("a", "h", lambda: ([], {}, 2), damaged)[1] == 2 and again.ran["a"] == "ran"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: [1/1] a: out/gas_f1.json: not a gas shape"), err


def test_run_remakes_a_damaged_gas_shape_and_keeps_the_rest(quick_run, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(quick_run, out)
    argv = ["run", "--quick", "--out", str(out), "--json", "--workers", "1"]
    assert pipeline.main(argv) == 0  # current with the default config (another test may have run an edited one)
    good = json.loads((out / "gas_f1.json").read_text())
    (out / "gas_f1.json").write_text('{"c1": 1.0, "c2_per_m"')  # truncated
    capsys.readouterr()
    rc = pipeline.main(argv)
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["stages"]["fit"] == "ran" and s["stages"]["tables"] == "cached", s["stages"]
    assert json.loads((out / "gas_f1.json").read_text()) == good


def test_the_report_embeds_only_what_the_stages_wrote_never_a_link_or_an_outside_file(tmp_path):
    """A stray field_*.png, a symlink to a file outside and a name with brackets: the report neither embeds them
    nor breaks on them; the figures it embeds are the ones the stage records name."""
    from clapper_cli.report import _figures, markdown_to_html

    out = tmp_path / "out"
    out.mkdir()
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"\x89PNG outside")
    (out / "field_opener_0.5mm_500At.png").write_bytes(b"\x89PNG mine")
    (out / "field_stray.png").write_bytes(b"\x89PNG stray")  # in the directory, but no stage wrote it
    (out / "field_link.png").symlink_to(secret)
    rec_t = {"outputs": [str(out / "field_opener_0.5mm_500At.png"), str(out / "field_link.png")]}
    rec_v = {"info": {"files": {"error_map": str(out / "validation.png")}}}
    figs = [f for _, f in _figures(str(out), rec_t, rec_v) if f.startswith("field_")]
    assert figs == ["field_link.png", "field_opener_0.5mm_500At.png"]  # named by the record, not by globbing
    (out / "odd](name).png").write_bytes(b"\x89PNG odd")
    from urllib.parse import quote

    html = markdown_to_html([f"![{f}]({quote(f)})" for f in figs + ["odd](name).png", "../secret.png"]], str(out))
    import base64

    assert base64.b64encode(b"\x89PNG mine").decode() in html
    assert base64.b64encode(b"\x89PNG outside").decode() not in html
    assert base64.b64encode(b"\x89PNG odd").decode() in html
    assert html.count("not embedded") == 2  # the link and the file outside


BROWSER = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.skipif(BROWSER is None, reason="no headless browser on this machine (CI installs Debian's chromium)")
def test_the_report_renders_in_a_headless_browser(quick_run):
    """A real browser (headless Chromium) loads report.html from disk: its DOM has the report's title and every
    embedded figure as an image element."""
    html = (quick_run / "report.html").read_text()
    n_img = html.count('<img src="data:image/png;base64,')
    r = subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--dump-dom",
                        (quick_run / "report.html").as_uri()], capture_output=True, text=True, timeout=120)
    dom = r.stdout
    assert r.returncode == 0 and "Hinged actuator: end-to-end run</h1>" in dom, r.stderr[-500:]
    assert n_img >= 15 and dom.count("<img ") == n_img, (n_img, dom.count("<img "))


def test_the_report_renders_markdown_and_escapes_markup(tmp_path):
    from clapper_cli.report import markdown_to_html

    md = ["# Run", "", "Grid: **thesis**, hash `abc123`, gap <= 2 mm <script>x</script>", "", "- one", "- two", "",
          "| a | b |", "|---|---|", "| 1 | 2 |"]
    out = markdown_to_html(md, str(tmp_path))
    assert "<strong>thesis</strong>" in out and "<code>abc123</code>" in out
    assert "<ul>\n<li>one</li>\n<li>two</li>\n</ul>" in out
    assert "<table>" in out and "<td>1</td>" in out
    assert "**" not in out and "`" not in out
    assert "<script>" not in out and "&lt;script&gt;" in out
    assert "font-family" in out  # styled, not the browser's default serif


needs_cc = pytest.mark.skipif(not (shutil.which("cc") or shutil.which("gcc")),
                              reason="no C compiler on this machine (CI installs gcc)")


@needs_cc
@pytest.mark.extras
def test_the_run_exports_the_identified_model_and_the_fmu_replays_recorded_strokes(quick_run):
    """The export stage's own check: two recorded cycles replayed through the FMU (validated by fmpy) and the
    python-control system as through the project's plant; the report shows it.  Without the [export] extra the
    files are written all the same and the checks say they could not run."""
    x = json.loads((quick_run / "export" / "export.json").read_text())
    for f in ("clapper_plant.fmu", "simscape_opener.mat", "simscape_closer.mat", "ClapperValve/package.mo",
              "ClapperValve/Resources/Data/opener.txt", "python_control_example.py"):
        assert (quick_run / "export" / f).exists(), f
    c = x["checks"]
    assert ("python_control_vs_plant" in c) == (importlib.util.find_spec("control") is not None)
    if importlib.util.find_spec("fmpy") is None:
        assert c["fmpy_validate_fmu"].startswith("not checked: fmpy is not installed") and "fmu_vs_plant" not in c
        return
    assert c["fmpy_validate_fmu"] == []
    for key in ("fmu_vs_plant", "fmu_vs_plant_at_communication_step", "python_control_vs_plant"):
        assert max(c[key]["max_difference_over_range"].values()) < 1e-6, key
    assert [s for s, _ in c["fmu_vs_plant"]["landings_b"]] == [1, -1, 1, -1]
    assert "The identified model for other tools" in (quick_run / "report.md").read_text()


def test_the_exported_modelica_package_parses(quick_run):
    """Syntax of the generated package (modparc, a Modelica 3 grammar; OpenModelica is not on this machine)."""
    modparc = pytest.importorskip("modparc")
    text = (quick_run / "export" / "ClapperValve" / "package.mo").read_text()
    assert type(modparc.parse(text)).__name__ == "StoredDefinition"
    with pytest.raises(Exception, match="unexpected token"):  # negative control: the parser does refuse
        modparc.parse(text.replace("connect(gap, fluxTable.u1);", "connect(gap fluxTable.u1);"))


@pytest.mark.extras
def test_the_python_control_example_simulates_one_opening(quick_run):
    pytest.importorskip("control")
    r = subprocess.run([sys.executable, str(quick_run / "export" / "python_control_example.py"), str(quick_run)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "+4.00 mm" in r.stdout


@pytest.mark.parametrize("args, word", [(["--communication-step-us", "30"], "--communication-step-us 30"),
                                        (["--communication-step-us", "0"], "--communication-step-us 0"),
                                        (["--magnet", "middle"], "--magnet")])
def test_export_bad_input_is_one_line_exit_2_and_writes_nothing(quick_run, tmp_path, capsys, args, word):
    out = tmp_path / "x"
    rc = pipeline.main(["export", "--model", str(quick_run), "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and len(err.strip().splitlines()) == 1
    assert not out.exists() or not any(out.iterdir())


def test_export_of_a_directory_without_a_model_is_one_line_exit_2(tmp_path, capsys):
    rc = pipeline.main(["export", "--model", str(tmp_path), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: --model") and len(err.strip().splitlines()) == 1


def test_export_without_a_c_compiler_or_python_control_is_one_line_exit_2(quick_run, tmp_path, capsys, monkeypatch):
    out = tmp_path / "x"
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    rc = pipeline.main(["export", "--model", str(quick_run), "--out", str(out), "--fmu"])
    err = capsys.readouterr().err
    assert rc == 2 and "no C compiler" in err and len(err.strip().splitlines()) == 1
    assert not any(out.iterdir())  # no half-written FMU, no temporary
    monkeypatch.setattr(export_cli, "_have", lambda module: module != "control")
    rc = pipeline.main(["export", "--model", str(quick_run), "--out", str(out), "--python-control"])
    err = capsys.readouterr().err
    assert rc == 2 and "python-control is not installed" in err and not any(out.iterdir())


@pytest.mark.parametrize("quiet", [True, False])
def test_run_quiet_says_nothing_on_stderr(monkeypatch, tmp_path, quiet):
    """``run --quiet`` hands the stages no line writer (so no stage lines and no progress bars); without it the
    stage lines go to stderr."""
    import clapper_cli.run as run_cli
    from clapper_cli.common import stderr_line

    seen = {}

    def fake_run_all(cfg, out, **kw):
        seen.update(kw)
        return {"stages": {}, "report": {"markdown": "m", "html": "h"}, "wall_time_s": 0.0}

    monkeypatch.setattr(run_cli, "run_all", fake_run_all)
    rc = pipeline.main(["run", "--quick", "--out", str(tmp_path)] + (["--quiet"] if quiet else []))
    assert rc == 0 and (seen["log"] is None) == quiet and (quiet or seen["log"] is stderr_line)
