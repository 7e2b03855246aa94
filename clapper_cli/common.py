"""Helpers every command shares: argument checks, output directories, the JSON/text tail."""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import tempfile

from fem.grids import MMF_MAX_AT
from fem.io import TableError, read_tables
from lpm import strict_json
from lpm.atomic import remove_stale_temporaries

from .errors import UsageError
from .ranges import RANGES, check

__all__ = ["stderr_line", "refuse_hinged_options", "refuse_plunger_options", "emit", "gap_m", "writable_dir",
           "connect", "parse_points", "read_table"]


def stderr_line(text: str) -> None:
    """Print one progress line on stderr at once (stdout keeps the command's result)."""
    print(text, file=sys.stderr, flush=True)


def refuse_hinged_options(args: argparse.Namespace, command: str, *dests: str, family: str = "plunger") -> None:
    """One line and exit 2 if any option ``dests`` (argparse names) was given to ``command --actuator family``."""
    _refuse_family_options(args, command, family, "hinged", dests)


def refuse_plunger_options(args: argparse.Namespace, command: str, *dests: str) -> None:
    """One line and exit 2 if any plunger-only option ``dests`` was given to ``command`` of the hinged actuator."""
    _refuse_family_options(args, command, "hinged", "plunger", dests)


def _refuse_family_options(args, command: str, family: str, owner: str, dests) -> None:
    given = ["--" + d.replace("_", "-") for d in dests if getattr(args, d) not in (None, False)]
    if given:
        raise UsageError(f"{command} --actuator {family}: {', '.join(given)} belongs to the {owner} actuator")


def emit(summary: dict, as_json: bool) -> bool:
    """Print ``summary`` as JSON with ``--json``; True when the command should print its own text lines."""
    if as_json:
        print(strict_json.dumps(summary, indent=1, default=float))
        return False
    return True


def gap_m(gap_mm: float, flag: str = "--gap-mm") -> float:
    """Check a valve gap [mm] against the model's range; return it in metres."""
    lo, hi = RANGES["--gap-mm"][:2]
    if not (math.isfinite(gap_mm) and lo - 1e-12 <= gap_mm <= hi + 1e-12):
        raise UsageError(f"{flag} {gap_mm:g}: the valve gap must lie in [{lo:.2f}, {hi:.2f}] mm")
    return gap_mm * 1e-3


def writable_dir(path: str, flag: str = "--out") -> str:
    """Create ``path`` if needed, check that files can be written there, and sweep away stale temporaries.

    The temporaries are those a killed writer left (``lpm.atomic.remove_stale_temporaries``).
    """
    try:
        os.makedirs(path, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".probe-", dir=path)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise UsageError(f"{flag} {path}: cannot write there ({exc.strerror or exc})") from None
    remove_stale_temporaries(path)
    return path


def connect(address: str, timeout_s: float = 10.0, verbose: bool = False):
    """Connect a dask.distributed Client to ``address`` with at least one worker (else a one-line UsageError).

    Distributed's own log lines (a lost scheduler's reconnection attempts, warnings) stay off the terminal
    unless ``verbose``: the command reports what matters in one line.
    """
    check("--connect-timeout-s", timeout_s)
    try:
        from dask.distributed import Client
    except ImportError:
        raise UsageError(f"--scheduler {address}: needs Dask distributed (pip install 'clapper-valve[cluster]')") \
            from None
    if not verbose:  # distributed configures its own loggers (distributed.client, ...) with levels of their own
        for name in ["distributed", *(n for n in logging.root.manager.loggerDict if n.startswith("distributed."))]:
            logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, ValueError, TypeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UsageError(f"--scheduler {address}: cannot connect ({msg})") from None
    try:  # a scheduler without workers accepts the tasks and never runs them
        client.wait_for_workers(1, timeout=timeout_s)
    except (TimeoutError, OSError) as exc:
        client.close()
        raise UsageError(f"--scheduler {address}: no worker joined within --connect-timeout-s {timeout_s:g} s "
                         f"({type(exc).__name__})") from None
    return client


def parse_points(text: str) -> list[tuple[float, float]]:
    """``GAP_MM:MMF_AT[,GAP_MM:MMF_AT...]`` as a list of (gap_mm, mmf_At)."""
    pts = []
    for item in filter(None, (s.strip() for s in text.split(","))):
        try:
            g, m = (float(x) for x in item.split(":"))
        except ValueError:
            raise UsageError(f"--field-points {text!r}: expected GAP_MM:MMF_AT[,GAP_MM:MMF_AT...]") from None
        gap_m(g, "--field-points")
        if not (math.isfinite(m) and 0 < m <= MMF_MAX_AT):
            raise UsageError(f"--field-points {item!r}: the MMF must lie in (0, {MMF_MAX_AT:g}] A-turns")
        pts.append((g, m))
    return pts


def read_table(directory: str, magnet: str, flag: str = "--tables"):
    """Read the FEA table ``fea_<magnet>.nc`` of ``directory`` (a Dataset), or raise a one-line UsageError."""
    path = os.path.join(directory, f"fea_{magnet}.nc")
    if not os.path.exists(path):
        raise UsageError(f"{flag} {directory}: no fea_{magnet}.nc there (run 'python pipeline.py tables' first)")
    try:
        return read_tables(path, magnet)
    except TableError as exc:
        raise UsageError(str(exc)) from None
