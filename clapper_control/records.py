"""What one stroke keeps while it runs and the record it leaves (``clapper_control.cycle``'s bookkeeping)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lpm.published import HALF_STROKE_M

from .observer import Observer
from .plant import ENERGY_NAMES, MagnetChannel, Plant
from .view import MagnetView

__all__ = ["Stroke", "StrokeBook", "Sample", "stroke_record"]


@dataclass(slots=True)
class StrokeBook:
    """What happened to the plant during one stroke: measured for the record, never read by the controller."""

    energy0: list  # the plant's energy accumulators at the command
    impacts: list = field(default_factory=list)
    t_first: float | None = None  # the first contact at this stroke's seat
    t_off: float | None = None  # the armature first RELEASE_GAP_M off its starting seat
    t98a: float | None = None
    t98b: float | None = None
    peak: float = 0.0
    peak_lam: float = 0.0  # the landing coil's peak flux linkage [Wb] (its pulse's hysteresis loop)
    off_seat: bool = False
    lift_offs: int = 0
    max_lift: float = 0.0

    def watch(self, impact: float | None, t: float, lift: float, tolerance: float) -> None:
        """One control period at the seat: ``impact`` [m/s] a contact there (or None), ``lift`` [m] off it."""
        if impact is not None:  # a contact at this stroke's seat (even if it rebounded)
            self.impacts.append(impact)
            if self.t_first is None:
                self.t_first = t
        if self.t_first is None:
            return
        self.max_lift = max(self.max_lift, lift)
        off = lift > tolerance
        if off and not self.off_seat:
            self.lift_offs += 1
        self.off_seat = off


@dataclass(slots=True)
class Stroke:
    """The controller's state during one stroke (opening or closing), and the stroke's :class:`StrokeBook`."""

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
    book: StrokeBook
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
    t_seated: float | None = None  # when the controller first found it seated (its settling starts)
    n: int = 0
    t_hold: float | None = None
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
    b = st.book
    seated_now = st.sign * plant.x >= HALF_STROKE_M - liftoff_tolerance_m
    landed = b.t_first is not None and b.lift_offs == 0 and seated_now
    E = {k: a - b for k, a, b in zip(ENERGY_NAMES, plant.energy, b.energy0, strict=True)}
    energy = {"supply_J": E["supply_opener_J"] + E["supply_closer_J"],
              "returned_J": E["returned_opener_J"] + E["returned_closer_J"],
              "copper_J": E["copper_opener_J"] + E["copper_closer_J"],
              "eddy_J": E["eddy_opener_J"] + E["eddy_closer_J"], "work_on_armature_J": E["work_on_armature_J"],
              "hysteresis_J": None}  # estimated after the run from the peak flux (clapper_control.simulation)
    return {
        "impact_velocity_m_per_s": float(max(b.impacts)) if b.impacts else None,
        "first_impact_velocity_m_per_s": float(b.impacts[0]) if b.impacts else None,
        "impacts": len(b.impacts), "bounces": max(len(b.impacts) - 1, 0), "lift_offs": b.lift_offs,
        "max_lift_off_m": float(b.max_lift),
        "transition_command_s": (b.t_first - st.t_cmd) if b.t_first is not None else None,
        "transition_98_s": (b.t98b - b.t98a) if (b.t98a is not None and b.t98b is not None) else None,
        "release_s": (b.t_off - st.t_cmd) if b.t_off is not None else None,
        "controller_seated_s": st.t_hold - st.t_cmd, "replans": st.replans,
        "energy_J": float(energy["supply_J"]), "energy": energy, "peak_current_A": float(b.peak),
        "peak_flux_linkage_Wb": float(b.peak_lam),
        "landed": bool(landed), "gas_estimate_bar": st.observer.gamma / gamma_unit if st.opening else None,
    }
