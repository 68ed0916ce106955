"""The one Rerun recording schema of flightsmc, and its blueprint.

Units: every series and view name carries its unit in brackets. Angles and angular rates are
recorded in degrees (a design unit ``rad`` becomes ``deg``, ``rad/s`` becomes ``deg/s``); inputs
are the deviation from trim in their normalised command unit, shown as ``[-]``; signals without a
unit are ``[-]``. Outputs and inputs are deviations from trim.

Entity paths (one timeline, ``sim_time``, a duration in seconds):

- ``outputs/<name>/measured``   output (deviation from trim)
- ``outputs/<name>/ideal``      ideal-model output, where there is one (model following)
- ``outputs/<name>/error``      tracking error: ideal - measured (the reference is 0 without an ideal model)
- ``outputs/<name>/command``    the pilot's command on a tracked output: the reference the ideal model is driven with
- ``inputs/<name>/demand``, ``inputs/<name>/applied`` (after clipping), ``inputs/<name>/min`` and
  ``inputs/<name>/max`` (limits), ``inputs/<name>/position_limited`` and ``inputs/<name>/rate_limited``
  (points at the applied value on the samples a position or a rate limit clipped)
- ``inputs/<name>/rate``        the applied input's rate [1/s] (:func:`input_rate`, a backward difference), with
  ``inputs/<name>/rate_min`` and ``inputs/<name>/rate_max`` (±rate limit) and ``inputs/<name>/rate_at_limit``
  (points at the rate on the rate-limited samples)
- ``switching/s<i>`` (named after the input it belongs to, :func:`switching_labels`), ``switching/norm`` (‖s‖),
  ``switching/delta`` and ``switching/minus_delta`` (±δ), ``switching/norm_over_delta`` (‖s‖/δ) and
  ``switching/one`` (the boundary layer's edge, 1), the last two when δ > 0
- ``flight/<key>``              α, β [deg] (NaN below :data:`AIRSPEED_MIN_KTS` of true airspeed, where they
  are undefined), load factor n_z [g], true airspeed and ground speed [kt] (JSBSim runs)
- ``world``                     FRD view coordinates (x north, y east, z down: NED); ``world/trajectory``
  (segments coloured by time), ``world/start``; ``world/aircraft`` (position, ft) and
  ``world/aircraft/body`` (attitude) with an aircraft mesh and body axes drawn :attr:`Layout.body_scale`
  times true size so that it shows against the flown path
- ``events``                    text log (boundary layer reached, left and re-entered, limits, end of run)

The recording is named (:attr:`RunRecord.title`) and carries properties: ``run`` (aircraft, channel,
design point, flight point, method, seed ...: :attr:`RunRecord.properties`), ``metrics`` (the run's
key metrics, in the recorded units, with the RMS rate of each input: :func:`rms_rates`) and ``layout``
(what :func:`layout_blueprint` needs, so that ``flightsmc view`` can lay out several recordings with one
blueprint).

Series are buffered in numpy and sent with ``send_columns`` (one call per series) at the end;
fixed data (styles, the trajectory, the body) are logged once as static. The file is written
beside its final name and renamed when complete.

The module is near 800 lines on purpose: the entity paths written here and the views of the
blueprint that show them are one schema, and keeping them in one file keeps a renamed path from
leaving an empty view behind.
"""

from __future__ import annotations

import json
import math
import os
import re
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["APPLICATION_ID", "AIRSPEED_MIN_KTS", "RunRecord", "Layout", "blueprint", "layout_blueprint",
           "layout_of", "merge_layouts", "display_unit", "boundary_layer_events", "key_metrics",
           "write_recording", "save_atomically", "send_series", "data_range", "time_series_view", "input_rate",
           "rms_rates", "switching_labels", "events_view", "entity_part", "png_bytes", "INPUT_RATE_UNIT"]

APPLICATION_ID = "flightsmc"

#: Below this true airspeed [kt] α and β are recorded as NaN (undefined at hover).
AIRSPEED_MIN_KTS = 10.0

#: Flight-data keys of the runners: (label, unit).
FLIGHT_QUANTITIES = {
    "alpha_deg": ("alpha", "deg"),
    "beta_deg": ("beta", "deg"),
    "nz_g": ("n_z", "g"),
    "airspeed_kts": ("true airspeed", "kt"),
    "groundspeed_kts": ("ground speed", "kt"),
    "phi_deg": ("bank angle phi", "deg"),
    "theta_deg": ("pitch attitude theta", "deg"),
    "heading_change_deg": ("heading change since the start", "deg"),
    "gamma_deg": ("flight-path angle gamma", "deg"),
    "altitude_change_ft": ("altitude change", "ft"),
}

# Colours for the dark theme: light lines on a dark background.
_MEASURED = (110, 180, 255)
_IDEAL = (255, 170, 60, 150)
_ERROR = (225, 140, 255)
_APPLIED = (110, 180, 255)
# The demand is a wide translucent band under the applied input: where no limit holds the two coincide and
# both still show.
_DEMAND = (200, 200, 200, 110)
_LIMIT = (255, 90, 90)
# Markers must not vanish on the red limit line: white diamonds at a position limit, yellow crosses at a rate limit.
_POSITION_LIMITED = (255, 255, 255)
_RATE_LIMITED = (255, 210, 40)
_RATE = (120, 230, 160)
_RATE_LIMIT = (255, 150, 60)
_COMMAND = (235, 235, 235)
# The requirement's acceptable RMS: a quiet green band around zero on the error plots.
_BAND = (120, 220, 120, 160)
_BAND_SERIES = ("acceptable_hi", "acceptable_lo")
_NORM = (240, 240, 240)
_DELTA = (255, 130, 130)
_PALETTE = ((90, 200, 255), (255, 200, 60), (140, 240, 120), (255, 120, 200), (180, 150, 255), (255, 150, 90),
            (90, 230, 210), (230, 230, 120))


