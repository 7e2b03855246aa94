"""The stage cache of ``pipeline.py run``: one record per stage in ``OUT/.stages.json``."""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable

from lpm import strict_json
from lpm.atomic import write_text_atomic
from lpm.textfiles import read_text

__all__ = ["Stages", "stage_hash", "file_digest"]


def stage_hash(*parts) -> str:
    """Hash (16 hex digits) of a stage's inputs (any JSON-able values)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()[:16]


def file_digest(path: str) -> str:
    """Hash (16 hex digits) of a file's content."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def _is_record(rec) -> bool:
    """Whether ``rec`` has the shape of a stage record (inputs hash, a list of output paths)."""
    return (isinstance(rec, dict) and isinstance(rec.get("inputs"), str) and isinstance(rec.get("outputs"), list)
            and all(isinstance(p, str) for p in rec["outputs"]))


class Stages:
    """Stage records in ``OUT/.stages.json``: inputs hash, outputs, info, wall time.

    A stage whose inputs hash is unchanged and whose outputs all exist is not run again.
    """

    def __init__(self, out: str, log: Callable[[str], None] | None = None, plan: tuple[str, ...] = (),
                 about: dict[str, str] | None = None):
        """Read the records of ``out``.

        ``log``: where a line goes when a stage starts and ends; ``plan``: the stages in order, to number them;
        ``about``: what each does, said when it starts.
        """
        self.log, self.plan, self.about = log, plan, about or {}
        self.path = os.path.join(out, ".stages.json")
        try:
            done = json.loads(read_text(self.path, "stage record"))
        except (OSError, ValueError):
            done = {}
        # a record of another shape (a foreign or damaged file) is dropped: that stage runs again
        self.done = {k: v for k, v in done.items() if _is_record(v)} if isinstance(done, dict) else {}
        self.ran: dict[str, str] = {}

    def is_current(self, name: str, inputs: str) -> bool:
        """Whether stage ``name`` last ran on ``inputs`` and its outputs all exist."""
        rec = self.done.get(name)
        return bool(rec and rec["inputs"] == inputs and all(os.path.exists(p) for p in rec["outputs"]))

    def run(self, name: str, inputs: str, compute: Callable[[], dict], load: Callable[[], dict] | None = None):
        """Return (record, value) of stage ``name``.

        ``compute()`` -> (outputs, info, value) unless the stage is current, in which case the value is
        ``load()`` (or None) and the record the stored one.
        """
        step = f"[{self.plan.index(name) + 1}/{len(self.plan)}] " if name in self.plan else ""
        if self.is_current(name, inputs):
            try:  # the readers check what they read back: a damaged or foreign output is made again
                value = load() if load else None
            except (OSError, ValueError) as exc:
                print(f"warning: {step}{name}: {exc}; running the stage again", file=sys.stderr, flush=True)
            else:
                self.ran[name] = "cached"
                if self.log:
                    self.log(f"{step}{name}: up to date, reused")
                return self.done[name], value
        if self.log:
            self.log(f"{step}{name}: {self.about[name]} ..." if name in self.about else f"{step}{name} ...")
        t0 = time.perf_counter()
        outputs, info, value = compute()
        took = waited = time.perf_counter() - t0
        if isinstance(info, dict) and isinstance(info.get("wall_time_s"), (int, float)):
            took = max(took, info["wall_time_s"])  # computed ahead in a worker (run's parallel simulations)
        if self.log:
            ahead = f", in a worker while the stages before ran (waited {waited:.1f} s)" if took > waited + 0.5 else ""
            self.log(f"{step}{name}: done in {took:.1f} s{ahead}")
        rec = {"inputs": inputs, "outputs": outputs, "info": info, "wall_time_s": round(took, 2)}
        self.done[name] = rec
        self.ran[name] = "ran"
        write_text_atomic(self.path, strict_json.dumps(self.done, indent=1, default=float))
        return rec, value
