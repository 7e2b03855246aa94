r"""Weak forms of the nonlinear A_z magnetostatic problem (readable reference).

Strong form, planar 2-D, :math:`B = (\partial_y A_z, -\partial_x A_z)`:

.. math::
    -\nabla\cdot\left(\nu(|B|^2)\,\nabla A_z\right) = J_z .

Weak form: find :math:`A` with :math:`A = 0` on the Dirichlet boundary such that

.. math::
    R(A; v) = \int_\Omega \nu(|\nabla A|^2)\,\nabla A\cdot\nabla v\,d\Omega
              - \int_\Omega J_z v\,d\Omega = 0 \quad \forall v .

Newton tangent (3.58, the term :math:`K^G`):

.. math::
    K(A; u, v) = \int_\Omega \nu\,\nabla u\cdot\nabla v
      + 2\frac{d\nu}{d|B|^2}(\nabla A\cdot\nabla u)(\nabla A\cdot\nabla v)\,d\Omega .

The coefficients arrive by keyword: ``w["nu"]`` and ``w["d"]`` (where
:math:`d = 2\,d\nu/d|B|^2`) at the quadrature points, ``w["A"]`` the
current iterate and ``w["j"]`` the current density per unit ampere-turn.
"""

from skfem import BilinearForm, Functional, LinearForm
from skfem.helpers import dot, grad

__all__ = ["reluctivity_stiffness", "reluctivity_tangent", "coil_current_load", "reluctivity_residual",
           "maxwell_torque_density", "maxwell_traction_x", "maxwell_traction_y"]


@BilinearForm
def reluctivity_stiffness(u, v, w):
    """Secant stiffness: nu grad u . grad v."""
    return w["nu"] * dot(grad(u), grad(v))


@BilinearForm
def reluctivity_tangent(u, v, w):
    """Newton tangent: nu grad u . grad v + d (grad A . grad u)(grad A . grad v)."""
    gA = grad(w["A"])
    return w["nu"] * dot(grad(u), grad(v)) + w["d"] * dot(gA, grad(u)) * dot(gA, grad(v))


@LinearForm
def reluctivity_residual(v, w):
    """Assemble the internal 'force' nu grad A . grad v."""
    return w["nu"] * dot(grad(w["A"]), grad(v))


@LinearForm
def coil_current_load(v, w):
    """Source term j v, with j the current density per unit ampere-turn [1/m^2]."""
    return w["j"] * v


@Functional
def maxwell_torque_density(w):
    r"""Integrand of the weighted-band Maxwell-stress torque closing the gap.

    :math:`\mathbf{w}\cdot(\sigma\nabla\phi)` with :math:`\sigma = \nu_0(B\otimes B - \tfrac12|B|^2 I)`
    and :math:`\mathbf{w} = e_z\times(\mathbf{x} - \mathbf{x}_p)`; ``w["phi"]`` is the band weight.
    """
    gA = grad(w["A"])
    bx, by = gA[1], -gA[0]
    gp = grad(w["phi"])
    nu0 = w["nu0"]
    half = 0.5 * (bx * bx + by * by)
    sx = nu0 * ((bx * bx - half) * gp[0] + bx * by * gp[1])
    sy = nu0 * (bx * by * gp[0] + (by * by - half) * gp[1])
    x, y = w.x[0] - w["xp"], w.x[1] - w["yp"]
    return -y * sx + x * sy


def _traction(w):
    gA = grad(w["A"])
    bx, by = gA[1], -gA[0]
    gp = grad(w["phi"])
    half = 0.5 * (bx * bx + by * by)
    return (w["nu0"] * ((bx * bx - half) * gp[0] + bx * by * gp[1]),
            w["nu0"] * (bx * by * gp[0] + (by * by - half) * gp[1]))


@Functional
def maxwell_traction_x(w):
    r"""x-component of :math:`\sigma\nabla\phi`: its integral is the band force on the armature (sign of the torque)."""
    return _traction(w)[0]


@Functional
def maxwell_traction_y(w):
    r"""y-component of :math:`\sigma\nabla\phi` (see :func:`maxwell_traction_x`)."""
    return _traction(w)[1]
