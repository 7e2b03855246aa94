"""``pipeline.py export``: the identified actuator for other tools: FMU, Simscape, Modelica, python-control.

Every file is written atomically (a temporary beside it, renamed when complete), so a failed or interrupted
export leaves no half-written FMU, ``.mat`` or package.  With the checks on (default), two closed-loop cycles
(1 and 5 bar) are recorded with the project's controller and replayed open loop through the FMU (fmpy), the
python-control system and the project's plant; the figures go into ``export.json``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile

import numpy as np

from clapper_control.fmu import CompilerError, fmu_bytes
from clapper_control.replay import (
    agreement,
    held_inputs,
    plant_model,
    record_strokes,
    replay_fmu,
    replay_iosystem,
    replay_plant,
)
from fit.exports import SIMSCAPE_NOTE, modelica_package, simscape_arrays
from fit.io import ModelError, load_model
from fit.model import IdentifiedModel
from lpm import strict_json
from lpm.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from lpm.published import CONTROL_PERIOD_S, MAGNETS

from .common import emit, writable_dir
from .errors import UsageError
from .versioning import version

__all__ = ["command", "export_stage", "FORMATS"]

FORMATS = ("fmu", "simscape", "modelica", "python_control")
FMU_NAME = "clapper_plant.fmu"

EXAMPLE = '''"""One opening of the exported plant with python-control (needs: pip install 'clapper-valve[export]').

Run: python python_control_example.py MODEL_DIR   (the directory `fit` and `transient` wrote)
"""
import sys

import control
import numpy as np

from clapper_control.iosystem import initial_state, plant_iosystem
from clapper_control.replay import plant_model
from fit.io import load_model

plant = plant_model(load_model(sys.argv[1] if len(sys.argv) > 1 else {model!r}))
system = plant_iosystem(plant)  # discrete time at the 20 us control period: the project's own plant step
t = np.arange(400) * system.dt
u = np.vstack([np.where(t < 3e-3, 42.0, 0.0), np.zeros_like(t), np.zeros_like(t)])  # opener at 42 V for 3 ms
res = control.input_output_response(system, t, u, initial_state(plant))
print(f"valve position after {{t[-1] * 1e3:.1f}} ms: {{res.outputs[0][-1] * 1e3:+.2f}} mm (+4 mm: open)")
'''


def _have(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


def _checks(model: IdentifiedModel, fmu_path: str | None, every: int) -> dict:
    """Replay two recorded cycles through the FMU and the python-control system against the project's plant."""
    pm = plant_model(model)
    rec = record_strokes(model)
    dt = rec["dt"]
    a, ia = replay_plant(pm, rec["u"], rec["s0"], dt)
    out = {"recorded": {"evo_bar": rec["evo_bar"], "control_periods": int(rec["u"].shape[1]),
                        "replay_vs_closed_loop": {
                            "x_max_difference_over_range": float(np.max(np.abs(rec["x"] - a[0])) / np.ptp(rec["x"])),
                            "note": "the closed loop's blowdown varies inside each period; the replay holds the "
                                    "period's gas force"}}}
    if fmu_path is not None and _have("fmpy"):
        from fmpy.validation import validate_fmu

        out["fmpy_validate_fmu"] = validate_fmu(fmu_path)
        b, ib = replay_fmu(fmu_path, rec["u"], rec["s0"], dt)
        out["fmu_vs_plant"] = agreement(a, b, ia, ib)
        held = held_inputs(rec["u"], every)
        ah, iah = replay_plant(pm, held, rec["s0"], dt)
        bh, ibh = replay_fmu(fmu_path, held, rec["s0"], dt, every)
        out["fmu_vs_plant_at_communication_step"] = {"communication_step_s": every * dt,
                                                     **agreement(ah[:, every - 1::every], bh, iah, ibh)}
    elif fmu_path is not None:
        out["fmpy_validate_fmu"] = "not checked: fmpy is not installed (pip install 'clapper-valve[export]')"
    if _have("control"):
        out["python_control_vs_plant"] = agreement(a, replay_iosystem(pm, rec["u"], rec["s0"], dt), ia, ia)
    return out


