r"""Levenberg-Marquardt fits of the LPM family (``lpm.forms``) to FEA tables, with model selection.

Every form is fitted by :func:`scipy.optimize.least_squares` (``method="lm"``) on the logarithm of
its parameters (all are positive; ``kappa`` enters as ln(kappa - S/2), the seat offset), so the
optimiser never leaves the physical domain.  The two-reluctance form keeps kappa at the geometry's
seat residual (:data:`FIXED`): its gap offset and the linear part of its iron reluctance are
indistinguishable in the unsaturated regime, so fitting both leaves the normal matrix singular.

**Weighting** (stated): the residual vector is

* the relative flux-linkage error :math:`(\lambda_{model} - \lambda)/\lambda` at every control-region
  point (gap <= 2 mm, 0.5-40 A), and
* :data:`FORCE_WEIGHT` times the relative force error :math:`(F_{model} - F)/F` at the points where the
  FEA force exceeds :data:`FORCE_FLOOR_N` (20 N; below it the relative error is noise);

so the fit is joint in the flux linkage and the energy-consistent force of the same coenergy.
Standard errors come from the Jacobian (``fit.lsq``; the delta method turns those of ln p into
those of p), and the information criteria from the same residuals,
:math:`AIC = n\ln(RSS/n) + 2k`, :math:`BIC = n\ln(RSS/n) + k\ln n`.  The form with the lowest BIC is
selected for the controller.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from lpm.forms import FORMS, LeakageParams, LPMParams, TwoReluctanceParams, form_flux, form_force, params_from
from lpm.published import HALF_STROKE_M
from lpm.saturable import TABLE_B1, SaturableParams

from .lsq import LsqResult, least_squares_fit

__all__ = ["FormFit", "fit_form", "fit_forms", "start_values", "FORCE_WEIGHT", "FORCE_FLOOR_N", "CONTROL_CURRENT_A",
           "FIXED"]

FORCE_WEIGHT = 1.0
FORCE_FLOOR_N = 20.0
#: The control region's currents [A] (with gaps up to 2 mm).
CONTROL_CURRENT_A = (0.5, 40.0)
#: Parameters each form keeps at their start value.
FIXED = {"saturable": (), "saturable_leakage": (), "two_reluctance": ("kappa_m",), "fringing": ()}


@dataclass(frozen=True)
class FormFit:
    """One form fitted to one magnet's table, with its quality over the control region."""

    form: str
    params: object
    stderr: dict
    lsq: LsqResult
    lambda_rel_rms: float
    lambda_rel_max: float
    force_rel_rms: float
    force_rel_max: float
    aic: float
    bic: float
    n_points: int

    def summary(self) -> dict:
        """JSON-ready record (``lpm_<magnet>.json``, ``forms``)."""
        return {"parameters": dataclasses.asdict(self.params), "stderr": self.stderr,
                "lambda_rel_rms": self.lambda_rel_rms, "lambda_rel_max": self.lambda_rel_max,
                "force_rel_rms": self.force_rel_rms, "force_rel_max": self.force_rel_max,
                "aic": self.aic, "bic": self.bic, "n_points": self.n_points,
                "optimizer": {"method": "lm", "message": self.lsq.message, "nfev": self.lsq.nfev,
                              "success": self.lsq.success}}


def _to_log(p, names) -> np.ndarray:
    v = dataclasses.asdict(p)
    return np.log([v[k] - HALF_STROKE_M if k == "kappa_m" else v[k] for k in names])


def _from_log(form: str, theta, names, fixed: dict) -> object:
    vals = {k: (HALF_STROKE_M + x if k == "kappa_m" else x) for k, x in zip(names, np.exp(theta), strict=True)}
    return params_from(form, {**fixed, **vals})


def _select(gap, cur, lam, F, max_gap_m, currents):
    x = np.asarray(gap, float).ravel()
    i = np.asarray(cur, float).ravel()
    y = np.asarray(lam, float).ravel()
    f = np.asarray(F, float).ravel()
    keep = (np.isfinite(x) & np.isfinite(i) & np.isfinite(y) & np.isfinite(f) & (y > 0)
            & (x <= max_gap_m * (1 + 1e-9)) & (i >= currents[0] * (1 - 1e-9)) & (i <= currents[1] * (1 + 1e-9)))
    return x[keep], i[keep], y[keep], f[keep]