@dataclass(frozen=True)
class RunRecord:
    """Everything one recording holds (arrays of N samples, in the design's units).

    Attributes
    ----------
    t : (N,) ndarray
    outputs : mapping of name to (N,) ndarray
    inputs : mapping of name to (N,) ndarray
        Applied input deviations.
    s : (N, m) ndarray
    delta : float
    ideal : mapping of output name to (N,) ndarray
    demands : mapping of input name to (N,) ndarray
        Input deviations the law asked for, before clipping.
    limits : mapping of input name to (lo, hi)
        In deviation coordinates.
    flight : mapping of name to (N,) ndarray
        Keys of :data:`FLIGHT_QUANTITIES` (``airspeed_kts`` masks α and β below :data:`AIRSPEED_MIN_KTS`).
    position_ft : (N, 3) ndarray or None
        NED position relative to the start.
    quaternion_xyzw : (N, 4) ndarray or None
        Body attitude (NED to body).
    events : sequence of (time, level, text)
    title : str
        The recording's name: say the scenario, the aircraft and the flight point.
    units : mapping of signal name to unit
        The design triple's units (``rad``, ``rad/s``, ``ft/s``, ``norm`` ...); see :func:`display_unit`.
    position_limited, rate_limited : mapping of input name to (N,) bool ndarray
        Samples at which a position or a rate limit clipped the input.
    properties : mapping of str to str, int, float or bool
        What the run was: ``aircraft``, ``channel``, ``design_point``, ``flight_point``, ``method``,
        ``seed``, ``scenario`` ... (None values are left out).
    metrics : mapping
        The run's metrics (:func:`flightsmc.flight.closed_loop.flight_metrics` or
        :func:`flightsmc.linear_sim.run_metrics`); :func:`key_metrics` picks what is recorded.
    commands : mapping of output name to (N,) ndarray
        The pilot's command: the reference the ideal model is driven with, per tracked output (design units).
    rate_limits : mapping of input name to float
        Rate limit of each input [input unit/s]; drawn as ±limit lines on the input's rate plot.
    acceptable_rms : mapping of output name to float
        The requirement's acceptable RMS of each output (design units); drawn as a ± band on its error plot.
    loop_page : (H, W, 3) uint8 ndarray or None
        The design's loop page (:func:`flightsmc.loop_page.loop_page`), shown on a tab of its own.
    """

    t: np.ndarray
    outputs: Mapping[str, np.ndarray]
    inputs: Mapping[str, np.ndarray]
    s: np.ndarray
    delta: float
    ideal: Mapping[str, np.ndarray] = field(default_factory=dict)
    demands: Mapping[str, np.ndarray] = field(default_factory=dict)
    limits: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    flight: Mapping[str, np.ndarray] = field(default_factory=dict)
    position_ft: np.ndarray | None = None
    quaternion_xyzw: np.ndarray | None = None
    events: Sequence[tuple[float, str, str]] = ()
    title: str = "flightsmc run"
    units: Mapping[str, str] = field(default_factory=dict)
    position_limited: Mapping[str, np.ndarray] = field(default_factory=dict)
    rate_limited: Mapping[str, np.ndarray] = field(default_factory=dict)
    properties: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    commands: Mapping[str, np.ndarray] = field(default_factory=dict)
    rate_limits: Mapping[str, float] = field(default_factory=dict)
    acceptable_rms: Mapping[str, float] = field(default_factory=dict)
    loop_page: np.ndarray | None = None


def display_unit(unit: str | None) -> tuple[str, float]:
    """(recorded unit, factor from the design unit): ``rad`` -> ``deg``, ``rad/s`` -> ``deg/s``,
    ``norm`` and no unit -> ``-``; any other unit is kept with factor 1."""
    u = (unit or "").strip()
    if u in ("", "norm", "-"):
        return "-", 1.0
    if u.startswith("rad"):
        return "deg" + u[3:], 180.0 / math.pi
    return u, 1.0


#: Unit of an input's rate: inputs are recorded in their normalised command unit ``[-]``, their rates per second.
INPUT_RATE_UNIT = "1/s"


