"""``run --actuator plunger``: the plunger family end to end, cached, with its report."""

import json

import pytest

import pipeline


@pytest.mark.slow
def test_the_plunger_run_writes_its_report_and_a_second_run_reuses_every_stage(tmp_path, capsys):
    rc = pipeline.main(["run", "--actuator", "plunger", "--quick", "--out", str(tmp_path), "--json"])
    s = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(s["stages"].values()) == {"ran"} and len(s["stages"]) == 4
    md = (tmp_path / "report_plunger.md").read_text()
    assert "not a measurement" in md and "first contact" in md and "eddy branch R_e" in md
    html = (tmp_path / "report_plunger.html").read_text()
    assert html.count("data:image/png;base64,") == 2
    stages = json.loads((tmp_path / ".stages.json").read_text())
    v = stages["plunger_validation"]["info"]["statistics"]
    assert v["inductance_H"]["max_abs_error"] < 0.05 and v["armature_flux_Wb"]["max_abs_error"] < 0.05
    assert stages["plunger_transient"]["info"]["energy_balance_error"] < 1e-5
    assert abs(stages["plunger_pullin"]["info"]["relative_difference"]["first_contact_s"]) < 0.03
    fit = stages["plunger_fit"]["info"]  # the LPM fit of the pull-in's P1 tables: the fringing form, on target
    assert fit["selected"] == "fringing" and all(fit["targets_met"].values()), fit
    assert "| fringing (selected) |" in (tmp_path / "report_plunger.md").read_text()
    rc = pipeline.main(["run", "--actuator", "plunger", "--quick", "--out", str(tmp_path), "--json"])
    again = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(again["stages"].values()) == {"cached"}


@pytest.mark.parametrize("args, word", [(["--scheduler", "tcp://127.0.0.1:1"], "belongs to the hinged actuator"),
                                        (["--config", "x.toml"], "config x.toml: cannot read")])
def test_hinged_options_given_to_the_plunger_run_are_one_line_exit_2(tmp_path, capsys, args, word):
    """The scheduler is the hinged sweep's; a config is read (its [plunger] table) and must exist."""
    out = tmp_path / "x"
    rc = pipeline.main(["run", "--actuator", "plunger", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
