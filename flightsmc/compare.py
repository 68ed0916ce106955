"""Several runs in one recording, to decide which controller is better and what it costs (``flightsmc compare``).

The runs are read back from their ``.rrd`` recordings (:mod:`flightsmc.record` schema) and written into ONE
recording, so that the viewer has one blueprint, one set of linked time axes and no default blueprint of a
later-loaded file to displace it. Entity paths:

- ``runs/<run>/<path>``             each run's series under its own name (``<path>`` as in :mod:`flightsmc.record`:
  ``outputs/<y>/measured``, ``inputs/<u>/rate`` ...); ``<run>`` is :func:`run_name` made a path part
- ``differences/<y>/<run B>``       B - A of output ``y`` measured, on A's samples inside both runs' time spans
  (B interpolated linearly onto them), A the first run, for every tracked output the two share
- ``summary``                       markdown table: per run, tracking RMS per output, position- and rate-limited
  fractions and RMS rate per input, the requirements (:func:`summary_table`)

Every plot overlays one signal of every run, one colour per run, on a y range fixed across runs. The recording
has its own application id (:data:`COMPARE_APPLICATION_ID`), so that its blueprint never meets a run's.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .errors import FlightSmcError
from .record import (
    INPUT_RATE_UNIT,
    Layout,
    data_range,
    entity_part,
    events_view,
    input_rate,
    save_atomically,
    send_series,
    time_series_view,
)

__all__ = ["COMPARE_APPLICATION_ID", "CompareError", "RecordedRun", "read_run", "recordings_of", "run_name",
           "Difference", "differences", "summary_table", "comparison_blueprint", "write_comparison"]

#: Application id of comparison recordings (a run's is :data:`flightsmc.record.APPLICATION_ID`).
COMPARE_APPLICATION_ID = "flightsmc-compare"

#: One colour per run (dark theme).
RUN_COLOURS = ((110, 180, 255), (255, 170, 60), (140, 230, 120), (240, 110, 200), (190, 160, 255), (90, 220, 210))
_COMMAND = (235, 235, 235)
_LIMIT = (255, 90, 90)
_BAND = (120, 220, 120, 160)  # a requirement's acceptable RMS, as the run recordings draw it

#: Limit and reference lines: drawn in their own colour, not a run's, and shown once when the runs share them.
_LINES = {"min": _LIMIT, "max": _LIMIT, "rate_min": _LIMIT, "rate_max": _LIMIT, "one": _LIMIT, "command": _COMMAND,
          "acceptable_hi": _BAND, "acceptable_lo": _BAND}


class CompareError(FlightSmcError):
    """Recordings that cannot be compared: none given, not readable, not flightsmc runs."""


@dataclass(frozen=True)
class RecordedRun:
    """One run as its recording holds it.

    Attributes
    ----------
    name : str
        :func:`run_name` (unique among the runs compared).
    path : Path
    title : str
        The recording's name.
    properties : mapping
        Its ``run`` property (aircraft, method, flight point ...).
    metrics : mapping
        Its ``metrics`` property (recorded units).
    layout : Layout or None
    series : mapping of entity path (no leading ``/``) to (t [s], values)
        Every scalar series, sorted by time.
    labels : mapping of entity path to series name
        The names the series were recorded with (they carry the unit).
    events : sequence of (t [s], level, text)
        The run's events (limit episodes, the boundary layer, the end), by time.
    """

    name: str
    path: Path
    title: str
    properties: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    layout: Layout | None = None
    series: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    labels: Mapping[str, str] = field(default_factory=dict)
    events: tuple[tuple[float, str, str], ...] = ()

    @property
    def part(self) -> str:
        """The run's entity-path part: its name with every run of other characters made one ``_``."""
        return entity_part(self.name, empty="run")

    def outputs(self) -> list[str]:
        """Names of the outputs recorded (``outputs/<y>/...``), in recorded order."""
        return _children(self.series, "outputs")

    def inputs(self) -> list[str]:
        """Names of the inputs recorded (``inputs/<u>/...``), in recorded order."""
        return _children(self.series, "inputs")

    def tracked(self) -> list[str]:
        """Outputs with a pilot's command (every output when the run has none)."""
        commanded = [y for y in self.outputs() if f"outputs/{y}/command" in self.series]
        return commanded or self.outputs()

    def unit(self, path: str) -> str:
        """The unit in brackets at the end of the series' recorded name (``-`` when there is none)."""
        found = re.search(r"\[([^\]]+)\]$", self.labels.get(path, ""))
        return found.group(1) if found else "-"