def input_rate(t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times, rate) of an applied input: the backward difference (u[k] - u[k-1]) / (t[k] - t[k-1]) at t[k].

    The rate limiter bounds the step between successive commands, so on a run recorded every
    controller step a rate-limited sample has ``|rate|`` equal to the limit; recorded every few steps
    the rate is the mean over the interval (never above the limit either).
    """
    t, u = np.asarray(t, dtype=float).reshape(-1), np.asarray(u, dtype=float).reshape(-1)
    if t.size < 2:
        return np.zeros(0), np.zeros(0)
    return t[1:], np.diff(u) / np.diff(t)


def rms_rates(record: RunRecord) -> dict[str, float]:
    """``{"<input> rms rate [1/s]": RMS of its :func:`input_rate`}``: what a rate-limited actuator is asked
    for (the figure to weigh against its rate limit)."""
    out = {}
    for name, series in record.inputs.items():
        _, rate = input_rate(record.t, series)
        if rate.size:
            out[f"{name} rms rate [{INPUT_RATE_UNIT}]"] = float(np.sqrt(np.mean(rate**2)))
    return out


def switching_labels(n_s: int, inputs: Sequence[str], outputs: Sequence[str]) -> list[str]:
    """Names of the switching functions s_i: after the input each belongs to (one s_i per input, FCB = I), or
    after the output when there is one per output instead; plain ``s<i>`` otherwise."""
    owners = list(inputs) if n_s == len(inputs) else list(outputs) if n_s == len(outputs) else []
    return [f"s{i + 1} ({owners[i]})" if owners else f"s{i + 1}" for i in range(n_s)]


def _flight_label(key: str) -> tuple[str, str]:
    if key in FLIGHT_QUANTITIES:
        return FLIGHT_QUANTITIES[key]
    for suffix, unit in (("_deg", "deg"), ("_kts", "kt"), ("_ft", "ft"), ("_fps", "ft/s"), ("_g", "g")):
        if key.endswith(suffix):
            return key[: -len(suffix)], unit
    return key, "-"


@dataclass(frozen=True)
class Layout:
    """What the blueprint shows: the signals, in recorded units, and the y range of each plot.

    Attributes
    ----------
    outputs : tuple of (name, unit)
    inputs : tuple of str
    n_s : int
        Number of switching functions.
    flight : tuple of str
        Flight-data keys.
    world : bool
        Whether there is a 3D pose.
    plots : mapping of plot key to (lo, hi, series)
        Range of the data of each plot with several series and how many series it shows (keys
        ``outputs/<name>``, ``inputs/<name>``, ``switching/norm``, ``switching/s``): the blueprint
        leaves room above the data for the legend.
    body_scale : float
        The aircraft is drawn this many times its true size.
    loop : bool
        Whether there is a loop page.
    """

    outputs: tuple[tuple[str, str], ...]
    inputs: tuple[str, ...]
    n_s: int
    flight: tuple[str, ...] = ()
    world: bool = False
    plots: Mapping[str, tuple[float, float, int]] = field(default_factory=dict)
    body_scale: float = 1.0
    loop: bool = False

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> Layout:
        d = json.loads(text)
        return cls(outputs=tuple((n, u) for n, u in d["outputs"]), inputs=tuple(d["inputs"]), n_s=int(d["n_s"]),
                   flight=tuple(d["flight"]), world=bool(d["world"]),
                   plots={k: (float(v[0]), float(v[1]), int(v[2])) for k, v in d["plots"].items()},
                   body_scale=float(d.get("body_scale", 1.0)), loop=bool(d.get("loop", False)))


def merge_layouts(layouts: Iterable[Layout]) -> Layout:
    """One layout for several recordings: every signal of any of them (first-seen order) and y
    plot ranges that hold all their data, so that the same panels line up."""
    layouts = list(layouts)
    outputs: dict[str, str] = {}
    inputs: dict[str, None] = {}
    flight: dict[str, None] = {}
    plots: dict[str, tuple[float, float, int]] = {}
    for lay in layouts:
        for name, unit in lay.outputs:
            outputs.setdefault(name, unit)
        inputs.update(dict.fromkeys(lay.inputs))
        flight.update(dict.fromkeys(lay.flight))
        for key, (lo, hi, n) in lay.plots.items():
            a, b, k = plots.get(key, (lo, hi, n))
            plots[key] = (min(a, lo), max(b, hi), max(k, n))
    return Layout(outputs=tuple(outputs.items()), inputs=tuple(inputs),
                  n_s=max((lay.n_s for lay in layouts), default=0),
                  flight=tuple(flight), world=any(lay.world for lay in layouts), plots=plots,
                  body_scale=max((lay.body_scale for lay in layouts), default=1.0),
                  loop=any(lay.loop for lay in layouts))


def data_range(arrays: Iterable[Any], series: int) -> tuple[float, float, int]:
    """(lo, hi, series) of the finite values of ``arrays``."""
    finite = [a[np.isfinite(a)] for a in (np.asarray(x, dtype=float).ravel() for x in arrays)]
    values = np.concatenate(finite) if finite else np.zeros(0)
    return (float(values.min()), float(values.max()), series) if values.size else (-1.0, 1.0, series)


#: Estimated plot height [points] of a tab's full height, and of one legend row (Rerun's defaults, 1920x1080).
_TAB_HEIGHT_PT, _LEGEND_ROW_PT = 880.0, 18.0


def _y_axis(plot: tuple[float, float, int] | None, height_pt: float) -> rrb.ScalarAxis | None:
    """The data's range with room above it for the legend (top right corner) of a plot about
    ``height_pt`` high; None (automatic range) for a single series."""
    if plot is None or plot[2] < 2:
        return None
    lo, hi, rows = plot
    span = hi - lo
    if not span > 0:
        span = max(abs(hi), 1.0) * 0.1
        lo, hi = lo - span / 2, hi + span / 2
    lo, hi, span = lo - 0.04 * span, hi + 0.04 * span, 1.08 * span
    share = min(0.6, (rows * _LEGEND_ROW_PT + 16.0) / max(height_pt, 1.0))
    return rrb.ScalarAxis(range=(lo, hi + span * share / (1.0 - share)))


@dataclass(frozen=True)
class _Scaled:
    """A record's series in recorded units (:func:`display_unit`)."""

    outputs: dict[str, np.ndarray]
    ideal: dict[str, np.ndarray]
    error: dict[str, np.ndarray]
    commands: dict[str, np.ndarray]
    units: dict[str, str]
    flight: dict[str, np.ndarray]
    s: np.ndarray


def _scaled(record: RunRecord) -> _Scaled:
    t = np.asarray(record.t, dtype=float)
    outputs, ideal, error, commands, units = {}, {}, {}, {}, {}
    for name, series in record.outputs.items():
        unit, k = display_unit(record.units.get(name))
        units[name] = unit
        outputs[name] = np.asarray(series, dtype=float) * k
        if name in record.commands:
            commands[name] = np.asarray(record.commands[name], dtype=float) * k
        if name in record.ideal:
            ideal[name] = np.asarray(record.ideal[name], dtype=float) * k
        error[name] = ideal.get(name, np.zeros_like(outputs[name])) - outputs[name]
    flight = {key: np.asarray(v, dtype=float).copy() for key, v in record.flight.items()}
    if "airspeed_kts" in flight:
        slow = ~(flight["airspeed_kts"] >= AIRSPEED_MIN_KTS)
        for key in ("alpha_deg", "beta_deg"):
            if key in flight:
                flight[key][slow] = np.nan
    s = np.asarray(record.s, dtype=float)
    s = s.reshape(t.size, -1) if s.size else np.zeros((t.size, s.shape[-1] if s.ndim == 2 else 0))
    return _Scaled(outputs, ideal, error, commands, units, flight, s)


def _band(record: RunRecord, name: str) -> float | None:
    """The acceptable RMS of output ``name`` in recorded units, or None when the record has none."""
    value = record.acceptable_rms.get(name)
    if value is None or not (math.isfinite(value) and value > 0):
        return None
    return float(value) * display_unit(record.units.get(name))[1]


