r"""Quasi-static hysteresis loss of the laminated iron per pulse (docs/theory.md §5, beyond the thesis).

Each stroke takes the landing magnet's iron from (nearly) zero flux to a peak and back: one loop
:math:`0 \le B \le B_{pk}` per element and pulse (the flux returns to zero because the armature flies off and
opens the gap; the field in the iron then goes negative, past the coercivity).  Its area
:math:`\oint H\,dB` [J/m³] comes from the Tellinen scalar hysteresis model on the limiting loop of an
analytic Everett function, with the parameter sets that the Modelica Standard Library fitted to the grades'
measured loops
(``Modelica.Magnetic.FluxTubes.Material.HysteresisEverettParameter``, 3-clause BSD, © Modelica Association;
the equations are its ``Utilities.everett``, ``GenericHystTellinenEverett`` and
``BaseClasses.GenericHysteresisTellinen``).  The Everett function alone does not give minor loops here: as a
Preisach density it is negative in places, and its minor loops come out with negative area.

Why by hand: no well-kept Python library evaluates hysteresis loops of electrical steel (the
Preisach/Jiles-Atherton packages on PyPI are unmaintained research code); the model is 30 lines.

The loss of a magnet per pulse is the sum over its iron elements of the loop area at the element's peak flux
density (from the FEA at the peak state) times the element's volume.  The thesis' iron (0.3 mm VX17.1 /
ORSI H100-30) has no published loops; like the B-H curves, these grades stand in for it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from geometry.params import MagnetGeometry
from lpm.published import MU0

from .driver import solve_currents
from .post import element_B, flux_linkage
from .static import StaticModel, element_areas

__all__ = ["EverettParameters", "EVERETT", "limiting_loop", "tellinen_path", "unipolar_loop", "loop_table",
           "pulse_hysteresis_loss", "hysteresis_curve"]

@dataclass(frozen=True)
class EverettParameters:
    """An analytic Everett function's parameters (the Modelica library's ``HysteresisEverettParameter``)."""

    name: str
    Hsat: float  # [A/m] the hysteresis region -Hsat .. Hsat
    M: float     # [T]
    r: float
    q: float     # [m/A]
    p1: float    # [m/A]
    p2: float    # [m/A]
    Hc: float    # [A/m] the major loop's coercivity
    K: float     # the slope mu0 K of the saturation region


#: The library's sets for the grades of ``fem/data`` (its M270-50A for our M270-35A: it has no 0.35 mm set).
EVERETT = {
    "M400-50A": EverettParameters("M400-50A", 700.0, 0.96642, 0.44216, 0.027763, 0.29943, 0.000757, 43.2967, 50.0),
    "M270-35A": EverettParameters("M270-50A", 650.0, 0.980890, 0.429330, 0.027285, 0.48567, 0.000549, 24.4948,
                                  50.0),
}


def _p(h, e: EverettParameters):
    return (e.M * e.r * (2.0 / np.pi * np.arctan(e.q * h) + 1.0)
            + 2.0 * e.M * (1.0 - e.r) / (1.0 + 0.5 * (np.exp(-e.p1 * h) + np.exp(-e.p2 * h))))


def limiting_loop(H, e: EverettParameters):
    """Return the rising and falling branches B_R(H), B_F(H) [T] of the limiting loop."""
    h = np.clip(np.asarray(H, float), -e.Hsat, e.Hsat)
    P1, P4 = _p(e.Hsat - e.Hc, e), _p(-e.Hsat - e.Hc, e)
    P2, P3 = _p(h - e.Hc, e), _p(-h - e.Hc, e)
    Js = 0.5 * (P1 * P1 - P4 * P4)
    eps = e.M / 1000.0
    lin = MU0 * e.K * np.asarray(H, float)
    return -Js + (P1 * P2 - P3 * P4) + lin - eps / 2, Js + (P4 * P2 - P3 * P1) + lin + eps / 2


def tellinen_path(H, e: EverettParameters, B0: float | None = None) -> np.ndarray:
    """Return B [T] along the field samples ``H`` [A/m] by the Tellinen model, from ``B0`` (default: demagnetised).

    Rising: dB = k dB_R^irr + mu0 K dH with k = (B_F - B)/(B_F - B_R); falling: k = (B - B_R)/(B_F - B_R)
    (k at least 0.01, as in the library).  Integrated with the midpoint of each field step.
    """
    H = np.asarray(H, float)
    R, F = limiting_loop(H, e)
    lin = MU0 * e.K * H
    Ri, Fi = R - lin, F - lin  # the irreversible parts of the branches
    B = np.empty_like(H)
    B[0] = 0.5 * (R[0] + F[0]) if B0 is None else B0
    for n in range(len(H) - 1):
        dH = H[n + 1] - H[n]
        Rm, Fm = 0.5 * (R[n] + R[n + 1]), 0.5 * (F[n] + F[n + 1])
        width = max(Fm - Rm, 1e-12)
        if dH >= 0.0:
            k = max(0.01, (Fm - B[n]) / width)
            dirr = Ri[n + 1] - Ri[n]
        else:
            k = max(0.01, (B[n] - Rm) / width)
            dirr = Fi[n + 1] - Fi[n]
        B[n + 1] = B[n] + k * dirr + MU0 * e.K * dH
    return B


def unipolar_loop(H_pk: float, e: EverettParameters, steps: int = 200, max_cycles: int = 400,
                  settle_T: float = 1e-4) -> tuple[float, float]:
    r"""Return (the loop's area [J/m³], its peak B [T]) of a pulse whose flux returns to zero.

    The landing coil's current rises until the iron's field reaches ``H_pk`` and falls back to zero while the
    armature flies away: with the gap open the flux returns to (nearly) zero, so the iron descends past H = 0
    until B = 0 (the descending leg is followed down to that crossing).  Repeated from the demagnetised state
    until the loop settles (the peak B moves by less than ``settle_T`` a pulse); the area :math:`\oint H\,dB`
    of that last pulse is the loss of each further one.  RuntimeError if it does not settle in ``max_cycles``.
    """
    H_low, B_low, peak = 0.0, None, -np.inf
    down = np.linspace(H_pk, -e.Hsat, 4 * steps + 1)
    for _ in range(max_cycles):
        up = np.linspace(H_low, H_pk, steps + 1)
        b_up = tellinen_path(up, e, B_low)
        b_dn = tellinen_path(down, e, float(b_up[-1]))
        k = int(np.argmax(b_dn <= 0.0)) if np.any(b_dn <= 0.0) else len(down) - 1
        if k > 0 and b_dn[k] < 0.0:  # cut the descending leg where B crosses zero
            f = b_dn[k - 1] / (b_dn[k - 1] - b_dn[k])
            h_end = down[k - 1] + f * (down[k] - down[k - 1])
            h_dn, b_d = np.append(down[:k], h_end), np.append(b_dn[:k], 0.0)
        else:
            h_dn, b_d = down[:k + 1], b_dn[:k + 1]
        h = np.concatenate([up, h_dn[1:]])
        b = np.concatenate([b_up, b_d[1:]])
        if abs(b.max() - peak) < settle_T:
            return float(np.sum(0.5 * (h[1:] + h[:-1]) * np.diff(b))), float(b.max())
        H_low, B_low, peak = float(h[-1]), float(b[-1]), float(b.max())
    raise RuntimeError(f"the pulse loop to {H_pk:g} A/m has not settled after {max_cycles} pulses")


@lru_cache(maxsize=8)
def loop_table(e: EverettParameters, n: int = 48) -> tuple[np.ndarray, np.ndarray]:
    """Return the unipolar loops' peak B [T] and area [J/m³] over peak fields up to ``Hsat`` (B increasing)."""
    Hs = np.geomspace(1.0, e.Hsat, n)
    W, Bp = zip(*(unipolar_loop(h, e) for h in Hs), strict=True)
    return np.concatenate([[0.0], Bp]), np.concatenate([[0.0], np.maximum.accumulate(np.maximum(W, 0.0))])


def pulse_hysteresis_loss(model: StaticModel, a: np.ndarray, geom: MagnetGeometry, materials: dict) -> float | None:
    """Return the hysteresis loss [J] of one unipolar pulse whose peak field is the potentials ``a`` (P1).

    ``materials``: region -> B-H curve (its ``name`` selects the loop parameters, :data:`EVERETT`); None if a
    region's grade has none.  Past the loop's saturation the loss stays the saturated loop's.
    """
    if model.kernel is None:
        raise ValueError("the hysteresis loss needs element_order 1 (P1): one flux density per element")
    Bx, By = element_B(model, a)
    b = np.hypot(Bx, By)
    area = element_areas(model.mesh)
    total = 0.0
    for region, curve in materials.items():
        if region not in model.mesh.subdomains:
            continue
        e = EVERETT.get(getattr(curve, "name", ""))
        if e is None:
            return None
        Bp, W = loop_table(e)
        els = model.mesh.subdomains[region]
        total += float(np.sum(np.interp(b[els], Bp, W) * area[els]))
    return total * geom.depth_m


def hysteresis_curve(model: StaticModel, geom: MagnetGeometry, materials: dict, currents_A) -> dict | None:
    """Return the pulse loss against the peak flux linkage at ``model``'s gap: static solves at ``currents_A``.

    ``{"current_A", "lambda_Wb", "hysteresis_J"}`` (increasing current, continuation), or None if a region's
    grade has no loop parameters.  A stroke whose landing coil peaks at flux linkage lambda loses
    ``hysteresis_J`` interpolated there.
    """
    out = {"current_A": [], "lambda_Wb": [], "hysteresis_J": []}
    for c, sol in solve_currents(model, geom, currents_A):
        w = pulse_hysteresis_loss(model, sol.a, geom, materials)
        if w is None:
            return None
        out["current_A"].append(c)
        out["lambda_Wb"].append(flux_linkage(model, sol, geom.end_winding_inductance_H))
        out["hysteresis_J"].append(w)
    return out
