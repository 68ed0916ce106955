"""Shared checks of flown scenario rows: issue 13's limits on the share of controller steps at an input limit."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: Issue 13: no input position-limited on more than 5 % of the controller steps, or rate-limited on more than 10 %.
POSITION_LIMITED_MAX = 0.05
RATE_LIMITED_MAX = 0.10


def assert_stable_inside_limits(row: Mapping[str, Any], *, position: float = POSITION_LIMITED_MAX,
                                rate: float = RATE_LIMITED_MAX) -> None:
    """A ``summary.json`` run row flew to the end with every input inside the position and rate fractions."""
    assert row["stable"], (row["flight_point"], row["end_reason"])
    for name, v in row["inputs"].items():
        assert v["position_limited_fraction"] <= position, (row["flight_point"], name, v)
        assert v["rate_limited_fraction"] <= rate, (row["flight_point"], name, v)


def mean_ratios(tracked: Sequence[str], runs: Sequence[Mapping[str, Any]], baseline: Sequence[Mapping[str, Any]]
                ) -> dict[str, float]:
    """Per tracked output, the mean over the points of the per-point tracking RMS ratios of ``runs`` to
    ``baseline`` (two scenarios' run rows, point by point)."""
    pairs = list(zip(runs, baseline, strict=True))
    return {o: float(np.mean([a["tracking_rms"][o] / b["tracking_rms"][o] for a, b in pairs])) for o in tracked}


def fly_scenario_point(name: str, point: str, out: Path, *, method: str, seed: int, duration_s: float = 30.0,
                       options: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """One flight point of a shipped scenario, flown with ``method`` (the scenario's options it takes, updated with
    ``options``): its row."""
    from dataclasses import replace

    from flightsmc.catalogue import load_scenario
    from flightsmc.scenario import run_scenario

    spec = load_scenario(name).SPEC
    if options:
        spec = replace(spec, design_options=dict(spec.design_options) | dict(options))
    row, = run_scenario(spec, out=out, duration_s=duration_s, flight_points=[point], seed=seed, quiet=True,
                        method=method)["runs"]
    return row
