r"""A family of lumped-parameter magnet models beyond the published saturable form (docs/theory.md §6).

All in the magnet's own coordinate: valve gap ``gap`` to its poles, :math:`d = \kappa - x =
(\kappa - S/2) + gap`; forces are the energy-consistent valve-equivalent :math:`F = \partial W'/\partial x`
(attraction positive).

(a) **saturable** — the published Ilić-Spong form (:mod:`lpm.saturable`, :class:`~lpm.magnets.SaturableMagnet`).

(b) **saturable + leakage** (:class:`LeakageParams`): the same plus a constant leakage inductance,

.. math:: \lambda = \psi(1 - e^{-ig}) + L_\sigma i,\quad W' = \psi\left(i + \frac{e^{-ig}-1}{g}\right)
          + \tfrac12 L_\sigma i^2,\quad F = \psi g' \frac{1 - (1+ig)e^{-ig}}{g^2}.

(c) **two-reluctance** (:class:`TwoReluctanceParams`): the main flux (linkage :math:`\lambda_m`) crosses the
gap permeance :math:`P(d) = \beta/d + \gamma` (the wedge gap, :math:`\beta/d`, and a fringing permeance
:math:`\gamma` that does not change with the gap) in series with a saturating iron reluctance; a leakage
path in parallel adds :math:`L_\sigma i`.  The current is **explicit in the main flux**,

.. math:: i = \frac{\lambda_m}{P(d)} + h(\lambda_m),\qquad h(\lambda_m) = \frac{a\lambda_m}
          {(1 - \sqrt{\lambda_m/\psi})^2},\qquad \lambda = \lambda_m + L_\sigma i,

with the soft saturation knee of silicon steel (exponent 1/2: fitted to the FEA of laminated M400-50A it
goes there by itself, and then :math:`H = \int h` is closed-form).  From the coenergy
:math:`W' = \frac{\lambda_m^2}{2P} + \lambda_m h - H(\lambda_m) + \frac12 L_\sigma i^2` the force is
:math:`F = \frac{\lambda_m^2}{2}\,\frac{\beta/d^2}{P^2}`.  Unsaturated it is the linear LPM
:math:`\lambda \approx \beta i/(\kappa - x)` (docs/theory.md §6) with iron reluctance, fringing and leakage; saturated,
:math:`\lambda_m \to \psi` and the slope is :math:`L_\sigma` — the near-linear slope above saturation that
the published form has no term for.  The gap offset :math:`\kappa - S/2` and the linear part of the iron
reluctance cannot be told apart in the unsaturated regime, so the fit fixes the former to the geometry's
seat residual.

(d) **fringing** (:class:`FringingParams`, for the plunger family): the two-reluctance circuit without the
leakage inductance, whose gap permeance has a fringing part that *does* change with the gap,

.. math:: P(d) = \frac{\beta}{d} + \varphi\,\ln\!\left(1 + \frac{w}{d}\right),\qquad
          F = \frac{\lambda_m^2}{2}\,\frac{-P'(d)}{P^2},\quad -P'(d) = \frac{\beta}{d^2} + \frac{\varphi w}{d(d+w)}.

The logarithm is Roters' permeance of the flux that bulges out of a gap between two faces, over a rim of
width ``w`` (per unit length of the rim, :math:`(\mu_0/\pi)\ln(1 + \pi w/d)` for a half annulus; ``phi``
carries :math:`N^2\mu_0` times the rim's length over pi).  A plunger's working gap opens to several
millimetres, where that flux is a large share of the whole and carries force; a constant fringe permeance
carries none.  It has the same six parameters as the two-reluctance form, and its gap offset is fitted
(the logarithm's shape tells it from the iron reluctance).

Vectorised model functions (``flux``, ``force``, ``coenergy`` on arrays, for fitting) and scalar magnets
(:class:`LeakageMagnet`, :class:`TwoReluctanceMagnet`, pure ``math``, for the 50 kHz controller) implement
the same formulas; ``tests/test_forms.py`` checks F = dW'/dx, lambda = dW'/di and the inverses.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import ArrayLike

from .magnets import SaturableMagnet
from .published import HALF_STROKE_M
from .saturable import SaturableParams
from .saturable import coenergy as sat_coenergy
from .saturable import flux_linkage as sat_flux
from .saturable import force as sat_force

__all__ = ["FORMS", "PLUNGER_FORMS", "FringingParams", "LeakageParams", "TwoReluctanceParams", "form_of",
           "params_from", "magnet_for", "LeakageMagnet", "TwoReluctanceMagnet", "form_flux", "form_force",
           "form_coenergy", "PARAMETERS"]

#: The form names, in order of complexity.
FORMS = ("saturable", "saturable_leakage", "two_reluctance")


@dataclass(frozen=True)
class LeakageParams:
    """Form (b): the saturable LPM plus a leakage inductance ``leakage_H`` [H] (other fields as Table B.1)."""

    psi_Wb: float
    beta_m_per_A: float
    kappa_m: float
    alpha_per_A: float
    leakage_H: float


@dataclass(frozen=True)
class TwoReluctanceParams:
    """Form (c): gap and saturating iron reluctance in series, leakage in parallel.

    Parameters
    ----------
    psi_Wb : float
        Saturation flux linkage of the main path [Wb].
    beta_m_per_A : float
        Gap permeance coefficient [H m]: the gap permeance is beta / (kappa - x) + fringe_H.
    kappa_m : float
        kappa [m]: kappa - S/2 is the gap offset at the seat (valve coordinates).
    iron_A_per_Wb : float
        Unsaturated iron reluctance as current per flux linkage, a [A/Wb].
    leakage_H : float
        Leakage inductance [H].
    fringe_H : float
        Gap-independent (fringing) permeance in parallel with the gap, as an inductance [H].
    """

    psi_Wb: float
    beta_m_per_A: float
    kappa_m: float
    iron_A_per_Wb: float
    leakage_H: float
    fringe_H: float


@dataclass(frozen=True)
class FringingParams:
    """Form (d): gap permeance beta/d + phi ln(1 + w/d) in series with the saturating iron reluctance.

    Parameters
    ----------
    psi_Wb : float
        Saturation flux linkage of the main path [Wb].
    beta_m_per_A : float
        Face permeance coefficient [H m] (the face term of the gap permeance is beta / d).
    kappa_m : float
        kappa [m]: kappa - S/2 is the gap offset (d = kappa - S/2 + gap).
    iron_A_per_Wb : float
        Unsaturated iron reluctance as current per flux linkage, a [A/Wb].
    fringe_coeff_H : float
        Fringing permeance coefficient phi [H] (N^2 mu0 times the rim's length over pi).
    fringe_width_m : float
        Width w [m] of the rim over which the flux fringes.
    """

    psi_Wb: float
    beta_m_per_A: float
    kappa_m: float
    iron_A_per_Wb: float
    fringe_coeff_H: float
    fringe_width_m: float


PARAMETERS = {"saturable": SaturableParams, "saturable_leakage": LeakageParams, "two_reluctance": TwoReluctanceParams,
              "fringing": FringingParams}
#: The parameters of any form.
LPMParams = SaturableParams | LeakageParams | TwoReluctanceParams | FringingParams
#: The forms offered to the plunger family (the hinged magnets are fitted with :data:`FORMS`).
PLUNGER_FORMS = FORMS + ("fringing",)


def form_of(p: LPMParams) -> str:
    """Return the form name of a parameter set."""
    for name, cls in PARAMETERS.items():
        if isinstance(p, cls):
            return name
    raise TypeError(f"not an LPM parameter set: {type(p).__name__}")


def params_from(form: str, values: Sequence[float]) -> object:
    """Parameters of ``form`` from a dict (by field name) or a sequence (in field order)."""
    cls = PARAMETERS[form]
    if isinstance(values, dict):
        return cls(**{f.name: float(values[f.name]) for f in fields(cls)})
    return cls(*(float(v) for v in values))


# -- form (c), vectorised ------------------------------------------------------------------------------------
def _offset(p):
    return p.kappa_m - HALF_STROKE_M


def _perm(p, d):
    """Return the gap permeance P(d) [H] of form (c) or (d)."""
    if isinstance(p, FringingParams):
        return p.beta_m_per_A / d + p.fringe_coeff_H * np.log1p(p.fringe_width_m / d)
    return p.beta_m_per_A / d + p.fringe_H


def _perm_slope(p, d):
    """Return -dP/dd [H/m] of form (c) or (d)."""
    if isinstance(p, FringingParams):
        return p.beta_m_per_A / (d * d) + p.fringe_coeff_H * p.fringe_width_m / (d * (d + p.fringe_width_m))
    return p.beta_m_per_A / (d * d)


def _leakage(p):
    return getattr(p, "leakage_H", 0.0)


def _h(p, lm):
    w = 1.0 - np.sqrt(lm / p.psi_Wb)
    return p.iron_A_per_Wb * lm / (w * w)


def _dh(p, lm):
    w = 1.0 - np.sqrt(lm / p.psi_Wb)
    return p.iron_A_per_Wb / (w * w * w)


#: Below this sqrt(lambda_m / psi) the iron energy H is summed as its series (the closed form cancels there).
_SERIES_BELOW = 0.2
_SERIES_K = np.arange(4, 60)
_SERIES_C = 1.0 - 3.0 / _SERIES_K


def _iron_energy_bracket(s):
    """1/(1-s) + 3 ln(1-s) - 3(1-s) + (1-s)^2/2 + 3/2 = sum_{k>=4} (1 - 3/k) s^k (vectorised)."""
    s = np.asarray(s, float)
    w = 1.0 - s
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = 1.0 / w + 3.0 * np.log(w) - 3.0 * w + 0.5 * w * w + 1.5
    series = np.sum(_SERIES_C * np.power.outer(np.minimum(s, _SERIES_BELOW), _SERIES_K), axis=-1)
    return np.where(s < _SERIES_BELOW, series, closed)


def _H(p, lm):
    """Iron energy int_0^lambda_m h = 2 a psi^2 [sum_{k>=4} (1 - 3/k) s^k], s = sqrt(lambda_m / psi)."""
    return 2.0 * p.iron_A_per_Wb * p.psi_Wb ** 2 * _iron_energy_bracket(np.sqrt(lm / p.psi_Wb))


def _main_flux(p, d, i, iters=100):
    """lambda_m solving i = lambda_m / P(d) + h(lambda_m) (Newton from above: the function is convex)."""
    i = np.asarray(i, float)
    P = _perm(p, d)
    lm = np.minimum(i * P, p.psi_Wb * (1 - 1e-12))
    lm = np.where(i > 0, lm, 0.0)
    for _ in range(iters):
        step = (lm / P + _h(p, lm) - i) / (1.0 / P + _dh(p, lm))
        lm = np.clip(lm - step, 0.0, p.psi_Wb * (1 - 1e-15))
        if np.all(np.abs(step) <= 1e-15 * p.psi_Wb):
            break
    return lm


def _two_flux(p, gap, i):
    d = _offset(p) + np.asarray(gap, float)
    return _main_flux(p, d, i) + _leakage(p) * np.asarray(i, float)


def _two_force(p, gap, i):
    d = _offset(p) + np.asarray(gap, float)
    P = _perm(p, d)
    return 0.5 * _main_flux(p, d, i) ** 2 * _perm_slope(p, d) / (P * P)


def _two_coenergy(p, gap, i):
    d = _offset(p) + np.asarray(gap, float)
    i = np.asarray(i, float)
    lm = _main_flux(p, d, i)
    return lm * lm / (2 * _perm(p, d)) + lm * _h(p, lm) - _H(p, lm) + 0.5 * _leakage(p) * i * i


def _leak_sat(p):
    return SaturableParams(p.psi_Wb, p.beta_m_per_A, p.kappa_m, p.alpha_per_A)


def form_flux(p: LPMParams, gap_m: ArrayLike, i_A: ArrayLike):
    """lambda(gap, i) [Wb] of any form (vectorised)."""
    if isinstance(p, SaturableParams):
        return sat_flux(p, gap_m, i_A)
    if isinstance(p, LeakageParams):
        return sat_flux(_leak_sat(p), gap_m, i_A) + p.leakage_H * np.asarray(i_A, float)
    return _two_flux(p, gap_m, i_A)


def form_force(p: LPMParams, gap_m: ArrayLike, i_A: ArrayLike):
    """Valve force F = dW'/dx [N] of any form (vectorised)."""
    if isinstance(p, SaturableParams):
        return sat_force(p, gap_m, i_A)
    if isinstance(p, LeakageParams):
        return sat_force(_leak_sat(p), gap_m, i_A)
    return _two_force(p, gap_m, i_A)


def form_coenergy(p: LPMParams, gap_m: ArrayLike, i_A: ArrayLike):
    """Coenergy W'(gap, i) [J] of any form (vectorised)."""
    if isinstance(p, SaturableParams):
        return sat_coenergy(p, gap_m, i_A)
    if isinstance(p, LeakageParams):
        i = np.asarray(i_A, float)
        return sat_coenergy(_leak_sat(p), gap_m, i) + 0.5 * p.leakage_H * i * i
    return _two_coenergy(p, gap_m, i_A)


# -- scalar magnets --------------------------------------------------------------------------------------------
class LeakageMagnet(SaturableMagnet):
    """Form (b) in gap coordinates for the controller; the force is that of the saturable part."""

    def __init__(self, p: LeakageParams, R_ohm: float, lever: float = 1.0):
        super().__init__(_leak_sat(p), R_ohm, lever)
        self.p, self.L = p, p.leakage_H

    def with_lever(self, lever: float) -> LeakageMagnet:
        """Return the same magnet with another force factor."""
        return LeakageMagnet(self.p, self.R, lever)

    def flux(self, gap: float, i: float):
        """lambda(gap, i) [Wb]."""
        return self.psi * (1.0 - math.exp(-i * self.g(gap))) + self.L * i

    def current(self, gap: float, lam: float):
        """i(gap, lambda) [A]: Newton on the concave, increasing lambda(i) from the left."""
        if lam <= 0.0:
            return 0.0
        g, psi, L = self.g(gap), self.psi, self.L
        i = lam / (psi * g + L)
        for _ in range(80):
            e = math.exp(-i * g)
            step = (psi * (1.0 - e) + L * i - lam) / (psi * g * e + L)
            i -= step
            if abs(step) <= 1e-13 * (1.0 + i):
                break
        return i

    def coenergy(self, gap: float, i: float):
        """W'(gap, i) [J]."""
        return SaturableMagnet.coenergy(self, gap, i) + 0.5 * self.L * i * i

    def dflux_di(self, gap: float, i: float):
        """D lambda / d i [H]."""
        g = self.g(gap)
        return self.psi * g * math.exp(-i * g) + self.L

    def force_flux_derivatives(self, y: float, lam: float):
        """F [N], dF/dy at fixed lambda [N/m], dF/dlambda at fixed y [N/Wb], and i [A]."""
        gap = max(HALF_STROKE_M - y, 0.0)
        i = self.current(gap, lam)
        d = self.off + gap
        g = self.beta / d + self.alpha
        gp, gpp = self.beta / (d * d), 2 * self.beta / d ** 3
        u = i * g
        e = math.exp(-u)
        phi = -math.expm1(-u) - u * e
        lam_i, lam_y = self.psi * g * e + self.L, self.psi * i * gp * e
        F = self.psi * gp * phi / (g * g)
        F_i = self.psi * gp * u * e / g
        F_y = self.psi * (gpp * phi / (g * g) + gp * u * e * i * gp / (g * g) - 2 * gp * gp * phi / g ** 3)
        s = self.lever
        return s * F, s * (F_y - F_i * lam_y / lam_i), s * F_i / lam_i, i

    def current_for_force(self, gap: float, F: float):
        """Return the current [A] that makes the force F at ``gap`` (Lambert W_-1); NaN if unreachable."""
        return SaturableMagnet.current_for_force(self, gap, F)

    def gap_from(self, i: float, lam: float):
        """Return the gap [m] at which current i [A] links lambda [Wb] (the position inverse (5.54))."""
        g = -math.log1p(-min(max(lam - self.L * i, 0.0) / self.psi, 1 - 1e-12)) / i
        return self.beta / max(g - self.alpha, 1e-9) - self.off


class TwoReluctanceMagnet:
    """Form (c) in gap coordinates for the controller (see the module docstring)."""

    has_sense = False

    def __init__(self, p: TwoReluctanceParams, R_ohm: float, lever: float = 1.0):
        self.p, self.R, self.lever = p, R_ohm, lever
        self.psi, self.beta, self.a, self.L, self.fringe = (p.psi_Wb, p.beta_m_per_A, p.iron_A_per_Wb, p.leakage_H,
                                                            p.fringe_H)
        self.off = p.kappa_m - HALF_STROKE_M
        self.end_winding_H = 0.0

    def with_lever(self, lever: float) -> TwoReluctanceMagnet:
        """Return the same magnet with another force factor."""
        return TwoReluctanceMagnet(self.p, self.R, lever)

    def _d(self, gap: float):
        return self.off + (gap if gap > 0.0 else 0.0)

    def _h(self, lm):
        w = 1.0 - math.sqrt(lm / self.psi)
        return self.a * lm / (w * w)

    def _dh(self, lm):
        w = 1.0 - math.sqrt(lm / self.psi)
        return self.a / (w * w * w)

    def _K(self, d):
        """(beta/d^2)/P^2: the force per half squared main flux [N/Wb^2]."""
        P = self.beta / d + self.fringe
        return self.beta / (d * d * P * P)

    def main_current(self, gap: float, lm: float):
        """i(gap, lambda_m) [A]: explicit."""
        return lm / (self.beta / self._d(gap) + self.fringe) + self._h(lm)

    def main_flux(self, gap: float, i: float):
        """lambda_m(gap, i) [Wb] (Newton from above)."""
        if i <= 0.0:
            return 0.0
        P, top = self.beta / self._d(gap) + self.fringe, self.psi * (1 - 1e-15)
        lm = min(i * P, self.psi * (1 - 1e-12))
        for _ in range(100):
            step = (lm / P + self._h(lm) - i) / (1.0 / P + self._dh(lm))
            lm = min(max(lm - step, 0.0), top)
            if abs(step) <= 1e-15 * self.psi:
                break
        return lm

    def _main_from_total(self, gap: float, lam: float):
        """lambda_m with lambda_m + L i(lambda_m) = lambda (Newton from above: convex, increasing)."""
        if lam <= 0.0:
            return 0.0
        P, L, top = self.beta / self._d(gap) + self.fringe, self.L, self.psi * (1 - 1e-15)
        lm = min(lam, self.psi * (1 - 1e-12))
        for _ in range(100):
            q = lm + L * (lm / P + self._h(lm)) - lam
            step = q / (1.0 + L * (1.0 / P + self._dh(lm)))
            lm = min(max(lm - step, 0.0), top)
            if abs(step) <= 1e-15 * self.psi:
                break
        return lm

    def flux(self, gap: float, i: float):
        """lambda(gap, i) [Wb]."""
        return self.main_flux(gap, i) + self.L * i

    def current(self, gap: float, lam: float):
        """i(gap, lambda) [A]."""
        return self.main_current(gap, self._main_from_total(gap, lam)) if lam > 0.0 else 0.0

    def force(self, gap: float, i: float):
        """Valve-equivalent attraction [N] (times ``lever``)."""
        if i <= 0.0:
            return 0.0
        lm = self.main_flux(gap, i)
        return self.lever * 0.5 * lm * lm * self._K(self._d(gap))

    def coenergy(self, gap: float, i: float):
        """W'(gap, i) [J]."""
        lm, d = self.main_flux(gap, i), self._d(gap)
        H = float(_H(self.p, lm))
        return lm * lm / (2 * (self.beta / d + self.fringe)) + lm * self._h(lm) - H + 0.5 * self.L * i * i

    def dflux_di(self, gap: float, i: float):
        """D lambda / d i [H]."""
        lm = self.main_flux(gap, i)
        return 1.0 / (1.0 / (self.beta / self._d(gap) + self.fringe) + self._dh(lm)) + self.L

    def dflux_dy(self, gap: float, i: float):
        """D lambda / d y at fixed current [Wb/m] (y toward the poles)."""
        lm, d = self.main_flux(gap, i), self._d(gap)
        return lm * self._K(d) / (1.0 / (self.beta / d + self.fringe) + self._dh(lm))

    def force_flux_derivatives(self, y: float, lam: float):
        """F [N], dF/dy at fixed lambda [N/m], dF/dlambda at fixed y [N/Wb], and i [A]."""
        gap = max(HALF_STROKE_M - y, 0.0)
        d = self._d(gap)
        lm = self._main_from_total(gap, lam)
        i = self.main_current(gap, lm)
        P = self.beta / d + self.fringe
        K = self.beta / (d * d * P * P)
        den = 1.0 + self.L * (1.0 / P + self._dh(lm))
        dK_dy = 2 * self.beta / (d ** 3 * P * P) - 2 * self.beta ** 2 / (d ** 4 * P ** 3)
        s = self.lever
        F = 0.5 * lm * lm * K
        F_lam = lm * K / den
        F_y = lm * K * (self.L * lm * K / den) + 0.5 * lm * lm * dK_dy
        return s * F, s * F_y, s * F_lam, i

    def current_for_force(self, gap: float, F: float):
        """Return the current [A] that makes the force F at ``gap`` (explicit); NaN if unreachable."""
        if F <= 0:
            return 0.0
        lm = math.sqrt(2 * F / (self.lever * self._K(self._d(gap))))
        return self.main_current(gap, lm) if lm < self.psi else float("nan")

    def gap_from(self, i: float, lam: float):
        """Return the gap [m] at which current i [A] links lambda [Wb] (explicit in the main flux)."""
        lm = min(max(lam - self.L * i, 1e-12), self.psi * (1 - 1e-12))
        P = lm / max(i - self._h(lm), 1e-12)
        return self.beta / max(P - self.fringe, 1e-12) - self.off


def magnet_for(p: LPMParams, R_ohm: float, lever: float = 1.0):
    """Return the scalar magnet of any form's parameters."""
    if isinstance(p, SaturableParams):
        return SaturableMagnet(p, R_ohm, lever)
    if isinstance(p, LeakageParams):
        return LeakageMagnet(p, R_ohm, lever)
    if isinstance(p, TwoReluctanceParams):
        return TwoReluctanceMagnet(p, R_ohm, lever)
    if isinstance(p, FringingParams):  # the plunger's dynamics run on its FEA tables
        raise TypeError("the fringing form has no controller magnet (the plunger family's plant is its FEA tables)")
    raise TypeError(f"not an LPM parameter set: {type(p).__name__}")

