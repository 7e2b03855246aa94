"""Nonlinear disturbance observer of the landing stroke (thesis (5.68)-(5.77), docs/theory.md §10)."""

from __future__ import annotations

import math
from collections.abc import Callable

from lpm.mechanics import MechParams
from lpm.published import HALF_STROKE_M

__all__ = ["Observer"]


class Observer:
    r"""Nonlinear disturbance observer (5.68)–(5.77) in the landing coil's coordinate y.

    ``z = (ŷ, ŷ', γ̂)``; :math:`m\ddot y = -b\dot y - ky + F_{pre} + F_m - \gamma f_1(y)`.
    Gains place the error poles at ``-w0``, ``-w0`` and ``-w_gas`` (default ``w_gas = w0``: a triple pole,
    ``l3 = -w0^3 m / f1(ŷ)``); a slower ``w_gas`` filters the measurement noise out of the gas (or bias)
    estimate without slowing the position and velocity estimate down; with
    ``gas=False`` γ is held at zero and the observer is of order 2.  With the constant shape
    ``f1 = (1, 0, 0)`` and ``gamma_min < 0`` the third state is a force bias of either sign (the
    closing stroke's: a wrong spring, preload or force model), which the landing law takes as a known
    disturbance.
    Discretised by the trapezoidal (Tustin) rule with one predictor-corrector pass.
    """

    def __init__(self, mech: MechParams, F_pre: float, w0: float, f1: tuple, gamma0: float = 0.0, gas: bool = True,
                 gamma_max: float = math.inf, gamma_min: float = 0.0, w_gas: float | None = None):
        self.m, self.F_pre, self.w0, self.f1c, self.gas = mech, F_pre, w0, f1, gas
        self._poles(w0, w0 if w_gas is None else w_gas)
        self.z = [0.0, 0.0, gamma0 if gas else 0.0]
        self.gamma_max, self.gamma_min = gamma_max, gamma_min
        self.gamma_frozen = None  # bias mode: the gas estimate frozen, the third state a force bias
        # where the gas shape is this small the gas is not observable: the gain l3 ~ 1/f1 would blow the
        # estimate up (it ran from 3 to 5.7 bar and was then clipped to 0 at 5.5 mm lift), so gamma is held
        self.f1_min = 0.2

    def _poles(self, w0, wg):
        # the error system's characteristic polynomial (s + w0)^2 (s + wg) = s^3 + c2 s^2 + c1 s + c0
        self.c2, self.c1, self.c0 = 2 * w0 + wg, w0 * w0 + 2 * w0 * wg, w0 * w0 * wg

    def to_bias(self, limit_N: float) -> None:
        """Freeze the gas estimate and make the third state a force bias of either sign (from 0).

        The bias is estimated at the full observer pole ``w0``: it must be found within the landing.
        """
        if self.gamma_frozen is not None or not self.gas:
            return
        self._poles(self.w0, self.w0)
        self.gamma_frozen = self.z[2]
        self.z[2] = 0.0
        self.gamma_max, self.gamma_min = limit_N, -limit_N

    @property
    def bias(self):
        """The force bias estimate [N] in bias mode, else 0."""
        return 0.0 if self.gamma_frozen is None else self.z[2]

    @property
    def gamma(self):
        """The gas estimate γ̂ [N] (frozen in bias mode)."""
        return self.z[2] if self.gamma_frozen is None else self.gamma_frozen

    def disturbance(self, y: float) -> float:
        """Return the estimated disturbance force [N] at y: γ̂ f1(y), plus the bias in bias mode."""
        if self.gamma_frozen is None:
            return self.z[2] * self.f1(y)
        return self.gamma_frozen * self.f1(y) + self.z[2]

    def f1(self, y: float) -> float:
        """Evaluate the gas shape f1 at the landing coordinate y (0 when closing), clipped at 0."""
        if not self.gas:
            return 0.0
        L = y + HALF_STROKE_M
        c = self.f1c
        return max(c[0] + c[1] * L + c[2] * L * L, 0.0)

    def rate(self, z: list, y_meas: float | None, Fm: Callable[[float], float], Fm_y: float) -> list:
        """Continuous-time rate of the estimate ``z`` = (y, y', gamma) under the measurement ``y_meas`` [m].

        ``Fm(y)`` is the net magnet force [N] at the measured currents, ``Fm_y`` its stiffness dF/dy [N/m];
        ``y_meas`` None: the model's prediction alone (no correction).
        """
        m = self.m
        y, v, gamma = z
        if self.gamma_frozen is None:
            f1 = self.f1(y)
            dist = gamma * f1
        else:
            f1 = 1.0
            dist = self.gamma_frozen * self.f1(y) + gamma
        acc = (-m.b_N_s_per_m * v - m.k_N_per_m * y + self.F_pre + Fm(y) - dist) / m.m_kg
        if y_meas is None:
            return [v, acc, 0.0]
        e = y_meas - y
        l1 = self.c2 - m.b_N_s_per_m / m.m_kg
        # the magnets' stiffness at fixed current enters the error dynamics: compensated in l2
        l2 = self.c1 - (m.k_N_per_m - Fm_y) / m.m_kg - l1 * m.b_N_s_per_m / m.m_kg
        l3 = -self.c0 * m.m_kg / f1 if (self.gas and f1 > self.f1_min) else 0.0
        return [v + l1 * e, acc + l2 * e, l3 * e]

    def update(self, dt: float, y_meas: float | None, Fm: Callable[[float], float]) -> None:
        """One sample: ``Fm(y)`` the net magnet force at position y (the measured currents held)."""
        z0 = self.z
        h = 1e-6
        Fm_y = (Fm(z0[0] + h) - Fm(z0[0] - h)) / (2 * h)
        r0 = self.rate(z0, y_meas, Fm, Fm_y)
        zp = [a + dt * b for a, b in zip(z0, r0, strict=True)]
        r1 = self.rate(zp, y_meas, Fm, Fm_y)
        z = [a + dt / 2 * (b + c) for a, b, c in zip(z0, r0, r1, strict=True)]
        z[2] = min(max(z[2], self.gamma_min), self.gamma_max) if self.gas else 0.0
        self.z = z

    def pin(self, y: float) -> None:
        """On the starting stop: the observer's model has no contact force, so hold it at rest there."""
        self.z[0], self.z[1] = y, 0.0
