r"""Transient eddy-current FEA with a voltage-driven stranded coil (docs/theory.md §5).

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
(armature 1/5.0e-3, core 1/2.0e-3 S/m, docs/theory.md §3), taken as given; eddy
currents are along z with no net-current constraint per region (the 2-D
massive-conductor model of docs/theory.md §5, ends short-circuited), the armature fixed.

Circuit modes (the H-bridge of docs/theory.md §8): ``"voltage"`` (the coil sees v(t)),
``"open"`` (the diodes have blocked: i = 0, the field decays by eddy currents).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm

from geometry.params import MagnetGeometry
from geometry.regions import ARMATURE, CORE_LEGS, CORE_ROOT
from lpm.circuit import Waveform
from lpm.published import RESISTIVITY_OHM_M

from .driver import secant_predictor, solve_currents
from .post import field_energy, flux_linkage, maxwell_torque
from .static import StaticModel, factorize

__all__ = ["CoupledProblem", "TransientResult", "run_transient", "theta_step", "conductivity_mass", "static_curve",
           "coupled_problem", "bias_state", "sine_response", "TABLE_B1_RESISTIVITY"]

#: Effective resistivities of the laminated iron regions [Ω m] (Table B.1, docs/theory.md §3).
TABLE_B1_RESISTIVITY = {ARMATURE: RESISTIVITY_OHM_M["armature"], CORE_LEGS: RESISTIVITY_OHM_M["core"],
                        CORE_ROOT: RESISTIVITY_OHM_M["core"]}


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


@dataclass(frozen=True)
class CoupledProblem:
    r"""A field coupled to one coil circuit, as one theta step sees it (reduced unknowns ``a``).

    .. math::
        M\dot a + g(a) = N f\,i,\qquad v = R i + \dot\lambda,\quad \lambda = N d\, f^T a + L i

    Attributes
    ----------
    M : sparse matrix
        Conductivity mass matrix [S m].
    f : ndarray
        The coil's source vector per ampere-turn (1/A_side per side, signed).
    N, d, R, L : float
        Turns, depth [m], coil resistance [Ω], end-winding inductance [H].
    internal, tangent : callable
        ``internal(a)`` = g(a) (the magnetostatic residual without the source) and its Jacobian.
    theta, tol, maxiter : float, float, int
        The scheme (1 backward Euler, 1/2 Crank-Nicolson), Newton's tolerance and iteration limit.
    """

    M: object
    f: np.ndarray
    N: float
    d: float
    R: float
    L: float
    internal: Callable
    tangent: Callable
    theta: float = 1.0
    tol: float = 1e-8
    maxiter: int = 25

    def flux_linkage(self, a: np.ndarray, i: float) -> float:
        """Coil flux linkage [Wb] of the reduced potentials ``a`` and current ``i``."""
        return self.N * self.d * (self.f @ a) + self.L * i


@dataclass
class TransientResult:
    """Time series of one transient run (SI units) and its energy balance."""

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


def coupled_problem(model: StaticModel, geom: MagnetGeometry, theta: float = 1.0, resistivity: dict | None = None,
                    tol: float = 1e-8, maxiter: int = 25) -> CoupledProblem:
    """Return the P1 ``model`` with ``geom``'s coil and the iron's conductivity as one :class:`CoupledProblem`."""
    if model.kernel is None:
        raise ValueError("the transient solver needs element_order 1 (P1)")
    return CoupledProblem(conductivity_mass(model, resistivity), model.restrict(model.f_coil), geom.turns,
                          geom.depth_m, geom.resistance_ohm, geom.end_winding_inductance_H,
                          lambda x: model.restrict(model.residual_full(model.expand(x))),
                          lambda x: model.tangent_reduced(model.expand(x)), theta, tol, maxiter)


def run_transient(model: StaticModel, geom: MagnetGeometry, waveform: Waveform, dt_s: float = 10e-6, theta: float = 1.0,
                  resistivity: dict | None = None, tol: float = 1e-8, maxiter: int = 25,
                  min_dt_s: float = 1e-9) -> TransientResult:
    """Integrate the coupled field-circuit problem from rest (a = 0, i = 0); P1 models only."""
    prob = coupled_problem(model, geom, theta, resistivity, tol, maxiter)
    M, d, R, L = prob.M, prob.d, prob.R, prob.L

    x = np.zeros(model.nred)
    i = 0.0
    t = 0.0
    mode = "voltage"
    rec = {k: [] for k in ("t", "v", "i", "lam", "T", "pe", "mode", "it")}

    def record(t: float, v: float, x: np.ndarray, i: float, pe: float, it: int):
        a = model.expand(x)
        rec["t"].append(t)
        rec["v"].append(v)
        rec["i"].append(i)
        rec["lam"].append(prob.flux_linkage(x, i))
        rec["T"].append(maxwell_torque(model, a))
        rec["pe"].append(pe)
        rec["mode"].append(mode)
        rec["it"].append(it)

    record(0.0, waveform(0.0), x, i, 0.0, 0)
    W_in = W_R = W_e = 0.0
    retries = 0
    lu, lu_dt = None, None
    g_x = prob.internal(x)
    while t < waveform.end_s - 1e-15:
        dt = min(dt_s, waveform.end_s - t)
        if waveform.reverse_after_s is not None and t < waveform.reverse_after_s - 1e-15:
            dt = min(dt, waveform.reverse_after_s - t)  # land exactly on the switching instant
        x1, i1, g1, it, lu_new, dt, v0, v1, mode_next, n_retry = _diode_aware_step(
            prob, waveform, x, i, g_x, t, dt, mode, lu, lu_dt, min_dt_s)
        retries += n_retry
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


def _diode_aware_step(prob, waveform, x, i, g_x, t, dt, mode, lu, lu_dt, min_dt_s):
    """One accepted step from t: halve dt while Newton fails; shorten it to the instant the diodes block."""
    retries = 0
    while True:
        v0, v1 = waveform.after(t), waveform(t + dt)  # the one-sided values inside the step: a reversal at t acts
        if mode == "open":
            v0 = v1 = 0.0
        sol = theta_step(prob, x, i, g_x, dt, v0, v1, mode, lu if lu_dt == dt else None)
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
            return x1, 0.0, g1, it, lu_new, dt, v0, v1, "open", retries
        return x1, i1, g1, it, lu_new, dt, v0, v1, mode, retries


def _stored_energy(model, a, i, L):
    return field_energy(model, a) + 0.5 * L * i * i


class _CoupledFactor:
    """A factorised field matrix and its solution for the coil's column (the same for every Newton step)."""

    def __init__(self, lu, coil_column: np.ndarray):
        self.lu, self.col, self._q = lu, coil_column, None

    def solve(self, b: np.ndarray):
        """Solve the field matrix for ``b``."""
        return self.lu.solve(b)

    def q(self):
        """Return the field matrix's solution for the coil column (computed once)."""
        if self._q is None:
            self._q = self.lu.solve(self.col)
        return self._q


