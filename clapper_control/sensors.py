"""The controller's sensors: Hall current, flux-coil integrators, flux-based position (docs/theory.md §7, §8).

* Hall current sensor: the coil's terminal current, optional Gaussian noise and ADC quantisation
  (±50 A full scale); with an identified eddy branch the controller removes it from the reading.
* Flux-coil integrator: what the sensing coil links (scaled to the excitation turns; the plant's own
  sensing-coil table when it has one, else λ − L_ew i), with linear drift ``c_fd t`` from its last
  reset, reset to the controller's belief whenever the coil current is zero or the coil starts
  holding; optional noise and quantisation (±0.2 Wb full scale).
* Flux-based position: a coil's (current, sensed flux) through the position table of thesis Fig. 5.15
  (:class:`PositionTable`, the exported ``fluxdat.h`` lookup), or the controller LPM's closed-form
  inverse (5.54) (:func:`lpm_gap`).
* ``sensing="ideal"``: the plant's own current and sensed flux (the laser reference — comparison only).
* Sensor delay: with ``SimConfig.sensor_delay_s`` (``SensorSettings.delay_periods``) the controller's
  readings are that many whole control periods old (a delay line filled by :meth:`Sensors.tick` once per
  period).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from fit.lookup import LookupTables
from lpm.magnets import MagnetModel
from lpm.numerics import bilinear_cell, linear_cell
from lpm.published import STROKE_M

from .config import SensorSettings
from .plant import MagnetChannel, Plant
from .view import MagnetView

__all__ = ["quantise", "lpm_gap", "PositionTable", "Sensors"]

#: How many standard normals the sensors draw from their generator at a time.
NORMAL_BLOCK = 4096


def quantise(val: float, full_scale: float, bits: int) -> float:
    """``val`` rounded to an ADC of ``bits`` bits over ±``full_scale`` (0 bits: unchanged)."""
    if bits <= 0:
        return val
    q = 2.0 * full_scale / (1 << bits)
    return round(val / q) * q


def lpm_gap(ctrl: MagnetModel, i: float, lam: float) -> float:
    """Position from the controller's LPM inverse [m] ((5.54) for the saturable form: g = -ln(1 - lam/psi)/i)."""
    return ctrl.gap_from(i, lam)


class PositionTable:
    """The exported position table gap(i, lambda_sense), as ``fluxdat.h`` evaluates it.

    Its flux axis is normalised per current row, r = (lambda - lo(i)) / (hi(i) - lo(i)), lo/hi linear in
    the current.

    Parameters
    ----------
    lookup : fit.lookup.LookupTables
        The magnet's lookup tables (only the position table and its row bounds are used).
    """

    def __init__(self, lookup: LookupTables):
        ax0, ax1, v = lookup.pos_cur, lookup.pos_r, lookup.position
        self.c0, self.dc, self.n = float(ax0[0]), float(ax0[1] - ax0[0]), len(ax0)
        self.r0, self.dr, self.nr = float(ax1[0]), float(ax1[1] - ax1[0]), len(ax1)
        self.rows = np.asarray(v, float).tolist()
        self.lo, self.hi = list(map(float, lookup.pos_lam_lo)), list(map(float, lookup.pos_lam_hi))
        #: (smallest current, largest current, largest gap) of the table
        self.range = (self.c0, float(ax0[-1]), float(np.nanmax(v)))

    def seat_flux(self, i: float) -> float:
        """Sensed flux [Wb] of the table's seat row (its first gap) at current ``i`` [A] (clamped to the table)."""
        return linear_cell(self.hi, min(max((i - self.c0) / self.dc, 0.0), self.n - 1.0), self.n)

    def __call__(self, i, lam):
        """Gap [m] at coil current ``i`` [A] and sensed flux ``lam`` [Wb] (clamped to the table)."""
        u = min(max((i - self.c0) / self.dc, 0.0), self.n - 1.0)
        a = linear_cell(self.lo, u, self.n)
        b = linear_cell(self.hi, u, self.n)
        w = min(max(((lam - a) / (b - a) - self.r0) / self.dr, 0.0), self.nr - 1.0)
        return bilinear_cell(self.rows, u, w, self.n, self.nr)


