"""Aircraft catalogue: one TOML file per aircraft, validated strictly on load.

A catalogue file (``aircraft/<name>.toml``) says which JSBSim model to load, which properties to
set before trimming, which control inputs and measured outputs exist (JSBSim property, unit,
limits, rate limits), which *channels* (state, input and output subsets) are linearised, and the
default flight points. Unknown keys and missing fields are errors that name the file and the key.

Schema (``*`` marks required keys)::

    [aircraft]
    name*           catalogue name, e.g. "f16" (a plain name: letters, digits, _ . + -)
    model*          JSBSim model name (a directory of jsbsim's aircraft/: a plain name, never a path)
    description     free text
    dt_s            JSBSim time step, s (default 1/120); set before the model is loaded
    settle_frames   frames run with integration suspended after each state write (default 3)
    engine_steady_state   call propulsion steady state after each state write (default true)

    [properties]    JSBSim property = value, applied after load and before trim, in order

    [fcs]
    in_plant        true: the model's own flight control system is part of the plant (default)
    bypass          {property = value} that take the FCS out of the plant (used when fcs="bypass")
    description     what the two choices mean for this aircraft

    [spinup]        optional ground run before the flight IC (rotorcraft)
    duration_s*, agl_ft*, properties

    [trim]
    method          "fgtrim" | "least_squares" | "auto" (FGTrim, then least squares; default)
    fgtrim_mode     JSBSim trim mode for straight flight (default 1, full)
    tolerance       largest accepted |residual acceleration|, ft/s^2 and rad/s^2 (default 1e-3)
    moment_scale    weight of angular accelerations in the least-squares residual (default 30)
    attitude_limit_deg   bound on theta and phi in the least-squares trim (default 45)
    theta_guess_deg      first guess of theta - gamma in the least-squares trim (default 2)
    alpha_limit_deg      a trim needing a larger |alpha| is rejected as too slow (default 30)
    [[trim.controls]]    the properties the least-squares trim adjusts:
        property*, min*, max*, guess (default mid-range), guess_property, mirror

    [inputs.<name>]
    property*       JSBSim property a controller writes
    unit*           e.g. "norm", "rad"
    min*, max*      limits, in unit
    rate_limit*     rate limit, unit/s
    step            linearisation step, unit (default 1e-3 of the range)
    mirror          more properties written with the same value (e.g. the second throttle)
    backlash        width of the hysteresis between this command and its surface, in unit (default 0):
                    after a reversal the surface stays put until the command has moved this far back;
                    the Python flight runner writes the input through its inverse
                    (:class:`~flightsmc.flight.backlash.BacklashInverse`); the JSBSim-XML runner refuses it
    description

    [outputs.<name>]
    property*       JSBSim property the output reads (y = scale * property)
    unit*
    scale           default 1
    description

    [channels.<name>]
    states*         names from :data:`STATE_UNITS`
    inputs*, outputs*   names from [inputs] and [outputs]
    reduce_order    optional model-reduction order (see :func:`flightsmc.flight.linearise.reduce_triple`)
    reduce_method   "balanced" (truncation, default) | "residualise"
    fcs             "in_plant" | "bypass" (default: [fcs].in_plant)
    steps           {state = step} overriding the default linearisation steps (state's unit)
    nonsmooth       "raise" (default) | "secant": what a failed step-halving check does
    engine_lag      true: append an engine state through which engine_input acts, its lag identified
                    at the trim point (see :mod:`flightsmc.flight.engine`); needs engine_steady_state
    engine_input    the input that acts through the lag (default "throttle"; engine_lag only)
    engine_output   the output that measures the engine, e.g. thrust (default "thrust"; engine_lag only)
    engine_lag_step size of the identification steps, engine_input's unit (default 5 % of its range)
    description

    [flight_points]
    default*        list of flight-point strings (see :mod:`flightsmc.flight.flightpoint`)
    envelope        a default grid string

    [envelope_limits]   optional: where a flight of this aircraft ends as diverged or departed, over the
                    defaults of :class:`~flightsmc.flight.envelope.Envelope`: alpha_limits_deg, nz_limits
                    ([lo, hi]), min_agl_ft, bank_limit_deg, pitch_limits_deg, body_rate_limit_dps,
                    speed_limits_fps, altitude_limits_ft

Over 600 lines for a reason: about a quarter of it is this schema, written once here beside the
parser that enforces it, so that the two cannot drift apart.
"""

