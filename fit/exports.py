"""The identified magnets in the layouts other tools read: Simscape's FEM-parameterised actuator, Modelica tables.

* :func:`simscape_arrays`: per magnet the variables of Simscape Electrical's *FEM-Parameterized Linear Actuator*
  block: the current vector ``i_A`` (from 0), the stroke vector ``x_m`` (the valve gap), the flux linkage
  matrix ``Phi_Wb(i, x)``, its partial derivatives and the force matrix ``F_N(i, x)``.  Conventions: x is the
  magnet's gap at the valve (0 seated), the force is valve-equivalent (the coenergy's derivative with respect
  to that gap, docs/theory.md §3) and tabulated **negative**, because it pulls the gap shut (the block's
  convention for a solenoid); the flux linkage is the coil's, end-winding leakage included.
* :func:`modelica_package`: a Modelica package ``ClapperValve``: per magnet a record of the selected LPM form's
  parameters and the coil, and ``CombiTable2Ds`` blocks on the tables lambda(gap, i), F(gap, i) and
  i(gap, lambda), read from text files in the package's ``Resources/Data`` (the Modelica Standard Library's
  table-file format).

Both take the values the identification produced; writing them is the caller's (the command line's) job.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .lookup import LookupTables
from .model import IdentifiedModel

__all__ = ["simscape_arrays", "modelica_package", "modelica_table_text", "SIMSCAPE_NOTE"]

#: How the block is set up with the arrays (also in docs/export.md).
SIMSCAPE_NOTE = (
    "FEM-Parameterized Linear Actuator: Current vector, i = i_A; Stroke vector, x = x_m; Flux linkage matrix, "
    "Phi(i,x) = Phi_Wb (or the partial derivatives dPhidx_Wb_per_m and dPhidi_Wb_per_A); Force matrix, "
    "F(i,x) = F_N; Winding resistance = R_ohm; currents positive only (the block mirrors them). x is the valve "
    "gap (0 seated), F the valve-equivalent force, negative: it closes the gap.")


def simscape_arrays(lt: LookupTables, resistance_ohm: float) -> dict:
    """Return the block's variables of one magnet (see the module docstring); rows: current, columns: gap."""
    x = np.asarray(lt.gap, float)
    i = np.asarray(lt.cur, float)
    lam = np.asarray(lt.lam, float).T  # (i, x)
    return {"x_m": x, "i_A": i, "Phi_Wb": lam, "F_N": -np.asarray(lt.force, float).T,
            "dPhidx_Wb_per_m": np.gradient(lam, x, axis=1), "dPhidi_Wb_per_A": np.gradient(lam, i, axis=0),
            "R_ohm": float(resistance_ohm), "magnet": lt.magnet, "source": lt.source, "conventions": SIMSCAPE_NOTE}


