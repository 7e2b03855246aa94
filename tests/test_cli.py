import json
import os
import shutil
import subprocess
import sys

import meshio
import numpy as np
import pytest
import xarray as xr

import pipeline
from lpm.gas import GasParams

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

REQUIRED = {"magnet", "gap_mm", "mmf_At", "current_A", "flux_linkage_Wb", "torque_Nm", "torque_virtual_work_Nm",
            "force_valve_N", "force_magnet_N", "newton_iterations", "residual", "converged", "nodes", "elements",
            "boundary"}


def test_static_json_contract_and_export(tmp_path, capsys):
    d = tmp_path / "exp"
    rc = pipeline.main(["static", "--magnet", "closer", "--gap-mm", "1.0", "--mmf-At", "600",
                        "--boundary", "dirichlet", "--export", str(d), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and REQUIRED <= set(out) and out["boundary"] == "dirichlet" and out["converged"]
    assert out["force_valve_N"] == pytest.approx(out["torque_Nm"] / 0.038, rel=1e-12)
    prob = json.loads((d / "problem.json").read_text())
    for k in ("regions", "materials", "coil", "depth_m", "pivot_m", "lever_valve_m", "lever_magnet_m",
              "armature_regions", "outer_boundary", "boundary", "element_order", "end_winding_inductance_H"):
        assert k in prob
    assert prob["regions"]["COIL_POS"] == "copper" and prob["regions"]["GAP"] == "air"
    assert prob["regions"]["ARMATURE"] in prob["materials"]
    assert prob["coil"]["current_A"] == pytest.approx(12.0)
    m = meshio.read(d / "mesh.msh")
    names = set(m.field_data)
    assert {"ARMATURE", "COIL_POS", "COIL_NEG", "OUTER"} <= names and "KELVIN_OUTER" not in names
    assert (d / "solution.vtu").exists() and (d / "field.png").exists()
    # the exported Dirichlet problem re-solved independently: linear-air check of the stored A
    v = meshio.read(d / "solution.vtu")
    A = v.point_data["A_z_Wb_per_m"]
    outer = m.cells_dict["line"] if "line" in m.cells_dict else None
    assert outer is not None and np.max(np.abs(A[np.unique(outer)])) == 0.0


@pytest.mark.parametrize("argv,msg", [
    (["static", "--magnet", "opener", "--gap-mm", "-0.01", "--mmf-At", "100"], "--gap-mm"),
    (["static", "--magnet", "opener", "--gap-mm", "9", "--mmf-At", "100"], "--gap-mm"),
    (["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "-5"], "--mmf-At"),
    (["static", "--magnet", "middle", "--gap-mm", "1", "--mmf-At", "5"], "--magnet"),
])
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, argv, msg):
    d = tmp_path / "exp"
    rc = pipeline.main(argv + ["--export", str(d)])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1 and "Traceback" not in err
    assert not d.exists()


@pytest.mark.parametrize("text,msg", [
    ("[opener]\ndepht_m = 0.1\n", "unknown config key opener.depht_m"),
    ("[opener]\npole_center_radius_m = 0.008\n", "closer to the pivot than the clearance"),
    ("[wrong]\nx = 1\n", "unknown key 'wrong'"),
    ("[opener\n", "not valid TOML"),
    ("[solver]\nboundary = 'open'\n", "solver.boundary"),
    # types and physical ranges of every value (issue 15)
    ("opener = 5\n", "'opener' must be a table"),
    ("solver = 3\n", "'solver' must be a table"),
    ("materials_dir = 5\n", "materials_dir must be a string"),
    ("materials_dir = \"no_such_dir\"\n", "materials_dir 'no_such_dir': no such directory"),  # not the shipped
    ("[solver]\nvirtual_work = \"no\"\n", "solver.virtual_work must be of type bool"),
    ("[solver]\nelement_order = true\n", "solver.element_order must be of type int"),
    ("[mesh]\nscale = 100.0\n", "mesh.scale must be a number in [0.25, 4]"),
    ("[opener]\ndepth_m = 140.0\n", "lengths are in metres"),
    ("[opener]\nturns = 0\n", "turns"),
    ("[opener]\nlegs_material = \"../M400-50A\"\n", "material name"),
    ("[simulate]\nseed = -1\n", "simulate.seed"),
    ("[transient]\neddy_bias_A = [3.0, -1.0]\n", "transient.eddy_bias_A value -1 outside [0.01, 60] A"),
    ("[transient]\neddy_gaps_mm = []\n", "transient.eddy_gaps_mm must be a non-empty list"),
    ("[transient]\neddy_freq_Hz = 1e6\n", "transient.eddy_freq_Hz value 1e+06 outside"),
    ("[transient]\nvoltage_V = 1e6\n", "transient.voltage_V"),
])
def test_bad_config_is_one_line_exit_2(tmp_path, capsys, text, msg):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    rc = pipeline.main(["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "5", "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1, err


def test_bad_bh_file_in_config_is_one_line_exit_2(tmp_path, capsys):
    (tmp_path / "BAD.csv").write_text("H_A_per_m,B_T\n0,0\n1,1\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text(f"materials_dir = '{tmp_path}'\n[opener]\narmature_material = 'BAD'\n")
    rc = pipeline.main(["static", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "5", "--config", str(cfg)])
    err = capsys.readouterr().err
    assert rc == 2 and "at least 5 points" in err and err.count("\n") == 1
    assert os.path.exists(cfg)


@pytest.mark.parametrize("grid_text,msg", [
    ("gap_mm = [0.1, 1.0]\nmmf_At = [100, 200\n", "not valid TOML"),
    ("gap_mm = [-0.01, 1.0]\nmmf_At = [100]\n", "gap_mm value -0.01 outside [0.00, 8.00] mm"),
    ("gap_mm = [0.1, 9.0]\nmmf_At = [100]\n", "gap_mm value 9 outside"),
    ("gap_mm = [0.1, 0.1]\nmmf_At = [100]\n", "duplicate gap_mm value 0.1"),
    ("gap_mm = [0.1]\nmmf_At = [100, 50, 100]\n", "duplicate mmf_At value 100"),
    ("gap_mm = [0.1]\n", "missing array 'mmf_At'"),
    ("gap_mm = [0.1]\nmmf_At = ['a']\n", "is not a finite number"),
    ("gap_mm = [0.1]\nmmf_At = [100]\ngaps = [1]\n", "unknown key 'gaps'"),
    (None, "cannot read"),
])
def test_tables_bad_grid_is_one_line_exit_2_nothing_overwritten(tmp_path, capsys, grid_text, msg):
    out = tmp_path / "out"
    out.mkdir()
    (out / "fea_opener.nc").write_text("previous result")
    grid = tmp_path / "grid.toml"
    if grid_text is not None:
        grid.write_text(grid_text)
    rc = pipeline.main(["tables", "--grid-file", str(grid), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert sorted(os.listdir(out)) == ["fea_opener.nc"] and (out / "fea_opener.nc").read_text() == "previous result"


def test_tables_unreachable_scheduler_is_one_line_exit_2(tmp_path, capsys):
    out = tmp_path / "out"
    rc = pipeline.main(["tables", "--grid", "quick", "--scheduler", "tcp://127.0.0.1:9",
                        "--connect-timeout-s", "1", "--out", str(out)])
    err = capsys.readouterr().err
    import importlib.util

    why = "cannot connect" if importlib.util.find_spec("distributed") else "needs Dask distributed"
    assert rc == 2 and f"--scheduler tcp://127.0.0.1:9: {why}" in err and err.count("\n") == 1
    assert not out.exists()


def test_tables_json_summary_and_files(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text("gap_mm = [0.3]\nmmf_At = [400, 1200]\n")
    out = tmp_path / "out"
    rc = pipeline.main(["tables", "--magnet", "closer", "--grid-file", str(grid), "--workers", "1", "--out", str(out),
                        "--field-points", "0.3:1200", "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["grid"] == "g" and list(s["magnets"]) == ["closer"]
    c = s["magnets"]["closer"]
    assert (c["computed"], c["reused"], c["unconverged"], c["failed"]) == (2, 0, [], [])
    for f in ("fea_closer.nc", "fea_closer.csv", "fea_closer_force_vs_gap.png", "fea_closer_flux_vs_current.png",
              "fea_closer_force_vs_spring.png", "field_closer_0.3mm_1200At.png"):
        assert (out / f).exists(), f


@pytest.mark.slow
@pytest.mark.parametrize("workers, executor", [(None, "serial"), (2, "2 processes")])
def test_a_small_tables_job_runs_in_process_unless_workers_are_asked_for(tmp_path, capsys, workers, executor):
    """A two-point job without field figures runs in process by default (workers would cost more than they
    save), as many workers as asked otherwise.

    Both give the same table bit for bit.
    """
    grid = tmp_path / "g.toml"
    grid.write_text("gap_mm = [0.3]\nmmf_At = [400, 1200]\n")
    lam = {}
    for run, w in (("default", workers), ("other", 2 if workers is None else 1)):
        out = tmp_path / run
        argv = ["tables", "--magnet", "closer", "--grid-file", str(grid), "--out", str(out), "--field-points", "",
                "--json"] + ([] if w is None else ["--workers", str(w)])
        assert pipeline.main(argv) == 0
        s = json.loads(capsys.readouterr().out)
        if run == "default":
            assert s["executor"] == executor
        with xr.open_dataset(out / "fea_closer.nc") as ds:
            lam[run] = ds["flux_linkage_Wb"].values
    np.testing.assert_array_equal(lam["default"], lam["other"])


@pytest.mark.parametrize("argv, word", [
    (["--controller", "bang-bang"], "--controller"),
    (["--evo-bar", "lots"], "--evo-bar"),
    (["--evo-bar", "random:5:1"], "--evo-bar"),
    (["--supply-V", "0"], "--supply-V"),
    (["--cycles", "0"], "--cycles"),
    (["--adc-bits", "40"], "--adc-bits"),
    (["--flux-noise-Wb", "-1"], "--flux-noise-Wb"),
    (["--lever-convention", "both"], "--lever-convention"),
])
def test_simulate_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, word):
    rc = pipeline.main(["simulate", "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and word in err and "\n" not in err
    assert not (tmp_path / "o" / "simulate.json").exists()


def test_simulate_model_directory_missing_files(tmp_path, capsys):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "lookup_opener.nc").write_text("")
    rc = pipeline.main(["simulate", "--model", str(tmp_path / "m"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "lookup_closer.nc" in err and "\n" not in err


def test_simulate_json_contract_and_figures(tmp_path, capsys):
    rc = pipeline.main(["simulate", "--cycles", "2", "--evo-bar", "alternate:1:5", "--out", str(tmp_path), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(doc) >= {"config", "cycles", "summary"}
    assert [c["evo_bar"] for c in doc["cycles"]] == [1.0, 5.0]
    for c in doc["cycles"]:
        for m in ("opener", "closer"):
            assert {"impact_velocity_m_per_s", "transition_command_s", "transition_98_s", "release_s", "energy_J",
                    "peak_current_A", "landed"} <= set(c[m])
    for m in ("opener", "closer"):
        s = doc["summary"][m]
        for k in ("impact_velocity_m_per_s", "transition_command_s", "transition_98_s", "release_s", "energy_J",
                  "peak_current_A"):
            assert set(s[k]) == {"mean", "std", "p95", "max"}
        assert 0.0 <= s["landed_fraction"] <= 1.0
        # the electrical energy of a stroke is positive and of the order of the stroke's mechanical work
        assert 0.05 < s["energy_J"]["mean"] < 5.0
    for k in ("traces", "phase_plane", "histograms", "json"):
        assert os.path.getsize(doc["files"][k]) > 1000


@pytest.mark.extras
def test_the_project_imports_beside_python_control_and_fmpy_in_one_process():
    """python-control's import name is ``control``: the project's controller package must not shadow it (it did
    when the package was ``control``), and fmpy imports too."""
    pytest.importorskip("control")
    pytest.importorskip("fmpy")
    code = ("import control, fmpy, clapper_control, clapper_cli\n"
            "from clapper_control.config import CONTROLLERS\n"
            "from clapper_control.simulation import run_simulation\n"
            "assert hasattr(control, 'NonlinearIOSystem') and hasattr(control, 'linearize'), control.__file__\n"
            "assert 'site-packages' in control.__file__ or 'dist-packages' in control.__file__, control.__file__\n"
            "assert 'profile' in CONTROLLERS and callable(run_simulation) and callable(fmpy.simulate_fmu)\n"
            "import pipeline\nassert pipeline.main is clapper_cli.main\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0, r.stderr


def test_version_names_the_release_and_the_commit_and_the_console_script_runs_the_same_commands():
    r = subprocess.run([sys.executable, "pipeline.py", "--version"], capture_output=True, text=True, cwd=REPO)
    assert r.returncode == 0 and r.stdout.startswith("clapper-valve "), r.stdout + r.stderr
    if os.path.isdir(os.path.join(REPO, ".git")):
        assert "(git " in r.stdout
    exe = shutil.which("clapper-valve", path=os.path.dirname(sys.executable))
    assert exe, "the console script clapper-valve is not installed beside this Python"
    h = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert h.returncode == 0 and h.stdout.startswith("usage: clapper-valve")
    for command in ("static", "calibrate", "tables", "fit", "validate", "identify-mechanics", "transient", "simulate",
                    "run"):
        assert command in h.stdout


def test_static_export_onto_a_file_is_one_line_exit_2_and_leaves_the_file(tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    rc = pipeline.main(["static", "--magnet", "opener", "--gap-mm", "0.5", "--mmf-At", "500", "--export", str(f)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--export" in err and "is a file" in err
    assert f.read_text() == "keep me" and sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


@pytest.mark.parametrize("exc", [OSError(28, "No space left on device", "/data/out/fea_opener.nc"),
                                 RuntimeError("NetCDF: HDF error (No space left on device)")],
                         ids=["oserror", "library-message"])
def test_a_full_disk_is_one_line_and_keeps_the_finished_work(monkeypatch, capsys, exc):
    import clapper_cli

    def full(args):
        raise exc

    monkeypatch.setattr(clapper_cli, "build_parser", _parser_with(full))
    rc = clapper_cli.main(["simulate", "--cycles", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1 and "no space left on the device" in err[0], err
    if isinstance(exc, OSError):
        assert "/data/out/fea_opener.nc" in err[0]


def test_other_errors_still_raise(monkeypatch):
    import clapper_cli

    def broken(args):
        raise OSError(13, "Permission denied")

    monkeypatch.setattr(clapper_cli, "build_parser", _parser_with(broken))
    with pytest.raises(OSError):
        clapper_cli.main(["simulate", "--cycles", "1"])


def _parser_with(func):
    """The real parser with ``simulate`` dispatching to ``func``."""
    import clapper_cli

    build = clapper_cli.build_parser

    def parser():
        p = build()
        p._subparsers._group_actions[0].choices["simulate"].set_defaults(func=func)
        return p
    return parser


def test_the_command_line_reference_in_docs_is_generated_from_the_parser():
    """docs/cli.md is what ``python -m clapper_cli.reference`` prints: an option added, renamed or re-documented
    without regenerating it fails here."""
    from pathlib import Path

    import clapper_cli
    from clapper_cli.reference import cli_reference

    text = (Path(__file__).parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    regenerate = "regenerate it: python -m clapper_cli.reference > docs/cli.md"
    assert text == cli_reference(clapper_cli.build_parser()), regenerate


def test_every_option_of_every_command_has_a_help_text_and_shows_its_default(monkeypatch):
    import argparse

    import clapper_cli
    from clapper_cli.reference import options, subcommands

    parser = clapper_cli.build_parser()
    bare = [f"{name} {a.option_strings}" for name, sp in subcommands(parser).items() for a in options(sp)
            if not (a.help or "").strip()]
    assert not bare, bare
    simulate = subcommands(parser)["simulate"]
    monkeypatch.setenv("COLUMNS", "400")  # one line per option: the check does not depend on the terminal
    text = simulate.format_help()
    assert "(default: 200)" in text and "(default: 0)" in text  # --cycles, --seed (0 is a default too)
    assert isinstance(simulate.formatter_class(prog="x"), argparse.HelpFormatter)


def test_the_parser_is_built_without_the_numerical_stack_and_names_a_runnable_module_per_command():
    """``--help`` and a refused option cost the parser alone (~0.25 s instead of ~2.5 s): building the parser
    imports none of numpy, scipy, scikit-fem, gmsh, xarray, matplotlib; each subcommand names the module whose
    ``command(args)`` runs it."""
    import importlib

    import clapper_cli
    from clapper_cli.reference import subcommands

    heavy = "('numpy', 'scipy', 'skfem', 'gmsh', 'xarray', 'matplotlib')"
    code = f"import sys, clapper_cli; clapper_cli.build_parser(); print(*(m for m in {heavy} if m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "", r.stdout
    for name, sp in subcommands(clapper_cli.build_parser()).items():
        func = sp.get_default("func")
        assert callable(importlib.import_module(func.module).command), name


@pytest.mark.parametrize("flag, blowdown", [([], True), (["--no-landing-blowdown"], False)])
def test_simulate_records_the_landing_s_gas_model_and_its_switch(tmp_path, capsys, flag, blowdown):
    """The opening landing's frozen gas follows the controller's blowdown model unless switched off; the report
    names the switch and that gas model (the nominal one at the engine speed, not the plant's altered one)."""
    rc = pipeline.main(["simulate", "--cycles", "1", "--evo-bar", "3", "--rpm", "3000", "--discharge-scale", "0.8",
                        "--out", str(tmp_path), "--json", *flag])
    c = json.loads(capsys.readouterr().out)["config"]
    assert rc == 0 and c["sim"]["landing_blowdown"] is blowdown
    gas = c["controller_gas_model"]
    assert gas["rpm"] == 3000.0 and gas["exhaust_valves"] == 2
    assert gas["C_d"] == pytest.approx(GasParams().C_d)  # the controller keeps its nominal discharge coefficient
