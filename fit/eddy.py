"""The eddy-current LPM of one magnet, identified from a transient FEA run (docs/theory.md §5, beyond the thesis).

A coil-referred resistance R_e in parallel with the magnetising branch (``lpm.circuit``):
fitted to the FEA current trace (:func:`fit_eddy_resistance`), and estimated from the FEA's
eddy loss (:func:`eddy_resistance_from_loss`).  :func:`compare_case` runs the transient FEA and
sets the hybrid LPM-FEA model, the analytic LPM and the hybrid model with the eddy branch beside it.

The pulse is a poor experiment for R_e (the eddy current is a fraction of a percent of the coil
current and L/R_e is below the time step); :func:`small_signal_eddy` identifies it from the
admittance of a small sine about a bias current at a held gap (:func:`admittance`).
"""

from __future__ import annotations

import time

import numpy as np
import xarray as xr
from scipy.optimize import minimize_scalar

from fem.static import StaticModel
from fem.transient import bias_state, coupled_problem, run_transient, sine_response, static_curve
from geometry.params import MagnetGeometry
from lpm.circuit import CircuitCurve, Waveform, lpm_curve, peaks, simulate_circuit
from lpm.saturable import TABLE_B1

__all__ = ["eddy_resistance_from_loss", "fit_eddy_resistance", "compare_case", "admittance", "small_signal_eddy",
           "eddy_map", "eddy_map_dataset"]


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


#: The small-signal experiment reads its admittance from this many last periods of the sine.
FIT_PERIODS = 2


