"""The ``flightsmc view`` and ``flightsmc compare`` sub-commands."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..compare import write_comparison
from ..viewer import spawn_viewer, view_recordings

__all__ = ["register"]


def _cmd_view(args: argparse.Namespace) -> int:
    view_recordings(args.directory)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    path, runs = write_comparison(args.recordings, args.out)
    print(f"flightsmc compare: {len(runs)} run(s) in {path}: " + "; ".join(run.name for run in runs)
          + (f" (differences: each run - {runs[0].name})" if len(runs) > 1 else ""))
    if args.spawn:
        spawn_viewer(path)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``view`` and ``compare`` to the ``flightsmc`` parser."""
    p = sub.add_parser("view", help="open every .rrd of a folder in the Rerun viewer with one blueprint",
                       description="Open every .rrd recording of DIRECTORY in one Rerun viewer (bound to 127.0.0.1) "
                                   "with one blueprint, so the runs' panels line up; the recordings are told apart "
                                   "by name. Without a display, prints how to open them elsewhere and exits 0.")
    p.add_argument("directory", type=Path, help="folder of .rrd files (e.g. out/f16_longitudinal)")
    p.set_defaults(func=_cmd_view)
    p = sub.add_parser("compare", help="write several runs into one recording to compare them",
                       description="Read the runs' .rrd recordings (files, or folders of them: other files are "
                                   "ignored) and write ONE recording with every run under /runs/<method · flight "
                                   "point>/: each signal of every run overlaid on one y range, B - A of each tracked "
                                   "output (A the first run), and a summary table (tracking RMS, time at position "
                                   "and rate limits, RMS rate per input, requirements).")
    p.add_argument("recordings", type=Path, nargs="+", metavar="RUN_OR_DIR", help=".rrd file or folder of them")
    p.add_argument("-o", "--out", type=Path, default=Path("compare.rrd"), help="recording to write (compare.rrd)")
    p.add_argument("--spawn", action="store_true", help="open it in a Rerun viewer when a display exists")
    p.set_defaults(func=_cmd_compare)
