"""The ``flightsmc export-jsbsim`` sub-command (the export is :mod:`flightsmc.flight.jsbsim_export`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import DesignError, SimulationError
from ..flight.aircraft import aircraft_of
from ..flight.jsbsim_export import SAMPLINGS, safe_property_name, system_xml
from ..flight.jsbsim_root import aircraft_root
from ..safe_io import StagedOutputs, cli_number
from ..smcdesign import load_design

__all__ = ["register"]


def _cmd_export(args: argparse.Namespace) -> int:
    design = load_design(args.design)
    op = design.plant.operating_point
    channel = args.channel or op.get("channel")
    if not (args.aircraft or op.get("aircraft")) or not channel:
        raise DesignError(f"{args.design}: the design's triple names no aircraft or channel (it was not linearised "
                          "from a catalogue aircraft): give --aircraft and --channel")
    args.channel = channel
    ac = aircraft_of(op, args.aircraft, source=str(args.design))
    if args.output.suffix.lower() != ".xml":  # a folder: the system's own file name inside it
        args.output = args.output / f"flightsmc_{safe_property_name(ac.channel(channel).name)}.xml"
    tracked = None
    if args.tracked:
        tracked = tuple(t.strip() for t in args.tracked.split(",") if t.strip())
        unknown = sorted(set(tracked) - set(design.triple.outputs))
        if unknown:
            raise DesignError(f"--tracked {unknown}: the design's outputs are {list(design.triple.outputs)}")
    with StagedOutputs() as staged:
        staged.reserve(args.output, "-o", parents=True)  # checked before any work; written last
        system = system_xml(design, ac, args.channel, controller_hz=args.controller_hz,
                            ideal_model=None if args.no_ideal_model else "lqr", tracked=tracked,
                            prefix=args.prefix, sampling=args.sampling,
                            rate_mismatch_ok=args.plant_mismatch == "ok")
        root = None
        if args.install_root:
            try:
                root = aircraft_root(ac.model, {system.name: system.xml}, args.install_root)
            except OSError as exc:
                raise SimulationError(f"--install-root {args.install_root}: cannot write ({exc.strerror})") from None
        staged.write(args.output, system.xml)
    print(f"wrote {args.output}: {design.method} SMC for {ac.name} channel {args.channel!r}, every {system.frames} "
          f"frame(s) ({1.0 / system.period_s:.4g} Hz); switch in with {system.enable}=1"
          + (f"; references {', '.join(system.props['ref'])}" if system.tracked else ""))
    if root is not None:
        print(f"wrote a JSBSim root with {ac.model} loading it: {root} (jsbsim.FGFDMExec({str(root)!r}))")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export-jsbsim`` to the ``flightsmc`` parser."""
    p = sub.add_parser("export-jsbsim", help="write a design as a JSBSim <system> (flies inside JSBSim)")
    p.add_argument("design", type=Path, help="design JSON (flightsmc.design/1): static, compensator or observer, "
                   "with or without integral action")
    p.add_argument("--aircraft", help="catalogue name or TOML path (default: the design's)")
    p.add_argument("--channel", help="the aircraft's channel (default: the design's)")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="system XML to write, or a folder to write flightsmc_<channel>.xml into")
    p.add_argument("--controller-hz", type=cli_number(lo=0, lo_open=True), default=None,
                   help="controller rate (default: the rate the design was verified at)")
    p.add_argument("--plant-mismatch", dest="plant_mismatch", choices=["ok"], default=None,
                   help="export at a --controller-hz where the design's sampled loop fails its requirement")
    p.add_argument("--tracked", help="outputs the pilot commands, ','-separated (default: the first m)")
    p.add_argument("--no-ideal-model", action="store_true", help="regulation only (no reference inputs)")
    p.add_argument("--prefix", help="property prefix (default flightsmc/<channel>)")
    p.add_argument("--sampling", choices=SAMPLINGS, default="frame_end",
                   help="frame_end: measurements as at the end of the previous frame (as the Python runner); "
                        "fcs: as the FCS sees them")
    p.add_argument("--install-root", type=Path,
                   help="also write a JSBSim root directory with a copy of the model that loads the system")
    p.set_defaults(func=_cmd_export)
