"""Property-based tests (hypothesis) of the library's entry points, as ``test_readers_property`` has them for the
CLI's readers: any argument either works or raises a :class:`~flightsmc.errors.FlightSmcError` of one line that
names the argument, before any work. ``fs.design("t.json")`` ended in ``'str' object has no attribute 'A'``,
``FlightConfig(commands="q")`` in an ``AttributeError``; the dataclasses that decide a flight check themselves.
"""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_systems import f16_longitudinal_att

import flightsmc as fs
from flightsmc.errors import FlightSmcError
from flightsmc.flight.config import Gust

SETTINGS = settings(max_examples=120, deadline=None)

anything = st.recursive(
    st.none() | st.booleans() | st.integers(-10**12, 10**12) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=10),
    lambda kids: st.lists(kids, max_size=3) | st.dictionaries(st.text(max_size=5), kids, max_size=3)
    | st.tuples(kids, kids), max_leaves=6)


def _works_or_names(call, name: str) -> None:
    try:
        call()
    except FlightSmcError as exc:
        message = str(exc)
        assert "\n" not in message and name in message, f"{name}: {message!r}"
    # any other exception fails the test with its traceback


#: Entry point → (the argument that is drawn, the call with it). The other arguments are valid.
ENTRY_POINTS = {
    "trim(aircraft)": ("aircraft", lambda v: fs.trim(v, "mach=0.3,alt_ft=5000") if not isinstance(v, str)
                       else fs.load_aircraft(v)),
    "trim(point)": ("flight point", lambda v: fs.trim("f16", v) if not isinstance(v, str) else None),
    "linearize(trim_point)": ("trim_point", lambda v: fs.linearize(v, "longitudinal")),
    "analyze(triple)": ("triple", lambda v: fs.analyze(v)),
    "design(triple)": ("triple", lambda v: fs.design(v)),
    "fly(design)": ("design", lambda v: fs.fly(v, None)),
    "load_design(path)": ("design file", lambda v: fs.load_design(v) if not isinstance(v, str) else None),
    "load_triple(path)": ("triple file", lambda v: fs.load_triple(v) if not isinstance(v, str) else None),
    "Command.parse(text)": ("--command", lambda v: fs.Command.parse(v)),
}


@pytest.mark.parametrize("entry", ENTRY_POINTS)
@SETTINGS
@given(value=anything)
def test_a_library_entry_point_names_the_argument_it_refuses(entry, value):
    name, call = ENTRY_POINTS[entry]
    _works_or_names(lambda: call(value), name)


def test_the_messages_say_what_was_expected_and_what_came():
    with pytest.raises(fs.DesignError, match=r"triple: expected DesignTriple, got the str 't.json'"):
        fs.design("t.json")
    with pytest.raises(fs.StructureError, match=r"triple: expected DesignTriple, got None \(load one"):
        fs.analyze(None)
    with pytest.raises(fs.SimulationError, match=r"commands: expected tuple or list, got the str 'q'"):
        fs.FlightConfig(commands="q")
    with pytest.raises(fs.AircraftError, match=r"aircraft: expected str or PathLike, got the int 1 .*'f16'"):
        fs.trim(1, "mach=0.3,alt_ft=5000")
    with pytest.raises(fs.SimulationError, match=r"trim_point: expected TrimPoint, got the str 'tp'"):
        fs.fly(fs.design(f16_longitudinal_att(), "static", flight_tuning=False), "tp")


CONFIGURATIONS = {
    "FlightConfig": (fs.FlightConfig, [f.name for f in dataclasses.fields(fs.FlightConfig)]),
    "Command": (lambda **kw: fs.Command(**{"output": "theta", **kw}),
                [f.name for f in dataclasses.fields(fs.Command)]),
    "Turbulence": (fs.Turbulence, [f.name for f in dataclasses.fields(fs.Turbulence)]),
    "Gust": (Gust, [f.name for f in dataclasses.fields(Gust)]),
    "PoleRegion": (lambda **kw: fs.PoleRegion(**{"re_max": -0.5, **kw}), list(fs.PoleRegion.KEYS)),
}


@pytest.mark.parametrize("kind", CONFIGURATIONS)
@SETTINGS
@given(data=st.data())
def test_a_configuration_checks_each_field_when_made(kind, data):
    """Any value of any one field: the dataclass is made, or refused naming that field."""
    make, fields = CONFIGURATIONS[kind]
    name = data.draw(st.sampled_from(fields))
    value = data.draw(anything)
    try:
        make(**{name: value})
    except FlightSmcError as exc:
        assert "\n" not in str(exc) and name.removesuffix("_s").removesuffix("_deg") in str(exc), str(exc)
