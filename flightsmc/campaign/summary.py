"""The summary of a campaign: per controller and flight point, from ``results.jsonl``.

Per (controller, flight point) the success rate (stable runs / runs), worst and median
``tracking_error`` (a diverged run counts as infinite), worst RMS per tracked output, median and
worst saturation; the reference used is named. With several controllers, the controllers side by
side per flight point (worst and median tracking error, success rate, worst saturation) and which
is better where: the higher success rate, then the lower worst case (:func:`compare`).

Written beside the results: ``summary.json``, ``summary.txt``, the pictures of
:mod:`~flightsmc.campaign.figures` (``envelope_<controller>_<metric>.png``,
``montecarlo_<metric>.png``) and ``campaign.rrd``, a Rerun recording of every run's metrics against
every drawn quantity, one series per controller and flight point in the controller's colour
(:func:`~flightsmc.metrics_scatter.write_metrics_scatter`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CampaignError, FlightSmcError
from ..safe_io import atomic_write, read_json, to_jsonable, write_json
from .definition import Campaign
from .figures import envelope_png, montecarlo_png

__all__ = ["summarise", "compare", "format_summary", "write_summary", "paired_differences", "paired_summary",
           "RECORDING", "MAX_RECORDED_RUNS"]

#: The Rerun recording of the per-run metrics, beside the results.
RECORDING = "campaign.rrd"
#: Runs the recording holds at most (the first ones; the summary says so when there are more).
MAX_RECORDED_RUNS = 100_000
#: Drawn values that are seeds, not quantities (never an axis of the recording).
_SEEDS = ("turbulence_seed", "noise_seed")
#: Units of the drawn quantities (by key, or by the table they belong to).
_QUANTITY_UNITS = {"mass_delta_lbs": "lbs", "cg_shift_in": "in", "actuator_tau_s": "s", "actuator_gain": "-",
                   "scale": "-"}
#: Units of JSBSim properties by the suffix of their name (an ``offset`` is in its property's unit).
_PROPERTY_UNITS = {"-in": "in", "-ft": "ft", "-sqft": "ft^2", "-deg": "deg", "-rad": "rad", "-lbs": "lbs",
                   "-fps": "ft/s", "-norm": "-"}


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


@dataclass
class _Group:
    """The runs of one (controller, flight point), as numbers."""

    runs: int = 0
    ok: int = 0
    stable: int = 0
    errs: list[float] = field(default_factory=list)
    sat: list[float] = field(default_factory=list)
    per_out: dict[str, float] = field(default_factory=dict)
    by_draw: dict[int, float] = field(default_factory=dict)  # tracking error per draw (inf: diverged)
    limited: dict[str, list[float]] = field(default_factory=dict)  # "position_limited.<u>" ...: fraction per run


@dataclass
class _Collected:
    """One pass over the rows: the groups, and the flat rows of the recording."""

    groups: dict[tuple[str, str], _Group] = field(default_factory=dict)
    recorded: list[dict[str, Any]] = field(default_factory=list)
    unrecorded: int = 0
    drawn: dict[str, None] = field(default_factory=dict)  # the keys of the drawn quantities, in order


def _flat_inputs(inputs: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in inputs.items():
        if isinstance(v, Mapping):
            out.update(_flat_inputs(v, f"{prefix}{k}."))
        elif k not in _SEEDS or prefix:
            out[f"{prefix}{k}"] = v
    return out


def _collect(rows: Iterable[Mapping[str, Any]], *, record: bool = False) -> _Collected:
    """Group the rows (one pass, keeping numbers only: memory grows with the runs by a few floats each)."""
    col = _Collected()
    for r in rows:
        g = col.groups.setdefault((r.get("controller", ""), r.get("flight_point", "")), _Group())
        g.runs += 1
        if r.get("status") != "ok":
            continue
        g.ok += 1
        metrics = r.get("metrics", {})
        stable = bool(r.get("stable"))
        g.errs.append(metrics.get("tracking_error", math.inf) if stable else math.inf)
        if isinstance(r.get("draw"), int):
            g.by_draw[r["draw"]] = g.errs[-1]
        if "saturation_fraction" in metrics:
            g.sat.append(metrics["saturation_fraction"])
        for k, v in metrics.items():
            if k.startswith(("position_limited.", "rate_limited.")):
                g.limited.setdefault(k, []).append(v)
        if stable:
            g.stable += 1
            for k, v in metrics.items():
                if k.startswith("tracking_rms."):
                    name = k.split(".", 1)[1]
                    g.per_out[name] = max(g.per_out.get(name, 0.0), v)
        if not record:
            continue
        if len(col.recorded) >= MAX_RECORDED_RUNS:
            col.unrecorded += 1
            continue
        scored = {k: (v if stable else math.inf) for k, v in metrics.items()
                  if k == "tracking_error" or k.startswith("tracking_rms.")}  # a diverged run's scores: off the plot
        drawn = _flat_inputs(r.get("inputs", {}))
        col.drawn.update(dict.fromkeys(drawn))
        col.recorded.append({"controller": r.get("controller", ""), "run_id": r.get("run_id"), "draw": r.get("draw"),
                             "flight_point": r.get("flight_point", ""), **drawn, **scored, "stable": float(stable),
                             **({"saturation_fraction": metrics["saturation_fraction"]}
                                if "saturation_fraction" in metrics else {})})
    return col


def _table(groups: Mapping[tuple[str, str], _Group]) -> list[dict[str, Any]]:
    table = []
    for (ctrl, point), g in sorted(groups.items()):
        errs, sat, n = g.errs, g.sat, g.runs
        table.append({
            "controller": ctrl, "flight_point": point, "runs": n, "ok": g.ok, "failed": n - g.ok,
            "stable": g.stable, "success_rate": g.stable / n if n else 0.0,
            "worst_tracking_error": max(errs) if errs else None, "median_tracking_error": _median(errs),
            "worst_tracking_rms": g.per_out,
            "median_saturation": _median(sat), "worst_saturation": max(sat) if sat else None,
        })
    return table


def summarise(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One entry per (controller, flight point): counts, success rate, worst/median tracking error
    (a diverged run counts as infinite), worst RMS per output, median/worst saturation."""
    return _table(_collect(rows).groups)


