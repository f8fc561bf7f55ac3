"""The ``batch`` command line: a thin layer that checks arguments and calls the library.

Each subcommand lives in its own module ``batch.cmd_*`` with ``register(subparsers)``, which
adds its parser and sets ``func`` to a function ``(args) -> int`` (the exit status).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from data.errors import CableRoutingError

#: Subcommand modules, in the order ``batch --help`` lists them.
COMMANDS = (
    "batch.cmd_run",
    "batch.cmd_board",
    "batch.cmd_plan",
    "batch.cmd_trace",
    "batch.cmd_synth",
    "batch.cmd_simulate",
    "batch.cmd_annotate",
    "batch.cmd_eval",
)

EXIT_OK = 0
EXIT_USAGE = 2


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="batch", description="Offline batch processor for robotic cable routing.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (2 for usage and input errors)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status: int = args.func(args)
    except CableRoutingError as err:
        print(f"batch {args.command}: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. ``batch board show B | head``: the reader is gone
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    return status


if __name__ == "__main__":
    sys.exit(main())
