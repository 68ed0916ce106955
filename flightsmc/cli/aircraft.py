"""CLI sub-commands of the aircraft catalogue (``aircraft new``, ``aircraft check``, ``aircraft list``).

::

    flightsmc aircraft new T38 [-o T38.toml] [--name NAME] [--root DIR]
    flightsmc aircraft check T38.toml [--point vc_kts=250,alt_ft=10000] [--channel longitudinal]
    flightsmc aircraft list [--root DIR]

``new`` drafts a catalogue file from a JSBSim model (:mod:`flightsmc.flight.scaffold`) and never
overwrites a file; ``check`` validates a file, trims its default points and prints, per channel, the
states, the invariant zeros, rank(CB) and the design method ``auto`` would pick.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..errors import FlightSmcError, OutputError
from ..formatting import format_complex
from ..safe_io import atomic_write, check_output_file

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``aircraft new|check|list`` to the ``flightsmc`` parser."""
    p = sub.add_parser("aircraft", help="draft, check and list catalogue aircraft",
                       description="Draft a catalogue file from a JSBSim model (new), check one (check), "
                                   "list the catalogue and the JSBSim models (list).")
    cmds = p.add_subparsers(dest="aircraft_command", metavar="ACTION", required=True)

    q = cmds.add_parser("new", help="draft a catalogue TOML from a JSBSim model",
                        description="Write a catalogue file for a JSBSim model: its FCS commands, limits and "
                                    "rate limits (from the XML where declared, marked as guesses where not), "
                                    "the standard channels, a measured thrust scale and default flight points "
                                    "found by trimming a small grid. Refuses to overwrite a file.")
    q.add_argument("model", help="JSBSim model, e.g. T38 (see flightsmc aircraft list)")
    q.add_argument("-o", "--output", type=Path, default=None, help="file to write (default <name>.toml)")
    q.add_argument("--name", default=None, help="catalogue name (default: the model's)")
    q.add_argument("--root", type=Path, default=None,
                   help="JSBSim root folder holding aircraft/<model>/ (default: the installed JSBSim's)")
    q.set_defaults(func=_cmd_new)

    q = cmds.add_parser("check", help="validate a catalogue file, trim it and analyse its channels",
                        description="Validate a catalogue file, trim its default flight points and print, per "
                                    "channel, the states, invariant zeros, rank(CB) and the method auto picks.")
    q.add_argument("aircraft", help="catalogue file (T38.toml) or name (f16)")
    q.add_argument("--point", action="append", default=None,
                   help="flight point (repeatable; default: the file's [flight_points].default)")
    q.add_argument("--channel", action="append", default=None, help="channel (repeatable; default: every one)")
    q.set_defaults(func=_cmd_check)

    q = cmds.add_parser("list", help="the catalogue and the JSBSim models available to draft from",
                        description="List the catalogue's aircraft and the models of the JSBSim root.")
    q.add_argument("--root", type=Path, default=None, help="JSBSim root folder (default: the installed JSBSim's)")
    q.set_defaults(func=_cmd_list)


def _cmd_new(args: argparse.Namespace) -> int:
    from ..flight.scaffold import scaffold

    out = args.output or Path(f"{args.name or args.model}.toml")
    _refuse_existing(out)
    check_output_file(out, "-o")
    result = scaffold(args.model, root=args.root, name=args.name)
    _refuse_existing(out)  # again: the trims took a few seconds
    atomic_write(out, result.text, "-o")
    kept = [g for g in result.grid if g.kept]
    print(f"wrote {out}: {result.name} (JSBSim model {result.facts.model}), "
          f"{len(kept)}/{len(result.grid)} grid points kept as flight points")
    for g in result.grid:
        state = "kept" if g.kept else ("trimmed, not kept" if g.trimmed else "no trim")
        print(f"  {g.point:<26} {state:<18} {g.why}")
    guesses = [f"{c.name} {what}" for c in result.facts.commands.values()
               for what, f in (("limits", c.min), ("rate limit", c.rate_limit)) if f.source is None]
    if guesses:
        print(f"  guessed (see the comments in {out}): {', '.join(guesses)}")
    for w in result.warnings:
        print(f"  check: {w}")
    print(f"next: flightsmc aircraft check {out}")
    return 0


