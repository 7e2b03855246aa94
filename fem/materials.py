r"""Single-valued B-H curves and the reluctivity :math:`\nu(|B|^2)` used by the solver.

A curve file is CSV with a header ``H_A_per_m,B_T`` and rows starting at
(0, 0), both columns strictly increasing, at least 5 points, no NaN.

From the points the curve :math:`H(B)` is a monotone cubic (PCHIP).  Above
the last point the curve continues smoothly (C1) with a differential
reluctivity that relaxes from the last slope to :math:`1/\mu_0` over
``tail_T`` = 0.1 T:

.. math::
    H(B) = H_n + \frac{B - B_n}{\mu_0}
           + \left(h'_n - \frac{1}{\mu_0}\right)\tau\left(1 - e^{-(B - B_n)/\tau}\right).

That smooth curve is sampled to a dense table (``working_table``) which is
what the solver interpolates (PCHIP again, then slope :math:`1/\mu_0` past
its end) and what ``--export`` writes: another code that interpolates the
exported table monotonically solves the same problem.

For the Newton tangent the solver needs, per element,
:math:`\nu = H/B` and :math:`d = 2\,\partial\nu/\partial(B^2) = (H'(B) - \nu)/B^2`,
so that the tangent reluctivity tensor is :math:`\nu I + d\,B B^T`.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import PchipInterpolator

from lpm.published import MU0, NU0

__all__ = ["BHCurve", "LinearMaterial", "MaterialError", "load_bh_curve", "default_materials_dir"]


class MaterialError(ValueError):
    """A B-H file that cannot be used."""


def default_materials_dir() -> str:
    """Directory holding the shipped B-H curves (``materials/`` of the package, or ``../shared``)."""
    here = os.path.dirname(os.path.abspath(__file__))
    for cand in (os.environ.get("SOLENOID_MATERIALS", ""),
                 os.path.join(here, "data"),
                 os.path.join(os.path.dirname(here), "..", "shared", "materials")):
        if cand and os.path.isdir(cand):
            return os.path.abspath(cand)
    return os.path.join(here, "data")


def _check(name, H, B):
    if len(H) < 5:
        raise MaterialError(f"B-H curve {name}: needs at least 5 points, has {len(H)}")
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(B))):
        raise MaterialError(f"B-H curve {name}: contains NaN or infinite values")
    if H[0] != 0.0 or B[0] != 0.0:
        raise MaterialError(f"B-H curve {name}: first point must be (0, 0)")
    if np.any(np.diff(H) <= 0):
        i = int(np.argmax(np.diff(H) <= 0)) + 1
        raise MaterialError(f"B-H curve {name}: H is not strictly increasing at point {i + 1}")
    if np.any(np.diff(B) <= 0):
        i = int(np.argmax(np.diff(B) <= 0)) + 1
        raise MaterialError(f"B-H curve {name}: B is not strictly increasing at point {i + 1}")
    if np.any(B[1:] / H[1:] < MU0 * (1 - 1e-9)):
        raise MaterialError(f"B-H curve {name}: permeability below mu0 (not a ferromagnetic curve)")


@dataclass(frozen=True)
class BHCurve:
    """A monotone single-valued B-H curve.

    Parameters
    ----------
    name : str
        Material name.
    H_A_per_m, B_T : ndarray
        The raw points [A/m], [T].
    tail_T : float
        Width [T] of the smooth transition to slope mu0 past the last point.
    """

    name: str
    H_A_per_m: np.ndarray
    B_T: np.ndarray
    tail_T: float = 0.1
    _h: PchipInterpolator = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        H = np.asarray(self.H_A_per_m, float)
        B = np.asarray(self.B_T, float)
        _check(self.name, H, B)
        raw = PchipInterpolator(B, H, extrapolate=False)
        Bn, Hn = B[-1], H[-1]
        hpn = float(raw.derivative()(Bn))
        tau = self.tail_T

        def smooth(b):
            b = np.asarray(b, float)
            out = raw(np.minimum(b, Bn))
            d = np.maximum(b - Bn, 0.0)
            ext = Hn + d * NU0 + (hpn - NU0) * tau * (1 - np.exp(-d / tau))
            return np.where(b > Bn, ext, out)

        # dense working table: the raw points plus the tail, to Bn + 15 tau
        tail = Bn + tau * np.array([0.05, 0.1, 0.2, 0.35, 0.5, 0.75, 1, 1.5, 2, 3, 4, 6, 8, 11, 15])
        inner = np.unique(np.concatenate([B, np.linspace(0, Bn, 200)]))
        Bw = np.concatenate([inner, tail])
        Hw = smooth(Bw)
        object.__setattr__(self, "_Bw", Bw)
        object.__setattr__(self, "_Hw", Hw)
        h = PchipInterpolator(Bw, Hw, extrapolate=False)
        object.__setattr__(self, "_h", h)
        object.__setattr__(self, "_dh", h.derivative())
        object.__setattr__(self, "_w", h.antiderivative())
        object.__setattr__(self, "_d2h0", float(h.derivative(2)(0.0)))

    @property
    def working_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(H [A/m], B [T]) exactly as the solver interpolates it."""
        return self._Hw.copy(), self._Bw.copy()

    @property
    def b_end(self) -> float:
        """Last B [T] of the working table; slope 1/mu0 beyond it."""
        return float(self._Bw[-1])

    def H(self, b):
        """Field strength H(B) [A/m] for flux density magnitude ``b`` [T]."""
        b = np.asarray(b, float)
        be, he = self._Bw[-1], self._Hw[-1]
        return np.where(b <= be, self._h(np.minimum(b, be)), he + (b - be) * NU0)

    def dH(self, b):
        """Differential reluctivity dH/dB [A/(m T)]."""
        b = np.asarray(b, float)
        be = self._Bw[-1]
        return np.where(b <= be, self._dh(np.minimum(b, be)), NU0)

    def energy_density(self, b):
        r"""Return the stored energy density :math:`w(B) = \int_0^B H\,dB` [J/m^3]."""
        b = np.asarray(b, float)
        be, he = self._Bw[-1], self._Hw[-1]
        we = float(self._w(be))
        d = np.maximum(b - be, 0.0)
        return np.where(b <= be, self._w(np.minimum(b, be)), we + he * d + 0.5 * NU0 * d * d)

    def coenergy_density(self, b):
        r"""Coenergy density :math:`w'(H) = B H - w(B)` [J/m^3]."""
        b = np.asarray(b, float)
        return b * self.H(b) - self.energy_density(b)

    def nu_d(self, b2):
        r"""Reluctivity :math:`\nu` [m/H] and tangent coefficient :math:`d = (H' - \nu)/B^2` at :math:`B^2` [T^2]."""
        b2 = np.asarray(b2, float)
        b = np.sqrt(b2)
        small = b < 1e-6
        bs = np.where(small, 1.0, b)
        H = self.H(bs)
        nu = np.where(small, self._dh(0.0), H / bs)  # initial reluctivity at B -> 0
        d = np.where(small, 0.0, (self.dH(bs) - nu) / (bs * bs))
        return nu, d


