"""Command line of the hinged-actuator toolchain.

    python pipeline.py static --magnet opener --gap-mm 0.5 --mmf-At 1000 --json
    python pipeline.py calibrate [--write]
    python pipeline.py run [--out DIR]

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field

from fem.driver import SolverSettings, materials_for, solve_point
from fem.materials import MaterialError
from geometry import GAP_MAX_M, GAP_MIN_M, Actuator, GeometryError, actuator_from_dict

__all__ = ["Config", "load_config", "main"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


@dataclass(frozen=True)
class Config:
    """Everything a run depends on (loaded from TOML; every key has a default).

    Tables: ``[opener]``, ``[closer]`` (geometry, see ``geometry.MagnetGeometry``),
    ``[mesh]`` (``geometry.MeshSettings``), ``[solver]`` (``fem.driver.SolverSettings``)
    and the top-level key ``materials_dir``.
    """

    actuator: Actuator = field(default_factory=Actuator)
    solver: SolverSettings = field(default_factory=SolverSettings)
    materials_dir: str | None = None


def load_config(path: str | None) -> Config:
    """Read a TOML config; unknown keys and bad values raise :class:`UsageError`."""
    if path is None:
        return Config()
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except OSError as exc:
        raise UsageError(f"config {path}: cannot read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config {path}: not valid TOML ({exc})") from None
    allowed = {"opener", "closer", "mesh", "solver", "materials_dir"}
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise UsageError(f"config {path}: unknown key {unknown[0]!r}")
    try:
        act = actuator_from_dict({k: raw[k] for k in ("opener", "closer", "mesh") if k in raw})
    except GeometryError as exc:
        raise UsageError(f"config {path}: {exc}") from None
    solver = SolverSettings()
    s = raw.get("solver", {})
    names = {f.name for f in dataclasses.fields(SolverSettings)}
    for k in s:
        if k not in names:
            raise UsageError(f"config {path}: unknown key 'solver.{k}'")
    solver = dataclasses.replace(solver, **s)
    _check_solver(solver, f"config {path}")
    md = raw.get("materials_dir")
    if md is not None:
        md = os.path.join(os.path.dirname(os.path.abspath(path)), md)
    return Config(actuator=act, solver=solver, materials_dir=md)


def _check_solver(s: SolverSettings, where: str):
    if s.boundary not in ("kelvin", "dirichlet"):
        raise UsageError(f"{where}: solver.boundary must be 'kelvin' or 'dirichlet', got {s.boundary!r}")
    if s.element_order not in (1, 2):
        raise UsageError(f"{where}: solver.element_order must be 1 or 2, got {s.element_order!r}")
    if not (isinstance(s.tol, float) and 0 < s.tol < 1e-3):
        raise UsageError(f"{where}: solver.tol must be a float in (0, 1e-3)")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2
        raise UsageError(f"{self.prog}: {message}")


def _gap_m(gap_mm: float) -> float:
    if not (math.isfinite(gap_mm) and GAP_MIN_M * 1e3 - 1e-12 <= gap_mm <= GAP_MAX_M * 1e3 + 1e-12):
        raise UsageError(f"--gap-mm {gap_mm:g}: the valve gap must lie in [0.02, 8.00] mm")
    return gap_mm * 1e-3


def cmd_static(args) -> int:
    """One nonlinear static solve; prints JSON (or a short line) and optionally exports."""
    cfg = load_config(args.config)
    if not (math.isfinite(args.mmf_At) and args.mmf_At >= 0):
        raise UsageError(f"--mmf-At {args.mmf_At:g}: the MMF must be a non-negative number")
    gap = _gap_m(args.gap_mm)
    if args.mesh_scale <= 0 or not math.isfinite(args.mesh_scale):
        raise UsageError(f"--mesh-scale {args.mesh_scale:g}: must be positive")
    settings = cfg.solver
    if args.boundary:
        settings = dataclasses.replace(settings, boundary=args.boundary)
    if args.element_order:
        settings = dataclasses.replace(settings, element_order=args.element_order)
    geom = cfg.actuator.magnet(args.magnet)
    mesh = dataclasses.replace(cfg.actuator.mesh, scale=cfg.actuator.mesh.scale * args.mesh_scale)
    mats = materials_for(geom, cfg.materials_dir)
    t0 = time.perf_counter()
    res, sol, model = solve_point(geom, gap, args.mmf_At, mesh, settings, mats)
    out = dataclasses.asdict(res)
    out.update(magnet=args.magnet, nodes=model.md.nodes, elements=model.md.elements,
               boundary=settings.boundary, element_order=settings.element_order,
               end_winding_inductance_H=geom.end_winding_inductance_H, gap_layers=model.md.n_layers,
               wall_time_s=time.perf_counter() - t0)
    if args.export:
        from fem.export import export_problem

        export_problem(args.export, model, sol, geom, out)
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        print(f"{args.magnet} gap {args.gap_mm:g} mm, {args.mmf_At:g} A-turns: lambda {res.flux_linkage_Wb:.5f} Wb, "
              f"T {res.torque_Nm:.4f} N m (virtual work {res.torque_virtual_work_Nm:.4f}), "
              f"F_valve {res.force_valve_N:.1f} N, Newton {res.newton_iterations} it, "
              f"residual {res.residual:.1e}, converged {res.converged}")
    return 0 if res.converged else 1


def cmd_calibrate(args) -> int:
    """Evaluate (and with --fit, refit) the default geometry against SPEC §3's targets."""
    import calibrate as C

    cfg = load_config(args.config)
    rows = []
    for name in ("opener", "closer"):
        geom = cfg.actuator.magnet(name)
        if args.fit:
            geom, res = C.calibrate_magnet(geom, cfg.actuator.mesh, verbose=not args.json)
            print(f"# {name}: " + json.dumps({k: getattr(geom, k) for k in C.FITTED}), file=sys.stderr)
        rows += C.evaluate(geom, C.CALIBRATION_POINTS + C.INFORMATIONAL_POINTS, cfg.actuator.mesh,
                           dataclasses.replace(cfg.solver, virtual_work=False))
    cal = [r for r in rows if (r["magnet"], r["gap_mm"], r["current_A"]) in set(C.CALIBRATION_POINTS)]
    summary = {
        "max_abs_flux_error": max(abs(r["flux_error"]) for r in cal),
        "max_abs_force_error": max(abs(r["force_error"]) for r in cal),
        "flux_within_20pct": all(abs(r["flux_error"]) <= 0.20 for r in cal),
        "force_within_35pct": all(abs(r["force_error"]) <= 0.35 for r in cal),
    }
    if args.json:
        print(json.dumps({"points": rows, "summary": summary}, indent=1))
    else:
        print(C.report_rows(rows))
        print(json.dumps(summary))
    return 0


