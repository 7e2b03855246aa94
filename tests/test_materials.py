from pathlib import Path

import numpy as np
import pytest

from fem.materials import MaterialError, default_materials_dir, load_bh_curve
from lpm.published import MU0, NU0


def write(tmp_path, text, name="X.csv"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("name", ["M400-50A", "M270-35A"])
def test_curve_passes_points_is_c1_and_tends_to_mu0(name):
    c = load_bh_curve(name)
    H, B = np.loadtxt(f"fem/data/{name}.csv", delimiter=",", skiprows=1).T
    # interpolation reproduces the data points (rtol: PCHIP is interpolating, only round-off)
    np.testing.assert_allclose(c.H(B), H, rtol=1e-9, atol=1e-9)
    b = np.linspace(1e-3, 4.0, 20001)
    dh = c.dH(b)
    assert np.all(dh > 0), "H(B) must be strictly increasing (positive differential reluctivity)"
    # C1: no jump in dH/dB larger than what the sampling step implies near the knee
    assert np.max(np.abs(np.diff(dh)) / dh[:-1]) < 0.05
    # slope mu0 far past the table
    np.testing.assert_allclose(c.dH(6.0), NU0, rtol=1e-6)
    # energy density is the integral of H dB (trapezoid on a fine grid, rtol 1e-6)
    bb = np.linspace(0, 2.5, 200001)
    w_num = np.trapezoid(c.H(bb), bb)
    np.testing.assert_allclose(c.energy_density(2.5), w_num, rtol=1e-6)


def test_tangent_coefficient_matches_finite_difference():
    c = load_bh_curve("M400-50A")
    b2 = np.array([0.04, 1.0, 2.25, 3.0, 6.0])
    nu, d = c.nu_d(b2)
    h = 1e-6 * b2
    nup, _ = c.nu_d(b2 + h)
    num, _ = c.nu_d(b2 - h)
    # d = 2 dnu/d(B^2); central difference accurate to ~1e-6 relative here
    np.testing.assert_allclose(d, 2 * (nup - num) / (2 * h), rtol=1e-4)


@pytest.mark.parametrize("text,msg", [
    ("H_A_per_m,B_T\n0,0\n10,0.5\n20,1.0\n30,1.2\n", "at least 5 points"),
    ("H_A_per_m,B_T\n0,0\n10,0.5\n20,1.0\n15,1.2\n40,1.3\n", "H is not strictly increasing"),
    ("H_A_per_m,B_T\n0,0\n10,0.5\n20,1.0\n30,0.9\n40,1.3\n", "B is not strictly increasing"),
    ("H_A_per_m,B_T\n0,0\n10,0.5\n20,nan\n30,1.2\n40,1.3\n", "NaN"),
    ("H,B\n0,0\n10,0.5\n20,1.0\n30,1.2\n40,1.3\n", "header"),
    ("H_A_per_m,B_T\n0,0\n10,0.5\n20,abc\n30,1.2\n40,1.3\n", "not numeric"),
    ("H_A_per_m,B_T\n1,0\n10,0.5\n20,1.0\n30,1.2\n40,1.3\n", "first point"),
])
def test_bad_curves_are_rejected_with_a_reason(tmp_path, text, msg):
    write(tmp_path, text)
    with pytest.raises(MaterialError, match=msg):
        load_bh_curve("X", str(tmp_path))


def _scaled_curve(tmp_path, b_scale=1.0, h_scale=1.0, name="S"):
    lines = Path(default_materials_dir(), "M400-50A.csv").read_text(encoding="utf-8").splitlines()
    out = [lines[0]] + [f"{float(h) * h_scale!r},{float(b) * b_scale!r}" for h, b in (r.split(",") for r in lines[1:])]
    write(tmp_path, "\n".join(out) + "\n", f"{name}.csv")
    return name


def test_a_curve_scaled_to_kilotesla_is_refused(tmp_path):
    """Issue 15: a curve in mT read as T (or B x 1000) passed; now its last point is out of range."""
    with pytest.raises(MaterialError, match="beyond a soft magnetic material"):
        load_bh_curve(_scaled_curve(tmp_path, b_scale=1000.0), str(tmp_path))


def test_a_curve_that_stops_before_saturating_is_refused(tmp_path):
    write(tmp_path, "H_A_per_m,B_T\n0,0\n10,0.5\n20,1.0\n30,1.2\n40,1.3\n", "steep.csv")
    with pytest.raises(MaterialError, match="must reach saturation"):
        load_bh_curve("steep", str(tmp_path))
    load_bh_curve(_scaled_curve(tmp_path), str(tmp_path))  # the shipped curve itself passes


@pytest.mark.parametrize("name", ["../M400-50A", "/etc/passwd", "a/b", "", ".hidden"])
def test_material_names_are_names_not_paths(name):
    with pytest.raises(MaterialError, match="material name"):
        load_bh_curve(name)


def test_a_curve_that_is_not_utf8_is_one_clear_error(tmp_path):
    (tmp_path / "L1.csv").write_bytes("H_A_per_m,B_T\n0,0\n".encode() + "\xb5".encode("latin-1") + b"\n")
    with pytest.raises(MaterialError, match="not UTF-8"):
        load_bh_curve("L1", str(tmp_path))


def test_a_utf8_bom_is_accepted(tmp_path):
    text = Path(default_materials_dir(), "M400-50A.csv").read_text(encoding="utf-8")
    (tmp_path / "BOM.csv").write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_bh_curve("BOM", str(tmp_path)).b_end > 2.0


def test_mu0_constant_is_the_si_value():
    assert abs(MU0 - 1.25663706212e-6) / MU0 < 1e-9
