"""Campaigns: flight-envelope sweeps, gain scheduling and Monte Carlo robustness on Dask.

A campaign flies one or more controllers over a set of flight points under drawn uncertainty,
one JSBSim run per task on a Dask ``distributed`` cluster (a ``LocalCluster`` by default,
``--scheduler tcp://host:port`` for an existing one; the same code either way)::

    flightsmc campaign run scenarios/f16_campaign.toml [--workers N] [--runs K] [--scheduler ADDR]
                           [--record [--rrd-url URL]] [--no-retry-failed] -o results/
    flightsmc campaign summary results/
    flightsmc campaign rerun scenarios/f16_campaign.toml RUN_ID [--record] -o rerun/

Campaign file (TOML; every table and key is checked, an unknown key is an error)::

    [campaign]
    name = "f16_longitudinal_mc"    # a plain name (letters, digits, _ . + -), never a path
    scenario = "f16_longitudinal"   # optional: SPEC of the catalogue's scenarios/<name>.py (a name, not a file)
    aircraft = "f16"                # \\ catalogue names, required unless the scenario gives them
    channel = "longitudinal_att"    # /
    master_seed = 20240601          # required, integer >= 0
    runs = 200                      # number of runs, at most 10^7 (--runs K takes the first K)
    record = false                  # one .rrd per run in DIR/rrd/ (also --record)
    time_limit_s = 600.0            # a run longer than this is stopped: a failed row saying so

    [flight]                        # all optional when a scenario is named
    points = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]   # or grid = "mach=0.3:0.6:4,alt_ft=5000"
    duration_s = 60.0
    controller_hz = 60.0            # at most JSBSim's frame rate 1/dt
    controller = "python"           # or "jsbsim-xml": the law exported as a JSBSim <system> (methods that export)
    tracked = ["theta", "V"]
    commands = [{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 2.0, width_s = 3.0 }]
    turbulence = { kind = "dryden", severity = 3, windspeed_20ft_fps = 15.0 }   # or false
    properties = { }                # fixed JSBSim property writes after trim (every run)

    [design]                        # defaults of every controller
    method = "auto"
    options = { region = "re_max=-1,abs_max=10" }
    point = "mach=0.30,alt_ft=5000" # design point of the default controller

    [controllers.single]            # optional; default: one controller "design" at [design].point
    design_point = "mach=0.30,alt_ft=5000"      # or design_file = "design.json" (relative to this file)
    [controllers.scheduled]         # a gain schedule (flightsmc.schedule)
    schedule = ["mach=0.30,alt_ft=5000", "mach=0.50,alt_ft=15000"]
    variable = "mach"               # or qbar_psf, vt_fps, ...
    mode = "interpolate"            # or nearest

    [uncertainty]                   # a value is a number (fixed), { uniform = [lo, hi] } or { normal = [mean, sd] }
    mass_delta_lbs = { uniform = [-1500.0, 1500.0] }  # weight change (through the fuel on board)
    cg_shift_in = { uniform = [-3.0, 3.0] }           # CG moved along x (through point mass 0)
    scale = { "metrics/Sw-sqft" = { uniform = [0.9, 1.1] } }        # property *= factor
    offset = { "metrics/aero-rp-x-in" = { uniform = [-2.0, 2.0] } } # property += delta
    actuator_tau_s = { elevator = { uniform = [0.02, 0.06] } }
    sensor_noise = { q = 0.0005 }
    sensor_bias = { theta = { normal = [0.0, 0.002] } }
    turbulence_seed = true          # a drawn turbulence seed per draw (false: atmosphere/randomseed 0)

    [metrics]
    tracking_scale = { theta = 0.05, V = 10.0 }   # default: the largest command amplitude per output
    reference = "flight_point"      # the ideal model tracked: of the flown point (default) or "design"

    [faults]                        # TEST ONLY: deliberately broken runs, by run_id
    raise = [3]                     # the run raises RuntimeError
    exit = [5]                      # the run calls os._exit: its worker process dies (KilledWorker)
    bad_property = [6]              # the run writes an unknown JSBSim property (AircraftError)
    hang = [7]                      # the run never ends (stopped by time_limit_s)

Runs and seeds. With ``nc`` controllers and ``np`` flight points, run ``i`` flies controller
``i % nc`` at point ``(i // nc) % np`` with uncertainty draw ``j = i // (nc·np)``. Its ``seed`` is
``SeedSequence([master_seed, j])`` reduced to 31 bits: it depends only on the master seed and
``i``, so any row can be re-run alone (``campaign rerun``). A draw is common to every controller
and flight point (common random numbers: the scheduled/single comparison is paired). Each drawn
quantity has its own stream ``SeedSequence([seed, crc32(name)])``, so adding a quantity to the
file leaves the others' draws unchanged; the turbulence seed (``atmosphere/randomseed``) and the
sensor-noise seed come from streams of their own.

Mass and CG. ``mass_delta_lbs`` is taken from or added to the fuel on board (``propulsion/tank[i]/
contents-lbs``, shared in proportion to the contents, bounded by the tanks' capacity), then the
model's first point mass (``inertia/pointmass-location-X-inches``; the f16's 230 lbs pilot) is
moved so that the CG ends ``cg_shift_in`` from where it was (moving 230 lbs by ~270 in for a 3 in
shift also raises I_yy by ~6 %: part of the uncertainty). Aero
scaling uses writable JSBSim properties: ``metrics/Sw-sqft`` scales every aerodynamic force and
moment (q̄ S C), ``metrics/aero-rp-x-in`` moves the aerodynamic reference point (static margin,
i.e. C_mα). Property writes happen after the trim is placed, so an uncertain aircraft starts off
trim and the controller has to absorb it.

Reference (the ideal model, hence y_m, the feedforward and the tracking error). With
``reference = "flight_point"`` (the default) every controller flown at a point follows the *same*
ideal model: :func:`~flightsmc.ideal_model.lqr_ideal_model` of the channel linearised at that
point's own trim, with the input scaling :func:`~flightsmc.flight.closed_loop.prepare_flight` uses
(a quarter of each input's range). It is what the pilot should get there and its feedforward
u_ff = L_x x_m + L_r r is the best linear one for that plant, so it depends on the flight point
only, never on the controller: tracking errors of different controllers at a point are measured
against one reference, and a comparison (scheduled against single-point) compares feedback laws
only. It is made once per output directory in the driver (``references.json``, reused on resume,
the same for any number of workers) and shipped to the workers with each run. ``reference =
"design"`` is the former behaviour, kept for comparison: :func:`~flightsmc.flight.closed_loop.fly`'s
default, the ideal model of the *flown design's* triple, so that each controller is scored against
a reference of its own (a scheduled design's interpolated triple moves its reference and its
feedforward with it). At the point a design was made at, both references are the same model.

Output directory: ``campaign.json`` (the resolved definition and its fingerprint), ``trims.json``,
``references.json`` and ``designs/`` (made once, reused on resume: the design's time-bounded polish need not repeat
under load), ``results.jsonl`` (one JSON object per run, appended and flushed as each run
finishes), ``rrd/`` (with ``record``), ``summary.json``, ``summary.txt`` and ``envelope_*.png``.

A row: ``run_id``, ``seed``, ``draw``, ``controller``, ``flight_point``, ``inputs`` (the drawn
values), ``status`` (``ok`` | ``failed``), ``error`` (failed rows), ``stable``, ``end_reason``,
``metrics`` (numbers only: ``tracking_error`` = max over the tracked outputs of RMS error /
tracking scale, ``tracking_peak_error``, ``tracking_rms.<out>``, ``tracking_peak.<out>``,
``saturation_fraction``, ``chattering_per_s``, ...), and ``wall_s``/``worker``/``rrd`` (not
metrics: they differ between executions). A run that diverges is ``ok`` with ``stable: false``;
a run that raises is ``failed`` with the exception; a run that kills its worker is ``failed``
with ``KilledWorker`` once Dask has retried it ``allowed_failures`` times (1 on a LocalCluster,
which also runs with ``worker-saturation = 1.0`` so that a dying worker holds only the run that
killed it; on an existing cluster the scheduler's own settings apply).

Resume: rerunning into a directory with results skips every run with an ``ok`` row; failed rows
are retried by default (a killed worker may have been transient; ``--no-retry-failed`` keeps
them). The file is first rewritten (atomically) without the rows to be retried and without a
torn last line, so it always holds one row per run. A directory holding another campaign's
results (different fingerprint) is refused; ``runs`` is not part of the fingerprint, so a
campaign can be extended.

Summary: per (controller, flight point) the success rate (stable runs / runs), worst and median
``tracking_error`` (a diverged run counts as infinite), worst RMS per tracked output, median and
worst saturation; with several controllers a table of worst and median tracking error per
controller and point; the reference used is named. PNG envelope plots (Mach × altitude, cells
coloured by the worst case, value printed) written by a small built-in PNG encoder (zlib +
struct; no plotting library needed).

The output folder is locked while a campaign runs in it (``DIR/.lock``, an ``fcntl.flock`` the
kernel releases when the process ends, holding ``host:pid``): a second ``campaign run`` (or
``rerun``) into it is refused at once, naming the holder. The preparation (trims, designs,
references, the property checks) is made in memory and written only when all of it succeeded,
``campaign.json`` last: a campaign refused then leaves nothing behind. A corrupted file of the
folder is refused in one line that names it (delete it to have it remade).

Runs are submitted in a bounded window (4 per worker, at least 8: a new run as each finishes),
so neither memory nor the scheduler's queue grows with ``runs``; the results are streamed. A flight
failure is a row. An infrastructure fault (a cancelled future, a lost scheduler or connection, a
result lost with its worker) is never a row: the run is resubmitted (up to 3 times) while the
client is connected, otherwise left unwritten, and ``campaign run`` exits 3 ("did not finish":
rerun the same command to resume). Exit status: 0 all runs ok, 1 all runs flown and some failed,
2 bad input, 3 unfinished.

Recordings travel with the results: a worker makes a run's ``.rrd`` in a temporary folder of its
own and returns its bytes with the row; the client writes them as ``DIR/rrd/run-<id>.rrd``. With
``--rrd-url URL`` the workers write them through fsspec under that URL instead (``s3://...``,
``file://...``). A remote cluster needs no shared file system.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import itertools
import json
import logging
import math
import os
import re
import socket
import struct
import sys
import time
import tomllib
import uuid
import zlib
from collections.abc import Iterable, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CampaignError, FlightSmcError
from .safe_io import (
    FolderLock,
    StagedOutputs,
    atomic_write,
    check_output_dir,
    cli_number,
    confined,
    controller_frames,
    parse_json,
    plain_name,
    read_json,
)

__all__ = [
    "Distribution",
    "Uncertainty",
    "ControllerSpec",
    "Campaign",
    "load_campaign",
    "derive_seed",
    "prepare_campaign",
    "execute_run",
    "fly_task",
    "reference_model",
    "load_reference",
    "run_campaign",
    "read_results",
    "iter_results",
    "summarise",
    "write_summary",
    "write_png",
    "register",
]

RESULTS = "results.jsonl"
_FAULTS = ("raise", "exit", "bad_property", "hang")
_BAD_PROPERTY = "fault/no-such-property"
REFERENCES = ("flight_point", "design")
CONTROLLERS = ("python", "jsbsim-xml")
#: Most runs a campaign may have (the runs are submitted in a bounded window, the results streamed).
MAX_RUNS = 10_000_000
#: Longest flight of a run [s].
MAX_DURATION_S = 3600.0
#: Default per-run time limit [s] (a run that exceeds it is a failed row saying so).
TIME_LIMIT_S = 600.0
#: Times a run is resubmitted after an infrastructure fault (never written as a failed row).
INFRA_RETRIES = 3
#: Exit status of ``campaign run`` when the campaign did not finish (resume with the same command).
EXIT_UNFINISHED = 3


# ---------------------------------------------------------------------------------------------
# Campaign definition
# ---------------------------------------------------------------------------------------------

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

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in ("mass_delta_lbs", "cg_shift_in"):
            d = getattr(self, key)
            if d is not None:
                out[key] = d.to_json()
        for key in ("scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias"):
            out[key] = {k: v.to_json() for k, v in sorted(getattr(self, key).items())}
        out["turbulence_seed"] = self.turbulence_seed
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
        for key in ("scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias"):
            table = getattr(u, key)
            if table:
                inputs[key] = {name: table[name].sample(_stream(seed, f"{key}:{name}")) for name in sorted(table)}
        inputs["turbulence_seed"] = int(_stream(seed, "turbulence").integers(1, 2**31 - 1)) if u.turbulence_seed else 0
        inputs["noise_seed"] = int(_stream(seed, "sensor_noise_seed").integers(0, 2**31 - 1))
        fault = next((k for k in _FAULTS if run_id in self.faults.get(k, ())), None)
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

class _Reader:
    """Checked access to a TOML table: every key used once, unknown keys refused with the path."""

    def __init__(self, path: Path, table: Mapping[str, Any], where: str) -> None:
        self.path, self.table, self.where = path, table, where
        if not isinstance(table, Mapping):
            self.fail(f"[{where}] must be a table, got {type(table).__name__}")

    def fail(self, msg: str) -> None:
        raise CampaignError(f"{self.path}: {msg}")

    def key(self, k: str) -> str:
        return f"{self.where}.{k}" if self.where else k

    def check(self, allowed: Iterable[str]) -> None:
        unknown = sorted(set(self.table) - set(allowed))
        if unknown:
            self.fail(f"unknown key {self.key(unknown[0])!r} (expected one of {sorted(allowed)})")

    def get(self, k: str, kind: type | tuple[type, ...], default: Any = None, *, required: bool = False) -> Any:
        if k not in self.table:
            if required:
                self.fail(f"missing key {self.key(k)!r}")
            return default
        v = self.table[k]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
            names = "/".join(t.__name__ for t in kinds)
            self.fail(f"{self.key(k)} must be {names}, got {v!r}")
        if isinstance(v, float) and not math.isfinite(v):
            self.fail(f"{self.key(k)} must be a finite number, got {v!r}")
        return v

    def sub(self, k: str) -> _Reader:
        return _Reader(self.path, self.table.get(k, {}), self.key(k))


def _distribution(r: _Reader, k: str, v: Any, *, positive: bool = False) -> Distribution:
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
    return d


SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"
"""The scenario catalogue (the repository's ``scenarios/``): a campaign names one of its scripts."""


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
        known = sorted(p.stem for p in SCENARIO_DIR.glob("*.py"))
        raise CampaignError(f"{path}: campaign.scenario {name!r}: no such scenario in {SCENARIO_DIR} (known: "
                            f"{', '.join(known)})")
    spec = importlib.util.spec_from_file_location(f"_flightsmc_scenario_{name}", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    if not hasattr(module, "SPEC"):
        raise CampaignError(f"{path}: campaign.scenario {name!r}: {script} defines no SPEC")
    return module.SPEC


def load_campaign(path: str | Path) -> Campaign:
    """Read and check a campaign TOML file.

    Raises
    ------
    CampaignError
        On a missing file, invalid TOML, an unknown key or a bad value; the message names the
        file and the key.
    """
    from .flight.closed_loop import Command, Turbulence
    from .flight.flightpoint import parse_flight_point, parse_grid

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
    top = _Reader(path, data, "")
    top.check(["campaign", "flight", "design", "controllers", "uncertainty", "metrics", "faults"])
    c = top.sub("campaign")
    c.check(["name", "scenario", "aircraft", "channel", "master_seed", "runs", "record", "time_limit_s"])
    spec = None
    if "scenario" in c.table:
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
             "controller"])
    try:
        if "points" in f.table and "grid" in f.table:
            f.fail("give flight.points or flight.grid, not both")
        if "grid" in f.table:
            points = [p.label for p in parse_grid(f.get("grid", str))]
        elif "points" in f.table:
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
    hz = f.get("controller_hz", float, default=spec.controller_hz if spec else 100.0)
    if not (0 < duration <= MAX_DURATION_S and 0 < hz <= 1e4):
        f.fail(f"flight.duration_s must be in (0, {MAX_DURATION_S:g}] s and flight.controller_hz in (0, 10000] Hz, "
               f"got {duration} and {hz}")
    controller = f.get("controller", str, "python")
    if controller not in CONTROLLERS:
        f.fail(f"flight.controller must be one of {list(CONTROLLERS)}, got {controller!r}")
    tracked = f.get("tracked", list, default=list(spec.tracked) if spec and spec.tracked else None)
    if tracked is not None and not all(isinstance(t, str) for t in tracked):
        f.fail(f"flight.tracked must be a list of output names, got {tracked!r}")
    if "commands" in f.table:
        cmds = []
        for i, item in enumerate(f.get("commands", list)):
            cr = _Reader(path, item, f"flight.commands[{i}]")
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
    if "turbulence" in f.table:
        t = f.table["turbulence"]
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
    for k in pr.table:
        properties[k] = pr.get(k, float)

    d = top.sub("design")
    d.check(["method", "options", "point"])
    method = d.get("method", str, default=spec.method if spec else "auto")
    options = dict(d.get("options", dict, default=dict(spec.design_options) if spec else {}))
    default_point = d.get("point", str, default=spec.design_point if spec else None)

    def _fp(reader: _Reader, k: str, text: str) -> str:
        try:
            return parse_flight_point(text).label
        except FlightSmcError as exc:
            reader.fail(f"{reader.key(k)}: {exc}")

    controllers = []
    ct = top.sub("controllers")
    for cname in ct.table:
        r = ct.sub(cname)
        r.check(["design_point", "design_file", "schedule", "variable", "mode", "method", "options"])
        given = [k for k in ("design_point", "design_file", "schedule") if k in r.table]
        if len(given) != 1:
            r.fail(f"controllers.{cname} needs exactly one of design_point, design_file, schedule (got {given})")
        sched = r.get("schedule", list, default=[])
        if "schedule" in r.table and (not sched or not all(isinstance(s, str) for s in sched)):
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
        controllers.append(ControllerSpec(
            name=cname, design_point=_fp(r, "design_point", r.get("design_point", str)) if "design_point" in r.table
            else None, design_file=dfile, schedule=tuple(_fp(r, "schedule", s) for s in sched),
            variable=r.get("variable", str, "mach"), mode=mode, method=r.get("method", str, method),
            options=dict(r.get("options", dict, options))))
    if not controllers:
        if default_point is None:
            d.fail("no [controllers] and no design.point: say where to design")
        controllers.append(ControllerSpec(name="design", design_point=_fp(d, "point", default_point), method=method,
                                          options=options))

    u = top.sub("uncertainty")
    u.check(["mass_delta_lbs", "cg_shift_in", "scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias",
             "turbulence_seed"])
    tables = {}
    for key in ("scale", "offset", "actuator_tau_s", "sensor_noise", "sensor_bias"):
        sr = u.sub(key)
        tables[key] = {k: _distribution(sr, k, v, positive=key in ("actuator_tau_s", "sensor_noise"))
                       for k, v in sr.table.items()}
    unc = Uncertainty(
        mass_delta_lbs=_distribution(u, "mass_delta_lbs", u.table["mass_delta_lbs"]) if "mass_delta_lbs" in u.table
        else None,
        cg_shift_in=_distribution(u, "cg_shift_in", u.table["cg_shift_in"]) if "cg_shift_in" in u.table else None,
        turbulence_seed=u.get("turbulence_seed", bool, True), **tables)

    m = top.sub("metrics")
    m.check(["tracking_scale", "reference"])
    reference = m.get("reference", str, "flight_point")
    if reference not in REFERENCES:
        m.fail(f"metrics.reference must be one of {list(REFERENCES)}, got {reference!r}")
    ms = m.sub("tracking_scale")
    scale = {}
    for k in ms.table:
        scale[k] = ms.get(k, float)
        if not scale[k] > 0:
            ms.fail(f"metrics.tracking_scale.{k} must be > 0, got {scale[k]}")
    for cmd in commands:  # default: the largest command amplitude on the output
        if cmd.output not in ms.table and abs(cmd.amplitude) > 0:
            scale[cmd.output] = max(scale.get(cmd.output, 0.0), abs(cmd.amplitude))

    fr = top.sub("faults")
    fr.check(_FAULTS)
    faults = {}
    for k in _FAULTS:
        ids = fr.get(k, list, default=[])
        if not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in ids):
            fr.fail(f"faults.{k} must be a list of run ids (integers >= 0), got {ids!r}")
        if ids:
            faults[k] = tuple(sorted(ids))

    if controller == "jsbsim-xml":
        unmodelled = [k for k in ("actuator_tau_s", "sensor_noise", "sensor_bias") if getattr(unc, k)]
        if unmodelled:
            u.fail(f"uncertainty.{unmodelled[0]}: the exported JSBSim system (flight.controller = 'jsbsim-xml') "
                   "does not model sensor noise, bias or actuator lag; remove them or fly controller = 'python'")
    return Campaign(name=name, source=str(path), aircraft=aircraft, channel=channel, master_seed=master_seed,
                    runs=runs, flight_points=tuple(points), controllers=tuple(controllers), duration_s=duration,
                    controller_hz=hz, commands=commands, tracked=tuple(tracked) if tracked is not None else None,
                    turbulence=turbulence, properties=properties, uncertainty=unc, tracking_scale=scale,
                    reference=reference, record=record, faults=faults, controller=controller,
                    time_limit_s=time_limit)


