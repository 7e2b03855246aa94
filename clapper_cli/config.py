"""The run's configuration: one TOML file, typed sections whose defaults come from the library dataclasses.

Tables ``[actuator]`` (``family = "hinged"``, ``"plunger"`` or another family of ``geometry.families``: the family
a command works on when it is not given ``--actuator``), ``[opener]``, ``[closer]`` (``geometry.MagnetGeometry``),
one table per family with dimensions of its own, named after it (``[plunger]``:
``geometry.plunger.PlungerGeometry``), ``[mesh]`` (``geometry.MeshSettings``), ``[solver]``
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
from geometry.families import FAMILIES as _FAMILIES
from geometry.families import geometry_class

from .errors import UsageError
from .ranges import RANGES, check
from .settings import SimulateSettings, TransientSettings

__all__ = ["Config", "TransientSettings", "SimulateSettings", "load_config", "check_solver", "family_of",
           "family_geometry"]


def _own_tables() -> tuple[str, ...]:
    """Return the families (``geometry.families``) whose dimensions are a table of their own: all but the hinged."""
    return tuple(f.name for f in _FAMILIES.values() if f.geometry is not None)


def _default_geometries() -> dict:
    return {name: geometry_class(_FAMILIES[name])() for name in _own_tables()}


@dataclass(frozen=True)
class Config:
    """Everything a run depends on (loaded from TOML; every key has a default)."""

    actuator: Actuator = field(default_factory=Actuator)
    solver: SolverSettings = field(default_factory=SolverSettings)
    materials_dir: str | None = None
    transient: TransientSettings = field(default_factory=TransientSettings)
    simulate: SimulateSettings = field(default_factory=SimulateSettings)
    family: str = "hinged"
    #: per family with a table of its own (``[plunger]``, ...) its dimensions
    geometries: dict = field(default_factory=_default_geometries)

    def geometry(self, name: str):
        """Return the dimensions of family ``name`` (its config table over the published defaults)."""
        return self.geometries[name]

    @property
    def plunger(self):
        """The plunger family's dimensions (``[plunger]``)."""
        return self.geometries["plunger"]


def family_of(args, cfg: Config) -> str:
    """Return the family a command works on: ``--actuator`` if given, else the config's ``[actuator] family``."""
    return getattr(args, "actuator", None) or cfg.family


def family_geometry(args, cfg: Config):
    """Return the dimensions of the axisymmetric family the command works on, or None for a planar one."""
    name = family_of(args, cfg)
    return cfg.geometry(name) if _FAMILIES[name].symmetry == "axisymmetric" else None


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
    allowed = {"actuator", "opener", "closer", *_own_tables(), "mesh", "solver", "materials_dir", "transient",
               "simulate"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise UsageError(f"config {path}: unknown key {unknown[0]!r}")
    for k in ("actuator", "opener", "closer", *_own_tables(), "mesh", "solver"):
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
                  family=_family(raw, path), geometries={n: _dimensions(raw, path, n) for n in _own_tables()})


def _family(raw: dict, path: str) -> str:
    sec = raw.get("actuator", {})
    unknown = sorted(set(sec) - {"family"})
    if unknown:
        raise UsageError(f"config {path}: unknown key 'actuator.{unknown[0]}'")
    family = sec.get("family", "hinged")
    if family not in _FAMILIES:
        raise UsageError(f"config {path}: actuator.family {family!r}: one of {', '.join(_FAMILIES)}")
    return family


def _dimensions(raw: dict, path: str, name: str):
    """Return family ``name``'s table ``[name]`` over its published dimensions (one line for one that cannot be built).

    A key is a field of the family's dimensions (``geometry.families.geometry_class``) but its ``name``; a field
    whose default is None (the plunger's coil inner radius: from the other dimensions) takes a number.
    """
    cls = geometry_class(_FAMILIES[name])
    sec, base = raw.get(name, {}), cls()
    names = {f.name for f in dataclasses.fields(cls)} - {"name"}
    kw = {}
    for k, v in sec.items():
        if k not in names:
            raise UsageError(f"config {path}: unknown key '{name}.{k}'")
        default = getattr(base, k)
        kw[k] = _typed(v, 0.0 if default is None else default, f"config {path}: {name}.{k}")
    try:
        return cls(**kw)
    except GeometryError as exc:
        raise UsageError(f"config {path}: {exc}") from None
