r"""The LPM forms fitted to the plunger family's FEA tables, with model selection (docs/plunger.md).

The hinged magnets' fit (:mod:`fit.forms_fit`) starts from the thesis' Table B.1 and fits the control region
of a 50-turn magnet (0.5-40 A, forces above 20 N).  The plunger has 957 turns, works at 0.05-3 A and pulls a
few newtons at its 5 mm stop, so its fit takes the whole table (gaps 0.25-5 mm, currents 0.05-3 A, forces
above 0.5 N) and starts from the geometry:

* the saturation flux linkage of the armature, :math:`\psi_0 = N B_s \pi r_a^2` with :math:`B_s` = 2 T;
* the face permeance of the pole, :math:`\beta_0 = N^2\mu_0\pi r_a^2` [H m];
* the fringing coefficient of its rim, :math:`\varphi_0 = N^2\mu_0 \cdot 2\pi r_a/\pi` [H], over a width of
  one armature radius;
* a gap offset of 0.25 mm (the parasitic guide gap in series) and an iron reluctance of a tenth of a 1 mm gap's.

Unlike the hinged magnets' two-reluctance fit, whose gap offset is the geometry's seat residual and stays
there, every form's offset is fitted: the plunger's gap closes to 0.25 mm only, and no residual is known.

Every form of :data:`lpm.forms.PLUNGER_FORMS` is fitted from two starts, the geometry's and one from the
saturable fit's common parameters (on the P1 and P2 tables both reach the same cost for every form, and
six starts per form, tried, did no better), and the one with the lowest BIC is selected, as for the hinged
magnets.  The residuals and the
weighting are :func:`fit.forms_fit.fit_form`'s.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from geometry.plunger import PLUNGER_GAP_MAX_M, PlungerGeometry
from lpm.forms import PLUNGER_FORMS, FringingParams, LeakageParams, TwoReluctanceParams
from lpm.published import HALF_STROKE_M, MU0
from lpm.saturable import SaturableParams

from .forms_fit import FormFit, fit_form

__all__ = ["PLUNGER_FIT_CURRENTS_A", "PLUNGER_FORCE_FLOOR_N", "PLUNGER_TARGETS", "plunger_starts",
           "fit_plunger_forms", "targets_met"]

#: The currents [A] the plunger's fit covers (its tables' range).
PLUNGER_FIT_CURRENTS_A = (0.05, 3.0)
#: Forces [N] below this are not fitted: the relative error of a few hundred mN is the table's noise.
PLUNGER_FORCE_FLOOR_N = 0.5
#: The selected form's targets: flux-linkage RMS and max, force RMS (relative).
PLUNGER_TARGETS = {"lambda_rel_rms": 0.04, "lambda_rel_max": 0.10, "force_rel_rms": 0.08}
_SATURATION_T = 2.0
_OFFSET_M = 0.25e-3


def plunger_starts(geom: PlungerGeometry) -> dict[str, list]:
    """Return the start values of each form from the geometry (see the module docstring)."""
    area = math.pi * geom.r_armature_m ** 2
    psi = geom.turns * _SATURATION_T * area
    beta = geom.turns ** 2 * MU0 * area
    phi = geom.turns ** 2 * MU0 * 2.0 * geom.r_armature_m
    kappa = HALF_STROKE_M + _OFFSET_M
    iron = 0.1 * 1e-3 / beta
    sat = SaturableParams(psi_Wb=psi, beta_m_per_A=beta / psi, kappa_m=kappa, alpha_per_A=0.1 * beta / psi / 1e-3)
    return {"saturable": [sat],
            "saturable_leakage": [LeakageParams(psi, beta / psi, kappa, sat.alpha_per_A, 1e-3)],
            "two_reluctance": [TwoReluctanceParams(psi, beta, kappa, iron, 1e-3, 0.1 * beta / 1e-3)],
            "fringing": [FringingParams(psi, beta, kappa, iron, phi, geom.r_armature_m)]}


def _from_saturable(form: str, p: SaturableParams) -> list:
    beta = p.psi_Wb * p.beta_m_per_A
    if form == "saturable_leakage":
        return [LeakageParams(p.psi_Wb, p.beta_m_per_A, p.kappa_m, p.alpha_per_A, 0.3e-3)]
    if form == "two_reluctance":
        return [TwoReluctanceParams(p.psi_Wb, beta, p.kappa_m, 0.1 * 1e-3 / beta, 0.3e-3, 0.1 * beta / 1e-3)]
    return [FringingParams(p.psi_Wb, beta, p.kappa_m, 0.1 * 1e-3 / beta, 0.1 * beta / 1e-3, 5e-3)]


def fit_plunger_forms(geom: PlungerGeometry, gap_m: ArrayLike, current_A: ArrayLike, lambda_Wb: ArrayLike,
                      attraction_N: ArrayLike) -> tuple[dict[str, FormFit], str]:
    """Fit every plunger form to the tables; returns ({form: FormFit}, the selected form by BIC).

    ``attraction_N`` is the force's magnitude (the forms' force closes the gap and is positive; the FEA's is
    negative).  Each form keeps the best of its starts (lowest cost).
    """
    kw = {"max_gap_m": PLUNGER_GAP_MAX_M * 1.02, "currents": PLUNGER_FIT_CURRENTS_A,
          "force_floor_N": PLUNGER_FORCE_FLOOR_N, "fixed": ()}  # no seat residual is known: every offset fitted
    x, i, lam, F = (np.asarray(a, float) for a in (gap_m, current_A, lambda_Wb, attraction_N))
    out = {}
    for form, starts in plunger_starts(geom).items():
        if form != "saturable":  # and, as for the hinged magnets, from the saturable fit's common parameters
            starts = starts + _from_saturable(form, out["saturable"].params)
        out[form] = min((fit_form(form, x, i, lam, F, start=s, **kw) for s in starts), key=lambda r: r.lsq.cost)
    assert tuple(out) == PLUNGER_FORMS
    return out, min(out, key=lambda k: out[k].bic)


def targets_met(fit: FormFit) -> dict[str, bool]:
    """Return, per target of :data:`PLUNGER_TARGETS`, whether ``fit`` meets it."""
    return {k: bool(getattr(fit, k) <= v) for k, v in PLUNGER_TARGETS.items()}