# ---------------------------------------------------------------------------------------------
# Preparation (driver): trims and designs, made once per output directory
# ---------------------------------------------------------------------------------------------

def _safe(label: str) -> str:
    return label.replace("=", "").replace(",", "_").replace(".", "p")


def _write_json(path: Path, data: Any) -> None:
    atomic_write(path, json.dumps(data, indent=1) + "\n", "campaign file")


def _cached(path: Path, what: str) -> Any:
    """A file the preparation made (trims, designs, references), read back with bounds; a corrupted
    one is an error that says how to have it remade."""
    try:
        return read_json(path, what, CampaignError)
    except CampaignError as exc:
        raise CampaignError(f"{exc}; delete that file to have it remade") from None


def prepare_campaign(campaign: Campaign, out: Path, *, say: Any = None) -> dict[str, Any]:
    """Trim every point, make every controller's design at every flight point, check the file.

    Done once per output directory: ``campaign.json``, ``trims.json``, ``references.json`` and
    ``designs/`` are written, and reused (not remade) when the directory is resumed. Everything
    is made and checked in memory first and written only when all of it succeeded, ``campaign.json``
    last: a campaign refused during its preparation leaves nothing behind, and a folder without
    ``campaign.json`` holds no campaign (files left there are remade). A design point shared by
    several controllers (the single design's point and a schedule node) is designed once, so that
    those controllers fly the same law there.

    Returns
    -------
    dict
        ``trims`` {label: TrimPoint dict}, ``designs`` {controller: {label: design dict}} and
        ``references`` {label: ideal-model dict} (empty with ``reference = "design"`` or without
        commands).

    Raises
    ------
    CampaignError
        If ``out`` holds another campaign, a file of it is corrupted, or a property or signal the
        campaign names does not exist.
    """
    from .flight.aircraft import load_aircraft
    from .flight.trim import load_trim_point, trim
    from .methods import method as method_entry
    from .scenario import check_design_fits
    from .smcdesign import SMCDesign

    say = say or (lambda *a: None)
    out = check_output_dir(out, "campaign output folder")
    meta_path = out / "campaign.json"
    fp = campaign.fingerprint()
    resumed = meta_path.exists()
    if resumed:
        meta = _cached(meta_path, "the campaign's definition")
        if not isinstance(meta, Mapping) or meta.get("fingerprint") != fp:
            other = meta if isinstance(meta, Mapping) else {}
            raise CampaignError(f"{out} holds results of another campaign definition ({other.get('source')}, "
                                f"fingerprint {str(other.get('fingerprint'))[:12]}, this one {fp[:12]}): use another "
                                "-o directory, or delete that one to start again")
    try:
        ac = load_aircraft(campaign.aircraft)
        ch = ac.channel(campaign.channel)
        controller_frames(campaign.controller_hz, ac.dt_s, CampaignError, option="flight.controller_hz")
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: {exc}") from None
    writes: dict[Path, Any] = {}
    # Trims.
    trims_path = out / "trims.json"
    trims: dict[str, dict] = _cached(trims_path, "the campaign's trims") if resumed and trims_path.exists() else {}
    if not isinstance(trims, dict):
        raise CampaignError(f"{trims_path}: expected an object of trim points; delete that file to have it remade")
    needed = list(campaign.flight_points)
    for c in campaign.controllers:
        needed += [p for p in (c.design_point, *c.schedule) if p]
    missing = [p for p in dict.fromkeys(needed) if p not in trims]
    for p in missing:
        say(f"[{campaign.name}] trimming {ac.name} at {p}")
        trims[p] = trim(ac, p).to_dict()
    if missing:
        writes[trims_path] = trims
    tps = {}
    for k in dict.fromkeys(needed):
        try:
            tps[k] = load_trim_point(trims[k])
        except (FlightSmcError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CampaignError(f"{trims_path}: entry {k!r} is not a trim point ({type(exc).__name__}: {exc}); "
                                "delete that file to have it remade") from None
    # Designs: one file per (controller, flight point), the design that point is flown with.
    designs: dict[str, dict[str, dict]] = {}
    made: dict[tuple[str, str, str], Any] = {}  # (point, method, options) -> design, shared by controllers
    for c in campaign.controllers:
        folder = confined(out, "designs", plain_name(c.name, "controller name", CampaignError))
        files = {p: folder / f"{_safe(p)}.json" for p in campaign.flight_points}
        if resumed and all(f.exists() for f in files.values()):
            designs[c.name] = {p: _cached(f, "a campaign design") for p, f in files.items()}
            loaded = {}
            for p, f in files.items():
                try:
                    loaded[p] = SMCDesign.from_dict(designs[c.name][p], source=str(f))
                except FlightSmcError as exc:
                    raise CampaignError(f"{exc}; delete that file to have it remade") from None
        else:
            loaded = _designs_for(campaign, c, tps, ac, say, made)
            designs[c.name] = {p: d.to_dict() for p, d in loaded.items()}
            writes.update({files[p]: designs[c.name][p] for p in files})
        for d in loaded.values():
            check_design_fits(d, ac, campaign.channel)
            refusal = method_entry(d.method).exports
            if campaign.controller == "jsbsim-xml" and refusal is not None:
                raise CampaignError(f"{campaign.source}: controllers.{c.name}: flight.controller = 'jsbsim-xml' "
                                    f"flies the exported law, but {refusal}")
    # References: one ideal model per flight point, whatever the controller (module docstring).
    references: dict[str, dict] = {}
    if campaign.reference == "flight_point" and campaign.commands:
        refs_path = out / "references.json"
        references = _cached(refs_path, "the campaign's references") if resumed and refs_path.exists() else {}
        missing = [p for p in campaign.flight_points if p not in references]
        for p in missing:
            say(f"[{campaign.name}] reference (ideal model) at {p}")
            references[p] = reference_model(campaign, tps[p], ac)
        if missing:
            writes[refs_path] = references
        references = {p: references[p] for p in campaign.flight_points}
    _preflight(campaign, tps[campaign.flight_points[0]], ac, ch)
    # Everything made and checked: write it, the definition last.
    if not resumed:
        writes[meta_path] = {"format": "flightsmc.campaign/1", "name": campaign.name, "source": campaign.source,
                             "fingerprint": fp, "definition": campaign.definition()}
    for path, data in writes.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_json(path, data)
    return {"trims": trims, "designs": designs, "references": references}


def reference_model(campaign: Campaign, tp: Any, ac: Any) -> dict[str, Any]:
    """The ideal model every controller flown at ``tp`` follows, as plain data (JSON exact).

    :func:`~flightsmc.ideal_model.lqr_ideal_model` of the channel linearised at ``tp`` itself,
    tracking what :func:`~flightsmc.flight.closed_loop.fly` would track, with the input scaling
    :func:`~flightsmc.flight.closed_loop.prepare_flight` uses: the very model ``fly`` builds by
    default for a design made at ``tp`` (it is built here by ``prepare_flight`` itself).
    """
    from types import SimpleNamespace

    from .flight.closed_loop import FlightConfig, prepare_flight
    from .flight.linearise import linearise

    triple = linearise(tp, campaign.channel)
    cfg = FlightConfig(duration_s=campaign.duration_s, controller_hz=campaign.controller_hz,
                       commands=tuple(campaign.commands), tracked=campaign.tracked)
    try:
        model = prepare_flight(SimpleNamespace(triple=triple), tp, cfg, ac, None).model
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: reference at {tp.flight_point.label}: {exc}") from None
    return {"flight_point": tp.flight_point.label, "states": list(triple.states), "inputs": list(triple.inputs),
            "outputs": list(model.outputs), "tracked": list(model.tracked),
            **{k: np.asarray(getattr(model, k), dtype=float).tolist() for k in ("A_m", "B", "C", "L_x", "L_r")},
            **({} if model.B_r is None else {"B_r": np.asarray(model.B_r, dtype=float).tolist()})}


def load_reference(data: Mapping[str, Any]) -> Any:
    """The :class:`~flightsmc.ideal_model.IdealModel` of a :func:`reference_model` dict."""
    from .ideal_model import IdealModel

    return IdealModel(**{k: np.array(data[k], dtype=float) for k in ("A_m", "B", "C", "L_x", "L_r")},
                      tracked=tuple(data["tracked"]), outputs=tuple(data["outputs"]),
                      B_r=np.array(data["B_r"], dtype=float) if "B_r" in data else None)


def _design_at(campaign: Campaign, c: ControllerSpec, tp: Any, say: Any, made: dict | None = None) -> Any:
    from .flight.linearise import linearise
    from .scenario import design_for

    key = (tp.flight_point.label, c.method, json.dumps(dict(c.options), sort_keys=True))
    if made is not None and key in made:
        return made[key]
    t0 = time.perf_counter()
    design = design_for(linearise(tp, campaign.channel), method=c.method, options=c.options)
    say(f"[{campaign.name}] {c.name}: {design.method} design at {tp.flight_point.label} "
        f"({time.perf_counter() - t0:.2f} s)")
    if made is not None:
        made[key] = design
    return design


def _designs_for(campaign: Campaign, c: ControllerSpec, tps: Mapping[str, Any], ac: Any, say: Any,
                 made: dict | None = None) -> dict[str, Any]:
    from .schedule import build_schedule
    from .smcdesign import load_design

    if c.design_file is not None:
        design = load_design(c.design_file)
        return dict.fromkeys(campaign.flight_points, design)
    if c.design_point is not None:
        design = _design_at(campaign, c, tps[c.design_point], say, made)
        return dict.fromkeys(campaign.flight_points, design)
    nodes = [(tps[p], _design_at(campaign, c, tps[p], say, made)) for p in c.schedule]
    try:
        schedule = build_schedule(nodes, variable=c.variable, mode=c.mode)
    except FlightSmcError as exc:
        raise CampaignError(f"{campaign.source}: controllers.{c.name}: {exc}") from None
    return {p: schedule.at(tps[p]) for p in campaign.flight_points}


def _preflight(campaign: Campaign, tp: Any, ac: Any, ch: Any) -> None:
    """Refuse, before any run, properties the model lacks and signals the channel lacks."""
    from .flight.fdm import trimmed_session
    from .flight.mass import MASS_PROPERTIES

    s = trimmed_session(tp, aircraft=ac)
    u = campaign.uncertainty
    props = [("flight.properties", p) for p in campaign.properties]
    props += [(f"uncertainty.{k}", p) for k in ("scale", "offset") for p in getattr(u, k)]
    if u.mass_delta_lbs is not None or u.cg_shift_in is not None:
        props += [("uncertainty.mass_delta_lbs/cg_shift_in", p) for p in MASS_PROPERTIES]
    for where, prop in props:
        if not s.has(prop):
            raise CampaignError(f"{campaign.source}: {where}: JSBSim model {ac.model!r} has no property {prop!r}")
    for key, pool in (("actuator_tau_s", ch.inputs), ("sensor_noise", ch.outputs), ("sensor_bias", ch.outputs)):
        unknown = sorted(set(getattr(u, key)) - set(pool))
        if unknown:
            raise CampaignError(f"{campaign.source}: uncertainty.{key}: {unknown} are not signals of channel "
                                f"{campaign.channel!r} (it has {list(pool)})")
    for name in campaign.tracking_scale:
        if name not in ch.outputs:
            raise CampaignError(f"{campaign.source}: metrics.tracking_scale.{name}: not an output of channel "
                                f"{campaign.channel!r} ({list(ch.outputs)})")


# ---------------------------------------------------------------------------------------------
# One run (worker side)
# ---------------------------------------------------------------------------------------------

def _task(campaign: Campaign, context: Mapping[str, Any], run_id: int, out: Path | None,
          record: bool, *, rrd_url: str | None = None) -> dict[str, Any]:
    """The self-contained payload of one run (plain data: picklable, no live objects).

    ``rrd`` is where :func:`execute_run` writes the recording (a local path, for runs flown in this
    process); ``record`` asks :func:`run_remote` for the recording's bytes instead (or, with
    ``rrd_url``, to write it there through fsspec), so that recordings travel with the results.
    """
    from dataclasses import asdict

    spec = campaign.run_spec(run_id)
    return {
        "campaign": campaign.name, "spec": spec,
        "design": context["designs"][spec["controller"]][spec["flight_point"]],
        "trim": context["trims"][spec["flight_point"]], "aircraft": campaign.aircraft,
        "channel": campaign.channel, "controller": campaign.controller, "time_limit_s": campaign.time_limit_s,
        "reference": context.get("references", {}).get(spec["flight_point"]),
        "flight": {"duration_s": campaign.duration_s, "controller_hz": campaign.controller_hz,
                   "commands": [asdict(c) for c in campaign.commands],
                   "tracked": None if campaign.tracked is None else list(campaign.tracked),
                   "turbulence": None if campaign.turbulence is None else asdict(campaign.turbulence),
                   "properties": dict(campaign.properties)},
        "tracking_scale": dict(campaign.tracking_scale),
        "rrd": str(out / "rrd" / _rrd_name(run_id)) if record and out is not None else None,
        "record": bool(record), "rrd_url": rrd_url,
    }


def _rrd_name(run_id: int) -> str:
    return f"run-{run_id:05d}.rrd"


class RunTimeLimitError(CampaignError):
    """A run took longer than its campaign's ``time_limit_s`` (raised inside the run's thread)."""


class _TimeLimit:
    """Raise :class:`RunTimeLimitError` in the calling thread after ``seconds``.

    The exception is delivered asynchronously (``PyThreadState_SetAsyncExc``) at the thread's next
    Python instruction: the flight loops step JSBSim from Python, so a run is stopped within one
    frame; a single C call that never returns is not interrupted (the cluster's own timeouts apply).
    """

    def __init__(self, seconds: float) -> None:
        import threading

        self.seconds, self.thread = seconds, threading.get_ident()
        self.lock, self.fired, self.done = threading.Lock(), False, False
        self.timer = threading.Timer(seconds, self._fire)
        self.timer.daemon = True

    def _fire(self) -> None:
        import ctypes

        with self.lock:
            if not self.done:
                self.fired = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread),
                                                           ctypes.py_object(RunTimeLimitError))

    def __enter__(self) -> _TimeLimit:
        self.timer.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        import ctypes

        self.timer.cancel()
        with self.lock:
            self.done = True
            if self.fired:  # fired but maybe not yet delivered: withdraw it
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread), None)


