r"""Circuit-level models of one magnet at a fixed gap, driven like the transient FEA.

* **hybrid LPM-FEA** (SPEC §8): :math:`\dot\lambda = v - R i`, the current from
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
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator
from scipy.optimize import minimize_scalar

from .saturable import SaturableParams, flux_linkage, force

__all__ = ["CircuitCurve", "lpm_curve", "simulate_circuit", "fit_eddy_resistance", "eddy_resistance_from_loss", "peaks"]


class CircuitCurve:
    """Monotone lambda(i) and F(i) of one gap (i >= 0), with the inverse i(lambda)."""

    def __init__(self, current_A, lambda_Wb, force_N):
        i = np.concatenate([[0.0], np.asarray(current_A, float)])
        lam = np.concatenate([[0.0], np.asarray(lambda_Wb, float)])
        F = np.concatenate([[0.0], np.asarray(force_N, float)])
        self.i_max = float(i[-1])
        self._lam = PchipInterpolator(i, lam, extrapolate=True)
        self._inv = PchipInterpolator(lam, i, extrapolate=True)
        self._F = PchipInterpolator(i, F, extrapolate=True)

    def current(self, lam):
        return float(self._inv(max(lam, 0.0)))

    def flux(self, i):
        return float(self._lam(i))

    def force(self, i):
        return float(self._F(max(i, 0.0)))


def lpm_curve(p: SaturableParams, gap_m: float, i_max=100.0, n=400) -> CircuitCurve:
    i = np.linspace(i_max / n, i_max, n)
    return CircuitCurve(i, flux_linkage(p, gap_m, i), force(p, gap_m, i))


def simulate_circuit(curve: CircuitCurve, R_ohm: float, waveform, dt_s=1e-6, R_e_ohm: float | None = None):
    """Fixed-step RK4 of the coil circuit with the H-bridge logic; returns dict of arrays."""
    t_end = waveform.end_s
    n = int(np.ceil(t_end / dt_s))
    t = np.linspace(0.0, n * dt_s, n + 1)
    lam = 0.0
    mode = "voltage"
    out = {k: np.zeros(n + 1) for k in ("i", "im", "lam", "F", "v")}

    def rate(lam, tt, mode):
        im = curve.current(lam)
        if mode == "open":
            return 0.0  # handled by the exact decay below
        v = waveform(tt)
        if R_e_ohm:
            return (v - R_ohm * im) / (1 + R_ohm / R_e_ohm)
        return v - R_ohm * im

    def terminal(lam, tt, mode):
        im = curve.current(lam)
        if mode == "open":
            return 0.0, im
        return (im + rate(lam, tt, mode) / R_e_ohm if R_e_ohm else im), im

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
        k1 = rate(lam, tt, mode)
        k2 = rate(lam + h / 2 * k1, tt + h / 2, mode)
        k3 = rate(lam + h / 2 * k2, tt + h / 2, mode)
        k4 = rate(lam + h * k3, tt + h, mode)
        new = lam + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if mode == "voltage" and waveform.reverse_after_s is not None and tt >= waveform.reverse_after_s:
            i_new, _ = terminal(new, tt + h, mode)
            if i_new <= 0.0:
                mode = "open"
                if not R_e_ohm:
                    new = 0.0
        lam = max(new, 0.0)
    out["t"] = t
    return out


def peaks(t, i, F) -> dict:
    k = int(np.argmax(i))
    return {"peak_current_A": float(i[k]), "time_to_peak_current_s": float(t[k]),
            "peak_force_valve_N": float(np.max(F))}


def eddy_resistance_from_loss(t_s, lambda_Wb, eddy_loss_J) -> float:
    """R_e that dissipates the FEA's eddy loss for the FEA's flux trace: int(lambda'^2) dt / W_eddy."""
    lam_dot = np.diff(lambda_Wb) / np.diff(t_s)
    return float(np.sum(lam_dot ** 2 * np.diff(t_s)) / eddy_loss_J)


def fit_eddy_resistance(curve: CircuitCurve, R_ohm: float, waveform, t_ref, i_ref, dt_s=2e-6) -> dict:
    """R_e minimising the RMS difference to a reference (FEA) current trace."""

    def rms(R_e):
        s = simulate_circuit(curve, R_ohm, waveform, dt_s, R_e_ohm=R_e)
        return float(np.sqrt(np.mean((np.interp(t_ref, s["t"], s["i"]) - i_ref) ** 2)))

    r = minimize_scalar(lambda q: rms(float(np.exp(q))), bounds=(np.log(0.05), np.log(1e5)), method="bounded",
                        options={"xatol": 1e-3})
    return {"R_e_ohm": float(np.exp(r.x)), "rms_current_error_A": float(r.fun),
            "rms_current_error_without_A": rms(None), "converged": bool(r.success)}
