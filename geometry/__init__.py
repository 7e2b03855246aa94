"""Parametric gmsh cross-sections of the hinged opener and closer."""

import lazy_loader

#: each submodule's names exported here; a submodule is imported on the first use of one of them
#: (PEP 562 through lazy_loader), so that importing one module of the package does not import them all
_EXPORTS = {
    "builder": ["MeshData", "build_mesh", "geometry_hash"],
    "params": [
        "GAP_MAX_M", "GAP_MIN_M", "Actuator", "GeometryError", "MagnetGeometry", "MeshSettings", "actuator_from_dict",
        "as_dict", "default_closer", "default_opener", "estimate_end_winding_inductance"
    ],
}
__getattr__, __dir__, _ = lazy_loader.attach(__name__, submodules=["regions"], submod_attrs=_EXPORTS)

__all__ = [
    "regions", "MeshData", "build_mesh", "geometry_hash", "GAP_MAX_M", "GAP_MIN_M",
    "Actuator", "GeometryError", "MagnetGeometry", "MeshSettings", "actuator_from_dict", "as_dict",
    "default_closer", "default_opener", "estimate_end_winding_inductance",
]
