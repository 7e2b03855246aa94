"""Every file a stage reads back is checked: schema, magnet, geometry, physical range (one line, exit 2)."""

import json
import os
import shutil

import numpy as np
import pytest
import xarray as xr
from test_fit import synthetic_table

import pipeline
from fem.grids import MMF_MAX_AT, GridError, make_grid
from fem.io import TableError, read_tables, write_tables
from fit.io import ModelError, load_model


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    """A fit output of synthetic tables: what ``simulate --model`` reads."""
    d = tmp_path_factory.mktemp("model")
    for m in ("opener", "closer"):
        write_tables(synthetic_table(m), str(d))
    assert pipeline.main(["fit", "--tables", str(d), "--json"]) == 0
    return d


def _copy(model_dir, tmp_path):
    d = tmp_path / "m"
    shutil.copytree(model_dir, d)
    return d


def test_the_untouched_model_loads(model_dir):
    model = load_model(str(model_dir))
    assert model.opener is not None and model.closer is not None


@pytest.mark.parametrize("what", ["fea", "lookup", "lpm"])
def test_a_file_of_the_other_magnet_is_refused_with_one_line_naming_it(model_dir, tmp_path, capsys, what):
    """The closer's file in place of the opener's: simulate ran the plant on it (1.62 m/s "landed")."""
    d = _copy(model_dir, tmp_path)
    name = {"fea": "fea_{}.nc", "lookup": "lookup_{}.nc", "lpm": "lpm_{}.json"}[what]
    shutil.copy(d / name.format("closer"), d / name.format("opener"))
    with pytest.raises(ModelError, match="closer"):
        load_model(str(d))
    rc = pipeline.main(["simulate", "--model", str(d), "--cycles", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "opener" in err[0] and "closer" in err[0], err


def test_files_of_another_geometry_are_refused(model_dir, tmp_path):
    d = _copy(model_dir, tmp_path)
    p = d / "lpm_opener.json"
    doc = json.loads(p.read_text())
    doc["source"]["geometry_hash"] = "0123456789abcdef"
    p.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match="different geometries.*0123456789abcdef"):
        load_model(str(d))


def test_a_non_finite_model_parameter_is_refused(model_dir, tmp_path):
    d = _copy(model_dir, tmp_path)
    p = d / "lpm_closer.json"
    doc = json.loads(p.read_text())
    first = next(iter(doc["forms"][doc["selected"]]["parameters"]))
    doc["forms"][doc["selected"]]["parameters"][first] = None
    p.write_text(json.dumps(doc))
    with pytest.raises(ModelError, match=f"lpm_closer.json.*{first}"):
        load_model(str(d))


@pytest.mark.parametrize("text, why", [
    ('{"c1": 1.0, "c2_per_m"', "not a gas shape"),          # truncated: was a JSONDecodeError traceback
    ('[1.0, -55.9, -2e4]', "not a gas shape"),
    ('{"c1": 1.0, "c2_per_m": -55.9}', "no c3_per_m2"),
    ('{"c1": 1.0, "c2_per_m": NaN, "c3_per_m2": -2e4}', "c2_per_m is nan"),
    ('{"c1": "1", "c2_per_m": -55.9, "c3_per_m2": -2e4}', "c1 is '1'"),
    ('{"c1": -1.0, "c2_per_m": -55.9, "c3_per_m2": -2e4}', "at the seat must be positive"),
])
def test_a_damaged_gas_shape_is_one_line_naming_the_file(model_dir, tmp_path, capsys, text, why):
    d = _copy(model_dir, tmp_path)
    (d / "gas_f1.json").write_text(text)
    with pytest.raises(ModelError, match=why):
        load_model(str(d))
    rc = pipeline.main(["simulate", "--model", str(d), "--cycles", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "gas_f1.json" in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_gas_shape_read_back_is_the_one_written(model_dir):
    doc = json.loads((model_dir / "gas_f1.json").read_text())
    assert load_model(str(model_dir)).f1 == (doc["c1"], doc["c2_per_m"], doc["c3_per_m2"])


def _with_eddy_map(d, opener_R_e_ohm):
    emap = {"opener": {"R_e_plant_ohm": opener_R_e_ohm}, "closer": {"R_e_plant_ohm": 6000.0}}
    (d / "transient_summary.json").write_text(json.dumps({
        "magnet": "opener", "cases": [{"gap_mm": 0.5, "R_e_from_loss_ohm": 4275.0}], "eddy_map": emap}))


def test_the_plant_takes_both_magnets_eddy_branches_from_the_small_signal_map(model_dir, tmp_path):
    """The map's branch stands before the pulse's (which only the opener has)."""
    d = _copy(model_dir, tmp_path)
    _with_eddy_map(d, 5000.0)
    assert load_model(str(d)).eddy_R_ohm == {"opener": 5000.0, "closer": 6000.0}


@pytest.mark.parametrize("bad", [-5000.0, float("nan"), "5 kOhm"])
def test_a_negative_or_non_numeric_eddy_resistance_is_refused_naming_the_file(model_dir, tmp_path, capsys, bad):
    """A negative R_e gave negative eddy energy; a string was a traceback."""
    d = _copy(model_dir, tmp_path)
    _with_eddy_map(d, bad)
    with pytest.raises(ModelError, match="transient_summary.json"):
        load_model(str(d))
    rc = pipeline.main(["simulate", "--model", str(d), "--cycles", "1", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "transient_summary.json" in err[0], err


def _with_iron_loss(d, lam, W):
    (d / "transient_summary.json").write_text(json.dumps({"cases": [], "iron_loss": {
        m: {"lambda_Wb": lam, "hysteresis_J": W} for m in ("opener", "closer")}}))


def test_each_stroke_reports_the_hysteresis_loop_of_its_landing_coil_at_its_peak_flux(model_dir, tmp_path):
    """A linear loss curve (10 mJ per Wb) makes the stroke's hysteresis_J its peak flux linkage / 100; the
    per-cycle figure is the two strokes' sum; the published model has no loop data: None, not 0."""
    from clapper_control.config import SimConfig
    from clapper_control.simulation import run_simulation

    d = _copy(model_dir, tmp_path)
    _with_iron_loss(d, [0.0, 1.0], [0.0, 0.01])
    doc, _ = run_simulation(SimConfig.noise_free(), 2, "3", model=load_model(str(d)))
    for c in doc["cycles"]:
        for m in ("opener", "closer"):
            assert c[m]["peak_flux_linkage_Wb"] > 0.01
            assert c[m]["energy"]["hysteresis_J"] == pytest.approx(c[m]["peak_flux_linkage_Wb"] / 100, rel=1e-12)
    per_cycle = np.mean([c["opener"]["energy"]["hysteresis_J"] + c["closer"]["energy"]["hysteresis_J"]
                         for c in doc["cycles"]])
    assert doc["energy_per_cycle_J"]["hysteresis_J"] == pytest.approx(per_cycle, rel=1e-12)
    published, _ = run_simulation(SimConfig.noise_free(), 1, "3")
    assert published["energy_per_cycle_J"]["hysteresis_J"] is None


@pytest.mark.parametrize("lam,W", [([0.0, 0.1, 0.05], [0.0, 1e-3, 2e-3]), ([0.0, 0.1], [0.0, -1e-3]),
                                   ([0.0], [0.0]), ([0.0, float("nan")], [0.0, 1e-3])])
def test_a_hysteresis_curve_that_is_not_increasing_finite_and_non_negative_is_refused(model_dir, tmp_path, lam, W):
    d = _copy(model_dir, tmp_path)
    _with_iron_loss(d, lam, W)
    with pytest.raises(ModelError, match="transient_summary.json.*hysteresis"):
        load_model(str(d))


def test_a_nan_in_a_converged_cell_is_refused_naming_the_point(tmp_path):
    """One NaN in a converged cell silently dropped that gap row and current column (force 16 % off)."""
    ds = synthetic_table("opener")
    ds["force_valve_N"].values[3, 5] = np.nan
    write_tables(ds, str(tmp_path))
    g, m = float(ds.gap_mm[3]), float(ds.mmf_At[5])
    with pytest.raises(TableError, match=f"force_valve_N is not finite at gap {g:g} mm, {m:g} A-turns"):
        read_tables(str(tmp_path / "fea_opener.nc"), "opener")
    ds["converged"].values[3, 5] = False  # a point that says it failed is a missing point, not an error
    write_tables(ds, str(tmp_path))
    assert read_tables(str(tmp_path / "fea_opener.nc"), "opener").attrs["magnet"] == "opener"


def test_a_netcdf_that_is_not_an_fea_table_and_a_table_of_the_other_magnet_are_refused(tmp_path):
    import xarray as xr

    xr.Dataset({"x": ("n", np.arange(3.0))}).to_netcdf(tmp_path / "fea_opener.nc", engine="h5netcdf")
    with pytest.raises(TableError, match="not an FEA table"):
        read_tables(str(tmp_path / "fea_opener.nc"))
    (tmp_path / "junk.nc").write_text("not netCDF")
    with pytest.raises(TableError, match="not a readable netCDF"):
        read_tables(str(tmp_path / "junk.nc"))
    write_tables(synthetic_table("closer"), str(tmp_path))
    with pytest.raises(TableError, match="holds the table of the closer, not of the opener"):
        read_tables(str(tmp_path / "fea_closer.nc"), "opener")


def test_a_table_too_large_to_hold_is_refused_before_its_variables_are_read(tmp_path, monkeypatch):
    """A compressed netCDF of 10^6+ points is a few MB on disk; its variables would take gigabytes."""
    from fem import io as fem_io

    write_tables(synthetic_table("opener"), str(tmp_path))
    path = str(tmp_path / "fea_opener.nc")
    ds = read_tables(path)  # the control: at the real limit it reads
    n = ds.sizes["gap_mm"] * ds.sizes["mmf_At"]
    monkeypatch.setattr(fem_io, "TABLE_MAX_POINTS", n - 1)
    loads = []
    monkeypatch.setattr(xr.Dataset, "load", lambda self, **kw: loads.append(1) or self)
    with pytest.raises(TableError, match=f"more than the {n - 1} a table"):
        read_tables(path)
    assert not loads


def test_an_mmf_beyond_any_bh_data_is_refused_in_a_grid():
    with pytest.raises(GridError, match="outside"):
        make_grid("g", [0.5], [100.0, 1e9])
    assert make_grid("g", [0.5], [MMF_MAX_AT]).mmf_At == (MMF_MAX_AT,)


def test_an_output_directory_loses_the_temporaries_of_killed_writers_only(tmp_path):
    import os
    import subprocess
    import sys

    from clapper_cli.common import writable_dir

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    stale = tmp_path / f".tmp-{gone.pid}-abc.nc"
    mine = tmp_path / f".tmp-{os.getpid()}-def.nc"
    other = tmp_path / ".tmp-notapid.json"
    for f in (stale, mine, other):
        f.write_text("x")
    writable_dir(str(tmp_path))
    assert not stale.exists()
    assert mine.exists() and other.exists()


def test_a_grid_beyond_the_point_limit_is_refused_before_any_work(tmp_path, capsys):
    import pipeline

    grid = tmp_path / "big.toml"
    gaps = [round(0.02 + 0.02 * k, 4) for k in range(400)]
    mmfs = [float(40 * (k + 1)) for k in range(250)]
    grid.write_text(f"gap_mm = {gaps}\nmmf_At = {mmfs}\n")
    out = tmp_path / "out"
    assert pipeline.main(["tables", "--grid-file", str(grid), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "100000 points per magnet exceed --max-points 20000" in err[0] and "GB of cache" in err[0]
    assert not out.exists()


@pytest.mark.extras
def test_a_scheduler_without_workers_is_one_line_within_the_timeout(tmp_path):
    import subprocess
    import sys

    distributed = pytest.importorskip("dask.distributed")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with distributed.LocalCluster(n_workers=0, host="127.0.0.1", dashboard_address=":0", processes=True) as cluster:
        try:  # without the check the command waits for ever: a subprocess with a timeout keeps the suite alive
            r = subprocess.run([sys.executable, "pipeline.py", "tables", "--grid", "quick", "--magnet", "opener",
                                "--scheduler", cluster.scheduler_address, "--connect-timeout-s", "2", "--out",
                                str(tmp_path / "out")], cwd=root, capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail("tables still waits for a worker after 60 s")
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1 and "no worker joined" in err[0], r.stderr[-2000:]


def test_a_fit_of_another_fea_table_of_the_same_geometry_is_refused(model_dir, tmp_path):
    """Same geometry hash, another table (here one value changed, as another grid or mesh would): the lookup
    and the fit were made from a different FEA table than the one beside them."""
    d = _copy(model_dir, tmp_path)
    ds = xr.load_dataset(d / "fea_closer.nc", engine="h5netcdf")
    ds["flux_linkage_Wb"].values[2, 3] *= 1.001
    write_tables(ds, str(d))
    with pytest.raises(ModelError, match="lpm_closer.json and lookup_closer.nc were fitted to another FEA table"):
        load_model(str(d))


@pytest.mark.extras
@pytest.mark.slow
def test_a_scheduler_that_dies_mid_sweep_is_one_line_and_the_finished_points_resume_locally(tmp_path):
    """A real scheduler and worker (the dask CLI), killed once the sweep has cached its first points: one line on
    stderr, exit 1, no distributed log lines; the same command without --scheduler then reuses what was kept."""
    import signal
    import subprocess
    import sys
    import time

    pytest.importorskip("dask.distributed")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    port = 8700 + os.getpid() % 200
    addr = f"tcp://127.0.0.1:{port}"
    sched = subprocess.Popen([sys.executable, "-c", "from distributed.cli.dask_scheduler import main; main()",
                              "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([sys.executable, "-c", "from distributed.cli.dask_worker import main; main()", addr,
                               "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    out = tmp_path / "out"
    cmd = [sys.executable, "pipeline.py", "tables", "--grid", "quick", "--magnet", "opener", "--out", str(out),
           "--field-points", ""]
    try:
        tables = subprocess.Popen(cmd + ["--scheduler", addr, "--connect-timeout-s", "30"], cwd=root,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cache = out / ".cache" / "fea"
        deadline = time.time() + 120
        while time.time() < deadline and not (cache.is_dir() and any(cache.rglob("*.npz"))):
            time.sleep(0.2)
        assert tables.poll() is None, tables.communicate()
        sched.send_signal(signal.SIGKILL)
        _, err = tables.communicate(timeout=90)
    finally:
        for p in (sched, worker):
            p.kill()
            p.wait()
    lines = err.strip().splitlines()
    assert tables.returncode == 1 and len(lines) == 1, err[-3000:]
    assert "went away during the sweep" in lines[0] and "finished points are kept" in lines[0], lines
    kept = len(list((out / ".cache" / "fea").rglob("*.npz")))
    again = subprocess.run(cmd + ["--workers", "1", "--json"], cwd=root, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-2000:]
    summary = json.loads(again.stdout)["magnets"]["opener"]
    assert kept >= 1 and summary["reused"] >= 1 and summary["reused"] + summary["computed"] == summary["points"]
