"""The command line's own errors: a user error (one line on stderr, exit 2) and an interrupted sweep."""

from __future__ import annotations

import os

__all__ = ["UsageError", "Interrupted"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


class Interrupted(Exception):
    """Ctrl-C during a sweep; the finished points are kept in the cache."""

    def __init__(self, cache: str):
        n = sum(len(fs) for _, _, fs in os.walk(cache)) if os.path.isdir(cache) else 0
        super().__init__(f"interrupted; {n} finished points are kept in {cache}; run the same command to resume")
