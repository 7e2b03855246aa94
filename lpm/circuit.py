r"""Circuit-level models of one magnet at a fixed gap, and the coil voltage waveforms that drive them.

* **hybrid LPM-FEA** (docs/theory.md §8): :math:`\dot\lambda = v - R i`, the current from
  the static FEA curve :math:`i(\lambda)` at this gap, force from :math:`F(i)`;
* the same with the **eddy-current LPM**: a resistance :math:`R_e` (referred
  to the coil) in parallel with the magnetising branch.  The magnetising
  current :math:`i_m = i(\lambda)` sets the field and the force, the terminal
  current is :math:`i = i_m + \dot\lambda/R_e`, the eddy loss
  :math:`\dot\lambda^2/R_e`; hence :math:`\dot\lambda = (v - R i_m)/(1 + R/R_e)`.
  With the diodes blocked (i = 0) the field decays through :math:`R_e`:
  :math:`\dot\lambda = -R_e i_m`.
* the **analytic saturable LPM** (Table B.1): the same circuit with
  :math:`\lambda = \psi(1 - e^{-ig})`.

The H-bridge reversal of the thesis test is modelled as in the FEA: after
``reverse_after_s`` the supply is reversed while i > 0; at i = 0 the diodes block.
:class:`Waveform` is the voltage input of both this circuit and the transient FEA
(``fem.transient``).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PchipInterpolator

from .numerics import rk4_step_scalar
from .published import THESIS_PULSE_ON_S, THESIS_PULSE_V
from .saturable import SaturableParams, flux_linkage, force

__all__ = ["Waveform", "thesis_waveform", "constant_waveform", "CircuitCurve", "lpm_curve", "simulate_circuit",
           "peaks"]


@dataclass(frozen=True)
class Waveform:
    """Coil voltage v(t) [V]: piecewise linear points, optionally a diode reversal phase.

    ``reverse_after_s``: from this time on the bridge applies ``reverse_V``
    only while i > 0; when the current reaches zero the diodes block (open circuit).
    """

    t_s: np.ndarray
    v_V: np.ndarray
    reverse_after_s: float | None = None
    reverse_V: float = 0.0
    end_s: float = 3.5e-3
    label: str = ""

    def __call__(self, t: float) -> float:
        """Voltage [V] at time ``t`` [s] (at the reversal instant itself: the value before it)."""
        if self.reverse_after_s is not None and t > self.reverse_after_s + 1e-15:
            return self.reverse_V
        return _interp(t, self.t_s, self.v_V)

    def after(self, t: float) -> float:
        """Voltage [V] just after ``t`` [s]: the reversal's value from its instant on.

        A time step that starts at the reversal sees the reversed voltage over its whole length: a
        trapezoid (Crank-Nicolson) step must take the one-sided values inside the step, not the average
        of the voltages before and after the jump.
        """
        if self.reverse_after_s is not None and t >= self.reverse_after_s - 1e-15:
            return self.reverse_V
        return _interp(t, self.t_s, self.v_V)


def _interp(x: float, xp, fp) -> float:
    """``np.interp`` at one point with numpy's own arithmetic (its call costs ~3 us, called 10^5 times a run)."""
    n = len(xp)
    if not x >= xp[0]:  # below the first point (or NaN: numpy's left value too)
        return float(fp[0]) if x == x else float("nan")
    if x >= xp[n - 1]:
        return float(fp[n - 1])
    j = bisect_right(xp, x) - 1
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return float(slope * (x - xp[j]) + fp[j])


def thesis_waveform(voltage_V: float = THESIS_PULSE_V, on_s: float = THESIS_PULSE_ON_S,
                    end_s: float = 3.5e-3) -> Waveform:
    """+V held ``on_s`` [s], then -V while i > 0, then open (thesis Sec. 4.3.2, 7.2.2)."""
    return Waveform(np.array([0.0, on_s]), np.array([voltage_V, voltage_V]), reverse_after_s=on_s,
                    reverse_V=-voltage_V, end_s=end_s, label=f"{voltage_V:g} V for {on_s * 1e3:g} ms, then reversal")


def constant_waveform(voltage_V: float, end_s: float) -> Waveform:
    """Return a constant ``voltage_V`` [V] until ``end_s`` [s] (no reversal)."""
    return Waveform(np.array([0.0, end_s]), np.array([voltage_V, voltage_V]), end_s=end_s, label=f"{voltage_V:g} V")