def _refuse_existing(path: Path) -> None:
    if path.exists() or path.is_symlink():
        raise OutputError(f"-o {path}: the file exists; refusing to overwrite it (remove it or give another -o)")


def _cmd_check(args: argparse.Namespace) -> int:
    from ..flight.aircraft import load_aircraft
    from ..flight.flightpoint import parse_flight_point

    ac = load_aircraft(args.aircraft)
    points = [parse_flight_point(p) for p in args.point] if args.point else list(ac.flight_points)
    channels = [ac.channel(c) for c in args.channel] if args.channel else list(ac.channels.values())
    print(f"{ac.path}: valid; {ac.name} (JSBSim model {ac.model}), inputs {list(ac.inputs)}, "
          f"outputs {list(ac.outputs)}, channels {[c.name for c in channels]}")
    failures = 0
    for fp in points:
        failures += _check_point(ac, fp, channels)
    print(f"{len(points)} point(s), {len(channels)} channel(s): "
          + ("all trimmed and analysed" if not failures else f"{failures} failure(s)"))
    return 1 if failures else 0


def _check_point(ac: Any, fp: Any, channels: list[Any]) -> int:
    """Trim at ``fp`` (once per FCS choice) and analyse every channel there; the number of failures."""
    import numpy as np

    from ..analysis import analyze
    from ..flight.fdm import new_session
    from ..flight.linearise import linearise
    from ..flight.trim import trim_in_session

    failures = 0
    sessions: dict[str, Any] = {}
    for ch in channels:
        fcs = ch.fcs or ac.fcs.default
        try:
            if fcs not in sessions:
                session = new_session(ac, fcs=fcs)
                tp = trim_in_session(session, fp)
                sessions[fcs] = (session, tp)
                c = tp.conditions
                print(f"{fp.label} (fcs={fcs}): trimmed by {tp.method}, residual {tp.max_residual:.1e}; "
                      f"vt {c['vt_fps']:.1f} ft/s, mach {c['mach']:.3f}, alpha {np.degrees(c['alpha_rad']):.2f} deg; "
                      + ", ".join(f"{k} {v:.4f}" for k, v in tp.inputs.items()))
            session, tp = sessions[fcs]
            if tp is None:
                print(f"  {ch.name}: not analysed (no trim at {fp.label})")
                failures += 1
                continue
            triple = linearise(tp, ch, aircraft=ac, session=session)
            a = analyze(triple)
        except FlightSmcError as exc:
            if fcs not in sessions:
                sessions[fcs] = (None, None)
            print(f"  {ch.name}: failed: {exc}")
            failures += 1
            continue
        zeros = format_complex(a.invariant_zeros, 3, pairs=True, empty="none")
        print(f"  {ch.name:<18} states {list(triple.states)}  zeros [{zeros}]  rank(CB) {a.rank_CB}/{triple.m}  "
              f"auto: {a.method}" + (f" ({a.reason})" if getattr(a, "reason", "") else ""))
    return failures


def _cmd_list(args: argparse.Namespace) -> int:
    from ..flight.aircraft import CATALOGUE_DIR, catalogue, load_aircraft
    from ..flight.scaffold import jsbsim_models, jsbsim_root

    models: dict[str, str] = {}
    print(f"catalogue ({CATALOGUE_DIR}):")
    for name in catalogue():
        try:
            ac = load_aircraft(name)
        except FlightSmcError as exc:
            print(f"  {name:<12} (does not load: {exc})")
            continue
        models[ac.model] = name
        print(f"  {name:<12} model {ac.model:<10} {ac.description}")
    root = jsbsim_root(args.root)
    names = jsbsim_models(root)
    print(f"JSBSim models in {root / 'aircraft'} ({len(names)}; draft one: flightsmc aircraft new MODEL):")
    for m in names:
        print(f"  {m}" + (f"  (in the catalogue as {models[m]})" if m in models else ""))
    return 0
