r"""The one least-squares result type of the project and the wrapper that fills it.

Every fit (saturable LPM forms, mechanics, geometry calibration) goes through
:func:`least_squares_fit`: :func:`scipy.optimize.least_squares` on the unknowns
divided by ``scale`` (so that columns of the Jacobian have comparable size), and
standard errors from the Jacobian at the solution,

.. math:: \mathrm{cov} = s^2 (J^T J)^{-1},\qquad s^2 = \lVert r\rVert^2 / (n - p),

converted back to the caller's units.  ``r`` is in the units of the residual the
caller returns, so weighted residuals give the weighted-fit covariance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

__all__ = ["LsqResult", "least_squares_fit"]


@dataclass(frozen=True)
class LsqResult:
    """Outcome of one least-squares fit.

    Attributes
    ----------
    theta : ndarray
        Fitted parameters (the caller's units).
    stderr : ndarray
        Their standard errors (NaN where the normal matrix is singular).
    cost : float
        Half the sum of squared residuals at the solution.
    success : bool
        The optimiser's convergence flag.
    message : str
        The optimiser's message.
    nfev : int
        Residual evaluations.
    n_residuals : int
        Number of residuals.
    residuals : ndarray
        The residual vector at the solution.
    """

    theta: np.ndarray
    stderr: np.ndarray
    cost: float
    success: bool
    message: str
    nfev: int
    n_residuals: int
    residuals: np.ndarray


def least_squares_fit(residuals: Callable[[np.ndarray], np.ndarray], theta0: ArrayLike, *,
                      scale: ArrayLike | None = None, n_stderr: int | None = None, **options) -> LsqResult:
    """Minimise ``sum(residuals(theta)**2)`` from ``theta0``; returns an :class:`LsqResult`.

    Parameters
    ----------
    residuals : callable
        ``residuals(theta) -> (m,) array``.
    theta0 : array_like
        Start values (caller's units).
    scale : array_like, optional
        The optimiser works on ``theta / scale`` (default 1).
    n_stderr : int, optional
        Compute standard errors of the first ``n_stderr`` parameters only (all by default).
    **options
        Passed to :func:`scipy.optimize.least_squares` (``method``, tolerances, bounds in scaled
        units, ``x_scale``, ...).
    """
    theta0 = np.asarray(theta0, float)
    scale = np.ones_like(theta0) if scale is None else np.asarray(scale, float)
    sol = least_squares(lambda v: residuals(v * scale), theta0 / scale, **options)
    n, p = sol.fun.size, sol.x.size
    s2 = 2 * sol.cost / max(n - p, 1)
    k = p if n_stderr is None else n_stderr
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        se = np.sqrt(np.clip(np.diag(cov)[:k], 0, None)) * scale[:k]
    except np.linalg.LinAlgError:
        se = np.full(k, np.nan)
    return LsqResult(theta=sol.x * scale, stderr=se, cost=float(sol.cost), success=bool(sol.success),
                     message=str(sol.message), nfev=int(sol.nfev), n_residuals=int(n), residuals=sol.fun)