#: What the controllers are compared by, side by side.
_SIDE_BY_SIDE = ("worst_tracking_error", "median_tracking_error", "success_rate", "worst_saturation")


def paired_differences(groups: Mapping[tuple[str, str], _Group]) -> dict[str, dict[str, list[float]]]:
    """Per flight point, ``{"A - B": [tracking error of A - that of B, per draw both flew]}`` for the first
    controller A against each other B: the same draw (mass, CG, lags, effectiveness, turbulence seed) flown by
    both, so the spread of the difference is the controllers', not the draws'. A draw that either diverged on is
    left out (counted by :func:`paired_summary`)."""
    ctrls = list(dict.fromkeys(c for c, _ in groups))
    out: dict[str, dict[str, list[float]]] = {}
    if len(ctrls) < 2:
        return out
    for point in dict.fromkeys(p for _, p in groups):
        a = groups.get((ctrls[0], point))
        for other in ctrls[1:]:
            b = groups.get((other, point))
            if a is None or b is None:
                continue
            both = sorted(set(a.by_draw) & set(b.by_draw))
            out.setdefault(point, {})[f"{ctrls[0]} - {other}"] = [a.by_draw[d] - b.by_draw[d] for d in both]
    return out


def paired_summary(paired: Mapping[str, Mapping[str, Sequence[float]]]) -> list[dict[str, Any]]:
    """Per flight point and pair: ``n`` draws flown by both and finite, ``diverged`` (either diverged), the median
    difference and the share of draws on which the first controller's error was lower."""
    out = []
    for point, pairs in paired.items():
        for pair, diffs in pairs.items():
            d = np.asarray(diffs, dtype=float)
            finite = d[np.isfinite(d)]
            out.append({"flight_point": point, "pair": pair, "n": int(finite.size),
                        "diverged": int(d.size - finite.size),
                        "median_difference": float(np.median(finite)) if finite.size else None,
                        "first_better_share": float(np.mean(finite < 0.0)) if finite.size else None})
    return out


def _rank(t: Mapping[str, Any], key: str) -> tuple[float, float]:
    v = t[key]
    return -t["success_rate"], math.inf if v is None else v


