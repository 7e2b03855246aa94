"""What one stroke keeps while it runs and the record it leaves (``control.cycle``'s bookkeeping)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lpm.published import HALF_STROKE_M

from .observer import Observer
from .plant import ENERGY_NAMES, MagnetChannel, Plant
from .view import MagnetView

__all__ = ["Stroke", "Sample", "stroke_record"]


@dataclass(slots=True)
class Stroke:
    """The controller's and the bookkeeping's state during one stroke (opening or closing)."""

    land: MagnetChannel
    other: MagnetChannel
    view: MagnetView        # the controller's model of the landing magnet ...
    other_view: MagnetView  # ... and of the releasing one
    name: str
    sign: int
    t_cmd: float
    observer: Observer
    law: object
    v_target: object
    energy0: list
    mode: str = "release"
    i_ff: float = 0.0
    brake: bool = False
    i_brake: float = 0.0
    moved: bool = False
    t_moved: float | None = None
    t_land0: float | None = None
    replans: int = 0
    seated_n: int = 0
    seat_window: list = field(default_factory=list)  # the last measured positions (seat detection)
    n: int = 0
    impacts: list = field(default_factory=list)
    t_first: float | None = None
    t_hold: float | None = None
    t_off: float | None = None  # the plant's armature first RELEASE_GAP_M off its starting seat
    t98a: float | None = None
    t98b: float | None = None
    peak: float = 0.0
    off_seat: bool = False
    lift_offs: int = 0
    max_lift: float = 0.0
    flight: list = field(default_factory=list)  # closing flight: (t, measured y, net magnet force)
    bias_samples: list = field(default_factory=list)  # opener landing: (estimated y, force bias estimate)
    y_best: float = -HALF_STROKE_M  # ... the measured position nearest the seat so far
    tracked: bool = True  # ... whether it never turned back

    @property
    def opening(self) -> bool:
        """Whether this is the opening stroke (toward the opener)."""
        return self.sign > 0


@dataclass(slots=True)
class Sample:
    """What the controller knows at one control instant."""

    i_l: float
    lam_l: float
    i_o: float
    y_meas: float | None
    y: float
    yd: float
    gamma: float
    F_gas: float


def stroke_record(st: Stroke, plant: Plant, gamma_unit: float, liftoff_tolerance_m: float) -> dict:
    """Return the JSON record of a finished stroke (the transition and the hold after it).

    Landed: the armature reached the seat, never left it by more than ``liftoff_tolerance_m`` after the first
    contact, and sits on it now.  Energy: the plant's accumulators since the stroke's command.
    """
    seated_now = st.sign * plant.x >= HALF_STROKE_M - liftoff_tolerance_m
    landed = st.t_first is not None and st.lift_offs == 0 and seated_now
    E = {k: a - b for k, a, b in zip(ENERGY_NAMES, plant.energy, st.energy0, strict=True)}
    energy = {"supply_J": E["supply_opener_J"] + E["supply_closer_J"],
              "returned_J": E["returned_opener_J"] + E["returned_closer_J"],
              "copper_J": E["copper_opener_J"] + E["copper_closer_J"],
              "eddy_J": E["eddy_opener_J"] + E["eddy_closer_J"], "work_on_armature_J": E["work_on_armature_J"]}
    return {
        "impact_velocity_m_per_s": float(max(st.impacts)) if st.impacts else None,
        "first_impact_velocity_m_per_s": float(st.impacts[0]) if st.impacts else None,
        "impacts": len(st.impacts), "bounces": max(len(st.impacts) - 1, 0), "lift_offs": st.lift_offs,
        "max_lift_off_m": float(st.max_lift),
        "transition_command_s": (st.t_first - st.t_cmd) if st.t_first is not None else None,
        "transition_98_s": (st.t98b - st.t98a) if (st.t98a is not None and st.t98b is not None) else None,
        "release_s": (st.t_off - st.t_cmd) if st.t_off is not None else None,
        "controller_seated_s": st.t_hold - st.t_cmd, "replans": st.replans,
        "energy_J": float(energy["supply_J"]), "energy": energy, "peak_current_A": float(st.peak),
        "landed": bool(landed), "gas_estimate_bar": st.observer.gamma / gamma_unit if st.opening else None,
    }