def entity_part(name: str, *, empty: str = "_") -> str:
    """``name`` as one part of an entity path: every run of characters other than letters, digits, ``_``, ``.``
    and ``-`` made one ``_`` (``empty`` when nothing is left)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or empty


def png_bytes(image: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 RGB image as PNG bytes (a recording keeps pictures compressed)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


def _body_scale(position_ft: np.ndarray | None) -> float:
    """Drawn size of a 50 ft aircraft: true size, or larger so that it is 1/25 of the flown path."""
    if position_ft is None or len(position_ft) == 0:
        return 1.0
    extent = float(np.max(np.ptp(np.asarray(position_ft, dtype=float), axis=0)))
    return max(1.0, extent / 25.0 / BODY_LENGTH_FT)


#: Length of the drawn aircraft at true size [ft].
BODY_LENGTH_FT = 50.0


def layout_of(record: RunRecord) -> Layout:
    """The :class:`Layout` of one record (signals, recorded units, data ranges of the plots)."""
    sc = _scaled(record)
    plots = {}
    for name in sc.outputs:
        plots[f"outputs/{name}"] = data_range([sc.outputs[name], sc.ideal.get(name, []), sc.commands.get(name, [])],
                                               1 + (name in sc.ideal) + (name in sc.commands))
        band = _band(record, name)
        if band is not None:  # the band's two lines make the range fixed, and shared by the runs of a folder
            plots[f"errors/{name}"] = data_range([sc.error[name], [-band, band]], 3)
    for name, series in record.inputs.items():
        flags = [f for f in (record.position_limited.get(name), record.rate_limited.get(name))
                 if f is not None and np.any(f)]
        rows = 1 + (name in record.demands) + 2 * (name in record.limits) + len(flags)
        demand = np.asarray(record.demands.get(name, []), dtype=float)
        if name in record.limits:  # a demand far beyond the limits must not squash the applied input
            lo, hi = record.limits[name]
            demand = np.clip(demand, lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo))
        plots[f"inputs/{name}"] = data_range([series, demand, list(record.limits.get(name, ()))], rows)
        _, rate = input_rate(record.t, series)
        limit = record.rate_limits.get(name)
        marks = record.rate_limited.get(name)
        rows = 1 + 2 * (limit is not None) + (marks is not None and bool(np.any(marks)))
        plots[f"inputs/{name}/rate"] = data_range([rate, [] if limit is None else [-limit, limit]], rows)
    if sc.s.shape[1]:
        plots["switching/norm"] = data_range([np.linalg.norm(sc.s, axis=1), [0.0, record.delta]], 2)
        plots["switching/s"] = data_range([sc.s, [-record.delta, record.delta]], sc.s.shape[1] + 2)
        if record.delta > 0:  # ‖s‖/δ, its reaching phase cut at 10 so that the line at 1 stays readable
            ratio = np.minimum(np.linalg.norm(sc.s, axis=1) / record.delta, _RATIO_SHOWN)
            plots["switching/ratio"] = data_range([ratio, [0.0, 1.0]], 2)
    world = record.position_ft is not None and record.quaternion_xyzw is not None
    return Layout(outputs=tuple(sc.units.items()), inputs=tuple(record.inputs), n_s=sc.s.shape[1],
                  flight=tuple(sc.flight), world=world, plots=plots,
                  body_scale=_body_scale(record.position_ft) if world else 1.0, loop=record.loop_page is not None)


#: ‖s‖/δ plots show at most this much of the reaching phase (the data above it is recorded, only cut off the axis).
_RATIO_SHOWN = 10.0


def time_series_view(origin: str, name: str, *, contents: Sequence[str] | None = None,
                     plot: tuple[float, float, int] | None = None,
                     height_pt: float = _TAB_HEIGHT_PT) -> rrb.TimeSeriesView:
    """A time-series view; with several series (``plot``) its legend sits top right above the data."""
    legend = plot is not None and plot[2] > 1
    return rrb.TimeSeriesView(
        origin=origin, name=name, contents=list(contents) if contents else "$origin/**",
        axis_y=_y_axis(plot, height_pt) if legend else None,
        plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=legend),
    )


#: The series of an input's position plot and of its rate plot (children of ``inputs/<name>``).
_POSITION_SERIES = ("demand", "applied", "min", "max", "position_limited", "rate_limited")
_RATE_SERIES = ("rate", "rate_min", "rate_max", "rate_at_limit")


def _rows(views: Sequence[Any], per_row: int) -> list[rrb.Horizontal]:
    return [rrb.Horizontal(*views[i:i + per_row]) for i in range(0, len(views), per_row)]


def events_view(origin: str, name: str, *, contents: Sequence[str] | None = None) -> rrb.TextLogView:
    """A text-log view of events: simulated time, level and text (the entity path column hidden)."""
    return rrb.TextLogView(origin=origin, name=name, contents=contents or "$origin/**", columns=rrb.TextLogColumns(
        timeline_columns=[rrb.encodings.TimelineColumn("sim_time")],
        text_log_columns=[rrb.encodings.TextLogColumn(kind, visible=kind != "EntityPath")
                          for kind in ("EntityPath", "LogLevel", "Body")]))


def layout_blueprint(layout: Layout, *, tab: int = 0) -> rrb.Blueprint:
    """The saved layout: tabs for tracking (each output against its ideal model, over its error; with
    more than 3 outputs the errors get a tab of their own, so that the plots stay tall enough for
    their axis labels), actuators, the sliding variable and flight data (one plot per quantity),
    beside the 3D view, the run's name and outcome, and the events; ``tab`` is the one shown first
    (0: tracking)."""
    r = layout.plots
    n_out = len(layout.outputs)
    per_row = n_out if n_out <= 3 else math.ceil(n_out / 2)
    n_rows = math.ceil(n_out / per_row)
    paired = n_rows == 1  # up to 3 outputs: each over its error; more: the errors on a tab of their own
    out_h = _TAB_HEIGHT_PT / n_rows * (0.6 if paired else 1.0) - 30.0
    outputs = [time_series_view(f"/outputs/{n}", f"{n} [{u}]",
                                contents=["$origin/ideal", "$origin/command", "$origin/measured"],
                                plot=r.get(f"outputs/{n}"), height_pt=out_h) for n, u in layout.outputs]
    errors = [time_series_view(f"/outputs/{n}", f"{n} error: ideal - measured [{u}]",
                               contents=["$origin/error", *(f"$origin/{k}" for k in _BAND_SERIES)],
                               plot=r.get(f"errors/{n}"), height_pt=out_h * 2 / 3)
              for n, u in layout.outputs]
    if paired:
        tabs = [rrb.Horizontal(*[rrb.Vertical(o, e, row_shares=[3, 2]) for o, e in zip(outputs, errors, strict=True)],
                               name="tracking")]
    else:
        tabs = [rrb.Vertical(*_rows(outputs, per_row), name="tracking"),
                rrb.Vertical(*_rows(errors, per_row), name="tracking errors")]
    per_row = 2 if len(layout.inputs) > 1 else 1
    in_h = _TAB_HEIGHT_PT / math.ceil(len(layout.inputs) / per_row) / 2 - 30.0
    actuators = rrb.Vertical(*_rows([rrb.Vertical(
        time_series_view(f"/inputs/{n}", f"{n} [-] (deviation from trim)",
                         contents=[f"$origin/{k}" for k in _POSITION_SERIES], plot=r.get(f"inputs/{n}"),
                         height_pt=in_h),
        time_series_view(f"/inputs/{n}", f"{n} rate [{INPUT_RATE_UNIT}] against its rate limit",
                         contents=[f"$origin/{k}" for k in _RATE_SERIES], plot=r.get(f"inputs/{n}/rate"),
                         height_pt=in_h))
        for n in layout.inputs], per_row), name="actuators")
    s_paths = [f"/switching/s{i + 1}" for i in range(layout.n_s)]
    half = _TAB_HEIGHT_PT / 2 - 30.0
    if "switching/ratio" in r:
        first = time_series_view("/switching", "||s|| / delta: inside the boundary layer below 1 [-]",
                      contents=["$origin/norm_over_delta", "$origin/one"], plot=r["switching/ratio"], height_pt=half)
    else:  # δ = 0: no ratio to draw
        first = time_series_view("/switching", "||s|| against the boundary layer delta [-]",
                      contents=["$origin/norm", "$origin/delta"], plot=r.get("switching/norm"), height_pt=half)
    sliding = rrb.Vertical(
        first,
        time_series_view("/switching", "s_i against +-delta [-]",
                         contents=[*s_paths, "$origin/delta", "$origin/minus_delta"], plot=r.get("switching/s"),
                         height_pt=half),
        name="sliding variable")
    tabs += [actuators, sliding] if layout.n_s else [actuators]  # a law without a sliding variable (lqg): none
    if layout.flight:
        views = [time_series_view(f"/flight/{key}", "{} [{}]".format(*_flight_label(key))) for key in layout.flight]
        tabs.append(rrb.Vertical(*_rows(views, 3), name="flight data"))
    if layout.loop:
        tabs.append(rrb.Spatial2DView(origin="/loop", name="loop: Bode, Nichols, poles"))
    events = events_view("/events", "events")
    left = rrb.Tabs(*tabs, active_tab=tab)
    run = rrb.TextDocumentView(origin="/run", name="run")
    if layout.world:
        scale = " (aircraft enlarged)" if layout.body_scale > 1 else ""
        view3d = rrb.Spatial3DView(
            origin="/world/aircraft", contents=["/world/**"], name=f"3D: NED, follows the aircraft{scale}",
            line_grid=False,  # the view's own grid rides with its origin, the aircraft: /world/ground stays put
            eye_controls=rrb.EyeControls3D(position=_eye(layout.body_scale), look_target=[0.0, 0.0, 0.0],
                                           eye_up=[0.0, 0.0, -1.0]))
        main = rrb.Horizontal(left, rrb.Vertical(view3d, run, events, row_shares=[5, 1.4, 3.6]), column_shares=[3, 2])
    else:
        main = rrb.Vertical(left, rrb.Horizontal(run, events, column_shares=[1, 2]), row_shares=[4, 1])
    # Following: the viewer opens at the run's end, the whole path flown and the aircraft where it ended.
    return rrb.Blueprint(main, rrb.TimePanel(state="collapsed", play_state="following"), collapse_panels=True)


def _eye(body_scale: float) -> list[float]:
    """Chase-camera position relative to the aircraft (FRD of the world: behind, to the left, above)."""
    length = BODY_LENGTH_FT * body_scale
    return [-2.5 * length, -1.8 * length, -1.2 * length]


def blueprint(record: RunRecord) -> rrb.Blueprint:
    """The saved layout of one record (:func:`layout_blueprint` of :func:`layout_of`)."""
    return layout_blueprint(layout_of(record))


def boundary_layer_events(t: np.ndarray, s_norm: np.ndarray, delta: float, *,
                          min_gap_s: float = 0.5) -> list[tuple[float, str, str]]:
    """Events when ‖s‖ leaves the boundary layer ‖s‖ <= δ after first reaching it, and when it
    re-enters; excursions less than ``min_gap_s`` apart count as one.

    The first entry is not repeated here (the runners log it).
    """
    t = np.asarray(t, dtype=float)
    inside = np.asarray(s_norm, dtype=float) <= delta
    if not inside.any():
        return []
    first = int(np.argmax(inside))
    out = ~inside[first:]
    edges = np.flatnonzero(np.diff(np.concatenate([[False], out, [False]]).astype(int)))
    spans = [[first + a, first + b] for a, b in zip(edges[::2], edges[1::2], strict=True)]
    merged: list[list[int]] = []
    for a, b in spans:
        if merged and t[a] - t[merged[-1][1] - 1] < min_gap_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    events = []
    for a, b in merged:
        peak = float(np.max(s_norm[a:b]))
        events.append((float(t[a]), "WARN", f"||s|| left the boundary layer (delta={delta:g}; peak ||s|| "
                                            f"{peak:.3g} = {peak / delta:.2g} delta)" if delta > 0 else
                       "||s|| left the boundary layer"))
        if b < t.size:
            events.append((float(t[b]), "INFO", f"||s|| re-entered the boundary layer after {t[b] - t[a]:.2f} s"))
    return events


def run_summary(record: RunRecord, metrics: Mapping[str, Any], body_scale: float) -> str:
    """The ``run`` text (markdown, three short lines): the recording's name, what was flown, how it went."""
    skip = ("scenario", "flight_point", "controller")
    props = [f"{k.replace('_', ' ')} {v}" for k, v in record.properties.items() if v is not None and k not in skip]
    outcome = [str(metrics[k]) for k in ("end_reason",) if k in metrics]
    if "diverged" in metrics:
        outcome.append("diverged" if metrics["diverged"] else "converged")
    for key, label in (("boundary_layer_fraction", "in boundary layer"), ("saturation_fraction", "at a limit")):
        if isinstance(metrics.get(key), int | float):
            outcome.append(f"{label} {metrics[key]:.0%}")
    rms = [f"{name} {v:.3g} {unit.strip('[]')}" for name, unit, v in
           (k.removeprefix("tracking rms ").rsplit(" ", 1) + [v] for k, v in metrics.items()
            if k.startswith("tracking rms "))]
    if rms:
        outcome.append("rms error " + ", ".join(rms))
    rates = [f"{k.split(' rms rate ')[0]} {v:.2g}/s" for k, v in metrics.items() if " rms rate [" in k]
    if rates:
        outcome.append("rms rate " + ", ".join(rates))
    if body_scale > 1:
        props.append(f"(3D: aircraft drawn {body_scale:.0f}x size)")
    return "\n\n".join(line for line in (f"**{record.title}**", " · ".join(props), " · ".join(outcome)) if line)