def theta_step(prob: CoupledProblem, xn: np.ndarray, i_n: float, g_n: np.ndarray, dt: float, v0: float, v1: float,
               mode: str, lu=None, i1: float = 0.0):
    """One theta step of ``prob`` from (``xn``, ``i_n``) over ``dt`` [s].

    ``mode``: ``"voltage"`` (the coil sees ``v0`` at the step's start and ``v1`` at its end, each the one-sided
    value inside the step), ``"open"`` (i = 0) or ``"current"`` (the current is prescribed: ``i_n`` at the
    start, ``i1`` at the end).  ``g_n`` is ``prob.internal(xn)``; ``lu`` a factorisation to reuse (or None).
    Returns (x, i, internal(x), Newton iterations, the factorisation) or None if Newton failed.
    """
    M, f, N, d, R, L, theta = prob.M, prob.f, prob.N, prob.d, prob.R, prob.L, prob.theta
    lam_n = prob.flux_linkage(xn, i_n)
    x, i = xn.copy(), {"open": 0.0, "current": i1}.get(mode, i_n)
    const_a = -(1 - theta) * (g_n - N * f * i_n)
    scale_a = max(np.linalg.norm(M @ xn) / dt + np.linalg.norm(g_n) + np.linalg.norm(N * f) * (abs(i_n) + 1.0), 1e-300)
    scale_c = max(abs(v0) + abs(v1) + R * abs(i_n) + abs(lam_n) / dt, 1e-300)
    fresh = lu is None
    prev = np.inf
    for it in range(1, prob.maxiter + 1):
        g = g_n if it == 1 else prob.internal(x)  # the first iterate is x_n, whose internal force is known
        ra = M @ (x - xn) / dt + theta * (g - N * f * i) - const_a
        if mode == "voltage":
            rc = (prob.flux_linkage(x, i) - lam_n) / dt + R * (theta * i + (1 - theta) * i_n) \
                - (theta * v1 + (1 - theta) * v0)
        else:
            rc = 0.0
        res = max(np.linalg.norm(ra) / scale_a, abs(rc) / scale_c)
        if res <= prob.tol:
            return x, i, g, it - 1, lu
        if res > 0.2 * prev and not fresh:
            lu, fresh = None, True  # the reused factorisation contracts too slowly
        if lu is None:
            lu = _CoupledFactor(factorize((M / dt + theta * prob.tangent(x)).tocsc()), theta * N * f)
            fresh = True
        else:
            fresh = False
        p = lu.solve(-ra)
        if mode == "voltage":
            q = lu.q()
            di = (-rc - N * d * (f @ p) / dt) / (N * d * (f @ q) / dt + L / dt + theta * R)
            x = x + p + q * di
            i = i + di
        else:
            x = x + p
        prev = res
    return None


