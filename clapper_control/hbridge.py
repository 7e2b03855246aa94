"""The H-bridge of one coil, averaged over its 50 kHz PWM period (docs/theory.md §8, Sec. 6.5.14).

Modes: +V (T1, T2 on), 0 V free-wheel (T2 on), -V (T2 off, the diodes conduct; only while
i > 0 — the flux cannot go below zero, which is the diodes blocking).  PWM on T1 gives any
average voltage in [-V, +V].  The 40 A limit is a chopper: no more supply at the limit, the
reverse voltage if the current still rises past 102 % of it.  The hold regulator is the
thesis' on-off current control (4.0 A ± 0.1 A).
"""

from __future__ import annotations

__all__ = ["clip_to_supply", "diode_block", "current_limit", "hold_voltage"]


def clip_to_supply(u_V: float, supply_V: float) -> float:
    """Return the average voltage the bridge can apply for a command ``u_V`` [V]."""
    return min(max(u_V, -supply_V), supply_V)


def diode_block(u_V: float, lam_Wb: float) -> float:
    """Block the -V mode once the coil carries no current (flux <= 0): the diodes."""
    return 0.0 if (u_V < 0 and lam_Wb <= 0.0) else u_V


def current_limit(u_V: float, i_A: float, limit_A: float, supply_V: float) -> float:
    """Chop at the current limit: no more supply at ``limit_A``, reverse above 102 % of it."""
    if i_A >= limit_A:
        return min(u_V, 0.0) if i_A < 1.02 * limit_A else -supply_V
    return u_V


def hold_voltage(i_A: float, u_prev_V: float, i_hold_A: float, band_A: float, supply_V: float,
                 discharge_V: float = 0.0) -> float:
    """On-off hold regulation: +V below ``i_hold_A - band_A``, 0 V or ``-discharge_V`` above ``i_hold_A + band_A``.

    Free-wheeling (0 V) keeps the current; ``-discharge_V`` brings it down fast to a lower hold level.
    """
    if i_A < i_hold_A - band_A:
        return supply_V
    if i_A > i_hold_A + band_A:
        return -discharge_V if discharge_V else 0.0
    return u_prev_V
