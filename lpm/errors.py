"""The one base of the errors a user's input causes below the command line (a geometry, a material file).

The command line reports any of them as one line and exit status 2 (``clapper_cli.main``) without importing
the modules that raise them.
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """An input the model cannot use (a geometry that cannot be built, a B-H file that cannot be read)."""
