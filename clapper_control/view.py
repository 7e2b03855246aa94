"""What the controller believes of one magnet: its own models, never the plant's (docs/theory.md §8).

The plant's coil (:class:`clapper_control.plant.MagnetChannel`) carries the physics and the flux state; this value
carries what the controller was given by its identification.  The two meet only in the sensors, which read
the one and interpret the reading with the other.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["MagnetView"]


@dataclass(frozen=True)
class MagnetView:
    """The controller's model of one magnet.

    Attributes
    ----------
    ctrl : object
        The controller's LPM (any form of ``lpm.forms``).
    sign : int
        +1 opener (pulls toward +x), -1 closer.
    position : object or None
        The flux-based position table (``clapper_control.sensors.PositionTable``), None for the LPM inverse (5.54).
    obs_model : object or None
        The observer's and feedforward's force model (the identified lookup table), None for the LPM.
    R_e : float
        The eddy-current branch it removes from the Hall reading [Ω] (0: none).
    """

    ctrl: object
    sign: int
    position: object | None = None
    obs_model: object | None = None
    R_e: float = 0.0

    def force_model(self):
        """Return the model the observer and the feedforward use: the identified force table, else the LPM."""
        return self.obs_model or self.ctrl
