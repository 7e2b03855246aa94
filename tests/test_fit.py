"""Identification: LM parameter recovery, lookup and position tables, the C header,
mechanical grey-box ID, gas model, validation statistics and their bad inputs.
"""

import dataclasses
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

import pipeline
from fem.grids import GRIDS
from fem.io import write_tables
from fem.tables import VARIABLES
from fit.gas_fit import fit_f1
from fit.io import write_lookup
from fit.lookup import LookupResolution, TableInterpolant, build_lookup
from fit.mechanics import IdentificationError, identify_mechanics
from fit.saturable_fit import PARAM_NAMES, fit_saturable
from fit.validate import example_path
from lpm.gas import TESTBENCH_F1, GasParams, curtain_area, mass_flow
from lpm.mechanics import TABLE_B2, free_response
from lpm.numerics import bilinear
from lpm.saturable import TABLE_B1, coenergy, flux_linkage, force

THESIS = GRIDS["thesis"]
#: The log-gap axis offset for tables that reach the seat (gap 0): a residual gap of 0.1 mm.
SEAT_OFFSET_M = 1e-4


def _grid_arrays(grid=THESIS, turns=50):
    gap = np.array(grid.gap_mm) * 1e-3
    cur = np.array(grid.mmf_At) / turns
    X, Ic = np.meshgrid(gap, cur, indexing="ij")
    return gap, cur, X, Ic


#: The truth of the synthetic data for the fit commands: 20-30 % away from Table B.1, where the fits start,
#: so that a fit returning its start fails (see the no-op controls below).
def shifted_b1(magnet):
    p = TABLE_B1[magnet]
    return dataclasses.replace(p, psi_Wb=0.78 * p.psi_Wb, beta_m_per_A=1.25 * p.beta_m_per_A,
                               kappa_m=1.22 * p.kappa_m, alpha_per_A=0.72 * p.alpha_per_A)


def synthetic_table(magnet, grid=THESIS, params=None):
    """An FEA-table-shaped Dataset generated from a saturable LPM (default: :func:`shifted_b1`)."""
    import xarray as xr

    p = shifted_b1(magnet) if params is None else params
    gap, cur, X, Ic = _grid_arrays(grid)
    lam = flux_linkage(p, X, Ic)
    F = force(p, X, Ic)
    v = {"flux_linkage_Wb": lam, "sense_flux_linkage_Wb": lam / 5, "coenergy_J": coenergy(p, X, Ic),
         "torque_Nm": F * 0.038, "torque_virtual_work_Nm": F * 0.038, "force_valve_N": F,
         "force_magnet_N": F * 0.038 / 0.0194, "current_A": Ic, "newton_iterations": np.zeros(X.shape, np.int32),
         "residual": np.zeros(X.shape), "converged": np.ones(X.shape, bool)}
    ds = xr.Dataset({k: (("gap_mm", "mmf_At"), a, {"units": VARIABLES[k][0]}) for k, a in v.items()},
                    coords={"gap_mm": ("gap_mm", np.array(grid.gap_mm), {"units": "mm"}),
                            "mmf_At": ("mmf_At", np.array(grid.mmf_At), {"units": "A"})})
    ds.attrs.update(magnet=magnet, grid=grid.name, geometry_hash="synthetic-lpm",
                    geometry_json=json.dumps({"turns": 50, "sense_turns": 10}))
    return ds


@pytest.fixture
def no_op_optimiser(monkeypatch):
    """Replace scipy's least_squares (behind every fit) by one that returns its start unchanged."""
    import scipy.optimize

    import fit.lsq

    def still(fun, x0, **_):
        x0 = np.asarray(x0, float)
        f0 = np.asarray(fun(x0), float)
        jac = scipy.optimize.approx_fprime(x0, fun, 1e-8 * np.maximum(np.abs(x0), 1.0)) if f0.size else None
        return scipy.optimize.OptimizeResult(x=x0, fun=f0, jac=np.atleast_2d(jac), cost=0.5 * float(f0 @ f0),
                                             success=True, message="no-op", nfev=1)

    monkeypatch.setattr(fit.lsq, "least_squares", still)


