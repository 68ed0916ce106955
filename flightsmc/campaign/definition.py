"""The campaign definition: its data model, its seeds and the campaign file reader.

:func:`load_campaign` reads and checks a campaign TOML file (the format is in the package
docstring, :mod:`flightsmc.campaign`) into a frozen :class:`Campaign`; :meth:`Campaign.run_spec`
gives any run's seed and drawn values from the master seed and the run id alone
(:func:`derive_seed`), and :meth:`Campaign.fingerprint` what a resumed output folder must match.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..catalogue import load_scenario, scenario_dir, scenario_names
from ..defaults import DEFAULT_CONTROLLER_HZ, MAX_DURATION_S
from ..errors import CampaignError, FlightSmcError
from ..safe_io import confined, plain_name
from ..tables import TomlTable
from .faults import FAULTS

__all__ = ["Distribution", "Uncertainty", "ControllerSpec", "Campaign", "derive_seed", "load_campaign",
           "REFERENCES", "CONTROLLERS", "MAX_RUNS", "MAX_DURATION_S", "TIME_LIMIT_S", "SCENARIO_DIR",
           "DRAWN_TABLES"]

REFERENCES = ("flight_point", "design")
CONTROLLERS = ("python", "jsbsim-xml")
#: Most runs a campaign may have (the runs are submitted in a bounded window, the results streamed).
MAX_RUNS = 10_000_000
#: Default per-run time limit [s] (a run that exceeds it is a failed row saying so).
TIME_LIMIT_S = 600.0
#: The uncertainty tables drawn per property or signal name, in the order of a row's ``inputs``.
DRAWN_TABLES = ("scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias", "actuator_gain")


@dataclass(frozen=True)
class Distribution:
    """One uncertain number: ``fixed`` (a), ``uniform`` on [a, b] or ``normal`` (mean a, sd b)."""

    kind: str
    a: float
    b: float = 0.0

    def sample(self, rng: np.random.Generator) -> float:
        if self.kind == "fixed":
            return float(self.a)
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))

    def to_json(self) -> Any:
        return self.a if self.kind == "fixed" else {self.kind: [self.a, self.b]}


@dataclass(frozen=True)
class Uncertainty:
    """What is drawn per draw (see the module docstring); mappings are by property or signal name."""

    mass_delta_lbs: Distribution | None = None
    cg_shift_in: Distribution | None = None
    scale: Mapping[str, Distribution] = field(default_factory=dict)
    offset: Mapping[str, Distribution] = field(default_factory=dict)
    actuator_tau_s: Mapping[str, Distribution] = field(default_factory=dict)
    sensor_noise: Mapping[str, Distribution] = field(default_factory=dict)
    sensor_bias: Mapping[str, Distribution] = field(default_factory=dict)
    turbulence_seed: bool = True
    actuator_gain: Mapping[str, Distribution] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in ("mass_delta_lbs", "cg_shift_in"):
            d = getattr(self, key)
            if d is not None:
                out[key] = d.to_json()
        for key in ("scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias"):
            out[key] = {k: v.to_json() for k, v in sorted(getattr(self, key).items())}
        out["turbulence_seed"] = self.turbulence_seed
        if self.actuator_gain:  # only when drawn: the fingerprints of campaigns without it are unchanged
            out["actuator_gain"] = {k: v.to_json() for k, v in sorted(self.actuator_gain.items())}
        return out


@dataclass(frozen=True)
class ControllerSpec:
    """A controller flown by the campaign: one design point, a design file, or a gain schedule."""

    name: str
    design_point: str | None = None
    design_file: str | None = None
    schedule: tuple[str, ...] = ()
    variable: str = "mach"
    mode: str = "interpolate"
    method: str = "auto"
    options: Mapping[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "design_point": self.design_point, "design_file": self.design_file,
                "schedule": list(self.schedule), "variable": self.variable, "mode": self.mode,
                "method": self.method, "options": dict(self.options)}


@dataclass(frozen=True)
class Campaign:
    """A resolved campaign (see the module docstring for the file format)."""

    name: str
    source: str
    aircraft: str
    channel: str
    master_seed: int
    runs: int
    flight_points: tuple[str, ...]
    controllers: tuple[ControllerSpec, ...]
    duration_s: float
    controller_hz: float
    commands: tuple[Any, ...] = ()
    tracked: tuple[str, ...] | None = None
    turbulence: Any = None
    properties: Mapping[str, float] = field(default_factory=dict)
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    tracking_scale: Mapping[str, float] = field(default_factory=dict)
    reference: str = "flight_point"
    record: bool = False
    faults: Mapping[str, tuple[int, ...]] = field(default_factory=dict)
    controller: str = "python"
    time_limit_s: float = TIME_LIMIT_S
    free_axes: bool = False

    def definition(self) -> dict[str, Any]:
        """Everything that determines the runs' results (``runs`` and ``record`` excluded)."""
        from dataclasses import asdict

        return {
            "aircraft": self.aircraft, "channel": self.channel, "master_seed": self.master_seed,
            "flight_points": list(self.flight_points), "controllers": [c.to_json() for c in self.controllers],
            "duration_s": self.duration_s, "controller_hz": self.controller_hz,
            "commands": [asdict(c) for c in self.commands],
            "tracked": None if self.tracked is None else list(self.tracked),
            "turbulence": None if self.turbulence is None else asdict(self.turbulence),
            "properties": dict(sorted(self.properties.items())), "uncertainty": self.uncertainty.to_json(),
            "tracking_scale": dict(sorted(self.tracking_scale.items())), "reference": self.reference,
            "faults": {k: list(v) for k, v in sorted(self.faults.items())},
            **({} if self.controller == "python" else {"controller": self.controller}),
            "other_axes": "free" if self.free_axes else "held",  # rows flown before the hold were free
        }

    def fingerprint(self) -> str:
        """SHA-256 of :meth:`definition` (what a resumed directory must match)."""
        return hashlib.sha256(json.dumps(self.definition(), sort_keys=True).encode()).hexdigest()

    def locate(self, run_id: int) -> tuple[int, str, str]:
        """(draw, flight point, controller name) of a run."""
        nc, npt = len(self.controllers), len(self.flight_points)
        return run_id // (nc * npt), self.flight_points[(run_id // nc) % npt], self.controllers[run_id % nc].name

    def run_spec(self, run_id: int) -> dict[str, Any]:
        """The inputs of run ``run_id``: its seed and every drawn value (deterministic)."""
        if isinstance(run_id, bool) or not isinstance(run_id, int) or not 0 <= run_id < self.runs:
            raise CampaignError(f"run_id must be an integer in 0 .. {self.runs - 1} (campaign {self.name!r} has "
                                f"{self.runs} runs), got {run_id!r}")
        draw, point, ctrl = self.locate(run_id)
        seed = derive_seed(self.master_seed, draw)
        u = self.uncertainty
        inputs: dict[str, Any] = {}
        for key in ("mass_delta_lbs", "cg_shift_in"):
            d = getattr(u, key)
            if d is not None:
                inputs[key] = d.sample(_stream(seed, key))
        for key in DRAWN_TABLES:
            table = getattr(u, key)
            if table:
                inputs[key] = {name: table[name].sample(_stream(seed, f"{key}:{name}")) for name in sorted(table)}
        inputs["turbulence_seed"] = int(_stream(seed, "turbulence").integers(1, 2**31 - 1)) if u.turbulence_seed else 0
        inputs["noise_seed"] = int(_stream(seed, "sensor_noise_seed").integers(0, 2**31 - 1))
        fault = next((k for k in FAULTS if run_id in self.faults.get(k, ())), None)
        spec = {"run_id": run_id, "seed": seed, "draw": draw, "controller": ctrl, "flight_point": point,
                "inputs": inputs}
        if fault:
            spec["fault"] = fault
        return spec