def _finite(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def flat_metrics(metrics: Mapping[str, Any], tracking_scale: Mapping[str, float]) -> dict[str, float]:
    """The numeric metrics of a :class:`~flightsmc.flight.closed_loop.FlightRun` as a flat mapping."""
    out: dict[str, float | None] = {}
    tracked = list(metrics.get("tracked", [])) or list(metrics["tracking"])
    errs, peaks = [], []
    for name, v in metrics["tracking"].items():
        out[f"tracking_rms.{name}"] = v["rms"]
        out[f"tracking_peak.{name}"] = v["peak"]
        if name in tracked and v["rms"] is not None:
            sc = float(tracking_scale.get(name, 1.0))
            errs.append(v["rms"] / sc)
            peaks.append(v["peak"] / sc)
    out["tracking_error"] = max(errs) if errs else None
    out["tracking_peak_error"] = max(peaks) if peaks else None
    for name, v in metrics["control"].items():
        out[f"control_rms.{name}"] = v["rms"]
        out[f"control_peak.{name}"] = v["peak"]
        out[f"chattering_per_s.{name}"] = v["chattering_per_s"]
    for key in ("saturation_fraction", "chattering_per_s", "boundary_layer_fraction", "s_rms", "duration_s",
                "reach_time_s", "settling_time_s"):
        out[key] = metrics.get(key)
    return {k: f for k, v in out.items() if v is not None and (f := _finite(v)) is not None}


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Fly one run from its payload (:func:`_task`); returns its row. Never raises for a run's own
    errors (they become ``status: failed``), including a run longer than ``time_limit_s``; a
    test-only ``exit`` fault kills the process."""
    spec = task["spec"]
    row: dict[str, Any] = dict(spec)
    fault = row.pop("fault", None)
    t0 = time.perf_counter()
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    limit = float(task.get("time_limit_s") or TIME_LIMIT_S)
    try:
        try:
            with _TimeLimit(limit):
                result = _fly(task, fault)
        except RunTimeLimitError:
            raise RunTimeLimitError(f"the run took longer than campaign.time_limit_s = {limit:g} s and was "
                                    "stopped") from None
        row.update(result)
        row["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - every run error becomes a row
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_remote(task: Mapping[str, Any]) -> dict[str, Any]:
    """The Dask task of one run: :func:`execute_run` with the recording made in a temporary folder of
    the worker and returned as bytes (``{"row": row, "rrd": bytes | None}``) for the client to write
    under its output folder, or, with ``task["rrd_url"]``, written there through fsspec (any URL
    fsspec opens: ``file://``, ``s3://`` ...). A remote cluster needs no shared file system."""
    import tempfile

    if not task.get("record"):
        return {"row": execute_run(dict(task, rrd=None)), "rrd": None}
    name = _rrd_name(task["spec"]["run_id"])
    with tempfile.TemporaryDirectory(prefix="flightsmc-rrd-") as tmp:
        row = execute_run(dict(task, rrd=str(Path(tmp) / name)))
        data = Path(row["rrd"]).read_bytes() if row.get("status") == "ok" and row.get("rrd") else None
    if data is not None and task.get("rrd_url"):
        import fsspec

        url = f"{task['rrd_url'].rstrip('/')}/{name}"
        try:
            with fsspec.open(url, "wb", auto_mkdir=True) as fh:
                fh.write(data)
        except Exception as exc:  # noqa: BLE001 - the recording failed, the run did not
            row.update(status="failed", error=f"{type(exc).__name__}: writing the recording to {url}: {exc}")
            return {"row": row, "rrd": None}
        row["rrd"] = url
        data = None
    return {"row": row, "rrd": data}


def _fly(task: Mapping[str, Any], fault: str | None) -> dict[str, Any]:
    from .record import write_recording

    spec = task["spec"]
    run, applied = fly_task(task, fault)
    result = {"stable": run.stable, "end_reason": run.end_reason, "applied": applied,
              "metrics": flat_metrics(run.metrics, task["tracking_scale"])}
    if task.get("rrd"):
        rid = f"{task['campaign']}-run{spec['run_id']:05d}"
        title = f"{task['campaign']} run {spec['run_id']} ({spec['controller']} at {spec['flight_point']})"
        result["rrd"] = str(write_recording(task["rrd"], run.record(title), recording_id=rid))
    return result


def fly_task(task: Mapping[str, Any], fault: str | None = None) -> tuple[Any, dict[str, float]]:
    """Fly one run's payload: its :class:`~flightsmc.flight.closed_loop.FlightRun` (time series
    included) and the JSBSim properties the draw wrote. Raises on the run's own errors."""
    from .flight.aircraft import load_aircraft
    from .flight.closed_loop import Command, FlightConfig, Turbulence, fly
    from .flight.fdm import trimmed_session
    from .flight.mass import apply_mass_change
    from .flight.trim import load_trim_point
    from .smcdesign import SMCDesign

    spec, inputs, fl = task["spec"], task["spec"]["inputs"], task["flight"]
    if fault == "raise":
        raise RuntimeError(f"fault injection (test only): run {spec['run_id']} raises")
    if fault == "exit":
        os._exit(13)
    if fault == "hang":
        while True:  # a run that never ends (stopped by the time limit)
            time.sleep(0.01)
    design = SMCDesign.from_dict(task["design"], source=f"design of run {spec['run_id']}")
    tp = load_trim_point(task["trim"])
    ac = load_aircraft(task["aircraft"])
    system = None
    if task.get("controller", "python") == "jsbsim-xml":
        from .flight.jsbsim_export import system_xml
        from .flight.jsbsim_runner import xml_session

        # Exported about the trim it is flown from, the ideal model computed by the host (as fly_jsbsim_xml).
        system = system_xml(design, ac, task["channel"], controller_hz=fl["controller_hz"], dt_s=tp.dt_s,
                            u0=[tp.inputs[n] for n in design.triple.inputs],
                            y0=[tp.outputs[n] for n in design.triple.outputs], ideal_model=None)
        s = xml_session(tp, system, aircraft=ac)
    else:
        s = trimmed_session(tp, aircraft=ac)
    props = dict(fl["properties"])
    applied = apply_mass_change(s, inputs.get("mass_delta_lbs", 0.0), inputs.get("cg_shift_in", 0.0))
    for prop, factor in inputs.get("scale", {}).items():
        props[prop] = s.get(prop) * factor
    for prop, delta in inputs.get("offset", {}).items():
        props[prop] = s.get(prop) + delta
    if fault == "bad_property":
        props[_BAD_PROPERTY] = 1.0
    turb = fl["turbulence"]
    cfg = FlightConfig(
        duration_s=fl["duration_s"], controller_hz=fl["controller_hz"],
        commands=tuple(Command(**c) for c in fl["commands"]),
        tracked=None if fl["tracked"] is None else tuple(fl["tracked"]),
        turbulence=None if turb is None else Turbulence(**(turb | {"seed": inputs["turbulence_seed"]})),
        properties=props, sensor_noise=inputs.get("sensor_noise", {}), sensor_bias=inputs.get("sensor_bias", {}),
        actuator_tau_s=inputs.get("actuator_tau_s", {}), noise_seed=inputs["noise_seed"])
    model = None
    if task.get("reference") is not None:
        model = load_reference(task["reference"])
        ref = task["reference"]
        plant = design.plant  # the plant alone (a design with integral action carries the augmented triple)
        if (tuple(ref["inputs"]), tuple(ref["outputs"])) != (plant.inputs, plant.outputs):
            raise CampaignError(f"the reference at {spec['flight_point']} has inputs {ref['inputs']} and outputs "
                                f"{ref['outputs']}, the design's plant {list(plant.inputs)} and {list(plant.outputs)}")
    if system is not None:
        from .flight.jsbsim_runner import fly_jsbsim_xml

        run = fly_jsbsim_xml(design, tp, cfg, aircraft=ac, session=s, system=system, ideal_model=model)
    else:
        run = fly(design, tp, cfg, aircraft=ac, session=s, ideal_model=model)
    applied.update(props)
    return run, applied


# ---------------------------------------------------------------------------------------------
# Results file and the runner (driver side)
# ---------------------------------------------------------------------------------------------

_ROW_STATUS = ("ok", "failed")


def _check_row(row: Any) -> str | None:
    """Why ``row`` is not a result row (``None`` if it is one)."""
    if not isinstance(row, dict):
        return f"expected an object, got {type(row).__name__}"
    rid = row.get("run_id")
    if isinstance(rid, bool) or not isinstance(rid, int) or not 0 <= rid < MAX_RUNS:
        return f"run_id must be an integer in 0 .. {MAX_RUNS - 1}, got {rid!r}"
    if row.get("status") not in _ROW_STATUS:
        return f"status must be one of {list(_ROW_STATUS)}, got {row.get('status')!r}"
    for key in ("controller", "flight_point"):
        if not isinstance(row.get(key), str):
            return f"{key} must be text, got {row.get(key)!r}"
    metrics = row.get("metrics", {})
    if not isinstance(metrics, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in metrics.values()):
        return "metrics must be an object of finite numbers"
    return None


def iter_results(path: str | Path) -> Iterable[dict[str, Any]]:
    """The rows of a ``results.jsonl``, streamed one line at a time (memory does not grow with the
    file). A torn last line (an interrupted write) is skipped; any other line that is not a row is
    an error.

    Raises
    ------
    CampaignError
        Naming the file, the line and what is wrong with it.
    """
    path = Path(path)
    if not path.exists():
        return
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise CampaignError(f"{path}: cannot read the results ({exc.strerror})") from None
    with fh:
        pending: tuple[int, bytes] | None = None
        for number, raw in enumerate(fh, start=1):
            if pending is not None:  # the line before was not the last one: it must be a row
                yield _parse_row(path, *pending, last=False)
            pending = (number, raw) if raw.strip() else None
        if pending is not None:
            row = _parse_row(path, *pending, last=not pending[1].endswith(b"\n"))
            if row is not None:
                yield row


def _parse_row(path: Path, number: int, raw: bytes, *, last: bool) -> dict[str, Any] | None:
    try:
        if len(raw) > 2**24:
            raise CampaignError("line longer than 16 MiB")
        row = parse_json(raw.decode("utf-8"), f"{path}: line {number}", CampaignError)
        why = _check_row(row)
    except (CampaignError, UnicodeDecodeError) as exc:
        if last:
            return None  # a line torn by an interruption: that run is simply not finished
        raise CampaignError(f"{path}: line {number} is not a result row ({exc}); not a flightsmc results file, "
                            "or edited by hand") from None
    if why is not None:
        if last:
            return None
        raise CampaignError(f"{path}: line {number} is not a result row: {why}")
    return row


def read_results(path: str | Path) -> dict[int, dict[str, Any]]:
    """Rows of a ``results.jsonl`` by run_id (the last row of a run wins; a torn last line is
    skipped; any other line that is not a row is a :class:`~flightsmc.errors.CampaignError`)."""
    return {row["run_id"]: row for row in iter_results(path)}


class _Progress:
    """A one-line progress bar on stderr (redrawn in place on a terminal, every 5 % otherwise)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.new, self.failed = total, done, 0, 0
        self.enabled, self.tty = enabled, sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.step = max(1, (total - done) // 20)

    def update(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.new += 1
        self.failed += row.get("status") != "ok"
        if not self.enabled or not (self.tty or self.new % self.step == 0 or self.done == self.total):
            return
        el = time.perf_counter() - self.t0
        rate = self.new / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * self.done / max(1, self.total))
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{rate:.2f} runs/s, ETA {eta:.0f} s")
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


_ADDRESS = re.compile(r"((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


def check_scheduler_address(address: str) -> str:
    """``address`` if it reads as a Dask scheduler address, ``[tcp://]host:port``.

    Raises
    ------
    CampaignError
    """
    m = _ADDRESS.fullmatch(address or "")
    if m is None or not 0 < int(m.group(4)) < 65536:
        raise CampaignError(f"--scheduler {address!r}: expected a Dask scheduler address such as "
                            "tcp://127.0.0.1:8786")
    return address


def _connect(scheduler: str, timeout_s: float) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``scheduler``, within ``timeout_s``."""
    from distributed import Client

    check_scheduler_address(scheduler)
    try:
        return Client(scheduler, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout_s:g} s "
                            f"({type(exc).__name__}); start one (dask scheduler) or check the address") from None


def _start_cluster(workers: int, allowed_failures: int) -> tuple[Any, Any]:
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        return Client(cluster), cluster


@contextmanager
def _quiet_client_logs() -> Any:
    """The Dask client logs a lost scheduler as tracebacks; the campaign reports it in one line."""
    names = ["distributed"] + [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _unfinished_row(fut: Any) -> tuple[dict[str, Any] | None, Exception | None]:
    """(row, None) for a run's outcome, or (None, the infrastructure fault) when there is no row to write.

    A finished task is the run's row (:func:`execute_run` turns every error of the run into a row);
    ``KilledWorker`` means the run's worker died every time it ran (``allowed-failures`` + 1 times):
    that is the run's doing and a failed row. Anything else (a cancelled future, a lost scheduler or
    connection, a result lost with its worker) is the cluster's and is never written as a row.
    """
    from distributed import KilledWorker

    try:
        return fut.result(), None
    except KilledWorker as exc:
        return {"status": "failed",
                "error": f"KilledWorker: its worker process died every time it ran this run ({exc})"}, None
    except Exception as exc:  # noqa: BLE001 - the cluster's fault, not the run's
        return None, exc


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` did.

    ``finished`` is false when the campaign stopped on an infrastructure fault (``interruption``
    says which); the runs it could not fly have no row and a rerun of the same command flies them.
    """

    out: Path
    ran: int
    skipped: int
    wall_s: float
    run_phase_s: float
    workers: int
    total: int = 0
    failed: int = 0
    finished: bool = True
    interruption: str | None = None
    infra_retries: int = 0
    max_in_flight: int = 0

    @property
    def runs_per_s(self) -> float:
        """Runs finished per second from the first submission to the last completion."""
        return self.ran / self.run_phase_s if self.run_phase_s > 0 else float("nan")

    @property
    def rows(self) -> dict[int, dict[str, Any]]:
        """Every row of the results file (read on demand)."""
        return read_results(self.out / RESULTS)


def _rewrite_results(path: Path, retry_failed: bool) -> set[int]:
    """Keep one row per finished run (the last), drop failed rows when they are to be retried and a
    torn last line; streamed to a temporary file and renamed. Returns the run ids kept."""
    last: dict[int, tuple[int, bool]] = {}  # run_id -> (index of its last row, that row is ok)
    count = 0
    for count, row in enumerate(iter_results(path), start=1):
        last[row["run_id"]] = (count - 1, row["status"] == "ok")
    keep = {i for i, (_, ok) in last.items() if ok or not retry_failed}
    end = path.read_bytes()[-1:] if path.exists() else b""
    if len(keep) == count and end in (b"", b"\n"):
        return keep
    with StagedOutputs() as staged:
        tmp = staged.path(path)
        with tmp.open("w") as fh:
            for k, row in enumerate(iter_results(path)):
                if row["run_id"] in keep and last[row["run_id"]][0] == k:
                    fh.write(json.dumps(row) + "\n")
    return keep


def run_campaign(campaign: Campaign, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 runs: int | None = None, record: bool | None = None, retry_failed: bool = True,
                 progress: bool = True, allowed_failures: int = 1, quiet: bool = False,
                 rrd_url: str | None = None, window: int | None = None,
                 connect_timeout_s: float = 10.0) -> CampaignResult:
    """Run (or resume) a campaign into ``out`` on a Dask cluster; write the summary beside it.

    Parameters
    ----------
    campaign : Campaign
    out : path
        Output directory (created). It is locked while the campaign runs (a second run into it is
        refused at once, naming the holder).
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``), connected to before anything
        is written.
    runs : int, optional
        Run only the first ``runs`` runs (default: the campaign's ``runs``).
    record : bool, optional
        Per-run ``.rrd`` files (default: the campaign's ``record``): made by the workers and returned
        with the row, written by this process into ``out/rrd/`` (or by the workers to ``rrd_url``).
    retry_failed : bool
        Re-run rows marked failed by an earlier execution (default) or keep them.
    allowed_failures : int
        Worker deaths a run may cause before it is a ``KilledWorker`` row (LocalCluster only).
    window : int, optional
        Runs in flight at once (default 4 per worker, at least 8): tasks are submitted as others
        finish, so memory does not grow with the number of runs.

    Raises
    ------
    CampaignError
        If ``out`` is in use or holds another campaign's results, the campaign is inconsistent with
        the model, or the scheduler does not answer.
    """
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    out = Path(out)
    total = campaign.runs if runs is None else runs
    if isinstance(total, bool) or not isinstance(total, int) or not 1 <= total <= MAX_RUNS:
        raise CampaignError(f"--runs must be an integer in 1 .. {MAX_RUNS}, got {total!r}")
    if total > campaign.runs:  # extending a campaign (``runs`` is not part of its definition)
        campaign = replace(campaign, runs=total)
    rec = campaign.record if record is None else record
    client = _connect(scheduler, connect_timeout_s) if scheduler else None  # before any file is written
    created = not out.exists()
    try:
        out = check_output_dir(out, "campaign output folder")
        lock = FolderLock(out, f"campaign {campaign.name}", CampaignError,
                          command=f"campaign run {campaign.source}").acquire()
    except BaseException:
        if client is not None:
            client.close()
        raise
    try:
        try:
            context = prepare_campaign(campaign, out, say=say)
            path = out / RESULTS
            keep = _rewrite_results(path, retry_failed)
        except BaseException:
            lock.release()
            if created and {p.name for p in out.iterdir()} <= {FolderLock.NAME}:
                (out / FolderLock.NAME).unlink(missing_ok=True)
                out.rmdir()  # a refused campaign leaves no folder behind
            raise
        result = _run_todo(campaign, context, out, path, keep, total, client=client, scheduler=scheduler,
                           workers=workers, rec=rec, rrd_url=rrd_url, window=window, progress=progress,
                           quiet=quiet, say=say, allowed_failures=allowed_failures, t_start=t_start)
        client = None  # closed by _run_todo
        if result.ran:
            with (out / "timing.jsonl").open("a") as fh:
                fh.write(json.dumps({"runs": result.ran, "workers": result.workers, "run_phase_s": result.run_phase_s,
                                     "wall_s": result.wall_s, "runs_per_s": result.runs_per_s,
                                     "controller": campaign.controller, "finished": result.finished,
                                     "scheduler": scheduler or "LocalCluster"}) + "\n")
        write_summary(out, iter_results(path), campaign=campaign)
        return result
    finally:
        if client is not None:
            client.close()
        lock.release()


def _run_todo(campaign: Campaign, context: Mapping[str, Any], out: Path, path: Path, keep: set[int], total: int, *,
              client: Any, scheduler: str | None, workers: int | None, rec: bool, rrd_url: str | None,
              window: int | None, progress: bool, quiet: bool, say: Any, allowed_failures: int,
              t_start: float) -> CampaignResult:
    """Fly the runs of ``range(total)`` not in ``keep`` through a bounded window of futures."""
    todo = (i for i in range(total) if i not in keep)
    n_todo = total - sum(1 for i in keep if i < total)
    skipped = total - n_todo
    n_workers = workers or os.cpu_count() or 1
    if skipped:
        say(f"[{campaign.name}] resuming in {out}: {skipped} of {total} runs already done")
    if not n_todo:
        if client is not None:
            client.close()
        return CampaignResult(out=out, ran=0, skipped=skipped, wall_s=time.perf_counter() - t_start,
                              run_phase_s=0.0, workers=n_workers, total=total)
    from distributed import as_completed

    cluster = None
    if client is None:
        client, cluster = _start_cluster(n_workers, allowed_failures)
    ran = failed = retries = 0
    interruption = None
    pending: dict[Any, tuple[int, int]] = {}
    peak = [0]
    t_submit = time.perf_counter()
    with _quiet_client_logs():
        try:
            if scheduler:
                n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            size = window or max(8, 4 * n_workers)
            say(f"[{campaign.name}] {n_todo} runs on {n_workers} worker(s) "
                f"({'scheduler ' + scheduler if scheduler else 'LocalCluster'}, {size} in flight) -> {path}")
            token = uuid.uuid4().hex[:8]
            bar = _Progress(total, skipped, progress and not quiet)
            queue = as_completed()

            def submit(i: int, attempt: int) -> None:
                fut = client.submit(run_remote, _task(campaign, context, i, None, rec, rrd_url=rrd_url), pure=False,
                                    key=f"flightsmc-{campaign.name}-run{i:07d}-{token}-{attempt}")
                pending[fut] = (i, attempt)
                queue.add(fut)
                peak[0] = max(peak[0], len(pending))

            for i in itertools.islice(todo, size):
                submit(i, 0)
            t_submit = time.perf_counter()
            with path.open("a") as fh:
                for fut in queue:
                    i, attempt = pending.pop(fut)
                    outcome, fault = _unfinished_row(fut)
                    fut.release()
                    if fault is not None:
                        if client.status == "running" and attempt < INFRA_RETRIES:
                            retries += 1
                            submit(i, attempt + 1)
                            continue
                        text = " ".join(str(fault).split())[:200]
                        interruption = f"{type(fault).__name__}: {text}" if text else type(fault).__name__
                        break
                    row = outcome.get("row") if "row" in outcome else _killed_row(campaign, i, outcome)
                    if outcome.get("rrd") is not None:
                        target = confined(out, "rrd", _rrd_name(i))
                        target.parent.mkdir(exist_ok=True)
                        atomic_write(target, outcome["rrd"], "recording")
                        row["rrd"] = str(target)
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                    os.fsync(fh.fileno())
                    ran += 1
                    failed += row["status"] != "ok"
                    bar.update(row)
                    nxt = next(todo, None)
                    if nxt is not None:
                        submit(nxt, 0)
            run_phase = time.perf_counter() - t_submit
        finally:
            for fut in pending:
                fut.cancel()
            try:
                client.close(timeout=5)
            except Exception:  # noqa: BLE001 - a client whose scheduler is gone may not close cleanly
                pass
            if cluster is not None:
                cluster.close()
    if interruption is not None:
        say(f"[{campaign.name}] stopped: the cluster failed ({interruption}); {ran} runs written, "
            f"{n_todo - ran} left unwritten")
    return CampaignResult(out=out, ran=ran, skipped=skipped, wall_s=time.perf_counter() - t_start,
                          run_phase_s=run_phase, workers=n_workers, total=total, failed=failed,
                          finished=interruption is None, interruption=interruption, infra_retries=retries,
                          max_in_flight=peak[0])


def _killed_row(campaign: Campaign, run_id: int, outcome: Mapping[str, Any]) -> dict[str, Any]:
    row = dict(campaign.run_spec(run_id))
    row.pop("fault", None)
    row.update(outcome)
    return row


# ---------------------------------------------------------------------------------------------
# Summary
# ---------------------------------------------------------------------------------------------

def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def summarise(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (controller, flight point): counts, success rate, worst/median tracking error
    (a diverged run counts as infinite), worst RMS per output, median/worst saturation."""
    groups: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:  # one pass, keeping numbers only: memory grows with the runs by two floats each
        g = groups.setdefault((r.get("controller", ""), r.get("flight_point", "")),
                              {"runs": 0, "ok": 0, "stable": 0, "errs": [], "sat": [], "per_out": {}})
        g["runs"] += 1
        if r.get("status") != "ok":
            continue
        g["ok"] += 1
        metrics = r.get("metrics", {})
        g["errs"].append(metrics.get("tracking_error", math.inf) if r.get("stable") else math.inf)
        if "saturation_fraction" in metrics:
            g["sat"].append(metrics["saturation_fraction"])
        if r.get("stable"):
            g["stable"] += 1
            for k, v in metrics.items():
                if k.startswith("tracking_rms."):
                    name = k.split(".", 1)[1]
                    g["per_out"][name] = max(g["per_out"].get(name, 0.0), v)
    table = []
    for (ctrl, point), g in sorted(groups.items()):
        errs, sat, n = g["errs"], g["sat"], g["runs"]
        table.append({
            "controller": ctrl, "flight_point": point, "runs": n, "ok": g["ok"], "failed": n - g["ok"],
            "stable": g["stable"], "success_rate": g["stable"] / n if n else 0.0,
            "worst_tracking_error": max(errs) if errs else None, "median_tracking_error": _median(errs),
            "worst_tracking_rms": g["per_out"],
            "median_saturation": _median(sat), "worst_saturation": max(sat) if sat else None,
        })
    return table


def _fmt(v: Any, width: int = 10) -> str:
    if v is None:
        return f"{'-':>{width}}"
    if isinstance(v, float) and math.isinf(v):
        return f"{'inf':>{width}}"
    return f"{v:>{width}.4g}"


_REFERENCE_TEXT = {
    "flight_point": "y_ideal: the ideal model of the flown point's own linearisation, the same for every controller",
    "design": "y_ideal: the ideal model of each flown design's own triple (differs between controllers)",
}


def format_summary(table: Sequence[Mapping[str, Any]], *, reference: str | None = None) -> str:
    """The summary as a text table (and a controller comparison when there are several)."""
    outs = sorted({k for t in table for k in t["worst_tracking_rms"]})
    head = (f"{'controller':<12}{'flight point':<26}{'runs':>5}{'failed':>7}{'success':>8}{'worst err':>10}"
            f"{'median err':>11}" + "".join(f"{'worst rms ' + o:>16}" for o in outs)
            + f"{'med sat':>8}{'worst sat':>10}")
    lines = [head]
    for t in table:
        lines.append(f"{t['controller']:<12}{t['flight_point']:<26}{t['runs']:>5}{t['failed']:>7}"
                     f"{t['success_rate']:>8.2f}{_fmt(t['worst_tracking_error'])}{_fmt(t['median_tracking_error'], 11)}"
                     + "".join(_fmt(t["worst_tracking_rms"].get(o), 16) for o in outs)
                     + f"{_fmt(t['median_saturation'], 8)}{_fmt(t['worst_saturation'])}")
    ctrls = list(dict.fromkeys(t["controller"] for t in table))
    if len(ctrls) > 1:
        by = {(t["controller"], t["flight_point"]): t for t in table}
        points = list(dict.fromkeys(t["flight_point"] for t in table))
        lines += ["", "worst-case tracking error by controller, and the median over the draws (tracking_error = "
                  "max RMS error / tracking scale)",
                  f"{'flight point':<26}" + "".join(f"{c + ' worst':>18}{c + ' median':>18}" for c in ctrls)]
        for p in points:
            lines.append(f"{p:<26}" + "".join(
                _fmt(by[(c, p)][k] if (c, p) in by else None, 18)
                for c in ctrls for k in ("worst_tracking_error", "median_tracking_error")))
    lines.append("")
    lines.append("err: tracking_error = max over tracked outputs of RMS(y - y_ideal) / tracking scale (a diverged "
                 "run counts as inf); success = stable runs / runs; sat = fraction of steps with an input clipped")
    if reference is not None:
        lines.append(_REFERENCE_TEXT.get(reference, f"reference: {reference}"))
    return "\n".join(lines) + "\n"


def write_summary(out: str | Path, rows: Mapping[int, Mapping[str, Any]] | Iterable[Mapping[str, Any]], *,
                  campaign: Campaign | None = None) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.txt`` and the envelope PNGs beside the results."""
    from .flight.flightpoint import parse_flight_point

    out = Path(out)
    table = summarise(rows.values() if isinstance(rows, Mapping) else rows)
    reference = campaign.reference if campaign is not None else None
    if reference is None and (out / "campaign.json").is_file():
        try:
            reference = read_json(out / "campaign.json", "the campaign's definition", CampaignError
                                  )["definition"].get("reference", "design")
        except (CampaignError, KeyError, TypeError, AttributeError):
            reference = None
    text = format_summary(table, reference=reference)
    atomic_write(out / "summary.txt", text, "summary")
    pngs = []
    ctrls = list(dict.fromkeys(t["controller"] for t in table))
    for metric, label in (("worst_tracking_error", "tracking_error"), ("worst_saturation", "saturation")):
        vals = [t[metric] for t in table if t[metric] is not None and math.isfinite(t[metric])]
        lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
        for c in ctrls:
            cells = []
            for t in table:
                if t["controller"] != c:
                    continue
                fp = parse_flight_point(t["flight_point"])
                v = t[metric]
                cells.append((fp.speed, fp.alt_ft, v if v is not None else math.nan))
            path = out / f"envelope_{c}_{label}.png"
            write_png(path, render_envelope(cells, lo, hi))
            pngs.append(path.name)
    summary = {"campaign": campaign.name if campaign else None, "reference": reference, "table": _json_safe(table),
               "plots": pngs}
    _write_json(out / "summary.json", summary)
    return summary


def _json_safe(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_json_safe(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    return v


# ---------------------------------------------------------------------------------------------
# PNG: a minimal encoder and an envelope heat map with a 3x5 pixel font
# ---------------------------------------------------------------------------------------------

def write_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (h, w, 3) uint8 image as an 8-bit RGB PNG (filter 0, zlib)."""
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    return atomic_write(path, png, "PNG")


#: Viridis at five stops (low -> high).
_CMAP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=float)

_GLYPHS = {
    "0": "111101101101111", "1": "010110010010111", "2": "111001111100111", "3": "111001111001111",
    "4": "101101111001001", "5": "111100111001111", "6": "111100111101111", "7": "111001001010010",
    "8": "111101111101111", "9": "111101111001111", ".": "000000000000010", "-": "000000111000000",
    "+": "000010111010000", "e": "000111101110011", "i": "010000010010010", "n": "000110101101101",
    "f": "011010111010010", "M": "101111111101101", "A": "010101111101101", "C": "111100100100111",
    "H": "101101111101101", "L": "100100100100111", "T": "111010010010010", "F": "111100110100100",
    "X": "101101010101101", " ": "000000000000000", "k": "100101110101101", "t": "010111010010011",
}


def _text(img: np.ndarray, x: int, y: int, s: str, color: tuple[int, int, int], scale: int = 2) -> None:
    for ch in s:
        g = _GLYPHS.get(ch, _GLYPHS[" "])
        for k, bit in enumerate(g):
            if bit == "1":
                r, c = divmod(k, 3)
                y0, x0 = y + r * scale, x + c * scale
                img[max(0, y0):y0 + scale, max(0, x0):x0 + scale] = color
        x += 4 * scale


def _text_width(s: str, scale: int = 2) -> int:
    return len(s) * 4 * scale - scale


def _colour(v: float, lo: float, hi: float) -> np.ndarray:
    if not math.isfinite(v):
        return np.array([150, 150, 150], dtype=np.uint8)
    t = 0.0 if hi <= lo else min(1.0, max(0.0, (v - lo) / (hi - lo)))
    x = t * (len(_CMAP) - 1)
    i = min(int(x), len(_CMAP) - 2)
    return np.round(_CMAP[i] + (x - i) * (_CMAP[i + 1] - _CMAP[i])).astype(np.uint8)


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "inf" if v > 0 else "X"
    return f"{v:.3g}"


def render_envelope(cells: Sequence[tuple[float, float, float]], lo: float, hi: float, *,
                    size: tuple[int, int] = (640, 420)) -> np.ndarray:
    """An RGB image: one cell per (speed, altitude, value), coloured on [lo, hi] (grey: diverged or
    failed), its value printed in it; tick labels under/left of the cells, a colour bar on the right."""
    W, H = size
    img = np.full((H, W, 3), 255, dtype=np.uint8)
    left, right, top, bottom = 80, 110, 20, 60
    pw, ph = W - left - right, H - top - bottom
    xs = sorted({c[0] for c in cells})
    ys = sorted({c[1] for c in cells})
    cw = max(30, min(90, pw // max(1, len(xs)) - 6))
    chh = max(24, min(60, ph // max(1, len(ys)) - 6))

    def px(v: float, vals: list[float], span: int, cell: int) -> int:
        if len(vals) == 1:
            return span // 2
        return int(cell / 2 + (v - vals[0]) / (vals[-1] - vals[0]) * (span - cell))

    img[top:top + ph, left - 2:left] = 0
    img[top + ph:top + ph + 2, left - 2:left + pw] = 0
    for x, y, v in cells:
        cx, cy = left + px(x, xs, pw, cw), top + ph - px(y, ys, ph, chh)
        col = _colour(v, lo, hi)
        img[cy - chh // 2:cy + chh // 2, cx - cw // 2:cx + cw // 2] = col
        lum = 0.3 * col[0] + 0.59 * col[1] + 0.11 * col[2]
        s = _num(v)
        _text(img, cx - _text_width(s) // 2, cy - 5, s, (0, 0, 0) if lum > 128 else (255, 255, 255))
    for x in xs:
        s = f"{x:.3g}"
        _text(img, left + px(x, xs, pw, cw) - _text_width(s) // 2, top + ph + 8, s, (0, 0, 0))
    _text(img, left + pw // 2 - _text_width("MACH") // 2, top + ph + 32, "MACH", (0, 0, 0))
    for y in ys:
        s = f"{y / 1000:.3g}"
        _text(img, left - 10 - _text_width(s), top + ph - px(y, ys, ph, chh) - 5, s, (0, 0, 0))
    _text(img, 6, top + 2, "ALT kFT", (0, 0, 0))
    bx, bw = W - right + 30, 20
    for r in range(ph):
        img[top + r, bx:bx + bw] = _colour(hi - (hi - lo) * r / max(1, ph - 1), lo, hi)
    _text(img, bx - 10, top - 14 if top >= 14 else 0, _num(hi), (0, 0, 0))
    _text(img, bx - 10, top + ph + 8, _num(lo), (0, 0, 0))
    return img


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------

def register(sub: argparse._SubParsersAction) -> None:
    """Add ``flightsmc campaign run|summary|rerun``."""
    p = sub.add_parser("campaign", help="envelope sweeps and Monte Carlo campaigns on Dask",
                       description="Run campaigns (TOML) of closed-loop JSBSim flights on a Dask cluster.")
    cs = p.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    r = cs.add_parser("run", help="run or resume a campaign", description=__doc__.split("\n\n")[0],
                      epilog="Exit status: 0 every run flown and ok; 1 every run flown, some failed (rows); 2 bad "
                             f"input; {EXIT_UNFINISHED} the campaign did not finish (the cluster failed): rerun the "
                             "same command to resume.")
    r.add_argument("file", type=Path, help="campaign TOML file")
    r.add_argument("-o", "--out", type=Path, default=None, help="output directory (default out/<campaign name>)")
    r.add_argument("--workers", type=cli_number(lo=1, hi=1024, integer_only=True), default=None,
                   help="LocalCluster worker processes (default: CPU count)")
    r.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://host:port")
    r.add_argument("--connect-timeout", type=cli_number(lo=0.1, hi=600), default=10.0, metavar="S",
                   help="seconds to wait for the scheduler to answer (default 10)")
    r.add_argument("--runs", type=cli_number(lo=1, hi=MAX_RUNS, integer_only=True), default=None, metavar="K",
                   help="run only the first K runs")
    r.add_argument("--record", action="store_true", default=None,
                   help="one .rrd per run, made by the workers and written into OUT/rrd/ by this process")
    r.add_argument("--rrd-url", default=None, metavar="URL",
                   help="with --record: the workers write the .rrd files under this fsspec URL instead "
                        "(e.g. s3://bucket/campaign); nothing travels back")
    r.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed rows instead of retrying")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=_cmd_run)
    s = cs.add_parser("summary", help="(re)write and print the summary of a results directory")
    s.add_argument("out", type=Path, help="campaign output directory")
    s.set_defaults(func=_cmd_summary)
    e = cs.add_parser("rerun", help="re-fly one run of a campaign alone (no Dask), e.g. with a recording")
    e.add_argument("file", type=Path)
    e.add_argument("run_id", type=cli_number(lo=0, hi=MAX_RUNS - 1, integer_only=True))
    e.add_argument("-o", "--out", type=Path, required=True,
                   help="the campaign's output directory (its trims and designs are reused; rrd/ goes there)")
    e.add_argument("--record", action="store_true", help="write OUT/rrd/run-<id>.rrd")
    e.set_defaults(func=_cmd_rerun)


def _cmd_run(args: argparse.Namespace) -> int:
    campaign = load_campaign(args.file)
    if args.rrd_url is not None and not (args.record or campaign.record):
        raise CampaignError("--rrd-url needs --record (or campaign.record = true)")
    out = args.out or Path("out") / campaign.name
    res = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler, runs=args.runs,
                       record=args.record, retry_failed=not args.no_retry_failed, quiet=args.quiet,
                       rrd_url=args.rrd_url, connect_timeout_s=args.connect_timeout)
    print((out / "summary.txt").read_text(), end="")
    print(f"{res.ran} runs flown ({res.skipped} already done), {res.failed} failed; "
          + (f"{res.runs_per_s:.3f} runs/s on {res.workers} worker(s); " if res.ran else "")
          + f"results: {out / RESULTS}")
    if not res.finished:
        left = res.total - res.skipped - res.ran
        print(f"flightsmc campaign run: the campaign did not finish: {left} of {res.total} runs left unwritten "
              f"({res.interruption}); run the same command again to resume", file=sys.stderr)
        return EXIT_UNFINISHED
    return 0 if all(r["status"] == "ok" for r in iter_results(out / RESULTS) if r["run_id"] < res.total) else 1


def _cmd_summary(args: argparse.Namespace) -> int:
    path = args.out / RESULTS
    if not path.exists():
        raise CampaignError(f"{path}: no results file; run `flightsmc campaign run FILE -o {args.out}` first")
    rows = read_results(path)
    if not rows:
        raise CampaignError(f"{path}: holds no result rows; run `flightsmc campaign run FILE -o {args.out}`")
    write_summary(args.out, rows)
    print((args.out / "summary.txt").read_text(), end="")
    return 0


def _cmd_rerun(args: argparse.Namespace) -> int:
    campaign = load_campaign(args.file)
    campaign.run_spec(args.run_id)  # refuses a run the campaign does not have, before anything is written
    if not (args.out / "campaign.json").is_file():
        raise CampaignError(f"{args.out}: no campaign.json; give the output folder of a campaign run "
                            f"(flightsmc campaign run {args.file} -o DIR)")
    with FolderLock(args.out, f"campaign {campaign.name}", CampaignError, command=f"campaign rerun {args.file}"):
        context = prepare_campaign(campaign, args.out)
        row = execute_run(_task(campaign, context, args.run_id, args.out, args.record))
    print(json.dumps(row, indent=1))
    return 0 if row["status"] == "ok" else 1
