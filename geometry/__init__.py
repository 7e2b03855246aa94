"""Parametric gmsh cross-sections of the hinged opener and closer."""

from . import regions
from .builder import MeshData, build_mesh, geometry_hash
from .params import (
    GAP_MAX_M,
    GAP_MIN_M,
    Actuator,
    GeometryError,
    MagnetGeometry,
    MeshSettings,
    actuator_from_dict,
    as_dict,
    default_closer,
    default_opener,
    estimate_end_winding_inductance,
)

__all__ = [
    "regions", "MeshData", "build_mesh", "geometry_hash", "GAP_MAX_M", "GAP_MIN_M",
    "Actuator", "GeometryError", "MagnetGeometry", "MeshSettings", "actuator_from_dict", "as_dict",
    "default_closer", "default_opener", "estimate_end_winding_inductance",
]