def _children(series: Mapping[str, Any], group: str) -> list[str]:
    seen: dict[str, None] = {}
    for key in series:
        parts = key.split("/")
        if len(parts) == 3 and parts[0] == group:
            seen.setdefault(parts[1])
    return list(seen)


def run_name(properties: Mapping[str, Any], title: str) -> str:
    """``<method>[ · <runner>] · <flight point>`` from a run's properties (the runner when it is not the
    Python one); the recording's title when they do not say."""
    method, point = properties.get("method"), properties.get("flight_point")
    if not method and not point:
        return title
    runner = properties.get("controller")
    parts = [str(method or "?"), *([str(runner)] if runner and runner != "python" else []), str(point or "?")]
    return " · ".join(parts)


def recordings_of(paths: Iterable[str | Path]) -> list[Path]:
    """The ``.rrd`` files of ``paths`` (a folder gives its ``*.rrd``, sorted; other files in it and comparisons
    written there before are ignored).

    Raises
    ------
    CompareError
        For a path that does not exist, a file that is not ``.rrd``, or when there is nothing to compare.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            out += [f for f in sorted(p.glob("*.rrd")) if not _is_comparison(f)]
        elif p.is_file() and p.suffix == ".rrd":
            out.append(p)
        elif p.exists():
            raise CompareError(f"{p}: not a .rrd recording; give recordings or folders of them")
        else:
            raise CompareError(f"{p}: no such file or folder")
    if not out:
        raise CompareError("no .rrd recordings to compare; give the recordings `flightsmc fly` or a scenario "
                           "wrote, or their folders")
    return out


def _is_comparison(path: Path) -> bool:
    """Whether ``path`` is a recording :func:`write_comparison` wrote (its application id); an unreadable file is
    left for :func:`read_run` to report."""
    from rerun.chunk import RrdReader

    try:
        return any(e.application_id == COMPARE_APPLICATION_ID for e in RrdReader(str(path)).recordings())
    except (OSError, ValueError, RuntimeError):
        return False


def read_run(path: str | Path) -> RecordedRun:
    """Read one flightsmc recording back (series, their names, the ``run``, ``metrics`` and ``layout``
    properties); its name is :func:`run_name`.

    Raises
    ------
    CompareError
        When the file is not a readable Rerun recording.
    """
    from rerun.chunk import RrdReader

    path = Path(path)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    labels: dict[str, str] = {}
    props: dict[str, dict[str, Any]] = {}
    events: list[tuple[float, str, str]] = []
    title = path.stem
    try:
        for chunk in RrdReader(str(path)).stream():
            entity = chunk.entity_path.lstrip("/")
            batch = chunk.to_record_batch()
            names = batch.schema.names
            if entity.startswith("__properties"):
                if entity == "__properties":
                    if "RecordingInfo:name" in names:
                        title = batch.column("RecordingInfo:name").to_pylist()[0][0]
                    continue
                props[entity.removeprefix("__properties/")] = {
                    n.split(":")[-1]: batch.column(n).to_pylist()[0][0] for n in names if n != "rerun.controls.RowId"}
                continue
            for column in ("SeriesLines:names", "SeriesPoints:names"):
                if column in names:
                    labels[entity] = batch.column(column).to_pylist()[0][0]
            if entity == "events" and "sim_time" in names and "TextLog:text" in names:
                times = np.asarray(batch.column("sim_time").cast("int64")) * 1e-9
                texts = batch.column("TextLog:text").to_pylist()
                levels = (batch.column("TextLog:level").to_pylist() if "TextLog:level" in names
                          else [None] * len(texts))
                events += [(float(t), (lv or ["INFO"])[0], tx[0])
                           for t, lv, tx in zip(times, levels, texts, strict=True) if tx]
                continue
            if "sim_time" in names and "Scalars:scalars" in names:
                t = np.asarray(batch.column("sim_time").cast("int64")) * 1e-9
                v = np.array([row[0] if row else np.nan for row in batch.column("Scalars:scalars").to_pylist()])
                parts.setdefault(entity, []).append((t, v))
    except (OSError, ValueError, RuntimeError) as exc:
        raise CompareError(f"{path}: not a readable Rerun recording ({type(exc).__name__}); write it again or leave "
                           "it out") from None
    series = {}
    for key, chunks in parts.items():
        t, v = np.concatenate([c[0] for c in chunks]), np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        series[key] = (t[order], v[order])
    layout = props.get("layout", {}).get("json")
    run = props.get("run", {})
    return RecordedRun(name=run_name(run, title), path=path, title=title, properties=run,
                       metrics=props.get("metrics", {}), layout=Layout.from_json(layout) if layout else None,
                       series=series, labels=labels, events=tuple(sorted(events, key=lambda e: e[0])))


def _unique(runs: Sequence[RecordedRun]) -> list[RecordedRun]:
    """Runs whose names (and path parts) are distinct: a repeated name gets `` (2)``, `` (3)`` ..."""
    from dataclasses import replace

    out: list[RecordedRun] = []
    for run in runs:
        name, k = run.name, 1
        while any(o.name == name or o.part == replace(run, name=name).part for o in out):
            k += 1
            name = f"{run.name} ({k})"
        out.append(replace(run, name=name))
    return out


def differences(a: RecordedRun, b: RecordedRun) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{output: (t, B - A)}`` of the measured outputs both runs track, on A's samples inside both time spans
    (B's own sample where it has one at the same time, :data:`SAME_TIME_S`; linear between its samples otherwise)."""
    out = {}
    for y in a.tracked():
        key = f"outputs/{y}/measured"
        if y not in b.tracked() or key not in a.series or key not in b.series:
            continue
        (ta, va), (tb, vb) = a.series[key], b.series[key]
        if not ta.size or not tb.size:
            continue
        inside = (ta >= tb[0] - SAME_TIME_S) & (ta <= tb[-1] + SAME_TIME_S)
        out[y] = (ta[inside], _at(tb, vb, ta[inside]) - va[inside])
    return out


