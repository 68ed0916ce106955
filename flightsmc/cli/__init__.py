"""The ``flightsmc`` command line.

One module per group of sub-commands, each with a ``register(subparsers)`` function; the library
below knows nothing of argparse. A :class:`~flightsmc.errors.FlightSmcError` prints its message
(no traceback) and exits with status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import NoReturn

from ..errors import FlightSmcError

__all__ = ["build_parser", "main"]


#: Modules whose ``register(subparsers)`` adds sub-commands, in help order.
_COMMAND_MODULES = (
    "flightsmc.cli.flight",
    "flightsmc.cli.design",
    "flightsmc.cli.bench",
    "flightsmc.cli.export",
    "flightsmc.cli.campaign",
    "flightsmc.cli.scenario",
    "flightsmc.cli.view",
    "flightsmc.cli.aircraft",
)


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit 2), like every other error."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered sub-command."""
    import importlib

    parser = _Parser(
        prog="flightsmc",
        description="Robust output-feedback sliding-mode flight control (design, simulate, fly).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, status 2) or --help (status 0)
        return exc.code if isinstance(exc.code, int) else 0
    try:
        return int(args.func(args) or 0)
    except FlightSmcError as exc:
        print(f"flightsmc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"flightsmc {args.command}: interrupted", file=sys.stderr)
        return 130