class _ScalarPchip:
    """Scalar evaluation of a :class:`scipy.interpolate.PchipInterpolator`, bit for bit, without its call overhead.

    The circuit integrators evaluate one point at a time (~10^5 calls per run), where
    ``PPoly.__call__``'s array handling costs ~10 us a call.  The interval search (the right-hand interval at a
    breakpoint, the end intervals beyond the ends) and the sum ``c3 + c2 s + c1 s^2 + c0 s^3`` accumulated in
    scipy's own order (``_ppoly.evaluate_poly1``) are repeated here, so the values are identical.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray):
        pp = PchipInterpolator(x, y, extrapolate=True)
        self.x = [float(v) for v in pp.x]
        self.c = [tuple(float(v) for v in pp.c[::-1, j]) for j in range(pp.c.shape[1])]  # lowest power first
        self.last = len(self.c) - 1

    def __call__(self, t: float) -> float:
        """Value at the scalar ``t``."""
        j = min(max(bisect_right(self.x, t) - 1, 0), self.last)
        s = t - self.x[j]
        res, z = 0.0, 1.0
        for ck in self.c[j]:
            res = res + ck * z * 1.0
            z *= s
        return res


class CircuitCurve:
    """Monotone lambda(i) and F(i) of one gap (i >= 0), with the inverse i(lambda)."""

    def __init__(self, current_A: ArrayLike, lambda_Wb: ArrayLike, force_N: ArrayLike):
        i = np.concatenate([[0.0], np.asarray(current_A, float)])
        lam = np.concatenate([[0.0], np.asarray(lambda_Wb, float)])
        F = np.concatenate([[0.0], np.asarray(force_N, float)])
        self.i_max = float(i[-1])
        self._lam = _ScalarPchip(i, lam)
        # the inverse on the strictly increasing part: a saturating model's lambda(i) turns flat to round-off
        rising = np.concatenate([[True], np.diff(lam) > 1e-12 * max(lam.max(), 1e-300)])
        self._inv = _ScalarPchip(lam[rising], i[rising])
        self._F = _ScalarPchip(i, F)

    def current(self, lam: float):
        """i(lambda) [A]."""
        return self._inv(max(float(lam), 0.0))

    def flux(self, i: float):
        """lambda(i) [Wb]."""
        return self._lam(float(i))

    def force(self, i: float):
        """Valve force F(i) [N]."""
        return self._F(max(float(i), 0.0))


def lpm_curve(p: SaturableParams, gap_m: float, i_max: float = 100.0, n: int = 400) -> CircuitCurve:
    """Return the saturable LPM's curves at valve gap ``gap_m`` [m] up to ``i_max`` [A]."""
    i = np.linspace(i_max / n, i_max, n)
    return CircuitCurve(i, flux_linkage(p, gap_m, i), force(p, gap_m, i))


def simulate_circuit(curve: CircuitCurve, R_ohm: float, waveform: Waveform, dt_s: float = 1e-6,
                     R_e_ohm: float | None = None):
    """Fixed-step RK4 of the coil circuit with the H-bridge logic; returns dict of arrays."""
    t_end = waveform.end_s
    n = int(np.ceil(t_end / dt_s))
    t = np.linspace(0.0, n * dt_s, n + 1)
    lam = 0.0
    mode = "voltage"
    out = {k: np.zeros(n + 1) for k in ("i", "im", "lam", "F", "v")}

    def rate(lam: float, tt: float, mode: int, im: float | None = None, v: float | None = None):
        im = curve.current(lam) if im is None else im
        if mode == "open":
            return 0.0  # handled by the exact decay below
        v = waveform(tt) if v is None else v
        if R_e_ohm:
            return (v - R_ohm * im) / (1 + R_ohm / R_e_ohm)
        return v - R_ohm * im

    def terminal(lam: float, tt: float, mode: int):
        im = curve.current(lam)
        if mode == "open":
            return 0.0, im
        return (im + rate(lam, tt, mode, im) / R_e_ohm if R_e_ohm else im), im

    for k in range(n + 1):
        tt = t[k]
        i, im = terminal(lam, tt, mode)
        out["i"][k], out["im"][k], out["lam"][k] = i, im, lam
        out["F"][k] = curve.force(im)
        out["v"][k] = 0.0 if mode == "open" else waveform(tt)
        if k == n:
            break
        h = dt_s
        if mode == "open":
            # lambda' = -R_e i_m(lambda): stiff; exact exponential decay with the secant inductance
            if R_e_ohm and lam > 0:
                L_sec = lam / max(curve.current(lam), 1e-12)
                lam = lam * float(np.exp(-h * R_e_ohm / L_sec))
            else:
                lam = 0.0
            continue
        # the step's voltage is the one inside it: at its start the value just after tt (a reversal at tt acts
        # over the whole step), elsewhere v(t), which at the step's end is the value before a jump there
        v_start = waveform.after(tt)
        new = rk4_step_scalar(lambda tq, y, mode=mode, t0=tt, v0=v_start: rate(y, tq, mode, v=v0 if tq == t0 else None),
                              tt, lam, h)
        if mode == "voltage" and waveform.reverse_after_s is not None and tt >= waveform.reverse_after_s:
            i_new, _ = terminal(new, tt + h, mode)
            if i_new <= 0.0:
                mode = "open"
                if not R_e_ohm:
                    new = 0.0
        lam = max(new, 0.0)
    out["t"] = t
    return out


def peaks(t: np.ndarray, i: np.ndarray, F: np.ndarray) -> dict:
    """Peak current [A], its time [s] and peak valve force [N] of a trace."""
    k = int(np.argmax(i))
    return {"peak_current_A": float(i[k]), "time_to_peak_current_s": float(t[k]),
            "peak_force_valve_N": float(np.max(F))}