class Sensors:
    """The sensor readings of the two coils; the sensors own their state (the flux integrators, the delay lines).

    Parameters
    ----------
    settings : SensorSettings
        Noise, drift, ADC, delay and sensing settings.
    plant : clapper_control.plant.Plant
        The plant whose position the sensors see.
    clock : callable
        Returns the simulation time [s].
    views : dict
        Per coil sign (+1 opener, -1 closer) the controller's :class:`~clapper_control.view.MagnetView`: how a reading
        is turned into a position, and what the controller believes the seated flux and the eddy branch are.
    """

    def __init__(self, settings: SensorSettings, plant: Plant, clock: Callable[[], float],
                 views: dict[int, MagnetView], flux_gain: float = 1.0):
        self.settings, self.plant, self.clock, self.views = settings, plant, clock, views
        #: the integrators' actual gain over the nominal (hardware: the plant side, unknown to the controller)
        self.flux_gain = flux_gain
        self.rng = np.random.default_rng(settings.seed)
        # standard normals drawn from ``rng`` in blocks and consumed in order: the same values, in the same order, as
        # one ``rng.normal`` call per reading (``normal(0, s)`` is ``s`` times the next standard normal), at a
        # fraction of the per-call cost
        self._normals: list[float] = []
        self._next_normal = 0
        #: samples the controller's readings lag behind (sensor delay in whole control periods)
        self.delay = settings.delay_periods
        self._buf = {}
        self._integ = {}  # per coil: the reset offset [Wb], reset time [s] and the linked flux at the reset [Wb]

    def _normal(self, sigma: float) -> float:
        """Return the next Gaussian draw of standard deviation ``sigma`` from the sensors' stream."""
        k = self._next_normal
        if k >= len(self._normals):
            self._normals, k = self.rng.standard_normal(NORMAL_BLOCK).tolist(), 0
        self._next_normal = k + 1
        return sigma * self._normals[k]

    def sensed(self, coil: MagnetChannel, i: float) -> float:
        """Return the flux the sensing coil links (scaled to N_ec): the plant's own table if it has one."""
        if getattr(coil.mag, "has_sense", False):
            return coil.mag.sense(coil.gap(self.plant.x), i)
        return coil.lam - coil.L_ew * i

    def seated_flux(self, coil: MagnetChannel, i: float) -> float:
        """Return the controller's belief of the sensed flux when seated at current i [A].

        From the controller's own model only, never the plant's: the seat row of its position table when it
        has one (the table that gives the position), else its LPM at gap 0.
        """
        view = self.views[coil.sign]
        if view.position is not None:
            return view.position.seat_flux(i)
        return view.ctrl.flux(0.0, i)

    def reset(self, coil: MagnetChannel, believed: float) -> None:
        """Flux integrator reset: from now on it reads ``believed`` plus the change of the true flux.

        Samples taken before the reset stay in the delay line (they are on their way to the controller).
        """
        s0 = self.sensed(coil, coil.current(self.plant.x))
        self._integ[id(coil)] = (believed - s0, self.clock(), s0)

    def reset_at_zero(self, coil: MagnetChannel) -> None:
        """Put ``coil``'s integrator in the state of one reset while the coil was empty (zero flux).

        It then reads its gain times the flux the coil links now: the hardware's history of a coil energised
        from zero into the present state, for a simulation that starts there.
        """
        self._integ[id(coil)] = (0.0, self.clock(), 0.0)

    def tick(self, *coils: MagnetChannel) -> None:
        """Sample ``coils`` at the present instant (once per control period) into the delay lines."""
        if not self.delay:
            return
        for coil in coils:
            buf = self._buf.setdefault(id(coil), deque(maxlen=self.delay + 1))
            buf.append(self.read(coil))

    def measure(self, coil: MagnetChannel) -> tuple[float, float]:
        """(Hall current [A], integrated sensed flux [Wb]) as the controller has them: ``delay`` samples late."""
        if not self.delay:
            return self.read(coil)
        buf = self._buf.get(id(coil))
        if not buf:
            return self.read(coil)
        return buf[0]

    def read(self, coil: MagnetChannel) -> tuple[float, float]:
        """(Hall current [A], integrated sensed flux [Wb]) of ``coil`` at the present instant."""
        cfg = self.settings
        i_m = coil.current(self.plant.x)
        lam_s = self.sensed(coil, i_m)
        i = coil.terminal_current(self.plant.x, i_m)  # what the Hall sensor sees
        if cfg.sensing == "ideal":
            return i_m, lam_s
        i_m = i + (self._normal(cfg.current_noise_A) if cfg.current_noise_A else 0.0)
        offset, t0, s0 = self._integ.get(id(coil), (0.0, 0.0, 0.0))
        # the integrator reads its reset value plus gain x the change of the linked flux, plus its drift
        lam_m = lam_s + offset + (self.flux_gain - 1.0) * (lam_s - s0) + cfg.flux_drift_Wb_per_s * (self.clock() - t0)
        if cfg.flux_noise_Wb:
            lam_m += self._normal(cfg.flux_noise_Wb)
        i_q = quantise(i_m, cfg.current_range_A, cfg.adc_bits)
        view = self.views[coil.sign]
        if view.R_e and i_q > 0.0:  # the identified eddy-current LPM: magnetising current from the terminal one
            # and the command (no current: the diodes block, the coil is empty)
            R = view.ctrl.R
            i_q = max((i_q * (R + view.R_e) - coil.u) / view.R_e, 0.0)
        return i_q, quantise(lam_m, cfg.flux_range_Wb, cfg.adc_bits)

    def gap_variance(self, coil: MagnetChannel, i: float, lam: float) -> float:
        """Variance [m²] of the flux-based gap at (``i`` [A], ``lam`` [Wb]) that the sensors' noise explains.

        The Hall and integrator noise and the ADCs' quantisation (LSB²/12) carried through the position
        table's (or the LPM inverse's) sensitivities dg/di and dg/dlambda at the reading, plus the drift
        the integrator may have collected since its last reset (its full ``c_fd`` (t - t_reset)): what the
        controller can know from its sensors' data sheet, not from the plant.
        """
        st, view = self.settings, self.views[coil.sign]
        gap = view.position if view.position is not None else (lambda ii, ll: lpm_gap(view.ctrl, ii, ll))
        q = (lambda fs: (2.0 * fs / (1 << st.adc_bits)) ** 2 / 12.0) if st.adc_bits > 0 else (lambda fs: 0.0)
        var_i = st.current_noise_A ** 2 + q(st.current_range_A)
        drift = st.flux_drift_Wb_per_s * (self.clock() - self._integ.get(id(coil), (0.0, 0.0, 0.0))[1])
        var_l = st.flux_noise_Wb ** 2 + q(st.flux_range_Wb) + drift * drift
        di, dl = max(st.current_noise_A, 1e-3), max(st.flux_noise_Wb, 1e-6)
        g_i = (gap(i + di, lam) - gap(i - di, lam)) / (2 * di)
        g_l = (gap(i, lam + dl) - gap(i, lam - dl)) / (2 * dl)
        return g_i * g_i * var_i + g_l * g_l * var_l

    def gap_from(self, coil: MagnetChannel, i: float, lam: float):
        """Flux-based gap [m] of one coil, or None outside the position table (current range, far edge)."""
        view = self.views[coil.sign]
        if view.position is not None:
            g = view.position(i, lam)
            lo, hi, g_max = view.position.range
            if not (lo <= i <= hi) or g >= 0.98 * g_max:
                return None
            return min(max(g, 0.0), STROKE_M)
        return min(max(lpm_gap(view.ctrl, i, lam), 0.0), STROKE_M)
