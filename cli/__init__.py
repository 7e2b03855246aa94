"""Top floor: the command line.

One module per subcommand, each a thin adapter from arguments to the library functions of the
floors below; ``run`` composes the same stage functions with values in memory.

Every user error ends in one line on stderr and exit status 2.
"""

from __future__ import annotations

import sys

from fem.materials import MaterialError
from geometry import GeometryError

from . import calibrate, fit, mechanics, run, simulate, static, tables, transient, validate
from .common import Parser
from .errors import UsageError

__all__ = ["main", "build_parser", "UsageError"]

DESCRIPTION = "Command line of the hinged-actuator toolchain."


def build_parser() -> Parser:
    """Build the argparse tree of all subcommands."""
    p = Parser(prog="pipeline.py", description=DESCRIPTION)
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for module in (static, calibrate, tables, fit, validate, mechanics, transient, simulate, run):
        module.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (UsageError, GeometryError, MaterialError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except tables.Interrupted as exc:  # Ctrl-C in a sweep (``run``'s tables stage): the finished points are kept
        print(f"error: {exc}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
