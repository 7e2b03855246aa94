"""The plunger family through ``tables`` and ``fit`` (issue 28): its own form, selected by BIC, meets the targets.

The hinged forms leave a force error of 12-18 % RMS on the plunger (docs/plunger.md); the fringing form,
whose fringe permeance changes with the gap, earns its parameters there.  The tables are P1 on 4 gaps here
(the benchmark runs P2 on 12).
"""

import json

import pytest
import xarray as xr

import pipeline


@pytest.fixture(scope="module")
def plunger_fit(tmp_path_factory):
    d = tmp_path_factory.mktemp("plunger")
    assert pipeline.main(["tables", "--actuator", "plunger", "--order", "1", "--gaps", "4", "--out", str(d),
                          "--json"]) == 0
    assert pipeline.main(["fit", "--actuator", "plunger", "--tables", str(d), "--json"]) == 0
    return d


def test_the_fit_selects_the_fringing_form_and_it_meets_the_targets(plunger_fit):
    doc = json.loads((plunger_fit / "lpm_plunger.json").read_text())
    forms = doc["forms"]
    assert doc["selected"] == "fringing" and all(doc["targets_met"].values()), doc["targets_met"]
    assert forms["fringing"]["force_rel_rms"] <= 0.08 and forms["fringing"]["lambda_rel_rms"] <= 0.04
    # with as many parameters as the two-reluctance form, a far lower BIC: it earns them
    assert len(forms["fringing"]["parameters"]) == len(forms["two_reluctance"]["parameters"])
    assert forms["fringing"]["bic"] < forms["two_reluctance"]["bic"] - 100
    assert forms["two_reluctance"]["force_rel_rms"] > 0.08  # the hinged forms do not carry over


def test_the_lookup_tables_reproduce_the_fea_table_and_carry_units(plunger_fit):
    table = xr.load_dataset(plunger_fit / "fea_plunger.nc", engine="h5netcdf")
    lk = xr.load_dataset(plunger_fit / "lookup_plunger.nc", engine="h5netcdf")
    assert table.flux_linkage_Wb.attrs["units"] == "Wb" and table.gap_m.attrs["units"] == "m"
    assert all("units" in lk[v].attrs for v in lk.data_vars)
    lam = lk["flux_linkage"]  # lambda(gap, current): back at the table's own nodes within its interpolation
    g, c = table.gap_m.values[1], table.current_A.values[7]
    got = float(lam.interp({lam.dims[0]: g, lam.dims[1]: c}))
    assert got == pytest.approx(float(table.flux_linkage_Wb.sel(gap_m=g, current_A=c)), rel=2e-3)


