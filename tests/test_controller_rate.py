"""One controller rate: every runner and the export fly a design at the rate it was designed and checked at
(``info["sampled"]["hz"]``, :attr:`SMCDesign.controller_hz`) unless told otherwise, and a rate that is not a
whole number of JSBSim frames is refused naming the nearest rates that are. A design checked at 60 Hz and flown
with ``FlightConfig()`` on the F-16 ran at 120 Hz (100 Hz asked, the frame ratio 1.2 rounded to 1)."""

from __future__ import annotations

import pytest

from flightsmc.errors import SimulationError
from flightsmc.safe_io import controller_frames

DT = 1.0 / 120.0  # every catalogue aircraft's frame


def test_a_rate_that_is_not_whole_frames_is_refused_naming_the_nearest_that_are():
    with pytest.raises(SimulationError, match=r"100 Hz is not a whole number of JSBSim frames .*120 Hz or 60 Hz"):
        controller_frames(100.0, DT, SimulationError)
    with pytest.raises(SimulationError, match=r"50 Hz .*: the nearest rates that are: 60 Hz or 40 Hz"):
        controller_frames(50.0, DT, SimulationError)
    assert [controller_frames(hz, DT, SimulationError) for hz in (120.0, 60.0, 40.0, 30.0, 5.0)] == [1, 2, 3, 4, 24]
    assert controller_frames(60.0 * (1 + 1e-9), DT, SimulationError) == 2  # a rate read back from JSON


@pytest.fixture(scope="module")
def at_40_hz():
    """The F-16 static design checked at 40 Hz (not the 60 Hz default, so a default cannot pass by chance)."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    d = design(f16_longitudinal_att(), "static", flight_tuning=False, controller_hz=40.0)
    return d, trim("f16", d.triple.operating_point["flight_point"])


@pytest.mark.jsbsim
def test_every_runner_flies_a_design_at_its_own_rate(at_40_hz, tmp_path, capsys):
    from flightsmc.cli import main
    from flightsmc.flight.closed_loop import FlightConfig, fly
    from flightsmc.flight.jsbsim_export import system_xml
    from flightsmc.flight.jsbsim_runner import fly_jsbsim_xml

    d, tp = at_40_hz
    assert d.controller_hz == 40.0
    assert fly(d, tp, FlightConfig(duration_s=1.0)).metrics["controller_hz"] == pytest.approx(40.0)
    assert fly_jsbsim_xml(d, tp, FlightConfig(duration_s=1.0)).metrics["controller_hz"] == pytest.approx(40.0)
    assert system_xml(d, "f16", "longitudinal_att").frames == 3
    path = d.save(tmp_path / "d.json")
    assert main(["fly", str(path), "--duration", "1", "--out", str(tmp_path / "fly")]) == 0
    assert "python at 40 Hz" in capsys.readouterr().out
    assert main(["export-jsbsim", str(path), "-o", str(tmp_path / "xml")]) == 0  # aircraft, channel, rate: the design's
    assert "every 3 frame(s) (40 Hz)" in capsys.readouterr().out
    assert (tmp_path / "xml" / "flightsmc_longitudinal_att.xml").is_file()


@pytest.mark.jsbsim
def test_a_rate_off_the_frames_is_refused_before_any_output(at_40_hz, tmp_path, capsys):
    from flightsmc.cli import main

    d, _ = at_40_hz
    path = d.save(tmp_path / "d.json")
    out = tmp_path / "fly"
    assert main(["fly", str(path), "--controller-hz", "100", "--duration", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a whole number of JSBSim frames" in err and "120 Hz or 60 Hz" in err, err
    assert not out.exists()


@pytest.mark.jsbsim
def test_the_export_follows_the_reference_the_python_runner_builds(at_40_hz):
    """The exported ideal model was lqr_ideal_model alone, without the command lag the Python runner puts in front
    of it: one function (default_ideal_model) now builds both, so the system carries the lagged model's states."""
    from flightsmc.flight.aircraft import load_aircraft
    from flightsmc.flight.closed_loop import Command, FlightConfig, default_ideal_model
    from flightsmc.flight.jsbsim_export import system_xml

    d, _ = at_40_hz
    tracked = ("theta", "V")
    model = default_ideal_model(d.plant, FlightConfig(commands=tuple(Command(o) for o in tracked), tracked=tracked),
                                load_aircraft("f16"), tracked)
    system = system_xml(d, "f16", "longitudinal_att", tracked=tracked)
    assert len(system.props["xm"]) == model.A_m.shape[0] > d.plant.n  # the lag adds a state per tracked output
    assert system.props["ref"] == ["flightsmc/longitudinal_att/ref/theta", "flightsmc/longitudinal_att/ref/V"]