@pytest.mark.parametrize("magnet", ["opener", "closer"])
@pytest.mark.parametrize("joint", [False, True])
def test_lm_fit_recovers_table_b1_from_noisy_synthetic_data(magnet, joint):
    p = TABLE_B1[magnet]
    gap, cur, X, Ic = _grid_arrays()
    rng = np.random.default_rng(1)
    lam = flux_linkage(p, X, Ic) * (1 + 1e-3 * rng.standard_normal(X.shape))
    F = force(p, X, Ic) * (1 + 1e-3 * rng.standard_normal(X.shape)) if joint else None
    start = dataclasses.replace(p, psi_Wb=1.2 * p.psi_Wb, beta_m_per_A=0.8 * p.beta_m_per_A,
                                kappa_m=1.05 * p.kappa_m, alpha_per_A=0.7 * p.alpha_per_A)
    r = fit_saturable(X, Ic, lam, F, start=start)
    for k in PARAM_NAMES:
        err = getattr(r.params, k) - getattr(p, k)
        assert abs(err / getattr(p, k)) < 0.01, k
        assert abs(err) < 5 * r.stderr[k], (k, err, r.stderr[k])  # the standard errors mean something
    assert r.lambda_rms_rel < 2e-3


def test_control_region_fit_uses_only_gaps_up_to_2mm():
    p = TABLE_B1["opener"]
    gap, cur, X, Ic = _grid_arrays()
    r = fit_saturable(X, Ic, flux_linkage(p, X, Ic), max_gap_m=2e-3)
    assert r.n_points == int(np.sum(gap <= 2e-3)) * cur.size
    assert np.all(np.isnan(r.residual_lambda_Wb[gap > 2e-3]))


@pytest.fixture(scope="module")
def opener_lookup():
    p = TABLE_B1["opener"]
    gap, cur, X, Ic = _grid_arrays()
    lam = flux_linkage(p, X, Ic)
    return (build_lookup("opener", gap, cur, lam, force(p, X, Ic), gap_offset_m=SEAT_OFFSET_M),
            TableInterpolant(gap, cur, lam))


def test_position_table_round_trip_within_5_um(opener_lookup):
    lt, S = opener_lookup
    xs = np.linspace(0.021e-3, 2e-3, 150)
    cs = np.linspace(2.0, 10.0, 61)
    X, C = np.meshgrid(xs, cs, indexing="ij")
    x_back = lt.lookup("position_gap", C, S(X, C))
    assert np.max(np.abs(x_back - X)) < 5e-6
    assert lt.accuracy["position_max_abs_error_m"] < 5e-6


def test_monotone_interpolant_reproduces_the_table_and_stays_monotone(opener_lookup):
    lt, S = opener_lookup
    p = TABLE_B1["opener"]
    gap, cur, X, Ic = _grid_arrays()
    np.testing.assert_allclose(S(X, Ic), flux_linkage(p, X, Ic), rtol=1e-12)
    eps = 1e-15  # round-off where the LPM is saturated flat (lambda = psi)
    assert np.all(np.diff(lt.lam, axis=1) >= -eps) and np.all(np.diff(lt.lam, axis=0) <= eps)
    assert np.all(np.diff(lt.current, axis=1) >= -eps)


def _whole_range_queries(lt, name, rng):
    """Query points over a table's whole input range: every grid node, every cell's centre, random points, and
    points beyond every edge (the clamp)."""
    _, x0, _, x1, _, _ = lt.tables()[name]
    mid0 = np.sqrt(x0[1:] * x0[:-1]) if x0[0] > 0 else 0.5 * (x0[1:] + x0[:-1])  # the gap axis is logarithmic
    xa = np.concatenate([x0, mid0, rng.uniform(0.0, 1.3 * x0[-1], 100), [1.5 * x0[-1], 0.5 * x0[0] - 1e-3]])
    xb = np.concatenate([x1, 0.5 * (x1[1:] + x1[:-1]), rng.uniform(x1[0], x1[-1], 20), [x1[0] - 0.2 * x1[-1],
                                                                                      1.3 * x1[-1]]])
    A, B = np.meshgrid(xa, xb, indexing="ij")
    if name == "position_gap":  # the second axis is the flux normalised per current row: query in sensed flux
        lo, hi = np.interp(A, x0, lt.pos_lam_lo), np.interp(A, x0, lt.pos_lam_hi)
        B = lo + B * (hi - lo)
    return A.ravel(), B.ravel()


