"""Aircraft catalogue validation and flight-point parsing (no JSBSim run)."""

from __future__ import annotations

from pathlib import Path

import pytest

from flightsmc.errors import AircraftError, FlightPointError
from flightsmc.flight.aircraft import CATALOGUE_DIR, catalogue, load_aircraft
from flightsmc.flight.flightpoint import FlightPoint, parse_flight_point, parse_grid


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "plane.toml"
    path.write_text(text)
    return path


MINIMAL = """
[aircraft]
name = "plane"
model = "f16"

[inputs.elevator]
property = "fcs/elevator-cmd-norm"
unit = "norm"
min = -1.0
max = 1.0
rate_limit = 5.0

[outputs.q]
property = "velocities/q-rad_sec"
unit = "rad/s"

[channels.pitch]
states = ["q", "theta"]
inputs = ["elevator"]
outputs = ["q"]

[flight_points]
default = ["mach=0.4,alt_ft=10000"]
"""


def test_catalogue_has_the_required_aircraft():
    assert {"f16", "737", "c172x", "ah1s"} <= set(catalogue())
    for name in ("f16", "737", "c172x", "ah1s"):
        ac = load_aircraft(name)
        assert ac.path == CATALOGUE_DIR / f"{name}.toml"
        assert ac.flight_points


def test_f16_channels_follow_the_thesis():
    ac = load_aircraft("f16")
    lon, lat = ac.channel("longitudinal"), ac.channel("lateral")
    assert (lon.inputs, lon.outputs) == (("elevator", "throttle"), ("q", "V"))
    assert (lat.inputs, lat.outputs) == (("aileron", "rudder"), ("p", "beta"))
    assert ac.input_properties("longitudinal") == {
        "elevator": "fcs/elevator-cmd-norm", "throttle": "fcs/throttle-cmd-norm"}
    assert ac.output_properties("lateral") == {"p": "velocities/p-rad_sec", "beta": "aero/beta-rad"}
    assert ac.inputs["elevator"].rate_limit > 0 and ac.inputs["throttle"].min == 0.0


def test_ah1s_channel_is_four_by_six():
    ch = load_aircraft("ah1s").channel("full")
    assert ch.inputs == ("collective", "longitudinal", "lateral", "pedal")
    assert ch.outputs == ("hdot", "theta", "phi", "psidot", "p", "q")
    assert len(ch.states) == 8


def test_minimal_file_loads(tmp_path):
    ac = load_aircraft(_write(tmp_path, MINIMAL))
    assert ac.inputs["elevator"].step == pytest.approx(2e-3)  # default 1e-3 of the range
    assert ac.trim.method == "auto" and ac.fcs.in_plant


def test_unknown_key_names_file_and_key(tmp_path):
    path = _write(tmp_path, MINIMAL.replace('unit = "norm"', 'unit = "norm"\nproprety = "x"'))
    with pytest.raises(AircraftError, match=r"plane\.toml: \[inputs\.elevator\]: unknown key 'proprety'"):
        load_aircraft(path)


def test_unknown_top_level_table(tmp_path):
    path = _write(tmp_path, MINIMAL + "\n[extras]\na = 1\n")
    with pytest.raises(AircraftError, match=r"plane\.toml: \[top level\]: unknown key 'extras'"):
        load_aircraft(path)


@pytest.mark.parametrize("old, new, message", [
    ("rate_limit = 5.0", "rate_limit = true",
     "[inputs.elevator]: key 'rate_limit': expected a number, got a boolean"),
    ("rate_limit = 5.0", 'rate_limit = "fast"',
     "[inputs.elevator]: key 'rate_limit': expected a number, got str 'fast'"),
    ("rate_limit = 5.0", "rate_limit = 5.0\ncolour = 1",
     "[inputs.elevator]: unknown key 'colour'; allowed keys are ['backlash', 'description', 'max', 'min', "
     "'mirror', 'property', 'rate_limit', 'step', 'unit']"),
    ('[outputs.q]\nproperty = "velocities/q-rad_sec"\nunit = "rad/s"\n', "", "[top level]: missing table 'outputs'"),
    ('model = "f16"', 'model = "f16"\ndt_s = "fast"', "[aircraft]: key 'dt_s': expected a number, got str 'fast'"),
    ('states = ["q", "theta"]', 'states = ["q", ""]',
     "[channels.pitch]: key 'states': expected a list of non-empty strings, got ['q', '']"),
])
def test_aircraft_messages_are_the_catalogue_readers(tmp_path, old, new, message):
    """The exact messages of the catalogue's reader before it shared flightsmc.tables (pinned: unchanged)."""
    assert old in MINIMAL
    path = _write(tmp_path, MINIMAL.replace(old, new))
    with pytest.raises(AircraftError) as info:
        load_aircraft(path)
    assert str(info.value) == f"{path}: {message}"


@pytest.mark.parametrize("value", ["-0.1", "1.0"])
def test_backlash_must_be_inside_half_the_range(tmp_path, value):
    path = _write(tmp_path, MINIMAL.replace("rate_limit = 5.0", f"rate_limit = 5.0\nbacklash = {value}"))
    with pytest.raises(AircraftError, match=rf"\[inputs\.elevator\]: backlash={value} must be >= 0 and below half "
                                            r"the range 2\.0 \(unit\)"):
        load_aircraft(path)


def test_c172x_elevator_backlash_is_the_models_hysteresis():
    # JSBSim c172x.xml: <hysteresis_width> 0.05 </hysteresis_width> (rad) behind an aerosurface_scale of 23 deg
    # per unit on the positive side (every trim flown has a positive pitch-trim sum).
    assert load_aircraft("c172x").inputs["elevator"].backlash == pytest.approx(0.05 / (23 * 0.01745), rel=1e-3)
    assert load_aircraft("f16").inputs["elevator"].backlash == 0.0