#: Samples of two runs closer than this [s] are at the same time (recorded times are whole nanoseconds).
SAME_TIME_S = 1e-6


def _at(t: np.ndarray, v: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``v(times)``: the sample itself where ``t`` has one within :data:`SAME_TIME_S`, linear in between."""
    j = np.clip(np.searchsorted(t, times), 1, max(t.size - 1, 1)) if t.size > 1 else np.zeros(times.size, int)
    nearest = np.where(np.abs(t[j - 1] - times) < np.abs(t[j] - times), j - 1, j) if t.size > 1 else j
    return np.where(np.abs(t[nearest] - times) < SAME_TIME_S, v[nearest], np.interp(times, t, v))


def _rms(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if values.size else None


def _tracking_rms(run: RecordedRun, y: str) -> tuple[float | None, str]:
    """The run's recorded tracking RMS of ``y`` (its metric), or the RMS of its error series."""
    for key, value in run.metrics.items():
        if key.startswith(f"tracking rms {y} [") and isinstance(value, int | float):
            return float(value), key.rsplit("[", 1)[1].rstrip("]")
    path = f"outputs/{y}/error"
    return (_rms(run.series[path][1]) if path in run.series else None), run.unit(path)


def _rms_rate(run: RecordedRun, u: str) -> float | None:
    value = run.metrics.get(f"{u} rms rate [{INPUT_RATE_UNIT}]")
    if isinstance(value, int | float):
        return float(value)
    if f"inputs/{u}/rate" in run.series:
        return _rms(run.series[f"inputs/{u}/rate"][1])
    if f"inputs/{u}/applied" in run.series:
        return _rms(input_rate(*run.series[f"inputs/{u}/applied"])[1])
    return None


def _requirements(run: RecordedRun) -> str:
    """``no: <unmet>`` when the run recorded unmet requirements, ``yes`` for a scenario run that recorded none,
    ``not recorded`` otherwise (a run outside a scenario)."""
    unmet = run.properties.get("unmet_requirements")
    if unmet:
        return f"no: {unmet}"
    return "yes" if "scenario" in run.properties else "not recorded"


def _fmt(value: Any, percent: bool = False) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool | str):
        return str(value)
    return f"{value:.1%}" if percent else f"{value:.3g}"


