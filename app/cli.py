"""The ``monocap`` command line: one subcommand per module in :mod:`app.commands`.

Every subcommand module provides ``add_parser(subparsers)`` and ``run(args) -> int``.
This is the only place (with the GUI) that catches errors and shows them to the user.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .first_run import first_run_note

# Subcommands in the order `monocap --help` lists them.
COMMANDS = ("run", "synth", "render", "calibrate", "track", "reconstruct", "eval", "tune", "gui")


def _available_commands() -> list:
    modules = []
    for name in COMMANDS:
        try:
            modules.append(importlib.import_module(f"app.commands.{name}"))
        except ModuleNotFoundError as exc:
            if exc.name != f"app.commands.{name}":
                raise
    return modules


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="monocap",
        description="Monocular colour-label video to 3D motion (BVH).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _available_commands():
        module.add_parser(sub)
    return parser


COMPILING_COMMANDS = ("run", "track", "reconstruct", "eval", "tune", "gui")
"""Commands that use the compiled kernels (see :mod:`app.first_run`)."""


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command in COMPILING_COMMANDS:
        note = first_run_note()
        if note:
            print(f"monocap {args.command}: {note}", file=sys.stderr)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("monocap: interrupted; no partial output was written", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        print(f"monocap {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
