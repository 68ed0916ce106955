"""A catalogue file drafted from a JSBSim model: ``flightsmc aircraft new MODEL``.

One job: JSBSim model -> catalogue TOML text (the schema is :mod:`flightsmc.flight.aircraft`'s
docstring). Two steps, each usable alone:

:func:`read_model` (the XML only)
    Parses ``aircraft/<model>/<model>.xml`` and the ``<system file=...>`` files it includes (the
    model's ``Systems/`` folder, then the root's ``systems/``): the pilot command properties the
    flight control system reads for elevator, aileron, rudder and flaps, the engines (one
    throttle command each, ``fcs/throttle-cmd-norm[i]``), whether the gear retracts. For each
    command it follows the components that take it (summers, gains, ``aerosurface_scale``,
    filters, ``actuator``, ``kinematic``), multiplying their static gains, and keeps what the FCS
    declares: the ``<clipto>`` of a component fed by the command alone (or the ``<domain>`` of an
    ``aerosurface_scale``), as the command's limits; an actuator's ``<rate_limit>`` or a
    kinematic's travel rate, divided by the gain from the command to it, as the command's rate
    limit (the smallest when several surfaces are driven). What it does not find is a
    :class:`Finding` with ``source=None``: a guess, written with a comment that says so.
:func:`scaffold` (loads the model in JSBSim)
    Builds the draft, trims it over a coarse grid of calibrated airspeeds and altitudes chosen
    from the stall speed of the model's weight and wing area (:data:`CL_MAX_GUESS`), keeps the
    points that trim comfortably (alpha, throttle margin) as the default flight points and
    envelope, and measures the thrust slope ``dT/dthrottle`` at the first of them (throttle steps
    of +-:data:`THRUST_STEP`, engines at steady state) for the ``thrust`` output's scale, as the
    shipped files set it (``scale = 1 / (dT/dthrottle)``, two significant figures: about throttle
    units). :attr:`Scaffold.text` is the TOML file; every guess and everything to check is a
    comment in it.

The channels are the shipped files' standard four (``longitudinal``, ``longitudinal_att``,
``lateral``, ``lateral_full``), with their states, inputs and outputs.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import jsbsim

from ..errors import AircraftError, FlightSmcError
from ..safe_io import confined, plain_name

__all__ = [
    "COMMANDS",
    "CL_MAX_GUESS",
    "THRUST_STEP",
    "Finding",
    "Command",
    "ModelFacts",
    "GridTrim",
    "Scaffold",
    "jsbsim_root",
    "jsbsim_models",
    "read_model",
    "draft_text",
    "scaffold",
]

COMMANDS: dict[str, tuple[str, tuple[float, float], float]] = {
    "elevator": ("fcs/elevator-cmd-norm", (-1.0, 1.0), 2.0),
    "aileron": ("fcs/aileron-cmd-norm", (-1.0, 1.0), 2.0),
    "rudder": ("fcs/rudder-cmd-norm", (-1.0, 1.0), 2.0),
    "throttle": ("fcs/throttle-cmd-norm", (0.0, 1.0), 1.0),
}
"""Each catalogue input: the JSBSim pilot command property (FGFCS's own, read by the model's FCS),
and the limits and rate limit (unit/s) guessed when the FCS declares none: the shipped files' values
(a surface from stop to stop in 1 s, the throttle from idle to full in 1 s)."""

CL_MAX_GUESS = 1.4
"""Lift coefficient assumed for the stall speed from which the trim grid is chosen (a clean wing)."""

THRUST_STEP = 0.02
"""Throttle step (norm) of the thrust-slope measurement, as in the shipped files' descriptions."""

# The trim grid: multiples of the clean stall speed, and altitudes (ft), by engine kind
_SPEED_FACTORS = {"piston": (1.4, 1.7, 2.0, 2.4), "turbine": (1.5, 2.0, 2.6, 3.4)}
_ALTITUDES = {"piston": (3000.0, 7000.0), "turbine": (10000.0, 20000.0)}
_ALPHA_MAX_DEG = 10.0  # a default point needs a comfortable angle of attack ...
_THROTTLE_MARGIN = 0.05  # ... and throttle authority both ways (norm)
_SIGNS = re.compile(r"^\s*-\s*")


# --------------------------------------------------------------------------------------------
# What the XML says
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Finding:
    """A value for the catalogue file and where it came from: ``source`` names the XML element
    (``"actuator 'fcs/left-aileron-actuator' <rate_limit> 1.57"``), ``None`` marks a guess."""

    value: float
    source: str | None = None


