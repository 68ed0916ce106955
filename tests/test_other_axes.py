"""Both axes flown: a longitudinal design left the lateral axis to the airframe, and at M0.75/20000 ft the F-16's
spiral mode rolled it past 90° in light turbulence. The inputs no design flies are held by the product's LQG
regulator on their channel (:mod:`flightsmc.flight.axes`), or flown by the design of that channel given beside;
``free_axes`` leaves them at trim, as before."""

from __future__ import annotations

import pytest

from flightsmc.errors import SimulationError

POINT = "mach=0.75,alt_ft=20000"
pytestmark = pytest.mark.jsbsim


@pytest.fixture(scope="module")
def f16_at_m075():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("f16", POINT)
    longitudinal = design(linearise(tp, "longitudinal_att"))  # the defaults, as a user designs
    lateral = design(linearise(tp, "lateral_full"))
    return tp, longitudinal, lateral


def _light(**fields):
    from flightsmc.flight.closed_loop import FlightConfig, Turbulence

    return FlightConfig(**({"duration_s": 60.0, "turbulence": Turbulence.preset("light", seed=2)} | fields))


def test_a_longitudinal_design_flies_wings_level_with_the_default_hold(f16_at_m075):
    from flightsmc.flight.closed_loop import fly

    tp, longitudinal, _ = f16_at_m075
    free = fly(longitudinal, tp, _light(free_axes=True))
    assert free.end_reason.startswith("departed: bank"), free.end_reason  # the spiral mode, unheld
    held = fly(longitudinal, tp, _light())
    assert held.end_reason == "completed" and held.metrics["flight_peaks"]["phi_deg"] < 10.0  # about 0.3 measured
    other = held.metrics["other_axes"]
    assert other["laws"][0] | {"peak_deviation": None, "limited_fraction": None} == {
        "channel": "lateral_full", "role": "hold", "method": "lqg", "inputs": ["aileron", "rudder"],
        "peak_deviation": None, "limited_fraction": None}
    assert "held by the LQG regulator of channel 'lateral_full'" in other["note"]


def test_the_longitudinal_and_lateral_designs_fly_together(f16_at_m075):
    from flightsmc.flight.closed_loop import fly
    from flightsmc.flight.jsbsim_runner import fly_jsbsim_xml

    tp, longitudinal, lateral = f16_at_m075
    both = fly(longitudinal, tp, _light(), others=[lateral])
    assert both.end_reason == "completed" and both.metrics["flight_peaks"]["phi_deg"] < 10.0  # about 2 measured
    assert [law["role"] for law in both.metrics["other_axes"]["laws"]] == ["design"]
    assert both.metrics["other_axes"]["note"] == "aileron, rudder flown by the static design of channel 'lateral_full'"
    xml = fly_jsbsim_xml(longitudinal, tp, _light(duration_s=10.0), others=[lateral])
    python = fly(longitudinal, tp, _light(duration_s=10.0), others=[lateral])
    assert abs(xml.y - python.y).max() <= 1e-9 * max(1.0, abs(python.y).max())  # one law, two runners


def test_two_designs_on_one_input_are_refused(f16_at_m075):
    from flightsmc.flight.closed_loop import fly

    tp, longitudinal, _ = f16_at_m075
    with pytest.raises(SimulationError, match=r"both command \['elevator', 'throttle'\]"):
        fly(longitudinal, tp, _light(duration_s=1.0), others=[longitudinal])


def test_the_hold_takes_the_channel_that_covers_the_free_inputs_and_measures_most():
    from flightsmc.flight.aircraft import load_aircraft
    from flightsmc.flight.axes import hold_channel

    f16 = load_aircraft("f16")
    assert hold_channel(f16, ["aileron", "rudder"]).name == "lateral_full"
    assert hold_channel(f16, ["aileron"]) is None  # every channel with the aileron also has the rudder


def test_a_scenario_flies_a_design_of_another_channel_beside_its_own(f16_at_m075, tmp_path, capsys):
    """``scenario run NAME --with lateral.json``: the scenario's longitudinal design and the given lateral one fly
    together at every point; a design of another aircraft is refused before any output."""
    import json

    from flightsmc.cli import main

    _, _, lateral = f16_at_m075
    path = lateral.save(tmp_path / "lateral.json")
    out = tmp_path / "both"
    assert main(["scenario", "run", "f16_thesis_longitudinal", "--duration", "5", "--points", "mach=0.30,alt_ft=5000",
                 "--with", str(path), "--out", str(out)]) == 0
    row, = json.loads((out / "summary.json").read_text())["runs"]
    assert row["other_axes"] == "aileron, rudder flown by the static design of channel 'lateral_full'"
    capsys.readouterr()
    data = json.loads(path.read_text())
    data["triple"]["operating_point"]["aircraft"] = "c172x"
    data["triple"]["operating_point"].pop("aircraft_file")
    other = tmp_path / "other.json"
    other.write_text(json.dumps(data))
    assert main(["scenario", "run", "f16_thesis_longitudinal", "--duration", "5", "--with", str(other),
                 "--out", str(tmp_path / "no")]) == 2
    assert "a design of 'c172x', flown beside one of 'f16'" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