def key_metrics(metrics: Mapping[str, Any], units: Mapping[str, str]) -> dict[str, Any]:
    """The run's key metrics as flat properties, per-output figures in recorded units (``units``:
    output name to its design unit)."""
    out: dict[str, Any] = {}
    for key in ("stable", "end_reason", "diverged", "reach_time_s", "settling_time_s", "boundary_layer_fraction",
                "saturation_fraction", "chattering_per_s", "s_rms", "duration_s"):
        value = metrics.get(key)
        if isinstance(value, bool | int | float | str):
            out[key] = value
    for group, what in (("tracking", "tracking rms"), ("steady_state_error", "steady-state error")):
        for name, value in (metrics.get(group) or {}).items():
            value = value.get("rms") if isinstance(value, Mapping) else value
            if isinstance(value, int | float):
                unit, k = display_unit(units.get(name))
                out[f"{what} {name} [{unit}]"] = float(value) * k
    for name, fractions in (metrics.get("inputs") or {}).items():
        for key in ("position_limited_fraction", "rate_limited_fraction"):
            if isinstance(fractions.get(key), int | float):
                out[f"{name} {key.replace('_', ' ')}"] = float(fractions[key])
    return out


def send_series(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray) -> None:
    """Send one scalar series ``values`` (N,) at times ``t`` (N,) with one ``send_columns`` call."""
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=float))],
        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float).reshape(-1)),
    )


