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
import io
import math
import os
import re
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PchipInterpolator

from lpm.errors import InputError
from lpm.published import MU0, NU0
from lpm.textfiles import TextFileError, read_text

__all__ = ["BHCurve", "LinearMaterial", "MaterialError", "load_bh_curve", "default_materials_dir", "MuRLaw",
           "STEEL_9SMNPB28"]


class MaterialError(InputError):
    """A B-H file that cannot be used."""


def default_materials_dir() -> str:
    """Directory holding the B-H curves: ``$SOLENOID_MATERIALS`` if it is a directory, else the shipped ``fem/data``."""
    here = os.path.dirname(os.path.abspath(__file__))
    env = os.environ.get("SOLENOID_MATERIALS", "")
    return os.path.abspath(env) if env and os.path.isdir(env) else os.path.join(here, "data")


#: Physical range of a soft-magnetic B-H curve: saturation below 3 T (the best FeCo alloys reach 2.4 T),
#: fields below 10 MA/m, and a last segment already close to saturation (relative slope <= 100: the
#: tail continues at slope mu0, and a curve that stops on its steep part would jump there).
B_MAX_T = 3.0
H_MAX_A_PER_M = 1e7
LAST_SLOPE_MU_R_MAX = 100.0
#: A material name: letters, digits, '-', '_', '.' (no path; a directory is given with ``materials_dir``).
NAME_PATTERN = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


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
    if B[-1] > B_MAX_T or H[-1] > H_MAX_A_PER_M:
        raise MaterialError(f"B-H curve {name}: last point ({H[-1]:g} A/m, {B[-1]:g} T) beyond a soft magnetic "
                            f"material's range (B <= {B_MAX_T:g} T, H <= {H_MAX_A_PER_M:g} A/m): wrong units?")
    mu_r_last = (B[-1] - B[-2]) / (H[-1] - H[-2]) / MU0
    if mu_r_last > LAST_SLOPE_MU_R_MAX:
        raise MaterialError(f"B-H curve {name}: the last segment still has relative slope {mu_r_last:.0f} "
                            f"(> {LAST_SLOPE_MU_R_MAX:g}): the curve must reach saturation, where the slope approaches "
                            "mu0")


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

        def smooth(b: ArrayLike):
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

    def H(self, b: ArrayLike):
        """Field strength H(B) [A/m] for flux density magnitude ``b`` [T]."""
        b = np.asarray(b, float)
        be, he = self._Bw[-1], self._Hw[-1]
        return np.where(b <= be, self._h(np.minimum(b, be)), he + (b - be) * NU0)

    def dH(self, b: ArrayLike):
        """Differential reluctivity dH/dB [A/(m T)]."""
        b = np.asarray(b, float)
        be = self._Bw[-1]
        return np.where(b <= be, self._dh(np.minimum(b, be)), NU0)

    def energy_density(self, b: ArrayLike):
        r"""Return the stored energy density :math:`w(B) = \int_0^B H\,dB` [J/m^3]."""
        b = np.asarray(b, float)
        be, he = self._Bw[-1], self._Hw[-1]
        we = float(self._w(be))
        d = np.maximum(b - be, 0.0)
        return np.where(b <= be, self._w(np.minimum(b, be)), we + he * d + 0.5 * NU0 * d * d)

    def coenergy_density(self, b: ArrayLike):
        r"""Coenergy density :math:`w'(H) = B H - w(B)` [J/m^3]."""
        b = np.asarray(b, float)
        return b * self.H(b) - self.energy_density(b)

    def nu_d(self, b2: ArrayLike, with_d: bool = True):
        r"""Reluctivity :math:`\nu` [m/H] and tangent coefficient :math:`d = (H' - \nu)/B^2` at :math:`B^2` [T^2].

        ``with_d=False``: d is None (a residual needs only nu; H' is a second spline evaluation).
        """
        b2 = np.asarray(b2, float)
        b = np.sqrt(b2)
        small = b < 1e-6
        bs = np.where(small, 1.0, b)
        H = self.H(bs)
        nu = np.where(small, self._dh(0.0), H / bs)  # initial reluctivity at B -> 0
        if not with_d:
            return nu, None
        d = np.where(small, 0.0, (self.dH(bs) - nu) / (bs * bs))
        return nu, d


