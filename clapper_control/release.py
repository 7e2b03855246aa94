r"""How soon after the release command the armature can leave its seat: the holding coil's flux bound.

At the command the holding coil is driven at -V (thesis Sec. 5.3.2: "to drive the holding force to zero and
minimize the time until motion is incipient").  The armature stays seated while the holding pull exceeds
the force pushing it off the seat -- the spring, its preload and, when opening, the gas on the valve.
At the seat the pull is a function of the coil's flux linkage alone, and the flux falls at
dλ/dt = -V - R i with 0 <= i <= i_hold (the bridge's diode stops -V at zero current), so the delay until
the pull has fallen to the push is bounded by the flux that must go:

.. math:: \frac{\lambda_h - \lambda_r}{V + R\,i_h} \le t_{release} \le \frac{\lambda_h - \lambda_r}{V},

:math:`\lambda_h = \lambda(0, i_h)` the hold flux, :math:`\lambda_r` the flux at which the pull equals the
push.  The lower bound holds for any controller at that supply and hold current; the upper one for a coil
whose every ampere is magnetising (no eddy branch).  No controller shortens it; only a lower hold flux or
a higher voltage does.
"""

from __future__ import annotations

from lpm.magnets import MagnetModel
from lpm.mechanics import MechParams
from lpm.numerics import bisect
from lpm.published import HALF_STROKE_M

__all__ = ["RELEASE_GAP_M", "seat_push_N", "release_delay_bounds"]

#: Motion is incipient once the armature is this far off its seat (``release_s`` of a stroke record).
RELEASE_GAP_M = 1e-9


def seat_push_N(mech: MechParams, opening: bool, gas_N: float = 0.0) -> float:
    """Force [N] pushing the armature off its seat: spring, preload and (opening) the gas holding it closed.

    Closed (x = -S/2): k S/2 + F_v - F_gas toward the opener; open (x = +S/2): k S/2 - F_v toward the closer.
    """
    if opening:
        return mech.k_N_per_m * HALF_STROKE_M + mech.F_v_N - gas_N
    return mech.k_N_per_m * HALF_STROKE_M - mech.F_v_N


def release_delay_bounds(magnet: MagnetModel, push_N: float, i_hold_A: float, supply_V: float) -> dict:
    """Bounds on the delay [s] from the release command until the holding pull at the seat falls to ``push_N``.

    ``magnet``: the holding magnet's model (``flux(gap, i)``, ``force(gap, i)``, ``R``); ``i_hold_A``: the
    current held at the command.  Returns ``t_min_s``, ``t_max_s`` (module docstring), ``i_release_A``, the
    current at which the pull equals the push, and the fluxes ``flux_hold_Wb``, ``flux_release_Wb``.
    A push at or above the hold pull releases at once (both bounds 0); a push <= 0 never releases (ValueError).
    """
    if push_N <= 0.0:
        raise ValueError(f"push {push_N:.1f} N: nothing pushes the armature off its seat, it never releases")
    if supply_V <= 0.0:
        raise ValueError(f"supply {supply_V} V: must be > 0")
    lam_h = float(magnet.flux(0.0, i_hold_A))
    if magnet.force(0.0, i_hold_A) <= push_N:
        return {"t_min_s": 0.0, "t_max_s": 0.0, "i_release_A": float(i_hold_A), "flux_hold_Wb": lam_h,
                "flux_release_Wb": lam_h}
    i_r = bisect(lambda i: magnet.force(0.0, i), push_N, 0.0, i_hold_A, 50)[1]
    lam_r = float(magnet.flux(0.0, i_r))
    d = lam_h - lam_r
    return {"t_min_s": d / (supply_V + magnet.R * i_hold_A), "t_max_s": d / supply_V, "i_release_A": float(i_r),
            "flux_hold_Wb": lam_h, "flux_release_Wb": lam_r}
