"""Backlash compensation (flightsmc.flight.backlash): the inverse against the hysteresis model it inverts,
against JSBSim's own actuator, and in flight on the c172x, whose elevator has a 0.05 rad hysteresis."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flightsmc.errors import SimulationError
from flightsmc.flight.aircraft import load_aircraft
from flightsmc.flight.backlash import BacklashInverse, backlash_output

WIDTH = 0.1246  # the c172x elevator's, in command units (aircraft/c172x.toml)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.5, 0.5), st.lists(st.floats(-0.9, 0.9, allow_subnormal=False), min_size=1, max_size=60),
       st.floats(0.0, 0.3))
def test_the_inverse_puts_the_surface_where_it_is_asked(start, desired, width):
    """Through the hysteresis of FGActuator (the module's model), from a trim where surface and command
    agree, the surface is at every desired position, exactly, reversals and holds included."""
    inverse, y = BacklashInverse(width, start), start
    for d in desired:
        y = backlash_output(inverse.command(d), y, width)
        assert y == pytest.approx(d, abs=1e-12)


def test_without_the_inverse_small_reversals_move_nothing():
    y = 0.0
    for d in 0.4 * WIDTH * np.sin(np.linspace(0, 6 * np.pi, 200)):
        y = backlash_output(d, y, WIDTH)
        assert y == 0.0  # the command never leaves the band of ±w/2 about the surface


def test_a_negative_width_is_a_clear_error():
    with pytest.raises(SimulationError, match="backlash width must be a finite number >= 0"):
        BacklashInverse(-0.1, 0.0)


@pytest.mark.jsbsim
def test_c172x_elevator_follows_a_small_sine_only_through_the_inverse():
    """JSBSim's c172x elevator actuator (lag 60 rad/s, hysteresis 0.05 rad): a 0.03 sine of the normalised
    command, a quarter of the backlash, moves the surface by less than 5 % of its amplitude as written, and
    through the inverse by 90-110 % of it (0.03 x 23 deg/unit = 0.012 rad), within 0.002 rad of where it
    is asked once the first reversal is past."""
    from flightsmc.flight.fdm import trimmed_session
    from flightsmc.flight.trim import trim

    tp = trim("c172x", "vc_kts=100,alt_ft=3000")
    spec = load_aircraft("c172x").inputs["elevator"]
    u0 = tp.inputs["elevator"]
    t = np.arange(0, 4.0, tp.dt_s)
    desired = u0 + 0.03 * np.sin(2 * np.pi * 0.5 * t)
    surface = {}
    for label, compensate in (("raw", False), ("inverse", True)):
        s = trimmed_session(tp)
        node = s.node(spec.property)
        inverse = BacklashInverse(spec.backlash, u0)
        y0 = s.get("fcs/elevator-pos-rad")
        out = []
        for d in desired:
            node.set_double_value(inverse.command(d) if compensate else d)
            s.fdm.run()
            out.append(s.get("fcs/elevator-pos-rad") - y0)
        surface[label] = np.array(out)
    asked = (desired - u0) * 23 * np.pi / 180
    amplitude = 0.03 * 23 * np.pi / 180
    assert np.ptp(surface["raw"]) < 0.05 * 2 * amplitude
    assert 0.9 * 2 * amplitude <= np.ptp(surface["inverse"]) <= 1.1 * 2 * amplitude
    late = t > 1.5
    assert np.max(np.abs(surface["inverse"][late] - asked[late])) < 0.002


@pytest.fixture(scope="module")
def c172x():
    """The c172x_longitudinal scenario's spec, design-point trim and design."""
    from flightsmc.catalogue import load_scenario
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for

    spec = load_scenario("c172x_longitudinal").SPEC
    tp = trim(spec.aircraft, spec.design_point)
    smc = design_for(linearise(tp, spec.channel), method=spec.method,
                     options={"controller_hz": spec.controller_hz, **spec.options()})
    return spec, tp, smc


@pytest.mark.jsbsim
@pytest.mark.slow
def test_c172x_longitudinal_tracks_pitch_attitude_through_the_backlash(c172x):
    """The c172x_longitudinal scenario's design and commands in calm air at 100 KCAS, 30 s: with the
    inverse the pitch-attitude tracking RMS is below 0.005 rad (measured 0.0036); as written, the
    elevator's hysteresis leaves the attitude hunting at three times that or more (measured 0.025)."""
    from dataclasses import replace

    from flightsmc.flight.closed_loop import FlightConfig, fly

    spec, tp, smc = c172x
    cfg = FlightConfig(duration_s=30.0, controller_hz=spec.controller_hz, commands=spec.commands, tracked=spec.tracked)
    rms = {on: fly(smc, tp, replace(cfg, backlash_compensation=on)).metrics["tracking"]["theta"]["rms"]
           for on in (True, False)}
    assert rms[True] < 0.005, rms
    assert rms[False] > 3 * rms[True], rms


@pytest.mark.jsbsim
@pytest.mark.slow
def test_the_exported_system_refuses_a_backlash_it_does_not_compensate(c172x):
    from flightsmc.flight.closed_loop import FlightConfig
    from flightsmc.flight.jsbsim_runner import fly_jsbsim_xml

    _, tp, smc = c172x
    with pytest.raises(SimulationError, match=r"does not compensate the backlash of \['elevator'\] "
                                              r"\(aircraft 'c172x'\); fly with the Python controller"):
        fly_jsbsim_xml(smc, tp, FlightConfig(duration_s=1.0))
    run = fly_jsbsim_xml(smc, tp, FlightConfig(duration_s=1.0, backlash_compensation=False))
    assert run.stable


@pytest.mark.jsbsim
@pytest.mark.slow
def test_fly_cli_takes_the_compensation_off(c172x, tmp_path, capsys):
    """``flightsmc fly --no-backlash-compensation`` flies the backlash as it is: in calm air with the
    scenario's commands the pitch-attitude error is then several times larger (as the flight test above)."""
    import json

    from flightsmc.cli import main as cli_main

    spec, _, smc = c172x
    smc.save(tmp_path / "design.json")
    rms = {}
    for flag in ([], ["--no-backlash-compensation"]):
        out = tmp_path / ("off" if flag else "on")
        argv = ["fly", str(tmp_path / "design.json"), "--duration", "20", "--command", "theta=doublet:0.04@2/3",
                "--command", "V=step:5@15",
                "--out", str(out), *flag]
        assert cli_main(argv) == 0
        rms[bool(flag)] = json.loads((out / "summary.json").read_text())["runs"][0]["tracking_rms"]["theta"]
    assert rms[True] > 3 * rms[False], rms