def summary_table(runs: Sequence[RecordedRun]) -> str:
    """The comparison as markdown: one column per run, one row per figure (tracking RMS per output,
    position- and rate-limited fractions and RMS rate per input, outcome and requirements)."""
    outputs = list(dict.fromkeys(y for run in runs for y in run.outputs()))
    inputs = list(dict.fromkeys(u for run in runs for u in run.inputs()))
    rows: list[tuple[str, list[str]]] = [
        ("recording", [f"`{run.path.name}`" for run in runs]),
        ("outcome", [_fmt(run.metrics.get("end_reason")) for run in runs]),
        ("requirements met", [_requirements(run) for run in runs]),
    ]
    for y in outputs:
        values = [_tracking_rms(run, y) for run in runs]
        unit = next((u for v, u in values if v is not None), "-")
        rows.append((f"tracking rms {y} [{unit}]", [_fmt(v) for v, _ in values]))
    for u in inputs:
        for key, label in (("position limited fraction", "at its position limit"),
                           ("rate limited fraction", "at its rate limit")):
            rows.append((f"{u} {label}", [_fmt(run.metrics.get(f"{u} {key}"), percent=True) for run in runs]))
        rows.append((f"{u} rms rate [{INPUT_RATE_UNIT}]", [_fmt(_rms_rate(run, u)) for run in runs]))
    head = "| | " + " | ".join(f"**{run.name}**" for run in runs) + " |"
    lines = [head, "|---" * (len(runs) + 1) + "|",
             *(f"| {label} | " + " | ".join(cells) + " |" for label, cells in rows)]
    titles = "\n".join(f"- **{run.name}**: {run.title}" for run in runs)
    return "\n".join(lines) + "\n\n" + titles


def _range(arrays: Iterable[np.ndarray], rows: int) -> tuple[float, float, int]:
    """The y range of a plot of several runs; with :func:`flightsmc.record.time_series_view` it is fixed (one
    series or many) so that the runs' plots line up."""
    return data_range(list(arrays), max(rows, 2))


@dataclass(frozen=True)
class _Plot:
    """One comparison plot: its name and the entity paths (``runs/<run>/...``) it overlays."""

    name: str
    paths: tuple[str, ...]


@dataclass(frozen=True)
class Difference:
    """B - A of one output (``differences/<output>/<run>``).

    Attributes
    ----------
    output : str
    part : str
        B's entity-path part (:attr:`RecordedRun.part`).
    name : str
        ``<B> - <A>``.
    unit : str
    colour : tuple of int
        B's colour.
    t, values : (K,) ndarray
        :func:`differences`.
    """

    output: str
    part: str
    name: str
    unit: str
    colour: tuple[int, ...]
    t: np.ndarray
    values: np.ndarray

    @property
    def path(self) -> str:
        return f"differences/{self.output}/{self.part}"


def _overlay(runs: Sequence[RecordedRun], name: str, leaves: Sequence[str]) -> _Plot | None:
    """The plot of ``leaves`` (source paths) of every run that has them, a limit or reference line (:data:`_LINES`)
    only from the first run that has it as it is; None when no run has any."""
    paths = []
    for i, run in enumerate(runs):
        for leaf in leaves:
            if leaf not in run.series:
                continue
            if leaf.rsplit("/", 1)[-1] in _LINES and any(
                    leaf in other.series and _same(other.series[leaf], run.series[leaf]) for other in runs[:i]):
                continue
            paths.append(f"runs/{run.part}/{leaf}")
    return _Plot(name, tuple(paths)) if paths else None


