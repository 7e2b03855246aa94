r"""Levenberg-Marquardt fit of the saturable LPM (docs/theory.md §6) to flux-linkage data.

The model :math:`\lambda = \psi(1 - e^{-i g})`, :math:`g = \beta/(\kappa - x) + \alpha`
is fitted per magnet to :math:`\lambda(x, i)` from the FEA tables with
:func:`scipy.optimize.least_squares` (``method="lm"``), optionally jointly
with the valve force :math:`F = \partial W'/\partial x` of the same coenergy
(docs/theory.md §3: the FEA counterpart is T/l_v; no extra lever factor).

The unknowns are scaled by their start values so that the four columns of
the Jacobian have comparable size.  Standard errors come from the Jacobian
at the solution, :math:`\mathrm{cov} = s^2 (J^T J)^{-1}` with
:math:`s^2 = \lVert r\rVert^2/(n - 4)` (r in the units of the residual).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from lpm.published import HALF_STROKE_M
from lpm.saturable import TABLE_B1, SaturableParams, flux_linkage, force

from .lsq import LsqResult, least_squares_fit

__all__ = ["FitResult", "FitError", "fit_saturable", "PARAM_NAMES"]

PARAM_NAMES = ("psi_Wb", "beta_m_per_A", "kappa_m", "alpha_per_A")


class FitError(RuntimeError):
    """The optimiser did not converge (its message is kept)."""


@dataclass
class FitResult:
    """A fitted parameter set with its statistics (SI units)."""

    params: SaturableParams
    stderr: dict
    lsq: LsqResult
    n_points: int
    max_gap_m: float | None
    joint_force: bool
    lambda_rms_Wb: float
    lambda_max_abs_Wb: float
    lambda_rms_rel: float
    force_rms_N: float
    force_max_abs_N: float
    residual_lambda_Wb: np.ndarray  # per data point (same order as the input)
    residual_force_N: np.ndarray

    def summary(self) -> dict:
        """JSON-ready parameters, standard errors, residual statistics and optimiser outcome."""
        return {"parameters": asdict(self.params), "standard_errors": self.stderr, "n_points": self.n_points,
                "fit_region": {"max_gap_m": self.max_gap_m, "joint_force": self.joint_force},
                "residuals": {"lambda_rms_Wb": self.lambda_rms_Wb, "lambda_max_abs_Wb": self.lambda_max_abs_Wb,
                              "lambda_rms_relative": self.lambda_rms_rel, "force_rms_N": self.force_rms_N,
                              "force_max_abs_N": self.force_max_abs_N},
                "optimizer": {"method": "lm", "message": self.lsq.message, "nfev": self.lsq.nfev}}


def _params(theta) -> SaturableParams:
    return SaturableParams(*(float(a) for a in theta))


def fit_saturable(gap_m: ArrayLike, current_A: ArrayLike, lambda_Wb: ArrayLike, force_N: ArrayLike | None = None, *,
                  start: SaturableParams | None = None, magnet: str = "opener", max_gap_m: float | None = None,
                  force_weight: float = 1.0) -> FitResult:
    """Fit psi, beta, kappa, alpha to flux-linkage samples (optionally with forces).

    Parameters
    ----------
    gap_m, current_A, lambda_Wb : array_like
        Valve gap to the poles [m], coil current [A] and flux linkage [Wb]
        (any shape, flattened; non-finite samples are dropped).
    force_N : array_like, optional
        Valve-equivalent force [N]; with it the fit is joint, each residual
        set divided by its data RMS and the force set weighted by ``force_weight``.
    start : SaturableParams
        Start values (default: Table B.1 of ``magnet``).
    max_gap_m : float, optional
        Use only gaps up to this (e.g. 2e-3 for the control region).
    """
    x = np.asarray(gap_m, float).ravel()
    i = np.asarray(current_A, float).ravel()
    lam = np.asarray(lambda_Wb, float).ravel()
    F = None if force_N is None else np.asarray(force_N, float).ravel()
    keep = np.isfinite(x) & np.isfinite(i) & np.isfinite(lam) & (i > 0)
    if F is not None:
        keep &= np.isfinite(F)
    if max_gap_m is not None:
        keep &= x <= max_gap_m * (1 + 1e-9)
    idx = np.nonzero(keep)[0]
    if idx.size < 5:
        raise FitError(f"only {idx.size} usable samples (need at least 5)")
    x, i, lam = x[idx], i[idx], lam[idx]
    if F is not None:
        F = F[idx]
    p0 = start or TABLE_B1[magnet]
    scale = np.array([getattr(p0, k) for k in PARAM_NAMES])
    lam_s = float(np.sqrt(np.mean(lam ** 2)))
    F_s = float(np.sqrt(np.mean(F ** 2))) if F is not None else 1.0
    xmin = float(x.min())

    def resid(theta: np.ndarray):
        p = _params(theta)
        if p.kappa_m - HALF_STROKE_M + xmin <= 0:  # the model's pole would sit inside the data
            return np.full(x.size * (2 if F is not None else 1), 1e3)
        r = flux_linkage(p, x, i) - lam
        if F is None:
            return r
        return np.concatenate([r / lam_s, force_weight * (force(p, x, i) - F) / F_s])

    sol = least_squares_fit(resid, scale, scale=scale, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, max_nfev=4000)
    if not sol.success:
        raise FitError(f"Levenberg-Marquardt did not converge: {sol.message}")
    p = _params(sol.theta)
    r_lam = flux_linkage(p, x, i) - lam
    r_F = force(p, x, i) - F if F is not None else np.array([])
    full_lam = np.full(np.asarray(lambda_Wb).size, np.nan)
    full_lam[idx] = r_lam
    full_F = np.full(np.asarray(lambda_Wb).size, np.nan)
    if F is not None:
        full_F[idx] = r_F
    return FitResult(
        params=p, stderr={k: float(v) for k, v in zip(PARAM_NAMES, sol.stderr, strict=True)}, lsq=sol,
        n_points=int(idx.size), max_gap_m=max_gap_m, joint_force=F is not None,
        lambda_rms_Wb=float(np.sqrt(np.mean(r_lam ** 2))), lambda_max_abs_Wb=float(np.max(np.abs(r_lam))),
        lambda_rms_rel=float(np.sqrt(np.mean((r_lam / lam) ** 2))),
        force_rms_N=float(np.sqrt(np.mean(r_F ** 2))) if F is not None else float("nan"),
        force_max_abs_N=float(np.max(np.abs(r_F))) if F is not None else float("nan"),
        residual_lambda_Wb=full_lam.reshape(np.shape(lambda_Wb)), residual_force_N=full_F.reshape(np.shape(lambda_Wb)),
    )
