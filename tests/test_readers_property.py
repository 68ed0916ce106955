"""Property-based tests (hypothesis) of every reader of outside input (issue 14): triples, designs,
flight points and grids, aircraft and campaign tables, and the CLI's numeric options.

The property: any input either works or raises a :class:`~flightsmc.errors.FlightSmcError` whose
message is one line, and reading writes nothing. Inputs are drawn both at random and as mutations
of a valid file (one field replaced by an arbitrary JSON/TOML value, a key added or removed), which
is where a reader is most likely to let something through.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from reference_systems import thesis_triple

from flightsmc.errors import FlightSmcError

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

json_scalars = (st.none() | st.booleans() | st.integers(-10**20, 10**20)
                | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
json_values = st.recursive(json_scalars, lambda kids: st.lists(kids, max_size=4)
                           | st.dictionaries(st.text(max_size=6), kids, max_size=4), max_leaves=12)


def _one_line_error(exc: BaseException) -> None:
    assert isinstance(exc, FlightSmcError), f"{type(exc).__name__}: {exc}"
    assert "\n" not in str(exc) and str(exc).strip(), repr(str(exc))


def _paths(data: object, prefix: tuple = ()) -> list[tuple]:
    """Every path to a value inside nested dicts and lists."""
    out = [prefix]
    if isinstance(data, dict):
        for k, v in data.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data[:6]):
            out += _paths(v, prefix + (i,))
    return out


def _mutate(data: object, draw: st.DrawFn) -> object:
    data = json.loads(json.dumps(data))
    paths = [p for p in _paths(data) if p]
    action = draw(st.sampled_from(["replace", "add", "delete"]))
    path = draw(st.sampled_from(paths))
    parent = data
    for k in path[:-1]:
        parent = parent[k]
    if action == "replace":
        parent[path[-1]] = draw(json_values)
    elif action == "add" and isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=8))] = draw(json_values)
    elif action == "delete":
        del parent[path[-1]]
    return data


@st.composite
def mutated(draw: st.DrawFn, base: object) -> object:
    return _mutate(base, draw)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# -- triples and designs -----------------------------------------------------------------------

_TRIPLE = thesis_triple("thesis-4.9.2").to_dict()


@pytest.fixture(scope="module")
def design_dict() -> dict:
    from flightsmc.methods import design

    return design(thesis_triple("thesis-4.9.2"), "static").to_dict()


@SETTINGS
@given(data=json_values | mutated(_TRIPLE))
def test_triple_reader(tmp_path_factory, data):
    from flightsmc.triple import load_triple

    folder = tmp_path_factory.mktemp("t")
    path = folder / "t.json"
    path.write_text(json.dumps(data))
    before = _snapshot(folder)
    try:
        triple = load_triple(path)
    except Exception as exc:  # noqa: BLE001 - the property is about which exceptions
        _one_line_error(exc)
    else:
        assert all(math.isfinite(x) for M in (triple.A, triple.B, triple.C) for x in M.ravel())
    assert _snapshot(folder) == before


@SETTINGS
@given(data=st.data())
def test_design_reader_and_its_law(design_dict, tmp_path_factory, data):
    from flightsmc.smcdesign import load_design

    value = data.draw(json_values | mutated(design_dict))
    folder = tmp_path_factory.mktemp("d")
    path = folder / "d.json"
    path.write_text(json.dumps(value))
    before = _snapshot(folder)
    try:
        design = load_design(path)
        design.law()
    except Exception as exc:  # noqa: BLE001
        _one_line_error(exc)
    else:
        assert all(math.isfinite(v) for v in design.gains.values())
        assert design.gains.get("delta", 1.0) > 0
    assert _snapshot(folder) == before


@pytest.mark.parametrize("group", ["matrices", "gains"])
def test_a_key_with_a_newline_is_named_on_one_line(design_dict, tmp_path, group):
    """Found by the property test above on CI: a design file whose matrices (or gains) held a key "\\n" gave a
    two-line error, the key printed as it was."""
    from flightsmc.errors import DesignError
    from flightsmc.smcdesign import load_design

    value = {**design_dict, group: {**design_dict[group], "\n": None}}
    path = tmp_path / "d.json"
    path.write_text(json.dumps(value))
    with pytest.raises(DesignError) as err:
        load_design(path)
    _one_line_error(err.value)
    assert f"{group}.'\\n'" in str(err.value)


# -- flight points and grids -------------------------------------------------------------------

keys = st.sampled_from(["mach", "vc_kts", "vt_fps", "alt_ft", "gamma_deg", "phi_deg", "psi_deg", "MACH", "x", ""])
numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**6, 10**6).map(str),
                    st.text(max_size=6))
point_text = st.lists(st.tuples(keys, numbers), max_size=5).map(lambda kv: ",".join(f"{k}={v}" for k, v in kv))
grid_value = numbers | st.tuples(numbers, numbers, st.integers(-3, 20_000).map(str)).map(":".join) | st.lists(
    numbers, min_size=1, max_size=4).map("|".join)
grid_text = st.lists(st.tuples(keys, grid_value), max_size=4).map(lambda kv: ",".join(f"{k}={v}" for k, v in kv))


@SETTINGS
@given(text=point_text | st.text(max_size=40))
def test_flight_point_reader(text):
    from flightsmc.flight.flightpoint import parse_flight_point

    try:
        fp = parse_flight_point(text)
    except Exception as exc:  # noqa: BLE001
        _one_line_error(exc)
    else:
        assert parse_flight_point(fp.label).label == fp.label  # the label (10 digits) reads back to itself


@SETTINGS
@given(text=grid_text)
def test_grid_reader(text):
    from flightsmc.flight.flightpoint import MAX_GRID_POINTS, parse_grid

    try:
        points = parse_grid(text)
    except Exception as exc:  # noqa: BLE001
        _one_line_error(exc)
    else:
        assert 1 <= len(points) <= MAX_GRID_POINTS


# -- aircraft and campaign tables --------------------------------------------------------------

_F16 = tomllib.loads((ROOT / "aircraft" / "f16.toml").read_text())


@SETTINGS
@given(data=mutated(_F16))
def test_aircraft_table_reader(tmp_path_factory, data):
    from flightsmc.flight.aircraft import parse_aircraft

    folder = tmp_path_factory.mktemp("a")
    before = _snapshot(folder)
    try:
        ac = parse_aircraft(data, folder / "x.toml")
    except Exception as exc:  # noqa: BLE001
        _one_line_error(exc)
    else:
        assert "/" not in ac.model and ".." not in ac.model
        assert all(math.isfinite(v) for v in ac.properties.values())
    assert _snapshot(folder) == before


_CAMPAIGN = (ROOT / "scenarios" / "f16_fail_campaign.toml").read_text()
_TOML_VALUES = st.sampled_from(['"../../x"', '"/abs"', '"evil.py"', "nan", "inf", "-inf", "1e400", "-1", "0", "true",
                                "[]", "{}", '""', "1e308", "[1, 2]", '{ uniform = [1.0, 0.0] }',
                                '{ normal = [0.0, -1.0] }', "99999999999999999999", '"mach=9,alt_ft=0"', "3.5"])


@SETTINGS
@given(line=st.integers(0, 200), value=_TOML_VALUES)
def test_campaign_table_reader(tmp_path_factory, line, value):
    """Every assignment of the repository's fault campaign, replaced in turn by a hostile value."""
    from flightsmc.campaign import load_campaign

    lines = _CAMPAIGN.splitlines()
    assignments = [i for i, ln in enumerate(lines) if "=" in ln and not ln.lstrip().startswith(("#", "["))]
    i = assignments[line % len(assignments)]
    lines[i] = lines[i].split("=", 1)[0] + "= " + value
    folder = tmp_path_factory.mktemp("c")
    path = folder / "c.toml"
    path.write_text("\n".join(lines) + "\n")
    before = _snapshot(folder)
    try:
        c = load_campaign(path)
    except Exception as exc:  # noqa: BLE001
        _one_line_error(exc)
    else:
        assert 1 <= c.runs and c.duration_s > 0 and "/" not in c.name
    assert _snapshot(folder) == before