def _style(rec: rr.RecordingStream, path: str, name: str, color: Sequence[int], width: float = 1.5) -> None:
    rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)


def _points(rec: rr.RecordingStream, path: str, name: str, color: Sequence[int], t: np.ndarray,
            values: np.ndarray, flags: np.ndarray, marker: str = "Circle") -> None:
    flags = np.asarray(flags, dtype=bool).reshape(-1)
    if not flags.any():
        return
    rec.log(path, rr.SeriesPoints(names=name, colors=[color], markers=marker, marker_sizes=3.0), static=True)
    send_series(rec, path, t[flags], values[flags])


def _timeline_colors(n: int) -> np.ndarray:
    """``n`` colours from dark blue through green to yellow (start to end of the run)."""
    anchors = np.array([[60, 40, 140], [40, 120, 200], [40, 190, 150], [160, 220, 60], [255, 230, 40]], float)
    x = np.linspace(0.0, 1.0, max(n, 1)) * (len(anchors) - 1)
    i = np.minimum(x.astype(int), len(anchors) - 2)
    f = (x - i)[:, None]
    return ((1 - f) * anchors[i] + f * anchors[i + 1]).astype(np.uint8)


def aircraft_mesh(length_ft: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of a simple aircraft in body axes (FRD: x nose, y right wing, z down) of length
    ``length_ft``: vertices (3k, 3) and vertex colours (3k, 3) (fuselage grey, wings and tailplane
    blue, fin orange so that up reads at a glance)."""
    L = length_ft
    nose, tail, w = np.array([0.55, 0, 0]) * L, np.array([-0.45, 0, 0]) * L, 0.06 * L
    ring = [np.array([0.05 * L, w * math.cos(a), w * math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 7)[:-1]]
    grey, blue, orange = (200, 200, 205), (70, 140, 255), (255, 140, 40)
    tris: list[tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int, int]]] = []
    for a, b in zip(ring, ring[1:] + ring[:1], strict=True):
        tris += [(nose, a, b, grey), (tail, b, a, grey)]
    for side in (1.0, -1.0):
        root_le, root_te = np.array([0.12, 0, 0]) * L, np.array([-0.2, 0, 0]) * L
        tip_le, tip_te = np.array([-0.12, side * 0.48, 0]) * L, np.array([-0.22, side * 0.48, 0]) * L
        tris += [(root_le, tip_le, tip_te, blue), (root_le, tip_te, root_te, blue)]
        tris.append((np.array([-0.32, 0, 0]) * L, np.array([-0.46, side * 0.18, 0]) * L,
                     np.array([-0.46, 0, 0]) * L, blue))
    tris.append((np.array([-0.28, 0, 0]) * L, np.array([-0.47, 0, -0.22]) * L, np.array([-0.47, 0, 0]) * L, orange))
    vertices = np.array([v for tri in tris for v in tri[:3]], dtype=float)
    colors = np.array([tri[3] for tri in tris for _ in range(3)], dtype=np.uint8)
    return vertices, colors


def ground_grid(pos: np.ndarray, length: float) -> list[np.ndarray]:
    """Lines of a level grid fixed in the world (NED, ft) under the path ``pos``: a round spacing of about a tenth
    of the horizontal extent (at least the drawn ``length``), five drawn lengths below the lowest point flown."""
    lo, hi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0)
    raw = max(float(np.max(hi - lo)) / 10.0, length)
    step = 10.0 ** math.floor(math.log10(raw))
    step *= next(k for k in (1.0, 2.0, 5.0, 10.0) if k * step >= raw)
    lo, hi = np.floor(lo / step - 1) * step, np.ceil(hi / step + 1) * step
    down = float(pos[:, 2].max()) + 5.0 * length
    xs, ys = np.arange(lo[0], hi[0] + step / 2, step), np.arange(lo[1], hi[1] + step / 2, step)
    return ([np.array([[x, ys[0], down], [x, ys[-1], down]]) for x in xs]
            + [np.array([[xs[0], y, down], [xs[-1], y, down]]) for y in ys])


def _log_world(rec: rr.RecordingStream, record: RunRecord, t: np.ndarray, body_scale: float) -> None:
    pos = np.asarray(record.position_ft, dtype=float)
    if not len(pos):  # a run that ended before its first step: nothing was flown
        return
    rec.log("world", rr.ViewCoordinates.FRD, static=True)
    k = max(1, min(len(pos) - 1, 120))
    cuts = np.linspace(0, len(pos) - 1, k + 1).astype(int)
    strips = [pos[a:b + 1] for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    rec.log("world/trajectory", rr.LineStrips3D(strips, colors=_timeline_colors(len(strips)),
                                                radii=rr.Radius.ui_points(2.0)), static=True)
    rec.log("world/start", rr.Points3D([pos[0]], colors=[(60, 40, 140)], labels=["start"],
                                       radii=rr.Radius.ui_points(6.0)), static=True)
    length = BODY_LENGTH_FT * body_scale
    rec.log("world/ground", rr.LineStrips3D(ground_grid(pos, length), colors=[(90, 90, 90)],
                                            radii=rr.Radius.ui_points(0.7)), static=True)
    vertices, colors = aircraft_mesh(length)
    rec.log("world/aircraft/body/mesh", rr.Mesh3D(vertex_positions=vertices, vertex_colors=colors,
                                                  face_rendering=rr.components.MeshFaceRendering.DoubleSided),
            static=True)
    rec.log("world/aircraft/body/axes", rr.Arrows3D(
        vectors=[[0.8 * length, 0, 0], [0, 0.6 * length, 0], [0, 0, 0.4 * length]],
        colors=[(255, 80, 80), (80, 220, 80), (90, 140, 255)], radii=rr.Radius.ui_points(1.5)), static=True)
    index = [rr.TimeColumn("sim_time", duration=t)]
    rec.send_columns("world/aircraft", indexes=index, columns=rr.Transform3D.columns(translation=pos))
    rec.send_columns("world/aircraft/body", indexes=index,
                     columns=rr.Transform3D.columns(quaternion=np.asarray(record.quaternion_xyzw, dtype=float)))


def write_recording(path: str | Path, record: RunRecord, *, recording_id: str | None = None) -> Path:
    """Write ``record`` as a headless ``.rrd`` file with its blueprint (parents are created).

    The file is written to a temporary name beside ``path`` and renamed when complete, so a
    half-written recording never stands under the final name.
    """
    layout = layout_of(record)
    return save_atomically(path, APPLICATION_ID, layout_blueprint(layout),
                           lambda rec: _log_record(rec, record, layout), recording_id=recording_id)


def save_atomically(path: str | Path, application_id: str, default_blueprint: rrb.Blueprint,
                    log: Callable[[rr.RecordingStream], None], *, recording_id: str | None = None) -> Path:
    """Write a headless ``.rrd`` at ``path``: ``log(rec)`` fills a recording saved to a temporary file
    beside ``path``, renamed to ``path`` once complete (removed if ``log`` raises)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    rec = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
    try:
        rec.save(str(tmp), default_blueprint=default_blueprint)
        log(rec)
        rec.disconnect()
        os.replace(tmp, path)
    except BaseException:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        raise
    return path


def _log_rate(rec: rr.RecordingStream, record: RunRecord, name: str, t: np.ndarray, series: np.ndarray,
              ends: np.ndarray) -> None:
    """``inputs/<name>/rate`` (:func:`input_rate`), its ±rate limit and the rate-limited samples at their rate."""
    t_rate, rate = input_rate(t, series)
    if not rate.size:
        return
    unit = INPUT_RATE_UNIT
    _style(rec, f"inputs/{name}/rate", f"{name} rate [{unit}]", _RATE, 1.5)
    send_series(rec, f"inputs/{name}/rate", t_rate, rate)
    if name in record.rate_limits:
        limit = float(record.rate_limits[name])
        for key, value in (("rate_min", -limit), ("rate_max", limit)):
            _style(rec, f"inputs/{name}/{key}", f"{name} {key.replace('_', ' ')} [{unit}]", _RATE_LIMIT, 1.0)
            send_series(rec, f"inputs/{name}/{key}", ends, np.full(2, value))
    if name in record.rate_limited:
        flags = np.asarray(record.rate_limited[name], dtype=bool).reshape(-1)[1:]
        _points(rec, f"inputs/{name}/rate_at_limit", f"{name} rate-limited [{unit}]", _RATE_LIMITED, t_rate, rate,
                flags, "Cross")


def _log_record(rec: rr.RecordingStream, record: RunRecord, layout: Layout) -> None:
    t = np.asarray(record.t, dtype=float)
    sc = _scaled(record)
    rec.send_recording_name(record.title)
    props = {k: v for k, v in record.properties.items() if v is not None}
    if props:
        rec.send_property("run", rr.AnyValues(**props))
    sliding = sc.s.shape[1] > 0
    metrics = key_metrics(record.metrics, record.units) | rms_rates(record)
    if not sliding:  # a law without a sliding variable (lqg, lqi): no boundary-layer figures
        for key in ("boundary_layer_fraction", "s_rms", "reach_time_s"):
            metrics.pop(key, None)
    if metrics:
        rec.send_property("metrics", rr.AnyValues(**metrics))
    rec.send_property("layout", rr.AnyValues(json=layout.to_json()))
    rec.log("run", rr.TextDocument(run_summary(record, metrics, layout.body_scale), media_type=rr.MediaType.MARKDOWN),
            static=True)
    ends = t[[0, -1]] if t.size else np.zeros(2)  # a run that ended before its first step has no samples
    for name, series in sc.outputs.items():
        unit = sc.units[name]
        if name in sc.ideal:
            _style(rec, f"outputs/{name}/ideal", f"{name} ideal model [{unit}]", _IDEAL, 5.0)
            send_series(rec, f"outputs/{name}/ideal", t, sc.ideal[name])
        if name in sc.commands:
            _style(rec, f"outputs/{name}/command", f"{name} command [{unit}]", _COMMAND, 1.0)
            send_series(rec, f"outputs/{name}/command", t, sc.commands[name])
        _style(rec, f"outputs/{name}/measured", f"{name} measured [{unit}]", _MEASURED, 1.2)
        send_series(rec, f"outputs/{name}/measured", t, series)
        _style(rec, f"outputs/{name}/error", f"{name} error [{unit}]", _ERROR, 1.2)
        send_series(rec, f"outputs/{name}/error", t, sc.error[name])
        band = _band(record, name)
        if band is not None:
            for key, sign in zip(_BAND_SERIES, (1.0, -1.0), strict=True):
                _style(rec, f"outputs/{name}/{key}", f"{'+' if sign > 0 else '-'}acceptable RMS {band:.3g} [{unit}]",
                       _BAND, 1.0)
                send_series(rec, f"outputs/{name}/{key}", ends, np.full(2, sign * band))
    labels = switching_labels(sc.s.shape[1], tuple(record.inputs), tuple(record.outputs))
    for i in range(sc.s.shape[1]):
        _style(rec, f"switching/s{i + 1}", f"{labels[i]} [-]", _PALETTE[i % len(_PALETTE)], 1.2)
        send_series(rec, f"switching/s{i + 1}", t, sc.s[:, i])
    if sliding:
        _style(rec, "switching/norm", "||s|| [-]", _NORM, 1.5)
        send_series(rec, "switching/norm", t, np.linalg.norm(sc.s, axis=1))
        for key, sign in (("delta", "+"), ("minus_delta", "-")):
            _style(rec, f"switching/{key}", f"{sign}delta [-]", _DELTA, 1.5)
            send_series(rec, f"switching/{key}", ends, np.full(2, float(f"{sign}1") * record.delta))
        if record.delta > 0:
            _style(rec, "switching/norm_over_delta", "||s||/delta [-]", _NORM, 1.5)
            send_series(rec, "switching/norm_over_delta", t, np.linalg.norm(sc.s, axis=1) / record.delta)
            _style(rec, "switching/one", "boundary layer ||s|| = delta [-]", _DELTA, 1.5)
            send_series(rec, "switching/one", ends, np.ones(2))
    for name, series in record.inputs.items():
        series = np.asarray(series, dtype=float)
        if name in record.demands:
            _style(rec, f"inputs/{name}/demand", f"{name} demand [-]", _DEMAND, 4.0)
            send_series(rec, f"inputs/{name}/demand", t, record.demands[name])
        _style(rec, f"inputs/{name}/applied", f"{name} applied [-]", _APPLIED, 1.5)
        send_series(rec, f"inputs/{name}/applied", t, series)
        if name in record.limits:
            lo, hi = record.limits[name]
            for key, value in (("min", lo), ("max", hi)):
                _style(rec, f"inputs/{name}/{key}", f"{name} {key} [-]", _LIMIT, 1.0)
                send_series(rec, f"inputs/{name}/{key}", ends, np.full(2, value))
        if name in record.position_limited:
            _points(rec, f"inputs/{name}/position_limited", f"{name} position-limited [-]", _POSITION_LIMITED, t,
                    series, record.position_limited[name], "Diamond")
        if name in record.rate_limited:
            _points(rec, f"inputs/{name}/rate_limited", f"{name} rate-limited [-]", _RATE_LIMITED, t, series,
                    record.rate_limited[name], "Cross")
        _log_rate(rec, record, name, t, series, ends)
    for i, (key, series) in enumerate(sc.flight.items()):
        label, unit = _flight_label(key)
        _style(rec, f"flight/{key}", f"{label} [{unit}]", _PALETTE[i % len(_PALETTE)], 1.5)
        send_series(rec, f"flight/{key}", t, series)
    if layout.world:
        _log_world(rec, record, t, layout.body_scale)
    if record.loop_page is not None:
        rec.log("loop/page", rr.EncodedImage(contents=png_bytes(record.loop_page), media_type="image/png"), static=True)
    if sliding:
        events = [*record.events, *boundary_layer_events(t, np.linalg.norm(sc.s, axis=1), record.delta)]
    else:
        events = [e for e in record.events if not e[2].startswith("||s||")]
    if events:
        events = sorted(events, key=lambda e: e[0])
        rec.send_columns("events", indexes=[rr.TimeColumn("sim_time", duration=[float(e[0]) for e in events])],
                         columns=rr.TextLog.columns(text=[e[2] for e in events], level=[e[1] for e in events]))
