"""The one Rerun recording schema of flightsmc, and its blueprint.

Entity paths (one timeline, ``sim_time``, a duration in seconds):

- ``outputs/<name>/measured``   output (deviation from trim, its unit)
- ``outputs/<name>/ideal``      ideal-model output, where there is one (model following)
- ``switching/s<i>``, ``switching/norm`` and ``switching/delta`` (the boundary-layer constant)
- ``inputs/<name>/demand``, ``inputs/<name>/applied`` (deviation from trim, after clipping),
  ``inputs/<name>/min`` and ``inputs/<name>/max`` (limits in deviation coordinates)
- ``flight/<name>``             α, β [deg], load factor n_z [g], ground speed [kt] (JSBSim runs)
- ``world/aircraft``            pose (Transform3D, NED, ft) with a body box; ``world/trajectory``
- ``events``                    text log (boundary layer reached, saturation, end of run)

Series are buffered in numpy and sent with ``send_columns`` (one call per series) at the end;
fixed data (styles, the trajectory, the body box) are logged once as static.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["APPLICATION_ID", "RunRecord", "blueprint", "write_recording", "send_series"]

APPLICATION_ID = "flightsmc"


@dataclass(frozen=True)
class RunRecord:
    """Everything one recording holds (arrays of N samples).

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
    position_ft : (N, 3) ndarray or None
        NED position relative to the start.
    quaternion_xyzw : (N, 4) ndarray or None
        Body attitude (NED to body).
    events : sequence of (time, level, text)
    title : str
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


def blueprint(record: RunRecord) -> rrb.Blueprint:
    """The saved layout: one plot per output and per input, s, flight data, 3D pose, events."""
    plots = [rrb.TimeSeriesView(origin=f"/outputs/{n}", name=f"{n}: measured vs ideal") for n in record.outputs]
    plots += [rrb.TimeSeriesView(origin=f"/inputs/{n}", name=f"{n}: demand, applied, limits") for n in record.inputs]
    plots.append(rrb.TimeSeriesView(origin="/switching", name="switching function s"))
    if record.flight:
        plots.append(rrb.TimeSeriesView(origin="/flight", name="alpha, beta, n_z, ground speed"))
    top: list = [rrb.Grid(*plots)]
    if record.position_ft is not None:
        top.append(rrb.Spatial3DView(origin="/world", name="pose and trajectory"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*top, column_shares=[3, 2][: len(top)]),
                     rrb.TextLogView(origin="/events", name="events"), row_shares=[5, 1]),
        collapse_panels=True,
    )


def send_series(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray) -> None:
    """Send one scalar series ``values`` (N,) at times ``t`` (N,) with one ``send_columns`` call."""
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=float))],
        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float).reshape(-1)),
    )


def _style(rec: rr.RecordingStream, path: str, name: str, color: tuple[int, int, int], width: float = 1.5) -> None:
    rec.log(path, rr.SeriesLines(names=name, colors=[color], widths=width), static=True)


def write_recording(path: str | Path, record: RunRecord, *, recording_id: str | None = None) -> Path:
    """Write ``record`` as a headless ``.rrd`` file with its blueprint (parents are created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rec.save(str(path), default_blueprint=blueprint(record))
    t = np.asarray(record.t, dtype=float)
    ends = t[[0, -1]]
    for name, series in record.outputs.items():
        _style(rec, f"outputs/{name}/measured", f"{name} measured", (30, 120, 220))
        send_series(rec, f"outputs/{name}/measured", t, series)
        if name in record.ideal:
            _style(rec, f"outputs/{name}/ideal", f"{name} ideal model", (240, 150, 20))
            send_series(rec, f"outputs/{name}/ideal", t, record.ideal[name])
    s = np.asarray(record.s, dtype=float).reshape(t.size, -1)
    for i in range(s.shape[1]):
        send_series(rec, f"switching/s{i + 1}", t, s[:, i])
    _style(rec, "switching/norm", "||s||", (20, 20, 20), 2.0)
    send_series(rec, "switching/norm", t, np.linalg.norm(s, axis=1))
    _style(rec, "switching/delta", "delta (boundary layer)", (200, 60, 60))
    send_series(rec, "switching/delta", ends, np.full(2, record.delta))
    for name, series in record.inputs.items():
        _style(rec, f"inputs/{name}/applied", f"{name} applied", (30, 120, 220))
        send_series(rec, f"inputs/{name}/applied", t, series)
        if name in record.demands:
            _style(rec, f"inputs/{name}/demand", f"{name} demand", (120, 120, 120), 1.0)
            send_series(rec, f"inputs/{name}/demand", t, record.demands[name])
        if name in record.limits:
            lo, hi = record.limits[name]
            for key, value in (("min", lo), ("max", hi)):
                _style(rec, f"inputs/{name}/{key}", f"{name} {key}", (200, 60, 60), 1.0)
                send_series(rec, f"inputs/{name}/{key}", ends, np.full(2, value))
    for name, series in record.flight.items():
        send_series(rec, f"flight/{name}", t, series)
    if record.position_ft is not None and record.quaternion_xyzw is not None:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)
        rec.log("world/trajectory", rr.LineStrips3D([record.position_ft], colors=[(90, 90, 90)]), static=True)
        rec.log("world/aircraft/body", rr.Boxes3D(half_sizes=[[25.0, 15.0, 3.0]], colors=[(30, 120, 220)]),
                static=True)
        rec.send_columns(
            "world/aircraft",
            indexes=[rr.TimeColumn("sim_time", duration=t)],
            columns=rr.Transform3D.columns(translation=record.position_ft, quaternion=record.quaternion_xyzw),
        )
    for when, level, text in record.events:
        rec.set_time("sim_time", duration=float(when))
        rec.log("events", rr.TextLog(text, level=level))
    rec.disconnect()
    return path