@pytest.mark.parametrize("argv, word", [
    (["tables", "--actuator", "plunger", "--magnet", "opener"], "--magnet belongs to the hinged actuator"),
    (["tables", "--actuator", "plunger", "--grid", "quick"], "--grid belongs to the hinged actuator"),
    (["tables", "--gaps", "6"], "--gaps belongs to the plunger actuator"),
    (["tables", "--actuator", "plunger", "--verbose"], "--verbose belongs to the hinged actuator"),
    (["tables", "--actuator", "plunger", "--gaps", "2"], "--gaps 2"),
    (["fit", "--actuator", "plunger", "--magnet", "closer"], "--magnet belongs to the hinged actuator"),
    (["tables", "--actuator", "cylinder"], "invalid choice: 'cylinder'"),
])
def test_bad_family_input_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, argv, word):
    out = tmp_path / "out"
    rc = pipeline.main([*argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and word in err[0] and not out.exists(), err


@pytest.mark.parametrize("tamper, word", [
    (lambda ds: ds.assign(force_N=-ds.force_N), "a force that opens the gap"),
    (lambda ds: ds.assign(flux_linkage_Wb=ds.flux_linkage_Wb.where(ds.gap_m < 1e-3)), "not finite"),
    (lambda ds: ds.assign_attrs(actuator="hinged"), "not a plunger table"),
    (lambda ds: ds.drop_vars("force_N"), "not a plunger table"),
])
def test_a_tampered_plunger_table_is_refused_by_fit_and_pull_in(plunger_fit, tmp_path, capsys, tamper, word):
    ds = tamper(xr.load_dataset(plunger_fit / "fea_plunger.nc", engine="h5netcdf"))
    ds.to_netcdf(tmp_path / "fea_plunger.nc", engine="h5netcdf")
    for argv in (["fit", "--actuator", "plunger", "--tables", str(tmp_path), "--out", str(tmp_path / "fit")],
                 ["pull-in", "--tables", str(tmp_path / "fea_plunger.nc"), "--out", str(tmp_path / "pull")]):
        rc = pipeline.main(argv)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and word in err[0] and "fea_plunger.nc" in err[0], err
    assert not (tmp_path / "fit").exists() and not (tmp_path / "pull").exists()


def test_transient_of_the_plunger_closes_its_energy_books_and_gives_an_eddy_branch(tmp_path, capsys):
    rc = pipeline.main(["transient", "--actuator", "plunger", "--gap-mm", "1", "--end-ms", "0.6", "--out",
                        str(tmp_path), "--json"])
    doc = json.loads(capsys.readouterr().out)
    (case,) = doc["cases"]
    assert rc == 0 and case["gap_m"] == 1e-3 and case["voltage_V"] == 12.0 and case["dt_s"] == pytest.approx(20e-6)
    assert abs(case["energy_balance_error"]) < 1e-5 and 0 < case["eddy_loss_J"] < case["supply_J"]
    assert 50.0 < case["R_e_ohm"] < 1000.0  # a parallel branch far above the 10 ohm coil (197.5 ohm over 4 ms)
    trace = (tmp_path / "transient_plunger.csv").read_text().splitlines()
    assert trace[0] == "gap_mm,t_s,current_A,flux_linkage_Wb" and len(trace) == 1 + 31


@pytest.mark.parametrize("argv, word", [
    (["--magnet", "opener"], "--magnet belongs to the hinged actuator"),
    (["--on-ms", "1"], "--on-ms belongs to the hinged actuator"),
    (["--gap-mm", "6"], "[0.25, 5] mm"),
    (["--voltage-V", "400"], "(0, 100] V"),
])
def test_plunger_transient_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, word):
    out = tmp_path / "out"
    rc = pipeline.main(["transient", "--actuator", "plunger", *argv, "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and word in err[0] and not out.exists(), err


def test_the_config_chooses_the_family_and_its_plunger_dimensions(tmp_path, capsys):
    """[actuator] family = "plunger" without --actuator; fewer turns: the unsaturated inductance goes with N^2."""
    cfg = tmp_path / "plunger.toml"
    cfg.write_text('[actuator]\nfamily = "plunger"\n[plunger]\nturns = 800\n')
    argv = ["static", "--gap-mm", "1", "--current-A", "0.05", "--json"]
    assert pipeline.main([*argv, "--config", str(cfg)]) == 0
    fewer = json.loads(capsys.readouterr().out)
    assert pipeline.main([*argv, "--actuator", "plunger"]) == 0
    library = json.loads(capsys.readouterr().out)
    assert fewer["actuator"] == "plunger"
    assert fewer["inductance_H"] / library["inductance_H"] == pytest.approx((800 / 957) ** 2, rel=2e-3)
    # --actuator wins over the config's family
    assert pipeline.main(["static", "--actuator", "hinged", "--magnet", "opener", "--gap-mm", "1", "--mmf-At", "500",
                          "--config", str(cfg), "--json"]) == 0
    hinged = json.loads(capsys.readouterr().out)
    assert hinged.get("actuator") != "plunger" and hinged["magnet"] == "opener"


@pytest.mark.parametrize("text, word", [
    ('[actuator]\nfamily = "cylinder"\n', "actuator.family 'cylinder'"),
    ('[actuator]\nfamliy = "plunger"\n', "unknown key 'actuator.famliy'"),
    ('[plunger]\nr_armature_m = 13.0e-3\n', "leave no coil window"),      # wider than the bore
    ('[plunger]\nl_pole_m = 30e-3\n', "reach into the armature-side bottom"),  # pole longer than the window
    ('[plunger]\nr_yoke_in_m = 0.0\n', "must be a positive number"),
    ('[plunger]\nturns = 9.5\n', "plunger.turns must be of type int"),
    ('[plunger]\nbore_m = 1e-3\n', "unknown key 'plunger.bore_m'"),
])
def test_a_plunger_config_that_cannot_be_built_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, text, word):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[actuator]\nfamily = "plunger"\n' + text if "actuator" not in text else text)
    out = tmp_path / "out"
    rc = pipeline.main(["tables", "--config", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and word in err[0] and str(cfg) in err[0] and not out.exists(), err


def test_the_table_solved_in_workers_is_the_serial_one_bit_for_bit(plunger_fit, tmp_path):
    """The fixture's table came from a pool of the machine's cores (one gap per task); this one in process."""
    assert pipeline.main(["tables", "--actuator", "plunger", "--order", "1", "--gaps", "4", "--workers", "1",
                          "--out", str(tmp_path), "--json"]) == 0
    serial = xr.load_dataset(tmp_path / "fea_plunger.nc", engine="h5netcdf")
    pooled = xr.load_dataset(plunger_fit / "fea_plunger.nc", engine="h5netcdf")
    for v in ("flux_linkage_Wb", "force_N"):
        assert (serial[v].values == pooled[v].values).all(), v
    assert serial.attrs["newton_iterations"] == pooled.attrs["newton_iterations"]
