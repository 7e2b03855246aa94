"""The eddy-current LPM of one magnet, identified from a transient FEA run (docs/theory.md §5, beyond the thesis).

A coil-referred resistance R_e in parallel with the magnetising branch (``lpm.circuit``):
fitted to the FEA current trace (:func:`fit_eddy_resistance`), and estimated from the FEA's
eddy loss (:func:`eddy_resistance_from_loss`).  :func:`compare_case` runs the transient FEA and
sets the hybrid LPM-FEA model, the analytic LPM and the hybrid model with the eddy branch beside it.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize_scalar

from fem.static import StaticModel
from fem.transient import run_transient, static_curve
from geometry.params import MagnetGeometry
from lpm.circuit import CircuitCurve, Waveform, lpm_curve, peaks, simulate_circuit
from lpm.saturable import TABLE_B1

__all__ = ["eddy_resistance_from_loss", "fit_eddy_resistance", "compare_case"]


def eddy_resistance_from_loss(t_s: np.ndarray, lambda_Wb: np.ndarray, eddy_loss_J: float) -> float:
    """R_e that dissipates the FEA's eddy loss for the FEA's flux trace: int(lambda'^2) dt / W_eddy."""
    lam_dot = np.diff(lambda_Wb) / np.diff(t_s)
    return float(np.sum(lam_dot ** 2 * np.diff(t_s)) / eddy_loss_J)


#: Search range of the trace fit [Ω] and what makes it count as identified.
R_E_RANGE_OHM = (0.05, 1e5)
MIN_IMPROVEMENT = 0.05  # the eddy branch must cut the RMS current error by at least 5 %
EDGE_MARGIN = 0.02      # ... with the optimum at least 2 % (in ln R_e) inside the search range


def fit_eddy_resistance(curve: CircuitCurve, R_ohm: float, waveform: Waveform, t_ref: np.ndarray, i_ref: np.ndarray,
                        dt_s: float = 2e-6) -> dict:
    """R_e minimising the RMS difference to a reference (FEA) current trace, and whether the trace identifies it.

    The trace identifies R_e only if the eddy branch explains part of the difference between the
    quasi-static hybrid model and the reference: the optimum must lie inside the search range (not at
    its open-circuit end, where R_e -> infinity is the model without eddy currents) and cut the RMS
    error by :data:`MIN_IMPROVEMENT`.  Otherwise ``R_e_ohm`` is None and ``identified`` false; the
    loss-based estimate (:func:`eddy_resistance_from_loss`) stands on its own.
    """

    def rms(R_e: float):
        s = simulate_circuit(curve, R_ohm, waveform, dt_s, R_e_ohm=R_e)
        return float(np.sqrt(np.mean((np.interp(t_ref, s["t"], s["i"]) - i_ref) ** 2)))

    lo, hi = np.log(R_E_RANGE_OHM[0]), np.log(R_E_RANGE_OHM[1])
    r = minimize_scalar(lambda q: rms(float(np.exp(q))), bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
    without = rms(None)
    inside = lo + EDGE_MARGIN * (hi - lo) < r.x < hi - EDGE_MARGIN * (hi - lo)
    improvement = 1.0 - float(r.fun) / without if without > 0 else 0.0
    identified = bool(r.success and inside and improvement >= MIN_IMPROVEMENT)
    reason = ("identified" if identified else
              "not identified: the optimum lies at the edge of the search range" if not inside else
              f"not identified: the eddy branch cuts the RMS current error by only {improvement:.1%}")
    return {"R_e_ohm": float(np.exp(r.x)) if identified else None, "R_e_trace_optimum_ohm": float(np.exp(r.x)),
            "rms_current_error_A": float(r.fun), "rms_current_error_without_A": without,
            "improvement": improvement, "identified": identified, "identification_note": reason,
            "converged": bool(r.success)}


def compare_case(model: StaticModel, geom: MagnetGeometry, magnet: str, waveform: Waveform, dt_s: float = 10e-6,
                 theta: float = 0.5) -> tuple[dict, dict]:
    """Transient FEA vs hybrid LPM-FEA vs analytic LPM, and the eddy-current LPM fitted to the FEA.

    Returns (summary, traces): the JSON-ready comparison, and the time series ``fea``
    (:class:`fem.transient.TransientResult`), ``hybrid``, ``lpm``, ``hybrid_eddy`` (circuit traces).
    """
    t0 = time.perf_counter()
    fea = run_transient(model, geom, waveform, dt_s=dt_s, theta=theta)
    t_fea = time.perf_counter() - t0
    ci, cl, cF = static_curve(model, geom)
    curve = CircuitCurve(ci, cl, cF)
    gap = model.md.gap_m
    hyb = simulate_circuit(curve, geom.resistance_ohm, waveform)
    lpm = simulate_circuit(lpm_curve(TABLE_B1[magnet], gap), geom.resistance_ohm, waveform)
    eddy = fit_eddy_resistance(curve, geom.resistance_ohm, waveform, fea.t_s, fea.i_A)
    eddy["R_e_from_loss_ohm"] = eddy_resistance_from_loss(fea.t_s, fea.lambda_Wb, fea.energy["eddy_loss_J"])
    eddy["identification"] = ("R_e_ohm: least-squares fit of the hybrid+eddy current trace to the FEA trace "
                              "(None when the trace does not identify it); R_e_from_loss_ohm: int(lambda'^2)dt / "
                              "FEA eddy loss (what the controller simulation's plant uses)")
    R_e = eddy["R_e_ohm"] if eddy["R_e_ohm"] is not None else eddy["R_e_from_loss_ohm"]
    hyb_e = simulate_circuit(curve, geom.resistance_ohm, waveform, R_e_ohm=R_e)
    p_fea = peaks(fea.t_s, fea.i_A, fea.force_valve_N)
    out = {"magnet": magnet, "gap_mm": gap * 1e3, "waveform": waveform.label, "dt_s": dt_s,
           "scheme": "cn" if theta == 0.5 else ("be" if theta == 1.0 else f"theta={theta}"),
           "fea": {**p_fea, "eddy_loss_J": fea.energy["eddy_loss_J"],
                   "energy_balance_error": fea.energy["balance_error"], "energy": fea.energy,
                   "newton_iterations": int(fea.newton_iterations.sum()), "steps": int(fea.t_s.size - 1),
                   "step_retries": fea.retries, "wall_time_s": round(t_fea, 2)},
           "hybrid": peaks(hyb["t"], hyb["i"], hyb["F"]),
           "lpm": peaks(lpm["t"], lpm["i"], lpm["F"]),
           "hybrid_with_eddy_lpm": peaks(hyb_e["t"], hyb_e["i"], hyb_e["F"]),
           "eddy_lpm": eddy}
    for k in ("hybrid", "lpm", "hybrid_with_eddy_lpm"):
        out[k]["relative_to_fea"] = {q: out[k][q] / p_fea[q] - 1 for q in ("peak_current_A", "peak_force_valve_N")}
    return out, {"fea": fea, "hybrid": hyb, "lpm": lpm, "hybrid_eddy": hyb_e}
