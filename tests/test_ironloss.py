"""The iron's hysteresis loss per pulse (fem/ironloss.py): the Tellinen model against its own limiting loop,
the unipolar loops it predicts, and the loss curve of a magnet keyed by flux linkage."""

import dataclasses

import numpy as np
import pytest

from clapper_cli.transient import IRON_LOSS_CURRENTS_A
from fem import SolverSettings
from fem.driver import magnet_model, materials_for
from fem.ironloss import EVERETT, hysteresis_curve, limiting_loop, tellinen_path, unipolar_loop
from geometry import MeshSettings, default_opener

STEEL = EVERETT["M400-50A"]


def test_the_tellinen_model_runs_along_the_limiting_loop_and_encloses_its_area():
    """From negative saturation up to +Hsat and back, the model follows the limiting branches (k = 1 there), so
    the area of its path is the area between the branches, an independent integral of the Everett function."""
    H = np.linspace(-STEEL.Hsat, STEEL.Hsat, 4001)
    R, F = limiting_loop(H, STEEL)
    between = np.trapezoid(F - R, H)
    path = np.concatenate([H, H[-2::-1]])
    B = tellinen_path(path, STEEL, B0=float(R[0]))
    area = np.sum(0.5 * (path[1:] + path[:-1]) * np.diff(B))
    assert area == pytest.approx(between, rel=0.02)
    # the library's fit of the grade: a major loop of ~1.4 T and a quasi-static loss of 2.2 W/kg at 50 Hz
    # (M400-50A guarantees at most 4.0 W/kg total at 1.5 T, 50 Hz, of which hysteresis is about half)
    assert 1.35 < B.max() < 1.5 and 1.5 < between / 7650 * 50 < 3.0
    assert abs(B[-1] - B[0]) < 2e-3  # the loop closes


@pytest.mark.parametrize("H_pk", [15.0, 30.0, 100.0, 400.0])
def test_a_pulse_whose_flux_returns_to_zero_settles_inside_the_symmetric_loop(H_pk):
    """The pulse loop (0 <= B <= B_pk, the field going negative on the way down) ratchets onto one loop; it is
    bounded by the symmetric loop of the same peak field, and its area does not depend on the field step or
    on how tightly it is settled."""
    W, B_pk = unipolar_loop(H_pk, STEEL)
    assert W == pytest.approx(unipolar_loop(H_pk, STEEL, settle_T=1e-5)[0], rel=0.01)
    assert W == pytest.approx(unipolar_loop(H_pk, STEEL, steps=800)[0], rel=0.04)
    sym = np.concatenate([np.linspace(H_pk, -H_pk, 801), np.linspace(-H_pk, H_pk, 801)[1:]])
    b = tellinen_path(np.concatenate([sym] * 40), STEEL)[-len(sym):]
    W_sym = np.sum(0.5 * (sym[1:] + sym[:-1]) * np.diff(b))
    assert 0.0 < W < W_sym and B_pk > 0.0
    with pytest.raises(RuntimeError, match="not settled"):
        unipolar_loop(H_pk, STEEL, max_cycles=1)


@pytest.fixture(scope="module")
def opener_curves():
    g = default_opener()
    mats = materials_for(g)
    settings = dataclasses.replace(SolverSettings(), element_order=1)
    out = {}
    for gap_mm, currents in ((0.05, IRON_LOSS_CURRENTS_A), (1.5, [5.0, 10.0, 15.0, 20.0])):
        model = magnet_model(g, gap_mm * 1e-3, MeshSettings(scale=1.6), settings, mats)
        out[gap_mm] = hysteresis_curve(model, g, mats, currents)
    return out


def test_the_seated_loss_curve_bounds_a_pulse_that_peaks_off_the_seat(opener_curves):
    """The simulation keys each pulse's loss by its peak flux linkage on the seated curve.  At 1.5 mm the same
    flux linkage (reached with 3-5 times the current, with less of the armature saturated) loses less, by at
    most 30 %: the seated figure is an upper estimate, not an exact one."""
    seat, open_ = opener_curves[0.05], opener_curves[1.5]
    assert np.all(np.diff(seat["lambda_Wb"]) > 0) and np.all(np.diff(seat["hysteresis_J"]) > 0)
    checked = 0
    for lam, W in zip(open_["lambda_Wb"], open_["hysteresis_J"], strict=True):
        if 0.04 <= lam <= seat["lambda_Wb"][-1]:
            ratio = W / np.interp(lam, seat["lambda_Wb"], seat["hysteresis_J"])
            assert 0.7 < ratio < 1.0, (lam, ratio)
            checked += 1
    assert checked >= 2
    # the seated opener at its 3 A hold: a few millijoules per pulse (~1.3 kg of iron at ~1 T, ~70 J/m^3)
    assert 2e-3 < np.interp(3.0, seat["current_A"], seat["hysteresis_J"]) < 2e-2
