"""The command line's own errors: a user error (one line on stderr, exit 2) and an interrupted sweep."""

from __future__ import annotations

import os

__all__ = ["UsageError", "Interrupted", "Stopped"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""


class Interrupted(Exception):
    """Ctrl-C during a sweep; the finished points are kept in the cache."""

    def __init__(self, cache: str):
        super().__init__(f"interrupted; {_kept(cache)} finished points are kept in {cache}; run the same command to "
                         "resume")


def _kept(cache: str) -> int:
    return sum(len(fs) for _, _, fs in os.walk(cache)) if os.path.isdir(cache) else 0


class Stopped(Exception):
    """A sweep that cannot go on (its Dask scheduler went away): one line, exit 1; the finished points are kept."""

    def __init__(self, reason: str, cache: str):
        super().__init__(f"{reason}; {_kept(cache)} finished points are kept in {cache}; run the same command to "
                         "resume (on a live --scheduler, or without it on local workers)")
