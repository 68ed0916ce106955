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
