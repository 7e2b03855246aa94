"""The plunger's pull-in stroke (clapper_control/pullin.py, ``pipeline.py pull-in``)."""

import json
import math

import numpy as np
import pytest
import xarray as xr

import pipeline
from clapper_control.pullin import PullInSettings, TableActuator, figures_of_merit, pull_in
from fit.io import PLUNGER_TRANSIENT_FILE, plunger_transient_document
from fit.reference import plunger_pullin_reference
from lpm.atomic import write_text_atomic


def _linear_tables(L_H=0.04, k_N_per_A2=0.0):
    gap = np.geomspace(0.25e-3, 5e-3, 8)
    cur = np.linspace(0.0, 2.0, 11)
    lam = L_H * np.outer(np.ones_like(gap), cur)
    F = -k_N_per_A2 * np.outer(np.ones_like(gap), cur ** 2)
    return TableActuator(gap, cur, lam, F)


def test_a_constant_inductance_without_force_charges_as_an_rl_circuit():
    """i(t) = V/R (1 - exp(-t R / L)) and the armature stays where it is (the flux inversion and the circuit)."""
    act = _linear_tables()
    s = PullInSettings(t_end_s=0.01)
    r = pull_in(act, s)
    want = s.voltage_V / s.resistance_ohm * (1.0 - np.exp(-r["t_s"] * s.resistance_ohm / 0.04))
    np.testing.assert_allclose(r["i_A"], want, atol=1e-6)
    assert np.all(r["x_m"] == s.x_start_m) and r["first_contact_s"] is None


def test_an_eddy_branch_makes_the_parallel_rl_response():
    """With R_e in parallel with the magnetising branch (L): the terminal current jumps to V/(R + R_e), the
    magnetising current rises with tau = L (R + R_e) / (R R_e) to V/R."""
    s = PullInSettings(t_end_s=0.01, eddy_R_ohm=150.0)
    r = pull_in(_linear_tables(), s)
    R, Re, V = s.resistance_ohm, s.eddy_R_ohm, s.voltage_V
    i_m = V / R * (1.0 - np.exp(-r["t_s"] * R * Re / (0.04 * (R + Re))))
    np.testing.assert_allclose(r["i_magnetising_A"], i_m, atol=1e-6)
    np.testing.assert_allclose(r["i_A"], i_m + (V - R * i_m) / (R + Re), atol=1e-6)
    assert r["i_A"][0] == pytest.approx(V / (R + Re))


def test_a_constant_force_moves_the_armature_as_newton_says_until_the_stop():
    """F = -k i^2 with i held by a huge inductance (i ~ 0): no motion; with a current-independent pull the
    armature falls x0 - a t^2 / 2 and reaches the stop at sqrt(2 (x0 - x_min) / a)."""
    gap = np.geomspace(0.25e-3, 5e-3, 8)
    cur = np.linspace(0.0, 2.0, 11)
    act = TableActuator(gap, cur, 0.04 * np.outer(np.ones_like(gap), cur), np.full((8, 11), -2.0))
    s = PullInSettings(mass_kg=0.02, t_end_s=0.02)
    r = pull_in(act, s)
    a = 2.0 / 0.02
    t_stop = math.sqrt(2 * (s.x_start_m - s.x_min_m) / a)
    assert r["first_contact_s"] == pytest.approx(t_stop, rel=2e-3)
    early = r["t_s"] < 0.8 * t_stop
    np.testing.assert_allclose(r["x_m"][early], s.x_start_m - 0.5 * a * r["t_s"][early] ** 2, atol=1e-8)


def test_the_figures_are_read_from_the_librarys_own_trace():
    ref = plunger_pullin_reference()
    f = figures_of_merit(ref["t_s"], ref["x_m"], ref["current_A"], 0.25e-3)
    assert f["first_contact_s"] == pytest.approx(12.6134e-3) and f["current_at_contact_A"] == pytest.approx(0.371242)
    assert f["peak_current_A"] == pytest.approx(0.937532) and f["current_dip_A"] == pytest.approx(0.350822)


