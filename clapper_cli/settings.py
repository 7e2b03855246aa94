"""The settings of the run's transient and simulation stages (the ``[transient]`` and ``[simulate]`` tables).

Apart from ``clapper_cli.config`` so that the command line's parser (``clapper_cli.parsers``) shows their
defaults without importing the stages.
"""

from __future__ import annotations

from dataclasses import dataclass

from clapper_control.config import SimConfig
from lpm.published import THESIS_GAPS_MM, THESIS_PULSE_ON_S, THESIS_PULSE_V

__all__ = ["TransientSettings", "SimulateSettings"]


@dataclass(frozen=True)
class TransientSettings:
    """The run's transient stage (``pipeline.py transient`` with these)."""

    magnet: str = "opener"
    gaps_mm: tuple = THESIS_GAPS_MM
    voltage_V: float = THESIS_PULSE_V
    on_ms: float = round(THESIS_PULSE_ON_S * 1e3, 9)
    end_ms: float = 3.5
    scheme: str = "cn"
    dt_us: float = 10.0
    #: the small-signal eddy map of both magnets (``transient --small-signal``): held gaps, bias currents, sine
    eddy_gaps_mm: tuple = (0.05, 0.5, 1.5, 4.0)
    eddy_bias_A: tuple = (1.0, 3.0, 7.0)
    eddy_freq_Hz: float = 1000.0


_SIM = SimConfig()


@dataclass(frozen=True)
class SimulateSettings:
    """The run's two controller simulations (``pipeline.py simulate`` with these)."""

    cycles: int = 200
    evo_bar: str = "random:1:5"
    seed: int = _SIM.seed
    supply_V: float = _SIM.supply_V
    sensing: str = _SIM.sensing
    controller: str = _SIM.controller