@dataclass(frozen=True)
class Command:
    """A pilot command the model's FCS reads, with its limits and rate limit (command units)."""

    name: str
    property: str
    mirror: tuple[str, ...]
    min: Finding
    max: Finding
    rate_limit: Finding
    used: bool
    surfaces: tuple[str, ...] = ()


@dataclass(frozen=True)
class ModelFacts:
    """What :func:`read_model` found in a model's XML (see the module docstring)."""

    model: str
    root: Path
    xml: Path
    description: str
    commands: Mapping[str, Command]
    engines: tuple[str, ...]
    engine_kind: str
    retractable_gear: bool
    flaps: bool
    pitch_trim: bool
    mixture: bool
    notes: tuple[str, ...] = ()


def jsbsim_root(root: str | Path | None = None) -> Path:
    """``root``, or the installed JSBSim's data (``jsbsim.get_default_root_dir()``)."""
    return Path(root) if root is not None else Path(jsbsim.get_default_root_dir())


def jsbsim_models(root: str | Path | None = None) -> list[str]:
    """The models of a JSBSim root: folders of ``aircraft/`` holding ``<folder>.xml`` with an ``<fdm_config>``."""
    folder = jsbsim_root(root) / "aircraft"
    names = []
    for d in sorted(folder.iterdir()) if folder.is_dir() else ():
        xml = d / f"{d.name}.xml"
        if xml.is_file():
            try:
                head = xml.read_text(encoding="utf-8", errors="replace")[:4000]
            except OSError:
                continue
            if "<fdm_config" in head:
                names.append(d.name)
    return names


def _model_xml(model: str, root: Path) -> Path:
    plain_name(model, "JSBSim model", AircraftError)
    folder = root / "aircraft"
    path = confined(folder, model, f"{model}.xml", what="JSBSim model", error=AircraftError)
    if not path.is_file():
        known = jsbsim_models(root)
        close = [m for m in known if m.lower() == model.lower()]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise AircraftError(f"no JSBSim model {model!r} in {folder}{hint}; the models there are: {', '.join(known)}")
    return path


