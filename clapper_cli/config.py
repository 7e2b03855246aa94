"""The run's configuration: one TOML file, typed sections whose defaults come from the library dataclasses.

Tables ``[actuator]`` (``family = "hinged"`` or ``"plunger"``: the family a command works on when it is not
given ``--actuator``), ``[opener]``, ``[closer]`` (``geometry.MagnetGeometry``), ``[plunger]``
(``geometry.plunger.PlungerGeometry``), ``[mesh]`` (``geometry.MeshSettings``), ``[solver]``
(``fem.SolverSettings``), ``[transient]`` (:class:`TransientSettings`), ``[simulate]``
(:class:`SimulateSettings`) and the top-level key ``materials_dir``.  Every key is optional; an unknown
key, a value of the wrong type or out of its range is a :class:`~clapper_cli.errors.UsageError`.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

from clapper_control.config import CONTROLLERS, SENSING
from clapper_control.simulation import pressure_sequence
from fem.driver import SolverSettings
from fem.io import read_toml
from geometry import Actuator, GeometryError, actuator_from_dict
from geometry.plunger import PlungerGeometry

from .errors import UsageError
from .ranges import RANGES, check
from .settings import SimulateSettings, TransientSettings

__all__ = ["Config", "TransientSettings", "SimulateSettings", "load_config", "check_solver", "FAMILIES", "family_of"]

#: The actuator families (``--actuator``, ``[actuator] family``).
FAMILIES = ("hinged", "plunger")


@dataclass(frozen=True)
class Config:
    """Everything a run depends on (loaded from TOML; every key has a default)."""

    actuator: Actuator = field(default_factory=Actuator)
    solver: SolverSettings = field(default_factory=SolverSettings)
    materials_dir: str | None = None
    transient: TransientSettings = field(default_factory=TransientSettings)
    simulate: SimulateSettings = field(default_factory=SimulateSettings)
    family: str = "hinged"
    plunger: PlungerGeometry = field(default_factory=PlungerGeometry)


def family_of(args, cfg: Config) -> str:
    """Return the family a command works on: ``--actuator`` if given, else the config's ``[actuator] family``."""
    return getattr(args, "actuator", None) or cfg.family


