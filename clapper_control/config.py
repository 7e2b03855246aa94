"""Settings of the controller simulation (frozen), with per-magnet settings as a small dataclass."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

from lpm.published import (
    CONTROL_PERIOD_S,
    CURRENT_LIMIT_A,
    ENGAGE_CURRENT_A,
    FLATNESS_POLES_RAD_S,
    HOLD_BAND_A,
    HOLD_CURRENT_A,
    LANDING_TIME_S,
    SUPPLY_V,
)

from .seatcal import SeatCalibrationSettings

__all__ = ["MagnetSettings", "SimConfig", "BridgeSettings", "HoldSettings", "SensorSettings", "ObserverSettings",
           "FeedforwardSettings", "LawSettings", "ReferenceSettings", "LandingSettings", "StiffnessSettings",
           "NOISE_FREE", "CONTROLLERS", "ESTIMATORS", "SENSING", "STIFFNESS_ESTIMATES", "LEVER_CONVENTIONS",
           "OPENER_SETTINGS",
           "CLOSER_SETTINGS", "PULLIN_VOLTAGE_V", "PULLIN_LOAD_KG", "PULLIN_TIME_S"]

CONTROLLERS = ("profile", "flatness", "pi", "lti-linear", "lti-saturable")
#: The state estimators (``SimConfig.estimator``): the extended Kalman filter or the fixed-pole observer.
ESTIMATORS = ("kalman", "poles")
#: How the controller's spring stiffness is estimated (``SimConfig.stiffness_estimate``).
STIFFNESS_ESTIMATES = ("landing", "flight", "off")
SENSING = ("flux", "ideal")
#: How the magnet forces enter the mechanics (``clapper_control.models.control_magnets``): valve-equivalent
#: from the coenergy, or times l_m/l_v as the thesis' (4.19)-(4.20) do.
LEVER_CONVENTIONS = ("energy", "thesis")
#: The Modelica library's pull-in experiment of the plunger (``ComparisonPullInStroke``, docs/plunger.md): a 12 V
#: step, a 0.01 kg load on the armature, and the length of its FEA reference trace that we compare with.
PULLIN_VOLTAGE_V = 12.0
PULLIN_LOAD_KG = 0.01
PULLIN_TIME_S = 0.016


@dataclass(frozen=True)
class MagnetSettings:
    """Landing settings of one magnet.

    Parameters
    ----------
    i_engage_A : float
        Minimum landing-coil current before engagement [A] (Sec. 5.5: 5.5 A opener, 7.0 A closer).
    t_land_s : float
        Nominal landing duration t_f of the reference [s] (Sec. 5.5).
    v_engage_m_per_s : float
        Nominal engagement velocity [m/s]: the start of the SLSQP reference.
    v_engage_vs_i : tuple of (current [A], velocity [m/s])
        Engagement velocity the feedforward targets as a function of the engagement current (the landing
        law's capture band: the more current at engagement, the slower the armature must come in).
    """

    i_engage_A: float
    t_land_s: float
    v_engage_m_per_s: float
    v_engage_vs_i: tuple


OPENER_SETTINGS = MagnetSettings(ENGAGE_CURRENT_A["opener"], LANDING_TIME_S["opener"], 2.2,
                                 ((5.5, 2.3), (11.0, 2.1), (15.0, 1.9), (20.0, 1.6)))
CLOSER_SETTINGS = MagnetSettings(ENGAGE_CURRENT_A["closer"], LANDING_TIME_S["closer"], 2.2,
                                 ((7.0, 2.3), (11.0, 2.3), (15.0, 2.1), (20.0, 1.8)))


# The settings of each component of the control loop: what it is given (a slice of SimConfig, built by it).
@dataclass(frozen=True)
class BridgeSettings:
    """The H-bridge and the control period: supply [V], discharge voltage [V], current limit [A], period [s]."""

    supply_V: float
    discharge_V: float
    i_limit_A: float
    dt_control_s: float
    substeps: int


@dataclass(frozen=True)
class HoldSettings:
    """The on-off hold: current [A] and band [A], duration [s], the lower current of its last part."""

    i_hold_A: float
    hold_band_A: float
    hold_s: float
    pre_release_s: float
    pre_release_A: float


@dataclass(frozen=True)
class SensorSettings:
    """The sensors (``clapper_control.sensors``): Hall and flux-integrator noise, drift, ADCs, delay, sensing mode."""

    sensing: str
    current_noise_A: float
    flux_noise_Wb: float
    flux_drift_Wb_per_s: float
    adc_bits: int
    current_range_A: float
    flux_range_Wb: float
    delay_periods: int      # whole control periods the readings lag
    seed: int
    i_sense_min_A: float    # the flux-based position needs this much current


@dataclass(frozen=True)
class ObserverSettings:
    """The observer (``clapper_control.observer``): poles [rad/s], initial gas amplitude [bar], bias estimates."""

    pole_rad_s: float
    gas_pole_rad_s: float | None
    gamma0_bar: float
    closing_bias: bool      # the closing stroke's observer estimates a force bias
    landing_bias: bool      # the opener's landing freezes the gas estimate and estimates a force bias
    bias_limit_N: float
    estimator: str          # "kalman" (KalmanObserver) or "poles" (the fixed-pole Observer)
    accel_psd: float        # Kalman: white acceleration noise [m^2/s^3] (unmodelled force per mass)
    force_psd: float        # ... the gas amplitude's random walk [N^2/s]
    bias_psd: float         # ... the force bias' random walk [N^2/s] (landing, closing)
    gas_sigma0_bar: float   # ... the gas amplitude's initial standard deviation [bar]
    bias_sigma0_N: float    # ... the force bias' initial standard deviation [N]
    position_sigma_m: float  # ... the position table's own error beside the sensors' noise [m]
    predict_delay: bool     # the estimate predicted over the known sensor delay
    landing_blowdown: bool = True  # the landing's frozen gas follows the controller's blowdown model


@dataclass(frozen=True)
class FeedforwardSettings:
    """The energy-based feedforward and the releasing coil's braking (``clapper_control.feedforward``)."""

    gas_planning_margin_bar: float
    brake: bool
    brake_after_s: float
    brake_range_m: float
    brake_drive: bool
    i_limit_A: float
    supply_V: float
    capture_lead_m: float
    stall_gap_m: float
    stall_speed_m_per_s: float


@dataclass(frozen=True)
class LawSettings:
    """The landing laws' settings (``clapper_control.landing``): poles, reference end, integral, profile gains."""

    poles: tuple
    v_final_m_per_s: float
    overtravel_m: float
    integral: bool
    integral_gain_N_per_m_s: float
    integral_limit_N: float
    supply_V: float
    seated_tolerance_m: float
    profile_velocity_gain_per_s: float
    profile_force_gain_per_s: float
    profile_slew_fraction: float
    profile_force_floor: float
    profile_seat_gap_m: float
    profile_seated_margin: float
    profile_contact_gap_m: float
    profile_contact_latch: float


@dataclass(frozen=True)
class ReferenceSettings:
    """What the nominal SLSQP references depend on besides the model (``landing.nominal_references``)."""

    v_final_m_per_s: float
    supply_V: float
    voltage_fraction: float
    overtravel_m: float
    opener: MagnetSettings
    closer: MagnetSettings

    def magnet(self, name: str) -> MagnetSettings:
        """Return the settings of ``"opener"`` or ``"closer"``."""
        return self.opener if name == "opener" else self.closer


@dataclass(frozen=True)
class LandingSettings:
    """The landing mode of the stroke: sensing floor, seat detection, re-planning, timeout, lift-off watch."""

    i_bias_A: float
    seated_tolerance_m: float
    seated_samples: int
    seated_average_samples: int
    hold_after_reference: bool
    settle_s: float
    confirm_s: float
    unseat_gap_m: float
    unseat_sigmas: float
    replan_after_s: float
    replan_time_s: float
    max_replans: int
    force_correction: bool
    timeout_s: float
    liftoff_tolerance_m: float


@dataclass(frozen=True)
class StiffnessSettings:
    """The closed-loop spring estimate (``clapper_control.stiffness``): which strokes, and the forgetting weight."""

    estimate: str
    forgetting: float


#: The sensor settings of :meth:`SimConfig.noise_free`.
NOISE_FREE = {"current_noise_A": 0.0, "flux_noise_Wb": 0.0, "adc_bits": 0, "flux_drift_Wb_per_s": 0.0}


@dataclass(frozen=True)
class SimConfig:
    """Controller and sensor settings of the cycle simulation (SI units), flat as the command line has them.

    The defaults are the thesis' where it gives them (docs/theory.md §8, §10) and the project's tuning
    otherwise (see docs/commands.md, controller design notes).  Each component of the loop is given its own
    slice (:attr:`bridge`, :attr:`hold`, :attr:`sensors`, :attr:`observer`, :attr:`feedforward`, :attr:`law`,
    :attr:`reference`, :attr:`landing`, :attr:`stiffness`), never the whole.  The controller's model data
    (its gas shape, its magnets) is not here: it is the controller's model (``clapper_control.models``).
    """

    supply_V: float = SUPPLY_V
    dt_control_s: float = CONTROL_PERIOD_S
    substeps: int = 1                  # RK4 steps per control period (the plant is not stiff at 20 us)
    i_hold_A: float = HOLD_CURRENT_A
    hold_band_A: float = HOLD_BAND_A
    hold_s: float = 2e-3
    pre_release_s: float = 0.0         # the last part of a hold before the next (known) event, held lower ...
    pre_release_A: float = HOLD_CURRENT_A  # ... at this current (its pull must still beat the spring's push)
    release_V: float | None = None     # the releasing coil's discharge voltage (None: the bridge's -V, the supply)
    seated_tolerance_m: float = 1e-6    # the controller holds once the measured position is this close to the seat
    seated_samples: int = 1            # ... for this many samples in a row
    seated_average_samples: int = 3    # ... the mean of this many measured positions (1: each sample alone)
    hold_after_reference: bool = False  # ... and not before the reference's end (True: wait for it)
    settle_s: float = 0.0              # seated by the measurement, the landing law pulls this long before the hold
    seat_confirm_s: float = 3e-4       # the hold's first part watches the measured position (0: off) ...
    unseat_gap_m: float = 7e-6         # ... and hands the stroke back to the landing law beyond this (mean of three)
    unseat_sigmas: float = 3.0         # ... and beyond this many standard deviations of one reading at the seat
    liftoff_tolerance_m: float = 5e-6  # landed: at the seat and never more than this off it through the hold
    i_limit_A: float = CURRENT_LIMIT_A
    controller: str = "profile"
    sensing: str = "flux"
    v_final_m_per_s: float = 0.03      # the reference's seating velocity
    overtravel_m: float = 0.0          # the reference may end this far beyond the seat (0: at the seat)
    opener: MagnetSettings = field(default=OPENER_SETTINGS)
    closer: MagnetSettings = field(default=CLOSER_SETTINGS)
    brake_after_s: float = 0.1e-3      # braking only once the observer has watched the armature this long
    brake: bool = True                 # releasing coil brakes while the energy is in excess
    brake_range_m: float = 3e-3        # ... spreading the excess over its gap up to this
    brake_drive: bool = True           # ... driving it (+V) up to its braking current, else free-wheeling (0 V)
    # the landing current is raised to the landing law's capture current this far before the landing gap (its
    # pull there is what the landing profile starts with: feedforward.capture_current; 0: the engagement current)
    capture_lead_m: float = 1.0e-3
    # the landing law also takes over where the armature stalls short of the landing gap: within this gap ...
    stall_gap_m: float = 3.0e-3
    stall_speed_m_per_s: float = 0.5   # ... slower than this (0: only at the landing gap)
    i_sense_min_A: float = 0.5         # flux-based position needs this much current (the table starts here)
    # realistic sensing by default (a Hall sensor, a flux-coil integrator, 12-bit ADCs at the full scales
    # below); SimConfig.noise_free() is the noise-free reference
    flux_drift_Wb_per_s: float = 1e-3
    current_noise_A: float = 0.05
    flux_noise_Wb: float = 2e-5
    adc_bits: int = 12                 # 0: no quantisation
    current_range_A: float = 50.0
    flux_range_Wb: float = 0.2
    observer_pole_rad_s: float = 6000.0
    observer_gas_pole_rad_s: float | None = 3000.0  # the opening's gas estimate's pole (None: observer_pole_rad_s)
    estimator: str = "poles"           # the state estimator: "kalman" (EKF tuned on the noise) or "poles"
    kalman_accel_psd: float = 30.0     # Kalman: white acceleration noise [m^2/s^3]
    kalman_force_psd: float = 1.0e4    # ... random walk of the gas amplitude [N^2/s]
    kalman_bias_psd: float = 1.0e6     # ... random walk of the force bias (landing, closing) [N^2/s]
    kalman_gas_sigma0_bar: float = 2.0  # ... the gas amplitude's initial standard deviation [bar]
    kalman_bias_sigma0_N: float = 20.0  # ... the force bias' initial standard deviation [N]
    position_sigma_m: float = 2e-6     # ... the position table's own error beside the sensors' noise [m]
    predict_delay: bool = True         # the estimate predicted over the known sensor delay
    gamma0_bar: float = 1.0
    gas_planning_margin_bar: float = 2.0  # the feedforward plans with the gas estimate less this (pessimistic)
    # a transition still not seated after this is handed to the hold (full voltage to the hold current): long
    # enough for an opening that stalled at ~2 mm and that the landing coil pulls in (12.3 ms at 3000 rpm with
    # a 10 % stiffer spring; with 12 ms the hold took it at 21 um and it landed at 0.2 m/s, with 16 ms 0.135)
    timeout_s: float = 16e-3
    poles: tuple = FLATNESS_POLES_RAD_S
    seed: int = 0
    force_correction: bool = True      # identified tables: the landing law's acceleration from the force table
    integral: bool = True              # the landing law's integral action on the tracking error (a force bias)
    reference_voltage_fraction: float = 0.6    # the nominal reference uses at most this much of the supply
    # landing: the opener's observer freezes its gas estimate and estimates a force bias (None: with ``profile``)
    landing_bias_observer: bool | None = None
    # ... and propagates the frozen gas by the controller's blowdown model (its gas model known), not the shape
    landing_blowdown: bool = True
    bias_observer: bool = True         # the closing stroke's observer estimates a force bias (no gas there)
    integral_gain_N_per_m_s: float = 4.0e8   # dF_I/dt = gain * (y_ref - y_measured)
    integral_limit_N: float = 300.0    # anti-windup: |F_I| at most this
    i_bias_A: float = 1.0              # landing: the coil current never below this (the position stays sensed)
    replan_after_s: float = 0.5e-3     # not seated this long after the reference's end: a new gentle approach
    replan_time_s: float = 1.0e-3      # ... over this time, to the seating velocity
    max_replans: int = 3               # then the hold takes over
    sensor_delay_s: float = 0.0        # the controller uses samples this late (whole control periods)
    profile_velocity_gain_per_s: float = 2000.0  # profile law: velocity-error gain K_v (integral K_v^2/4)
    profile_force_gain_per_s: float = 1.0e4      # ... force-error gain of its flux loop
    profile_slew_fraction: float = 0.2           # ... the profile's pull rises at this fraction of the bridge's rate
    profile_force_floor: float = 0.0             # ... the pull never below this fraction of the spring's
    profile_seat_gap_m: float = 5e-6             # ... and never below the spring's this close to the seat
    profile_seated_margin: float = 0.1           # ... and, measured at the seat, this much above the spring's
    profile_contact_gap_m: float = 2e-6          # ... as also once its estimate is this close to the seat
    profile_contact_latch: float = 3e-6          # ... and keeps it once measured seated with its estimate this close
    # the controller's spring k: "landing" moved by each opener landing's force bias at the seat, "flight"
    # identified from each closing flight, "off" the model's
    stiffness_estimate: str = "landing"
    stiffness_forgetting: float = 0.2  # ... the mean of the first fits, then this weight for each new one
    seat_calibrate: bool = True        # each hold calibrates the coil's flux scale at the seat (seatcal)

    @cached_property
    def seat_calibration(self) -> SeatCalibrationSettings:
        """The on-line seat calibration's settings."""
        return SeatCalibrationSettings(enabled=self.seat_calibrate and self.sensing != "ideal")

    @cached_property
    def bridge(self) -> BridgeSettings:
        """The H-bridge's settings."""
        return BridgeSettings(self.supply_V, self.discharge_V, self.i_limit_A, self.dt_control_s, self.substeps)

    @cached_property
    def hold(self) -> HoldSettings:
        """The hold's settings."""
        return HoldSettings(self.i_hold_A, self.hold_band_A, self.hold_s, self.pre_release_s, self.pre_release_A)

    @cached_property
    def sensors(self) -> SensorSettings:
        """The sensors' settings (no delay with ``sensing="ideal"``)."""
        delay = int(round(self.sensor_delay_s / self.dt_control_s)) if self.sensing != "ideal" else 0
        return SensorSettings(self.sensing, self.current_noise_A, self.flux_noise_Wb, self.flux_drift_Wb_per_s,
                              self.adc_bits, self.current_range_A, self.flux_range_Wb, delay, self.seed,
                              self.i_sense_min_A)

    @cached_property
    def observer(self) -> ObserverSettings:
        """The observer's settings (``landing_bias_observer`` None resolved: with the profile law)."""
        lbo = self.landing_bias_observer
        return ObserverSettings(self.observer_pole_rad_s, self.observer_gas_pole_rad_s, self.gamma0_bar,
                                self.bias_observer, bool(lbo or (lbo is None and self.controller == "profile")),
                                self.integral_limit_N, self.estimator, self.kalman_accel_psd, self.kalman_force_psd,
                                self.kalman_bias_psd, self.kalman_gas_sigma0_bar, self.kalman_bias_sigma0_N,
                                self.position_sigma_m, self.predict_delay, self.landing_blowdown)

    @cached_property
    def feedforward(self) -> FeedforwardSettings:
        """The feedforward's and the braking's settings."""
        return FeedforwardSettings(self.gas_planning_margin_bar, self.brake, self.brake_after_s, self.brake_range_m,
                                   self.brake_drive, self.i_limit_A, self.supply_V, self.capture_lead_m,
                                   self.stall_gap_m, self.stall_speed_m_per_s)

    @cached_property
    def law(self) -> LawSettings:
        """The landing laws' settings."""
        return LawSettings(self.poles, self.v_final_m_per_s, self.overtravel_m, self.integral,
                           self.integral_gain_N_per_m_s, self.integral_limit_N, self.supply_V, self.seated_tolerance_m,
                           self.profile_velocity_gain_per_s, self.profile_force_gain_per_s, self.profile_slew_fraction,
                           self.profile_force_floor, self.profile_seat_gap_m, self.profile_seated_margin,
                           self.profile_contact_gap_m, self.profile_contact_latch)

    @cached_property
    def reference(self) -> ReferenceSettings:
        """The nominal references' settings."""
        return ReferenceSettings(self.v_final_m_per_s, self.supply_V, self.reference_voltage_fraction,
                                 self.overtravel_m, self.opener, self.closer)

    @cached_property
    def landing(self) -> LandingSettings:
        """The landing mode's settings."""
        return LandingSettings(self.i_bias_A, self.seated_tolerance_m, self.seated_samples,
                               self.seated_average_samples, self.hold_after_reference, self.settle_s,
                               self.seat_confirm_s, self.unseat_gap_m, self.unseat_sigmas, self.replan_after_s,
                               self.replan_time_s, self.max_replans, self.force_correction, self.timeout_s,
                               self.liftoff_tolerance_m)

    @cached_property
    def stiffness(self) -> StiffnessSettings:
        """The spring estimate's settings."""
        return StiffnessSettings(self.stiffness_estimate, self.stiffness_forgetting)

    @property
    def discharge_V(self) -> float:
        """The voltage [V] a coil discharges at: ``release_V`` (a separate discharge path), else the supply."""
        return self.release_V or self.supply_V

    @classmethod
    def noise_free(cls, **settings) -> SimConfig:
        """Return the settings with noise-free sensors (no noise, no quantisation, no drift) and ``settings``.

        The reference case a figure with real sensors is compared with; the controller is the same.
        """
        return cls(**{**NOISE_FREE, **settings})

    def magnet(self, name: str) -> MagnetSettings:
        """Return the settings of ``"opener"`` or ``"closer"``."""
        return self.opener if name == "opener" else self.closer
