"""Lumped-parameter models of the magnets (SPEC §6); the control simulation grows here."""

from .saturable import (
    TABLE_B1,
    LinearParams,
    SaturableParams,
    coenergy,
    dlambda_di,
    dlambda_dx,
    flux_linkage,
    force,
    linear_flux_linkage,
    linear_force,
)

__all__ = ["TABLE_B1", "LinearParams", "SaturableParams", "coenergy", "dlambda_di", "dlambda_dx",
           "flux_linkage", "force", "linear_flux_linkage", "linear_force"]
