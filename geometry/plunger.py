"""The axisymmetric plunger actuator (lifting magnet with a planar armature end face), meshed in the r-z half plane.

The dimensions default to the Modelica Standard Library's solenoid example
(``Modelica.Magnetic.FluxTubes.Examples.SolenoidActuator``, whose stationary FEA characteristic
``fit/data/msl_solenoid_fea.csv`` holds; see docs/plunger.md): a pot-shaped yoke of outer radius 15 mm,
inner radius 13.5 mm and axial length 35 mm, a 3.5 mm bottom on each side, a pole of radius 5 mm and length
6.5 mm on the pole-side bottom, and an armature of radius 5 mm and length 26 mm guided through the other
bottom's bore with a 0.65 mm radial clearance.

Coordinates: r = x[0] >= 0 (the axis at r = 0), z = x[1] along the axis, z = 0 the outer face of the pole-side
bottom.  The armature's end face is at z = pole face + gap; it moves along +z as the gap opens.

Readings of what the library leaves open (docs/plunger.md shows their effect):

* the coil fills the window from the armature radius plus the guide clearance (5.65 mm) to the yoke's inner
  radius, between the two bottoms;
* the armature's far end stands out of the yoke: its length is 26 mm from its end face whatever the gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

import numpy as np

from .builder import gmsh_session
from .params import GeometryError

__all__ = ["PlungerGeometry", "PlungerMesh", "build_plunger_mesh", "AIR", "STATOR", "ARMATURE", "COIL", "OUTER",
           "AXIS", "PLUNGER_GAP_MIN_M", "PLUNGER_GAP_MAX_M"]

AIR, STATOR, ARMATURE, COIL = "air", "stator", "armature", "coil"
OUTER, AXIS = "outer", "axis"
#: The library's stoppers: the working gap runs from 0.25 mm to 5 mm.
PLUNGER_GAP_MIN_M, PLUNGER_GAP_MAX_M = 0.25e-3, 5e-3


@dataclass(frozen=True)
class PlungerGeometry:
    """Dimensions of the plunger actuator [m] and its coil (defaults: the Modelica library's example)."""

    r_yoke_out_m: float = 15e-3
    r_yoke_in_m: float = 13.5e-3
    l_yoke_m: float = 35e-3
    t_yoke_bottom_m: float = 3.5e-3   # the armature-side bottom, with the bore
    t_pole_bottom_m: float = 3.5e-3
    r_pole_m: float = 5e-3
    l_pole_m: float = 6.5e-3
    r_armature_m: float = 5e-3
    l_armature_m: float = 26e-3
    guide_clearance_m: float = 0.65e-3
    turns: int = 957
    resistance_ohm: float = 10.0
    density_kg_per_m3: float = 7853.0
    #: the coil's inner radius; None: the armature radius plus the guide clearance (the reading of docs/plunger.md)
    coil_inner_radius_m: float | None = None
    name: str = "plunger"
    #: the working gap between the library's stoppers [m] (the family's position range)
    gap_range_m: ClassVar[tuple[float, float]] = (PLUNGER_GAP_MIN_M, PLUNGER_GAP_MAX_M)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "coil_inner_radius_m" and v is None:
                continue
            if f.name != "name" and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise GeometryError(f"plunger.{f.name} = {v!r}: must be a positive number")
        if self.r_yoke_in_m >= self.r_yoke_out_m:
            raise GeometryError("plunger: the yoke's inner radius must be smaller than its outer radius")
        if self.r_armature_m + self.guide_clearance_m >= self.r_yoke_in_m:
            raise GeometryError("plunger: the armature and its guide clearance leave no coil window "
                                f"({(self.r_armature_m + self.guide_clearance_m) * 1e3:.2f} mm >= yoke inner radius "
                                f"{self.r_yoke_in_m * 1e3:.2f} mm)")
        r_ci = self.coil_r_m[0]
        if not (self.r_armature_m + self.guide_clearance_m <= r_ci < self.r_yoke_in_m):
            raise GeometryError(f"plunger.coil_inner_radius_m = {r_ci * 1e3:.2f} mm: must lie between the bore "
                                f"({(self.r_armature_m + self.guide_clearance_m) * 1e3:.2f} mm) and the yoke")
        if self.t_pole_bottom_m + self.l_pole_m + PLUNGER_GAP_MAX_M >= self.l_yoke_m - self.t_yoke_bottom_m:
            raise GeometryError("plunger: the pole and the largest gap reach into the armature-side bottom")

    @property
    def pole_face_z_m(self) -> float:
        """Height of the pole's end face [m]."""
        return self.t_pole_bottom_m + self.l_pole_m

    @property
    def bore_radius_m(self) -> float:
        """Radius of the armature-side bottom's bore [m]: the armature plus the guide clearance."""
        return self.r_armature_m + self.guide_clearance_m

    @property
    def coil_r_m(self) -> tuple[float, float]:
        """Inner and outer radius of the coil window [m]."""
        r_ci = self.coil_inner_radius_m
        return (self.r_armature_m + self.guide_clearance_m if r_ci is None else r_ci), self.r_yoke_in_m

    @property
    def coil_z_m(self) -> tuple[float, float]:
        """Lower and upper end of the coil window [m]."""
        return self.t_pole_bottom_m, self.l_yoke_m - self.t_yoke_bottom_m

    @property
    def coil_area_m2(self) -> float:
        """Cross-section of the winding in the r-z plane [m^2]."""
        (r0, r1), (z0, z1) = self.coil_r_m, self.coil_z_m
        return (r1 - r0) * (z1 - z0)

    @property
    def armature_mass_kg(self) -> float:
        """Mass of the armature from its volume and density [kg]."""
        return self.density_kg_per_m3 * math.pi * self.r_armature_m ** 2 * self.l_armature_m

    def mesh(self, gap_m: float, size_scale: float = 1.0, air_radius_factor: float = 4.0) -> PlungerMesh:
        """Mesh this actuator at the working gap ``gap_m`` [m] (:func:`build_plunger_mesh`; its family's mesher)."""
        return build_plunger_mesh(self, gap_m, size_scale, air_radius_factor)


@dataclass
class PlungerMesh:
    """A triangular mesh of the r-z half plane with named regions (``p``: (2, n) [m], ``t``: (3, m))."""

    p: np.ndarray
    t: np.ndarray
    subdomains: dict
    boundary_nodes: dict
    gap_m: float
    geometry: PlungerGeometry
    air_radius_m: float = 0.0
    extra: dict = field(default_factory=dict)


def _rect(occ, r0, z0, r1, z1):
    return occ.addRectangle(r0, z0, 0.0, r1 - r0, z1 - z0)


def build_plunger_mesh(geom: PlungerGeometry, gap_m: float, size_scale: float = 1.0,
                       air_radius_factor: float = 4.0) -> PlungerMesh:
    """Mesh the plunger at working gap ``gap_m`` [m] with gmsh (OpenCASCADE booleans, then Delaunay).

    ``size_scale`` multiplies every element size; the air is a half disc about the actuator's centre with
    radius ``air_radius_factor`` times the actuator's half diagonal, with psi = 0 on its arc (the far field of
    an enclosed pot magnet is a dipole's, whose psi falls as 1/R; docs/plunger.md measures the error).
    """
    if not (math.isfinite(gap_m) and PLUNGER_GAP_MIN_M * 0.999 <= gap_m <= PLUNGER_GAP_MAX_M * 1.001):
        raise GeometryError(f"plunger gap {gap_m * 1e3:g} mm: must lie in [0.25, 5] mm (the library's stoppers)")
    g = geom
    zf = g.pole_face_z_m
    za0, za1 = zf + gap_m, zf + gap_m + g.l_armature_m
    zc = 0.5 * max(g.l_yoke_m, za1)
    R_air = air_radius_factor * math.hypot(g.r_yoke_out_m, zc)
    gm = gmsh_session()
    try:
        gm.model.add(f"plunger_{gap_m:.6e}")
        occ = gm.model.occ
        stator = [_rect(occ, 0.0, 0.0, g.r_yoke_out_m, g.t_pole_bottom_m),
                  _rect(occ, 0.0, g.t_pole_bottom_m, g.r_pole_m, zf),
                  _rect(occ, g.r_yoke_in_m, g.t_pole_bottom_m, g.r_yoke_out_m, g.l_yoke_m - g.t_yoke_bottom_m),
                  _rect(occ, g.bore_radius_m, g.l_yoke_m - g.t_yoke_bottom_m, g.r_yoke_out_m, g.l_yoke_m)]
        arm = _rect(occ, 0.0, za0, g.r_armature_m, za1)
        coil = _rect(occ, g.coil_r_m[0], g.coil_z_m[0], g.coil_r_m[1], g.coil_z_m[1])
        disc = occ.addDisk(0.0, zc, 0.0, R_air, R_air)
        half = _rect(occ, 0.0, zc - R_air - 1.0, R_air + 1.0, zc + R_air + 1.0)
        air, _ = occ.intersect([(2, disc)], [(2, half)])
        solids = [(2, s) for s in stator] + [(2, arm), (2, coil)]
        out, mapping = occ.fragment(air, solids)
        occ.synchronize()
        parts = {STATOR: set(), ARMATURE: set(), COIL: set()}
        for (_, tag), children in zip(solids, mapping[len(air):], strict=True):
            key = STATOR if tag in stator else (ARMATURE if tag == arm else COIL)
            parts[key].update(t for _, t in children)
        all_surf = {t for _, t in gm.model.getEntities(2)}
        parts[AIR] = all_surf - set().union(*parts.values())
        for name, tags in parts.items():
            gm.model.addPhysicalGroup(2, sorted(tags), name=name)
        axis, arc = [], []
        for _, c in gm.model.getEntities(1):
            xmin, _, _, xmax, _, _ = gm.model.getBoundingBox(1, c)
            if xmax < 1e-6:
                axis.append(c)
            elif gm.model.getType(1, c) in ("Circle", "Ellipse"):
                arc.append(c)
        gm.model.addPhysicalGroup(1, axis, name=AXIS)
        gm.model.addPhysicalGroup(1, arc, name=OUTER)
        _sizes(gm, g, gap_m, zf, size_scale, R_air)
        gm.model.mesh.generate(2)
        out = _extract(gm, g, gap_m, R_air)
        out.extra["air_centre_m"] = (0.0, zc)
        return out
    except GeometryError:
        raise
    except Exception as exc:  # gmsh raises bare Exceptions
        raise GeometryError(f"gmsh could not mesh the plunger at {gap_m * 1e3:g} mm: {exc}") from None
    finally:
        gm.finalize()


def _sizes(gm, g, gap_m, zf, s, R_air):
    """Element sizes: fine in the working gap and the guide clearance, coarser in iron and coil, graded air."""
    fld = gm.model.mesh.field
    h_gap = s * min(gap_m / 3.0, 0.25e-3)
    b1 = fld.add("Box")
    for k, v in (("VIn", h_gap), ("VOut", R_air), ("XMin", 0.0), ("XMax", g.r_armature_m + 0.4e-3),
                 ("YMin", zf - 0.3e-3), ("YMax", zf + gap_m + 0.3e-3), ("Thickness", 3e-3)):
        fld.setNumber(b1, k, v)
    b2 = fld.add("Box")
    for k, v in (("VIn", s * 0.25e-3), ("VOut", R_air), ("XMin", g.r_armature_m - 0.3e-3),
                 ("XMax", g.bore_radius_m + 0.3e-3), ("YMin", g.l_yoke_m - g.t_yoke_bottom_m - 0.5e-3),
                 ("YMax", g.l_yoke_m + 0.5e-3), ("Thickness", 3e-3)):
        fld.setNumber(b2, k, v)
    b3 = fld.add("Box")
    for k, v in (("VIn", s * 0.8e-3), ("VOut", s * 0.2 * R_air), ("XMin", 0.0), ("XMax", g.r_yoke_out_m + 1e-3),
                 ("YMin", -1e-3), ("YMax", max(g.l_yoke_m, zf + gap_m + g.l_armature_m) + 1e-3),
                 ("Thickness", 0.5 * R_air)):
        fld.setNumber(b3, k, v)
    mn = fld.add("Min")
    fld.setNumbers(mn, "FieldsList", [b1, b2, b3])
    fld.setAsBackgroundMesh(mn)
    gm.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gm.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)