from __future__ import annotations

import hashlib
import os
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..catalogue import aircraft_dir
from ..errors import AircraftError, FlightPointError, FlightSmcError
from ..safe_io import expect, plain_name
from ..tables import TomlTable
from .envelope import Envelope, parse_envelope
from .flightpoint import FlightPoint, parse_flight_point, parse_grid

__all__ = [
    "STATE_UNITS",
    "CATALOGUE_DIR",
    "InputSpec",
    "OutputSpec",
    "TrimControl",
    "TrimSpec",
    "FcsSpec",
    "SpinupSpec",
    "Channel",
    "Aircraft",
    "catalogue",
    "search_path",
    "find_aircraft_file",
    "own_file",
    "load_aircraft",
    "aircraft_from_text",
    "aircraft_of",
]

STATE_UNITS: dict[str, str] = {
    "u": "ft/s",
    "v": "ft/s",
    "w": "ft/s",
    "vt": "ft/s",
    "alpha": "rad",
    "beta": "rad",
    "p": "rad/s",
    "q": "rad/s",
    "r": "rad/s",
    "phi": "rad",
    "theta": "rad",
    "psi": "rad",
    "h": "ft",
}
"""States a channel may name, with their units: body velocities u, v, w; true airspeed vt,
angle of attack alpha and sideslip beta (an alternative to u, v, w); body rates p, q, r; Euler
angles phi, theta, psi; altitude h. A channel must not mix vt/alpha/beta with u/v/w."""

CATALOGUE_DIR = aircraft_dir()  # the wheel's copy, or the checkout's aircraft/ (flightsmc.catalogue)
"""Directory searched for ``<name>.toml`` when an aircraft is given by name
(``$FLIGHTSMC_AIRCRAFT_DIR`` overrides the repository's ``aircraft/``)."""

FCS_CHOICES = ("in_plant", "bypass")


@dataclass(frozen=True)
class InputSpec:
    """A control input: the JSBSim property a controller writes, its unit and limits."""

    name: str
    property: str
    unit: str
    min: float
    max: float
    rate_limit: float
    step: float
    mirror: tuple[str, ...] = ()
    description: str = ""
    backlash: float = 0.0

    @property
    def properties(self) -> tuple[str, ...]:
        """Every property written with this input's value (the main one first)."""
        return (self.property,) + self.mirror


@dataclass(frozen=True)
class OutputSpec:
    """A measured output ``y = scale * property``."""

    name: str
    property: str
    unit: str
    scale: float = 1.0
    description: str = ""


@dataclass(frozen=True)
class TrimControl:
    """A property the least-squares trim adjusts, with its bounds and first guess."""

    property: str
    min: float
    max: float
    guess: float
    guess_property: str | None = None
    mirror: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrimSpec:
    """How an aircraft is trimmed (see the module docstring for the keys)."""

    method: str = "auto"
    fgtrim_mode: int = 1
    tolerance: float = 1e-3
    moment_scale: float = 30.0
    attitude_limit_deg: float = 45.0
    theta_guess_deg: float = 2.0
    alpha_limit_deg: float = 30.0
    controls: tuple[TrimControl, ...] = ()


@dataclass(frozen=True)
class FcsSpec:
    """Whether the model's own flight control system is part of the plant, and how to bypass it."""

    in_plant: bool = True
    bypass: Mapping[str, float] = field(default_factory=dict)
    description: str = ""

    @property
    def default(self) -> str:
        """``"in_plant"`` or ``"bypass"``."""
        return "in_plant" if self.in_plant else "bypass"


