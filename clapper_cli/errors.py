"""The command line's user error: reported as one line on stderr, exit status 2."""

from __future__ import annotations

__all__ = ["UsageError"]


class UsageError(Exception):
    """Bad input from the user: reported as one line, exit status 2."""
