"""Reading flightsmc recordings back in tests (``rerun.chunk.RrdReader``, needs only pyarrow)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader


def read_series(path: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{entity path: (t [s], values)}`` of every scalar series in a recording, sorted by time."""
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "sim_time" not in names or "Scalars:scalars" not in names:
            continue
        t = np.asarray(batch.column("sim_time").cast("int64")) * 1e-9
        v = np.array([row[0] if row else np.nan for row in batch.column("Scalars:scalars").to_pylist()])
        parts.setdefault(chunk.entity_path, []).append((t, v))
    out = {}
    for key, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        v = np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        out[key] = (t[order], v[order])
    return out


def entity_paths(path: str | Path) -> set[str]:
    """Every entity path in a recording."""
    return {chunk.entity_path for chunk in RrdReader(str(path)).stream()}


def read_properties(path: str | Path) -> dict:
    """``{"name": recording name, <property>: {key: value}}`` of a recording (``send_recording_name``,
    ``send_property``)."""
    out: dict = {}
    for chunk in RrdReader(str(path)).stream():
        if not chunk.entity_path.startswith("/__properties"):
            continue
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/__properties":
            if "RecordingInfo:name" in batch.schema.names:
                out["name"] = batch.column("RecordingInfo:name").to_pylist()[0][0]
            continue
        key = chunk.entity_path.removeprefix("/__properties/")
        out[key] = {n: batch.column(n).to_pylist()[0][0] for n in batch.schema.names if n != "rerun.controls.RowId"}
    return out


def recording_id(path: str | Path) -> str:
    """The recording id of the (one) recording in a file."""
    (entry,) = RrdReader(str(path)).recordings()
    return entry.recording_id


def series_names(path: str | Path) -> dict[str, str]:
    """``{entity path: series name}`` of every styled series (``SeriesLines`` / ``SeriesPoints`` names)."""
    out = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        for column in ("SeriesLines:names", "SeriesPoints:names"):
            if column in batch.schema.names:
                out[chunk.entity_path] = batch.column(column).to_pylist()[0][0]
    return out


def series_colours(path: str | Path) -> dict[str, tuple[int, int, int]]:
    """``{entity path: (r, g, b)}`` of every styled series with a colour (packed 0xRRGGBBAA in the file)."""
    out = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        for column in ("SeriesLines:colors", "SeriesPoints:colors"):
            if column in batch.schema.names:
                packed = int(batch.column(column).to_pylist()[0][0])
                out[chunk.entity_path] = ((packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255)
    return out


def read_points(path: str | Path) -> dict[str, dict[str, list]]:
    """``{entity path: {timeline: indices, "values": values}}`` of every scalar chunk logged on sequence
    timelines named ``<quantity> (x<step>)`` (the campaign metrics scatter, :mod:`flightsmc.metrics_scatter`)."""
    out = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names:
            continue
        d = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if name.endswith(")") and "(x" in name:
                d.setdefault(name, []).extend(batch.column(name).cast("int64").to_pylist())
        d.setdefault("values", []).extend(row[0] for row in batch.column("Scalars:scalars").to_pylist())
    return out