def _compile_and_query(tmp_path, lts, headers, queries, cc):
    """Compile one translation unit that includes every header (strict C99) and print each table's lookups."""
    prog = ["#include <stdio.h>"] + [f'#include "{os.path.basename(h)}"' for h in headers]
    prog += ["int main(void) {", "  int k; double a, b;"]
    for k, (m, n) in enumerate(queries):
        prog.append(f'  if (scanf("%d", &k) != 1 || k != {k}) return 1;')
        prog.append(f'  for (int j = 0; j < {queries[m, n][0].size}; ++j) {{ if (scanf("%lf %lf", &a, &b) != 2) '
                    "return 2;")
        prog.append(f'    printf("%.17g\\n", fluxdat_{m}_{n}(a, b)); }}')
    prog += ["  return 0;", "}"]
    src = tmp_path / "main.c"
    src.write_text("\n".join(prog) + "\n")
    exe = tmp_path / "main"
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-I", str(tmp_path / "h"),
                    "-o", str(exe), str(src), "-lm"], check=True, cwd=tmp_path)
    stdin = "".join(f"{k}\n" + "".join(f"{float(a)!r} {float(b)!r}\n" for a, b in zip(*q, strict=True))
                    for k, q in enumerate(queries.values()))
    out = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True).stdout.split()
    return np.array([float(v) for v in out])


@pytest.mark.parametrize("float32", [False, True])
def test_both_c_headers_compile_in_one_unit_and_equal_the_python_lookups_over_the_whole_input_range(tmp_path,
                                                                                                   float32):
    """The C headers are the one twin the project keeps (an embedded controller's lookups). Both magnets' headers
    compile together in one strict C99 translation unit (prefixed names, shared helpers defined once) and give
    the Python lookups' numbers for every table (i(gap, lambda) included) at every grid node, every cell centre,
    random points and beyond every edge (the clamp): to 1e-12 relative in double, and to the float's rounding
    (6e-8 of the table's largest value) with ``float32``.
    """
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler on this machine (CI installs gcc)")
    gap, cur, X, Ic = _grid_arrays()
    rng = np.random.default_rng(3)
    (tmp_path / "h").mkdir()
    lts, headers, queries = {}, [], {}
    for m in ("opener", "closer"):
        p = TABLE_B1[m]
        lts[m] = lt = build_lookup(m, gap, cur, flux_linkage(p, X, Ic), force(p, X, Ic), gap_offset_m=SEAT_OFFSET_M,
                                   resolution=LookupResolution(n_gap=41, n_cur=31, n_lam=51, pos_n_cur=20,
                                                               pos_n_lam=60))
        headers.append(write_lookup(lt, str(tmp_path / "h"), float32=float32)["c_header"])
        for n in lt.tables():
            queries[m, n] = _whole_range_queries(lt, n, rng)
    assert {n for _, n in queries} == {"flux_linkage", "force_valve", "current", "position_gap"}
    got = _compile_and_query(tmp_path, lts, headers, queries, cc)
    k = 0
    for (m, n), q in queries.items():
        want = lts[m].lookup(n, *q)
        scale = np.abs(lts[m].tables()[n][4]).max()
        if float32:
            np.testing.assert_allclose(got[k:k + want.size], want, rtol=0, atol=1.2e-7 * scale, err_msg=f"{m} {n}")
        else:
            np.testing.assert_allclose(got[k:k + want.size], want, rtol=1e-12, atol=1e-15 * scale, err_msg=f"{m} {n}")
        k += want.size
    assert k == got.size > 40000
    # and the netCDF carries units
    import xarray as xr

    with xr.open_dataset(os.path.join(tmp_path, "h", "lookup_closer.nc"), engine="h5netcdf") as ds:
        assert ds.position_gap.attrs["units"] == "m" and ds.flux_linkage.attrs["units"] == "Wb"
        np.testing.assert_array_equal(ds.position_gap.values, lts["closer"].position)


def test_bilinear_is_exact_on_bilinear_functions():
    x0, dx, y0, dy = 1.0, 0.5, -2.0, 0.25
    xs, ys = x0 + dx * np.arange(7), y0 + dy * np.arange(9)
    T = 3 + 2 * xs[:, None] - ys[None, :] + 0.5 * xs[:, None] * ys[None, :]
    x, y = np.array([1.1, 3.9, 2.2]), np.array([-1.9, -0.1, -1.0])
    np.testing.assert_allclose(bilinear(x0, dx, y0, dy, T, x, y), 3 + 2 * x - y + 0.5 * x * y, rtol=1e-14)


#: The truth of the synthetic release records: 20-30 % away from Table B.2, where the identification starts
#: (k is given, as in the thesis).
MECH_TRUTH = dataclasses.replace(TABLE_B2, m_kg=1.25 * TABLE_B2.m_kg, b_N_s_per_m=0.75 * TABLE_B2.b_N_s_per_m,
                                 F_v_N=1.28 * TABLE_B2.F_v_N)


