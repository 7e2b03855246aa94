import numpy as np
import pytest

from lpm import TABLE_B1, coenergy, dlambda_di, dlambda_dx, flux_linkage, force

# docs/theory.md §3 calibration table (computed there from Table B.1): magnet, gap mm, i A, lambda Wb, F N
CALIBRATION_POINTS = [
    ("opener", 0.10, 10, 0.1325, 1513), ("opener", 0.50, 10, 0.1005, 609), ("opener", 0.50, 20, 0.1264, 1169),
    ("opener", 1.00, 20, 0.1069, 649), ("opener", 1.50, 5.5, 0.0360, 50), ("opener", 1.50, 20, 0.0914, 396),
    ("opener", 2.00, 40, 0.1129, 625), ("closer", 0.50, 20, 0.1037, 1186), ("closer", 1.00, 20, 0.0807, 575),
    ("closer", 1.50, 7.0, 0.0290, 56), ("closer", 1.50, 20, 0.0654, 329), ("closer", 2.00, 40, 0.0846, 577),
    ("opener", 4.00, 20, 0.0566, 87), ("opener", 8.00, 40, 0.0690, 80), ("closer", 8.00, 40, 0.0412, 63),
]


@pytest.mark.parametrize("m,gap,i,lam,F", CALIBRATION_POINTS)
def test_published_lpm_reproduces_spec_table(m, gap, i, lam, F):
    p = TABLE_B1[m]
    # the reference values are rounded to 4 digits / whole newtons
    assert abs(flux_linkage(p, gap * 1e-3, i) - lam) <= 0.6e-4
    assert abs(force(p, gap * 1e-3, i) - F) <= 0.6


def test_force_and_flux_are_derivatives_of_one_coenergy():
    p = TABLE_B1["opener"]
    gap, i = 0.7e-3, 12.0
    h = 1e-7
    # F = dW'/dx with x = S/2 - gap, lambda = dW'/di (central differences, rtol 1e-6)
    dWdx = -(coenergy(p, gap + h, i) - coenergy(p, gap - h, i)) / (2 * h)
    np.testing.assert_allclose(force(p, gap, i), dWdx, rtol=1e-6)
    dWdi = (coenergy(p, gap, i + 1e-5) - coenergy(p, gap, i - 1e-5)) / 2e-5
    np.testing.assert_allclose(flux_linkage(p, gap, i), dWdi, rtol=1e-7)
    dldi = (flux_linkage(p, gap, i + 1e-5) - flux_linkage(p, gap, i - 1e-5)) / 2e-5
    np.testing.assert_allclose(dlambda_di(p, gap, i), dldi, rtol=1e-6)
    dldx = -(flux_linkage(p, gap + h, i) - flux_linkage(p, gap - h, i)) / (2 * h)
    np.testing.assert_allclose(dlambda_dx(p, gap, i), dldx, rtol=1e-6)
