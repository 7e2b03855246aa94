"""Nonlinear disturbance observer of the landing stroke (thesis (5.68)-(5.77), docs/theory.md §10)."""

from __future__ import annotations

import math
from collections.abc import Callable

from lpm.gas import GasParams, gas_force_N, pressure_rate_Pa_per_s
from lpm.mechanics import MechParams
from lpm.published import GAMMA_PER_BAR_N, HALF_STROKE_M

from .config import ObserverSettings

__all__ = ["Observer", "KalmanObserver", "stroke_observer"]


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

    With ``blowdown`` (the controller's own, nominal, gas model) the gas estimate frozen by :meth:`to_bias` is
    not held along the shape f1 but taken as the cylinder's pressure at that instant and propagated from there
    by the blowdown through the estimated valve lift (docs/theory.md §9), a fourth state without correction:
    the shape f1 is fitted along one nominal stroke in lift, while the cylinder empties in time, so a slow
    landing finds the gas far lower at the seat than the shape says.
    """

    def __init__(self, mech: MechParams, F_pre: float, w0: float, f1: tuple, gamma0: float = 0.0, gas: bool = True,
                 gamma_max: float = math.inf, gamma_min: float = 0.0, w_gas: float | None = None,
                 blowdown: GasParams | None = None):
        self.m, self.F_pre, self.w0, self.f1c, self.gas = mech, F_pre, w0, f1, gas
        self.blowdown, self.t_gas = blowdown, 0.0  # the gas model, and the time since the valve was commanded [s]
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

    def to_bias(self, limit_N: float, t_gas: float = 0.0) -> None:
        """Freeze the gas estimate and make the third state a force bias of either sign (from 0).

        The bias is estimated at the full observer pole ``w0``: it must be found within the landing.  With a
        blowdown model the frozen gas force becomes the cylinder's pressure, ``t_gas`` [s] after the valve was
        commanded open, and follows the blowdown from there.
        """
        if self.gamma_frozen is not None or not self.gas:
            return
        self._poles(self.w0, self.w0)
        if self.blowdown is not None:
            g = self.blowdown
            self.z.append(g.p_atm_Pa + self.z[2] * self.f1(self.z[0]) / (g.C_gf * g.A_v_m2))
            self.t_gas = t_gas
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
        return self._frozen_gas(self.z, y) + self.z[2]

    def _frozen_gas(self, z: list, y: float) -> float:
        """Return the frozen gas estimate's force [N] at y: along the shape, or from the blowdown's pressure z[3]."""
        if len(z) > 3:
            return gas_force_N(self.blowdown, z[3] - self.blowdown.p_atm_Pa)
        return self.gamma_frozen * self.f1(y)

    def _pressure_rate(self, P: float, y: float) -> float:
        """dP/dt [Pa/s] of the blowdown model at pressure ``P`` [Pa abs] and the landing coordinate y (the lift)."""
        return pressure_rate_Pa_per_s(self.blowdown, P, y + HALF_STROKE_M, self.t_gas)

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
        y, v, gamma = z[0], z[1], z[2]
        if self.gamma_frozen is None:
            f1 = self.f1(y)
            dist = gamma * f1
        else:
            f1 = 1.0
            dist = self._frozen_gas(z, y) + gamma
        acc = (-m.b_N_s_per_m * v - m.k_N_per_m * y + self.F_pre + Fm(y) - dist) / m.m_kg
        tail = [self._pressure_rate(z[3], y)] if len(z) > 3 else []  # the blowdown: propagated, not corrected
        if y_meas is None:
            return [v, acc, 0.0] + tail
        e = y_meas - y
        l1 = self.c2 - m.b_N_s_per_m / m.m_kg
        # the magnets' stiffness at fixed current enters the error dynamics: compensated in l2
        l2 = self.c1 - (m.k_N_per_m - Fm_y) / m.m_kg - l1 * m.b_N_s_per_m / m.m_kg
        l3 = -self.c0 * m.m_kg / f1 if (self.gas and f1 > self.f1_min) else 0.0
        return [v + l1 * e, acc + l2 * e, l3 * e] + tail

    def update(self, dt: float, y_meas: float | None, Fm: Callable[[float], float], r: float | None = None) -> None:
        """One sample: ``Fm(y)`` the net magnet force at position y (the measured currents held); ``r`` unused."""
        z, _ = self._heun(dt, y_meas, Fm)
        z[2] = min(max(z[2], self.gamma_min), self.gamma_max) if self.gas else 0.0
        self.z = z
        self.t_gas += dt

    def _heun(self, dt: float, y_meas: float | None, Fm: Callable[[float], float]) -> tuple[list, float]:
        """Return (the estimate after ``dt`` by the trapezoidal rule with one predictor pass, the magnets' dF/dy)."""
        z0 = self.z
        h = 1e-6
        Fm_y = (Fm(z0[0] + h) - Fm(z0[0] - h)) / (2 * h)
        r0 = self.rate(z0, y_meas, Fm, Fm_y)
        zp = [a + dt * b for a, b in zip(z0, r0, strict=True)]
        r1 = self.rate(zp, y_meas, Fm, Fm_y)
        return [a + dt / 2 * (b + c) for a, b, c in zip(z0, r0, r1, strict=True)], Fm_y

    def pin(self, y: float) -> None:
        """On the starting stop: the observer's model has no contact force, so hold it at rest there."""
        self.z[0], self.z[1] = y, 0.0

    def ahead(self, steps: int, dt: float, Fm: Callable[[float], float]) -> tuple[float, float]:
        """(y, y') predicted ``steps`` periods of ``dt`` [s] past the estimate by the model alone.

        The estimate is of the instant the (delayed) readings were taken; the force ``Fm`` at the readings'
        currents is held over the prediction.  The estimate itself is not changed.
        """
        z = list(self.z)
        for _ in range(steps):
            r = self.rate(z, None, Fm, 0.0)
            z = [a + dt * b for a, b in zip(z, r, strict=True)]
        return z[0], z[1]


class KalmanObserver(Observer):
    r"""Extended Kalman filter on the observer's model (docs/theory.md §10), tuned against the sensors' noise.

    The same state ``z = (y, y', γ)`` and the same model as :class:`Observer` (gas mode, bias mode, the gas
    held where its shape is below ``f1_min``), but the gain is the Kalman gain of the linearised model at
    each sample instead of fixed poles: white acceleration noise of spectral density ``accel_psd``
    [m²/s³] (unmodelled force per mass), the third state a random walk of ``force_psd`` [N²/s], and each
    position measurement with its own variance ``r`` [m²] — the sensors' noise carried through the
    position table's sensitivities (:meth:`clapper_control.sensors.Sensors.gap_variance`).  Far from the
    seat, where a flux step is a large gap step, the filter trusts the model more; near the seat, where
    the position table is steep, it trusts the measurement more.  So the filter does what fixed poles
    cannot: its bandwidth follows the measurement's quality along the stroke.

    The state is propagated with the same trapezoidal step as :class:`Observer`'s prediction, the
    covariance with the first-order transition matrix :math:`\Phi = I + A\,dt`, and the correction in
    Joseph form (symmetric also when the gas state is held: its gain is then zero, a Schmidt update).

    Written here rather than with ``filterpy``: that package is unmaintained since 2018, and its numpy
    3 × 3 products cost more per sample than this whole update (the filter runs at 50 kHz in Python).
    """

    def __init__(self, mech: MechParams, F_pre: float, f1: tuple, gamma0: float = 0.0, gas: bool = True,
                 gamma_max: float = math.inf, gamma_min: float = 0.0, *, accel_psd: float, force_psd: float,
                 bias_psd: float, gamma_sigma0: float, bias_sigma0: float, blowdown: GasParams | None = None):
        super().__init__(mech, F_pre, 1.0, f1, gamma0, gas, gamma_max, gamma_min, blowdown=blowdown)
        self.q_a, self.q_F, self.q_b, self.bias_sigma0 = accel_psd, force_psd, bias_psd, bias_sigma0
        self.P = [[1e-12, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, gamma_sigma0 ** 2 if gas else 0.0]]
        self.K = (0.0, 0.0, 0.0)  #: the last correction's gain

    def to_bias(self, limit_N: float, t_gas: float = 0.0) -> None:
        """As :meth:`Observer.to_bias`; the third state's variance restarts at ``bias_sigma0``², uncorrelated."""
        if self.gamma_frozen is not None or not self.gas:
            return
        super().to_bias(limit_N, t_gas)
        self.q_F = self.q_b
        P = self.P
        P[0][2] = P[1][2] = P[2][0] = P[2][1] = 0.0
        P[2][2] = self.bias_sigma0 ** 2

    def pin(self, y: float) -> None:
        """On the starting stop: at rest there, position and velocity known (their covariances reset)."""
        super().pin(y)
        P = self.P
        P[0] = [1e-12, 0.0, 0.0]
        P[1] = [0.0, 1e-6, 0.0]
        P[2][0] = P[2][1] = 0.0

    def _shape(self, y: float) -> tuple[float, float]:
        """(f1(y), df1/dy) of the gas shape (0, 0 where it is clipped or without gas)."""
        if not self.gas:
            return 0.0, 0.0
        L = y + HALF_STROKE_M
        c = self.f1c
        f = c[0] + c[1] * L + c[2] * L * L
        return (f, c[1] + 2 * c[2] * L) if f > 0.0 else (0.0, 0.0)

    def update(self, dt: float, y_meas: float | None, Fm: Callable[[float], float], r: float | None = None) -> None:
        """One sample: predict over ``dt`` [s], then correct with ``y_meas`` [m] of variance ``r`` [m²]."""
        m, z0 = self.m, self.z
        z, Fm_y = self._heun(dt, None, Fm)
        # the linearised model at the prior state
        f, df = self._shape(z0[0])
        bias = self.gamma_frozen is not None
        g_shape = (0.0 if len(z0) > 3 else self.gamma_frozen) if bias else z0[2]  # (the blowdown: not a shape in y)
        a21 = (-m.k_N_per_m + Fm_y - g_shape * df) / m.m_kg
        a22 = -m.b_N_s_per_m / m.m_kg
        a23 = (-1.0 if bias else -f) / m.m_kg if self.gas else 0.0
        observable = self.gas and (bias or f > self.f1_min)
        P = self.P
        # Phi P Phi^T with Phi = [[1, dt, 0], [a21 dt, 1 + a22 dt, a23 dt], [0, 0, 1]]
        p00, p01, p02 = P[0]
        p11, p12, p22 = P[1][1], P[1][2], P[2][2]
        b0 = a21 * dt
        b1 = 1.0 + a22 * dt
        b2 = a23 * dt
        # rows of Phi P
        q0 = (p00 + dt * p01, p01 + dt * p11, p02 + dt * p12)
        q1 = (b0 * p00 + b1 * p01 + b2 * p02, b0 * p01 + b1 * p11 + b2 * p12, b0 * p02 + b1 * p12 + b2 * p22)
        n00 = q0[0] + dt * q0[1]
        n01 = b0 * q0[0] + b1 * q0[1] + b2 * q0[2]
        n11 = b0 * q1[0] + b1 * q1[1] + b2 * q1[2] + self.q_a * dt
        n02, n12 = q0[2], q1[2]
        n22 = p22 + (self.q_F * dt if observable else 0.0)
        N = [[n00, n01, n02], [n01, n11, n12], [n02, n12, n22]]
        if y_meas is not None:
            S = n00 + max(r if r is not None else 1e-12, 1e-18)  # an exact reading (ideal sensing) still divides
            K = self.K = (n00 / S, n01 / S, n02 / S if observable else 0.0)
            e = y_meas - z[0]
            z = [z[0] + K[0] * e, z[1] + K[1] * e, z[2] + K[2] * e] + z[3:]
            hrow = N[0]
            # Joseph form: P - K h^T - h K^T + S K K^T (h the first row of N)
            N = [[N[i][j] - K[i] * hrow[j] - hrow[i] * K[j] + S * K[i] * K[j] for j in range(3)] for i in range(3)]
        self.P = N
        z[2] = min(max(z[2], self.gamma_min), self.gamma_max) if self.gas else 0.0
        self.z = z
        self.t_gas += dt


def stroke_observer(settings: ObserverSettings, mech: MechParams, sign: int, gas_shape: tuple,
                    gas_model: GasParams | None = None) -> Observer:
    """Return the estimator of one stroke (``sign`` +1 opening, -1 closing), pinned to its starting stop.

    Opening: gas mode with ``gas_shape``, the amplitude from ``gamma0_bar``, and the landing's frozen gas
    propagated by the blowdown of ``gas_model`` (the controller's gas model; None or ``landing_blowdown`` off: held
    along the shape); closing: no gas, a force bias of either sign (``closing_bias``) or order 2.
    """
    os_, F_pre = settings, sign * mech.F_v_N
    blowdown = gas_model if sign > 0 and os_.landing_blowdown else None
    if sign > 0:
        shape, g0, gas, lims = gas_shape, os_.gamma0_bar * GAMMA_PER_BAR_N, True, (0.0, 10 * GAMMA_PER_BAR_N)
    else:
        shape, g0, gas, lims = (1.0, 0.0, 0.0), 0.0, os_.closing_bias, (-os_.bias_limit_N, os_.bias_limit_N)
    if os_.estimator == "kalman":
        obs = KalmanObserver(mech, F_pre, shape, g0, gas, lims[1], lims[0], accel_psd=os_.accel_psd,
                             force_psd=os_.force_psd if sign > 0 else os_.bias_psd, bias_psd=os_.bias_psd,
                             bias_sigma0=os_.bias_sigma0_N,
                             gamma_sigma0=(os_.gas_sigma0_bar * GAMMA_PER_BAR_N if sign > 0 else os_.bias_sigma0_N),
                             blowdown=blowdown)
    else:
        obs = Observer(mech, F_pre, os_.pole_rad_s, shape, g0, gas=gas, gamma_max=lims[1], gamma_min=lims[0],
                       w_gas=os_.gas_pole_rad_s if sign > 0 else None, blowdown=blowdown)
    obs.pin(-HALF_STROKE_M)
    return obs
