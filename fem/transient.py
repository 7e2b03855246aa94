r"""Transient eddy-current FEA with a voltage-driven stranded coil (SPEC §5).

.. math::
    \sigma\,\partial_t A_z - \nabla\cdot(\nu\nabla A_z) = \pm N i / A_{side}, \qquad
    v = R i + d\lambda/dt, \quad \lambda = N d\, f^T a + L_{end} i

solved monolithically for the nodal potentials ``a`` and the current ``i``
with the implicit theta-scheme (theta = 1 backward Euler, 1/2 Crank-Nicolson)
and Newton in every step.  The Newton system

.. math::
    \begin{pmatrix} M/\Delta t + \theta K_t & -\theta N f \\ N d f^T/\Delta t & L/\Delta t + \theta R \end{pmatrix}
    \begin{pmatrix}\delta a\\ \delta i\end{pmatrix} = -\begin{pmatrix} r_a \\ r_i\end{pmatrix}

is solved by a Schur complement on the single circuit unknown, so only the
symmetric field block is factorised (reused while Newton contracts fast).

The conductivity of the laminated iron is the *effective* value of Table B.1
(armature 1/5.0e-3, core 1/2.0e-3 S/m, SPEC §3), taken as given; eddy
currents are along z with no net-current constraint per region (the 2-D
massive-conductor model of SPEC §5, ends short-circuited), the armature fixed.

Circuit modes (the H-bridge of SPEC §8): ``"voltage"`` (the coil sees v(t)),
``"open"`` (the diodes have blocked: i = 0, the field decays by eddy currents).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm

from .post import field_energy, maxwell_torque
from .static import StaticModel, factorize

__all__ = ["Waveform", "thesis_waveform", "constant_waveform", "read_waveform", "TransientResult", "run_transient",
           "theta_integrate", "conductivity_mass", "static_curve", "compare_case", "WaveformError"]

TABLE_B1_RESISTIVITY = {"ARMATURE": 5.0e-3, "CORE_LEGS": 2.0e-3, "CORE_ROOT": 2.0e-3}


@dataclass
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
        if self.reverse_after_s is not None and t > self.reverse_after_s + 1e-15:
            return self.reverse_V
        return float(np.interp(t, self.t_s, self.v_V))


def thesis_waveform(voltage_V=42.0, on_s=1.74e-3, end_s=3.5e-3) -> Waveform:
    """+V held ``on_s``, then -V while i > 0, then open (thesis Sec. 4.3.2, 7.2.2)."""
    return Waveform(np.array([0.0, on_s]), np.array([voltage_V, voltage_V]), reverse_after_s=on_s,
                    reverse_V=-voltage_V, end_s=end_s, label=f"{voltage_V:g} V for {on_s * 1e3:g} ms, then reversal")


def constant_waveform(voltage_V, end_s) -> Waveform:
    return Waveform(np.array([0.0, end_s]), np.array([voltage_V, voltage_V]), end_s=end_s, label=f"{voltage_V:g} V")


class WaveformError(ValueError):
    pass


def read_waveform(path) -> Waveform:
    """Piecewise-linear v(t) from a CSV with columns t_s, v_V (time strictly increasing)."""
    try:
        with open(path, newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except OSError as exc:
        raise WaveformError(f"{path}: cannot read ({exc.strerror})") from None
    if not rows or [h.strip() for h in rows[0]] != ["t_s", "v_V"]:
        raise WaveformError(f"{path}: row 1: expected the header 't_s,v_V'")
    t, v = [], []
    for n, r in enumerate(rows[1:], start=2):
        try:
            a, b = float(r[0]), float(r[1])
        except (ValueError, IndexError):
            raise WaveformError(f"{path}: row {n}: expected two numbers") from None
        if not (np.isfinite(a) and np.isfinite(b)):
            raise WaveformError(f"{path}: row {n}: not a finite number")
        if t and a <= t[-1]:
            raise WaveformError(f"{path}: row {n}: time {a:g} s is not increasing")
        t.append(a)
        v.append(b)
    if len(t) < 2:
        raise WaveformError(f"{path}: need at least two points")
    if t[0] != 0.0:
        raise WaveformError(f"{path}: row 2: the waveform must start at t_s = 0")
    return Waveform(np.array(t), np.array(v), end_s=t[-1], label=path)


@BilinearForm
def _sigma_mass(u, v, w):
    return w["sigma"] * u * v


def conductivity_mass(model: StaticModel, resistivity: dict | None = None) -> sp.csr_matrix:
    """Reduced sigma-weighted mass matrix (P1/P2) of the conducting regions [S/m m^2]."""
    resistivity = TABLE_B1_RESISTIVITY if resistivity is None else resistivity
    sig = np.zeros(model.mesh.nelements)
    for region, rho in resistivity.items():
        if region in model.mesh.subdomains:
            sig[model.mesh.subdomains[region]] = 1.0 / rho
    nq = model.basis.X.shape[1]
    M = _sigma_mass.assemble(model.basis, sigma=np.repeat(sig[:, None], nq, axis=1))
    return (model.P.T @ M @ model.P).tocsr()


def theta_integrate(M, internal, tangent, load, x0, times, theta=1.0, tol=1e-10, maxiter=30, rannacher=0):
    """Field-only theta-scheme: M x' + internal(x) = load(t) (used by the manufactured tests).

    ``rannacher`` > 0 replaces the first step by that many backward-Euler
    steps of equal size (Rannacher start-up): Crank-Nicolson does not damp
    the stiff modes of non-smooth data, which otherwise cost it its second order.
    Returns the states at ``times``.
    """
    x = np.array(x0, float)
    out = [x.copy()]
    times = np.asarray(times, float)
    if rannacher and theta != 1.0:
        sub = np.linspace(times[0], times[1], rannacher + 1)
        x = theta_integrate(M, internal, tangent, load, x, sub, 1.0, tol, maxiter)[-1]
        out.append(x.copy())
        times = times[1:]
    for t0, t1 in zip(times[:-1], times[1:]):
        dt = t1 - t0
        rhs0 = (1 - theta) * (load(t0) - internal(x))
        xn = x.copy()
        lu = None
        fn = max(np.linalg.norm(M @ xn / dt + rhs0 + theta * load(t1)), 1e-300)
        for _ in range(maxiter):
            r = M @ (x - xn) / dt + theta * internal(x) - theta * load(t1) - rhs0
            if np.linalg.norm(r) <= tol * fn:
                break
            if lu is None:
                lu = factorize((M / dt + theta * tangent(x)).tocsc())
            x = x - lu.solve(r)
        out.append(x.copy())
    return np.array(out)


@dataclass
class TransientResult:
    t_s: np.ndarray
    v_V: np.ndarray
    i_A: np.ndarray
    lambda_Wb: np.ndarray
    torque_Nm: np.ndarray
    force_valve_N: np.ndarray
    eddy_power_W: np.ndarray
    mode: list
    newton_iterations: np.ndarray
    energy: dict = field(default_factory=dict)
    retries: int = 0


def run_transient(model: StaticModel, geom, waveform: Waveform, dt_s=10e-6, theta=1.0, resistivity=None,
                  tol=1e-8, maxiter=25, min_dt_s=1e-9) -> TransientResult:
    """Integrate the coupled field-circuit problem from rest (a = 0, i = 0); P1 models only."""
    if model.kernel is None:
        raise ValueError("the transient solver needs element_order 1 (P1)")
    M = conductivity_mass(model, resistivity)
    f = model.restrict(model.f_coil)
    N, d, R, L = geom.turns, geom.depth_m, geom.resistance_ohm, geom.end_winding_inductance_H
    lam_of = lambda x, i: N * d * (f @ x) + L * i  # noqa: E731
    internal = lambda x: model.restrict(model.residual_full(model.expand(x)))  # noqa: E731

    x = np.zeros(model.nred)
    i = 0.0
    t = 0.0
    mode = "voltage"
    rec = {k: [] for k in ("t", "v", "i", "lam", "T", "pe", "mode", "it")}

    def record(t, v, x, i, pe, it):
        a = model.expand(x)
        rec["t"].append(t)
        rec["v"].append(v)
        rec["i"].append(i)
        rec["lam"].append(lam_of(x, i))
        rec["T"].append(maxwell_torque(model, a))
        rec["pe"].append(pe)
        rec["mode"].append(mode)
        rec["it"].append(it)

    record(0.0, waveform(0.0), x, i, 0.0, 0)
    W_in = W_R = W_e = 0.0
    retries = 0
    lu, lu_dt = None, None
    g_x = internal(x)
    while t < waveform.end_s - 1e-15:
        dt = min(dt_s, waveform.end_s - t)
        if waveform.reverse_after_s is not None and t < waveform.reverse_after_s - 1e-15:
            dt = min(dt, waveform.reverse_after_s - t)  # land exactly on the switching instant
        while True:
            v0, v1 = waveform(t), waveform(t + dt)
            if mode == "open":
                v0 = v1 = 0.0
            sol = _step(M, f, N, d, R, L, internal, model, x, i, g_x, dt, theta, v0, v1, mode, tol, maxiter,
                        lu if lu_dt == dt else None)
            if sol is None:
                retries += 1
                dt *= 0.5
                if dt < min_dt_s:
                    raise RuntimeError(f"Newton failed at t = {t:.6g} s even with dt = {dt:.3g} s")
                continue
            x1, i1, g1, it, lu_new = sol
            if mode == "voltage" and waveform.reverse_after_s is not None and t >= waveform.reverse_after_s - 1e-15 \
                    and i1 < 0.0:
                # the diodes block when the current reaches zero: shorten the step to that instant
                frac = i / (i - i1)
                if frac * dt > min_dt_s and frac < 1 - 1e-9:
                    dt *= frac
                    continue
                i1 = 0.0
                mode_next = "open"
            else:
                mode_next = mode
            break
        lu, lu_dt = lu_new, dt
        xdot = (x1 - x) / dt
        pe = float(d * xdot @ (M @ xdot))
        i_mid = theta * i1 + (1 - theta) * i
        W_in += dt * (theta * v1 + (1 - theta) * v0) * i_mid if mode == "voltage" else 0.0
        W_R += dt * R * i_mid * i_mid
        W_e += dt * pe
        x, i, g_x, t = x1, i1, g1, t + dt
        record(t, v1, x, i, pe, it)
        mode = mode_next
    a0 = np.zeros(model.mesh.p.shape[1] if model.kernel is not None else model.basis.N)
    W_end = _stored_energy(model, model.expand(x), i, L)
    W_0 = _stored_energy(model, a0, 0.0, L)
    dW = W_end - W_0
    energy = {"input_J": W_in, "field_change_J": dW, "copper_loss_J": W_R, "eddy_loss_J": W_e,
              "balance_error": (W_in - dW - W_R - W_e) / max(abs(W_in), 1e-300)}
    T = np.array(rec["T"])
    return TransientResult(np.array(rec["t"]), np.array(rec["v"]), np.array(rec["i"]), np.array(rec["lam"]), T,
                           T / geom.lever_valve_m, np.array(rec["pe"]), rec["mode"], np.array(rec["it"]), energy,
                           retries)


def _stored_energy(model, a, i, L):
    return field_energy(model, a) + 0.5 * L * i * i


def _step(M, f, N, d, R, L, internal, model, xn, i_n, g_n, dt, theta, v0, v1, mode, tol, maxiter, lu):
    """One theta step; returns (x, i, internal(x), iterations, lu) or None if Newton failed."""
    lam_n = N * d * (f @ xn) + L * i_n
    x, i = xn.copy(), (0.0 if mode == "open" else i_n)
    const_a = -(1 - theta) * (g_n - N * f * i_n)
    scale_a = max(np.linalg.norm(M @ xn) / dt + np.linalg.norm(g_n) + np.linalg.norm(N * f) * (abs(i_n) + 1.0), 1e-300)
    scale_c = max(abs(v0) + abs(v1) + R * abs(i_n) + abs(lam_n) / dt, 1e-300)
    fresh = lu is None
    prev = np.inf
    for it in range(1, maxiter + 1):
        g = internal(x)
        ra = M @ (x - xn) / dt + theta * (g - N * f * i) - const_a
        if mode == "open":
            rc = 0.0
        else:
            lam = N * d * (f @ x) + L * i
            rc = (lam - lam_n) / dt + R * (theta * i + (1 - theta) * i_n) - (theta * v1 + (1 - theta) * v0)
        res = max(np.linalg.norm(ra) / scale_a, abs(rc) / scale_c)
        if res <= tol:
            return x, i, g, it - 1, lu
        if res > 0.2 * prev and not fresh:
            lu, fresh = None, True  # the reused factorisation contracts too slowly
        if lu is None:
            lu = factorize((M / dt + theta * model.tangent_reduced(model.expand(x))).tocsc())
            fresh = True
        else:
            fresh = False
        p = lu.solve(-ra)
        if mode == "open":
            x = x + p
        else:
            q = lu.solve(theta * N * f)
            di = (-rc - N * d * (f @ p) / dt) / (N * d * (f @ q) / dt + L / dt + theta * R)
            x = x + p + q * di
            i = i + di
        prev = res
    return None


def static_curve(model: StaticModel, geom, currents_A=None):
    """lambda(i), F_valve(i) of the model's gap from static solves (continuation in current)."""
    from .driver import secant_predictor
    from .post import flux_linkage

    currents_A = np.geomspace(0.1, 60.0, 28) if currents_A is None else np.asarray(currents_A, float)
    lam, F, hist = [], [], []
    for c in currents_A:
        sol = model.solve(c * geom.turns, secant_predictor(hist, c))
        if not sol.converged:
            raise RuntimeError(f"static solve at {c:g} A did not converge")
        hist.append((c, sol.a))
        lam.append(flux_linkage(model, sol, geom.end_winding_inductance_H))
        F.append(maxwell_torque(model, sol.a) / geom.lever_valve_m)
    return currents_A, np.array(lam), np.array(F)


def compare_case(model: StaticModel, geom, magnet: str, waveform: Waveform, dt_s=10e-6, theta=0.5) -> dict:
    """Transient FEA vs hybrid LPM-FEA vs analytic LPM, and the eddy-current LPM fitted to the FEA."""
    import time

    from lpm.hybrid import (CircuitCurve, eddy_resistance_from_loss, fit_eddy_resistance, lpm_curve, peaks,
                            simulate_circuit)
    from lpm.saturable import TABLE_B1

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
    eddy["identification"] = ("R_e_ohm: least-squares fit of the hybrid+eddy current trace to the FEA trace; "
                              "R_e_from_loss_ohm: int(lambda'^2)dt / FEA eddy loss")
    hyb_e = simulate_circuit(curve, geom.resistance_ohm, waveform, R_e_ohm=eddy["R_e_ohm"])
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
    out["_traces"] = {"fea": fea, "hybrid": hyb, "lpm": lpm, "hybrid_eddy": hyb_e}
    return out
