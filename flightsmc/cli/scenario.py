"""The ``flightsmc fly`` and ``flightsmc scenario list|run`` sub-commands."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import SimulationError
from ..flight.closed_loop import TURBULENCE_PRESETS, FlightConfig
from ..flight.config import MAX_SEED
from ..safe_io import cli_number
from ..scenario import fly_design_file, parse_assignments, run_scenario_main

__all__ = ["register"]


def _cmd_fly(args: argparse.Namespace) -> int:
    from ..flight.closed_loop import Command, Turbulence

    commands = tuple(Command.parse(c) for c in args.demands or ())
    from ..defaults import MAX_DURATION_S

    for what, value, hi in (("--duration", args.duration, MAX_DURATION_S),
                            ("--controller-hz", args.controller_hz, math.inf)):
        if value is not None and not (math.isfinite(value) and 0 < value <= hi):
            raise SimulationError(f"{what}: expected a finite number > 0 and <= {hi:g}, got {value}")
    for what, value in (("--cg-shift-in", args.cg_shift_in), ("--mass-delta-lbs", args.mass_delta_lbs)):
        if not math.isfinite(value):
            raise SimulationError(f"{what}: expected a finite number, got {value}")
    late = [c.output for c in commands if c.start_s >= args.duration]
    if late:  # a scenario shortened with --duration may drop its late commands; one typed here is meant to fly
        raise SimulationError(f"--command on {late} starts at or after the end of the {args.duration:g} s flight; "
                              "start it earlier or fly longer (--duration)")
    lags = parse_assignments(args.actuator_lag, "--actuator-lag")
    if any(v < 0 for v in lags.values()):
        raise SimulationError(f"--actuator-lag: time constants must be >= 0 s, got {lags}")
    config = FlightConfig(duration_s=args.duration, controller_hz=args.controller_hz, commands=commands,
                          turbulence=Turbulence.preset(args.turbulence, seed=args.seed),
                          actuator_gain=parse_assignments(args.actuator_gain, "--actuator-gain"),
                          actuator_tau_s=lags, cg_shift_in=args.cg_shift_in, mass_delta_lbs=args.mass_delta_lbs,
                          backlash_compensation=args.backlash_compensation,
                          plant_mismatch=args.plant_mismatch == "ok", free_axes=args.free_axes)
    out = args.out or Path("out") / f"fly-{Path(args.design).stem}"
    summary = fly_design_file(args.design, points=args.point, out=out, config=config, seed=args.seed,
                              controller=args.controller, aircraft=args.aircraft, others=args.others)
    print(f"wrote {out}/summary.json and one .rrd per point (view: rerun {summary['runs'][0]['rrd']})")
    ended = [r for r in summary["runs"] if not r["stable"]]
    for r in ended:
        print(f"{r['flight_point']}: {r['end_reason']}")
    if args.spawn:
        from ..viewer import spawn_viewer

        spawn_viewer(summary["runs"][0]["rrd"])
    return 1 if ended and args.fail_on_departure else 0


def _cmd_scenario_list(args: argparse.Namespace) -> int:
    from ..catalogue import load_scenario, scenario_dir, scenario_names

    print(f"scenarios in {scenario_dir()} (run one: flightsmc scenario run NAME [--duration S] [--out DIR] ...):")
    for name in scenario_names():
        doc = (load_scenario(name).__doc__ or "").strip().splitlines()
        print(f"  {name:<28} {doc[0] if doc else ''}")
    return 0


def _cmd_scenario_run(args: argparse.Namespace) -> int:
    return run_scenario_main(args.name, args.options)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``fly`` and ``scenario list|run`` to the ``flightsmc`` parser."""
    p = sub.add_parser("scenario", help="list or run the shipped scenarios",
                       description="The scenario scripts shipped with flightsmc (the repository's scenarios/, inside "
                                   "the wheel after a plain install).")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    q = actions.add_parser("list", help="the scenarios and what each flies")
    q.set_defaults(func=_cmd_scenario_list)
    q = actions.add_parser("run", help="run a scenario with its own options (see: flightsmc scenario run NAME --help)")
    q.add_argument("name", help="scenario name, e.g. f16_longitudinal")
    q.add_argument("options", nargs=argparse.REMAINDER, help="the scenario's options (--duration, --out, --seed ...)")
    q.set_defaults(func=_cmd_scenario_run)

    p = sub.add_parser("fly", help="fly a design file in JSBSim at flight points of its aircraft",
                       description="Fly DESIGN.json on the nonlinear JSBSim model of the aircraft and channel it was "
                                   "linearised from; writes summary.json and per point a .rrd and a metrics JSON. "
                                   "Exits 0 when the runs were flown (a departed or diverged run is a row and a "
                                   "line), 1 with --fail-on-departure when a run did not complete, 2 on bad input.")
    p.add_argument("design", help="flightsmc.design/1 JSON file")
    p.add_argument("others", nargs="*", metavar="DESIGN",
                   help="designs of the aircraft's other channels, flown at once, each on its own inputs (e.g. "
                        "the lateral SMC beside the longitudinal one)")
    p.add_argument("--free-axes", dest="free_axes", action="store_true",
                   help="leave the inputs no design flies at trim (default: held by the LQG regulator of their "
                        "channel, linearised at each point: wings level, pitch attitude and airspeed)")
    p.add_argument("--point", action="append", help="flight point (repeatable; default: the design point)")
    p.add_argument("--aircraft", metavar="FILE", help="the aircraft's catalogue file (default: the copy the "
                   "design carries, or the catalogue's entry of its name when it is the same file)")
    p.add_argument("--fail-on-departure", action="store_true",
                   help="exit 1 when a run departed (bank, pitch) or diverged (alpha, load factor, ground, NaN)")
    p.add_argument("--duration", type=float, default=60.0, help="seconds flown per point (default 60)")
    p.add_argument("--controller-hz", dest="controller_hz", type=float, default=None,
                   help="controller rate [Hz] (default: the rate the design was verified at; another is flown "
                        "only where the design's sampled loop meets its requirement)")
    p.add_argument("--plant-mismatch", dest="plant_mismatch", choices=["ok"], default=None,
                   help="fly at a --controller-hz where the design's sampled loop fails its requirement "
                        "(a robustness study)")
    p.add_argument("--controller", choices=["python", "jsbsim-xml"], default="python",
                   help="where the law runs: Python, or exported as a JSBSim system")
    p.add_argument("--command", dest="demands", action="append", metavar="OUT=KIND:AMP[@START[/WIDTH]]",
                   help="pilot demand, e.g. q=doublet:0.05@2/3 or V=step:10@15 (repeatable)")
    p.add_argument("--turbulence", choices=["none", *TURBULENCE_PRESETS], default="none",
                   help="Dryden turbulence: light (severity 3, 15 ft/s), moderate (4, 30 ft/s), severe (6, 45 ft/s)")
    p.add_argument("--seed", type=cli_number(lo=0, hi=MAX_SEED, integer_only=True), default=0,
                   help="turbulence seed of the first point (+1 per point; JSBSim takes 0 as 1)")
    p.add_argument("--actuator-gain", dest="actuator_gain", metavar="IN=G[,IN=G]",
                   help="effectiveness, unknown to the controller: the applied deviation from trim times G")
    p.add_argument("--actuator-lag", dest="actuator_lag", metavar="IN=TAU[,IN=TAU]",
                   help="first-order lag [s] between the command and the actuator")
    p.add_argument("--cg-shift-in", dest="cg_shift_in", type=float, default=0.0, help="CG shift aft [in]")
    p.add_argument("--mass-delta-lbs", dest="mass_delta_lbs", type=float, default=0.0,
                   help="weight change [lbs] (through the fuel on board)")
    p.add_argument("--no-backlash-compensation", dest="backlash_compensation", action="store_false",
                   help="write inputs with a catalogue backlash as they are (default: through its inverse)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default out/fly-<design>)")
    p.add_argument("--spawn", action="store_true", help="open the first recording in the Rerun viewer")
    p.set_defaults(func=_cmd_fly)
