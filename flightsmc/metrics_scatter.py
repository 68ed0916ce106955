"""A "metrics scatter" recording: per-run metrics against each drawn quantity, one series per controller.

Rerun 0.41 plots scalars against a timeline only (no arbitrary x axis: rerun-io/rerun#8286), so
each drawn quantity becomes a *sequence* timeline whose index is the quantity in steps of a power
of ten (the timeline is named ``<quantity> (x<step>)``: index 123 on ``cg_shift_in (x0.01)`` is
1.23). Every run is one point per metric, logged at its index on every quantity timeline at once;
picking a timeline in the time panel puts that quantity on the x axis of every plot.

Entity paths: ``metrics/<metric>/<series>`` (points, named ``<series> [<unit>]``; the series' name with every
run of characters other than letters, digits, ``_``, ``.`` and ``-`` made one ``_``) and ``readme`` (a text
document saying how to read the plots). Application id ``flightsmc_campaign``, so that its
blueprint never replaces the one of the run recordings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .errors import FlightSmcError
from .formatting import series_colour
from .record import entity_part, save_atomically

__all__ = ["APPLICATION_ID", "flatten_row", "quantity_step", "write_metrics_scatter"]

APPLICATION_ID = "flightsmc_campaign"



def flatten_row(row: Mapping[str, Any], *, sep: str = ".") -> dict[str, Any]:
    """A row with nested mappings flattened: ``{"inputs": {"scale": {"a": 1}}}`` -> ``{"inputs.scale.a": 1}``."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        if isinstance(value, Mapping):
            out.update({f"{key}{sep}{k}": v for k, v in flatten_row(value, sep=sep).items()})
        else:
            out[key] = value
    return out


def quantity_step(values: Sequence[float]) -> float:
    """The power of ten that puts 100 to 1000 timeline steps across the span of ``values`` (1 if they
    do not vary)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    span = float(v.max() - v.min()) if v.size else 0.0
    return 10.0 ** (math.floor(math.log10(span)) - 2) if span > 0 else 1.0


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def write_metrics_scatter(path: str | Path, rows: Sequence[Mapping[str, Any]], *, quantities: Sequence[str],
                          metrics: Sequence[str], series: str = "controller", colour_by: str | None = None,
                          units: Mapping[str, str] | None = None, title: str = "campaign metrics",
                          recording_id: str | None = None) -> Path:
    """Write the metrics of ``rows`` against each drawn quantity as a Rerun recording.

    Parameters
    ----------
    path : path
        The ``.rrd`` to write (atomically, as :func:`flightsmc.record.write_recording`).
    rows : sequence of mappings
        One per run, flat (see :func:`flatten_row`): the ``series`` key, each quantity, each metric.
        A run without a finite number for a quantity or a metric is left out of that plot.
    quantities : sequence of str
        Keys of the drawn quantities (one timeline each).
    metrics : sequence of str
        Keys of the metrics (one plot each).
    series : str
        Key whose value names a run's series, e.g. the controller, or the controller and the flight point.
    colour_by : str, optional
        Key whose value picks a series' colour (default ``series``): one colour per controller over its
        flight points' series.
    units : mapping, optional
        Unit of a quantity or a metric (``-`` when absent).
    title : str
        The recording's name.

    Raises
    ------
    FlightSmcError
        With no quantity, no metric, or no row having both a quantity and a metric.
    """
    units = dict(units or {})
    if not quantities or not metrics:
        raise FlightSmcError(f"metrics scatter: give at least one quantity and one metric (got quantities "
                             f"{list(quantities)}, metrics {list(metrics)})")
    steps = {q: quantity_step([v for r in rows if (v := _number(r.get(q))) is not None]) for q in quantities}
    timelines = {q: f"{q} (x{steps[q]:g})" for q in quantities}
    names = list(dict.fromkeys(str(r.get(series, "-")) for r in rows))
    key = colour_by or series
    groups = list(dict.fromkeys(str(r.get(key, "-")) for r in rows))
    group_of = {str(r.get(series, "-")): str(r.get(key, "-")) for r in rows}
    colors = {name: series_colour(groups.index(group_of[name])) for name in names}  # as the campaign's PNGs
    points: dict[tuple[str, str], list[tuple[list[int], float]]] = {}
    for r in rows:
        x = [_number(r.get(q)) for q in quantities]
        if any(v is None for v in x):
            continue
        index = [int(round(v / steps[q])) for v, q in zip(x, quantities, strict=True)]
        for m in metrics:
            y = _number(r.get(m))
            if y is not None:
                points.setdefault((m, str(r.get(series, "-"))), []).append((index, y))
    if not points:
        raise FlightSmcError(f"metrics scatter: no row has a number for every quantity {list(quantities)} and for "
                             f"one of the metrics {list(metrics)}")
    views = [rrb.TimeSeriesView(origin=f"/metrics/{m}", name=f"{m} [{units.get(m, '-')}]",
                                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=len(names) > 1))
             for m in metrics]
    blueprint = rrb.Blueprint(
        rrb.Vertical(rrb.Grid(*views, grid_columns=min(3, len(views))),
                     rrb.TextDocumentView(origin="/readme", name="how to read"), row_shares=[6, 1]),
        rrb.TimePanel(timeline=timelines[quantities[0]], state="expanded"), collapse_panels=True)
    readme = ("**One point per run, one colour per " + key + ".** The x axis is the drawn quantity picked as "
              "the timeline below: " + ", ".join(f"`{timelines[q]}` = {q} [{units.get(q, '-')}] / {steps[q]:g}"
                                                 for q in quantities) + ".")

    def log(rec: rr.RecordingStream) -> None:
        rec.send_recording_name(title)
        rec.log("readme", rr.TextDocument(readme, media_type=rr.MediaType.MARKDOWN), static=True)
        for (m, name), pts in points.items():
            entity = f"metrics/{m}/{entity_part(name)}"
            rec.log(entity, rr.SeriesPoints(names=f"{name} [{units.get(m, '-')}]", colors=[colors[name]],
                                            marker_sizes=3.0), static=True)
            idx = np.array([p[0] for p in pts], dtype=np.int64).reshape(len(pts), len(quantities))
            rec.send_columns(entity, indexes=[rr.TimeColumn(timelines[q], sequence=idx[:, j])
                                              for j, q in enumerate(quantities)],
                             columns=rr.Scalars.columns(scalars=np.array([p[1] for p in pts], dtype=float)))

    return save_atomically(path, APPLICATION_ID, blueprint, log, recording_id=recording_id)
