"""The shared numerical kernels of lpm/numerics.py against scipy and numpy over their whole input range."""

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator
from scipy.optimize import brentq

from lpm.numerics import bilinear, bilinear_cell, bisect, linear, linear_cell, log_gap_index, rk4_step_scalar


def _table(rng, nx=13, ny=9):
    x0, dx, y0, dy = -0.7, 0.31, 2.0, 0.45
    xs, ys = x0 + dx * np.arange(nx), y0 + dy * np.arange(ny)
    return x0, dx, y0, dy, xs, ys, rng.normal(size=(nx, ny))


def test_bilinear_equals_scipys_regular_grid_interpolator_inside_and_clamps_outside():
    """Inside the grid: scipy's linear RegularGridInterpolator to round-off; outside: the value at the
    nearest edge point (the tables clamp, they never extrapolate).
    """
    rng = np.random.default_rng(0)
    x0, dx, y0, dy, xs, ys, T = _table(rng)
    x, y = rng.uniform(xs[0], xs[-1], 2000), rng.uniform(ys[0], ys[-1], 2000)
    x[:13], y[:9] = xs, ys  # every grid line, the last ones included
    ref = RegularGridInterpolator((xs, ys), T, method="linear")(np.column_stack([x, y]))
    np.testing.assert_allclose(bilinear(x0, dx, y0, dy, T, x, y), ref, rtol=1e-12, atol=1e-12)
    xo, yo = rng.uniform(xs[0] - 2, xs[-1] + 2, 500), rng.uniform(ys[0] - 2, ys[-1] + 2, 500)
    clamped = RegularGridInterpolator((xs, ys), T)(np.column_stack([np.clip(xo, xs[0], xs[-1]),
                                                                    np.clip(yo, ys[0], ys[-1])]))
    np.testing.assert_allclose(bilinear(x0, dx, y0, dy, T, xo, yo), clamped, rtol=1e-12, atol=1e-12)


def test_the_scalar_cells_are_the_vectorised_lookups_bit_for_bit():
    """bilinear_cell on row lists and on a 2-D array, and linear_cell, give the vectorised functions' numbers
    at fractional indices over the whole range, including beyond both ends.
    """
    rng = np.random.default_rng(1)
    x0, dx, y0, dy, xs, ys, T = _table(rng)
    nx, ny = T.shape
    rows = [list(map(float, r)) for r in T]
    u, w = rng.uniform(-2, nx + 1, 3000), rng.uniform(-2, ny + 1, 3000)
    want = bilinear(0.0, 1.0, 0.0, 1.0, T, u, w)
    got_rows = np.array([bilinear_cell(rows, a, b, nx, ny) for a, b in zip(u, w, strict=True)])
    got_arr = np.array([bilinear_cell(T, a, b, nx, ny) for a, b in zip(u, w, strict=True)])
    np.testing.assert_array_equal(got_rows, want)
    np.testing.assert_array_equal(got_arr, want)
    v = T[:, 0]
    np.testing.assert_array_equal([linear_cell(list(v), a, nx) for a in u], linear(0.0, 1.0, v, u))
    np.testing.assert_allclose(linear(0.0, 1.0, v, u), np.interp(u, np.arange(nx), v), rtol=1e-13, atol=1e-14)


def test_log_gap_index_inverts_the_logarithmic_axis_and_clamps():
    off, n = 0.1e-3, 40
    lg = np.linspace(math.log(off), math.log(8e-3 + off), n)
    gaps = np.exp(lg) - off
    idx = [log_gap_index(g, 0.0, lg[0], lg[1] - lg[0], off, n) for g in gaps]
    np.testing.assert_allclose(idx, np.arange(n), atol=1e-9)
    mid = math.sqrt((gaps[3] + off) * (gaps[4] + off)) - off  # geometric midpoint: index 3.5
    assert log_gap_index(mid, 0.0, lg[0], lg[1] - lg[0], off, n) == pytest.approx(3.5, abs=1e-9)
    assert log_gap_index(-1e-3, 0.0, lg[0], lg[1] - lg[0], off, n) == 0.0
    assert log_gap_index(1.0, 0.0, lg[0], lg[1] - lg[0], off, n) == n - 1.0


def test_bisect_brackets_brents_root():
    f = math.tanh
    for target in (-0.9, -0.2, 0.0, 0.5, 0.93):
        lo, hi = bisect(f, target, -3.0, 3.0, 50)
        root = brentq(lambda x, t=target: f(x) - t, -3.0, 3.0, xtol=1e-15)
        assert lo <= root <= hi and hi - lo < 1e-13


def test_rk4_scalar_step_converges_at_fourth_order():
    """y' = -2 t y^2 (y(0) = 1, y = 1/(1 + t^2)): the error at t = 1 falls as h^4."""
    errs, hs = [], [0.1, 0.05, 0.025]
    for h in hs:
        t, y = 0.0, 1.0
        for _ in range(round(1.0 / h)):
            y = rk4_step_scalar(lambda tt, yy: -2 * tt * yy * yy, t, y, h)
            t += h
        errs.append(abs(y - 0.5))
    rate = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert rate == pytest.approx(4.0, abs=0.15), rate


def test_strict_json_writes_non_finite_numbers_as_null_and_says_where_and_what_they_were():
    import json

    from lpm.strict_json import NON_FINITE_KEY, dumps

    doc = {"a": 1.5, "b": [float("nan"), 2, np.float64("inf")], "c": {"d": -np.inf, "e": np.arange(3)},
           "f": "NaN"}
    text = dumps(doc)

    def refuse(token):
        raise ValueError(token)
    back = json.loads(text, parse_constant=refuse)
    assert back["b"] == [None, 2, None] and back["c"] == {"d": None, "e": [0, 1, 2]} and back["f"] == "NaN"
    assert back[NON_FINITE_KEY] == {"b[0]": "nan", "b[2]": "inf", "c.d": "-inf"}
    assert json.loads(dumps({"x": 1.0})) == {"x": 1.0}  # nothing to report: no extra key
    assert json.loads(dumps([float("nan")])) == [None]  # not an object: null without a reason
