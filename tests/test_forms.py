"""The LPM family (issue 13): each form's force and flux linkage come from its coenergy, its inverses
invert, the controller's derivatives are right, and the fits recover known parameters from a start
20-30 % away — and fail when the optimiser is switched off."""

import dataclasses

import numpy as np
import pytest

import fit.forms_fit as FF
from lpm.forms import (
    FORMS,
    PLUNGER_FORMS,
    FringingParams,
    LeakageParams,
    TwoReluctanceParams,
    form_coenergy,
    form_flux,
    form_force,
    magnet_for,
)
from lpm.published import HALF_STROKE_M
from lpm.saturable import TABLE_B1

P = {
    "saturable": TABLE_B1["opener"],
    "saturable_leakage": LeakageParams(0.12, 7.0e-5, 4.09e-3, 2.0e-3, 0.6e-3),
    "two_reluctance": TwoReluctanceParams(0.128, 5.3e-6, 4.104e-3, 20.0, 0.9e-3, 4e-3),
    # the plunger's fit (docs/plunger.md): face and rim permeance, 0.22 mm offset, 957 turns
    "fringing": FringingParams(0.185, 3.7e-5, HALF_STROKE_M + 0.22e-3, 0.028, 0.021, 0.019),
}
GAPS = np.array([0.0, 0.05e-3, 0.3e-3, 1.0e-3, 2.0e-3, 6.0e-3])
CURRENTS = np.array([0.5, 3.0, 8.0, 20.0, 40.0])


@pytest.mark.parametrize("form", PLUNGER_FORMS)
def test_force_and_flux_are_the_derivatives_of_the_coenergy(form):
    p = P[form]
    G, Ic = np.meshgrid(GAPS + 1e-4, CURRENTS, indexing="ij")
    h_x, h_i = 1e-8, 1e-4
    # x toward the poles: dW'/dx = -dW'/dgap
    F_fd = -(form_coenergy(p, G + h_x, Ic) - form_coenergy(p, G - h_x, Ic)) / (2 * h_x)
    lam_fd = (form_coenergy(p, G, Ic + h_i) - form_coenergy(p, G, Ic - h_i)) / (2 * h_i)
    # central differences: truncation ~1e-8 relative; deep in saturation the coenergy is ill-conditioned in
    # the main flux (dh/dlambda_m ~ 1e6), a 1e-12 J rounding in W' is 1e-8 of lambda at this current step
    np.testing.assert_allclose(form_force(p, G, Ic), F_fd, rtol=1e-5)
    np.testing.assert_allclose(form_flux(p, G, Ic), lam_fd, rtol=1e-6)


@pytest.mark.parametrize("form", FORMS)
def test_scalar_magnet_matches_the_vector_model_and_inverts_it(form):
    p = P[form]
    mag = magnet_for(p, 0.5)
    for gap in GAPS:
        for i in CURRENTS:
            lam = float(form_flux(p, gap, i))
            assert mag.flux(gap, i) == pytest.approx(lam, rel=1e-12)
            assert mag.force(gap, i) == pytest.approx(float(form_force(p, gap, i)), rel=1e-12)
            assert mag.coenergy(gap, i) == pytest.approx(float(form_coenergy(p, gap, i)), rel=1e-10)
            # current from flux inverts lambda(x, i): backward to 1e-12 everywhere, forward to 1e-9 wherever
            # the inverse is conditioned for it (the published form, deep in saturation without leakage,
            # has dlambda/di ~ 1e-13 H at 40 A on the seat: there i(lambda) is determined only to ~1e-4)
            i_back = mag.current(gap, lam)
            assert mag.flux(gap, i_back) == pytest.approx(lam, rel=1e-12)
            if i * mag.dflux_di(gap, i) / lam > 1e-5:
                assert i_back == pytest.approx(i, rel=1e-9)
            # the position inverse and the flat map: backward always, forward where lambda (force) still
            # changes by 1 ppm per micrometre (per 1e-4 of the current), i.e. where they determine the answer
            g_back = mag.gap_from(i, lam)
            assert mag.flux(max(g_back, 0.0), i) == pytest.approx(lam, rel=1e-11)
            if abs(mag.dflux_dy(gap, i)) / lam > 1.0:
                assert g_back == pytest.approx(gap, abs=1e-9)
            F = mag.force(gap, i)
            i_F = mag.current_for_force(gap, F)
            assert mag.force(gap, i_F) == pytest.approx(F, rel=1e-9)
            if mag.force(gap, 1.0001 * i) / F - 1 > 1e-6:
                assert i_F == pytest.approx(i, rel=1e-6)