def derive_seed(master_seed: int, draw: int) -> int:
    """The seed of draw ``draw`` of a campaign: ``SeedSequence([master_seed, draw])``, 31 bits."""
    state = np.random.SeedSequence([int(master_seed), int(draw)]).generate_state(1, np.uint32)[0]
    return int(state) & 0x7FFFFFFF


def _stream(seed: int, name: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))


# -- parsing ----------------------------------------------------------------------------------

class _Table(TomlTable):
    """A table of a campaign file (:class:`~flightsmc.tables.TomlTable`, its errors a :class:`CampaignError`)."""

    error = CampaignError


def _distribution(r: _Table, k: str, v: Any, *, positive: bool = False, effectiveness: bool = False) -> Distribution:
    where = r.key(k)
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        d = Distribution("fixed", float(v))
    elif isinstance(v, Mapping) and len(v) == 1 and next(iter(v)) in ("uniform", "normal"):
        kind, pair = next(iter(v.items()))
        numbers = isinstance(pair, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair)
        if not (numbers and len(pair) == 2):
            r.fail(f"{where}: {kind} takes two numbers [{'lo, hi' if kind == 'uniform' else 'mean, sd'}], got {pair!r}")
        a, b = float(pair[0]), float(pair[1])
        if kind == "uniform" and not a <= b:
            r.fail(f"{where}: uniform [lo, hi] needs lo <= hi, got {pair!r}")
        if kind == "normal" and not b >= 0:
            r.fail(f"{where}: normal [mean, sd] needs sd >= 0, got {pair!r}")
        d = Distribution(kind, a, b)
    else:
        r.fail(f"{where} must be a number, {{ uniform = [lo, hi] }} or {{ normal = [mean, sd] }}, got {v!r}")
    if not all(math.isfinite(x) for x in (d.a, d.b)):
        r.fail(f"{where}: values must be finite, got {v!r}")
    if positive and (d.kind == "normal" or min(d.a, d.b if d.kind == "uniform" else d.a) < 0):
        r.fail(f"{where} must stay >= 0: use a number or a uniform range of non-negative values, got {v!r}")
    if effectiveness and (d.kind == "normal" or not min(d.a, d.b if d.kind == "uniform" else d.a) > 0):
        r.fail(f"{where} must stay > 0 (an effectiveness: the applied deviation from trim times it): use a number or "
               f"a uniform range of positive values, got {v!r}")
    return d