def fit_form(form: str, gap_m: ArrayLike, current_A: ArrayLike, lambda_Wb: ArrayLike, force_N: ArrayLike, *,
             start: LPMParams, max_gap_m: float = 2.0e-3, currents: Sequence[float] = CONTROL_CURRENT_A,
             force_floor_N: float = FORCE_FLOOR_N, fixed: Sequence[str] | None = None) -> FormFit:
    """Fit ``form`` from ``start`` to the control-region samples (see the module docstring for the weights).

    ``force_floor_N``: forces below it are not fitted (the hinged magnets' 20 N; a smaller actuator needs less).
    ``fixed``: the parameters kept at their start values (default :data:`FIXED` of the form).
    """
    x, i, y, f = _select(gap_m, current_A, lambda_Wb, force_N, max_gap_m, currents)
    if x.size < 8:
        raise ValueError(f"{form}: only {x.size} usable samples in the control region (need at least 8)")
    fixed = {k: getattr(start, k) for k in (FIXED[form] if fixed is None else fixed)}
    names = [fl.name for fl in dataclasses.fields(start) if fl.name not in fixed]
    strong = np.abs(f) > force_floor_N

    def resid(theta: np.ndarray):
        with np.errstate(all="ignore"):  # a trial step far out (an overflowing exp) is a large residual
            p = _from_log(form, theta, names, fixed)
            r_lam = form_flux(p, x, i) / y - 1
            r_F = FORCE_WEIGHT * (form_force(p, x[strong], i[strong]) / f[strong] - 1)
        r = np.concatenate([r_lam, r_F])
        return np.where(np.isfinite(r), r, 1e3)

    theta0 = _to_log(start, names)
    sol = least_squares_fit(resid, theta0, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                            max_nfev=8000)
    p = _from_log(form, sol.theta, names, fixed)
    vals = dataclasses.asdict(p)
    se = {k: float(abs(vals[k] - (HALF_STROKE_M if k == "kappa_m" else 0.0)) * s)
          for k, s in zip(names, sol.stderr, strict=True)}
    se.update({k: 0.0 for k in fixed})  # held fixed
    r_lam = form_flux(p, x, i) / y - 1
    r_F = form_force(p, x[strong], i[strong]) / f[strong] - 1
    n, k = sol.n_residuals, len(names)
    rss = float(np.sum(sol.residuals ** 2))
    return FormFit(form=form, params=p, stderr=se, lsq=sol,
                   lambda_rel_rms=float(np.sqrt(np.mean(r_lam ** 2))), lambda_rel_max=float(np.max(np.abs(r_lam))),
                   force_rel_rms=float(np.sqrt(np.mean(r_F ** 2))) if r_F.size else float("nan"),
                   force_rel_max=float(np.max(np.abs(r_F))) if r_F.size else float("nan"),
                   aic=n * math.log(rss / n) + 2 * k, bic=n * math.log(rss / n) + k * math.log(n), n_points=int(x.size))


def start_values(form: str, magnet: str, saturable: SaturableParams | None = None,
                 seat_residual_gap_m: float | None = None):
    """Documented start of each form: Table B.1 (or a saturable fit) and physical guesses for the rest.

    The two-reluctance form's kappa is S/2 plus ``seat_residual_gap_m`` (the geometry's; default the
    saturable start's offset), and stays there.
    """
    p = saturable or TABLE_B1[magnet]
    if form == "saturable":
        return p
    if form == "saturable_leakage":
        return LeakageParams(p.psi_Wb, p.beta_m_per_A, p.kappa_m, p.alpha_per_A, 0.3e-3)
    # unsaturated: lambda ~ psi beta i / d; the iron adds ~10 % of a 1 mm gap's reluctance, fringing ~10 %
    beta = p.psi_Wb * p.beta_m_per_A
    kappa = HALF_STROKE_M + seat_residual_gap_m if seat_residual_gap_m is not None else p.kappa_m
    return TwoReluctanceParams(p.psi_Wb, beta, kappa, 0.1 * 1e-3 / beta, 0.3e-3, 0.1 * beta / 1e-3)


def _restarts(start):
    """Return the documented start and two more with other leakage (and iron) splits.

    The leakage, fringing and iron terms trade off in the unsaturated regime, and LM can settle in the
    wrong split from one start.
    """
    if isinstance(start, TwoReluctanceParams):
        return [start, dataclasses.replace(start, leakage_H=1.0e-3, iron_A_per_Wb=0.2 * start.iron_A_per_Wb),
                dataclasses.replace(start, leakage_H=0.1e-3, iron_A_per_Wb=3.0 * start.iron_A_per_Wb)]
    if isinstance(start, LeakageParams):
        return [start, dataclasses.replace(start, leakage_H=1.0e-3)]
    return [start]


def fit_forms(magnet: str, gap_m: ArrayLike, current_A: ArrayLike, lambda_Wb: ArrayLike, force_N: ArrayLike,
              max_gap_m: float = 2.0e-3, seat_residual_gap_m: float | None = None) -> tuple[dict, str]:
    """Fit every form of :data:`lpm.forms.FORMS`; returns ({form: FormFit}, the selected form by BIC).

    The saturable form starts from Table B.1; the others start from the saturable fit (their
    common parameters) and the documented guesses of :func:`start_values`.
    """
    out = {}
    out["saturable"] = fit_form("saturable", gap_m, current_A, lambda_Wb, force_N,
                                start=start_values("saturable", magnet), max_gap_m=max_gap_m)
    for form in FORMS[1:]:
        start = start_values(form, magnet, out["saturable"].params, seat_residual_gap_m)
        tries = [fit_form(form, gap_m, current_A, lambda_Wb, force_N, max_gap_m=max_gap_m, start=s)
                 for s in _restarts(start)]
        out[form] = min(tries, key=lambda r: r.lsq.cost)
    selected = min(out, key=lambda k: out[k].bic)
    return out, selected