def cmd_run(args) -> int:
    """Main job on the default model: the stages that exist so far (see README)."""
    import calibrate as C
    from fem.export import plot_field

    cfg = load_config(args.config)
    os.makedirs(args.out, exist_ok=True)
    lines = ["# Hinged actuator: FEA of the default model", ""]
    t0 = time.perf_counter()
    rows = []
    for name in ("opener", "closer"):
        geom = cfg.actuator.magnet(name)
        rows += C.evaluate(geom, C.CALIBRATION_POINTS + C.INFORMATIONAL_POINTS, cfg.actuator.mesh,
                           cfg.solver)
        for gap_mm, mmf in ((0.5, 1000.0), (2.0, 1000.0)):
            res, sol, model = solve_point(geom, gap_mm * 1e-3, mmf, cfg.actuator.mesh, cfg.solver,
                                          materials_for(geom, cfg.materials_dir))
            fn = f"field_{name}_{gap_mm:.2f}mm_{mmf:g}At.png"
            plot_field(model, sol, os.path.join(args.out, fn))
            lines.append(f"![{name} {gap_mm} mm {mmf:g} At]({fn})")
    lines += ["", "## FEA vs published LPM (SPEC §3 calibration and informational points)", "",
              C.report_rows(rows), "", f"wall time {time.perf_counter() - t0:.1f} s"]
    tmp = os.path.join(args.out, ".report.md.tmp")
    with open(tmp, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    os.replace(tmp, os.path.join(args.out, "report.md"))
    print(f"wrote {os.path.join(args.out, 'report.md')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argparse tree of all subcommands."""
    p = _Parser(prog="pipeline.py", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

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
    s.set_defaults(func=cmd_static)

    c = sub.add_parser("calibrate", help="default geometry vs the published LPM (SPEC §3)")
    c.add_argument("--config")
    c.add_argument("--fit", action="store_true", help="refit depth, pole width and pole radius per magnet")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_calibrate)

    r = sub.add_parser("run", help="main job on the default model")
    r.add_argument("--config")
    r.add_argument("--out", default="out")
    r.set_defaults(func=cmd_run)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, GeometryError, MaterialError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