# -- the CLI's numeric options -----------------------------------------------------------------

_NUMERIC = [
    (["design", "t.json"], "--alpha"), (["design", "t.json"], "--delta"), (["design", "t.json"], "--K-g"),
    (["design", "t.json"], "--max-pole"), (["design", "t.json"], "--compensator-order"),
    (["simulate", "d.json"], "--duration"), (["bench"], "--repeats"), (["bench"], "--duration"),
    (["export-jsbsim", "d.json", "--aircraft", "f16", "--channel", "c", "-o", "x"], "--controller-hz"),
    (["linearize", "f16", "--channel", "c"], "--reduce"), (["campaign", "run", "c.toml"], "--workers"),
    (["campaign", "run", "c.toml"], "--runs"), (["campaign", "run", "c.toml"], "--connect-timeout"),
]
option_text = (st.floats(allow_nan=True, allow_infinity=True).map(repr) | st.integers(-10**30, 10**30).map(str)
               | st.text(max_size=8))


@SETTINGS
@given(case=st.sampled_from(_NUMERIC), text=option_text)
def test_cli_numeric_options(capsys, case, text):
    from flightsmc.cli import build_parser

    prefix, option = case
    # argparse drops a lone "--" (its end-of-options marker) even as "--opt=--": the option then stays unset.
    assume(text != "--")
    try:
        args = build_parser().parse_args([*prefix, f"{option}={text}"])
    except SystemExit as exc:
        assert exc.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"argument {option}" in err, err
    else:
        value = getattr(args, option.lstrip("-").replace("-", "_"))
        assert isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
