"""``pipeline.py static``: one nonlinear magnetostatic solve, printed as JSON or a line, optionally exported."""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

from fem.driver import materials_for, solve_point
from fem.export import export_problem
from lpm import strict_json

from .common import gap_m
from .config import Config, load_config
from .errors import UsageError
from .ranges import check

__all__ = ["register", "command", "solve_static"]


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


def command(args: argparse.Namespace) -> int:
    """Run ``static``; exit status 1 if Newton did not converge."""
    gap_m(args.gap_mm)
    check("--mmf-At", args.mmf_At)
    check("--mesh-scale", args.mesh_scale)
    if args.export and os.path.exists(args.export) and not os.path.isdir(args.export):
        raise UsageError(f"--export {args.export}: is a file; give a directory (it is created if missing)")
    cfg = load_config(args.config)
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


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``static`` subcommand."""
    s = sub.add_parser("static", help="one nonlinear magnetostatic solve")
    s.add_argument("--magnet", required=True, choices=["opener", "closer"])
    s.add_argument("--gap-mm", type=float, required=True, help="valve gap [mm], 0.02..8.00")
    s.add_argument("--mmf-At", type=float, required=True, help="ampere-turns N i [A]")
    s.add_argument("--config", help="TOML config file")
    s.add_argument("--boundary", choices=["kelvin", "dirichlet"])
    s.add_argument("--element-order", type=int, choices=[1, 2])
    s.add_argument("--mesh-scale", type=float, default=1.0, help="multiplies every element size")
    s.add_argument("--export", metavar="DIR", help="write mesh.msh, problem.json, solution.vtu, field.png")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=command)
