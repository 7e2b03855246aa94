"""The command-line reference (``docs/cli.md``), generated from the argparse tree so that it cannot drift.

    python -m clapper_cli.reference > docs/cli.md

``tests/test_cli.py`` holds ``docs/cli.md`` equal to :func:`cli_reference` and every option to a help text.
"""

from __future__ import annotations

import argparse

from .parsers import has_default

__all__ = ["subcommands", "options", "cli_reference"]

HEADER = """# Command-line reference

Generated from the argparse definitions by `python -m clapper_cli.reference > docs/cli.md`; a test holds this
file equal to them. Every command is `python pipeline.py COMMAND [options]` (or `clapper-valve COMMAND`, the
console script of the install). Every user error ends in one line on stderr and exit status 2, before any work;
the physical ranges the options are checked against are in [commands.md](commands.md), with what the commands
compute and write and their measured figures.
"""


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    """Return the subcommand parsers of ``parser`` by name, in the order they were added."""
    return dict(_subparsers(parser).choices)


def _summaries(parser: argparse.ArgumentParser) -> dict[str, str]:
    return {a.dest: a.help or "" for a in _subparsers(parser)._choices_actions}


def options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """Return the options of one (sub)command parser, without ``--help``."""
    return [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]


def _help(action: argparse.Action) -> str:
    """Return the option's help as argparse prints it (``%(default)s`` filled in, ``%%`` a percent sign)."""
    params = {k: getattr(v, "__name__", v) for k, v in vars(action).items()}
    return (action.help or "") % params


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _value(action: argparse.Action) -> str:
    if action.nargs == 0:
        return ""
    if action.choices:
        return "{" + ",".join(str(c) for c in action.choices) + "}"
    return action.metavar or action.dest.upper()


def _default(action: argparse.Action) -> str:
    return f"`{action.default}`" if has_default(action) else ""


def cli_reference(parser: argparse.ArgumentParser) -> str:
    """Markdown reference of every subcommand of ``parser``: its purpose, then one row per option."""
    lines = [HEADER]
    summaries = _summaries(parser)
    names = list(subcommands(parser))
    lines.append("Commands: " + ", ".join(f"[`{n}`](#{n})" for n in names) + ".\n")
    for name, sp in subcommands(parser).items():
        lines.append(f"## {name}\n")
        lines.append(f"{summaries.get(name, '')}.\n" if summaries.get(name) else "")
        lines.append("| option | value | default | what it does |")
        lines.append("|---|---|---|---|")
        for a in options(sp):
            flag = ", ".join(f"`{s}`" for s in a.option_strings) or f"`{a.dest}`"
            req = " (required)" if getattr(a, "required", False) else ""
            lines.append(f"| {flag}{req} | {_cell(_value(a))} | {_cell(_default(a))} | {_cell(_help(a))} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


if __name__ == "__main__":
    from clapper_cli import build_parser

    print(cli_reference(build_parser()), end="")
