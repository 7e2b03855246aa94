r"""The simulation plant: rigid valve-armature, two flux-driven coils, the exhaust blowdown (SPEC §6, §8, §9).

State (:data:`STATE_NAMES`): valve position x [m], velocity v [m/s], the coils' flux linkages
:math:`\lambda_o, \lambda_c` [Wb] and the cylinder pressure P [Pa abs]; input: the two bridge
voltages [V].  :func:`rhs` is the pure right-hand side ``rhs(t, x, u, params)`` (t: time since the
exhaust valve was commanded open, the crank angle of the piston motion);

.. math::
    m\dot v = -b v - k x + F_v - F_g + F_o(x, \lambda_o) - F_c(x, \lambda_c),\qquad
    \dot\lambda = \frac{u - R i_m}{1 + R/R_e}

with the magnet forces valve-equivalent (energy-consistent, SPEC §3), an eddy-current branch
:math:`R_e` parallel to the magnetising branch (:math:`R_e = 0`: none), the gas force
:math:`F_g = C_{gf}(P - P_{atm})A_v` and the blowdown of ``lpm.gas``.  At a stroke stop the
armature stays (velocity and acceleration zero while the net force pushes into the stop).

:class:`Plant` steps it with fixed-step RK4 (:func:`lpm.numerics.rk4_step`) at ``substeps`` steps
per 20 µs control period (default 1; 2 changes the impact velocities by < 1e-4 m/s): the plant is
not stiff at that step (its fastest poles — R/L of a coil at large gap, ~200 1/s, the mechanics
~1000 rad/s — are far below 1/h).  The diodes keep the flux non-negative.

Events inside a step (contact with a stop, a coil's flux reaching zero under a negative command) are
located by regula falsi on the RK4 step length, the step is split there, the event applied exactly
(the armature placed on the stop, the flux set to zero) and the rest of the step integrated: no
overshoot enters the energy bookkeeping, and the plant state stays continuous.

**Stops** (restitution model): the velocity after contact is :math:`-e\,v` with the coefficient of
restitution ``restitution`` (default 0: plastic, the armature stays); a rebound slower than
:data:`REST_VELOCITY` m/s is taken as plastic (no endless micro-bounces).

**Energy bookkeeping** (per coil, integrated as extra RK4 states, :data:`ENERGY_NAMES`): with the
terminal current :math:`i_t = i_m + i_e`, the back-EMF :math:`e = \dot\lambda` and the eddy current
:math:`i_e = e/R_e`, the supply power is :math:`u i_t = R i_t^2 + R_e i_e^2 + e\,i_m`: copper loss, eddy
loss, and :math:`i_m\,d\lambda` = the change of the stored magnetic energy plus the electromagnetic work
on the armature :math:`\int F v\,dt`.  The energy returned to the supply is :math:`\int\max(-u i_t, 0)dt`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from lpm.gas import GasParams, cylinder_volume, gas_force_N, outflow
from lpm.mechanics import MechParams
from lpm.numerics import rk4_step
from lpm.published import HALF_STROKE_M

from .plant_kernel import PlantKernel
from .plant_kernel import available as kernel_available

__all__ = ["STATE_NAMES", "ENERGY_NAMES", "PlantParams", "rhs", "Plant", "MagnetChannel", "REST_VELOCITY"]

STATE_NAMES = ("x_m", "v_m_per_s", "lambda_opener_Wb", "lambda_closer_Wb", "p_cylinder_Pa")
#: Energy accumulators [J] integrated with the state: per coil drawn from the supply (signed), returned
#: to the supply, copper loss, eddy loss; and the electromagnetic work on the armature (both magnets).
ENERGY_NAMES = ("supply_opener_J", "supply_closer_J", "returned_opener_J", "returned_closer_J", "copper_opener_J",
                "copper_closer_J", "eddy_opener_J", "eddy_closer_J", "work_on_armature_J")
#: A rebound slower than this [m/s] ends as a plastic contact.
REST_VELOCITY = 1e-3


@dataclass(frozen=True)
class PlantParams:
    """Parameters of :func:`rhs`.

    Attributes
    ----------
    mech : MechParams
        The plant's mechanics.
    gas : GasParams
        Cylinder and valve.
    opener, closer : object
        Magnet models with ``current(gap, lam)``, ``force(gap, i)`` and ``R`` (``lpm.magnets``).
    eddy_R_opener_ohm, eddy_R_closer_ohm : float
        Eddy-current branches [Ω] (0: none).
    """

    mech: MechParams
    gas: GasParams
    opener: object
    closer: object
    eddy_R_opener_ohm: float = 0.0
    eddy_R_closer_ohm: float = 0.0


def _coil(u, lam, R, i_m, R_e):
    """(dλ/dt, terminal current, eddy current) of one coil; a blocked diode (λ <= 0, u < 0) carries nothing."""
    if lam <= 0.0 and u < 0.0:
        return 0.0, 0.0, 0.0
    if R_e:
        e = (u - R * i_m) / (1.0 + R / R_e)
        i_e = e / R_e
        return e, i_m + i_e, i_e
    return u - R * i_m, i_m, 0.0


def _current_force(mag, gap, lam):
    """(magnetising current, valve force) of one magnet: one table lookup of the gap when it has one."""
    cf = getattr(mag, "current_force", None)
    if cf is not None:
        return cf(gap, lam)
    i = mag.current(gap, lam)
    return i, mag.force(gap, i)


def rhs(t, x, u, params: PlantParams):
    """Time derivative of the plant state ``x`` (:data:`STATE_NAMES`, :data:`ENERGY_NAMES`) under ``u`` = (u_o, u_c)."""
    pos, v, lam_o, lam_c, P = x[0], x[1], x[2], x[3], x[4]
    u_o, u_c = u
    m, gas, mo, mc = params.mech, params.gas, params.opener, params.closer
    i_o, F_o = _current_force(mo, HALF_STROKE_M - pos, lam_o)
    i_c, F_c = _current_force(mc, HALF_STROKE_M + pos, lam_c)
    F_g = gas_force_N(gas, P - gas.p_atm_Pa)
    a = (-m.b_N_s_per_m * v - m.k_N_per_m * pos + m.F_v_N - F_g + F_o - F_c) / m.m_kg
    # on a stop, pressed into it and not rebounding: at rest
    if (pos >= HALF_STROKE_M and a > 0 and v >= 0) or (pos <= -HALF_STROKE_M and a < 0 and v <= 0):
        a, v = 0.0, 0.0
    dP = 0.0
    if P > gas.p_atm_Pa:
        V, dV = cylinder_volume(gas, t)  # fixed head volume, or the piston motion (4.26)-(4.29) when rpm > 0
        dP = (-outflow(gas, P, pos + HALF_STROKE_M) * gas.R_g * gas.T_K - P * dV) / V
    eo, it_o, ie_o = _coil(u_o, lam_o, mo.R, i_o, params.eddy_R_opener_ohm)
    ec, it_c, ie_c = _coil(u_c, lam_c, mc.R, i_c, params.eddy_R_closer_ohm)
    po, pc = u_o * it_o, u_c * it_c
    return (v, a, eo, ec, dP,
            po, pc, -po if po < 0.0 else 0.0, -pc if pc < 0.0 else 0.0,
            mo.R * it_o * it_o, mc.R * it_c * it_c,
            params.eddy_R_opener_ohm * ie_o * ie_o, params.eddy_R_closer_ohm * ie_c * ie_c,
            (F_o - F_c) * v)


class MagnetChannel:
    """One magnet as the simulation sees it: the plant's model and flux state, the controller's view.

    Attributes
    ----------
    mag : object
        Plant magnet model (``current``, ``force``, ``flux``; the hybrid plant's FEA tables or an LPM).
    ctrl : object
        The controller's LPM (any form of ``lpm.forms``).
    sign : int
        +1 opener (pulls toward +x), -1 closer.
    position : PositionTable or None
        The flux-based position sensor's table, None for the LPM inverse (5.54).
    obs_model : object or None
        The observer's force model (the identified lookup table), None for the controller's LPM.
    lam : float
        Plant state: the coil's flux linkage [Wb].
    u : float
        The bridge command [V].
    L_ew : float
        End-winding leakage the flux coil does not see [H].
    R_e : float
        The plant's eddy-current branch [Ω] (0: none).
    R_e_ctrl : float
        The eddy branch the controller believes in (removes from the Hall reading) [Ω] (0: none).
    integ_offset, integ_t0 : float
        The flux-coil integrator's reset offset [Wb] and reset time [s].
    """

    def __init__(self, mag, ctrl, sign, position=None, obs_model=None, R_e=0.0, R_e_ctrl=None):
        self.mag, self.ctrl, self.sign, self.position, self.obs_model = mag, ctrl, sign, position, obs_model
        self.lam = 0.0
        self.u = 0.0
        self.L_ew = getattr(mag, "end_winding_H", 0.0)
        self.R_e = R_e
        self.R_e_ctrl = R_e if R_e_ctrl is None else R_e_ctrl
        self.integ_offset = 0.0
        self.integ_t0 = 0.0
        self._last_key, self._last_i = None, 0.0

    def gap(self, x):
        """Return the gap [m] of this magnet at valve position ``x``."""
        return HALF_STROKE_M - self.sign * x

    def current(self, x):
        """Magnetising current [A] (what makes flux and force); remembered for the last (x, lambda) asked."""
        key = (x, self.lam)
        if key != self._last_key:
            self._last_key, self._last_i = key, self.mag.current(self.gap(x), self.lam)
        return self._last_i

    def terminal_current(self, x, i_m=None):
        """Return the coil terminal current [A].

        The magnetising current ``i_m`` (computed if not given) plus the eddy branch's (u - R i_m)/(R + R_e).
        """
        i = self.mag.current(self.gap(x), self.lam) if i_m is None else i_m
        if self.R_e and self.lam > 0.0:
            i += (self.u - self.mag.R * i) / (self.mag.R + self.R_e)
        return i

    def stored_energy(self, x):
        """Return the magnetic energy stored in the coil's field [J]: lambda i - W'(gap, i)."""
        i = self.current(x)
        return self.lam * i - self.mag.coenergy(self.gap(x), i) if self.lam > 0.0 else 0.0

    def force_model(self):
        """Return the model the observer and the feedforward use: the identified force table, else the LPM."""
        return self.obs_model or self.ctrl


class Plant:
    """The plant's state, its energy accumulators and its event-splitting RK4 step (see the module docstring).

    Parameters
    ----------
    mech : MechParams
    opener, closer : MagnetChannel
    gas : GasParams
    restitution : float
        Coefficient of restitution of both stops (0: plastic).
    """

    def __init__(self, mech: MechParams, opener: MagnetChannel, closer: MagnetChannel, gas: GasParams,
                 restitution: float = 0.0):
        self.mech, self.o, self.c, self.gas = mech, opener, closer, gas
        self.restitution = restitution
        self.params = PlantParams(mech, gas, opener.mag, closer.mag, opener.R_e, closer.R_e)
        self.x, self.v, self.P = -HALF_STROKE_M, 0.0, gas.p_atm_Pa
        self.t_gas = 0.0  # time since the exhaust valve was commanded open (crank angle of the piston motion)
        self.energy = [0.0] * len(ENERGY_NAMES)
        self.last_contact = 0  # the stop (+1 open, -1 closed) of the last step's impact
        # the same step compiled (control.plant_kernel) when both magnets are FEA tables and numba is there
        self._kernel = PlantKernel(self) if kernel_available((opener.mag, closer.mag)) else None

    def set_mechanics(self, mech: MechParams) -> None:
        """Change the plant's mechanics (per-cycle variability)."""
        self.mech = mech
        self.params = dataclasses.replace(self.params, mech=mech)
        if self._kernel is not None:
            self._kernel.set_mechanics(mech)

    def start_blowdown(self, p_gauge_Pa: float) -> None:
        """Start the blowdown: the exhaust valve is commanded open with the cylinder ``p_gauge_Pa`` above ambient."""
        self.P = self.gas.p_atm_Pa + p_gauge_Pa
        self.t_gas = 0.0

    def end_blowdown(self) -> None:
        """End the blowdown: the cylinder is at ambient pressure."""
        self.P = self.gas.p_atm_Pa

    def state(self) -> list:
        """Return the state vector (:data:`STATE_NAMES` then :data:`ENERGY_NAMES`)."""
        return [self.x, self.v, self.o.lam, self.c.lam, self.P, *self.energy]

    def _set(self, s) -> None:
        self.x, self.v, self.o.lam, self.c.lam, self.P = s[0], s[1], s[2], s[3], s[4]
        self.energy = list(s[5:])

    def _rk4(self, s, h, u):
        params, tg = self.params, self.t_gas
        return rk4_step(lambda t, y: rhs(t, y, u, params), tg, s, h)

    @staticmethod
    def _event(s0, s1, u):
        """Return the first event function crossing zero over the step, as (index, target) or None."""
        if s1[0] > HALF_STROKE_M and s0[0] < HALF_STROKE_M:
            return 0, HALF_STROKE_M
        if s1[0] < -HALF_STROKE_M and s0[0] > -HALF_STROKE_M:
            return 0, -HALF_STROKE_M
        for k, uk in ((2, u[0]), (3, u[1])):
            if s1[k] < 0.0 < s0[k] and uk < 0.0:
                return k, 0.0
        return None

    def _locate(self, s0, h, u, k, target):
        """Step length in (0, h] at which state ``k`` reaches ``target`` (regula falsi on the RK4 step)."""
        a, fa = 0.0, s0[k] - target
        b, fb = h, self._rk4(s0, h, u)[k] - target
        for _ in range(40):
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            c = min(max(c, a + 1e-3 * (b - a)), b - 1e-3 * (b - a))
            fc = self._rk4(s0, c, u)[k] - target
            if abs(fc) <= 1e-13 * max(abs(target), 1e-3) or b - a < 1e-15:
                return c
            if (fc > 0) == (fa > 0):
                a, fa = c, fc
            else:
                b, fb = c, fc
        return c

    def step(self, h, u_o, u_c):
        """Advance ``h`` [s] under the bridge voltages; returns the largest impact velocity in it (else None).

        The stop it hit is :attr:`last_contact` (+1 the opener's, -1 the closer's).
        """
        if self._kernel is not None:
            s, self.t_gas, impact, contact = self._kernel.step(self.state(), self.t_gas, h, u_o, u_c,
                                                               self.restitution, REST_VELOCITY)
            if contact:
                self.last_contact = contact
            self._set(s)
            return impact
        u = (u_o, u_c)
        s = self.state()
        impact = None
        remaining = h
        for _ in range(6):  # at most a few events in one step
            s1 = self._rk4(s, remaining, u)
            ev = self._event(s, s1, u)
            if ev is None:
                s, self.t_gas = s1, self.t_gas + remaining
                break
            k, target = ev
            tau = self._locate(s, remaining, u, k, target)
            s = self._rk4(s, tau, u)
            self.t_gas += tau
            remaining -= tau
            s[k] = target
            if k == 0:  # contact: restitution, or plastic
                v_in = abs(s[1])
                impact = v_in if impact is None else max(impact, v_in)
                self.last_contact = 1 if target > 0 else -1
                v_out = -self.restitution * s[1]
                s[1] = v_out if abs(v_out) >= REST_VELOCITY else 0.0
            if remaining <= 1e-15:
                break
        # round-off guards: the stops and the diodes
        s[0] = min(max(s[0], -HALF_STROKE_M), HALF_STROKE_M)
        if abs(s[0]) == HALF_STROKE_M and s[1] * s[0] > 0:
            v_in = abs(s[1])
            impact = v_in if impact is None else max(impact, v_in)
            self.last_contact = 1 if s[0] > 0 else -1
            s[1] = 0.0
        s[2], s[3] = max(s[2], 0.0), max(s[3], 0.0)
        s[4] = max(s[4], self.gas.p_atm_Pa)
        self._set(s)
        return impact