@pytest.mark.parametrize("form", FORMS)
def test_controller_derivatives_at_fixed_flux_match_finite_differences(form):
    mag = magnet_for(P[form], 0.5)
    for gap in (0.05e-3, 0.5e-3, 1.5e-3):
        for i in (2.0, 10.0, 30.0):
            y, lam = HALF_STROKE_M - gap, mag.flux(gap, i)
            F, F_y, F_lam, i_back = mag.force_flux_derivatives(y, lam)
            assert i_back == pytest.approx(i, rel=1e-9) and F == pytest.approx(mag.force(gap, i), rel=1e-9)

            # finite differences in (y, i), where nothing is ill-conditioned, then the chain rule at fixed lambda:
            # dF/dlambda|y = F_i / lambda_i,  dF/dy|lambda = F_y|i - F_i lambda_y / lambda_i
            hy, hi = 1e-8, 1e-6 * i

            def d_dy(f, gap=gap, i=i, hy=hy):
                return (f(gap - hy, i) - f(gap + hy, i)) / (2 * hy)

            def d_di(f, gap=gap, i=i, hi=hi):
                return (f(gap, i + hi) - f(gap, i - hi)) / (2 * hi)

            F_i, lam_i = d_di(mag.force), d_di(mag.flux)
            F_y_i, lam_y = d_dy(mag.force), d_dy(mag.flux)
            assert F_lam == pytest.approx(F_i / lam_i, rel=1e-5)
            assert F_y == pytest.approx(F_y_i - F_i * lam_y / lam_i, rel=1e-4, abs=1e-3 * abs(F_y_i))
            # (rounding of lambda ~1e-17 Wb over the step: ~1e-12 H absolute)
            assert mag.dflux_di(gap, i) == pytest.approx(lam_i, rel=1e-5, abs=1e-11)
            assert mag.dflux_dy(gap, i) == pytest.approx(lam_y, rel=1e-5, abs=1e-8)


HINGED_GAPS = np.array([0.0, 0.02, 0.05, 0.1, 0.2, 0.33, 0.5, 0.75, 1.0, 1.5, 2.0]) * 1e-3
HINGED_CURRENTS = np.array([0.5, 1, 2, 4, 6, 8, 10, 15, 20, 25, 30, 40.0])


def _synthetic(p, noise=0.002, gaps=HINGED_GAPS, cur=HINGED_CURRENTS, seed=0):
    """Flux linkage and force of ``p`` on (gaps x currents) with 0.2 % relative noise."""
    G, Ic = np.meshgrid(gaps, cur, indexing="ij")
    rng = np.random.default_rng(seed)
    lam = form_flux(p, G, Ic) * (1 + noise * rng.standard_normal(G.shape))
    F = form_force(p, G, Ic) * (1 + noise * rng.standard_normal(G.shape))
    return G, Ic, lam, F


FACTORS = (1.25, 0.75, 1.3, 0.78, 1.22, 0.72)


def _off(form, p):
    """``p`` with each fitted parameter (kappa through its seat offset) 20-30 % off (the fixed ones kept)."""
    v = dataclasses.asdict(p)
    out = {}
    for (k, x), f in zip(v.items(), FACTORS, strict=False):
        if k in FF.FIXED[form]:
            out[k] = x
        else:
            out[k] = HALF_STROKE_M + (x - HALF_STROKE_M) * f if k == "kappa_m" else x * f
    return type(p)(**out)