def _release_records(noise=1e-6, seed=0, x0s=(-3.0e-3, 2.5e-3, -2.0e-3), dt=5e-5, T=0.02, p=MECH_TRUTH):
    rng = np.random.default_rng(seed)
    t = np.arange(0, T, dt)
    recs = []
    for x0 in x0s:
        x, v = free_response(p.k_N_per_m / p.m_kg, p.b_N_s_per_m / p.m_kg, p.F_v_N / p.m_kg, x0, 0.0, t)
        recs.append((t, x + noise * rng.standard_normal(t.size), None))
    return recs


def _check_mechanical_id_recovers_the_truth():
    r = identify_mechanics(_release_records())
    for k in ("m_kg", "b_N_s_per_m", "F_v_N"):
        assert abs(r["parameters"][k] / getattr(MECH_TRUTH, k) - 1) < 0.02, k
    assert r["given"] == ["k_N_per_m"] and r["fit_percent"] >= 97


def test_mechanical_id_recovers_parameters_20_to_30_percent_from_table_b2():
    _check_mechanical_id_recovers_the_truth()


def _check_stop_contact_is_ignored():
    p = MECH_TRUTH
    t = np.arange(0, 0.02, 5e-5)
    recs = []
    for x0 in (-4.0e-3, -3.0e-3):  # from the closed stop the first swing reaches the open stop
        x, _ = free_response(p.k_N_per_m / p.m_kg, p.b_N_s_per_m / p.m_kg, p.F_v_N / p.m_kg, x0, 0.0, t)
        hit = np.nonzero(x >= 4e-3)[0]
        if hit.size:
            x[hit[0]:] = 4e-3  # held at the stop
        recs.append((t, x, None))
    r = identify_mechanics(recs)
    assert abs(r["parameters"]["m_kg"] / p.m_kg - 1) < 1e-3


def test_mechanical_id_ignores_samples_after_a_stop_contact():
    _check_stop_contact_is_ignored()


@pytest.mark.parametrize("check", [_check_mechanical_id_recovers_the_truth, _check_stop_contact_is_ignored])
def test_mechanical_id_checks_fail_with_the_optimiser_switched_off(no_op_optimiser, check):
    with pytest.raises((AssertionError, IdentificationError)):  # wrong values, or refused as undetermined
        check()


def test_gas_model_curtain_area_and_choking():
    g = GasParams()
    assert float(curtain_area(g, 0.0)) == 0.0
    w = g.d_os_m - g.d_is_m
    a, b = curtain_area(g, w * (1 - 1e-9)), curtain_area(g, w * (1 + 1e-9))
    assert abs(a / b - 1) < 1e-6  # the two stages meet at the lift limit
    crit = (1 + (g.k_t - 1) / 2) ** (g.k_t / (g.k_t - 1))  # 1.893 for air
    m1 = mass_flow(g, 1.01 * crit * g.p_atm_Pa, 1e-4)
    m2 = mass_flow(g, 2.02 * crit * g.p_atm_Pa, 1e-4)
    assert m2 / m1 == pytest.approx(2.0, rel=1e-9)  # choked: linear in the upstream pressure
    assert float(mass_flow(g, g.p_atm_Pa, 1e-4)) == 0.0


def test_gas_f1_fit_is_a_good_quadratic_and_starts_at_one():
    r = fit_f1()
    assert r["c1"] == pytest.approx(1.0, abs=0.03)
    # the controller's default shape is this fit, rounded
    assert (r["c1"], r["c2_per_m"], r["c3_per_m2"]) == pytest.approx(TESTBENCH_F1, rel=2e-3)
    assert r["rms_residual"] < 0.05
    assert r["table_B2"]["f1_at_8mm"] == pytest.approx(0.52, abs=0.01)  # docs/theory.md §12's inconsistency


# -- the commands -----------------------------------------------------------------
@pytest.fixture
def table_dir(tmp_path):
    d = tmp_path / "tables"
    d.mkdir()
    for m in ("opener", "closer"):
        write_tables(synthetic_table(m), str(d))
    return d


def _strict_json(text: str):
    """Parse ``text`` as RFC 8259 JSON: NaN and Infinity tokens are refused (as JavaScript's JSON.parse does)."""
    def refuse(token):
        raise ValueError(f"not JSON: {token}")
    return json.loads(text, parse_constant=refuse)