def load_bh_curve(name: str, materials_dir: str | None = None) -> BHCurve:
    """Load the B-H curve ``NAME.csv`` from ``materials_dir`` (first) or the shipped curves.

    ``name`` is a name, not a path (letters, digits, ``-``, ``_``, ``.``): a directory of one's own
    curves is given with ``materials_dir``.

    Raises
    ------
    MaterialError
        With one line naming the file and the problem.
    """
    if not (isinstance(name, str) and NAME_PATTERN.fullmatch(name)):
        raise MaterialError(f"material name {name!r}: use letters, digits, '-', '_', '.' (no path; put your curves "
                            "in a directory given by materials_dir)")
    path = ""
    for d in ([materials_dir] if materials_dir else []) + [default_materials_dir()]:
        path = os.path.join(d, f"{name}.csv")
        if os.path.isfile(path):
            break
    if not os.path.isfile(path):
        raise MaterialError(f"B-H curve {name!r}: no such file ({path})")
    H, B = [], []
    try:
        rows = list(csv.reader(io.StringIO(read_text(path, "B-H curve"), newline="")))
    except TextFileError as exc:
        raise MaterialError(str(exc)) from None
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

    def nu_d(self, b2: ArrayLike, with_d: bool = True):
        """Constant reluctivity [m/H] and zero tangent coefficient (None with ``with_d=False``)."""
        b2 = np.asarray(b2, float)
        return np.full(b2.shape, NU0 / self.mu_r), (np.zeros(b2.shape) if with_d else None)

    def coenergy_density(self, b: ArrayLike):
        """B^2 / (2 mu) [J/m^3]."""
        return 0.5 * NU0 / self.mu_r * np.asarray(b, float) ** 2

    energy_density = coenergy_density  # equal for a linear material

    @property
    def working_table(self):
        """Two-point (H, B) table of the straight line (for export)."""
        return np.array([0.0, 1e6]), np.array([0.0, 1e6 * MU0 * self.mu_r])


@dataclass(frozen=True)
class MuRLaw:
    r"""The Modelica library's soft-magnetic approximation of the relative permeability (analytic, smooth).

    .. math::
        \mu_r(B) = 1 + \frac{\mu_i - 1 + c_a B_N}{1 + c_b B_N + B_N^n},\qquad B_N = |B| / B_{\mu,max},

    with :math:`H(B) = B / (\mu_0\mu_r(B))`, monotone for the library's steels.  :meth:`bh_curve` samples it for
    the B-H table machinery (:class:`BHCurve`).
    """

    name: str
    mu_i: float
    B_mu_max_T: float
    c_a: float
    c_b: float
    n: float

    def mu_r(self, b: ArrayLike):
        """Relative permeability at flux density magnitude ``b`` [T]."""
        bn = np.abs(np.asarray(b, float)) / self.B_mu_max_T
        return 1.0 + (self.mu_i - 1.0 + self.c_a * bn) / (1.0 + self.c_b * bn + bn ** self.n)

    def dmu_r(self, b: ArrayLike):
        """Return d mu_r / dB [1/T]."""
        bn = np.abs(np.asarray(b, float)) / self.B_mu_max_T
        den = 1.0 + self.c_b * bn + bn ** self.n
        num = self.mu_i - 1.0 + self.c_a * bn
        dden = self.c_b + self.n * bn ** (self.n - 1.0)
        return (self.c_a * den - num * dden) / den ** 2 / self.B_mu_max_T

    def H(self, b: ArrayLike):
        """Field strength [A/m] at ``b`` [T]."""
        b = np.asarray(b, float)
        return NU0 * b / self.mu_r(b)

    def nu_d(self, b2: ArrayLike, with_d: bool = True):
        r"""Reluctivity :math:`\nu = 1/(\mu_0\mu_r)` and :math:`d = 2\,d\nu/dB^2 = (d\nu/dB)/B` (0 at B = 0)."""
        b2 = np.asarray(b2, float)
        b = np.sqrt(b2)
        mr = self.mu_r(b)
        nu = NU0 / mr
        if not with_d:
            return nu, None
        small = b < 1e-9
        d = np.where(small, 0.0, -NU0 * self.dmu_r(b) / mr ** 2 / np.where(small, 1.0, b))
        return nu, d

    def _table(self):
        b = np.concatenate([np.linspace(0.0, 2.5, 2501), np.linspace(2.51, 6.0, 350)])
        h = self.H(b)
        w = np.concatenate([[0.0], np.cumsum(0.5 * (h[1:] + h[:-1]) * np.diff(b))])
        return b, h, w

    def energy_density(self, b: ArrayLike):
        r"""Return the energy density :math:`\int_0^B H\,dB` [J/m^3] (trapezoids on a 1 mT table, linear beyond)."""
        tb, th, tw = self._table()
        b = np.asarray(b, float)
        beyond = np.maximum(b - tb[-1], 0.0)
        return np.interp(np.minimum(b, tb[-1]), tb, tw) + th[-1] * beyond + 0.5 * NU0 * beyond ** 2

    def coenergy_density(self, b: ArrayLike):
        """Coenergy density B H - w(B) [J/m^3]."""
        b = np.asarray(b, float)
        return b * self.H(b) - self.energy_density(b)

    def bh_curve(self, b_max_T: float = 2.4, n: int = 121) -> BHCurve:
        """Return the law sampled on ``n`` points up to ``b_max_T`` [T] as a :class:`BHCurve` (PCHIP and its tail)."""
        b = np.linspace(0.0, b_max_T, n)
        return BHCurve(self.name + " (table)", self.H(b), b)


#: Free-cutting steel 9SMnPb28 (1.0718) as the Modelica Standard Library approximates it
#: (``Modelica.Magnetic.FluxTubes.Material.SoftMagnetic.Steel.Steel_9SMnPb28``).
STEEL_9SMNPB28 = MuRLaw("9SMnPb28", mu_i=400.0, B_mu_max_T=1.488, c_a=1200.0, c_b=3.0, n=12.5)
