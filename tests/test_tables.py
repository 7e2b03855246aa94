"""FEA tables: executors give identical tables, interrupted sweeps resume exactly,
the cache is invalidated by exactly what changes a field, and the tables obey
the physics expected of a clapper magnet.
"""

import dataclasses
import glob
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fem import figures as F
from fem import io as IO
from fem import sweep as S
from fem import tables as T
from fem.driver import SolverSettings, materials_for
from fem.grids import GRIDS, Grid
from fem.static import StaticModel
from geometry import MeshSettings, default_closer, default_opener
from lpm.atomic import save_figure

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = Grid("small", (0.05, 1.0), (200.0, 1000.0, 3000.0))


def _run(tmp, grid=SMALL, geom=None, **kw):
    geom = geom or default_opener()
    mats = materials_for(geom)
    cache = os.path.join(tmp, "cache")
    stats, points = S.sweep(geom, MeshSettings(), SolverSettings(), mats, grid, cache, **kw)
    return T.build_dataset("opener", geom, MeshSettings(), SolverSettings(), mats, grid, points, stats), stats


def _assert_same_tables(a, b):
    for k in T.VARIABLES:
        np.testing.assert_array_equal(a[k].values, b[k].values, err_msg=k)


@pytest.mark.slow
@pytest.mark.extras
def test_local_processes_and_a_dask_cluster_give_identical_tables(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    local, st = _run(str(tmp_path / "local"), workers=2)
    assert st.computed == SMALL.size and not st.failed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=":0",
                                  processes=True) as cluster, distributed.Client(cluster) as client:
        remote, st2 = _run(str(tmp_path / "dask"), client=client)
    assert st2.computed == SMALL.size and not st2.failed
    _assert_same_tables(local, remote)
    serial, _ = _run(str(tmp_path / "serial"), workers=1)
    _assert_same_tables(local, serial)


def test_forked_workers_see_the_environment_of_the_pools_caller(monkeypatch):
    """Workers are forks of a server started earlier (by ``pipeline.py``, with the command): they must still
    see the environment the pool was made in, as a spawned worker did (e.g. the linear-solver choice)."""
    S.start_worker_server()  # running before the variable is set, as after pipeline.py's early start
    value = f"probe-{os.getpid()}-{time.time()}"
    monkeypatch.setenv("CLAPPER_TEST_PROBE", value)
    pool = S.process_pool(1)
    try:
        assert pool.submit(os.getenv, "CLAPPER_TEST_PROBE").result() == value
    finally:
        S.stop_pool(pool)


@pytest.mark.parametrize("argv, early", [
    (["tables"], True), (["run", "--quick"], True), (["transient", "--thesis-gaps"], True),
    (["tables", "--workers", "1"], False), (["run", "--workers=1"], False), (["tables", "--workers", "2"], True),
    (["tables", "--scheduler", "tcp://h:1"], False), (["tables", "-h"], False),
    (["transient", "--gap-mm", "0.5"], False), (["simulate"], False), ([], False)])
def test_the_entry_point_starts_the_worker_server_for_commands_that_fork_workers(argv, early):
    import pipeline

    assert pipeline.WORKER_MODULE == S.WORKER_MODULE  # the server pipeline.py starts is the one pools use
    assert pipeline._may_use_workers(argv) is early


class _Stop(KeyboardInterrupt):
    pass


