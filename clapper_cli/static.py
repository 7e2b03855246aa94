"""``pipeline.py static``: one nonlinear magnetostatic solve, printed as JSON or a line, optionally exported."""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

from fem.axisym import (
    armature_flux,
    build_axisym_model,
    flux_linkage,
    maxwell_force_z,
    solve_axisym,
    virtual_work_force_z,
)
from fem.axisym_export import export_axisym_problem
from fem.driver import materials_for, solve_point
from fem.export import export_problem
from fem.materials import STEEL_9SMNPB28
from geometry import GeometryError
from geometry.plunger import ARMATURE, STATOR, PlungerGeometry
from lpm import strict_json

from .common import gap_m, refuse_hinged_options
from .config import Config, family_geometry, load_config
from .errors import UsageError
from .ranges import check

__all__ = ["command", "solve_static", "solve_plunger_static"]


def solve_static(cfg: Config, magnet: str, gap_mm: float, mmf_At: float, *, mesh_scale: float = 1.0,
                 boundary: str | None = None, element_order: int | None = None, export: str | None = None) -> dict:
    """Solve one point of ``magnet`` and return its JSON summary (exporting the problem to ``export``)."""
    settings = cfg.solver
    if boundary:
        settings = dataclasses.replace(settings, boundary=boundary)
    if element_order:
        settings = dataclasses.replace(settings, element_order=element_order)
    geom = cfg.actuator.magnet(magnet)
    mesh = dataclasses.replace(cfg.actuator.mesh, scale=cfg.actuator.mesh.scale * mesh_scale)
    mats = materials_for(geom, cfg.materials_dir)
    t0 = time.perf_counter()
    res, sol, model = solve_point(geom, gap_mm * 1e-3, mmf_At, mesh, settings, mats)
    out = dataclasses.asdict(res)
    out.update(magnet=magnet, nodes=model.md.nodes, elements=model.md.elements,
               boundary=settings.boundary, element_order=settings.element_order,
               end_winding_inductance_H=geom.end_winding_inductance_H, gap_layers=model.md.n_layers,
               wall_time_s=time.perf_counter() - t0)
    if export:
        export_problem(export, model, sol, geom, out)
    return out


def solve_plunger_static(gap_mm: float, current_A: float, *, order: int = 2, mesh_scale: float = 1.0,
                         export: str | None = None, geom: PlungerGeometry | None = None) -> dict:
    """Solve the plunger at ``gap_mm`` and ``current_A``; return the JSON summary (exporting it to ``export``)."""
    t0 = time.perf_counter()
    geom = geom or PlungerGeometry()
    mesh = geom.mesh(gap_mm * 1e-3, size_scale=mesh_scale)
    model = build_axisym_model(mesh, {STATOR: STEEL_9SMNPB28, ARMATURE: STEEL_9SMNPB28}, order)
    sol = solve_axisym(model, current_A)
    lam = flux_linkage(model, sol)
    out = {"actuator": geom.name, "gap_m": gap_mm * 1e-3, "current_A": current_A, "flux_linkage_Wb": lam,
           "inductance_H": lam / current_A if current_A else None, "armature_flux_Wb": armature_flux(model, sol),
           "force_N": maxwell_force_z(model, sol), "force_virtual_work_N": virtual_work_force_z(model, sol),
           "newton_iterations": sol.iterations, "residual": sol.residual, "converged": True,
           "element_order": order, "nodes": int(mesh.p.shape[1]), "elements": int(mesh.t.shape[1]),
           "wall_time_s": time.perf_counter() - t0}
    if export:
        export_axisym_problem(export, model, sol, out)
    return out


def _plunger(args: argparse.Namespace, geom: PlungerGeometry) -> int:
    refuse_hinged_options(args, "static", "magnet", "mmf_At", "boundary", family=geom.name)
    if args.current_A is None:
        raise UsageError("static --actuator plunger: give --current-A")
    if not (0.0 < args.current_A <= 20.0):
        raise UsageError(f"--current-A {args.current_A:g}: the plunger's coil takes (0, 20] A")
    check("--mesh-scale", args.mesh_scale)
    if args.export and os.path.exists(args.export) and not os.path.isdir(args.export):
        raise UsageError(f"--export {args.export}: is a file; give a directory (it is created if missing)")
    try:
        out = solve_plunger_static(args.gap_mm, args.current_A, order=args.element_order or 2,
                                   mesh_scale=args.mesh_scale, export=args.export, geom=geom)
    except GeometryError as exc:
        raise UsageError(f"--gap-mm {args.gap_mm:g}: {exc}") from None
    if args.json:
        print(strict_json.dumps(out, indent=1))
    else:
        print(f"{geom.name} gap {args.gap_mm:g} mm, {args.current_A:g} A: lambda {out['flux_linkage_Wb']:.5f} Wb, L "
              f"{out['inductance_H']:.5f} H, armature flux {out['armature_flux_Wb']:.4e} Wb, F {out['force_N']:.3f} N "
              f"(virtual work {out['force_virtual_work_N']:.3f}), Newton {out['newton_iterations']} it")
    return 0


def command(args: argparse.Namespace) -> int:
    """Run ``static``; exit status 1 if Newton did not converge."""
    cfg = load_config(args.config)
    geom = family_geometry(args, cfg)
    if geom is not None:
        return _plunger(args, geom)
    if args.magnet is None or args.mmf_At is None:
        raise UsageError("static: give --magnet and --mmf-At (or --actuator plunger with --current-A)")
    if args.current_A is not None:
        raise UsageError("static: --current-A belongs to --actuator plunger (the hinged magnets take --mmf-At)")
    gap_m(args.gap_mm)
    check("--mmf-At", args.mmf_At)
    check("--mesh-scale", args.mesh_scale)
    if args.export and os.path.exists(args.export) and not os.path.isdir(args.export):
        raise UsageError(f"--export {args.export}: is a file; give a directory (it is created if missing)")
    out = solve_static(cfg, args.magnet, args.gap_mm, args.mmf_At, mesh_scale=args.mesh_scale, boundary=args.boundary,
                       element_order=args.element_order, export=args.export)
    if args.json:
        print(strict_json.dumps(out, indent=1))
    else:
        print(f"{args.magnet} gap {args.gap_mm:g} mm, {args.mmf_At:g} A-turns: lambda {out['flux_linkage_Wb']:.5f} "
              f"Wb, T {out['torque_Nm']:.4f} N m (virtual work {out['torque_virtual_work_Nm']:.4f}), "
              f"F_valve {out['force_valve_N']:.1f} N, Newton {out['newton_iterations']} it, "
              f"residual {out['residual']:.1e}, converged {out['converged']}")
    return 0 if out["converged"] else 1