def _typed(value, default, where):
    """``value`` checked against the type of ``default`` (bool, int, float, str, tuple of numbers)."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif isinstance(default, tuple):
        ok = isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    else:
        ok = isinstance(value, type(default))
    if not ok:
        kind = "list of numbers" if isinstance(default, tuple) else type(default).__name__
        raise UsageError(f"{where} must be of type {kind}")
    if isinstance(default, float):
        return float(value)
    if isinstance(default, tuple):
        return tuple(float(v) for v in value)
    return value


def _section(raw: dict, name: str, cls, path: str):
    """Merge the config table ``name`` over the defaults of dataclass ``cls``."""
    sec = raw.get(name, {})
    if not isinstance(sec, dict):
        raise UsageError(f"config {path}: {name!r} must be a table")
    base = cls()
    names = {f.name for f in dataclasses.fields(cls)}
    kw = {}
    for k, v in sec.items():
        if k not in names:
            raise UsageError(f"config {path}: unknown key '{name}.{k}'")
        kw[k] = _typed(v, getattr(base, k), f"config {path}: {name}.{k}")
    return dataclasses.replace(base, **kw)


def check_solver(s: SolverSettings, where: str) -> None:
    """Raise :class:`UsageError` on a solver setting outside its range."""
    if s.boundary not in ("kelvin", "dirichlet"):
        raise UsageError(f"{where}: solver.boundary must be 'kelvin' or 'dirichlet', got {s.boundary!r}")
    if s.element_order not in (1, 2) or isinstance(s.element_order, bool):
        raise UsageError(f"{where}: solver.element_order must be 1 or 2, got {s.element_order!r}")
    if not (isinstance(s.tol, float) and 0 < s.tol < 1e-3):
        raise UsageError(f"{where}: solver.tol must be a float in (0, 1e-3)")


def _check_downstream(tr: TransientSettings, sm: SimulateSettings, path: str) -> None:
    if tr.magnet not in ("opener", "closer") or tr.scheme not in ("be", "cn"):
        raise UsageError(f"config {path}: transient.magnet must be opener/closer and transient.scheme be/cn")
    for sec, obj, keys in (("transient", tr, ("voltage_V", "on_ms", "end_ms", "dt_us")),
                           ("simulate", sm, ("cycles", "seed", "supply_V"))):
        for k in keys:
            flag = "--" + k.replace("_", "-")
            try:
                check(flag, getattr(obj, k), integer=isinstance(getattr(obj, k), int))
            except UsageError as exc:
                raise UsageError(f"config {path}: {sec}.{k}{str(exc)[len(flag):]}") from None
    for key, flag in (("gaps_mm", "--gap-mm"), ("eddy_gaps_mm", "--gap-mm"), ("eddy_bias_A", "--bias-A"),
                      ("eddy_freq_Hz", "--freq-Hz")):
        vals = getattr(tr, key)
        vals = vals if isinstance(vals, tuple) else (vals,)
        if not vals:
            raise UsageError(f"config {path}: transient.{key} must be a non-empty list of numbers")
        lo, hi, unit = RANGES[flag][:3]
        for g in vals:
            if not lo <= g <= hi:
                raise UsageError(f"config {path}: transient.{key} value {g:g} outside [{lo:g}, {hi:g}] {unit}")
    if sm.sensing not in SENSING or sm.controller not in CONTROLLERS:
        raise UsageError(f"config {path}: simulate.sensing must be flux/ideal and simulate.controller one of "
                         f"{', '.join(CONTROLLERS)}")
    try:
        pressure_sequence(sm.evo_bar, 1, 0)
    except ValueError as exc:
        raise UsageError(f"config {path}: simulate.evo_bar: {exc}") from None


def load_config(path: str | None) -> Config:
    """Read a TOML config; unknown keys and bad values raise :class:`UsageError`."""
    if path is None:
        return Config()
    raw = read_toml(path, "config", UsageError)
    allowed = {"actuator", "opener", "closer", "plunger", "mesh", "solver", "materials_dir", "transient", "simulate"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise UsageError(f"config {path}: unknown key {unknown[0]!r}")
    for k in ("actuator", "opener", "closer", "plunger", "mesh", "solver"):
        if k in raw and not isinstance(raw[k], dict):
            raise UsageError(f"config {path}: {k!r} must be a table")
    try:
        act = actuator_from_dict({k: raw[k] for k in ("opener", "closer", "mesh") if k in raw})
    except GeometryError as exc:
        raise UsageError(f"config {path}: {exc}") from None
    solver = _section(raw, "solver", SolverSettings, path)
    check_solver(solver, f"config {path}")
    md = raw.get("materials_dir")
    if md is not None:
        if not isinstance(md, str):
            raise UsageError(f"config {path}: materials_dir must be a string (a directory)")
        md = os.path.join(os.path.dirname(os.path.abspath(path)), md)
        if not os.path.isdir(md):  # not silently the shipped curves instead
            raise UsageError(f"config {path}: materials_dir {raw['materials_dir']!r}: no such directory ({md})")
    tr = _section(raw, "transient", TransientSettings, path)
    sm = _section(raw, "simulate", SimulateSettings, path)
    _check_downstream(tr, sm, path)
    return Config(actuator=act, solver=solver, materials_dir=md, transient=tr, simulate=sm,
                  family=_family(raw, path), plunger=_plunger(raw, path))


def _family(raw: dict, path: str) -> str:
    sec = raw.get("actuator", {})
    unknown = sorted(set(sec) - {"family"})
    if unknown:
        raise UsageError(f"config {path}: unknown key 'actuator.{unknown[0]}'")
    family = sec.get("family", "hinged")
    if family not in FAMILIES:
        raise UsageError(f"config {path}: actuator.family {family!r}: one of {', '.join(FAMILIES)}")
    return family


def _plunger(raw: dict, path: str) -> PlungerGeometry:
    """Return the ``[plunger]`` table over the library's dimensions (one line for a dimension that cannot be built)."""
    sec = raw.get("plunger", {})
    base = PlungerGeometry()
    names = {f.name for f in dataclasses.fields(PlungerGeometry)} - {"name"}
    kw = {}
    for k, v in sec.items():
        if k not in names:
            raise UsageError(f"config {path}: unknown key 'plunger.{k}'")
        default = 0.0 if k == "coil_inner_radius_m" else getattr(base, k)
        kw[k] = _typed(v, default, f"config {path}: plunger.{k}")
    try:
        return PlungerGeometry(**kw)
    except GeometryError as exc:
        raise UsageError(f"config {path}: {exc}") from None