def test_an_interrupted_sweep_resumes_with_only_the_missing_points_and_the_same_result(tmp_path):
    full, _ = _run(str(tmp_path / "full"))
    seen = []

    def interrupt(m):
        seen.append(m)
        if len(seen) == 4:  # part-way through the second gap
            raise _Stop

    with pytest.raises(_Stop):
        _run(str(tmp_path / "part"), on_point=interrupt)
    kept = glob.glob(str(tmp_path / "part" / "cache" / "*" / "*.npz"))
    assert len(kept) == 4
    assert not glob.glob(str(tmp_path / "part" / "cache" / "*" / ".tmp-*"))
    resumed, st = _run(str(tmp_path / "part"))
    assert (st.reused, st.computed) == (4, SMALL.size - 4)
    _assert_same_tables(full, resumed)  # bit for bit: the cached solutions seed the continuation


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_sigint_keeps_finished_points_and_leaves_no_partial_file(tmp_path, workers):
    """Ctrl-C in process (meshing included: gmsh must not reset SIGINT) and with worker processes."""
    grid = tmp_path / "g.toml"
    # enough points that the sweep is still running when the first one is cached (12 finished too soon)
    grid.write_text("gap_mm = [0.05, 0.2, 0.5, 1.0, 2.0, 4.0]\nmmf_At = [100, 300, 500, 1000, 2000, 3000]\n")
    out = tmp_path / "out"
    cmd = [sys.executable, os.path.join(ROOT, "pipeline.py"), "tables", "--magnet", "opener", "--grid-file",
           str(grid), "--workers", str(workers), "--out", str(out), "--json", "--field-points", ""]
    # started as a user's shell starts it, with SIGINT at its default even if this test runs in a background job
    # (there SIGINT is inherited as ignored, and Python then installs no KeyboardInterrupt handler)
    reset = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execv(sys.argv[1], sys.argv[1:])"
    interruptible = [sys.executable, "-c", reset, sys.executable, *cmd[1:]]
    # its own process group, so that SIGINT reaches the parent and the workers as Ctrl-C does
    proc = subprocess.Popen(interruptible, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    t0 = time.time()
    while not glob.glob(str(out / ".cache" / "fea" / "*" / "*.npz")) and time.time() - t0 < 60:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "resume" in err and "Traceback" not in err
    kept = glob.glob(str(out / ".cache" / "fea" / "*" / "*.npz"))
    assert 1 <= len(kept) < 36
    assert not glob.glob(str(out / "**" / ".tmp-*"), recursive=True)
    assert not (out / "fea_opener.nc").exists()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    s = json.loads(done.stdout)["magnets"]["opener"]
    assert s["reused"] == len(kept) and s["computed"] == 36 - len(kept)
    ds = IO.read_tables(str(out / "fea_opener.nc"))
    assert bool(ds.converged.all())


@pytest.mark.slow
def test_cache_invalidation_follows_what_the_field_depends_on(tmp_path):
    d = str(tmp_path)
    base, _ = _run(d)
    g = default_opener()
    # turns, the magnet lever and the end winding only rescale a solved field: nothing is re-solved
    g2 = dataclasses.replace(g, lever_magnet_m=2 * g.lever_magnet_m, turns=2 * g.turns,
                             end_winding_inductance_H=0.0)
    ds, st = _run(d, geom=g2)
    assert st.computed == 0
    np.testing.assert_allclose(ds.force_magnet_N.values, base.force_magnet_N.values / 2, rtol=1e-15)
    np.testing.assert_allclose(ds.current_A.values, base.current_A.values / 2, rtol=1e-15)
    lam2d = base.flux_linkage_Wb.values - g.end_winding_inductance_H * base.current_A.values
    np.testing.assert_allclose(ds.flux_linkage_Wb.values, 2 * lam2d, rtol=1e-12)
    # the valve lever sets the armature angle of a valve gap: every field changes
    ds, st = _run(d, geom=dataclasses.replace(g, lever_valve_m=0.99 * g.lever_valve_m))
    assert st.computed == SMALL.size
    # one more gap and one more MMF: only the new points are solved
    bigger = Grid("bigger", (0.05, 0.3, 1.0), (200.0, 1000.0, 2000.0, 3000.0))
    ds, st = _run(d, grid=bigger)
    assert (st.reused, st.computed) == (SMALL.size, bigger.size - SMALL.size)
    old = ds.sel(gap_mm=list(SMALL.gap_mm), mmf_At=list(SMALL.mmf_At))
    _assert_same_tables(old, base)
    # a dimension changes every field
    ds, st = _run(d, geom=dataclasses.replace(g, pole_width_m=g.pole_width_m * 0.98))
    assert st.computed == SMALL.size


def test_a_failed_point_is_recorded_and_does_not_poison_its_neighbours(tmp_path, monkeypatch):
    base, _ = _run(str(tmp_path / "base"))
    orig = StaticModel.solve

    def flaky(self, mmf, a0=None, tol=1e-8, **kw):
        sol = orig(self, mmf, a0, tol=tol, **kw)
        if mmf == 1000.0 and self.md.gap_m < 0.1e-3:
            return dataclasses.replace(sol, converged=False, residual=1.0)
        if mmf == 1000.0:
            raise FloatingPointError("synthetic failure")
        return sol

    monkeypatch.setattr(StaticModel, "solve", flaky)
    ds, st = _run(str(tmp_path / "flaky"))
    assert st.unconverged == [(0.05, 1000.0)]
    assert [(g, m) for g, m, _ in st.failed] == [(1.0, 1000.0)] and "synthetic" in st.failed[0][2]
    assert not bool(ds.converged.sel(gap_mm=0.05, mmf_At=1000.0))
    assert np.isnan(float(ds.flux_linkage_Wb.sel(gap_mm=0.05, mmf_At=1000.0)))
    ok = ds.converged.values
    assert ok.sum() == SMALL.size - 2
    # neighbours started from an older solution but converged to the same field
    np.testing.assert_allclose(ds.flux_linkage_Wb.values[ok], base.flux_linkage_Wb.values[ok], rtol=1e-6)
    np.testing.assert_allclose(ds.torque_Nm.values[ok], base.torque_Nm.values[ok], rtol=1e-5)
    # the raised point was not cached, so the next run retries it
    monkeypatch.setattr(StaticModel, "solve", orig)
    ds, st = _run(str(tmp_path / "flaky"))
    assert st.computed == 1 and bool(ds.converged.sel(gap_mm=1.0, mmf_At=1000.0))


@pytest.fixture(scope="module")
def quick_tables(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("quick"))
    out = {}
    for name, geom in (("opener", default_opener()), ("closer", default_closer())):
        mats = materials_for(geom)
        _, points = S.sweep(geom, MeshSettings(), SolverSettings(), mats, GRIDS["quick"], d, workers=2)
        out[name] = T.build_dataset(name, geom, MeshSettings(), SolverSettings(), mats, GRIDS["quick"], points)
    return out


@pytest.mark.parametrize("magnet", ["opener", "closer"])
def test_quick_tables_obey_the_physics_of_a_clapper_magnet(quick_tables, magnet):
    ds = quick_tables[magnet]
    assert bool(ds.converged.all()), "every grid point converges, 5000 At at 0.02 mm included"
    lam = ds.flux_linkage_Wb.values
    F = ds.force_valve_N.values
    assert np.all(np.diff(lam, axis=1) > 0), "lambda rises with MMF at every gap"
    assert np.all(np.diff(lam, axis=0) < 0), "lambda falls with the gap at every MMF"
    # force falls with the gap at every MMF, the saturated small gaps included: no
    # allowance was needed (on the full thesis grid too, 5000 At at 0.02 mm included)
    assert np.all(np.diff(F, axis=0) < 0)
    assert np.all(np.diff(F, axis=1) > 0), "force rises with MMF at every gap"
    # the two torque methods agree over the whole grid
    rel = ds.torque_virtual_work_Nm.values / ds.torque_Nm.values - 1
    assert np.max(np.abs(rel)) < 5e-3


def test_tables_round_trip_through_netcdf_and_csv_with_units(quick_tables, tmp_path):
    ds = quick_tables["opener"]
    files = IO.write_tables(ds, str(tmp_path))
    back = IO.read_tables(files["netcdf"])
    _assert_same_tables(ds, back)
    for k, (units, _) in T.VARIABLES.items():
        assert back[k].attrs["units"] == units
    assert back.gap_mm.attrs["units"] == "mm" and back.mmf_At.attrs["units"] == "A"
    assert json.loads(back.attrs["geometry_json"])["turns"] == default_opener().turns
    assert back.attrs["boundary"] == "kelvin" and back.attrs["geometry_hash"]
    # a plain CSV: pandas and numpy read it without options, the values are the netCDF's
    import pandas as pd

    df = pd.read_csv(files["csv"])
    assert list(df.columns[:4]) == ["magnet", "gap_mm", "mmf_At", "flux_linkage_Wb"]
    assert len(df) == ds.gap_mm.size * ds.mmf_At.size and set(df.magnet) == {"opener"}
    lam = ds.flux_linkage_Wb.values.ravel()
    assert np.allclose(df.flux_linkage_Wb.to_numpy(), lam, rtol=1e-9, equal_nan=True)
    arr = np.genfromtxt(files["csv"], delimiter=",", names=True, dtype=None, encoding="utf-8")
    assert np.allclose(arr["force_valve_N"], ds.force_valve_N.values.ravel(), rtol=1e-9, equal_nan=True)
    with open(files["csv_metadata"], encoding="utf-8") as fh:
        meta = json.load(fh)
    assert meta["geometry_hash"] == ds.attrs["geometry_hash"] and meta["units"]["flux_linkage_Wb"] == "Wb"
    save_figure(F.force_vs_gap(ds), str(tmp_path / "f.png"))
    save_figure(F.flux_vs_current(ds), str(tmp_path / "l.png"))
    assert os.path.getsize(tmp_path / "f.png") > 10_000


@pytest.mark.slow
def test_the_default_grid_resolves_the_saturation_knee_near_the_seat():
    """Held-out FEA points near the seat (0.04, 0.06, 0.085 mm x 1.5-4.5 A, the holding and landing currents)
    against the interpolation of tables on the default grid's MMFs, the lookups' (fit.lookup.TableInterpolant,
    monotone PCHIP) and the plant's one coenergy (fit.coenergy.CoenergyInterpolant): within 1 % in flux and
    2 % in force (measured on this coarse mesh: 0.44 / 0.89 % with PCHIP, 0.05 / 0.10 % from the coenergy).
    Table 4.1's MMFs alone (the negative control) jump 100 -> 200 A-turns across the knee: 4.9 / 9.5 %."""
    import numpy as np

    from fem.driver import SolverSettings, continuation, magnet_model, materials_for
    from fem.grids import GRIDS
    from fem.post import raw_point, scale_point
    from fit.coenergy import CoenergyInterpolant
    from fit.lookup import TableInterpolant
    from geometry import MeshSettings, default_opener

    geom, mesh, st = default_opener(), MeshSettings(scale=1.6), SolverSettings(virtual_work=False)
    mats = materials_for(geom)
    gaps = (0.0, 0.02, 0.03, 0.05, 0.07, 0.10, 0.13)  # the default grid's gaps up to 0.13 mm
    held = [(g, i) for g in (0.04, 0.06, 0.085) for i in (1.5, 2.2, 2.7, 3.5, 4.5)]

    def point(model, sol, m):
        sc = scale_point(raw_point(model, sol, geom, False), geom, m)
        return sc["flux_linkage_Wb"], sc["force_valve_N"], sc["coenergy_J"]

    ref = {}
    for g, i in held:
        model = magnet_model(geom, g * 1e-3, mesh, st, mats)
        ref[g, i] = point(model, model.solve(i * geom.turns), i * geom.turns)
    worst = {}
    for name in ("thesis", "table-4.1"):
        mmfs = GRIDS[name].mmf_At
        tab = np.zeros((3, len(gaps), len(mmfs)))
        for k, g in enumerate(gaps):
            model = magnet_model(geom, g * 1e-3, mesh, st, mats)
            for j, (m, sol) in enumerate(continuation(model, mmfs, st.tol)):
                tab[:, k, j] = point(model, sol, m)
        gm, cur = np.array(gaps) * 1e-3, np.array(mmfs) / geom.turns
        L, F = (TableInterpolant(gm, cur, t) for t in tab[:2])
        worst[name] = (max(abs(float(L(g * 1e-3, i)[0]) / ref[g, i][0] - 1) for g, i in held),
                       max(abs(float(F(g * 1e-3, i)[0]) / ref[g, i][1] - 1) for g, i in held))
        one = CoenergyInterpolant(gm, cur, *tab, geom.seat_residual_gap_m)
        err = [(float(lam[0, 0]) / ref[g, i][0] - 1, float(f[0, 0]) / ref[g, i][1] - 1)
               for (g, i), (lam, f) in ((h, one.grid([h[0] * 1e-3], [h[1]])) for h in held)]
        worst[name + " coenergy"] = tuple(np.max(np.abs(err), axis=0))
    assert worst["thesis"][0] < 0.01 and worst["thesis"][1] < 0.02, worst
    assert worst["thesis coenergy"][0] < 0.01 and worst["thesis coenergy"][1] < 0.02, worst
    assert worst["table-4.1"][0] > 0.03 and worst["table-4.1"][1] > 0.06, worst


def test_a_region_outline_is_its_boundary_not_its_inner_edges():
    """Two triangles of a unit square and a third beside it outside the region: the square's outline is its
    four sides; the shared diagonal and the outside triangle are not in it."""
    from fem.figures import region_outline

    t = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 2]]).T  # nodes 0-3 the square, 4 outside
    edges = {tuple(e) for e in region_outline(t, np.array([0, 1])).tolist()}
    assert edges == {(0, 1), (1, 2), (2, 3), (0, 3)}
    assert {tuple(e) for e in region_outline(t, np.array([0, 1, 2])).tolist()} == {(0, 1), (2, 3), (0, 3), (1, 4),
                                                                                  (2, 4)}