def _write_modelica(model: IdentifiedModel, out: str) -> list[str]:
    files = modelica_package(model, version())
    final = os.path.join(out, "ClapperValve")
    tmp = tempfile.mkdtemp(prefix=f".tmp-{os.getpid()}-", dir=out)
    try:
        for rel, text in files.items():
            path = os.path.join(tmp, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
        if os.path.isdir(final):
            shutil.rmtree(final)
        os.replace(os.path.join(tmp, "ClapperValve"), final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return [os.path.join(out, rel) for rel in files]


def _write_simscape(model: IdentifiedModel, out: str, magnets) -> list[str]:
    from scipy.io import savemat

    paths = []
    for m in magnets:
        mm = model.magnet(m)
        path = os.path.join(out, f"simscape_{m}.mat")
        with atomic_path(path) as tmp:
            savemat(tmp, simscape_arrays(mm.lookup, mm.resistance_ohm), do_compression=True)
        paths.append(path)
    return paths


def export_stage(model: IdentifiedModel, out: str, formats=FORMATS, *, magnets=MAGNETS, every: int = 1,
                 check: bool = True, cc: str | None = None) -> dict:
    """Write the chosen ``formats`` of ``model`` into ``out``; returns the summary (files, facts, checks)."""
    summary = {"model_dir": model.source, "tool": version(), "files": {}, "communication_step_s": every *
               CONTROL_PERIOD_S}
    fmu_path = None
    if "fmu" in formats:
        data, info = fmu_bytes(plant_model(model), CONTROL_PERIOD_S, f"clapper-valve plant identified in "
                               f"{os.path.basename(os.path.abspath(model.source))}", cc, every * CONTROL_PERIOD_S)
        fmu_path = os.path.join(out, FMU_NAME)
        write_bytes_atomic(fmu_path, data)
        summary["files"]["fmu"] = fmu_path
        summary["fmu"] = {**info, "fmu_bytes": len(data), "internal_step_s": CONTROL_PERIOD_S}
    if "simscape" in formats:
        summary["files"]["simscape"] = _write_simscape(model, out, magnets)
        summary["simscape_conventions"] = SIMSCAPE_NOTE
    if "modelica" in formats:
        summary["files"]["modelica"] = _write_modelica(model, out)
        summary["modelica_checked"] = "syntax only (tests/test_export.py parses it with modparc); OpenModelica " \
                                      "was not available on the machine that built this tool"
    if "python_control" in formats:
        path = os.path.join(out, "python_control_example.py")
        write_text_atomic(path, EXAMPLE.format(model=os.path.abspath(model.source)))
        summary["files"]["python_control"] = path
    if check and ("fmu" in formats or "python_control" in formats):
        summary["checks"] = _checks(model, fmu_path, every)
    write_text_atomic(os.path.join(out, "export.json"), strict_json.dumps(summary, indent=1))
    summary["files"]["summary"] = os.path.join(out, "export.json")
    return summary


def _formats(args) -> tuple:
    chosen = tuple(f for f in FORMATS if getattr(args, f))
    chosen = chosen or FORMATS
    if "python_control" in chosen and not _have("control"):
        if args.python_control:
            raise UsageError("--python-control: python-control is not installed (pip install 'clapper-valve[export]')")
        chosen = tuple(f for f in chosen if f != "python_control")
    return chosen


def command(args: argparse.Namespace) -> int:
    """Run ``export``."""
    formats = _formats(args)
    us = args.communication_step_us
    every = us / (CONTROL_PERIOD_S * 1e6)
    if not (np.isfinite(every) and every >= 1 and abs(every - round(every)) < 1e-9):
        raise UsageError(f"--communication-step-us {us:g}: must be a whole multiple of the plant's internal step "
                         f"({CONTROL_PERIOD_S * 1e6:g} us)")
    try:
        model = load_model(args.model)
    except ModelError as exc:
        raise UsageError(f"--model {exc}") from None
    out = writable_dir(args.out or os.path.join(args.model, "export"))
    magnets = MAGNETS if args.magnet == "both" else (args.magnet,)
    try:
        summary = export_stage(model, out, formats, magnets=magnets, every=int(round(every)), check=not args.no_check)
    except CompilerError as exc:
        raise UsageError(f"--fmu: {exc}; export the other formats with --simscape --modelica") from None
    if emit(summary, args.json):
        for kind, path in summary["files"].items():
            print(f"{kind}: {', '.join(path) if isinstance(path, list) else path}")
        c = summary.get("checks", {})
        if "fmu_vs_plant" in c:
            worst = max(c["fmu_vs_plant"]["max_difference_over_range"].values())
            print(f"FMU replay of 2 recorded cycles: largest difference {worst:.1e} of range; fmpy validation: "
                  f"{'passed' if c['fmpy_validate_fmu'] == [] else c['fmpy_validate_fmu']}")
    return 0