SCENARIO_DIR = scenario_dir()
"""The scenario catalogue (:func:`flightsmc.catalogue.scenario_dir`): a campaign names one of its scripts."""


def _load_scenario(path: Path, name: str) -> Any:
    """The ``SPEC`` of the catalogue scenario ``name`` (``scenarios/<name>.py``). Only a plain name
    is accepted and only the catalogue is searched: a campaign file never makes flightsmc execute
    a file it points to."""
    try:
        plain_name(name, "campaign.scenario (a scenario of the catalogue, by name)", CampaignError)
        if name.endswith(".py"):
            raise CampaignError(f"campaign.scenario must be a name, not a file name, got {name!r}")
        script = confined(SCENARIO_DIR, f"{name}.py", what="campaign.scenario", error=CampaignError)
    except CampaignError as exc:
        raise CampaignError(f"{path}: {exc}") from None
    if not script.is_file():
        raise CampaignError(f"{path}: campaign.scenario {name!r}: no such scenario in {SCENARIO_DIR} (known: "
                            f"{', '.join(scenario_names())})")
    module = load_scenario(name)
    if not hasattr(module, "SPEC"):
        raise CampaignError(f"{path}: campaign.scenario {name!r}: {script} defines no SPEC")
    return module.SPEC


def _point(reader: _Table, k: str, text: str) -> str:
    from ..flight.flightpoint import parse_flight_point

    try:
        return parse_flight_point(text).label
    except FlightSmcError as exc:
        reader.fail(f"{reader.key(k)}: {exc}")


def _method(reader: _Table, where: str, name: str) -> str:
    from ..methods import names

    if name not in ("auto", *names()):
        reader.fail(f"{where} must be one of {['auto', *names()]}, got {name!r}")
    return name


