"""The one Rerun recording schema of flightsmc, and its blueprint.

Entity paths (timeline ``sim_time``, a duration in seconds):

- ``outputs/<name>``            measured output (deviation from trim)
- ``reference/<name>``          ideal-model / reference output, where there is one
- ``switching/s<i>`` and ``switching/norm``, ``switching/boundary`` (δ, static)
- ``inputs/<name>``             control demand (deviation from trim); ``limits/<name>/{lo,hi}``
- ``events``                    text log (reaching the boundary layer, divergence, end of run)

A run is buffered in numpy and sent with ``send_columns`` once at the end.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

__all__ = ["APPLICATION_ID", "blueprint", "write_recording", "send_series"]

APPLICATION_ID = "flightsmc"


def blueprint(title: str = "flightsmc run") -> rrb.Blueprint:
    """The saved layout: outputs, switching function, inputs side by side, events below."""
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.TimeSeriesView(origin="/outputs", name="outputs y"),
                rrb.TimeSeriesView(origin="/switching", name="switching function s"),
                rrb.TimeSeriesView(origin="/inputs", name="inputs u"),
            ),
            rrb.TextLogView(origin="/events", name="events"),
            row_shares=[4, 1],
        ),
        collapse_panels=True,
    )


def send_series(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray) -> None:
    """Send one scalar series ``values`` (N,) at times ``t`` (N,) with one ``send_columns`` call."""
    values = np.asarray(values, dtype=float).reshape(-1)
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=float))],
        columns=rr.Scalars.columns(scalars=values),
    )


def write_recording(
    path: str | Path,
    *,
    t: np.ndarray,
    outputs: Mapping[str, np.ndarray],
    inputs: Mapping[str, np.ndarray],
    s: np.ndarray,
    delta: float,
    references: Mapping[str, np.ndarray] | None = None,
    limits: Mapping[str, tuple[float, float]] | None = None,
    events: Sequence[tuple[float, str, str]] = (),
    extra: Mapping[str, np.ndarray] | None = None,
    title: str = "flightsmc run",
    recording_id: str | None = None,
) -> Path:
    """Write a headless ``.rrd`` recording of one run.

    Parameters
    ----------
    path : path-like
        Target ``.rrd`` file (parent directories are created).
    t : (N,) ndarray
        Sample times [s].
    outputs, inputs : mapping of name to (N,) ndarray
    s : (N, m) ndarray
        Switching function.
    delta : float
        Boundary-layer constant (logged as a static line).
    references : mapping of name to (N,) ndarray, optional
    limits : mapping of input name to (lo, hi), optional
    events : sequence of (time, level, text)
    extra : mapping of entity path to (N,) ndarray, optional
        Further series (``flight/alpha_deg`` ...).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    rec.save(str(path), default_blueprint=blueprint(title))
    t = np.asarray(t, dtype=float)
    for name, series in outputs.items():
        send_series(rec, f"outputs/{name}", t, series)
    for name, series in (references or {}).items():
        send_series(rec, f"reference/{name}", t, series)
    s = np.asarray(s, dtype=float).reshape(t.size, -1)
    for i in range(s.shape[1]):
        send_series(rec, f"switching/s{i + 1}", t, s[:, i])
    send_series(rec, "switching/norm", t, np.linalg.norm(s, axis=1))
    rec.log("switching/boundary", rr.SeriesLines(names="δ", colors=[200, 60, 60]), static=True)
    send_series(rec, "switching/boundary", t[[0, -1]], np.array([delta, delta]))
    for name, series in inputs.items():
        send_series(rec, f"inputs/{name}", t, series)
        if limits and name in limits:
            lo, hi = limits[name]
            send_series(rec, f"inputs/{name}_lo", t[[0, -1]], np.array([lo, lo]))
            send_series(rec, f"inputs/{name}_hi", t[[0, -1]], np.array([hi, hi]))
    for entity, series in (extra or {}).items():
        send_series(rec, entity, t, series)
    for when, level, text in events:
        rec.set_time("sim_time", duration=float(when))
        rec.log("events", rr.TextLog(text, level=level))
    rec.disconnect()
    return path