def _check_fit_command_recovers_the_truth(table_dir, capsys):
    rc = pipeline.main(["fit", "--tables", str(table_dir), "--json"])
    s = _strict_json(capsys.readouterr().out)
    assert rc == 0
    for f in [*table_dir.glob("*.json")]:  # every document written is JSON a strict parser accepts
        _strict_json(f.read_text())
    for m in ("opener", "closer"):
        truth = shifted_b1(m)
        for k in ("full", "control_region", "control_region_joint_force"):
            got = s["magnets"][m]["fits"][k]["parameters"]
            rel = {n: got[n] / getattr(truth, n) - 1 for n in PARAM_NAMES}
            assert max(abs(v) for v in rel.values()) < 1e-6, (m, k, rel)
        for f in (f"lpm_{m}.json", f"lookup_{m}.nc", f"lookup_{m}_flux_linkage.csv", f"lookup_{m}.csv.json",
                  f"fluxdat_{m}.h", f"lpm_{m}_residuals.png"):
            assert (table_dir / f).exists(), f
    assert (table_dir / "gas_f1.json").exists()


def test_fit_command_recovers_an_lpm_20_to_30_percent_from_its_start(table_dir, capsys):
    _check_fit_command_recovers_the_truth(table_dir, capsys)


def test_fit_command_check_fails_with_the_optimiser_switched_off(table_dir, capsys, no_op_optimiser):
    with pytest.raises(AssertionError):
        _check_fit_command_recovers_the_truth(table_dir, capsys)


