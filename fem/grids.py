"""Air-gap x MMF grids of the FEA tables (docs/theory.md §4): the thesis and measurement grids, the quick grid."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from geometry import GAP_MAX_M, GAP_MIN_M
from lpm.published import TABLE_4_1_GAPS_MM, TABLE_4_1_MMF_AT, TABLE_6_1_GAPS_MM, TABLE_6_1_MMF_AT

__all__ = ["Grid", "GRIDS", "GridError", "make_grid", "SEAT_GAP_MM", "KNEE_MMF_AT", "MMF_MAX_AT", "WorkEstimate",
           "work_estimate", "MAX_POINTS"]

#: The largest MMF [A-turns] a grid or a solve may ask for: 400 A with 50 turns, ten times the current limit
#: (a grid of 1e9 A-turns "converged" to -2e8 N: far outside any B-H data).
MMF_MAX_AT = 20000.0


class GridError(ValueError):
    """A grid that cannot be swept (one line, for the command line)."""


@dataclass(frozen=True)
class Grid:
    """An air-gap x MMF grid (valve gap in mm, MMF in ampere-turns), sorted ascending."""

    name: str
    gap_mm: tuple[float, ...]
    mmf_At: tuple[float, ...]

    @property
    def size(self) -> int:
        """Number of points."""
        return len(self.gap_mm) * len(self.mmf_At)


#: This machine's costs of a sweep (2 cores, measured on the default mesh): meshing one gap, solving one
#: grid point, and the cache one point keeps (its solution for the continuation and resumption).
MESH_S_PER_GAP = 0.15
SOLVE_S_PER_POINT = 0.04
CACHE_BYTES_PER_POINT = 40e3
#: Points per magnet a sweep starts without being asked to (``tables --max-points`` lifts it); the
#: measurement grid has 874, the thesis grid 546.
MAX_POINTS = 20000


@dataclass(frozen=True)
class WorkEstimate:
    """What a sweep of a grid costs on this machine: serial time [s], time with the workers [s], cache [bytes]."""

    serial_s: float
    wall_s: float
    cache_bytes: float


def work_estimate(grid: Grid, n_magnets: int = 1, workers: int = 1) -> WorkEstimate:
    """Estimate the sweep of ``grid`` for ``n_magnets`` magnets with ``workers`` processes (the costs above)."""
    serial = n_magnets * len(grid.gap_mm) * (MESH_S_PER_GAP + SOLVE_S_PER_POINT * len(grid.mmf_At))
    return WorkEstimate(serial, serial / max(min(workers, len(grid.gap_mm)), 1),
                        n_magnets * grid.size * CACHE_BYTES_PER_POINT)


def make_grid(name: str, gaps: Sequence[float], mmfs: Sequence[float], where: str | None = None) -> Grid:
    """Build a validated :class:`Grid`; ``where`` names the source in error messages."""
    where = where or f"grid {name!r}"
    for label, vals in (("gap_mm", gaps), ("mmf_At", mmfs)):
        if not isinstance(vals, (list, tuple)) or not vals:
            raise GridError(f"{where}: {label} must be a non-empty array of numbers")
        for v in vals:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise GridError(f"{where}: {label} value {v!r} is not a finite number")
        dup = sorted(v for v, n in Counter(vals).items() if n > 1)  # linear in the list's length
        if dup:
            raise GridError(f"{where}: duplicate {label} value {dup[0]:g}")
    lo, hi = GAP_MIN_M * 1e3, GAP_MAX_M * 1e3
    for g in gaps:
        if not (lo - 1e-12 <= g <= hi + 1e-12):
            raise GridError(f"{where}: gap_mm value {g:g} outside [{lo:.2f}, {hi:.2f}] mm")
    for m in mmfs:
        if not 0 < m <= MMF_MAX_AT:
            raise GridError(f"{where}: mmf_At value {m:g} outside (0, {MMF_MAX_AT:g}] A-turns")
    return Grid(name, tuple(sorted(float(g) for g in gaps)), tuple(sorted(float(m) for m in mmfs)))


#: The seat (valve gap 0, the armature on its stops at the residual magnetic gap) is the first gap of every grid.
SEAT_GAP_MM = 0.0
#: MMFs [A-turns] the default grid adds to Table 4.1 below 400 A-turns (1.5-7 A, the holding and landing
#: currents): Table 4.1 jumps 50 -> 100 -> 200 -> 300 across the iron's saturation knee near the seat, where
#: its tables were off by up to 5 % in flux and 9.5 % in force at held-out points (0.04-0.085 mm, 1.5-4.5 A);
#: with these, 0.44 % and 0.89 % (``tests/test_tables.py``).
KNEE_MMF_AT = (75.0, 125.0, 150.0, 175.0, 250.0, 350.0)

GRIDS = {
    # Table 4.1 (docs/theory.md §4): 20 x 20 and the seat, refined across the saturation knee: 21 x 26
    "thesis": make_grid("thesis", [SEAT_GAP_MM, *TABLE_4_1_GAPS_MM], [*TABLE_4_1_MMF_AT, *KNEE_MMF_AT]),
    # Table 4.1 exactly as published, and the seat
    "table-4.1": make_grid("table-4.1", [SEAT_GAP_MM, *TABLE_4_1_GAPS_MM], list(TABLE_4_1_MMF_AT)),
    # Table 6.1 (docs/theory.md §4): 45 x 19, and the seat
    "measurement": make_grid("measurement", [SEAT_GAP_MM, *TABLE_6_1_GAPS_MM], list(TABLE_6_1_MMF_AT)),
    # a few gaps x a few MMFs spanning the seat and the saturated small gaps to the open armature
    "quick": make_grid("quick", [SEAT_GAP_MM, 0.02, 0.10, 0.50, 2.00, 8.00], [50, 500, 2000, 5000]),
}
