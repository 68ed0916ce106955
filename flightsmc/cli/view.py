"""The ``flightsmc view`` sub-command."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..viewer import view_recordings

__all__ = ["register"]


def _cmd_view(args: argparse.Namespace) -> int:
    view_recordings(args.directory)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``view`` to the ``flightsmc`` parser."""
    p = sub.add_parser("view", help="open every .rrd of a folder in the Rerun viewer with one blueprint",
                       description="Open every .rrd recording of DIRECTORY in one Rerun viewer (bound to 127.0.0.1) "
                                   "with one blueprint, so the runs' panels line up; the recordings are told apart "
                                   "by name. Without a display, prints how to open them elsewhere and exits 0.")
    p.add_argument("directory", type=Path, help="folder of .rrd files (e.g. out/f16_longitudinal)")
    p.set_defaults(func=_cmd_view)
