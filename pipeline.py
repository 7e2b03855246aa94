"""Command line of the hinged-actuator toolchain (the entry point; the commands live in ``cli/``).

    python pipeline.py run [--config FILE] [--quick] [--out DIR]
    python pipeline.py static --magnet opener --gap-mm 0.5 --mmf-At 1000 --json
    python pipeline.py calibrate [--fit]
    python pipeline.py tables [--magnet both] [--grid thesis | --grid-file FILE] [--workers N] [--scheduler ADDR]
    python pipeline.py fit | validate | identify-mechanics | transient | simulate ...

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys

from cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
