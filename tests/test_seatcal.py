"""On-line seat calibration: each hold's readings at the known seat recover the flux sensing's scale.

The plant's flux integrators read 3 % low (an RC tolerance the controller does not know); the controller's
model is otherwise the plant's own (the published LPM), so the scale it should find is exactly 0.97.  The
runs start in the closed hold as if the closer had been energised into it from zero current, so that first
hold calibrates the closer before its first stroke (with its integrator reset to the model's seat flux
instead, the first closing lifted off by 5.6 um, over the 5 um tolerance: measured).
"""

import dataclasses

import pytest

from clapper_control import cycle as cycle_module
from clapper_control.config import SimConfig
from clapper_control.seatcal import SeatCalibration, SeatCalibrationSettings
from clapper_control.simulation import Scenario, run_simulation


def test_update_takes_the_first_hold_whole_then_moves_by_its_weight():
    cal = SeatCalibration(SeatCalibrationSettings(weight=0.25))
    assert cal.update(1, [(1.03, 1.0), (1.04, 1.0), (1.02, 1.0)]) == pytest.approx(1.03)
    assert cal.scale[1] == pytest.approx(1.03) and cal.scale[-1] == 1.0
    cal.update(1, [(0.99, 1.0)])
    assert cal.scale[1] == pytest.approx(1.03 + 0.25 * (0.99 - 1.03))
    assert cal.update(1, [(2.0, 1.0)]) is None  # outside the bounds: not a seated armature, nothing moves
    assert cal.scale[1] == pytest.approx(1.02)


def _run(calibrate, monkeypatch):
    scales = []
    finish = cycle_module.CycleSimulation._finish_stroke

    def spy(self, st):
        scales.append(dict(self.seatcal.scale))
        return finish(self, st)

    monkeypatch.setattr(cycle_module.CycleSimulation, "_finish_stroke", spy)
    doc, _ = run_simulation(dataclasses.replace(SimConfig(), seat_calibrate=calibrate), 12, "random:1:5",
                            scenario=Scenario(flux_sensor_gain=0.97))
    landed = [c[m]["landed"] for c in doc["cycles"] for m in ("opener", "closer")]
    return landed, scales[-1], scales[0]


def test_holds_recover_an_integrator_gain_error(monkeypatch):
    landed, scale, first = _run(True, monkeypatch)
    assert scale[1] == pytest.approx(0.97, abs=0.005) and scale[-1] == pytest.approx(0.97, abs=0.005)
    # the closer was calibrated by the first hold, before its first stroke
    assert first[-1] == pytest.approx(0.97, abs=0.005)
    assert all(landed)
    # the same run without the calibration: the error is one a controller must handle (6 of the 24 strokes
    # lost, measured; 8 without the seat confirmation, which hands some of its false seats back)
    landed_off, scale_off, _ = _run(False, monkeypatch)
    assert scale_off == {1: 1.0, -1: 1.0}
    assert landed_off.count(False) >= 4
