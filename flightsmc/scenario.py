"""Scenario runner shared by ``scenarios/*.py``: design at one flight point, fly at several.

A scenario trims the aircraft at its design point, linearises the channel, designs a sliding-mode
controller (``method="auto"`` by default), then for each flight point trims there and flies the
design on the nonlinear JSBSim model with the scenario's commands and turbulence. Per run it writes
``<point>.rrd`` and ``<point>.metrics.json``; then ``summary.json`` and ``design.json``, and prints
a table.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from .defaults import DEFAULT_CONTROLLER_HZ
from .errors import DesignError, FlightSmcError, SimulationError
from .flight.closed_loop import Command, FlightConfig, FlightRun, Turbulence, check_flown_rate, fly
from .flight.config import MAX_SEED
from .formatting import format_complex
from .loop_page import loop_page
from .record import write_recording
from .requirements import Requirements, acceptable_rms_of, design_unmet, plant_set_unmet, predicted_unmet
from .safe_io import cli_number, controller_frames, strict_float, write_json
from .smcdesign import SMCDesign

__all__ = ["ScenarioSpec", "prepare_output_dir", "design_for", "design_scenario", "run_scenario", "scenario_main",
           "fly_points", "fly_design_file", "run_summary_row", "parse_assignments",
           "run_scenario_main"]


@dataclass(frozen=True)
class ScenarioSpec:
    """A closed-loop scenario.

    Attributes
    ----------
    name : str
    aircraft : str
        Catalogue name.
    channel : str
    design_point : str
        Flight point of the design (e.g. ``mach=0.30,alt_ft=5000``).
    flight_points : tuple of str
        Where the design is flown.
    commands : tuple of Command
    tracked : tuple of str, optional
        Outputs the ideal model's reference commands.
    turbulence : Turbulence, optional
        Its seed is replaced by ``--seed`` + run index.
    method : str
        Design method (``auto`` follows the analysis).
    design_options : mapping
        Keyword options of the design (``region`` as text, ``delta``, ``K_a`` ...); another ``--method`` takes
        those it accepts (:func:`options_for`).
    method_options : mapping
        Per method name, options whose meaning is that method's alone (``{"observer": {"delta": 30.0}}``: the
        observer's boundary layer; the static design's ``delta`` bounds another switching function); passed to
        that method only.
    duration_s : float
        Default duration of each run.
    controller_hz : float
        The rate the scenario designs at and flies (a whole number of JSBSim frames; default
        :data:`~flightsmc.defaults.DEFAULT_CONTROLLER_HZ`).
    requirements : Requirements, optional
        What every design of the scenario is held to and reported against, its own and a baseline's alike
        (:meth:`held_to`).
    """

    name: str
    aircraft: str
    channel: str
    design_point: str
    flight_points: tuple[str, ...]
    commands: tuple[Command, ...] = ()
    tracked: tuple[str, ...] | None = None
    turbulence: Turbulence | None = None
    method: str = "auto"
    design_options: Mapping[str, Any] = field(default_factory=dict)
    method_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    duration_s: float = 60.0
    controller_hz: float = DEFAULT_CONTROLLER_HZ
    requirements: Requirements | None = None

    def held_to(self) -> Requirements | None:
        """The requirements every method's design is held to: :attr:`requirements`, else those the scenario's own
        method states in ``design_options`` (``output_scale``, ``turbulence``, ``limit_sigmas``;
        :attr:`~flightsmc.methods.Method.states_requirements`), else None (each design's own defaults)."""
        if self.requirements is not None:
            return self.requirements
        from .methods import method as method_entry

        states = self.method == "auto" or method_entry(self.method).states_requirements
        return Requirements.from_options(self.design_options) if states else None

    def options(self, method: str | None = None) -> dict[str, Any]:
        """The design options ``method`` (None: the scenario's own) takes from this scenario: its own method all
        of ``design_options`` and of its :attr:`requirements` (:meth:`Requirements.tuning_options
        <flightsmc.requirements.Requirements.tuning_options>`), another those it takes (:func:`options_for`); and
        ``method_options[method]``. A baseline (lqg, lqi) of a scenario that states requirements is flight-tuned
        for them (:mod:`flightsmc.baseline_tuning`) with the scenario's plant set and the same budget as its own
        method's tuning."""
        from .methods import method as method_entry

        name = self.method if method is None else method
        stated = self.requirements.tuning_options() if self.requirements is not None else {}
        options = stated | dict(self.design_options)
        base = options if name == self.method else options_for(name, options)
        if name != self.method and name != "auto" and method_entry(name).baseline and stated:
            # Like with like: the baseline is tuned for the same requirements, plant set and budget.
            own = method_entry(self.method).make_options({}) if self.method != "auto" else None
            base |= stated | {"flight_tuning": True,
                              "tuning_evals": int(getattr(own, "tuning_evals", 1500)),
                              "tuning_restarts": int(self.design_options.get("tuning_restarts", 0))}
        return base | dict(self.method_options.get(name, {}))


def prepare_output_dir(path: str | Path) -> Path:
    """Create ``path`` if missing and check it is writable, before any simulation starts.

    Raises
    ------
    SimulationError
        If the directory cannot be created or written.
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SimulationError(f"--out {path}: cannot create the output directory ({exc.strerror}); "
                              "choose a writable location") from None
    if not path.is_dir() or not os.access(path, os.W_OK):
        raise SimulationError(f"--out {path}: the output directory is not writable; choose another")
    return path


@contextmanager
def output_folder(path: str | Path) -> Iterator[Path]:
    """:func:`prepare_output_dir` for the body of the ``with``; when the body raises, the folders this created are
    removed again if nothing was written into them (a folder that existed is left as it was, and so is one holding
    a finished flight's files).
    """
    path = Path(path)
    top = next((p for p in (path, *path.parents) if p.parent.exists() or p.parent == p), path)
    created = None if top.exists() else top
    out = prepare_output_dir(path)
    try:
        yield out
    except BaseException:
        if created is not None and created.is_dir() and not any(f.is_file() for f in created.rglob("*")):
            shutil.rmtree(created, ignore_errors=True)
        raise


def design_for(triple: Any, *, method: str, options: Mapping[str, Any],
               requirements: Requirements | None = None) -> SMCDesign:
    """Design for a triple by method name (``auto`` picks the analysis's recommendation).

    The option ``tuning_points`` (flight-point texts) becomes ``tuning_plants``: the triple's channel
    trimmed and linearised at each point (its aircraft, channel and FCS from ``operating_point``), so
    that the flight tuning scores the law at every point it will fly; ``tuning_actuator_tau_s``
    (``{"elevator": 0.05}``) puts a first-order lag of that time constant [s] on those inputs of
    these plants (actuators slower than the linearisation's, as the campaigns draw them).
    """
    from .methods import design

    opts = dict(options)
    points = opts.pop("tuning_points", None)
    lags = opts.pop("tuning_actuator_tau_s", None) or {}
    if points:
        opts["tuning_plants"] = tuple(linearisations_at(triple, points, lags=lags))
    elif lags:
        raise DesignError("tuning_actuator_tau_s applies to the plants of tuning_points; name the points too")
    return design(triple, method, requirements=requirements, **opts)


def linearisations_at(triple: Any, points: Sequence[str], *, lags: Mapping[str, float] | None = None) -> list[Any]:
    """The channel of ``triple`` (a JSBSim linearisation) trimmed and linearised at each of ``points``, with a
    first-order lag ``lags[input]`` [s] on those inputs (:func:`~flightsmc.flight.engine.augment_engine_lag`)."""
    from .flight.engine import augment_engine_lag
    from .flight.linearise import linearise
    from .flight.trim import trim

    op = triple.operating_point if isinstance(triple.operating_point, Mapping) else {}
    if not {"aircraft", "channel"} <= set(op):
        raise DesignError("tuning_points needs a triple linearised from a catalogue aircraft (its operating_point "
                          "names the aircraft and channel); this one has none")
    if isinstance(points, str) or not all(isinstance(p, str) for p in points):
        raise DesignError(f"tuning_points must be a list of flight points such as 'mach=0.45,alt_ft=10000', "
                          f"got {points!r}")
    plants = []
    for p in points:
        bare = linearise(trim(op["aircraft"], p, fcs=op.get("fcs")), op["channel"])
        plant = bare
        for name, tau in (lags or {}).items():
            plant = augment_engine_lag(plant, float(tau), input=name, state=f"lag_{name}")
        if lags:
            # augment_engine_lag records its lag as the engine's; keep the channel's own record (or none).
            op_k = {k: v for k, v in plant.operating_point.items() if k != "engine_lag"}
            if "engine_lag" in bare.operating_point:
                op_k["engine_lag"] = bare.operating_point["engine_lag"]
            op_k["actuator_lags_s"] = {k: float(v) for k, v in lags.items()}
            plant = replace(plant, operating_point=op_k)
        plants.append(plant)
    return plants


def run_summary_row(run: FlightRun, rrd: Path | None) -> dict[str, Any]:
    """The ``summary.json`` row of one run (the fields of ARCHITECTURE.md's ``summary.json``)."""
    m = run.metrics
    return {
        "flight_point": run.flight_point,
        "stable": run.stable,
        "end_reason": run.end_reason,
        "boundary_layer_reached": m["reach_time_s"] is not None,
        "boundary_layer_fraction": m["boundary_layer_fraction"] if m["reach_time_s"] is not None else None,
        "tracking_rms": {k: v["rms"] for k, v in m["tracking"].items()},
        "steady_state_error": dict(m["steady_state_error"]),
        "saturation_fraction": m["saturation_fraction"],
        "inputs": {k: dict(v) for k, v in m["inputs"].items()},
        "flight_peaks": dict(m["flight_peaks"]),
        "chattering": m["chattering_per_s"],
        "rrd": None if rrd is None else str(rrd),
    }


def stem_of(label: str) -> str:
    """A file-name stem for a flight-point label (``mach=0.3,alt_ft=5000`` -> ``mach0p3_alt_ft5000``)."""
    return label.replace("=", "").replace(",", "_").replace(".", "p")


def check_distinct_points(points: Sequence[Any], option: str = "--point") -> None:
    """Refuse flight points that name one condition twice (``mach=0.3,alt_ft=5000`` and ``mach=0.30,alt_ft=5000.0``):
    each flight writes files named after its point, and a second flight would overwrite the first's.

    Raises
    ------
    SimulationError
        Naming both spellings and the condition; FlightPointError for a point that does not parse.
    """
    from .flight.flightpoint import parse_flight_point

    seen: dict[str, Any] = {}
    for p in points:
        label = parse_flight_point(p).label
        if label in seen:
            raise SimulationError(f"{option}: {str(p)!r} and {str(seen[label])!r} are the same flight condition "
                                  f"({label}) and would write the same files; fly each condition once (a campaign "
                                  "flies repeats with seeds of their own)")
        seen[label] = p


def fly_points(design: SMCDesign, ac: Any, trims: Sequence[Any], base: FlightConfig, *, out: Path, name: str,
               seed: int = 0, controller: str = "python", say: Any = None,
               others: Sequence[SMCDesign] = ()) -> list[dict[str, Any]]:
    """Fly ``design`` from each trim point of ``trims`` with ``base`` (its turbulence seeded ``seed`` + i at
    the i-th point) and write ``<point>.rrd`` and ``<point>.metrics.json`` into ``out``; returns the rows.
    Each run's recording, metrics and row give the seed it flew with (``seed`` + i).

    ``controller="jsbsim-xml"`` flies the design exported as a JSBSim system
    (:func:`~flightsmc.flight.jsbsim_runner.fly_jsbsim_xml`) instead of the Python law; ``others`` are flown
    beside it on their own inputs (the rest held unless ``base.free_axes``; the row's ``other_axes`` says how).

    Raises
    ------
    SimulationError
        On an unknown controller or a configuration the runner refuses.
    """
    say = say or (lambda *a: None)
    check_distinct_points([tp.flight_point for tp in trims], "flight points")
    if controller == "python":
        flyer = fly
    elif controller == "jsbsim-xml":
        from .flight.jsbsim_runner import fly_jsbsim_xml as flyer
    else:
        raise SimulationError(f"controller must be 'python' or 'jsbsim-xml', got {controller!r}")
    rows = []
    at = design.triple.operating_point.get("flight_point", "its design point")
    page = loop_page(design, design.controller_hz if base.controller_hz is None else base.controller_hz,
                     title=f"{name} · {design.method} · designed at {at}: the loop at the plant input")
    for i, tp in enumerate(trims):
        run_seed = seed + i
        turb = None if base.turbulence is None else replace(base.turbulence, seed=run_seed)
        cfg = replace(base, turbulence=turb)
        t1 = time.perf_counter()
        run = flyer(design, tp, cfg, aircraft=ac, others=others)
        wall = time.perf_counter() - t1
        axes_note = run.metrics.get("other_axes", {}).get("note")
        stem = stem_of(tp.flight_point.label)
        design_point = design.triple.operating_point.get("flight_point")
        info = {"scenario": name, "aircraft": ac.name, "channel": design.triple.operating_point.get("channel"),
                "design_point": design_point, "method": design.method, "seed": run_seed, "controller": controller,
                "unmet_requirements": "; ".join(design_unmet(design)) or None, "other_axes": axes_note}
        where = "" if controller == "python" else f" · {controller}"
        title = f"{name} · {ac.name} · {design.method}{where} · {tp.flight_point.label}"
        record = run.record(title, info, acceptable_rms=acceptable_rms_of(design), loop_page=page)
        rrd = write_recording(out / f"{stem}.rrd", record,
                              recording_id=f"{name}-{design.method}-{controller}-{stem}-seed{run_seed}")
        metrics = dict(run.metrics) | {"flight_point": tp.flight_point.label, "design_point": design_point,
                                       "method": design.method, "seed": run_seed, "wall_time_s": wall,
                                       "rrd": str(rrd)}
        write_json(out / f"{stem}.metrics.json", metrics, "metrics file")
        rows.append(run_summary_row(run, rrd) | {"seed": run_seed, "other_axes": axes_note})
        flown = float(run.t[-1]) if run.t.size else 0.0
        say(f"[{name}] flew {tp.flight_point.label}: {run.end_reason} ({wall:.1f} s wall for {flown:.0f} s)")
    return rows


def design_scenario(spec: ScenarioSpec, *, method: str | None = None,
                    say: Any = None) -> tuple[Any, Any, Any, SMCDesign]:
    """Trim at the scenario's design point, linearise its channel and design its controller.

    The design runs at the rate the runner will fly (the controller rate rounded to whole JSBSim
    frames); ``method`` replaces the scenario's method, keeping the options it takes (:func:`options_for`).

    Returns
    -------
    (aircraft, trim point, triple, design)
    """
    from .flight.aircraft import load_aircraft
    from .flight.linearise import linearise
    from .flight.trim import trim

    say = say or (lambda *a: None)
    ac = load_aircraft(spec.aircraft)
    ac.channel(spec.channel)
    say(f"[{spec.name}] trimming {ac.name} at the design point {spec.design_point} ...")
    tp_design = trim(ac, spec.design_point)
    triple = linearise(tp_design, spec.channel)
    chosen = spec.method if method is None else method
    if chosen == "auto":
        from .analysis import analyze

        chosen = analyze(triple).method
    options = spec.options(None if method is None or method == spec.method else chosen)
    # The runner holds each command for a whole number of JSBSim frames: design at the rate it will fly.
    frames = controller_frames(spec.controller_hz, tp_design.dt_s, SimulationError,
                               option=f"{spec.name}: controller_hz")
    rate = options_for(chosen, {"controller_hz": 1.0 / (frames * tp_design.dt_s)})
    options = rate | dict(options)  # a method with a controller_hz option designs at the rate it is flown
    return ac, tp_design, triple, design_for(triple, method=chosen, options=options, requirements=spec.held_to())


def run_scenario(spec: ScenarioSpec, *, out: Path, duration_s: float | None = None, seed: int = 0,
                 flight_points: Sequence[str] | None = None, quiet: bool = False,
                 controller: str = "python", method: str | None = None,
                 backlash_compensation: bool = True, others: Sequence[str | Path] = (),
                 free_axes: bool = False) -> dict[str, Any]:
    """Design and fly a scenario; write recordings, metrics and the summary into ``out``.

    ``others`` are design files of the aircraft's other channels flown beside the scenario's design
    (:func:`designs_beside`); the inputs no design flies are held unless ``free_axes``
    (:mod:`flightsmc.flight.axes`).

    ``controller="jsbsim-xml"`` flies the design exported as a JSBSim system; ``method`` replaces
    the scenario's design method (its design options are kept where that method takes them);
    ``backlash_compensation`` as :class:`~flightsmc.flight.config.FlightConfig`'s.

    Returns
    -------
    dict
        The summary (also written to ``out/summary.json``).
    """
    from .flight.trim import trim

    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    if controller not in ("python", "jsbsim-xml"):
        raise SimulationError(f"controller must be 'python' or 'jsbsim-xml', got {controller!r}")
    points = tuple(flight_points) if flight_points else spec.flight_points
    check_distinct_points(points, "--points")
    duration = spec.duration_s if duration_s is None else float(duration_s)
    from .defaults import MAX_DURATION_S

    if not 0 < duration <= MAX_DURATION_S:
        raise SimulationError(f"--duration must be > 0 and <= {MAX_DURATION_S:g} s, got {duration}")
    if others:
        from .flight.aircraft import load_aircraft

        beside = designs_beside(others, load_aircraft(spec.aircraft), spec.controller_hz)  # before any output
    else:
        beside = []
    with output_folder(out) as out:
        t0 = time.perf_counter()
        ac, tp_design, triple, design = design_scenario(spec, method=method, say=say)
        ac.check_fits(design.plant, spec.channel, SimulationError)
        design.save(out / "design.json")
        say(f"[{spec.name}] {design.method} design on channel {spec.channel!r} "
            f"({', '.join(triple.inputs)} -> {', '.join(triple.outputs)}): {design.info.get('reason', '')}")
        say(f"[{spec.name}] sliding poles: "
            + format_complex(design.sliding_poles, 3)
            + f"  ({time.perf_counter() - t0:.2f} s)")
        trims = [tp_design if point == spec.design_point else trim(ac, point) for point in points]
        base = FlightConfig(duration_s=duration, controller_hz=spec.controller_hz, commands=spec.commands,
                            tracked=spec.tracked, turbulence=spec.turbulence,
                            backlash_compensation=backlash_compensation, free_axes=free_axes)
        rows = fly_points(design, ac, trims, base, out=out, name=spec.name, seed=seed, controller=controller,
                          say=say, others=beside)
        say(f"[{spec.name}] other axes: {rows[0]['other_axes']}")
        summary = {"scenario": spec.name, "aircraft": ac.name, "channel": spec.channel,
                   "design_point": spec.design_point, "method": design.method, "seed": seed,
                   "unmet_requirements": design_unmet(design), "predicted_unmet": predicted_unmet(design),
                   "plant_set_unmet": plant_set_unmet(design),
                   "runs": rows}
        write_json(out / "summary.json", summary, "summary file")
        if not quiet:
            print_table(summary)
        return summary


#: Options a scenario tunes its design with that a method never takes from it, because the method has an option of
#: that name that means something else. The baselines' Bryson weights are their definition (a comparison against
#: them is of the feedback alone), and so are their flight-tuning options (off unless asked for). Model following's
#: ``output_scale`` and ``input_scale`` scale the plant before its loop shaping (thesis §7.3.2), where a scenario's
#: ``output_scale`` is the flight tuning's acceptable RMS, which would otherwise become shaping scales.
_BASELINE_OWN = ("output_scale", "input_scale", "integral", "turbulence", "limit_sigmas", "decay_rate", "effectiveness",
                 "tuning_points", "tuning_actuator_tau_s", "tuning_evals", "tuning_restarts", "sensor_noise",
                 "manoeuvre")
_NOT_FROM_SCENARIO = {"lqg": _BASELINE_OWN, "lqi": _BASELINE_OWN, "model_following": ("output_scale", "input_scale")}


def options_for(method: str, options: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario's design options that ``method`` takes (a scenario tuned for one method keeps what
    applies to another, e.g. the region and the rate, and drops the rest; the lqg/lqi baselines keep
    their own weights and integrals, and model following its own shaping scales: :data:`_NOT_FROM_SCENARIO`)."""
    from .methods import method as method_entry

    if method == "auto":
        return dict(options)
    entry = method_entry(method)
    accepted = entry.option_names() | ({"integral"} if entry.integral is None else set())
    if "tuning_plants" in accepted:
        accepted |= {"tuning_points", "tuning_actuator_tau_s"}  # design_for makes the plants from the points
    accepted = accepted - set(_NOT_FROM_SCENARIO.get(method, ()))
    return {k: v for k, v in options.items() if k in accepted}


def _figure(value: float | None, spec: str) -> str:
    """``value`` formatted, or "-" for a figure a run that flew no step does not have."""
    return "-" if value is None else format(value, spec)


def print_table(summary: Mapping[str, Any]) -> None:
    """The per-run summary table: ``in BL`` is the share of the run, after ‖s‖ first reached δ, spent in
    the boundary layer ‖s‖ <= δ; per input, the shares of controller steps at a position / rate limit
    (``pos/rate``); ``sat.`` the share with any input at any limit."""
    runs = summary["runs"]
    outs = list(runs[0]["tracking_rms"]) if runs else []
    ins = list(runs[0]["inputs"]) if runs else []
    head = f"{'flight point':<26}{'stable':>7}{'in BL':>7}" + "".join(f"{'rms ' + o:>12}" for o in outs)
    head += "".join(f"{(i[:9] + ' pos/rate'):>19}" for i in ins)
    print(head + f"{'sat.':>6}{'chatter':>9}  end")
    for r in runs:
        frac = r["boundary_layer_fraction"]
        line = f"{r['flight_point']:<26}{r['stable']!s:>7}{'never' if frac is None else f'{frac:.0%}':>7}"
        line += "".join(f"{_figure(r['tracking_rms'][o], '.4g'):>12}" for o in outs)
        line += "".join(f"{_figure(r['inputs'][i]['position_limited_fraction'], '.2f'):>14}/"
                        f"{_figure(r['inputs'][i]['rate_limited_fraction'], '.2f'):<4}" for i in ins)
        line += f"{_figure(r['saturation_fraction'], '.2f'):>6}{_figure(r['chattering'], '.3f'):>9}  {r['end_reason']}"
        print(line)
    if summary.get("unmet_requirements"):
        print("the design is below its requirements: " + "; ".join(summary["unmet_requirements"]))
    elsewhere = list(summary.get("plant_set_unmet") or [])  # the other plants of the set (methods.plant_set_rows)
    here = [t for t in summary.get("predicted_unmet") or [] if t not in set(elsewhere)]
    if here:
        print("predicted on its linear loop, not met: " + "; ".join(here))
    if elsewhere:
        print(f"predicted at the other plants of its set, not met: {len(elsewhere)} more (listed in summary.json "
              "and in the design's requirement table)")


def scenario_main(spec: ScenarioSpec, doc: str, argv: Sequence[str] | None = None) -> int:
    """``main()`` of a scenario script: argparse, run, summary; user errors exit 2 without traceback."""
    from .methods import names as method_names

    parser = argparse.ArgumentParser(description=doc.strip().splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=doc)
    parser.add_argument("--duration", type=float, default=spec.duration_s, help="seconds flown per run")
    parser.add_argument("--out", type=Path, default=Path("out") / spec.name, help="output directory")
    parser.add_argument("--seed", type=cli_number(lo=0, hi=MAX_SEED, integer_only=True), default=0,
                        help="turbulence seed of the first run (+1 per run; JSBSim takes 0 as 1)")
    parser.add_argument("--points", help="flight points to fly, ';'-separated (default: the scenario's)")
    parser.add_argument("--spawn", action="store_true", help="open the first recording in the Rerun viewer")
    parser.add_argument("--controller", choices=["python", "jsbsim-xml"], default="python",
                        help="where the law runs: Python, or exported as a JSBSim system (export-jsbsim)")
    parser.add_argument("--method", choices=["auto", *method_names()], default=None,
                        help=f"design method (default: the scenario's, {spec.method!r}); e.g. lqg for the baseline")
    parser.add_argument("--no-backlash-compensation", dest="backlash_compensation", action="store_false",
                        help="write inputs with a catalogue backlash as they are (default: through its inverse)")
    parser.add_argument("--aircraft", metavar="FILE",
                        help=f"the aircraft's catalogue file (default: {spec.aircraft!r} found by name)")
    parser.add_argument("--with", dest="others", action="append", default=[], metavar="DESIGN",
                        help="a design file of another channel of the aircraft, flown beside (repeatable)")
    parser.add_argument("--free-axes", dest="free_axes", action="store_true",
                        help="leave the inputs no design flies at trim (default: held by their channel's LQG)")
    args = parser.parse_args(argv)
    if args.aircraft:
        spec = replace(spec, aircraft=args.aircraft)
    try:
        points = [p.strip() for p in args.points.split(";") if p.strip()] if args.points else None
        summary = run_scenario(spec, out=args.out, duration_s=args.duration, seed=args.seed, flight_points=points,
                               controller=args.controller, method=args.method,
                               backlash_compensation=args.backlash_compensation, others=args.others,
                               free_axes=args.free_axes)
    except FlightSmcError as exc:
        print(f"{spec.name}: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}/summary.json and one .rrd per run (view: rerun {summary['runs'][0]['rrd']})")
    if args.spawn:
        from .viewer import spawn_viewer

        spawn_viewer(summary["runs"][0]["rrd"])
    return 0 if all(r["stable"] for r in summary["runs"]) else 1


# ---------------------------------------------------------------------------------------------
# ``flightsmc fly``: any design file flown in JSBSim
# ---------------------------------------------------------------------------------------------

def parse_assignments(text: str | None, option: str) -> dict[str, float]:
    """``"elevator=0.8,throttle=0.6"`` into ``{"elevator": 0.8, "throttle": 0.6}`` (finite numbers).

    Raises
    ------
    SimulationError
        Naming the option and the part that does not parse.
    """
    out: dict[str, float] = {}
    for part in (text or "").split(","):
        if not part.strip():
            continue
        name, eq, value = part.partition("=")
        try:
            number = strict_float(value)
        except ValueError:
            number = math.nan
        if not (eq and name.strip() and math.isfinite(number)):
            raise SimulationError(f"{option}: expected NAME=NUMBER[,NAME=NUMBER ...] with finite numbers, "
                                  f"got {part.strip()!r}")
        if name.strip() in out:
            raise SimulationError(f"{option}: {name.strip()!r} is given twice; give each name once")
        out[name.strip()] = number
    return out


def designs_beside(paths: Sequence[str | Path], ac: Any, hz: float, *, mismatch_ok: bool = False
                   ) -> list[SMCDesign]:
    """The design files ``paths`` flown beside another design on aircraft ``ac`` at ``hz``: each made for ``ac``
    and for one of its channels, and flyable at that rate (:func:`~flightsmc.flight.closed_loop.check_flown_rate`).

    Raises
    ------
    DesignError, SimulationError
        On a file that does not read, a design of another aircraft or channel, or one the rate does not hold.
    """
    from .smcdesign import load_design

    beside = [load_design(p) for p in paths]
    for p, other in zip(paths, beside, strict=True):
        other_op = other.triple.operating_point
        if other_op.get("aircraft") != ac.name:
            raise SimulationError(f"{p}: a design of {other_op.get('aircraft')!r}, flown beside one of {ac.name!r}")
        ac.check_fits(other.plant, other_op.get("channel"), SimulationError)
        check_flown_rate(other, hz, mismatch_ok=mismatch_ok)
    return beside


def fly_design_file(path: str | Path, *, points: Sequence[str] | None, out: Path, config: FlightConfig,
                    seed: int = 0, controller: str = "python", quiet: bool = False,
                    aircraft: str | Path | None = None, others: Sequence[str | Path] = ()) -> dict[str, Any]:
    """Fly a ``design.json`` at flight points of its own aircraft and channel (from its triple's
    ``operating_point``: the aircraft file it carries, :func:`~flightsmc.flight.aircraft.aircraft_of`, or
    ``aircraft`` when given), with the design files ``others`` of its other channels flown at once
    (:func:`~flightsmc.flight.closed_loop.fly`); write ``out/summary.json`` and per point a recording and
    a metrics JSON.

    Raises
    ------
    DesignError, SimulationError, AircraftError, FlightPointError, TrimError
        A design that did not come from a JSBSim linearisation, bad points or settings.
    """
    from .flight.aircraft import aircraft_of
    from .flight.trim import trim
    from .smcdesign import load_design

    design = load_design(path)
    op = design.triple.operating_point
    if not op.get("aircraft") or not op.get("channel"):
        raise SimulationError(f"{path}: the design's triple has no operating_point.aircraft/channel: it was not "
                              "linearised from a catalogue aircraft (flightsmc linearize), so there is nothing to fly")
    ac = aircraft_of(op, aircraft, source=str(path))  # operating_point.aircraft is a name, never a path
    ac.check_fits(design.plant, op["channel"], SimulationError)
    wanted = list(points) if points else [op.get("flight_point")]
    if not all(wanted):
        raise SimulationError(f"{path}: give --point (the triple names no flight point)")
    check_distinct_points(wanted)
    hz = design.controller_hz if config.controller_hz is None else config.controller_hz
    frames = controller_frames(hz, ac.dt_s, SimulationError, option="--controller-hz")
    check_flown_rate(design, 1.0 / (frames * ac.dt_s), mismatch_ok=config.plant_mismatch)  # before any output
    beside = designs_beside(others, ac, 1.0 / (frames * ac.dt_s), mismatch_ok=config.plant_mismatch)
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    with output_folder(out) as out:
        name = Path(path).stem
        say(f"[fly] {design.method} design of {ac.name} channel {op['channel']!r} (designed at "
            f"{op.get('flight_point')}) at {len(wanted)} point(s), {config.duration_s:g} s each, controller "
            f"{controller} at {1.0 / (frames * ac.dt_s):g} Hz")
        trims = [trim(ac, p) for p in wanted]
        rows = fly_points(design, ac, trims, config, out=out, name=name, seed=seed, controller=controller, say=say,
                          others=beside)
        say(f"[fly] other axes: {rows[0]['other_axes']}")
        summary = {"design": str(path), "aircraft": ac.name, "channel": op["channel"],
                   "design_point": op.get("flight_point"), "method": design.method, "seed": seed,
                   "controller": controller, "unmet_requirements": design_unmet(design),
                   "predicted_unmet": predicted_unmet(design), "plant_set_unmet": plant_set_unmet(design),
                   "runs": rows}
        write_json(out / "summary.json", summary, "summary file")
        if not quiet:
            print_table(summary)
        return summary


def run_scenario_main(name: str, argv: Sequence[str]) -> int:
    """Run catalogue scenario ``name`` with its own command-line options ``argv``, as ``python scenarios/<name>.py``
    does (its ``main`` when it has one, else :func:`scenario_main` of its ``SPEC``)."""
    from .catalogue import load_scenario

    module = load_scenario(name)
    if hasattr(module, "main"):
        return int(module.main(list(argv)) or 0)
    if not hasattr(module, "SPEC"):
        raise SimulationError(f"scenario {name!r} has neither SPEC nor main()")
    return scenario_main(module.SPEC, module.__doc__ or name, list(argv))