def _extract(gm, g, gap_m, R_air) -> PlungerMesh:
    tags, coords, _ = gm.model.mesh.getNodes()
    index = {int(tg): i for i, tg in enumerate(tags)}
    xy = coords.reshape(-1, 3)[:, :2]
    tris, sub, n0 = [], {}, 0
    for dim, ptag in gm.model.getPhysicalGroups(2):
        name = gm.model.getPhysicalName(dim, ptag)
        blocks = []
        for e in gm.model.getEntitiesForPhysicalGroup(dim, ptag):
            etypes, _, enodes = gm.model.mesh.getElements(2, int(e))
            blocks += [en.reshape(-1, 3) for et, en in zip(etypes, enodes, strict=True) if et == 2]
        blk = np.vstack(blocks)
        tris.append(blk)
        sub[name] = np.arange(n0, n0 + len(blk))
        n0 += len(blk)
    t_full = np.vectorize(index.__getitem__)(np.vstack(tris))
    used = np.unique(t_full)
    renum = -np.ones(len(tags), dtype=np.int64)
    renum[used] = np.arange(len(used))
    t = renum[t_full].T.copy()
    p = xy[used].T.copy()
    p[0] = np.maximum(p[0], 0.0)
    bnd = {}
    for dim, ptag in gm.model.getPhysicalGroups(1):
        name = gm.model.getPhysicalName(dim, ptag)
        nodes = []
        for c in gm.model.getEntitiesForPhysicalGroup(dim, ptag):
            ntags, _, _ = gm.model.mesh.getNodes(1, int(c), includeBoundary=True)
            nodes += [renum[index[int(x)]] for x in ntags]
        bnd[name] = np.unique(np.array(nodes, dtype=np.int64))
    return PlungerMesh(p, t, sub, bnd, gap_m, g, R_air)