def test_validation_statistics_are_exact_on_a_three_point_file(table_dir, tmp_path, capsys):
    p = shifted_b1("opener")  # the LPM that made the tables
    pts = [(0.10, 10.0, 1.25), (0.49, 20.0, 0.8), (1.98, 30.0, 1.0)]  # on the table grid: no interpolation error
    f = tmp_path / "three.csv"
    f.write_text("gap_mm,current_A,force_N\n" + "".join(
        f"{g},{i},{float(force(p, g * 1e-3, i)) * s!r}\n" for g, i, s in pts))
    out = tmp_path / "val"
    rc = pipeline.main(["validate", "--measured", str(f), "--magnet", "opener", "--tables", str(table_dir),
                        "--out", str(out), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["points"] == 3
    # FEA tables: predicted = F, measured = s F, relative errors 1/s - 1 = -0.2, +0.25, 0
    rel = np.array([1 / 1.25 - 1, 1 / 0.8 - 1, 0.0])
    st = s["statistics"]["fea"]
    assert st["all"]["rms_rel"] == pytest.approx(np.sqrt(np.mean(rel ** 2)), rel=1e-9)
    assert st["all"]["max_rel"] == pytest.approx(0.25, rel=1e-9)
    assert st["gap_below_0.5mm"]["n"] == 2 and st["gap_from_0.5mm"]["max_abs_N"] == pytest.approx(0, abs=1e-6)
    # no fit in the directory: the LPM column is the published Table B.1, and says so
    assert s["lpm_source"]["opener"] == "published Table B.1"
    pub = TABLE_B1["opener"]
    rel_lpm = np.array([float(force(pub, g * 1e-3, i)) / (float(force(p, g * 1e-3, i)) * sc) - 1 for g, i, sc in pts])
    assert s["statistics"]["lpm"]["all"]["rms_rel"] == pytest.approx(np.sqrt(np.mean(rel_lpm ** 2)), rel=1e-9)
    Fs = [float(force(p, g * 1e-3, i)) for g, i, _ in pts]
    assert s["statistics"]["fea"]["all"]["max_abs_N"] == pytest.approx(max(abs(F * (1 - sc)) for F, (_, _, sc)
                                                                           in zip(Fs, pts, strict=True)), rel=1e-9)
    assert (out / "validation_three.csv").exists() and (out / "validation_three.png").exists()


def test_the_example_dataset_is_labelled_as_not_measured():
    path = example_path()
    assert "NOT_MEASURED" in os.path.basename(path)
    with open(path) as fh:
        head = fh.readline()
    assert head.startswith("# NOT MEASURED") and "published" in head.lower()


BAD_FORCE = [
    ("gap_mm,current_A\n0.1,5\n", "missing column 'force_N'"),
    ("gap_mm,curent_A,force_N\n0.1,5,10\n", "missing column 'current_A' or 'mmf_At'"),
    ("gap_m,current_A,force_N\n0.0001,5,10\n", "column 'gap_m' has the wrong units"),
    ("gap_mm,current_A,force_kN\n0.1,5,10\n", "column 'force_kN' has the wrong units"),
    ("gap_mm,current_A,force_N\n0.1,five,10\n", "row 2: column 'current_A': 'five' is not a number"),
    ("gap_mm,current_A,force_N\n0_5,5,10\n", "row 2: column 'gap_mm': '0_5' is not a number (an underscore"),
    ('gap_mm,current_A,force_N\n0.1,"5\n",10\n0.2,5,10\n', "row 2: a quoted cell runs past the end of the line"),
    ("gap_mm,current_A,force_N\n0.1,5,10\n0.2,5,nan\n", "row 3: column 'force_N': 'nan' is not a finite number"),
    ("gap_mm,current_A,force_N\n-0.1,5,10\n", "row 2: negative gap_mm"),
    ("gap_mm,current_A,force_N\n9.0,5,10\n", "row 2: gap_mm 9 is beyond the stroke"),
    ("", "empty file"),
    ("gap_mm,current_A,force_N\n", "no data rows"),
]


@pytest.mark.parametrize("text,msg", BAD_FORCE)
def test_validate_bad_input_is_one_line_exit_2_no_outputs(table_dir, tmp_path, capsys, text, msg):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    out = tmp_path / "out"
    rc = pipeline.main(["validate", "--measured", str(f), "--tables", str(table_dir), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and str(f) in err and err.count("\n") == 1, err
    assert not out.exists()


BAD_RELEASE = [
    ("t_s\n0\n", "missing column 'x_m'"),
    ("t_ms,x_m\n0,0\n", "column 't_ms' has the wrong units"),
    ("t_s,x_mm\n0,0\n", "column 'x_mm' has the wrong units"),
    ("t_s,x_m\n0,0.001\n1e-4,abc\n", "row 3: column 'x_m': 'abc' is not a number"),
    ("t_s,x_m\n0,0.001\n1e-4,0.001\n5e-5,0.001\n", "row 4: time 5e-05 s is not increasing"),
    ("t_s,x_m\n0,0.001\n0,0.001\n", "row 3: duplicate time"),
    ("t_s,x_m\n0,0.009\n", "beyond the stroke"),
    ("", "empty file"),
]


@pytest.mark.parametrize("text,msg", BAD_RELEASE)
def test_identify_mechanics_bad_input_is_one_line_exit_2(tmp_path, capsys, text, msg):
    f = tmp_path / "rel.csv"
    f.write_text(text)
    rc = pipeline.main(["identify-mechanics", "--data", str(f), "--json"])
    cap = capsys.readouterr()
    assert rc == 2 and msg in cap.err and str(f) in cap.err and cap.err.count("\n") == 1, cap.err
    assert cap.out == ""


def _check_identify_mechanics_command(tmp_path, capsys):
    f = tmp_path / "release.csv"
    rows = ["record,t_s,x_m"]
    for n, (t, x, _) in enumerate(_release_records(seed=5)):
        rows += [f"r{n},{float(a)!r},{float(b)!r}" for a, b in zip(t, x, strict=True)]
    f.write_text("\n".join(rows) + "\n")
    rc = pipeline.main(["identify-mechanics", "--data", str(f), "--json"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    r = json.loads(cap.out)
    assert set(r["parameters"]) == {"m_kg", "k_N_per_m", "b_N_s_per_m", "F_v_N"}
    assert r["given"] == ["k_N_per_m"] and r["fit_percent"] >= 97
    for k in ("m_kg", "b_N_s_per_m", "F_v_N"):
        assert abs(r["parameters"][k] / getattr(MECH_TRUTH, k) - 1) < 0.02, k


def test_identify_mechanics_command(tmp_path, capsys):
    _check_identify_mechanics_command(tmp_path, capsys)


def test_identify_mechanics_command_check_fails_with_the_optimiser_switched_off(tmp_path, capsys, no_op_optimiser):
    with pytest.raises(AssertionError):
        _check_identify_mechanics_command(tmp_path, capsys)


def test_the_lookup_csvs_are_wide_plain_tables_that_pandas_and_numpy_read_as_the_netcdf_has_them(tmp_path):
    """One CSV per table: a plain header (the first axis' name with the table's unit, then AXIS=VALUE columns),
    one row per first-axis value; pandas and numpy.genfromtxt read them without options, equal to the tables."""
    import pandas as pd

    p = TABLE_B1["opener"]
    gap, cur, X, Ic = _grid_arrays()
    lt = build_lookup("opener", gap, cur, flux_linkage(p, X, Ic), force(p, X, Ic), gap_offset_m=SEAT_OFFSET_M,
                      resolution=LookupResolution(n_gap=31, n_cur=21, n_lam=41, pos_n_cur=15, pos_n_lam=25))
    files = write_lookup(lt, str(tmp_path))
    with open(files["csv_metadata"], encoding="utf-8") as fh:
        meta = json.load(fh)
    for name, (a0, x0, a1, x1, v, units) in lt.tables().items():
        path = files["csv"][name]
        assert meta["tables"][name] == {"file": os.path.basename(path), "axis0": a0, "axis1": a1, "units": units}
        df = pd.read_csv(path)
        assert df.columns[0] == f"{a0}|{name}_{units}" and df.shape == (x0.size, x1.size + 1)
        assert np.allclose([float(c.split("=")[1]) for c in df.columns[1:]], x1, rtol=1e-9)
        assert all(c.startswith(f"{a1}=") for c in df.columns[1:])
        assert np.allclose(df.iloc[:, 0].to_numpy(), x0, rtol=1e-9)
        assert np.allclose(df.iloc[:, 1:].to_numpy(), v, rtol=1e-9, atol=1e-300, equal_nan=True)
        arr = np.genfromtxt(path, delimiter=",", skip_header=1)
        assert np.allclose(arr[:, 1:], v, rtol=1e-9, equal_nan=True)
    bounds = pd.read_csv(files["csv"]["position_bounds"])
    assert np.allclose(bounds.position_lam_hi_Wb, lt.pos_lam_hi, rtol=1e-9)
    assert np.allclose(bounds.current_A, lt.pos_cur, rtol=1e-9)


def test_repeated_bench_points_are_kept_and_their_spread_is_reported(table_dir, tmp_path, capsys):
    """Repeated measurements and up/down sweeps are normal bench data: every reading is compared, and validate
    reports how far the repeats of a point lie apart (the bench's repeatability)."""
    f = tmp_path / "rep.csv"
    f.write_text("gap_mm,current_A,force_N\n0.5,5,100\n1.0,5,60\n0.5,5,104\n0.5,5,101\n1.0,5,61.5\n2.0,8,40\n")
    rc = pipeline.main(["validate", "--measured", str(f), "--tables", str(table_dir), "--out", str(tmp_path / "o"),
                        "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and s["points"] == 6
    rep = s["repeats"]
    assert rep == {"points": 3, "readings": 6, "repeated_points": 2, "max_spread_N": 4.0, "mean_spread_N": 2.75}


def test_a_spreadsheet_export_is_read_as_the_plain_file_is(tmp_path):
    """';'- and tab-separated exports and a capitalised header ('Gap_mm') give the same points as the plain
    comma file; a unit whose case changes its meaning ('gap_MM', 'force_n') and a decimal comma say so."""
    from fit.csvio import DataError, read_force_csv

    rows = [(0.5, 5.0, 100.0, "opener"), (1.0, 2.5, 60.0, "closer"), (0.25, 7.0, 300.0, "opener")]
    plain = tmp_path / "plain.csv"
    plain.write_text("gap_mm,current_A,force_N,magnet\n" + "".join(f"{g},{i},{F},{m}\n" for g, i, F, m in rows))
    ref = read_force_csv(str(plain))
    for name, sep, head in (("semi", ";", "Gap_mm;Current_A;Force_N;Magnet"),
                            ("tab", "\t", "gap_mm\tcurrent_A\tforce_N\tmagnet")):
        f = tmp_path / f"{name}.csv"
        f.write_text(head + "\n" + "".join(sep.join(map(str, r)) + "\n" for r in rows))
        got = read_force_csv(str(f))
        for k in ("gap_mm", "current_A", "force_N", "magnet"):
            assert np.array_equal(got[k], ref[k]), (name, k)
    for head, msg in (("gap_MM,current_A,force_N", "unit symbols are case-sensitive; write 'gap_mm'"),
                      ("gap_mm,current_A,force_n", "write 'force_N'")):
        f = tmp_path / "case.csv"
        f.write_text(head + "\n0.5,5,100\n")
        with pytest.raises(DataError, match=msg):
            read_force_csv(str(f))
    f = tmp_path / "comma.csv"
    f.write_text("gap_mm;current_A;force_N\n0,5;5;100\n")
    with pytest.raises(DataError, match="'0,5' is not a number \\(a decimal comma"):
        read_force_csv(str(f))


def test_validation_statistics_are_given_per_magnet(table_dir, tmp_path, capsys):
    """Opener and closer rows in one file: each magnet's statistics are those of its rows alone."""
    mixed = [(0.49, 20.0, 200.0, "opener"), (1.98, 30.0, 150.0, "opener"), (0.49, 20.0, 90.0, "closer"),
             (0.10, 10.0, 400.0, "closer"), (1.98, 30.0, 80.0, "closer")]
    files = {}
    for name, sel in (("mixed", None), ("opener", "opener"), ("closer", "closer")):
        f = tmp_path / f"{name}.csv"
        f.write_text("gap_mm,current_A,force_N,magnet\n" + "".join(
            f"{g},{i},{F},{m}\n" for g, i, F, m in mixed if sel in (None, m)))
        rc = pipeline.main(["validate", "--measured", str(f), "--tables", str(table_dir), "--out",
                            str(tmp_path / name), "--json"])
        files[name] = json.loads(capsys.readouterr().out)
        assert rc == 0
    by = files["mixed"]["statistics_by_magnet"]
    assert sorted(by) == ["closer", "opener"]
    for m in ("opener", "closer"):
        assert by[m] == files[m]["statistics"], m
    assert by["opener"]["fea"]["all"]["n"] == 2 and by["closer"]["lpm"]["all"]["n"] == 3


@pytest.mark.parametrize("magnet,sign", [("opener", -1), ("closer", 1)])
def test_the_force_against_spring_figure_draws_table_B2s_push_and_the_tables_pull(magnet, sign):
    """Fig. 7.4 style: the spring's line is k (S/2 - g) -+ F_v (the preload toward the opener), zero near mid-
    stroke; each current's curve is the table's valve force at that current."""
    from fem.figures import force_against_spring
    from lpm.mechanics import TABLE_B2
    from lpm.published import HALF_STROKE_M

    ds = synthetic_table(magnet)
    fig = force_against_spring(ds, currents_A=(10.0,))
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    x, y = lines["spring push k y - F_pre"].get_data()
    assert y[0] == pytest.approx(TABLE_B2.k_N_per_m * HALF_STROKE_M + sign * TABLE_B2.F_v_N, rel=1e-12)
    assert np.interp(0.0, -np.asarray(y), np.asarray(x)) == pytest.approx(4.0 + sign * TABLE_B2.F_v_N
                                                                          / TABLE_B2.k_N_per_m * 1e3, rel=1e-6)
    gx, gy = lines["10 A"].get_data()
    turns = json.loads(ds.attrs["geometry_json"])["turns"]
    k = int(np.argmin(np.abs(ds.mmf_At.values - 10.0 * turns)))
    assert ds.mmf_At.values[k] == pytest.approx(10.0 * turns)  # 10 A is on the synthetic grid
    assert np.allclose(gy, ds.force_valve_N.values[:, k], rtol=1e-12)


def test_the_residual_and_error_maps_share_one_colour_scale_and_mark_the_selected_form(table_dir, tmp_path):
    """Every panel of the LPM residual map and of the validation map has the same colour limits (one scale to
    compare them by); the selected form's panel says so; the validation map has a row per magnet."""
    from fem.io import read_tables
    from fit.figures import error_map, fit_residuals
    from fit.identify import fea_table, identify_magnet
    from fit.validate import compare

    t = fea_table(read_tables(str(table_dir / "fea_opener.nc")))
    ident = identify_magnet(t)
    fig = fit_residuals(t, ident.forms, ident.selected)
    from matplotlib.collections import PathCollection, QuadMesh

    panels = fig.axes[:len(ident.forms)]  # then the colour bar's own axes
    meshes = [c for ax in panels for c in ax.collections if isinstance(c, QuadMesh)]
    assert len(meshes) == len(ident.forms) and len({m.get_clim() for m in meshes}) == 1
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert [s for s in titles if "(selected)" in s] == [f"{ident.selected} (selected)"]
    pts = {"row": np.arange(4), "magnet": np.array(["opener", "opener", "closer", "closer"]),
           "gap_mm": np.array([0.1, 1.0, 0.1, 1.0]), "current_A": np.array([5.0, 10.0, 5.0, 10.0]),
           "force_N": np.array([100.0, 50.0, 120.0, 60.0])}
    cols, _ = compare(pts, pts["force_N"] * np.array([1.1, 0.9, 1.3, 1.0]), pts["force_N"] * 0.95)
    fig = error_map(cols)
    scatters = [c for ax in fig.axes for c in ax.collections if isinstance(c, PathCollection)]
    assert len(scatters) == 4 and len({s.get_clim() for s in scatters}) == 1
    assert sorted(ax.get_title().split(",")[0] for ax in fig.axes if ax.get_title()) == ["closer"] * 2 + ["opener"] * 2
