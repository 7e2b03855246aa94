"""The actuator families: what each one supplies to the chain, registered in one place (docs/architecture.md).

A family is a geometry module of its own and one :class:`Family` record in :data:`FAMILIES`:

* its **symmetry**: ``"planar"`` (a cross-section with a depth: the hinged magnets) or ``"axisymmetric"``
  (the r-z half plane: the plunger);
* its **motion**: ``"rotation"`` about a pivot, seen at the valve through the levers, or ``"translation"`` of
  the armature along the axis;
* its **dimensions**: the frozen dataclass of its geometry module (``"module:Class"``), whose fields are the
  keys of its config table ``[<name>]`` and whose defaults are the published actuator's; the hinged family's
  two magnets are the ``[opener]`` and ``[closer]`` tables of :class:`geometry.params.MagnetGeometry` instead;
* its **coils**; its position grid is its dimensions' ``gap_range_m`` (the working gap between the stops, m).

The chain goes by these attributes, not by a family's name: every command takes ``--actuator NAME`` for any
name registered here, and an axisymmetric, translating family runs through the same solver, tables, fits,
transient, pull-in and report as the plunger (``fem.axisym``, ``fit.plunger_fit``, ``clapper_cli.plunger``),
its files named after it (``fea_<name>.nc``, ``lpm_<name>.json``, ...).  Its dimensions' class supplies what
they need of a geometry (:data:`AXISYMMETRIC_GEOMETRY`): ``mesh(gap_m, size_scale, air_radius_factor)`` giving
the regions of :mod:`geometry.plunger` (air, stator, armature, coil; the outer boundary and the axis), the
stops' ``gap_range_m``, the coil's ``turns`` and ``resistance_ohm``, the armature's ``r_armature_m``,
``l_armature_m`` and ``armature_mass_kg``, the pole face's height ``pole_face_z_m``, and a ``name`` equal to the
family's.  So a third family of that kind is one new module in ``geometry/`` with its record here and its config
table.

This module imports nothing heavy (the command-line parser reads it); a family's module is imported on first use.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

__all__ = ["Family", "FAMILIES", "SYMMETRIES", "MOTIONS", "AXISYMMETRIC_GEOMETRY", "family", "geometry_class",
           "family_names"]

SYMMETRIES = ("planar", "axisymmetric")
MOTIONS = ("rotation", "translation")
#: What the axisymmetric chain reads of a family's dimensions (module docstring).
AXISYMMETRIC_GEOMETRY = ("mesh", "name", "gap_range_m", "turns", "resistance_ohm", "r_armature_m", "l_armature_m",
                         "armature_mass_kg", "pole_face_z_m")


@dataclass(frozen=True)
class Family:
    """One actuator family (module docstring)."""

    name: str
    symmetry: str
    motion: str
    #: ``"module:Class"`` of its dimensions (config table ``[name]``); None: the hinged magnets' two tables
    geometry: str | None
    coils: tuple[str, ...]
    description: str

    def __post_init__(self):
        if self.symmetry not in SYMMETRIES or self.motion not in MOTIONS:
            raise ValueError(f"family {self.name}: symmetry one of {SYMMETRIES}, motion one of {MOTIONS}")


#: Every family, by name (``--actuator``, ``[actuator] family``); the first is the default.
FAMILIES = {f.name: f for f in (
    Family("hinged", "planar", "rotation", None, ("opener", "closer"),
           "the thesis' clapper valve actuator: opener and closer, planar with a depth, rotating about a pivot"),
    Family("plunger", "axisymmetric", "translation", "geometry.plunger:PlungerGeometry", ("coil",),
           "the Modelica library's plunger solenoid: a pot-shaped yoke, axisymmetric, translating"),
)}


def family_names() -> list[str]:
    """Return the registered families' names, the default first."""
    return list(FAMILIES)


def family(name: str) -> Family:
    """Return the family ``name``; ``KeyError`` naming the registered ones if there is none."""
    try:
        return FAMILIES[name]
    except KeyError:
        raise KeyError(f"no actuator family {name!r} (one of {', '.join(FAMILIES)})") from None


def geometry_class(fam: Family) -> type:
    """Return the dataclass of ``fam``'s dimensions (imported on first use)."""
    if fam.geometry is None:
        raise TypeError(f"family {fam.name}: its dimensions are the [opener] and [closer] tables")
    module, cls = fam.geometry.split(":")
    return getattr(importlib.import_module(module), cls)