def test_missing_field_names_file_and_key(tmp_path):
    path = _write(tmp_path, MINIMAL.replace("rate_limit = 5.0\n", ""))
    with pytest.raises(AircraftError, match=r"plane\.toml: \[inputs\.elevator\]: missing key 'rate_limit'"):
        load_aircraft(path)


def test_missing_model(tmp_path):
    path = _write(tmp_path, MINIMAL.replace('model = "f16"\n', ""))
    with pytest.raises(AircraftError, match=r"\[aircraft\]: missing key 'model'"):
        load_aircraft(path)


def test_wrong_type_and_bad_limits(tmp_path):
    with pytest.raises(AircraftError, match=r"key 'min': expected a number"):
        load_aircraft(_write(tmp_path, MINIMAL.replace("min = -1.0", 'min = "low"')))
    with pytest.raises(AircraftError, match=r"min=1.0 must be below max=1.0"):
        load_aircraft(_write(tmp_path, MINIMAL.replace("min = -1.0", "min = 1.0")))


def test_channel_names_must_exist(tmp_path):
    path = _write(tmp_path, MINIMAL.replace('outputs = ["q"]', 'outputs = ["nz"]'))
    with pytest.raises(AircraftError, match=r"\[channels\.pitch\]: key 'outputs': unknown name 'nz'"):
        load_aircraft(path)
    path = _write(tmp_path, MINIMAL.replace('states = ["q", "theta"]', 'states = ["u", "alpha"]'))
    with pytest.raises(AircraftError, match="mixes wind-axis"):
        load_aircraft(path)


def test_bad_default_flight_point(tmp_path):
    path = _write(tmp_path, MINIMAL.replace("mach=0.4,alt_ft=10000", "mach=0.4"))
    with pytest.raises(AircraftError, match=r"\[flight_points\]: key 'default'.*missing alt_ft"):
        load_aircraft(path)


def test_unknown_aircraft_and_channel():
    with pytest.raises(AircraftError, match=r"unknown aircraft 'concorde'.*'f16'"):
        load_aircraft("concorde")
    with pytest.raises(AircraftError, match=r"no channel 'vertical'; its channels are"):
        load_aircraft("f16").channel("vertical")


def test_bypass_needs_bypass_properties():
    with pytest.raises(AircraftError, match="defines no \\[fcs\\].bypass"):
        load_aircraft("737").fcs_properties("bypass")
    assert load_aircraft("f16").fcs_properties("bypass") == {"fcs/fbw-override": 1.0}


# -- flight points ---------------------------------------------------------------------------
def test_parse_flight_point():
    fp = parse_flight_point("mach=0.45,alt_ft=10000")
    assert fp == FlightPoint("mach", 0.45, 10000.0)
    assert fp.label == "mach=0.45,alt_ft=10000"
    assert parse_flight_point(fp.label) == fp
    fp = parse_flight_point(" VC_KTS=60 , alt_ft=500, gamma_deg=3")
    assert (fp.speed_key, fp.speed, fp.alt_ft, fp.gamma_deg) == ("vc_kts", 60.0, 500.0, 3.0)
    assert parse_flight_point("vt_fps=0,alt_ft=500").speed == 0.0


@pytest.mark.parametrize("text, message", [
    ("", "empty flight point"),
    ("mach=0.45", "missing alt_ft"),
    ("alt_ft=1000", "exactly one airspeed"),
    ("mach=0.4,vc_kts=200,alt_ft=1000", "exactly one airspeed"),
    ("mach=fast,alt_ft=1000", "mach='fast' is not a number"),
    ("mach=0.4,alt_ft=1000,altitude=3", "unknown key 'altitude'"),
    ("mach=0.4,alt_ft=1000,alt_ft=2", "given twice"),
    ("mach 0.4,alt_ft=1000", "is not key=value"),
    ("mach=-0.4,alt_ft=1000", "outside the accepted range"),
    ("mach=nan,alt_ft=1000", "not a finite number"),
    ("mach=0.4,,alt_ft=1000", "empty item"),
])
def test_flight_point_errors(text, message):
    with pytest.raises(FlightPointError, match=message):
        parse_flight_point(text)


def test_grid_range_and_list():
    pts = parse_grid("mach=0.3:0.6:4,alt_ft=5000:15000:3")
    assert len(pts) == 12
    assert [p.speed for p in pts[:3]] == [0.3, 0.3, 0.3]
    assert [p.alt_ft for p in pts[:3]] == [5000.0, 10000.0, 15000.0]
    assert pts[-1].speed == pytest.approx(0.6)
    pts = parse_grid("vc_kts=60|100,alt_ft=500,gamma_deg=0")
    assert [(p.speed, p.alt_ft) for p in pts] == [(60.0, 500.0), (100.0, 500.0)]
    assert parse_grid(["mach=0.3,alt_ft=1", "mach=0.4,alt_ft=2"])[1].speed == 0.4


@pytest.mark.parametrize("text, message", [
    ("mach=0.3:0.6,alt_ft=1000", "start:stop:count"),
    ("mach=0.3:0.6:x,alt_ft=1000", "whole number"),
    ("mach=0.3:0.6:0,alt_ft=1000", "at least 1"),
    ("mach=0.3|a,alt_ft=1000", "not a number"),
    ("mach=0.3:0.6:2", "missing alt_ft"),
])
def test_grid_errors(text, message):
    with pytest.raises(FlightPointError, match=message):
        parse_grid(text)