@pytest.mark.slow
def test_the_pull_in_on_the_plungers_fea_tables_agrees_with_the_librarys_fea_until_contact(tmp_path, capsys):
    """P1 tables on 8 gaps: the first contact within 2 % of the library's 12.61 ms, the peak current within
    3 %, the current at contact within 10 % (measured +0.4 %, +1.1 %, +6.5 % on the default 12 gaps)."""
    rc = pipeline.main(["pull-in", "--order", "1", "--gaps", "8", "--out", str(tmp_path), "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0
    d = doc["relative_difference"]
    assert abs(d["first_contact_s"]) < 0.02 and abs(d["peak_current_A"]) < 0.03
    assert abs(d["current_at_contact_A"]) < 0.10
    for f in ("fea_plunger.nc", "pullin_plunger.csv", "pullin_plunger.png", "pullin_plunger.json"):
        assert (tmp_path / f).exists(), f
    # the tables read back give the same stroke
    rc = pipeline.main(["pull-in", "--tables", str(tmp_path / "fea_plunger.nc"), "--out", str(tmp_path / "again"),
                        "--json"])
    again = json.loads(capsys.readouterr().out)
    assert rc == 0 and again["ours"] == doc["ours"]
    # simulate --actuator plunger is the same stroke on --model's tables ...
    rc = pipeline.main(["simulate", "--actuator", "plunger", "--model", str(tmp_path), "--out", str(tmp_path / "sim"),
                        "--json"])
    sim = json.loads(capsys.readouterr().out)
    assert rc == 0 and sim["ours"] == doc["ours"] and sim["eddy_R_ohm"] is None
    # ... with the eddy branch of the transient summary's case nearest 1 mm
    write_text_atomic(str(tmp_path / PLUNGER_TRANSIENT_FILE), json.dumps(plunger_transient_document(
        [{"gap_m": 5e-3, "R_e_ohm": 900.0}, {"gap_m": 1.2e-3, "R_e_ohm": 150.0}], {})))
    rc = pipeline.main(["simulate", "--actuator", "plunger", "--model", str(tmp_path), "--out", str(tmp_path / "sim"),
                        "--json"])
    eddy = json.loads(capsys.readouterr().out)
    assert rc == 0 and eddy["eddy_R_ohm"] == 150.0
    assert eddy["ours"]["first_contact_s"] > doc["ours"]["first_contact_s"]  # the eddy currents delay the stroke
    rc = pipeline.main(["simulate", "--actuator", "plunger", "--model", str(tmp_path), "--eddy-R-ohm", "300",
                        "--voltage-V", "14", "--out", str(tmp_path / "sim"), "--json"])
    given = json.loads(capsys.readouterr().out)
    assert rc == 0 and given["eddy_R_ohm"] == 300.0 and given["settings"]["voltage_V"] == 14.0


@pytest.mark.parametrize("args, word", [(["--load-kg", "-1"], "must not be negative"),
                                        (["--voltage-V", "0"], "voltage_V"),
                                        (["--tables", "/no/such.nc"], "no such file"),
                                        (["--gaps", "2"], "--gaps 2"),
                                        (["--identify-eddy", "--eddy-R-ohm", "100"], "give one"),
                                        (["--eddy-R-ohm", "-5"], "eddy_R_ohm"),
                                        (["--identify-eddy", "--conductivity-MS-per-m", "0"], "between 0 and 60")])
def test_pull_in_bad_input_is_one_line_exit_2(tmp_path, capsys, args, word):
    out = tmp_path / "x"
    rc = pipeline.main(["pull-in", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and len(err.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("args, word", [
    (["--actuator", "plunger", "--cycles", "5"], "--cycles belongs to the hinged actuator"),
    (["--actuator", "plunger", "--controller", "pi", "--rpm", "3000"], "--rpm, --controller belongs to the hinged"),
    (["--voltage-V", "12"], "simulate --actuator hinged: --voltage-V belongs to the plunger"),
    (["--actuator", "hinged", "--t-end-ms", "5"], "--t-end-ms belongs to the plunger"),
    (["--actuator", "plunger", "--model", "/no/such/dir"], "no fea_plunger.nc"),
    (["--actuator", "plunger", "--load-kg", "-1"], "must not be negative")])
def test_simulate_plunger_bad_input_is_one_line_exit_2(tmp_path, capsys, args, word):
    """Each family's simulation refuses the other's options before anything is solved or written."""
    out = tmp_path / "x"
    rc = pipeline.main(["simulate", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and len(err.strip().splitlines()) == 1 and not out.exists()


def test_simulate_plunger_refuses_a_damaged_transient_summary(tmp_path, capsys):
    """The eddy branch read back from ``--model`` is checked: another family's summary, or R_e <= 0, is one line."""
    ds = xr.Dataset()  # any file stands for the tables: the summary is read (and refused) first
    ds.to_netcdf(tmp_path / "fea_plunger.nc")
    for doc, word in (({"cases": [{"gap_m": 1e-3, "R_e_ohm": 100.0}]}, "not the plunger's transient summary"),
                      (plunger_transient_document([{"gap_m": 1e-3, "R_e_ohm": -3.0}], {}), "-3.0 ohm"),
                      (plunger_transient_document([{"gap_m": 1e-3}], {}), "no R_e_ohm")):
        (tmp_path / PLUNGER_TRANSIENT_FILE).write_text(json.dumps(doc))
        rc = pipeline.main(["simulate", "--actuator", "plunger", "--model", str(tmp_path), "--out",
                            str(tmp_path / "x")])
        err = capsys.readouterr().err
        assert rc == 2 and word in err and PLUNGER_TRANSIENT_FILE in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "x").exists()