def modelica_table_text(tables: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> str:
    """Return a Modelica table file (``#1`` format) of ``name -> (axis0, axis1, values)`` for ``CombiTable2Ds``.

    Each matrix has its first row the second axis and its first column the first axis (element [1,1] unused).
    """
    out = ["#1"]
    for name, (a0, a1, v) in tables.items():
        m = np.zeros((a0.size + 1, a1.size + 1))
        m[0, 1:], m[1:, 0], m[1:, 1:] = a1, a0, v
        out.append(f"double {name}({m.shape[0]},{m.shape[1]})")
        out += [" ".join(f"{val:.17g}" for val in row) for row in m]
    return "\n".join(out) + "\n"


def _unit(name: str) -> str:
    for suffix, unit in (("_A_per_Wb", "A/Wb"), ("_m_per_A", "m/A"), ("_per_A", "1/A"), ("_Wb", "Wb"), ("_H", "H"),
                         ("_ohm", "Ohm"), ("_m", "m"), ("_A", "A")):
        if name.endswith(suffix):
            return unit
    return "1"


def _record(magnet: str, params, resistance_ohm: float, end_winding_H: float, eddy_ohm: float) -> list[str]:
    form = type(params).__name__
    lines = [f'  record {magnet.capitalize()}LPM "The {magnet}\'s identified {form} and its coil"']
    for f in dataclasses.fields(params):
        lines.append(f'    parameter Real {f.name}(unit="{_unit(f.name)}") = {float(getattr(params, f.name))!r};')
    lines += [f'    parameter Real R_ohm(unit="Ohm") = {float(resistance_ohm)!r} "coil resistance";',
              f'    parameter Real end_winding_H(unit="H") = {float(end_winding_H)!r} "end-winding leakage";',
              f'    parameter Real eddy_R_ohm(unit="Ohm") = {float(eddy_ohm)!r} "eddy branch (0: none)";',
              f"  end {magnet.capitalize()}LPM;", ""]
    return lines


def _tables_block(magnet: str) -> list[str]:
    res = f'Modelica.Utilities.Files.loadResource("modelica://ClapperValve/Resources/Data/{magnet}.txt")'
    name = magnet.capitalize()
    lines = [f'  block {name}Tables "The {magnet}\'s FEA tables: lambda(gap, i), F(gap, i), i(gap, lambda)"',
             '    extends Modelica.Blocks.Icons.Block;',
             '    Modelica.Blocks.Interfaces.RealInput gap(unit="m") "valve gap, 0 seated";',
             '    Modelica.Blocks.Interfaces.RealInput i(unit="A") "magnetising current";',
             '    Modelica.Blocks.Interfaces.RealInput lambda(unit="Wb") "flux linkage";',
             '    Modelica.Blocks.Interfaces.RealOutput lambda_of_i(unit="Wb") "lambda(gap, i)";',
             '    Modelica.Blocks.Interfaces.RealOutput F(unit="N") "valve-equivalent pull F(gap, i), closing the '
             'gap";',
             '    Modelica.Blocks.Interfaces.RealOutput i_of_lambda(unit="A") "i(gap, lambda)";']
    for block, table in (("fluxTable", "flux_linkage"), ("forceTable", "force_valve"), ("currentTable", "current")):
        lines.append(f"    Modelica.Blocks.Tables.CombiTable2Ds {block}(tableOnFile=true, tableName=\"{table}\", "
                     f"fileName={res}, smoothness=Modelica.Blocks.Types.Smoothness.LinearSegments, "
                     "extrapolation=Modelica.Blocks.Types.Extrapolation.HoldLastPoint);")
    lines += ["  equation",
              "    connect(gap, fluxTable.u1);", "    connect(i, fluxTable.u2);",
              "    connect(fluxTable.y, lambda_of_i);",
              "    connect(gap, forceTable.u1);", "    connect(i, forceTable.u2);", "    connect(forceTable.y, F);",
              "    connect(gap, currentTable.u1);", "    connect(lambda, currentTable.u2);",
              "    connect(currentTable.y, i_of_lambda);", f"  end {name}Tables;", ""]
    return lines


def modelica_package(model: IdentifiedModel, version: str = "") -> dict[str, str]:
    """Return the files of the Modelica package ``ClapperValve`` (relative path -> text)."""
    files = {}
    body = ['within ;', 'package ClapperValve "The identified clapper-valve actuator (generated by clapper-valve'
            f'{" " + version if version else ""})"', ""]
    for m in ("opener", "closer"):
        mm = model.magnet(m)
        eddy = float((model.eddy_R_ohm or {}).get(m) or 0.0)
        body += _record(m, mm.params, mm.resistance_ohm, mm.end_winding_H, eddy)
        body += _tables_block(m)
        lt = mm.lookup
        files[f"ClapperValve/Resources/Data/{m}.txt"] = modelica_table_text({
            "flux_linkage": (lt.gap, lt.cur, lt.lam), "force_valve": (lt.gap, lt.cur, lt.force),
            "current": (lt.gap, lt.lam_grid, lt.current)})
    body += ['  annotation(uses(Modelica(version="4.0.0")), Documentation(info="<html><p>Per magnet: the selected '
             'lumped-parameter model as a record, and the FEA tables as CombiTable2Ds blocks (gap in m at the '
             'valve, 0 seated; currents in A; valve-equivalent forces in N, positive pulling the gap shut).'
             '</p></html>"));', "end ClapperValve;"]
    files["ClapperValve/package.mo"] = "\n".join(body) + "\n"
    return files