def load_bh_curve(path_or_name: str, materials_dir: str | None = None) -> BHCurve:
    """Load a B-H curve by file path or by name (``NAME.csv`` in ``materials_dir``, then the shipped curves).

    Raises
    ------
    MaterialError
        With one line naming the file and the problem.
    """
    path = path_or_name
    if not os.path.isfile(path):
        for d in ([materials_dir] if materials_dir else []) + [default_materials_dir()]:
            path = os.path.join(d, f"{path_or_name}.csv")
            if os.path.isfile(path):
                break
    if not os.path.isfile(path):
        raise MaterialError(f"B-H curve {path_or_name!r}: no such file ({path})")
    name = os.path.splitext(os.path.basename(path))[0]
    H, B = [], []
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise MaterialError(f"B-H curve {path}: cannot read ({exc})") from None
    if not rows or [c.strip() for c in rows[0]] != ["H_A_per_m", "B_T"]:
        raise MaterialError(f"B-H curve {path}: header must be 'H_A_per_m,B_T'")
    for i, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2:
            raise MaterialError(f"B-H curve {path}: row {i} must have 2 columns")
        try:
            h, b = float(row[0]), float(row[1])
        except ValueError:
            raise MaterialError(f"B-H curve {path}: row {i} is not numeric") from None
        if not (math.isfinite(h) and math.isfinite(b)):
            raise MaterialError(f"B-H curve {path}: row {i} contains NaN or infinity")
        H.append(h)
        B.append(b)
    try:
        return BHCurve(name, np.array(H), np.array(B))
    except MaterialError as exc:
        raise MaterialError(str(exc).replace(f"B-H curve {name}", f"B-H curve {path}")) from None


@dataclass(frozen=True)
class LinearMaterial:
    """Linear material of relative permeability ``mu_r`` (benchmarks, linear-iron checks)."""

    name: str
    mu_r: float

    def nu_d(self, b2):
        """Constant reluctivity [m/H] and zero tangent coefficient."""
        b2 = np.asarray(b2, float)
        return np.full(b2.shape, NU0 / self.mu_r), np.zeros(b2.shape)

    def coenergy_density(self, b):
        """B^2 / (2 mu) [J/m^3]."""
        return 0.5 * NU0 / self.mu_r * np.asarray(b, float) ** 2

    energy_density = coenergy_density  # equal for a linear material

    @property
    def working_table(self):
        """Two-point (H, B) table of the straight line (for export)."""
        return np.array([0.0, 1e6]), np.array([0.0, 1e6 * MU0 * self.mu_r])
