"""On-line calibration of the flux sensing at the seat, from each hold (docs/simulate.md, docs/theory.md §10).

During a hold the armature sits on the seat: its position is known without any sensor.  The landing
coil's flux integrator was last reset at zero current (the start of the stroke), so what it reads at the
end of the hold, the current settled, is the flux it really integrated, up to its drift.  The ratio of
that reading to the controller's own seat row at the measured current is the scale between the sensed
flux and the model's: an integrator gain off by its RC tolerance, or a model whose seat flux differs.
The controller divides every later flux reading of that coil by the estimated scale, so the position
table, the landing law and the seat belief at the next reset all see the flux on the model's scale.

What it cannot tell apart: a sensor gain error (the forces from the current are right) from a model
whose flux and therefore whose forces differ by the same factor; only the flux is corrected.  The
integrator's drift since the stroke's reset (a few ms at ``c_fd`` = 1e-3 Wb/s: < 1e-5 Wb, < 0.01 % of
the seat flux) is below what one hold resolves and is not estimated separately.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field

__all__ = ["SeatCalibration", "SeatCalibrationSettings"]


@dataclass(frozen=True)
class SeatCalibrationSettings:
    """Which samples of a hold calibrate, how much one hold moves the scale, and the scale's bounds."""

    enabled: bool = True
    window_s: float = 0.3e-3   # the last this long of the hold (before any pre-release) are the samples ...
    band_A: float = 0.2        # ... where the measured current is this close to the hold current (settled)
    weight: float = 0.3        # each hold moves the scale by this fraction of its own estimate's difference
    bounds: tuple = (0.8, 1.25)  # the scale stays within these (a reading outside is not a seated armature)


@dataclass
class SeatCalibration:
    """Per coil sign (+1 opener, -1 closer) the scale of the sensed flux over the model's; 1 until calibrated."""

    settings: SeatCalibrationSettings = field(default_factory=SeatCalibrationSettings)
    scale: dict = field(default_factory=lambda: {1: 1.0, -1: 1.0})
    history: dict = field(default_factory=lambda: {1: [], -1: []})

    def window(self, t_to_end: float, i: float, i_hold: float) -> bool:
        """Whether a sample ``t_to_end`` [s] before the hold's (settled) end at current ``i`` [A] calibrates.

        The end of the hold, where the current has long settled in its band: while the current rises at the
        hold's start the eddy currents and the regulator's transient make the flux-current pair dynamic.
        """
        st = self.settings
        return st.enabled and t_to_end <= st.window_s and abs(i - i_hold) <= st.band_A

    def update(self, sign: int, samples: list) -> float | None:
        """Move the scale of coil ``sign`` by one hold's samples: (raw flux reading [Wb], model seat flux [Wb]).

        Returns the hold's own estimate (the median ratio), or None when it has no usable sample or falls
        outside the bounds (then nothing moves).
        """
        ratios = [lam / model for lam, model in samples if model > 0.0 and math.isfinite(lam)]
        if not ratios:
            return None
        est = statistics.median(ratios)
        lo, hi = self.settings.bounds
        if not lo <= est <= hi:
            return None
        w = 1.0 if not self.history[sign] else self.settings.weight
        self.scale[sign] += w * (est - self.scale[sign])
        self.history[sign].append(self.scale[sign])
        return est