@dataclass(frozen=True)
class SpinupSpec:
    """A ground run before the flight IC (rotor spin-up): duration, s; height above ground, ft."""

    duration_s: float
    agl_ft: float
    properties: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Channel:
    """A named subset of states, inputs and outputs that is linearised into one design triple."""

    name: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    reduce_order: int | None = None
    reduce_method: str = "balanced"
    fcs: str | None = None
    steps: Mapping[str, float] = field(default_factory=dict)
    nonsmooth: str = "raise"
    engine_lag: bool = False
    engine_input: str = "throttle"
    engine_output: str = "thrust"
    engine_lag_step: float | None = None
    description: str = ""


@dataclass(frozen=True)
class Aircraft:
    """A validated catalogue entry. Build with :func:`load_aircraft`."""

    name: str
    model: str
    path: Path
    description: str
    dt_s: float
    settle_frames: int
    engine_steady_state: bool
    properties: Mapping[str, float]
    fcs: FcsSpec
    spinup: SpinupSpec | None
    trim: TrimSpec
    inputs: Mapping[str, InputSpec]
    outputs: Mapping[str, OutputSpec]
    channels: Mapping[str, Channel]
    flight_points: tuple[FlightPoint, ...]
    envelope: str | None = None
    text: str = ""
    envelope_limits: Envelope = field(default_factory=Envelope)

    @property
    def sha256(self) -> str:
        """SHA-256 of the TOML text the entry was read from (:attr:`text`)."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def record(self) -> dict[str, str]:
        """The copy of this entry a triple carries (``operating_point["aircraft_file"]``): its file name,
        TOML text and hash, so that a design made from a user's own file flies anywhere
        (:func:`aircraft_of`)."""
        return {"name": self.path.name, "sha256": self.sha256, "toml": self.text}

    def channel(self, name: str | Channel) -> Channel:
        """The channel called ``name``.

        Raises
        ------
        AircraftError
            If the aircraft has no such channel; the message lists the channels it has.
        """
        if isinstance(name, Channel):
            return name
        if name not in self.channels:
            raise AircraftError(
                f"{self.path}: aircraft {self.name!r} has no channel {name!r}; "
                f"its channels are {sorted(self.channels)}"
            )
        return self.channels[name]

    def check_fits(self, plant: Any, channel: str | Channel, error: type[FlightSmcError]) -> Channel:
        """The channel, once ``plant`` (a design's triple without integral-action states) is known to be
        made for this aircraft (``operating_point.aircraft``, when it says) and for the channel's signals.

        Raises
        ------
        error
            Naming what differs (the aircraft, or the inputs and outputs against the channel's).
        AircraftError
            If the aircraft has no such channel.
        """
        other = (plant.operating_point or {}).get("aircraft")
        if other is not None and other != self.name:
            raise error(f"the design was made for aircraft {other!r}, not {self.name!r}")
        ch = self.channel(channel)
        if tuple(plant.inputs) != tuple(ch.inputs) or tuple(plant.outputs) != tuple(ch.outputs):
            raise error(
                f"the design's inputs {list(plant.inputs)} and outputs {list(plant.outputs)} do not match "
                f"channel {ch.name!r} of {self.name!r} (inputs {list(ch.inputs)}, outputs {list(ch.outputs)})"
            )
        return ch

    def input_properties(self, channel: str | Channel) -> dict[str, str]:
        """``{input name: JSBSim property a controller writes}`` for a channel, in input order."""
        ch = self.channel(channel)
        return {name: self.inputs[name].property for name in ch.inputs}

    def output_properties(self, channel: str | Channel) -> dict[str, str]:
        """``{output name: JSBSim property it reads}`` for a channel, in output order."""
        ch = self.channel(channel)
        return {name: self.outputs[name].property for name in ch.outputs}

    def fcs_properties(self, fcs: str | None) -> dict[str, float]:
        """The properties applied for an FCS choice (``bypass`` settings, or none).

        Raises
        ------
        AircraftError
            On an unknown choice, or ``"bypass"`` when the aircraft has no bypass.
        """
        choice = self.fcs.default if fcs is None else fcs
        if choice not in FCS_CHOICES:
            raise AircraftError(f"fcs={choice!r}: expected one of {list(FCS_CHOICES)}")
        if choice == "in_plant":
            return {}
        if not self.fcs.bypass:
            raise AircraftError(
                f"{self.path}: aircraft {self.name!r} defines no [fcs].bypass properties, so "
                "fcs='bypass' is not available; use fcs='in_plant'"
            )
        return dict(self.fcs.bypass)


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------
_REQ = object()


class _Table(TomlTable):
    """A table of an aircraft file: :class:`~flightsmc.tables.TomlTable` in the catalogue's wording
    (``<file>: [<table>]: key 'min': expected a number ...``); a key is required unless given a default."""

    error = AircraftError
    finite = False

    def prefix(self) -> str:
        return f"{self.path}: [{self.where}]: "

    def not_a_table_text(self, data: Any) -> str:
        return f"expected a table, got {type(data).__name__}"

    def missing_text(self, k: str) -> str:
        return f"missing key {k!r}"

    def type_text(self, k: str, kinds: tuple[type, ...], value: Any) -> str:
        if isinstance(value, bool):
            return f"key {k!r}: expected {_kind_name(kinds)}, got a boolean"
        return f"key {k!r}: expected {_kind_name(kinds)}, got {type(value).__name__} {value!r}"

    def unknown_text(self, k: str, allowed: Iterable[str]) -> str:
        return f"unknown key {k!r}; allowed keys are {sorted(allowed)}"

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = _REQ) -> Any:
        return super().get(key, kind, None if default is _REQ else default, required=default is _REQ)

    def table(self, key: str, default: Any = _REQ) -> _Table | None:
        if key not in self.data:
            self.used.add(key)
            if default is _REQ:
                self.fail(f"missing table {key!r}")
            return None
        return self.sub(key, where=key if self.where == "top level" else None)

    def strings(self, key: str, default: Any = _REQ) -> tuple[str, ...]:
        value = self.get(key, list, default)
        if value is default and default is not _REQ:
            return tuple(default)
        if not all(isinstance(v, str) and v for v in value):
            self.fail(f"key {key!r}: expected a list of non-empty strings, got {value!r}")
        return tuple(value)

    def numbers_map(self, key: str | None = None) -> dict[str, float]:
        data = self.data if key is None else self.get(key, dict, {})
        out = {}
        for k, v in data.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                self.fail(f"property {k!r}: expected a number, got {v!r}")
            out[str(k)] = float(v)
        if key is None:
            self.used.update(data)
        return out


def _kind_name(kinds: tuple[type, ...]) -> str:
    names = {str: "a string", float: "a number", int: "an integer", bool: "true/false",
             list: "a list", dict: "a table"}
    return " or ".join(names.get(k, k.__name__) for k in kinds)


def _input(name: str, t: _Table) -> InputSpec:
    lo, hi = t.get("min", float), t.get("max", float)
    if not lo < hi:
        t.fail(f"min={lo} must be below max={hi}")
    rate = t.get("rate_limit", float)
    if rate <= 0:
        t.fail(f"rate_limit={rate} must be positive (unit/s)")
    step = t.get("step", float, 1e-3 * (hi - lo))
    if step <= 0:
        t.fail(f"step={step} must be positive")
    backlash = t.get("backlash", float, 0.0)
    if not 0.0 <= backlash < 0.5 * (hi - lo):
        t.fail(f"backlash={backlash} must be >= 0 and below half the range {hi - lo} (unit)")
    spec = InputSpec(
        name=name, property=t.get("property", str), unit=t.get("unit", str), min=lo, max=hi,
        rate_limit=rate, step=step, mirror=t.strings("mirror", ()),
        description=t.get("description", str, ""), backlash=backlash,
    )
    t.done()
    return spec


def _output(name: str, t: _Table) -> OutputSpec:
    spec = OutputSpec(
        name=name, property=t.get("property", str), unit=t.get("unit", str),
        scale=t.get("scale", float, 1.0), description=t.get("description", str, ""),
    )
    if spec.scale == 0:
        t.fail("scale must not be zero")
    t.done()
    return spec


def _channel(name: str, t: _Table, inputs: Mapping[str, InputSpec],
             outputs: Mapping[str, OutputSpec]) -> Channel:
    states, ins, outs = t.strings("states"), t.strings("inputs"), t.strings("outputs")
    for label, names, pool in (("states", states, STATE_UNITS), ("inputs", ins, inputs),
                               ("outputs", outs, outputs)):
        if not names:
            t.fail(f"key {label!r}: expected at least one name")
        for n in names:
            if n not in pool:
                t.fail(f"key {label!r}: unknown name {n!r}; known are {sorted(pool)}")
        if len(set(names)) != len(names):
            t.fail(f"key {label!r}: duplicate names in {list(names)}")
    if {"vt", "alpha", "beta"} & set(states) and {"u", "v", "w"} & set(states):
        t.fail("key 'states': mixes wind-axis (vt, alpha, beta) and body (u, v, w) velocity "
               "states; choose one set")
    order = t.get("reduce_order", int, None)
    if order is not None and not 0 < order < len(states):
        t.fail(f"reduce_order={order} must be between 1 and {len(states) - 1}")
    method = t.get("reduce_method", str, "balanced")
    if method not in ("balanced", "residualise"):
        t.fail(f"reduce_method={method!r}: expected 'balanced' or 'residualise'")
    fcs = t.get("fcs", str, None)
    if fcs is not None and fcs not in FCS_CHOICES:
        t.fail(f"fcs={fcs!r}: expected one of {list(FCS_CHOICES)}")
    steps = t.numbers_map("steps")
    for key, value in steps.items():
        if key not in states:
            t.fail(f"key 'steps': {key!r} is not a state of the channel {list(states)}")
        if value <= 0:
            t.fail(f"key 'steps': step of {key!r} must be positive")
    nonsmooth = t.get("nonsmooth", str, "raise")
    if nonsmooth not in ("raise", "secant"):
        t.fail(f"nonsmooth={nonsmooth!r}: expected 'raise' or 'secant'")
    engine_lag = t.get("engine_lag", bool, False)
    engine_input = t.get("engine_input", str, None)
    engine_output = t.get("engine_output", str, None)
    engine_step = t.get("engine_lag_step", float, None)
    if not engine_lag:
        given = [k for k, v in (("engine_input", engine_input), ("engine_output", engine_output),
                                ("engine_lag_step", engine_step)) if v is not None]
        if given:
            t.fail(f"key {given[0]!r} applies only with engine_lag = true")
    engine_input = engine_input or "throttle"
    engine_output = engine_output or "thrust"
    if engine_lag:
        if engine_input not in ins:
            t.fail(f"engine_lag: engine_input {engine_input!r} is not an input of the channel {list(ins)}")
        if engine_output not in outs:
            t.fail(f"engine_lag: engine_output {engine_output!r} is not an output of the channel {list(outs)}; "
                   "the engine state must be measured (rank(CB) = m), e.g. thrust from forces/fbx-prop-lbs")
        if engine_step is not None:
            span = inputs[engine_input].max - inputs[engine_input].min
            if not 0 < engine_step < span:
                t.fail(f"engine_lag_step={engine_step} must be in (0, {span:g}) ({engine_input!r} range)")
    ch = Channel(name=name, states=states, inputs=ins, outputs=outs, reduce_order=order,
                 reduce_method=method, fcs=fcs, steps=steps, nonsmooth=nonsmooth, engine_lag=engine_lag,
                 engine_input=engine_input, engine_output=engine_output, engine_lag_step=engine_step,
                 description=t.get("description", str, ""))
    t.done()
    return ch


def _trim(t: _Table | None) -> TrimSpec:
    if t is None:
        return TrimSpec()
    method = t.get("method", str, "auto")
    if method not in ("fgtrim", "least_squares", "auto"):
        t.fail(f"method={method!r}: expected 'fgtrim', 'least_squares' or 'auto'")
    raw = t.get("controls", list, [])
    controls = []
    for i, item in enumerate(raw):
        c = _Table(item, f"{t.where}.controls[{i}]", t.path)
        lo, hi = c.get("min", float), c.get("max", float)
        if not lo < hi:
            c.fail(f"min={lo} must be below max={hi}")
        guess = c.get("guess", float, 0.5 * (lo + hi))
        if not lo <= guess <= hi:
            c.fail(f"guess={guess} is outside [{lo}, {hi}]")
        controls.append(TrimControl(property=c.get("property", str), min=lo, max=hi, guess=guess,
                                    guess_property=c.get("guess_property", str, None),
                                    mirror=c.strings("mirror", ())))
        c.done()
    if method != "fgtrim" and not controls:
        t.fail(f"method={method!r} needs [[trim.controls]] for the least-squares trim")
    spec = TrimSpec(method=method, fgtrim_mode=t.get("fgtrim_mode", int, 1),
                    tolerance=t.get("tolerance", float, 1e-3),
                    moment_scale=t.get("moment_scale", float, 30.0),
                    attitude_limit_deg=t.get("attitude_limit_deg", float, 45.0),
                    theta_guess_deg=t.get("theta_guess_deg", float, 2.0),
                    alpha_limit_deg=t.get("alpha_limit_deg", float, 30.0),
                    controls=tuple(controls))
    if spec.tolerance <= 0:
        t.fail("tolerance must be positive")
    t.done()
    return spec


def parse_aircraft(data: Mapping[str, Any], path: Path, source_text: str = "") -> Aircraft:
    top = _Table(data, "", path)
    top.where = "top level"
    head = top.table("aircraft")
    name = head.get("name", str)
    model = head.get("model", str)
    for key, value in (("name", name), ("model", model)):
        try:  # both name files and folders: a path here could reach anywhere (issue 14, defect 1)
            plain_name(value, f"key {key!r} (a JSBSim model is one folder of its aircraft/ tree)"
                       if key == "model" else f"key {key!r}", AircraftError)
        except AircraftError as exc:
            head.fail(str(exc))
    description = head.get("description", str, "")
    dt_s = head.get("dt_s", float, 1.0 / 120.0)
    if not 0 < dt_s <= 0.1:
        head.fail(f"dt_s={dt_s} must be in (0, 0.1] s")
    settle = head.get("settle_frames", int, 3)
    if settle < 1:
        head.fail("settle_frames must be at least 1")
    steady = head.get("engine_steady_state", bool, True)
    head.done()

    props_t = top.table("properties", None)
    properties = props_t.numbers_map() if props_t is not None else {}
    if props_t is not None:
        props_t.done()

    fcs_t = top.table("fcs", None)
    if fcs_t is None:
        fcs = FcsSpec()
    else:
        fcs = FcsSpec(in_plant=fcs_t.get("in_plant", bool, True), bypass=fcs_t.numbers_map("bypass"),
                      description=fcs_t.get("description", str, ""))
        fcs_t.done()
        if not fcs.in_plant and not fcs.bypass:
            fcs_t.fail("in_plant=false needs bypass properties")

    spin_t = top.table("spinup", None)
    spinup = None
    if spin_t is not None:
        spinup = SpinupSpec(duration_s=spin_t.get("duration_s", float), agl_ft=spin_t.get("agl_ft", float),
                            properties=spin_t.numbers_map("properties"))
        spin_t.done()

    trim = _trim(top.table("trim", None))
    env_t = top.table("envelope_limits", None)
    limits = Envelope()
    if env_t is not None:
        limits = parse_envelope(dict(env_t.data), f"{path}: [envelope_limits]", AircraftError)
        env_t.used.update(env_t.data)
        env_t.done()

    inputs_t = top.table("inputs")
    inputs = {}
    for key in inputs_t.data:
        inputs[key] = _input(key, inputs_t.table(key))
    inputs_t.done()
    if not inputs:
        inputs_t.fail("expected at least one input")

    outputs_t = top.table("outputs")
    outputs = {}
    for key in outputs_t.data:
        outputs[key] = _output(key, outputs_t.table(key))
        if key in STATE_UNITS and outputs[key].unit != STATE_UNITS[key]:
            outputs_t.fail(f"output {key!r} shares a state's name but has unit {outputs[key].unit!r}, "
                           f"not {STATE_UNITS[key]!r}; rename it or fix the unit")
    outputs_t.done()
    if not outputs:
        outputs_t.fail("expected at least one output")

    ch_t = top.table("channels")
    for key in ch_t.data:
        try:
            plain_name(key, "channel name", AircraftError)
        except AircraftError as exc:
            ch_t.fail(str(exc))
    channels = {key: _channel(key, ch_t.table(key), inputs, outputs) for key in list(ch_t.data)}
    ch_t.done()
    if not channels:
        ch_t.fail("expected at least one channel")
    lagged = [key for key, ch in channels.items() if ch.engine_lag]
    if lagged and not steady:
        ch_t.fail(f"channel {lagged[0]!r} has engine_lag = true but [aircraft].engine_steady_state is false: "
                  "the lag is identified from steps off the steady-state engine; set engine_steady_state = true")

    fp_t = top.table("flight_points")
    points = []
    for text in fp_t.strings("default"):
        try:
            points.append(parse_flight_point(text))
        except FlightPointError as exc:
            fp_t.fail(f"key 'default': {exc}")
    envelope = fp_t.get("envelope", str, None)
    if envelope is not None:
        try:
            parse_grid(envelope)
        except FlightPointError as exc:
            fp_t.fail(f"key 'envelope': {exc}")
    fp_t.done()
    top.done()

    return Aircraft(name=name, model=model, path=path, description=description, dt_s=dt_s,
                    settle_frames=settle, engine_steady_state=steady, properties=properties,
                    fcs=fcs, spinup=spinup, trim=trim, inputs=inputs, outputs=outputs,
                    channels=channels, flight_points=tuple(points), envelope=envelope, text=source_text,
                    envelope_limits=limits)


def catalogue(directory: str | Path | None = None) -> list[str]:
    """Names of the aircraft in the catalogue directory (``aircraft/*.toml``)."""
    d = Path(directory) if directory is not None else CATALOGUE_DIR
    return sorted(p.stem for p in d.glob("*.toml"))


def search_path() -> list[Path]:
    """The folders an aircraft given by name is looked for in, in order: the shipped catalogue
    (:data:`CATALOGUE_DIR`), then each folder of ``$FLIGHTSMC_AIRCRAFT_PATH`` (separated as ``PATH`` is),
    which adds a user's own files to it."""
    extra = [Path(p) for p in os.environ.get("FLIGHTSMC_AIRCRAFT_PATH", "").split(os.pathsep) if p.strip()]
    return [CATALOGUE_DIR, *extra]


def find_aircraft_file(name: str) -> Path | None:
    """The first ``<name>.toml`` on :func:`search_path`, or None."""
    for folder in search_path():
        candidate = folder / f"{name}.toml"
        if candidate.is_file():
            return candidate
    return None


def own_file(aircraft: Aircraft) -> str:
    """The entry's file when loading ``aircraft.name`` would not find it (a user's own file off the search
    path, or one that shadows another of its name), else ``""``."""
    if not aircraft.path.is_file():
        return ""
    found = find_aircraft_file(aircraft.name)
    same = found is not None and found.resolve() == aircraft.path.resolve()
    return "" if same else str(aircraft.path.resolve())


def _unknown(source: str, path: Path | None = None) -> AircraftError:
    where = f"no file {path}" if path is not None else "no such file on the search path " + ", ".join(
        str(p) for p in search_path())
    return AircraftError(f"unknown aircraft {source!r}: {where}; the catalogue has {catalogue()}. Give the path of "
                         "its .toml file (--aircraft FILE), or add its folder to FLIGHTSMC_AIRCRAFT_PATH "
                         "(flightsmc aircraft new MODEL writes one from a JSBSim model)")


def load_aircraft(source: str | Path | Aircraft) -> Aircraft:
    """Load and validate a catalogue file, given by path or by name (``"f16"``).

    Parameters
    ----------
    source : str or Path or Aircraft
        A path to a ``.toml`` file, or the name of a file on :func:`search_path`.

    Raises
    ------
    AircraftError
        If the file does not exist (the message lists the catalogue and says how to point at a file), is
        not TOML, or breaks the schema (the message names the file and the key). The JSBSim model itself
        is only checked when a session is opened (:func:`flightsmc.flight.fdm.new_session`).
    """
    if isinstance(source, Aircraft):
        return source
    expect(source, (str, os.PathLike), "aircraft", AircraftError,
           hint=f"a catalogue name such as 'f16' or a .toml path; the catalogue has {catalogue()}")
    path: Path | None = Path(source)
    if path.suffix != ".toml" and not path.exists():
        plain_name(str(source), "an aircraft given by name (not a .toml path)", AircraftError)
        path = find_aircraft_file(str(source))
        if path is None:
            raise _unknown(str(source))
    if not path.is_file():
        raise _unknown(str(source), path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, "strerror", None) or exc
        raise AircraftError(f"{path}: cannot read the aircraft file ({why})") from None
    return aircraft_from_text(text, path)


def aircraft_from_text(text: str, path: Path) -> Aircraft:
    """Parse and validate catalogue TOML ``text``; ``path`` names it in messages (and is the entry's
    :attr:`Aircraft.path`).

    Raises
    ------
    AircraftError
        As :func:`load_aircraft`.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise AircraftError(f"{path}: not valid TOML ({exc})") from None
    return parse_aircraft(data, path, text)


def aircraft_of(operating_point: Mapping[str, Any], override: str | Path | Aircraft | None = None, *,
                source: str = "the design") -> Aircraft:
    """The aircraft a triple (or a design) was made from: ``override`` when given, else the entry found
    by its name when it is the same file (same hash) as the copy the triple carries
    (``operating_point["aircraft_file"]``, :meth:`Aircraft.record`), else that copy, else the entry found
    by its name.

    Raises
    ------
    AircraftError
        If the operating point names no aircraft, or the aircraft is found neither by name nor as a copy
        (the message says how to point at a file).
    """
    if override is not None:
        return load_aircraft(override)
    name = operating_point.get("aircraft")
    if not isinstance(name, str) or not name:
        raise AircraftError(f"{source}: its triple names no aircraft (operating_point.aircraft): it was not "
                            "linearised from a catalogue aircraft; give --aircraft FILE")
    plain_name(name, f"{source}: operating_point.aircraft", AircraftError)  # a name, never a path
    copy = operating_point.get("aircraft_file")
    if isinstance(copy, Mapping) and isinstance(copy.get("toml"), str):
        found = find_aircraft_file(name)
        if found is not None:
            entry = load_aircraft(found)
            if entry.sha256 == copy.get("sha256"):
                return entry
        file_name = plain_name(str(copy.get("name", f"{name}.toml")), f"{source}: aircraft_file.name", AircraftError)
        label = Path(f"{source}'s copy of {file_name}")
        entry = aircraft_from_text(copy["toml"], label)
        if entry.name != name:
            raise AircraftError(f"{source}: its copy of the aircraft file is of {entry.name!r}, not {name!r}")
        return entry
    return load_aircraft(name)