def _phasor(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    """Return Y of y(t) ~ c0 + c1 t + Re(Y e^{jwt}) by least squares (the drift term absorbs a slow transient)."""
    A = np.column_stack([np.ones_like(t), t - t[0], np.cos(w * t), np.sin(w * t)])
    c = np.linalg.lstsq(A, y, rcond=None)[0]
    return complex(c[2], -c[3])


def admittance(t: np.ndarray, i: np.ndarray, lam: np.ndarray, freq_Hz: float, dt: float,
               fit_periods: int = FIT_PERIODS) -> dict:
    r"""Small-signal admittance :math:`Y = \hat\imath / (j\omega\hat\lambda)` of a sine response over its last periods.

    The samples come from Crank-Nicolson steps of ``dt`` [s], which map the continuous system's frequency
    response at :math:`\omega' = (2/\Delta t)\tan(\omega\Delta t/2)` onto the sampled one (the bilinear
    transform): the admittance is that of :math:`\omega'`, and ``freq_Hz_effective`` says so.  For the
    eddy branch of docs/theory.md §5 (R_e parallel to the magnetising inductance L),
    :math:`Y = 1/R_e + 1/(j\omega L)`.  ``settled``: the relative change of Y against the periods before.
    """
    w = 2.0 * np.pi * freq_Hz
    w_eff = 2.0 / dt * np.tan(w * dt / 2.0)
    per = int(round(1.0 / (freq_Hz * dt)))

    def y_of(sel):
        return _phasor(t[sel], i[sel], w) / (1j * w_eff * _phasor(t[sel], lam[sel], w))

    n = len(t) - 1
    last = slice(n - fit_periods * per, n + 1)
    before = slice(n - 2 * fit_periods * per, n - fit_periods * per + 1)
    Y = y_of(last)
    settled = abs(Y - y_of(before)) / abs(Y) if n >= 2 * fit_periods * per else float("nan")
    return {"Y_S": Y, "freq_Hz_effective": float(w_eff / (2.0 * np.pi)),
            "R_e_ohm": float(1.0 / Y.real) if Y.real > 0 else float("inf"),
            "L_inc_H": float(-1.0 / (w_eff * Y.imag)), "settled": float(settled)}


def small_signal_eddy(model: StaticModel, geom: MagnetGeometry, bias_A: float, freq_Hz: float = 1000.0,
                      amp_fraction: float = 0.02, steps_per_period: int = 100, periods: int = 5,
                      resistivity: dict | None = None) -> dict:
    """R_e and the incremental inductance of ``model``'s gap at ``bias_A`` [A] from a small prescribed sine.

    The amplitude is ``amp_fraction`` of the bias (at least 0.02 A).  Beside the admittance's R_e, the
    loss-based estimate on the same periods: the mean square of the coil EMF over the FEA's mean eddy
    power (the two agree where the parallel branch describes the iron's eddy currents).
    """
    prob = coupled_problem(model, geom, theta=0.5, resistivity=resistivity, tol=1e-10)
    x0 = bias_state(model, geom, bias_A)
    amp = max(amp_fraction * bias_A, 0.02)
    r = sine_response(prob, x0, bias_A, amp, freq_Hz, steps_per_period, periods)
    y = admittance(r["t"], r["i"], r["lam"], freq_Hz, r["dt"])
    m = FIT_PERIODS * steps_per_period  # the fitted periods' steps
    emf = np.diff(r["lam"])[-m:] / r["dt"]
    pe = float(np.mean(r["pe"][-m:]))
    # the EMF's own mean (the drift of a bias that has not quite settled) dissipates nothing in a parallel branch
    ac = emf - emf.mean()
    return {"gap_mm": model.md.gap_m * 1e3, "bias_A": float(bias_A), "amplitude_A": amp, "freq_Hz": freq_Hz,
            "freq_Hz_effective": y["freq_Hz_effective"], "R_e_ohm": y["R_e_ohm"], "L_inc_H": y["L_inc_H"],
            "R_e_from_loss_ohm": float(np.mean(ac ** 2) / pe) if pe > 0 else float("inf"), "settled": y["settled"]}


def eddy_map(points: list[dict]) -> dict:
    """Per magnet the small-signal grid R_e(gap, bias) of :func:`small_signal_eddy` points (each with its ``magnet``).

    The plant's eddy branch is one resistance per magnet (``lpm.circuit``): ``R_e_plant_ohm`` is the map's
    logarithmic mean, and ``R_e_range_ohm`` says how far the map strays from it.
    """
    out = {}
    for magnet in dict.fromkeys(p["magnet"] for p in points):
        pts = [p for p in points if p["magnet"] == magnet]
        gaps = sorted({p["gap_mm"] for p in pts})
        biases = sorted({p["bias_A"] for p in pts})
        at = {(p["gap_mm"], p["bias_A"]): p for p in pts}

        def grid(key, at=at, gaps=gaps, biases=biases):
            return [[float(at[g, b][key]) if (g, b) in at else float("nan") for b in biases] for g in gaps]

        R = np.array(grid("R_e_ohm"))
        ok = np.isfinite(R) & (R > 0)
        out[magnet] = {"gap_mm": gaps, "bias_A": biases, "freq_Hz": float(pts[0]["freq_Hz"]),
                       "R_e_ohm": grid("R_e_ohm"), "R_e_from_loss_ohm": grid("R_e_from_loss_ohm"),
                       "L_inc_H": grid("L_inc_H"),
                       "R_e_plant_ohm": float(np.exp(np.mean(np.log(R[ok])))) if ok.any() else None,
                       "R_e_range_ohm": [float(R[ok].min()), float(R[ok].max())] if ok.any() else None}
    return out


def eddy_map_dataset(emap: dict) -> xr.Dataset:
    """Return the map of :func:`eddy_map` as a dataset over (magnet, gap_mm, bias_A), with units."""
    magnets = list(emap)
    gaps = sorted({g for m in magnets for g in emap[m]["gap_mm"]})
    biases = sorted({b for m in magnets for b in emap[m]["bias_A"]})
    data = {}
    for key, units, long_name in (("R_e_ohm", "ohm", "small-signal eddy-current resistance (coil-referred)"),
                                  ("R_e_from_loss_ohm", "ohm", "mean square EMF over the FEA eddy power"),
                                  ("L_inc_H", "H", "small-signal incremental inductance")):
        a = np.full((len(magnets), len(gaps), len(biases)), np.nan)
        for k, m in enumerate(magnets):
            for gi, g in enumerate(emap[m]["gap_mm"]):
                for bi, b in enumerate(emap[m]["bias_A"]):
                    a[k, gaps.index(g), biases.index(b)] = emap[m][key][gi][bi]
        data[key] = (("magnet", "gap_mm", "bias_A"), a, {"units": units, "long_name": long_name})
    plant = [emap[m]["R_e_plant_ohm"] or np.nan for m in magnets]
    data["R_e_plant_ohm"] = (("magnet",), np.array(plant, float),
                             {"units": "ohm", "long_name": "the plant's constant eddy branch: the map's log-mean"})
    ds = xr.Dataset(data, coords={"magnet": magnets, "gap_mm": ("gap_mm", gaps, {"units": "mm"}),
                                  "bias_A": ("bias_A", biases, {"units": "A"})})
    ds.attrs["freq_Hz"] = float(next(iter(emap.values()))["freq_Hz"])
    ds.attrs["experiment"] = "prescribed coil current bias + 2 % sine at a held gap, Crank-Nicolson, docs/theory.md §5"
    return ds
