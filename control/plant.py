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
per 20 µs control period: the plant is not stiff at that step (its fastest poles — R/L of a coil at
large gap, ~200 1/s, the mechanics ~1000 rad/s — are far below 1/h).  Contact is plastic: the
impact velocity is |v| at contact.  The diodes keep the flux non-negative.
"""

from __future__ import annotations

from dataclasses import dataclass

from lpm.gas import GasParams, curtain_area, cylinder_volume, mass_flow
from lpm.mechanics import MechParams
from lpm.numerics import rk4_step
from lpm.published import HALF_STROKE_M

__all__ = ["STATE_NAMES", "PlantParams", "rhs", "Plant", "MagnetChannel"]

STATE_NAMES = ("x_m", "v_m_per_s", "lambda_opener_Wb", "lambda_closer_Wb", "p_cylinder_Pa")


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
        Magnet models with ``current(gap, lam)`` and ``force(gap, i)`` (``lpm.magnets``).
    eddy_R_opener_ohm, eddy_R_closer_ohm : float
        Eddy-current branches [Ω] (0: none).
    """

    mech: MechParams
    gas: GasParams
    opener: object
    closer: object
    eddy_R_opener_ohm: float = 0.0
    eddy_R_closer_ohm: float = 0.0


def _flux_rate(u, R, i_m, R_e):
    # with an eddy branch the terminal voltage drop R i_t includes its current: (u - R i_m) / (1 + R / R_e)
    return (u - R * i_m) / (1.0 + R / R_e) if R_e else u - R * i_m


def rhs(t, x, u, params: PlantParams):
    """Time derivative of the plant state ``x`` (:data:`STATE_NAMES`) under bridge voltages ``u`` = (u_o, u_c)."""
    pos, v, lam_o, lam_c, P = x
    u_o, u_c = u
    m, gas, mo, mc = params.mech, params.gas, params.opener, params.closer
    i_o = mo.current(HALF_STROKE_M - pos, lam_o)
    i_c = mc.current(HALF_STROKE_M + pos, lam_c)
    F_o = mo.force(HALF_STROKE_M - pos, i_o)
    F_c = mc.force(HALF_STROKE_M + pos, i_c)
    F_g = gas.C_gf * max(P - gas.p_atm_Pa, 0.0) * gas.A_v_m2
    a = (-m.b_N_s_per_m * v - m.k_N_per_m * pos + m.F_v_N - F_g + F_o - F_c) / m.m_kg
    if (pos >= HALF_STROKE_M and a > 0) or (pos <= -HALF_STROKE_M and a < 0):
        a, v = 0.0, 0.0
    dP = 0.0
    if P > gas.p_atm_Pa:
        V, dV = cylinder_volume(gas, t)  # fixed head volume, or the piston motion (4.26)-(4.29) when rpm > 0
        dP = (-float(mass_flow(gas, P, float(curtain_area(gas, pos + HALF_STROKE_M)))) * gas.R_g * gas.T_K
              - P * dV) / V
    return (v, a, _flux_rate(u_o, mo.R, i_o, params.eddy_R_opener_ohm),
            _flux_rate(u_c, mc.R, i_c, params.eddy_R_closer_ohm), dP)


class MagnetChannel:
    """One magnet as the simulation sees it: the plant's model and flux state, the controller's view.

    Attributes
    ----------
    mag : object
        Plant magnet model (``current``, ``force``, ``flux``; the hybrid plant's FEA tables or an LPM).
    ctrl : SaturableMagnet
        The controller's LPM.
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
        Eddy-current branch [Ω] (0: none).
    integ_offset, integ_t0 : float
        The flux-coil integrator's reset offset [Wb] and reset time [s].
    """

    def __init__(self, mag, ctrl, sign, position=None, obs_model=None, R_e=0.0):
        self.mag, self.ctrl, self.sign, self.position, self.obs_model = mag, ctrl, sign, position, obs_model
        self.lam = 0.0
        self.u = 0.0
        self.L_ew = getattr(mag, "end_winding_H", 0.0)
        self.R_e = R_e
        self.integ_offset = 0.0
        self.integ_t0 = 0.0

    def gap(self, x):
        """Return the gap [m] of this magnet at valve position ``x``."""
        return HALF_STROKE_M - self.sign * x

    def current(self, x):
        """Magnetising current [A] (what makes flux and force)."""
        return self.mag.current(self.gap(x), self.lam)

    def terminal_current(self, x, i_m=None):
        """Return the coil terminal current [A].

        The magnetising current ``i_m`` (computed if not given) plus the eddy branch's (u - R i_m)/(R + R_e).
        """
        i = self.mag.current(self.gap(x), self.lam) if i_m is None else i_m
        if self.R_e and self.lam > 0.0:
            i += (self.u - self.mag.R * i) / (self.mag.R + self.R_e)
        return i

    def force_model(self):
        """Return the model the observer and the feedforward use: the identified force table, else the LPM."""
        return self.obs_model or self.ctrl


class Plant:
    """The plant's state and its RK4 step (see the module docstring)."""

    def __init__(self, mech: MechParams, opener: MagnetChannel, closer: MagnetChannel, gas: GasParams):
        self.mech, self.o, self.c, self.gas = mech, opener, closer, gas
        self.params = PlantParams(mech, gas, opener.mag, closer.mag, opener.R_e, closer.R_e)
        self.x, self.v, self.P = -HALF_STROKE_M, 0.0, gas.p_atm_Pa
        self.t_gas = 0.0  # time since the exhaust valve was commanded open (crank angle of the piston motion)

    def start_blowdown(self, p_gauge_Pa: float) -> None:
        """Start the blowdown: the exhaust valve is commanded open with the cylinder ``p_gauge_Pa`` above ambient."""
        self.P = self.gas.p_atm_Pa + p_gauge_Pa
        self.t_gas = 0.0

    def end_blowdown(self) -> None:
        """End the blowdown: the cylinder is at ambient pressure."""
        self.P = self.gas.p_atm_Pa

    def step(self, h, u_o, u_c):
        """One RK4 step of ``h`` [s]; returns the impact velocity if a stop was hit (else None)."""
        s = (self.x, self.v, self.o.lam, self.c.lam, self.P)
        u, params = (u_o, u_c), self.params
        tg = self.t_gas
        x, v, lam_o, lam_c, P = rk4_step(lambda t, y: rhs(t, y, u, params), tg, s, h)
        self.t_gas = tg + h
        self.o.lam, self.c.lam = max(lam_o, 0.0), max(lam_c, 0.0)  # diodes: no negative flux / current
        self.P = max(P, self.gas.p_atm_Pa)
        impact = None
        if x >= HALF_STROKE_M:
            if v > 0:
                impact = v
            x, v = HALF_STROKE_M, 0.0
        elif x <= -HALF_STROKE_M:
            if v < 0:
                impact = -v
            x, v = -HALF_STROKE_M, 0.0
        self.x, self.v = x, v
        return impact
