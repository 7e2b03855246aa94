"""The initialisation swing: from rest at the spring equilibrium onto the closer (Fig. 5.2)."""

from __future__ import annotations

import math

from lpm.published import HALF_STROKE_M, LANDING_GAP_M

__all__ = ["swing_closed"]


def swing_closed(sim, i_pulse_A: float = 10.0, max_s: float = 0.15, settle_s: float = 0.3e-3) -> dict:
    """Swing the armature from rest onto the closer (initialisation, Fig. 5.2).

    From rest at the spring equilibrium, alternate closer and
    opener pulses, each half a natural period long and current-regulated at ``i_pulse_A``, so the
    armature swings up in resonance; once the closer senses it within the landing gap the closer
    keeps pulling until it is seated (``settle_s`` at the stop), then holds (4 A).  Returns a record.
    """
    cfg, p, m, sens = sim.cfg, sim.plant, sim.mech, sim.sensors
    V = cfg.bridge.supply_V
    p.x, p.v = m.F_v_N / m.k_N_per_m, 0.0
    sim.o.lam = sim.c.lam = 0.0
    sens.reset(sim.o, 0.0)
    sens.reset(sim.c, 0.0)
    half = math.pi * math.sqrt(m.m_kg / m.k_N_per_m)
    t0, catching, t_seat, impact = sim.t, False, None, None
    while sim.t - t0 < max_s:
        n_half = int((sim.t - t0) / half)
        on, off = (sim.c, sim.o) if (catching or n_half % 2 == 0) else (sim.o, sim.c)
        i_on, lam_on = sens.measure(on)
        on.u = V if i_on < i_pulse_A else 0.0
        off.u = -V  # discharging (the diodes block at zero current)
        if sens.measure(off)[0] <= 0.0:
            sens.reset(off, 0.0)
        gap = None  # the closer's gap as the controller measures it
        if on is sim.c and i_on >= cfg.sensors.i_sense_min_A:
            gap = (HALF_STROKE_M + p.x) if cfg.sensors.sensing == "ideal" else sens.gap_from(sim.c, i_on, lam_on)
            catching = catching or (gap is not None and gap <= LANDING_GAP_M)
        imp = sim._advance()  # the impact: measured for the record; the controller does not see it
        impact = max(impact or 0.0, imp) if (imp is not None and p.last_contact < 0) else impact
        # seated: the measured gap within what the sensors' noise explains there (3 sigma of
        # Sensors.gap_variance), or the tolerance (with realistic sensors a gap <= 1 um for 0.3 ms never came)
        tol = cfg.seated_tolerance_m
        if gap is not None and cfg.sensors.sensing != "ideal":
            tol = max(tol, 3.0 * math.sqrt(sens.gap_variance(sim.c, i_on, lam_on)))
        seated = catching and gap is not None and gap <= tol
        t_seat = (t_seat if t_seat is not None else sim.t) if seated else None
        sim._record("init")
        if t_seat is not None and sim.t - t_seat >= settle_s:
            break
    done = t_seat is not None
    if done and not sim.seatcal.settings.enabled:
        sens.reset(sim.c, sens.seated_flux(sim.c, sens.measure(sim.c)[0]))
    # with the seat calibration the closer's integrator keeps what it integrated since its reset at zero
    # current above: the hold that follows calibrates the closer's flux scale, as the hold after a stroke does
    return {"initialised": bool(done), "seated": bool(p.x <= -HALF_STROKE_M), "time_s": sim.t - t0,
            "half_periods": int((sim.t - t0) / half) + 1, "impact_velocity_m_per_s": impact}
