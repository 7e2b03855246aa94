"""The landing profile's integration from the seat outward (:meth:`clapper_control.landing.ProfileLanding.start`).

One plain function of floats and arrays, run as it is or compiled by numba through :mod:`lpm.jit` (the same
function object's code, as the plant's kernels are; ``CLAPPER_PLANT=python`` runs both interpreted).  Planning a
profile integrates up to 1500 steps for each slew fraction it tries: ~6.5 ms interpreted per stroke, an eighth
of a simulated cycle's cost, which is why it is compiled where numba is installed.
"""

from __future__ import annotations

import math

import numpy as np

from lpm.jit import compile_kernels

from .plant_kernel import compiled_available

__all__ = ["natural_profile", "profile_kernel"]


def natural_profile(gs, h, k, m_kg, F_pre, F_d, F_seat, rate, vf, half_stroke):
    """Return the profile's speed and deceleration (v, dec) at the gaps ``gs`` [m] (``gs[j] = j h``) from the seat.

    The pull F = k (S/2 - g) - F_pre + F_d - m dec (at least 1 mN) rises at ``rate`` sqrt(F / F_seat) [N/s], so
    v (k + m d(dec)/dg) = that rate, d(dec)/dg >= 0; dec(0) = 0 and v(0) = ``vf``; explicit steps of ``h``.
    """
    n = gs.shape[0] - 1
    vn, dn = np.empty(n + 1), np.empty(n + 1)
    v, dec = vf, 0.0
    vn[0], dn[0] = v, dec
    for j in range(1, n + 1):
        Fp = k * (half_stroke - gs[j - 1]) - F_pre + F_d - m_kg * dec
        if 1e-3 > Fp:  # max(Fp, 1e-3), as max() picks it
            Fp = 1e-3
        a = rate * math.sqrt(Fp / F_seat) / (m_kg * v) - k / m_kg
        if 0.0 > a:
            a = 0.0
        dec += a * h
        v = math.sqrt(v * v + 2 * dec * h)
        vn[j], dn[j] = v, dec
    return vn, dn


def profile_kernel(compiled: bool | None = None):
    """Return :func:`natural_profile`, compiled by numba when ``compiled`` (default: where numba is available)."""
    if compiled is None:
        compiled = compiled_available()
    return compile_kernels((natural_profile,))["natural_profile"] if compiled else natural_profile