def _same(a: tuple[np.ndarray, np.ndarray], b: tuple[np.ndarray, np.ndarray]) -> bool:
    """Whether two lines coincide where both are drawn (a limit is two points at the ends of its run)."""
    (ta, va), (tb, vb) = a, b
    if va.size == 2 and vb.size == 2:
        return bool(np.array_equal(va, vb))
    common = np.intersect1d(np.round(ta, 6), np.round(tb, 6))
    return bool(common.size) and np.allclose(_at(ta, va, common), _at(tb, vb, common), rtol=0, atol=1e-12)


def _write(rec: rr.RecordingStream, runs: Sequence[RecordedRun], diffs: Sequence[Difference], text: str) -> None:
    rec.send_recording_name("compare: " + " vs ".join(run.name for run in runs))
    rec.send_property("compare", rr.AnyValues(runs=json.dumps([{"name": r.name, "path": str(r.path),
                                                                "title": r.title} for r in runs])))
    rec.log("summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN), static=True)
    for i, run in enumerate(runs):
        colour = RUN_COLOURS[i % len(RUN_COLOURS)]
        for path, (t, v) in run.series.items():
            leaf = path.rsplit("/", 1)[-1]
            if leaf in ("position_limited", "rate_limited", "rate_at_limit", "demand"):
                continue  # markers and demands: the summary gives the fractions; overlaid they hide the runs
            label = run.labels.get(path, path)
            width = 4.0 if leaf == "ideal" else 1.0 if leaf in _LINES else 1.5
            shade = _LINES.get(leaf, (*colour, 140) if leaf == "ideal" else colour)
            rec.log(f"runs/{run.part}/{path}", rr.SeriesLines(names=f"{run.name}: {label}", colors=[shade],
                                                              widths=width), static=True)
            send_series(rec, f"runs/{run.part}/{path}", t, v)
    for d in diffs:
        rec.log(d.path, rr.SeriesLines(names=f"{d.output}: {d.name} [{d.unit}]", colors=[d.colour], widths=1.5),
                static=True)
        send_series(rec, d.path, d.t, d.values)
    for run in runs:  # each run's events under its own path, its name in front: one log of every run's
        if run.events:
            rec.send_columns(f"runs/{run.part}/events",
                             indexes=[rr.TimeColumn("sim_time", duration=[e[0] for e in run.events])],
                             columns=rr.TextLog.columns(text=[f"{run.name}: {e[2]}" for e in run.events],
                                                        level=[e[1] for e in run.events]))


def _view(plot: _Plot, runs_series: Mapping[str, np.ndarray], height_pt: float) -> rrb.TimeSeriesView:
    lo, hi, n = _range([runs_series[p] for p in plot.paths], len(plot.paths))
    return time_series_view("/", plot.name, contents=[f"/{p}" for p in plot.paths], plot=(lo, hi, n),
                            height_pt=height_pt)


def comparison_blueprint(runs: Sequence[RecordedRun],
                         diffs: Sequence[Difference] = ()) -> rrb.Blueprint:
    """Tabs of overlays (tracking: command, ideal and measured over the error; differences; actuators: applied
    and rate against their limits; ‖s‖/δ; flight data), each on a y range fixed across the runs, beside the
    summary table."""
    values = {f"runs/{run.part}/{p}": v for run in runs for p, (_, v) in run.series.items()}
    values |= {d.path: d.values for d in diffs}
    outputs = list(dict.fromkeys(y for run in runs for y in run.tracked()))
    inputs = list(dict.fromkeys(u for run in runs for u in run.inputs()))
    unit_of = {y: next(run.unit(f"outputs/{y}/measured") for run in runs if f"outputs/{y}/measured" in run.series)
               for y in outputs}
    h = 880.0 / 2 - 40.0
    tabs = []
    tracking = [(_overlay(runs, f"{y} [{unit_of[y]}]: command, ideal and measured of every run",
                          [f"outputs/{y}/measured", f"outputs/{y}/ideal", f"outputs/{y}/command"]),
                 _overlay(runs, f"{y} error: ideal - measured [{unit_of[y]}] against the acceptable RMS",
                          [f"outputs/{y}/error", f"outputs/{y}/acceptable_hi", f"outputs/{y}/acceptable_lo"]))
                for y in outputs]
    columns = [rrb.Vertical(*[_view(p, values, h) for p in pair if p is not None]) for pair in tracking
               if any(pair)]
    if columns:
        tabs.append(rrb.Horizontal(*columns, name="tracking"))
    by_output: dict[str, list[Difference]] = {}
    for d in diffs:
        by_output.setdefault(d.output, []).append(d)
    if by_output:
        diff_views = [time_series_view("/", f"{y}: B - A (A: {runs[0].name}) [{ds[0].unit}]",
                                       contents=[f"/{d.path}" for d in ds],
                                       plot=_range([d.values for d in ds], len(ds)), height_pt=h)
                      for y, ds in by_output.items()]
        tabs.append(rrb.Vertical(*diff_views, name="differences"))
    actuators = []
    for u in inputs:
        pair = [_overlay(runs, f"{u} applied [-] (deviation from trim)",
                         [f"inputs/{u}/applied", f"inputs/{u}/min", f"inputs/{u}/max"]),
                _overlay(runs, f"{u} rate [{INPUT_RATE_UNIT}] against its rate limit",
                         [f"inputs/{u}/rate", f"inputs/{u}/rate_min", f"inputs/{u}/rate_max"])]
        actuators.append(rrb.Vertical(*[_view(p, values, h) for p in pair if p is not None]))
    if actuators:
        tabs.append(rrb.Horizontal(*actuators, name="actuators"))
    sliding = _overlay(runs, "||s|| / delta: inside the boundary layer below 1 [-]",
                       ["switching/norm_over_delta", "switching/one"])
    if sliding is not None:
        tabs.append(rrb.Vertical(_view(sliding, {k: np.minimum(v, 10.0) for k, v in values.items()}, 2 * h),
                                 name="sliding variable"))
    keys = list(dict.fromkeys(k.split("/", 1)[1] for run in runs for k in run.series if k.startswith("flight/")))
    flight = [_overlay(runs, next(r.labels.get(f"flight/{k}", k) for r in runs if f"flight/{k}" in r.series),
                       [f"flight/{k}"]) for k in keys]
    if flight:
        views = [_view(p, values, h) for p in flight if p is not None]
        tabs.append(rrb.Vertical(*[rrb.Horizontal(*views[i:i + 3]) for i in range(0, len(views), 3)],
                                 name="flight data"))
    summary = rrb.TextDocumentView(origin="/summary", name="summary: which run tracks better, what it costs")
    if any(run.events for run in runs):
        events = events_view("/runs", "events of every run", contents=[f"/runs/{run.part}/events" for run in runs])
        summary = rrb.Vertical(summary, events, row_shares=[1, 1])
    main = rrb.Horizontal(rrb.Tabs(*tabs, active_tab=0), summary, column_shares=[3, 1]) if tabs else summary
    return rrb.Blueprint(main, rrb.TimePanel(state="collapsed", play_state="following"), collapse_panels=True)


def write_comparison(paths: Iterable[str | Path], out: str | Path) -> tuple[Path, list[RecordedRun]]:
    """Write the comparison of the recordings in ``paths`` (files or folders, :func:`recordings_of`) as ``out``.

    Returns
    -------
    (Path, list of RecordedRun)
        The recording written and the runs it holds, in order (the first is A of the differences).

    Raises
    ------
    CompareError
        See :func:`recordings_of` and :func:`read_run`; also when ``out`` is one of the inputs.
    """
    files = recordings_of(paths)
    out = Path(out)
    if any(f.resolve() == out.resolve() for f in files):
        raise CompareError(f"{out}: the comparison would overwrite one of the recordings it reads; give another -o")
    runs = _unique([read_run(f) for f in files])
    if not any(run.series for run in runs):
        raise CompareError("none of the recordings holds a time series: nothing to compare")
    a = runs[0]
    diffs = [Difference(y, b.part, f"{b.name} - {a.name}", a.unit(f"outputs/{y}/measured"),
                        RUN_COLOURS[i % len(RUN_COLOURS)], t, v)
             for i, b in enumerate(runs[1:], start=1) for y, (t, v) in differences(a, b).items()]
    text = summary_table(runs)
    path = save_atomically(out, COMPARE_APPLICATION_ID, comparison_blueprint(runs, diffs),
                           lambda rec: _write(rec, runs, diffs, text))
    return path, runs
