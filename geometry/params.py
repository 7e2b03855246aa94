"""Parametric description of the hinged (clapper) actuator cross-section.

Conventions (docs/theory.md §3)
---------------------
Each magnet is modelled on its own, in a 2-D planar cross-section normal to
the pivot axis, with the pivot at the origin.  The pole faces of the U-core
lie on the line ``y = 0`` with the core below it (``y < 0``); the armature
plate lies above, its face toward the core on a line through the pivot
rotated by ``theta = gap / lever_valve`` (valve gap ``gap`` in metres).  The
air gap at radius ``r`` is therefore the wedge ``r * gap / lever_valve``.
The closer is built the same way (its coordinates are the mirror image of
the real closer side); its own dimensions distinguish it.

The two poles are placed symmetrically about ``pole_center_radius_m``; with
equal flux in both poles that radius is the resultant radius of the magnet
force, which the thesis calls ``l_m``.

The excitation coil is wound around the root (yoke) of the U: one coil side
(``COIL_POS``) lies in the window between the legs, the other
(``COIL_NEG``) behind the root.  The flux-sensing coil is concentric with
it, wound directly on the root (``SENSE_POS``/``SENSE_NEG``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields

from lpm.errors import InputError
from lpm.published import (
    EXCITATION_TURNS,
    HALF_STROKE_M,
    LEVER_MAGNET_M,
    LEVER_VALVE_M,
    MU0,
    RESISTANCE_OHM,
    SENSE_TURNS,
    STROKE_M,
    TABLE_B1_VALUES,
)

#: The valve-gap range of the geometry [m]: from the seat (0) to the full stroke.
GAP_MIN_M = 0.0
GAP_MAX_M = STROKE_M
#: The largest armature angle a geometry may need at the full stroke [rad]: the lever theta = g / l_v is a
#: small-angle relation (at 20 deg the valve's travel l_v sin(theta) is 2 % short of l_v theta); the
#: default geometry needs 12 deg.
MAX_ARMATURE_ANGLE_RAD = math.radians(20.0)

#: Residual magnetic gap at the seat, in valve travel [m] (stops, surface finish, torsion-bar deflection).
#: Default: what the published LPM carries — its kappa exceeds the half stroke by this much (Table B.1).
SEAT_RESIDUAL_GAP_M = {m: round(v["kappa_m"] - HALF_STROKE_M, 12) for m, v in TABLE_B1_VALUES.items()}
#: Smallest distance of a pole edge from the pivot axis [m]: room for the torsion bar (Sec. 4.1).
PIVOT_CLEARANCE_M = 4.0e-3


class GeometryError(InputError):
    """A dimension set that cannot describe a valid actuator."""


#: Ranges of the mesh settings (element sizes in m otherwise: [1e-6, 0.1]).  A scale outside [0.25, 4]
#: is either not converged (13 % off at 100) or runs for minutes (1e-3).
MESH_RANGES = {"scale": (0.25, 4.0), "min_layers": (1, 64), "max_layers": (1, 64)}
#: Ranges of the magnet's numbers other than lengths (lengths: (0, 1] m; the shoe overhang may be 0).
GEOMETRY_RANGES = {"turns": (1, 10000), "sense_turns": (1, 10000), "resistance_ohm": (1e-4, 100.0),
                   "end_winding_inductance_H": (0.0, 0.1), "air_radius_factor": (1.2, 10.0)}


@dataclass(frozen=True)
class MeshSettings:
    """Target element sizes [m] of the gmsh mesh.

    Parameters
    ----------
    gap_spacing_m : float
        Element length along the pole faces in the structured gap band [m].
    iron_size_m, coil_size_m, air_size_m : float
        Element sizes in iron, copper and the near air [m].
    far_size_m : float
        Element size on the outer (Kelvin) boundary [m].
    layer_height_m : float
        Target element height across the gap band [m]; the number of
        structured layers is ``ceil(max gap height / layer_height_m)``,
        clipped to ``[min_layers, max_layers]``.
    scale : float
        Multiplies every size (``--mesh-scale``); 0.5 halves every element.
    """

    gap_spacing_m: float = 0.35e-3
    iron_size_m: float = 1.2e-3
    coil_size_m: float = 1.8e-3
    air_size_m: float = 2.0e-3
    far_size_m: float = 8.0e-3
    layer_height_m: float = 0.35e-3
    min_layers: int = 2
    max_layers: int = 16
    scale: float = 1.0

    def validate(self) -> None:
        """Raise :class:`GeometryError` on a size outside its range (:data:`MESH_RANGES`)."""
        for f in fields(self):
            v = getattr(self, f.name)
            lo, hi = MESH_RANGES.get(f.name, (1e-6, 0.1))
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and lo <= v <= hi):
                raise GeometryError(f"mesh.{f.name} must be a number in [{lo:g}, {hi:g}], got {v!r}")
            if f.name.endswith("_layers") and not isinstance(v, int):
                raise GeometryError(f"mesh.{f.name} must be an integer, got {v!r}")
        if self.min_layers > self.max_layers:
            raise GeometryError("mesh.min_layers must not exceed mesh.max_layers")


@dataclass(frozen=True)
class MagnetGeometry:
    """Dimensions [m] and data of one magnet (opener or closer) with the armature.

    Parameters
    ----------
    name : str
        ``"opener"`` or ``"closer"``.
    depth_m : float
        Stack depth along the pivot axis [m].
    pole_center_radius_m : float
        Mean radius of the two pole centres from the pivot [m].
    pole_width_m : float
        Radial width of each leg [m]; the pole face is ``2 pole_shoe_m`` wider.
    window_width_m : float
        Radial width of the window between the legs [m].
    pole_shoe_m : float
        Overhang of each pole face beyond its leg on both sides [m] (0: plain U-core).
    pole_shoe_height_m : float
        Thickness of the pole shoes [m]: the face is ``pole_shoe_m`` wider than the leg over this depth
        below the face (a T-shaped pole).
    leg_height_m : float
        Height of the legs, i.e. depth of the window [m].
    root_thickness_m : float
        Thickness of the root (yoke) joining the legs [m].
    seat_residual_gap_m : float
        Residual magnetic gap when the valve is on its seat, in valve travel [m]: the armature angle is
        (gap + this) / l_v, so valve gap 0 (the seat) is a regular FEA point with finite flux linkage.
    pivot_clearance_m : float
        The inner pole edge must lie at least this far from the pivot axis [m] (torsion bar).
    armature_start_m, armature_end_m : float
        Radial extent of the armature plate from the pivot [m].
    armature_thickness_m : float
        Thickness of the armature plate [m].
    coil_height_m : float
        Height of each excitation-coil side [m]; its width is the window
        width less two clearances.
    sense_height_m : float
        Height of each flux-sensing coil side [m].
    clearance_m : float
        Clearance between copper and iron [m].
    air_radius_factor : float
        Radius of the air disc over the half-diagonal of the device box.
    turns, sense_turns : int
        Excitation (N_ec) and flux-sensing (N_fc) coil turns.
    resistance_ohm : float
        Coil resistance (Table B.1) [Ω].
    lever_valve_m, lever_magnet_m : float
        Valve lever l_v and force resultant radius l_m [m].
    legs_material, root_material, armature_material : str
        B-H curve names (files ``NAME.csv`` in the materials directory).
    end_winding_inductance_H : float
        Constant end-winding leakage inductance added to the 2-D flux
        linkage (docs/theory.md §3) [H]; it changes no force.
    """

    name: str = "opener"
    depth_m: float = 0.140
    pole_center_radius_m: float = 19.4e-3
    pole_width_m: float = 11.0e-3
    window_width_m: float = 10.0e-3
    pole_shoe_m: float = 0.0
    pole_shoe_height_m: float = 1.5e-3
    leg_height_m: float = 12.0e-3
    root_thickness_m: float = 11.0e-3
    armature_start_m: float = 1.0e-3
    armature_end_m: float = 42.0e-3
    armature_thickness_m: float = 9.0e-3
    coil_height_m: float = 8.0e-3
    sense_height_m: float = 0.8e-3
    clearance_m: float = 0.5e-3
    air_radius_factor: float = 1.6
    turns: int = EXCITATION_TURNS
    sense_turns: int = SENSE_TURNS
    resistance_ohm: float = RESISTANCE_OHM["opener"]
    lever_valve_m: float = LEVER_VALVE_M
    lever_magnet_m: float = LEVER_MAGNET_M["opener"]
    legs_material: str = "M400-50A"
    root_material: str = "M400-50A"
    armature_material: str = "M400-50A"
    end_winding_inductance_H: float = 0.0
    seat_residual_gap_m: float = SEAT_RESIDUAL_GAP_M["opener"]
    pivot_clearance_m: float = PIVOT_CLEARANCE_M

    # -- derived radii of the pole edges ---------------------------------
    @property
    def pole_edges_m(self) -> tuple[float, float, float, float]:
        """Radii (p1a, p1b, p2a, p2b) of the edges of the two pole faces [m]."""
        r, w, W, s = self.pole_center_radius_m, self.pole_width_m, self.window_width_m, self.pole_shoe_m
        return (r - W / 2 - w - s, r - W / 2 + s, r + W / 2 - s, r + W / 2 + w + s)

    @property
    def leg_edges_m(self) -> tuple[float, float, float, float]:
        """Radii of the edges of the two legs [m] (the pole faces without their shoes)."""
        r, w, W = self.pole_center_radius_m, self.pole_width_m, self.window_width_m
        return (r - W / 2 - w, r - W / 2, r + W / 2, r + W / 2 + w)

    def theta(self, gap_m: float) -> float:
        """Armature angle [rad] for a valve gap [m] (small-angle lever, seat residual included)."""
        return (gap_m + self.seat_residual_gap_m) / self.lever_valve_m

    def validate(self) -> None:
        """Raise :class:`GeometryError` naming the first inconsistent dimension."""
        if self.name not in ("opener", "closer"):
            raise GeometryError(f"magnet name must be 'opener' or 'closer', got {self.name!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            may_be_zero = f.name in ("pole_shoe_m", "seat_residual_gap_m")
            if f.name.endswith(("_m", "_factor", "_ohm")) and not (
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                and (v >= 0 if may_be_zero else v > 0)
            ):
                kind = "non-negative" if may_be_zero else "positive"
                raise GeometryError(f"{self.name}.{f.name} must be a {kind} length/number, got {v!r}")
            if f.name.endswith("_m") and isinstance(v, (int, float)) and v > 1.0:
                raise GeometryError(f"{self.name}.{f.name} = {v:g} m: lengths are in metres, at most 1 m")
            if f.name in GEOMETRY_RANGES:
                lo, hi = GEOMETRY_RANGES[f.name]
                if isinstance(v, (int, float)) and not isinstance(v, bool) and not lo <= v <= hi:
                    raise GeometryError(f"{self.name}.{f.name} = {v!r}: must lie in [{lo:g}, {hi:g}]")
        if not (isinstance(self.end_winding_inductance_H, (int, float))
                and math.isfinite(self.end_winding_inductance_H)
                and self.end_winding_inductance_H >= 0):
            raise GeometryError(f"{self.name}.end_winding_inductance_H must be >= 0")
        for k in ("turns", "sense_turns"):
            v = getattr(self, k)
            if not (isinstance(v, int) and v > 0):
                raise GeometryError(f"{self.name}.{k} must be a positive integer, got {v!r}")
        p1a, p1b, p2a, p2b = self.pole_edges_m
        if p1a < self.pivot_clearance_m * (1 - 1e-9):
            raise GeometryError(
                f"{self.name}: inner pole edge at {p1a*1e3:.2f} mm is closer to the pivot than the clearance "
                f"pivot_clearance_m = {self.pivot_clearance_m*1e3:.2f} mm (no room for the torsion bar)"
            )
        if p1a <= self.armature_start_m:
            raise GeometryError(
                f"{self.name}: inner pole edge at {p1a*1e3:.2f} mm does not clear the armature start "
                f"({self.armature_start_m*1e3:.2f} mm); increase pole_center_radius_m or reduce pole/window width"
            )
        if p2b >= self.armature_end_m:
            raise GeometryError(
                f"{self.name}: outer pole edge at {p2b*1e3:.2f} mm lies beyond the armature end "
                f"({self.armature_end_m*1e3:.2f} mm)"
            )
        if self.armature_end_m < self.lever_valve_m:
            raise GeometryError(f"{self.name}: armature_end_m must reach the valve lever l_v")
        th = self.theta(GAP_MAX_M)
        if th > MAX_ARMATURE_ANGLE_RAD:
            raise GeometryError(
                f"{self.name}: lever_valve_m = {self.lever_valve_m * 1e3:.3g} mm turns the armature by "
                f"{math.degrees(th):.0f} deg at the {GAP_MAX_M * 1e3:g} mm stroke (at most "
                f"{math.degrees(MAX_ARMATURE_ANGLE_RAD):.0f} deg: the lever is a small-angle relation)")
        c = self.clearance_m
        s = self.pole_shoe_m
        if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0):
            raise GeometryError(f"{self.name}.pole_shoe_m must be >= 0, got {s!r}")
        if self.window_width_m - 2 * s < 2 * c:
            raise GeometryError(f"{self.name}: the pole shoes close the window (window_width_m - 2 pole_shoe_m "
                                f"must be at least 2 clearance_m)")
        if self.coil_height_m + self.sense_height_m + 3 * c + (self.pole_shoe_height_m if s > 0 else 0.0) \
                >= self.leg_height_m:
            raise GeometryError(f"{self.name}: the coil side does not fit under the pole shoes (coil_height_m + "
                                "sense_height_m + 3 clearances + pole_shoe_m must be less than leg_height_m)")
        if self.window_width_m <= 2 * c:
            raise GeometryError(f"{self.name}: window_width_m leaves no room for the coil")
        if self.coil_height_m + self.sense_height_m + 3 * c >= self.leg_height_m:
            raise GeometryError(
                f"{self.name}: coil_height_m + sense_height_m + 3 clearances must be less than leg_height_m "
                "(the coil side does not fit in the window)"
            )

    @property
    def box_m(self) -> tuple[float, float, float, float]:
        """Bounding box (xmin, xmax, ymin, ymax) [m] of the device at the largest gap."""
        th = self.theta(GAP_MAX_M)
        ymin = -(self.leg_height_m + self.root_thickness_m + 3 * self.clearance_m
                 + self.sense_height_m + self.coil_height_m)
        ymax = self.armature_end_m * math.sin(th) + self.armature_thickness_m
        return (0.0, self.armature_end_m, ymin, ymax)


#: End-winding permeance coefficient (inductance per turn squared per metre of
#: end-turn length, in units of mu0); textbook values for the end connections
#: of concentrated coils lie between about 0.2 and 0.5.
END_WINDING_PERMEANCE = 0.3


def estimate_end_winding_inductance(geom: "MagnetGeometry") -> float:
    """End-winding leakage inductance [H] estimated from the coil geometry.

    The coil wound on the root has, at each end of the stack, an end
    connection bridging the window side and the back side: about a
    half-circle of diameter equal to the distance between the coil-side
    centres, so ``l_ew = pi * span`` for both ends together, and
    ``L_end = mu0 N^2 l_ew * END_WINDING_PERMEANCE``.
    """
    span = geom.root_thickness_m + 2 * (2 * geom.clearance_m + geom.sense_height_m) + geom.coil_height_m
    return MU0 * geom.turns ** 2 * math.pi * span * END_WINDING_PERMEANCE


def _calibrated(name: str) -> MagnetGeometry:
    g = MagnetGeometry(**DEFAULTS[name])
    return dataclasses.replace(g, end_winding_inductance_H=estimate_end_winding_inductance(g))


def default_opener() -> MagnetGeometry:
    """Calibrated default opener (see ``docs/calibration.md``), end winding estimated."""
    return _calibrated("opener")


def default_closer() -> MagnetGeometry:
    """Calibrated default closer (see ``docs/calibration.md``), end winding estimated."""
    return _calibrated("closer")


#: Default dimensions: the shared depth and armature plate, and per magnet the pole, window, root and
#: pole-shoe dimensions, from ``python pipeline.py calibrate --fit`` rounded to 0.01 mm (the table of
#: ``docs/calibration.md`` is evaluated on these rounded values); the pole-centre radius follows from the
#: fitted inner pole edge, the plate end from the outer pole edge + 3 mm.  The rest are physical defaults
#: of ``MagnetGeometry``.
_PLATE = dict(depth_m=0.14041, armature_thickness_m=10.91e-3, armature_end_m=45.32e-3)
DEFAULTS: dict[str, dict] = {
    "opener": dict(name="opener", resistance_ohm=RESISTANCE_OHM["opener"], lever_magnet_m=LEVER_MAGNET_M["opener"],
                   seat_residual_gap_m=SEAT_RESIDUAL_GAP_M["opener"], **_PLATE, pole_width_m=15.23e-3,
                   pole_center_radius_m=23.16e-3, window_width_m=6.00e-3, root_thickness_m=8.93e-3,
                   pole_shoe_m=0.93e-3, pole_shoe_height_m=1.24e-3),
    "closer": dict(name="closer", resistance_ohm=RESISTANCE_OHM["closer"], lever_magnet_m=LEVER_MAGNET_M["closer"],
                   seat_residual_gap_m=SEAT_RESIDUAL_GAP_M["closer"], **_PLATE, pole_width_m=8.82e-3,
                   pole_center_radius_m=24.765e-3, window_width_m=14.85e-3, root_thickness_m=7.54e-3,
                   pole_shoe_m=0.88e-3, pole_shoe_height_m=0.71e-3),
}


@dataclass(frozen=True)
class Actuator:
    """Both magnets and the mesh settings: the whole geometry input."""

    opener: MagnetGeometry = field(default_factory=default_opener)
    closer: MagnetGeometry = field(default_factory=default_closer)
    mesh: MeshSettings = field(default_factory=MeshSettings)

    def magnet(self, name: str) -> MagnetGeometry:
        """Return the geometry of ``"opener"`` or ``"closer"``."""
        if name == "opener":
            return self.opener
        if name == "closer":
            return self.closer
        raise GeometryError(f"unknown magnet {name!r}; expected 'opener' or 'closer'")

    def validate(self) -> None:
        """Validate both magnets and the mesh settings."""
        self.opener.validate()
        self.closer.validate()
        self.mesh.validate()


def _override(obj, table: dict, where: str):
    names = {f.name: f for f in fields(obj)}
    kw = {}
    for k, v in table.items():
        if k not in names:
            raise GeometryError(f"unknown config key {where}.{k}")
        cur = getattr(obj, k)
        if isinstance(cur, bool) or isinstance(v, bool):
            raise GeometryError(f"config key {where}.{k} has the wrong type")
        if isinstance(cur, int) and not isinstance(cur, bool):
            if not isinstance(v, int):
                raise GeometryError(f"config key {where}.{k} must be an integer, got {v!r}")
        elif isinstance(cur, float):
            if not isinstance(v, (int, float)):
                raise GeometryError(f"config key {where}.{k} must be a number, got {v!r}")
            v = float(v)
        elif isinstance(cur, str) and not isinstance(v, str):
            raise GeometryError(f"config key {where}.{k} must be a string, got {v!r}")
        kw[k] = v
    return dataclasses.replace(obj, **kw)


def actuator_from_dict(cfg: dict, base: Actuator | None = None) -> Actuator:
    """Build an :class:`Actuator` from a nested dict (tables ``opener``, ``closer``, ``mesh``).

    Unknown keys raise :class:`GeometryError`; the result is validated.
    """
    base = base or Actuator()
    unknown = set(cfg) - {"opener", "closer", "mesh"}
    if unknown:
        raise GeometryError(f"unknown config key {sorted(unknown)[0]!r} in geometry")
    act = Actuator(
        opener=_override(base.opener, cfg.get("opener", {}), "opener"),
        closer=_override(base.closer, cfg.get("closer", {}), "closer"),
        mesh=_override(base.mesh, cfg.get("mesh", {}), "mesh"),
    )
    if act.opener.name != "opener" or act.closer.name != "closer":
        raise GeometryError("the magnet 'name' keys cannot be changed")
    act.validate()
    return act


def as_dict(obj: object) -> dict:
    """Plain-dict form of a geometry dataclass (for JSON attributes and hashing)."""
    return dataclasses.asdict(obj)