def _controller(ct: _Table, cname: str, path: Path, method: str, options: Mapping[str, Any],
                default_point: str | None, inherited: Callable[[str], dict[str, Any]]) -> ControllerSpec:
    """``[controllers.<cname>]``: where it is designed (a point, a file or a schedule; ``[design].point`` when
    none is given), its method (``[design].method`` by default) and its options. A controller of another method
    inherits ``inherited(method)``: those of ``[design]`` it takes (:func:`~flightsmc.scenario.options_for`), or
    the scenario's for it (:meth:`~flightsmc.scenario.ScenarioSpec.options`: a baseline tuned for the scenario's
    requirements)."""
    r = ct.sub(cname)
    r.check(["design_point", "design_file", "schedule", "variable", "mode", "method", "options"])
    given = [k for k in ("design_point", "design_file", "schedule") if k in r.data]
    if len(given) > 1 or not given and default_point is None:
        r.fail(f"controllers.{cname} needs exactly one of design_point, design_file, schedule (got {given})"
               + ("" if given else "; or give design.point for it to default to"))
    sched = r.get("schedule", list, default=[])
    if "schedule" in r.data and (not sched or not all(isinstance(s, str) for s in sched)):
        r.fail(f"controllers.{cname}.schedule must be a non-empty list of flight points, got {sched!r}")
    mode = r.get("mode", str, "interpolate")
    if mode not in ("interpolate", "nearest"):
        r.fail(f"controllers.{cname}.mode must be 'interpolate' or 'nearest', got {mode!r}")
    dfile = r.get("design_file", str)
    if dfile is not None:
        dpath = (path.parent / dfile).resolve()
        if not dpath.is_file():
            r.fail(f"controllers.{cname}.design_file: no file {dpath}")
        dfile = str(dpath)
    own = _method(r, f"controllers.{cname}.method", r.get("method", str, method))
    if "options" in r.data:
        own_options = dict(r.get("options", dict))
    else:
        own_options = dict(options) if own == method else inherited(own)
    point = r.get("design_point", str, None if given else default_point)
    return ControllerSpec(
        name=cname, design_point=_point(r, "design_point", point) if point is not None else None,
        design_file=dfile, schedule=tuple(_point(r, "schedule", s) for s in sched),
        variable=r.get("variable", str, "mach"), mode=mode, method=own, options=own_options)


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign TOML file.

    Raises
    ------
    CampaignError
        On a missing file, invalid TOML, an unknown key or a bad value; the message names the
        file and the key.
    """
    from ..flight.closed_loop import Command, Turbulence
    from ..flight.flightpoint import parse_flight_point, parse_grid

    path = Path(path)
    try:
        if path.stat().st_size > 2**20:
            raise CampaignError(f"{path}: larger than 1 MiB; not a campaign file")
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, "strerror", None) or exc
        raise CampaignError(f"{path}: cannot read the campaign file ({why})") from None
    except (tomllib.TOMLDecodeError, RecursionError) as exc:
        raise CampaignError(f"{path}: not valid TOML ({str(exc)[:200]})") from None
    top = _Table(data, "", path)
    top.check(["campaign", "flight", "design", "controllers", "uncertainty", "metrics", "faults"])
    c = top.sub("campaign")
    c.check(["name", "scenario", "aircraft", "channel", "master_seed", "runs", "record", "time_limit_s"])
    spec = None
    if "scenario" in c.data:
        spec = _load_scenario(path, c.get("scenario", str))
    name = c.get("name", str, default=spec.name if spec else path.stem)
    aircraft = c.get("aircraft", str, default=spec.aircraft if spec else None, required=spec is None)
    channel = c.get("channel", str, default=spec.channel if spec else None, required=spec is None)
    for key, value in (("name", name), ("aircraft", aircraft), ("channel", channel)):
        try:  # a name, never a path: the default output folder is out/<name>, workers load aircraft by name
            plain_name(value, f"campaign.{key}", CampaignError)
        except CampaignError as exc:
            c.fail(str(exc))
    master_seed = c.get("master_seed", int, required=True)
    if not 0 <= master_seed < 2**63:
        c.fail(f"campaign.master_seed must be an integer in 0 .. 2^63 - 1, got {master_seed}")
    runs = c.get("runs", int, required=True)
    if not 1 <= runs <= MAX_RUNS:
        c.fail(f"campaign.runs must be >= 1 and <= {MAX_RUNS}, got {runs}")
    record = c.get("record", bool, default=False)
    time_limit = c.get("time_limit_s", float, default=TIME_LIMIT_S)
    if not 0 < time_limit <= 86400:
        c.fail(f"campaign.time_limit_s must be > 0 and <= 86400 s, got {time_limit}")

    f = top.sub("flight")
    f.check(["points", "grid", "duration_s", "controller_hz", "tracked", "commands", "turbulence", "properties",
             "controller", "free_axes"])
    free_axes = f.get("free_axes", bool, default=False)
    try:
        if "points" in f.data and "grid" in f.data:
            f.fail("give flight.points or flight.grid, not both")
        if "grid" in f.data:
            points = [p.label for p in parse_grid(f.get("grid", str))]
        elif "points" in f.data:
            raw = f.get("points", list)
            if not raw or not all(isinstance(p, str) for p in raw):
                f.fail(f"flight.points must be a non-empty list of flight-point strings, got {raw!r}")
            points = [parse_flight_point(p).label for p in raw]
        elif spec is not None:
            points = [parse_flight_point(p).label for p in spec.flight_points]
        else:
            f.fail("missing key 'flight.points' (or flight.grid)")
    except FlightSmcError as exc:
        if isinstance(exc, CampaignError):
            raise
        raise CampaignError(f"{path}: flight: {exc}") from None
    if len(set(points)) != len(points):
        f.fail(f"flight.points repeats a flight point: {points}")
    duration = f.get("duration_s", float, default=spec.duration_s if spec else 30.0)
    hz = f.get("controller_hz", float, default=spec.controller_hz if spec else DEFAULT_CONTROLLER_HZ)
    if not (0 < duration <= MAX_DURATION_S and 0 < hz <= 1e4):
        f.fail(f"flight.duration_s must be in (0, {MAX_DURATION_S:g}] s and flight.controller_hz in (0, 10000] Hz, "
               f"got {duration} and {hz}")
    controller = f.get("controller", str, "python")
    if controller not in CONTROLLERS:
        f.fail(f"flight.controller must be one of {list(CONTROLLERS)}, got {controller!r}")
    tracked = f.get("tracked", list, default=list(spec.tracked) if spec and spec.tracked else None)
    if tracked is not None and not all(isinstance(t, str) for t in tracked):
        f.fail(f"flight.tracked must be a list of output names, got {tracked!r}")
    if "commands" in f.data:
        cmds = []
        for i, item in enumerate(f.get("commands", list)):
            cr = _Table(item, f"flight.commands[{i}]", path)
            cr.check(["output", "kind", "amplitude", "start_s", "width_s"])
            try:
                cmds.append(Command(cr.get("output", str, required=True), cr.get("kind", str, "step"),
                                    cr.get("amplitude", float, 0.0), cr.get("start_s", float, 1.0),
                                    cr.get("width_s", float, 2.0)))
            except FlightSmcError as exc:
                cr.fail(f"flight.commands[{i}]: {exc}")
        commands = tuple(cmds)
    else:
        commands = tuple(spec.commands) if spec else ()
    turbulence = spec.turbulence if spec else None
    if "turbulence" in f.data:
        t = f.data["turbulence"]
        if t is False:
            turbulence = None
        else:
            tr = f.sub("turbulence")
            tr.check(["kind", "severity", "windspeed_20ft_fps"])
            turbulence = Turbulence(kind=tr.get("kind", str, "dryden"), severity=tr.get("severity", int, 3),
                                    windspeed_20ft_fps=tr.get("windspeed_20ft_fps", float, 25.0))
            try:
                turbulence.properties()
            except FlightSmcError as exc:
                tr.fail(f"flight.turbulence: {exc}")
    properties = {}
    pr = f.sub("properties")
    for k in pr.data:
        properties[k] = pr.get(k, float)

    d = top.sub("design")
    d.check(["method", "options", "point"])
    method = _method(d, "design.method", d.get("method", str, default=spec.method if spec else "auto"))
    options = dict(d.get("options", dict, default=spec.options(method) if spec else {}))
    default_point = d.get("point", str, default=spec.design_point if spec else None)
    if default_point is not None:
        default_point = _point(d, "point", default_point)
    ct = top.sub("controllers")
    from ..scenario import options_for

    # A controller of another method inherits what it takes: from the scenario (a baseline tuned for its
    # requirements, ScenarioSpec.options) unless [design] names the options itself.
    def inherited(other: str) -> dict[str, Any]:
        return spec.options(other) if spec is not None and "options" not in d.data else options_for(other, options)

    controllers = [_controller(ct, cname, path, method, options, default_point, inherited) for cname in ct.data]
    if not controllers:
        if default_point is None:
            d.fail("no [controllers] and no design.point: say where to design")
        controllers.append(ControllerSpec(name="design", design_point=default_point, method=method, options=options))

    u = top.sub("uncertainty")
    u.check(["mass_delta_lbs", "cg_shift_in", *DRAWN_TABLES, "turbulence_seed"])
    tables = {}
    for key in DRAWN_TABLES:
        sr = u.sub(key)
        tables[key] = {k: _distribution(sr, k, v, positive=key in ("actuator_tau_s", "sensor_noise"),
                                        effectiveness=key == "actuator_gain") for k, v in sr.data.items()}
    unc = Uncertainty(
        mass_delta_lbs=_distribution(u, "mass_delta_lbs", u.data["mass_delta_lbs"]) if "mass_delta_lbs" in u.data
        else None,
        cg_shift_in=_distribution(u, "cg_shift_in", u.data["cg_shift_in"]) if "cg_shift_in" in u.data else None,
        turbulence_seed=u.get("turbulence_seed", bool, True), **tables)

    m = top.sub("metrics")
    m.check(["tracking_scale", "reference"])
    reference = m.get("reference", str, "flight_point")
    if reference not in REFERENCES:
        m.fail(f"metrics.reference must be one of {list(REFERENCES)}, got {reference!r}")
    ms = m.sub("tracking_scale")
    scale = {}
    for k in ms.data:
        scale[k] = ms.get(k, float)
        if not scale[k] > 0:
            ms.fail(f"metrics.tracking_scale.{k} must be > 0, got {scale[k]}")
    for cmd in commands:  # default: the largest command amplitude on the output
        if cmd.output not in ms.data and abs(cmd.amplitude) > 0:
            scale[cmd.output] = max(scale.get(cmd.output, 0.0), abs(cmd.amplitude))

    fr = top.sub("faults")
    fr.check(FAULTS)
    faults = {}
    for k in FAULTS:
        ids = fr.get(k, list, default=[])
        if not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
            fr.fail(f"faults.{k} must be a list of run ids (integers >= 0), got {ids!r}")
        if ids:
            faults[k] = tuple(sorted(ids))

    if controller == "jsbsim-xml":
        unmodelled = [k for k in ("actuator_tau_s", "sensor_noise", "sensor_bias", "actuator_gain") if getattr(unc, k)]
        if unmodelled:
            u.fail(f"uncertainty.{unmodelled[0]}: the exported JSBSim system (flight.controller = 'jsbsim-xml') "
                   "does not model sensor noise, bias, actuator lag or effectiveness; remove them or fly "
                   "controller = 'python'")
    return Campaign(name=name, source=str(path), aircraft=aircraft, channel=channel, master_seed=master_seed,
                    runs=runs, flight_points=tuple(points), controllers=tuple(controllers), duration_s=duration,
                    controller_hz=hz, commands=commands, tracked=tuple(tracked) if tracked is not None else None,
                    turbulence=turbulence, properties=properties, uncertainty=unc, tracking_scale=scale,
                    reference=reference, record=record, faults=faults, controller=controller,
                    time_limit_s=time_limit, free_axes=free_axes)