def bias_state(model: StaticModel, geom: MagnetGeometry, bias_A: float, steps: int = 6) -> np.ndarray:
    """Reduced potentials of the magnetostatic equilibrium at the coil current ``bias_A`` [A] (continuation)."""
    if bias_A <= 0.0:
        return np.zeros(model.nred)
    return model.restrict(solve_currents(model, geom, np.linspace(0.0, bias_A, steps + 1)[1:])[-1][1].a)


def sine_response(prob: CoupledProblem, x0: np.ndarray, bias_A: float, amp_A: float, freq_Hz: float,
                  steps_per_period: int = 100, periods: int = 5) -> dict:
    r"""Drive ``prob``'s coil with the prescribed current :math:`i_0 + \hat\imath \sin(2\pi f t)` from the state ``x0``.

    ``x0`` is the field at rest for the current ``bias_A`` (:func:`bias_state`); the small-signal experiment of
    docs/theory.md §5.  Returns the samples ``t`` [s], ``i`` [A], ``lam`` [Wb] at every step and, per step, the
    eddy power ``pe`` [W] at its midpoint and the step ``dt`` [s].
    """
    dt = 1.0 / (freq_Hz * steps_per_period)
    n = steps_per_period * periods
    t = dt * np.arange(n + 1)
    i = bias_A + amp_A * np.sin(2.0 * np.pi * freq_Hz * t)
    lam, pe = np.empty(n + 1), np.empty(n)
    x, g, lu = x0, prob.internal(x0), None
    lam[0] = prob.flux_linkage(x, i[0])
    for k in range(n):
        sol = theta_step(prob, x, i[k], g, dt, 0.0, 0.0, "current", lu, i[k + 1])
        if sol is None:
            raise RuntimeError(f"Newton failed in the small-signal step at t = {t[k]:.6g} s")
        x1, _, g, _, lu = sol
        xdot = (x1 - x) / dt
        pe[k] = float(prob.d * xdot @ (prob.M @ xdot))
        x = x1
        lam[k + 1] = prob.flux_linkage(x, i[k + 1])
    return {"t": t, "i": i, "lam": lam, "pe": pe, "dt": dt}


def static_curve(model: StaticModel, geom: MagnetGeometry, currents_A: Sequence[float] | None = None):
    """lambda(i), F_valve(i) of the model's gap from static solves (continuation in current)."""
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
