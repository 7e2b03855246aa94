"""Settings of the controller simulation (frozen), with per-magnet settings as a small dataclass."""

from __future__ import annotations

from dataclasses import dataclass, field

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

__all__ = ["MagnetSettings", "SimConfig", "NOISE_FREE", "CONTROLLERS", "SENSING", "STIFFNESS_ESTIMATES",
           "OPENER_SETTINGS", "CLOSER_SETTINGS"]

CONTROLLERS = ("profile", "flatness", "pi", "lti-linear", "lti-saturable")
#: How the controller's spring stiffness is estimated (``SimConfig.stiffness_estimate``).
STIFFNESS_ESTIMATES = ("landing", "flight", "off")
SENSING = ("flux", "ideal")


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


#: The sensor settings of :meth:`SimConfig.noise_free`.
NOISE_FREE = {"current_noise_A": 0.0, "flux_noise_Wb": 0.0, "adc_bits": 0, "flux_drift_Wb_per_s": 0.0}


@dataclass(frozen=True)
class SimConfig:
    """Controller and sensor settings of the cycle simulation (SI units).

    The defaults are the thesis' where it gives them (docs/theory.md §8, §10) and the project's tuning
    otherwise (see the README's controller design notes).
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
    gamma0_bar: float = 1.0
    gas_planning_margin_bar: float = 2.0  # the feedforward plans with the gas estimate less this (pessimistic)
    timeout_s: float = 12e-3
    poles: tuple = FLATNESS_POLES_RAD_S
    f1: tuple = (1.009, -55.9, -19980.0)   # the observer's gas shape (c1, c2 [1/m], c3 [1/m^2])
    seed: int = 0
    force_correction: bool = True      # identified tables: the landing law's acceleration from the force table
    integral: bool = True              # the landing law's integral action on the tracking error (a force bias)
    reference_voltage_fraction: float = 0.6    # the nominal reference uses at most this much of the supply
    # landing: the opener's observer freezes its gas estimate and estimates a force bias (None: with ``profile``)
    landing_bias_observer: bool | None = None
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
    profile_slew_fraction: float = 0.6           # ... the profile's pull rises at this fraction of the bridge's rate
    profile_force_floor: float = 0.0             # ... the pull never below this fraction of the spring's
    profile_seat_gap_m: float = 15e-6            # ... and never below the spring's this close to the seat
    # the controller's spring k: "landing" moved by each opener landing's force bias at the seat, "flight"
    # identified from each closing flight, "off" the model's
    stiffness_estimate: str = "landing"
    stiffness_forgetting: float = 0.2  # ... the mean of the first fits, then this weight for each new one
    restitution: float = 0.0           # stops: coefficient of restitution (0: plastic)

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
