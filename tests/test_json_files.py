"""Every JSON file flightsmc writes is strict JSON: non-finite floats as "inf", "-inf", "nan" (safe_io)."""

from __future__ import annotations

import json
import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from flightsmc.safe_io import NON_FINITE_JSON, json_text, to_jsonable


def _strict(text: str) -> object:
    def refuse(name: str) -> None:
        raise ValueError(f"non-strict JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _back(v: object) -> object:
    if isinstance(v, str) and v in NON_FINITE_JSON:
        return NON_FINITE_JSON[v]
    if isinstance(v, list):
        return [_back(x) for x in v]
    if isinstance(v, dict):
        return {k: _back(x) for k, x in v.items()}
    return v


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=20))
def test_any_floats_round_trip_through_strict_json(values: list[float]) -> None:
    data = {"plain": values, "numpy": np.array(values, dtype=float), "scalar": [np.float64(v) for v in values]}
    back = _back(_strict(json_text(data)))
    for key in data:
        assert len(back[key]) == len(values)
        assert all(_same(a, b) for a, b in zip(back[key], values, strict=True)), key


def test_complex_and_nested_values_keep_their_sign_of_infinity() -> None:
    got = to_jsonable({"poles": np.array([-1 + 2j, -3 - 0j]), "margin": {"gm_db": -math.inf, "pm": math.inf}})
    assert got == {"poles": [[-1.0, 2.0], [-3.0, -0.0]], "margin": {"gm_db": "-inf", "pm": "inf"}}