def _parse(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise AircraftError(f"{path}: cannot read the JSBSim XML ({exc})") from None


def _include(name: str, model_dir: Path, root: Path) -> Path | None:
    """The file of ``<system file="name">`` as JSBSim finds it: the model's Systems/, then the root's systems/."""
    file = name if name.endswith(".xml") else f"{name}.xml"
    for folder in (model_dir / "Systems", model_dir, root / "systems"):
        if (folder / file).is_file():
            return folder / file
    return None


def _number(text: str | None) -> float | None:
    try:
        return float((text or "").strip())
    except ValueError:
        return None


def _property_name(name: str) -> str:
    """The property a component named ``name`` writes (JSBSim: ``fcs/`` + the name lowercased, spaces to ``-``)."""
    if "/" in name:
        return name.strip()
    text = re.sub(r"\s+", "-", name.strip().lower())
    return "fcs/" + re.sub(r"[^a-z0-9_.\-\[\]]", "", text)


@dataclass(frozen=True)
class _Component:
    kind: str
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    element: ET.Element = field(repr=False)


def _components(trees: Iterable[ET.Element]) -> list[_Component]:
    out = []
    for tree in trees:
        for channel in tree.iter("channel"):
            for el in channel:
                name = el.get("name")
                if not name or not isinstance(el.tag, str):
                    continue
                inputs = tuple(_SIGNS.sub("", (i.text or "")).strip() for i in el.findall("input"))
                outputs = (_property_name(name),) + tuple((o.text or "").strip() for o in el.findall("output"))
                out.append(_Component(el.tag, name, inputs, outputs, el))
    return out


def _static_gain(c: _Component) -> float | None:
    """|output| per unit of input at most, for the components whose static gain the XML states; ``None`` otherwise."""
    el = c.element
    gain = _number(el.findtext("gain")) if el.find("gain") is not None else 1.0
    if gain is None:
        return None
    if c.kind in ("summer", "actuator", "lag_filter", "lead_lag_filter", "second_order_filter", "sensor",
                  "kinematic"):
        return abs(gain)
    if c.kind == "pure_gain":
        return abs(gain)
    if c.kind == "aerosurface_scale":
        lo, hi = _bounds(el.find("range"), (-1.0, 1.0))
        dlo, dhi = _bounds(el.find("domain"), (-1.0, 1.0))
        if None in (lo, hi, dlo, dhi) or dlo == 0 or dhi == 0:
            return None
        return abs(gain) * max(abs(lo / dlo), abs(hi / dhi))
    if c.kind == "scheduled_gain":
        data = el.findtext("table/tableData")
        values = [_number(v) for v in (data or "").split()]
        if not values or None in values:
            return None
        # table rows are "x  gain" (one independent variable): the gains are every second number
        gains = values[1::2]
        return abs(gain) * max(abs(g) for g in gains) if gains else None
    return None


def _bounds(el: ET.Element | None, default: tuple[float, float]) -> tuple[float | None, float | None]:
    if el is None:
        return default
    return _number(el.findtext("min")), _number(el.findtext("max"))


def _rate(c: _Component) -> tuple[float, str] | None:
    """The travel rate a component declares (its output's unit per second), with where it says so."""
    el = c.element
    if c.kind == "actuator":
        rates = [(_number(r.text), r.get("sense", "")) for r in el.findall("rate_limit")]
        rates = [(r, s) for r, s in rates if r is not None and r > 0]
        if rates:
            r = min(r for r, _ in rates)
            return r, f"actuator {c.name!r} <rate_limit> {r:g}"
    if c.kind == "kinematic":
        settings = [(_number(s.findtext("position")), _number(s.findtext("time")))
                    for s in el.findall("traverse/setting")]
        if len(settings) >= 2 and all(p is not None and t is not None for p, t in settings):
            steps = [(abs(p1 - p0) / t1) for (p0, _), (p1, t1) in itertools.pairwise(settings) if t1 > 0]
            if steps:
                r = min(steps)
                return r, f"kinematic {c.name!r} <traverse> ({r:g} a second)"
    return None


def _follow(prop: str, components: Sequence[_Component]) -> tuple[Finding | None, Finding | None,
                                                                  Finding | None, tuple[str, ...], bool]:
    """Limits, rate limit and surface properties declared downstream of the command ``prop``."""
    by_input: dict[str, list[_Component]] = {}
    for c in components:
        for i in c.inputs:
            by_input.setdefault(i, []).append(c)
    used = prop in by_input
    lo = hi = rate = None
    surfaces: list[str] = []
    # (property, gain from the command to it, components passed)
    frontier = [(prop, 1.0, 0)]
    seen = {prop}
    while frontier:
        here, gain, depth = frontier.pop(0)
        for c in by_input.get(here, ()):
            if depth == 0 and lo is None:
                clip = c.element.find("clipto")
                if clip is not None and c.kind in ("summer", "pure_gain", "actuator") and len(c.inputs) <= 2:
                    a, b = _bounds(clip, (-1.0, 1.0))
                    if a is not None and b is not None and a < b:
                        what = f"{c.kind} {c.name!r} <clipto> [{a:g}, {b:g}]"
                        lo, hi = Finding(a, what), Finding(b, what)
                elif c.kind == "aerosurface_scale" and c.element.find("domain") is not None:
                    a, b = _bounds(c.element.find("domain"), (-1.0, 1.0))
                    if a is not None and b is not None and a < b:
                        what = f"aerosurface_scale {c.name!r} <domain> [{a:g}, {b:g}]"
                        lo, hi = Finding(a, what), Finding(b, what)
            r = _rate(c)
            if r is not None:
                scale = gain
                if c.kind == "kinematic" and c.element.find("noscale") is None:
                    last = _number(c.element.findtext("traverse/setting[last()]/position"))
                    scale = gain * (abs(last) if last else 1.0)  # the input is normalised, then scaled
                if scale > 0:
                    value = r[0] / scale
                    if rate is None or value < rate.value:
                        rate = Finding(value, f"{r[1]} / {scale:.4g} from the command")
            k = _static_gain(c)
            for out in c.outputs:
                if "-pos-" in out and out not in surfaces:
                    surfaces.append(out)
                if k is not None and out not in seen and depth < 12:
                    seen.add(out)
                    frontier.append((out, gain * k, depth + 1))
    return lo, hi, rate, tuple(surfaces), used


def _engine_kind(files: Sequence[str], model_dir: Path, root: Path) -> str:
    """``"piston"`` when every engine is a piston or electric engine driving a propeller, else ``"turbine"``."""
    kinds = []
    for f in files:
        name = f if f.endswith(".xml") else f"{f}.xml"
        for folder in (model_dir / "Engines", model_dir, root / "engine"):
            if (folder / name).is_file():
                kinds.append(_parse(folder / name).tag)
                break
        else:
            kinds.append("unknown")
    return "piston" if kinds and all(k in ("piston_engine", "electric_engine") for k in kinds) else "turbine"


def read_model(model: str, root: str | Path | None = None) -> ModelFacts:
    """What a JSBSim model's XML declares for a catalogue file (no JSBSim run).

    Parameters
    ----------
    model : str
        A model of ``<root>/aircraft/`` (a plain name, e.g. ``"T38"``).
    root : path, optional
        A JSBSim root folder (``aircraft/``, ``engine/``, ``systems/``); the installed JSBSim's when ``None``.

    Raises
    ------
    AircraftError
        If there is no such model (the message lists the models of the root) or its XML does not parse.
    """
    base = jsbsim_root(root)
    xml = _model_xml(model, base)
    top = _parse(xml)
    if top.tag != "fdm_config":
        raise AircraftError(f"{xml}: not a JSBSim aircraft (root element <{top.tag}>, expected <fdm_config>)")
    notes: list[str] = []
    trees = [top]
    for el in list(top.iter("system")) + list(top.iter("flight_control")) + list(top.iter("autopilot")):
        if el.get("file"):
            path = _include(el.get("file"), xml.parent, base)
            if path is None:
                notes.append(f"the system file {el.get('file')!r} was not found: its components were not read")
            else:
                trees.append(_parse(path))
    components = _components(trees)
    engines = tuple(e.get("file", "?") for e in top.iter("engine"))
    gear = any((c.findtext("retractable") or "").strip() == "1" for c in top.iter("contact")
               if c.get("type", "").upper() == "BOGEY")
    all_inputs = {i for c in components for i in c.inputs}
    commands = {}
    for name, (prop, (lo_guess, hi_guess), rate_guess) in COMMANDS.items():
        mirror: tuple[str, ...] = ()
        if name == "throttle":
            mirror = tuple(f"{prop}[{i}]" for i in range(1, len(engines)))
        lo, hi, rate, surfaces, used = _follow(prop, components)
        commands[name] = Command(
            name=name, property=prop, mirror=mirror,
            min=lo or Finding(lo_guess), max=hi or Finding(hi_guess), rate_limit=rate or Finding(rate_guess),
            used=used or name == "throttle", surfaces=surfaces,
        )
        if not used and name != "throttle":
            notes.append(f"no FCS component reads {prop}: check that the {name} moves a surface")
    return ModelFacts(
        model=model, root=base, xml=xml,
        description=(top.get("name") or model).strip(),
        commands=commands, engines=engines,
        engine_kind=_engine_kind(engines, xml.parent, base) if engines else "none",
        retractable_gear=gear, flaps="fcs/flap-cmd-norm" in all_inputs,
        pitch_trim="fcs/pitch-trim-cmd-norm" in all_inputs,
        mixture=any(i.startswith("fcs/mixture-cmd-norm") for i in all_inputs) or
        _engine_kind(engines, xml.parent, base) == "piston",
        notes=tuple(notes),
    )


# --------------------------------------------------------------------------------------------
# The TOML text
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GridTrim:
    """One trim of the scaffold's grid: the flight point, whether it trimmed, and why it was (not) kept."""

    point: str
    trimmed: bool
    kept: bool
    alpha_deg: float | None = None
    throttle: float | None = None
    why: str = ""


@dataclass(frozen=True)
class Scaffold:
    """A drafted catalogue file: its TOML ``text``, the XML facts and the grid trims behind it."""

    name: str
    text: str
    facts: ModelFacts
    grid: tuple[GridTrim, ...] = ()
    thrust_slope_lbf: float | None = None
    warnings: tuple[str, ...] = ()


def _q(text: str) -> str:
    """A TOML basic string."""
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _num(value: float) -> str:
    text = f"{value:.6g}"
    return text if any(c in text for c in ".en") else text + ".0"


def _comment(text: str, width: int = 100) -> list[str]:
    words, lines, line = text.split(), [], "#"
    for w in words:
        if len(line) + 1 + len(w) > width:
            lines.append(line)
            line = "#"
        line += " " + w
    return lines + [line]


def _where(f: Finding) -> str:
    return f"from the FCS: {f.source}" if f.source else "a guess: the FCS declares none"


def _input_block(c: Command, description: str) -> list[str]:
    lines = [f"[inputs.{c.name}]"]
    if c.min.source == c.max.source:
        lines.append(f"# limits {_where(c.min)}")
    else:
        lines.append(f"# min {_where(c.min)}; max {_where(c.max)}")
    lines.append(f"# rate limit {_where(c.rate_limit)}"
                 + ("" if c.rate_limit.source else ", in command units/s: check the surface's actuator"))
    lines += [f"property = {_q(c.property)}", 'unit = "norm"', f"min = {_num(c.min.value)}",
              f"max = {_num(c.max.value)}", f"rate_limit = {_num(c.rate_limit.value)}", "step = 1e-3"]
    if c.mirror:
        lines.append("mirror = [" + ", ".join(_q(m) for m in c.mirror) + "]")
    lines.append(f"description = {_q(description)}")
    return lines + [""]


_OUTPUTS = (
    ("q", "velocities/q-rad_sec", "rad/s", None),
    ("V", "velocities/vt-fps", "ft/s", "true airspeed"),
    ("p", "velocities/p-rad_sec", "rad/s", None),
    ("r", "velocities/r-rad_sec", "rad/s", None),
    ("beta", "aero/beta-rad", "rad", None),
    ("theta", "attitude/theta-rad", "rad", None),
    ("phi", "attitude/phi-rad", "rad", None),
)

_CHANNELS = (
    ("longitudinal", None, ("vt", "alpha", "q", "theta"), ("elevator", "throttle"), ("q", "V")),
    ("longitudinal_att", "longitudinal with q, V, theta measured", ("vt", "alpha", "q", "theta"),
     ("elevator", "throttle"), ("q", "V", "theta")),
    ("lateral", None, ("beta", "p", "r", "phi"), ("aileron", "rudder"), ("p", "beta")),
    ("lateral_full", "lateral with p, beta, r, phi measured", ("beta", "p", "r", "phi"), ("aileron", "rudder"),
     ("p", "beta", "r", "phi")),
)


def _properties(facts: ModelFacts) -> list[tuple[str, float, str]]:
    """The settings for cruise: gear up, flaps up, engines running (mixture rich for pistons)."""
    out = []
    if facts.retractable_gear:
        out += [("gear/gear-cmd-norm", 0.0, "gear up (the model's gear retracts)"),
                ("gear/gear-pos-norm", 0.0, "")]
    if facts.flaps:
        out.append(("fcs/flap-cmd-norm", 0.0, "flaps up"))
    if facts.mixture:
        out += [(f"fcs/mixture-cmd-norm[{i}]" if i else "fcs/mixture-cmd-norm", 1.0, "mixture rich" if i == 0 else "")
                for i in range(len(facts.engines))]
    if facts.engine_kind == "piston":
        out.append(("propulsion/magneto_cmd", 3.0, "both magnetos on (a piston engine stops without a spark)"))
    out.append(("propulsion/set-running", -1.0, "every engine running"))
    return out


def draft_text(facts: ModelFacts, *, name: str | None = None, points: Sequence[str] = (),
               envelope: str | None = None, thrust: tuple[float, str] | None = None,
               notes: Sequence[str] = ()) -> str:
    """The catalogue TOML text for a model (see the module docstring).

    Parameters
    ----------
    facts : ModelFacts
        From :func:`read_model`.
    name : str, optional
        Catalogue name (default: the model's).
    points : sequence of str
        Default flight points (``[flight_points].default``); a placeholder when empty, marked as such.
    envelope : str, optional
        ``[flight_points].envelope`` grid.
    thrust : (float, str), optional
        The ``thrust`` output's scale, 1/lbf, and the description of its measurement; a guess of
        1 / (1000 lbf per engine) when ``None``, marked as such.
    notes : sequence of str
        More lines for the header's list of what to check.
    """
    name = plain_name(name or facts.model, "catalogue name", AircraftError)
    c = facts.commands
    throttle = c["throttle"]
    engines = len(facts.engines)
    check = list(facts.notes) + list(notes)
    if any(not x.rate_limit.source for x in c.values()):
        check.append("rate limits marked 'a guess' below: the FCS declares no actuator rate for them")
    check.append("[fcs]: the model's FCS (stability augmentation, fly-by-wire) is left in the plant; "
                 "add an [fcs].bypass if it should not be")
    lines = _comment(f"{facts.description} (JSBSim model {facts.model!r}), drafted by `flightsmc aircraft new "
                     f"{facts.model}` from {facts.xml}.")
    lines += ["#", "# To check:"]
    for note in check:
        lines += ["#   " + ln[2:] if i else "# - " + ln[2:] for i, ln in enumerate(_comment(note, 96))]
    lines += ["", "[aircraft]", f"name = {_q(name)}", f"model = {_q(facts.model)}",
              f"description = {_q(facts.description + ', drafted: gear and flaps up, engines running')}",
              f"dt_s = {1.0 / 120.0!r}", "settle_frames = 3", "engine_steady_state = true", "", "[properties]"]
    for prop, value, why in _properties(facts):
        lines.append(f"{_q(prop)} = {_num(value) if value != -1 else '-1'}" + (f"  # {why}" if why else ""))
    lines += ["", "[fcs]", "in_plant = true",
              'description = "the model\'s own FCS as it is (not inspected: drafted file)"', "",
              "[trim]", 'method = "auto"', "fgtrim_mode = 1", "tolerance = 1e-3", ""]
    pitch = "fcs/pitch-trim-cmd-norm" if facts.pitch_trim else c["elevator"].property
    for prop, lo, hi, guess, mirror in (
            (pitch, c["elevator"].min.value, c["elevator"].max.value, 0.0, ()),
            (throttle.property, throttle.min.value, throttle.max.value, 0.5, throttle.mirror),
            (c["aileron"].property, c["aileron"].min.value, c["aileron"].max.value, 0.0, ()),
            (c["rudder"].property, c["rudder"].min.value, c["rudder"].max.value, 0.0, ())):
        lines += ["[[trim.controls]]", f"property = {_q(prop)}", f"min = {_num(lo)}", f"max = {_num(hi)}",
                  f"guess = {_num(min(max(guess, lo), hi))}"]
        if mirror:
            lines.append("mirror = [" + ", ".join(_q(m) for m in mirror) + "]")
        lines.append("")
    for key, text in (("elevator", "pitch command"), ("aileron", "roll command"), ("rudder", "pedal command")):
        to = f" (to {', '.join(c[key].surfaces[:2])})" if c[key].surfaces else ""
        lines += _input_block(c[key], text + to)
    lines += _input_block(throttle, f"throttle command, {engines} engine{'s' if engines != 1 else ''} together"
                          + (" (writes engine 0 and its mirrors)" if throttle.mirror else ""))
    for out, prop, unit, text in _OUTPUTS:
        lines += [f"[outputs.{out}]", f"property = {_q(prop)}", f"unit = {_q(unit)}"]
        lines += [f"description = {_q(text)}", ""] if text else [""]
    if thrust is None:
        scale, text = 1.0 / (1000.0 * max(engines, 1)), "a guess (not measured): 1 / (1000 lbf per engine)"
        lines.append("# thrust scale: a guess, not measured; set it to 1 / (dT/dthrottle) at a trim point")
    else:
        scale, text = thrust
    lines += ["[outputs.thrust]", 'property = "forces/fbx-prop-lbs"', 'unit = "norm"', f"scale = {scale:.2g}",
              f"description = {_q(text)}", ""]
    for ch, text, states, ins, outs in _CHANNELS:
        lines.append(f"[channels.{ch}]")
        if text:
            lines.append(f"description = {_q(text)}")
        lines += [f"states = [{', '.join(map(_q, states))}]", f"inputs = [{', '.join(map(_q, ins))}]",
                  f"outputs = [{', '.join(map(_q, outs))}]", ""]
    lines.append("[flight_points]")
    if not points:
        lines.append("# a placeholder: no point of the scaffold's grid trimmed; find one with flightsmc trim")
        points = ["vc_kts=150,alt_ft=5000"]
    lines.append("default = [" + ", ".join(map(_q, points)) + "]")
    if envelope:
        lines.append(f"envelope = {_q(envelope)}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# Trims and the thrust slope (JSBSim)
# --------------------------------------------------------------------------------------------
def _draft_aircraft(text: str, name: str):  # -> Aircraft (imported lazily: aircraft -> fdm -> jsbsim)
    from .aircraft import aircraft_from_text

    return aircraft_from_text(text, Path(f"<draft of {name}>"))


def _grid(session, kind: str) -> tuple[list[float], tuple[float, ...]]:
    """Calibrated airspeeds (kts) and altitudes (ft) to try: multiples of the clean stall speed."""
    weight, area = session.get("inertia/weight-lbs"), session.get("metrics/Sw-sqft")
    if not (weight > 0 and area > 0):
        raise AircraftError(f"JSBSim model {session.aircraft.model!r}: weight {weight:g} lbf, wing area "
                            f"{area:g} ft^2: cannot estimate a stall speed to choose flight points from")
    stall_kts = math.sqrt(2.0 * weight / (0.0023769 * area * CL_MAX_GUESS)) / 1.68781
    kind = "piston" if kind == "piston" else "turbine"
    speeds = sorted({5.0 * round(f * stall_kts / 5.0) for f in _SPEED_FACTORS[kind]})
    return speeds, _ALTITUDES[kind]


def _trim_grid(session, speeds: Sequence[float], altitudes: Sequence[float]) -> list[tuple[GridTrim, object]]:
    from .trim import trim_in_session

    throttle = session.aircraft.inputs["throttle"]
    rows = []
    for alt in altitudes:
        for v in speeds:
            label = f"vc_kts={v:g},alt_ft={alt:g}"
            try:
                tp = trim_in_session(session, label)
            except (FlightSmcError, ValueError) as exc:  # ValueError: scipy, on a model returning NaN
                rows.append((GridTrim(label, False, False, why=str(exc).split(";")[0][:160]), None))
                continue
            alpha = math.degrees(tp.conditions["alpha_rad"])
            u = tp.inputs["throttle"]
            why = ""
            if abs(alpha) > _ALPHA_MAX_DEG:
                why = f"alpha {alpha:.1f} deg is above {_ALPHA_MAX_DEG:g} deg"
            elif not throttle.min + _THROTTLE_MARGIN <= u <= throttle.max - _THROTTLE_MARGIN:
                why = f"throttle {u:.3f} leaves no margin to its limits"
            rows.append((GridTrim(label, True, not why, alpha, u, why), tp))
    return rows


def _thrust_slope(session, tp) -> float:
    """dT/dthrottle, lbf per unit throttle (all engines together), by central steps of :data:`THRUST_STEP`."""
    spec = session.aircraft.inputs["throttle"]
    u0 = tp.inputs["throttle"]
    hi, lo = min(u0 + THRUST_STEP, spec.max), max(u0 - THRUST_STEP, spec.min)
    thrust = {}
    for u in (hi, lo):
        for prop, value in tp.controls.items():
            session.set(prop, value)
        session.set_input("throttle", u)
        session.write_state(tp.state)
        thrust[u] = session.get("forces/fbx-prop-lbs")
    for prop, value in tp.controls.items():
        session.set(prop, value)
    session.write_state(tp.state)
    return (thrust[hi] - thrust[lo]) / (hi - lo)


def _envelope(kept: Sequence[GridTrim]) -> str | None:
    """The grid of the kept points' speeds and altitudes, when every combination of them was kept."""
    pairs = {tuple(p.split(",")) for p in (g.point for g in kept)}
    speeds = sorted({a for a, _ in pairs}, key=lambda s: float(s.split("=")[1]))
    alts = sorted({b for _, b in pairs}, key=lambda s: float(s.split("=")[1]))
    while speeds and alts and not all((s, a) in pairs for s in speeds for a in alts):
        # drop the altitude (or speed) with the fewest kept points until the grid is full
        by_alt = {a: sum((s, a) in pairs for s in speeds) for a in alts}
        by_speed = {s: sum((s, a) in pairs for a in alts) for s in speeds}
        worst_a, worst_s = min(by_alt, key=by_alt.get), min(by_speed, key=by_speed.get)
        if by_alt[worst_a] / len(speeds) <= by_speed[worst_s] / len(alts):
            alts.remove(worst_a)
        else:
            speeds.remove(worst_s)
    if len(speeds) * len(alts) < 2:
        return None
    return ("vc_kts=" + "|".join(s.split("=")[1] for s in speeds) + ",alt_ft="
            + "|".join(a.split("=")[1] for a in alts))


def _running(i: int) -> str:
    return f"propulsion/engine[{i}]/set-running" if i else "propulsion/engine/set-running"


@contextlib.contextmanager
def _root(root: Path) -> Iterator[None]:
    """Sessions load models from the installed JSBSim root; another root is refused (for now)."""
    if root.resolve() != jsbsim_root().resolve():
        raise AircraftError(f"JSBSim root {root}: flightsmc sessions load models from the installed JSBSim's "
                            f"{jsbsim_root()}; a model of another root cannot be trimmed yet")
    yield


def scaffold(model: str, *, root: str | Path | None = None, name: str | None = None) -> Scaffold:
    """Draft a catalogue file for a JSBSim model, with trimmed default flight points and a measured thrust scale.

    Parameters
    ----------
    model : str
        A model of the JSBSim root (``"T38"``).
    root : path, optional
        JSBSim root folder; the installed JSBSim's when ``None`` (see :func:`read_model`).
    name : str, optional
        Catalogue name (default: the model's).

    Returns
    -------
    Scaffold
        ``text`` parses as a catalogue file (checked); ``grid`` says which points trimmed and why
        others were not kept.

    Raises
    ------
    AircraftError
        No such model, no engine (the longitudinal channels need a throttle), no pilot command read by
        the FCS, or JSBSim cannot load the model.
    """
    from .fdm import new_session

    facts = read_model(model, root)
    name = plain_name(name or model, "catalogue name", AircraftError)
    if not facts.engines:
        raise AircraftError(f"JSBSim model {model!r} has no engine: the catalogue's longitudinal channels need a "
                            "throttle (gliders, balloons and ballistic models are not scaffolded)")
    unused = [c.property for k, c in facts.commands.items() if k != "throttle" and not c.used]
    if len(unused) == 3:
        raise AircraftError(f"JSBSim model {model!r}: its FCS reads none of {unused}; it uses other controls "
                            "(an ornithopter, a multicopter, an airship?): write its catalogue file by hand")
    draft = draft_text(facts, name=name)
    with _root(facts.root):
        session = new_session(_draft_aircraft(draft, name))
    session.run_ic()  # AircraftError for a model that needs FlightGear's properties
    speeds, altitudes = _grid(session, facts.engine_kind)
    rows = _trim_grid(session, speeds, altitudes)
    grid = tuple(g for g, _ in rows)
    kept = [(g, tp) for g, tp in rows if g.kept]
    notes, warnings = [], []
    thrust = None
    slope = None
    if kept:
        lowest = min(float(g.point.split("alt_ft=")[1]) for g, _ in kept)
        first = [(g, tp) for g, tp in kept if float(g.point.split("alt_ft=")[1]) == lowest]
        order = first[len(first) // 2:] + first[:len(first) // 2][::-1]  # the middle speed first
        points = [g.point for g, _ in order][:3]
        tp0 = order[0][1]
        slope = _thrust_slope(session, tp0)
        if abs(slope) > 1e-6:
            thrust = (1.0 / slope, f"propulsive body-x force x {1.0 / slope:.2g} /lbf: about throttle units at "
                                   f"{order[0][0].point}: dT/dthrottle = {slope:,.0f} lbf for "
                                   f"{'all engines' if len(facts.engines) > 1 else 'the engine'} "
                                   f"(steps of +-{THRUST_STEP:g}), measured by flightsmc aircraft new")
        else:
            notes.append(f"the thrust did not change with the throttle at {order[0][0].point}: thrust scale is a guess")
    else:
        points = []
        stopped = [i for i in range(len(facts.engines)) if session.get(_running(i)) == 0.0]
        if stopped:
            notes.append(f"engine(s) {stopped} stopped while trimming ({_running(stopped[0])} = 0): the model needs "
                         "an engine start-up flightsmc does not know (magnetos, fuel, starter; see its scripts/)")
        warnings.append("no point of the grid trimmed comfortably: the default flight point is a placeholder")
        notes.append("no default flight point trimmed; the one given is a placeholder: find one with flightsmc trim")
    tried = ", ".join(f"{g.point} ({'kept' if g.kept else g.why or 'not kept'})" for g in grid)
    notes.append(f"flight points: trimmed a grid of {len(grid)} points ({CL_MAX_GUESS:g} assumed for the clean "
                 f"CL max); {tried}")
    text = draft_text(facts, name=name, points=points, envelope=_envelope([g for g, _ in kept]), thrust=thrust,
                      notes=notes)
    _draft_aircraft(text, name)  # the file must load as written
    return Scaffold(name=name, text=text, facts=facts, grid=grid, thrust_slope_lbf=slope,
                    warnings=tuple(warnings + list(facts.notes)))