@pytest.mark.parametrize("form", FORMS)
def test_fit_recovers_the_parameters_from_a_start_20_to_30_percent_away(form):
    p = P[form]
    G, Ic, lam, F = _synthetic(p)
    start = _off(form, p)
    r = FF.fit_form(form, G, Ic, lam, F, start=start)
    assert r.lsq.success
    for k, v in dataclasses.asdict(p).items():
        got = getattr(r.params, k)
        # 0.2 % noise on 132 points: each parameter within 2 % (of kappa's seat offset) and 5 sigma
        ref, val = (v - HALF_STROKE_M, got - HALF_STROKE_M) if k == "kappa_m" else (v, got)
        assert abs(val / ref - 1) < 0.02, (k, got, v)
        assert abs(val - ref) < 5 * r.stderr[k] + 1e-12, (k, got, v, r.stderr[k])
    assert r.lambda_rel_rms < 0.005 and r.force_rel_rms < 0.005


@pytest.mark.parametrize("form", FORMS)
def test_with_the_optimiser_switched_off_the_fit_does_not_recover_them(form, monkeypatch):
    """Negative control: the check above can fail."""
    p = P[form]
    G, Ic, lam, F = _synthetic(p)
    start = _off(form, p)
    real = FF.least_squares_fit

    def no_op(fun, theta0, **kw):
        r = real(fun, theta0, **{**kw, "max_nfev": 1})
        return dataclasses.replace(r, theta=np.asarray(theta0, float))

    monkeypatch.setattr(FF, "least_squares_fit", no_op)
    r = FF.fit_form(form, G, Ic, lam, F, start=start)
    assert r.lambda_rel_rms > 0.02


def test_model_selection_prefers_the_form_that_made_the_data():
    for form in ("saturable_leakage", "two_reluctance"):
        G, Ic, lam, F = _synthetic(P[form])
        # the seat residual is the geometry's, known to the fit (as the FEA table carries it)
        fits, selected = FF.fit_forms("opener", G, Ic, lam, F, seat_residual_gap_m=P[form].kappa_m - HALF_STROKE_M)
        assert selected == form, {k: round(v.bic, 1) for k, v in fits.items()}


# -- the plunger family's fit (fit.plunger_fit) -----------------------------------------------------------------
def _plunger_synthetic(p):
    return _synthetic(p, gaps=np.geomspace(0.25e-3, 5e-3, 12), seed=1,
                      cur=np.array([0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.2, 1.5, 2.0, 2.5, 3.0]))


_PLUNGER_KW = {"max_gap_m": 5.1e-3, "currents": (0.05, 3.0), "force_floor_N": 0.5}


@pytest.mark.parametrize("optimise", [True, False])
def test_the_fringing_fit_recovers_the_plunger_parameters_from_a_start_20_to_30_percent_away(optimise, monkeypatch):
    p = P["fringing"]
    G, Ic, lam, F = _plunger_synthetic(p)
    if not optimise:  # the negative control: with the optimiser off the same check fails
        real = FF.least_squares_fit
        monkeypatch.setattr(FF, "least_squares_fit", lambda fun, theta0, **kw: dataclasses.replace(
            real(fun, theta0, **{**kw, "max_nfev": 1}), theta=np.asarray(theta0, float)))
    r = FF.fit_form("fringing", G, Ic, lam, F, start=_off("fringing", p), **_PLUNGER_KW)
    errors = {k: abs((getattr(r.params, k) - (HALF_STROKE_M if k == "kappa_m" else 0.0))
                     / (v - (HALF_STROKE_M if k == "kappa_m" else 0.0)) - 1)
              for k, v in dataclasses.asdict(p).items()}
    if optimise:
        assert max(errors.values()) < 0.03, errors
        assert r.lambda_rel_rms < 0.005 and r.force_rel_rms < 0.005
    else:
        assert r.lambda_rel_rms > 0.02 and max(errors.values()) > 0.2


def test_plunger_model_selection_prefers_the_form_that_made_the_data():
    from fit.plunger_fit import fit_plunger_forms
    from geometry.plunger import PlungerGeometry

    made = {"fringing": P["fringing"],  # and a plunger whose fringing permeance does not change with the gap
            "two_reluctance": TwoReluctanceParams(0.19, 1.2e-4, HALF_STROKE_M + 0.4e-3, 0.02, 1e-3, 0.018)}
    for form, p in made.items():
        fits, selected = fit_plunger_forms(PlungerGeometry(), *_plunger_synthetic(p))
        assert selected == form, {k: round(v.bic, 1) for k, v in fits.items()}
