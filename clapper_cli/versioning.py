"""The tool's version string (``--version``, the report's provenance)."""

from __future__ import annotations

import os
import subprocess

__all__ = ["version"]


def version() -> str:
    """Return the tool's version, and the git commit of the source tree when it is a checkout."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        v = dist_version("clapper-valve")
    except PackageNotFoundError:  # run from a source tree that was never installed
        v = "unknown"
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "--short=12", "HEAD"], capture_output=True,
                                text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", ""
    return f"clapper-valve {v}" + (f" (git {commit}{'+local changes' if dirty else ''})" if commit else "")