def _lower_by(best: float | None, other: float | None) -> float | None:
    """How much lower ``best`` is than ``other``, as a fraction of ``other`` (``None`` when not finite)."""
    if best is None or other is None or not (math.isfinite(best) and math.isfinite(other)) or other <= 0:
        return None
    return 1.0 - best / other


def compare(table: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The controllers side by side per flight point, and which is better there.

    ``better_worst`` is the controller with the higher success rate, then the lower worst tracking
    error; ``better_median`` the same with the median. ``worst_lower_by`` is how much lower the better
    worst case is than the next controller's, as a fraction of it (``None`` when one is not finite).
    Empty with fewer than two controllers.
    """
    ctrls = list(dict.fromkeys(t["controller"] for t in table))
    if len(ctrls) < 2:
        return []
    out = []
    for point in dict.fromkeys(t["flight_point"] for t in table):
        here = [t for t in table if t["flight_point"] == point]
        by_worst = sorted(here, key=lambda t: _rank(t, "worst_tracking_error"))
        by_median = sorted(here, key=lambda t: _rank(t, "median_tracking_error"))
        side = {t["controller"]: {k: t[k] for k in _SIDE_BY_SIDE} for t in here}
        entry = {"flight_point": point, "controllers": side,
                 "better_worst": by_worst[0]["controller"], "better_median": by_median[0]["controller"],
                 "worst_lower_by": None, "median_lower_by": None}
        if len(here) > 1:
            entry["worst_lower_by"] = _lower_by(by_worst[0]["worst_tracking_error"],
                                                by_worst[1]["worst_tracking_error"])
            entry["median_lower_by"] = _lower_by(by_median[0]["median_tracking_error"],
                                                 by_median[1]["median_tracking_error"])
        out.append(entry)
    return out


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
            + f"{'med sat':>9}{'worst sat':>10}")
    lines = [head]
    for t in table:
        lines.append(f"{t['controller']:<12}{t['flight_point']:<26}{t['runs']:>5}{t['failed']:>7}"
                     f"{t['success_rate']:>8.2f}{_fmt(t['worst_tracking_error'])}{_fmt(t['median_tracking_error'], 11)}"
                     + "".join(_fmt(t["worst_tracking_rms"].get(o), 16) for o in outs)
                     + f"{_fmt(t['median_saturation'], 9)}{_fmt(t['worst_saturation'])}")
    lines += _side_by_side(compare(table))
    lines.append("")
    lines.append("err: tracking_error = max over tracked outputs of RMS(y - y_ideal) / tracking scale (a diverged "
                 "run counts as inf); success = stable runs / runs; sat = fraction of steps with an input clipped")
    if reference is not None:
        lines.append(_REFERENCE_TEXT.get(reference, f"reference: {reference}"))
    return "\n".join(lines) + "\n"


def _pct(fraction: float | None) -> str:
    return "" if fraction is None else f", {100 * fraction:.1f} % lower"


def _side_by_side(comparison: Sequence[Mapping[str, Any]]) -> list[str]:
    """The lines of the side-by-side table (none with fewer than two controllers)."""
    if not comparison:
        return []
    ctrls = list(dict.fromkeys(c for e in comparison for c in e["controllers"]))
    cols = (("worst_tracking_error", "worst"), ("median_tracking_error", "median"), ("success_rate", "success"),
            ("worst_saturation", "worst sat"))
    lines = ["", "side by side: worst-case tracking error by controller, and the median over the draws "
             "(tracking_error = max RMS error / tracking scale), success rate, worst saturation; better: the higher "
             "success rate, then the lower worst case (or median)",
             f"{'flight point':<26}" + "".join(f"{c[:10] + ' ' + label:>{max(12, len(c[:10]) + len(label) + 2)}}"
                                               for c in ctrls for _, label in cols)
             + "   better (worst case)             better (median)"]
    for e in comparison:
        line = f"{e['flight_point']:<26}"
        for c in ctrls:
            for key, label in cols:
                v = e["controllers"].get(c, {}).get(key)
                line += _fmt(v, max(12, len(c[:10]) + len(label) + 2))
        worst = f"{e['better_worst']}{_pct(e['worst_lower_by'])}"
        line += f"   {worst:<32}{e['better_median']}{_pct(e['median_lower_by'])}"
        lines.append(line)
    n = len(comparison)
    for key, what in (("better_worst", "worst case"), ("better_median", "median")):
        counts = {c: sum(e[key] == c for e in comparison) for c in ctrls}
        lines.append(f"better {what}: " + ", ".join(f"{c} at {k} of {n} point{'s' if n > 1 else ''}"
                                                     for c, k in counts.items() if k))
    return lines


def _output_units(aircraft: str | None) -> dict[str, str]:
    """``{output: unit}`` of the campaign's aircraft (empty when it cannot be loaded)."""
    from ..flight.aircraft import load_aircraft

    try:
        return {name: spec.unit for name, spec in load_aircraft(aircraft).outputs.items()} if aircraft else {}
    except FlightSmcError:
        return {}


def _unit(key: str, outputs: Mapping[str, str]) -> str:
    table, _, name = key.partition(".")
    if key in _QUANTITY_UNITS or table in _QUANTITY_UNITS:
        return _QUANTITY_UNITS.get(key, _QUANTITY_UNITS.get(table, "-"))
    if table in ("sensor_noise", "sensor_bias", "tracking_rms"):
        return outputs.get(name, "-")
    if table == "offset":
        return next((u for suffix, u in _PROPERTY_UNITS.items() if name.endswith(suffix)), "-")
    return "-"


def _paired_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows of the paired series ``<A>_minus_<B>`` (the first controller against each other one): per draw and
    flight point both flew, the difference of their tracking errors (``paired_tracking_error``; not finite when
    either diverged, so off the plot) at that draw's quantities."""
    ctrls = list(dict.fromkeys(str(r["controller"]) for r in rows))
    by: dict[tuple[Any, Any], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        if isinstance(r.get("draw"), int):
            by.setdefault((r["draw"], r.get("flight_point")), {})[str(r["controller"])] = r
    out = []
    for runs in by.values():
        a = runs.get(ctrls[0])
        for other in ctrls[1:]:
            b = runs.get(other)
            if a is None or b is None or "tracking_error" not in a or "tracking_error" not in b:
                continue
            scores = ("controller", "run_id", "stable", "saturation_fraction", "tracking_error")
            quantities = {k: v for k, v in a.items() if k not in scores and not k.startswith("tracking_rms.")}
            out.append(quantities | {"controller": f"{ctrls[0]}_minus_{other}",
                                     "paired_tracking_error": a["tracking_error"] - b["tracking_error"]})
    return out


def _write_recording(out: Path, col: _Collected, name: str, aircraft: str | None) -> str | None:
    """Write ``campaign.rrd`` (the per-run metrics against the drawn quantities); its file name, or
    ``None`` when no run has metrics."""
    from ..metrics_scatter import write_metrics_scatter

    rows = col.recorded
    if not rows:
        return None
    quantities = [k for k in col.drawn if len({r.get(k) for r in rows if isinstance(r.get(k), float)}) > 1]
    if not quantities:  # nothing drawn varies (no uncertainty): the runs against their draw (or run) index
        quantities = ["draw" if all(isinstance(r.get("draw"), int) for r in rows) else "run_id"]
    rms = sorted({k for r in rows for k in r if k.startswith("tracking_rms.")})
    paired = _paired_rows(rows)
    # No "stable" plot: a diverged run is off the score plots, and the summary counts them.
    metrics = ["tracking_error", *rms, "saturation_fraction", *(["paired_tracking_error"] if paired else [])]
    # One series per controller and flight point, in the controller's colour (the PNGs'): "smc · mach=0.3,...".
    rows = [r | {"series": f"{r['controller']} · {r.get('flight_point', '')}"} for r in [*rows, *paired]]
    outputs = _output_units(aircraft)
    units = {k: _unit(k, outputs) for k in [*quantities, *metrics]}
    title = f"{name}: per-run metrics against the drawn quantities"
    write_metrics_scatter(out / RECORDING, rows, quantities=quantities, metrics=metrics, series="series",
                          colour_by="controller", units=units, title=title,
                          recording_id=f"{name}-metrics")
    return RECORDING


def write_summary(out: str | Path, rows: Mapping[int, Mapping[str, Any]] | Iterable[Mapping[str, Any]], *,
                  campaign: Campaign | None = None) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.txt``, the envelope and Monte Carlo PNGs and ``campaign.rrd``
    beside the results."""
    from ..flight.flightpoint import parse_flight_point

    out = Path(out)
    col = _collect(rows.values() if isinstance(rows, Mapping) else rows, record=True)
    table = _table(col.groups)
    reference = campaign.reference if campaign is not None else None
    definition: Mapping[str, Any] = {}
    if (out / "campaign.json").is_file():
        try:
            definition = read_json(out / "campaign.json", "the campaign's definition", CampaignError)["definition"]
            if reference is None:
                reference = definition.get("reference", "design")
        except (CampaignError, KeyError, TypeError, AttributeError):
            definition = {}
    name = campaign.name if campaign is not None else out.name
    aircraft = campaign.aircraft if campaign is not None else (definition.get("aircraft") if isinstance(
        definition, Mapping) else None)
    text = format_summary(table, reference=reference)
    paired = paired_differences(col.groups)
    for e in paired_summary(paired):
        if e["n"]:
            first = e["pair"].split(" - ")[0]
            text += (f"paired on the draw, {e['pair']} at {e['flight_point']}: median tracking-error difference "
                     f"{e['median_difference']:.4g}, {first} lower on {100 * e['first_better_share']:.0f} % of "
                     f"{e['n']} draws" + (f" ({e['diverged']} with a diverged run left out)" if e["diverged"] else "")
                     + "\n")
    if col.unrecorded:
        text += (f"{RECORDING} holds the first {MAX_RECORDED_RUNS} runs with metrics; {col.unrecorded} more are "
                 "in the results only\n")
    atomic_write(out / "summary.txt", text, "summary")
    pngs = []
    ctrls = list(dict.fromkeys(t["controller"] for t in table))
    for metric, label, unit in (("worst_tracking_error", "tracking_error", "-"),
                                ("worst_saturation", "saturation", "fraction of steps")):
        vals = [t[metric] for t in table if t[metric] is not None and math.isfinite(t[metric])]
        lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
        for c in ctrls:
            cells = [(parse_flight_point(t["flight_point"]), math.nan if t[metric] is None else t[metric])
                     for t in table if t["controller"] == c]
            path = envelope_png(out / f"envelope_{c}_{label}.png", cells, lo, hi,
                                title=f"{name}: {c}, worst {label} per flight point", label=f"{label} [{unit}]")
            pngs.append(path.name)
    points = list(dict.fromkeys(t["flight_point"] for t in table))
    for label, attr, unit in (("tracking_error", "errs", "-"), ("saturation", "sat", "fraction of steps")):
        values: dict[str, dict[str, list[float]]] = {}
        for (c, p), g in col.groups.items():
            values.setdefault(p, {})[c] = getattr(g, attr)
        values = {p: values[p] for p in points}
        path = montecarlo_png(out / f"montecarlo_{label}.png", values, title=f"{name}: {label} over the draws",
                              label=f"{label} [{unit}] (lower is better)")
        pngs.append(path.name)
    limits = sorted({k for g in col.groups.values() for k in g.limited}, key=lambda k: (k.split(".", 1)[1], k))
    for key in limits:  # per input, position and rate apart
        kind, _, u = key.partition(".")
        spread = {p: {c: col.groups[(c, p)].limited.get(key, []) for c in ctrls if (c, p) in col.groups}
                  for p in points}
        path = montecarlo_png(out / f"montecarlo_{kind}_{u}.png", spread,
                              title=f"{name}: {u} {kind.replace('_', '-')} over the draws",
                              label=f"{u} {kind.replace('_', ' ')} [fraction of steps] (lower is better)")
        pngs.append(path.name)
    if paired:
        pair = next(iter(next(iter(paired.values()))))
        first = pair.split(" - ")[0]
        path = montecarlo_png(out / "paired_tracking_error.png", paired,
                              title=f"{name}: tracking error difference on the same draw ({pair})",
                              label=f"{pair} tracking error [-] (below 0: {first} better)", zero_line=True)
        pngs.append(path.name)
    recording = _write_recording(out, col, name, aircraft)
    summary = {"campaign": campaign.name if campaign else None, "reference": reference, "table": to_jsonable(table),
               "plots": pngs, "recording": recording}
    if paired:
        summary["paired"] = to_jsonable(paired_summary(paired))
    comparison = compare(table)
    if comparison:
        summary["comparison"] = to_jsonable(comparison)
    write_json(out / "summary.json", summary, "campaign file")
    return summary


