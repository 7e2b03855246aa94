"""The physical range of every numeric command-line flag and ``[transient]``/``[simulate]`` config value.

Checked before any work starts (``check``): a value outside its range is one line naming the flag and
the range, exit status 2, nothing written.  docs/commands.md lists the same ranges (a test keeps them
in step).  Geometry, mesh, B-H and data-file ranges are checked where those inputs are read
(``geometry.params``, ``fem.materials``, ``fem.io``, ``fit.csvio``).
"""

from __future__ import annotations

import math

from fem.grids import MMF_MAX_AT
from geometry import GAP_MAX_M, GAP_MIN_M

from .errors import UsageError

__all__ = ["RANGES", "check", "describe"]

#: name -> (low, high, unit, why); both ends inclusive.
RANGES = {
    "--gap-mm": (GAP_MIN_M * 1e3, GAP_MAX_M * 1e3, "mm", "the seat to the full stroke"),
    "--mmf-At": (0.0, MMF_MAX_AT, "A-turns", "400 A with 50 turns: ten times the current limit"),
    "--mesh-scale": (0.25, 4.0, "1", "coarser is not converged (13 % off at 100), finer runs for minutes"),
    "--workers": (1, 64, "processes", ""),
    "--connect-timeout-s": (0.1, 600.0, "s", ""),
    "--voltage-V": (0.1, 500.0, "V", "the thesis drives at most 500 V (Sec. 5.4.6)"),
    "--on-ms": (0.001, 100.0, "ms", ""),
    "--end-ms": (0.001, 100.0, "ms", ""),
    "--dt-us": (0.1, 1000.0, "us", ""),
    "--bias-A": (0.01, 60.0, "A", "the small-signal experiment's bias current"),
    "--freq-Hz": (10.0, 20000.0, "Hz", "the small-signal sine, 100 steps a period"),
    "--max-evaluations": (10, 5000, "FEA evaluations", "each costs a few seconds"),
    "--cycles": (1, 100000, "cycles", "memory and time stay bounded"),
    "--max-points": (1, 10 ** 7, "points", "per magnet"),
    "--seed": (0, 2 ** 63 - 1, "1", "numpy's seed range"),
    "--rpm": (0.0, 10000.0, "1/min", "0: the testbench's fixed volume"),
    "--supply-V": (0.1, 500.0, "V", "the thesis drives at most 500 V (Sec. 5.4.6)"),
    "--stiffness-scale": (0.1, 10.0, "1", ""),
    "--damping-scale": (0.01, 100.0, "1", "the thesis' study uses x6 and /6"),
    "--current-noise-A": (0.0, 5.0, "A", ""),
    "--flux-noise-Wb": (0.0, 0.01, "Wb", ""),
    "--flux-drift-Wb-per-s": (0.0, 0.1, "Wb/s", ""),
    "--adc-bits": (0, 24, "bits", "0: no quantisation"),
    "--eddy-R-ohm": (0.01, 1e6, "ohm", ""),
    "--plant-resistance-scale": (0.1, 3.0, "1", "copper at 120 C is about 1.4x its 20 C value"),
    "--sensor-delay-us": (0.0, 1000.0, "us", "up to 50 control periods"),
    "--preload-sigma": (0.0, 0.5, "1", "relative spread per cycle"),
    "--damping-sigma": (0.0, 2.0, "1", "relative spread per cycle"),
    "--evo-sigma-bar": (0.0, 5.0, "bar", "spread of the EVO pressure per cycle"),
    "--restitution": (0.0, 0.95, "1", "0: plastic stops"),
    "--plant-supply-V": (0.1, 500.0, "V", "the bridge's actual supply; the controller assumes --supply-V"),
    "--hold-ms": (0.1, 100.0, "ms", "the dwell between strokes (cost grows with it)"),
    "--pre-release-ms": (0.0, 2.0, "ms", "at most the default hold"),
    "--settle-ms": (0.0, 2.0, "ms", "at most the default hold"),
    "--seat-confirm-ms": (0.0, 2.0, "ms", "at most the default hold"),
    "--unseat-gap-um": (1.0, 100.0, "um", "the mean of three measured gaps"),
    "--pre-release-A": (0.5, 10.0, "A", ""),
    "--release-V": (0.1, 500.0, "V", "a discharge path beside the bridge's -V"),
    "--discharge-scale": (0.1, 3.0, "1", "the plant's blowdown discharge coefficient x this"),
    "--evo-crank-offset-deg": (-90.0, 90.0, "deg", "the plant's crank angle at EVO shifted (engine speed)"),
    "--flux-sensor-gain": (0.5, 2.0, "1", "the flux integrators' gain over the nominal"),
    "--k-N-per-m": (1e3, 1e7, "N/m", ""),
    "--lookup-scale": (0.1, 4.0, "1", "the header grows with its square: 11 MB of text at 1, 2.7 MB at 0.5"),
    "--pivot-clearance-mm": (0.0, 20.0, "mm", ""),
}


def describe(name: str) -> str:
    """Return the range of ``name`` as text, e.g. ``[0.25, 4] 1``."""
    lo, hi, unit, _ = RANGES[name]
    return f"[{lo:g}, {hi:g}] {unit}"


def check(name: str, value: float, integer: bool = False):
    """Return ``value`` if it is a finite number in the range of ``name``; else raise :class:`UsageError`."""
    lo, hi, unit, why = RANGES[name]
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok and integer:
        ok = isinstance(value, int) or float(value).is_integer()
    if not ok or not math.isfinite(value) or not (lo <= value <= hi):
        note = f" ({why})" if why else ""
        raise UsageError(f"{name} {value:g}: must lie in [{lo:g}, {hi:g}] {unit}{note}" if ok
                         else f"{name} {value!r}: must be a number in [{lo:g}, {hi:g}] {unit}")
    return value
