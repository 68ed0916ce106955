"""Physical nonsense is refused before any work, in the dataclasses the CLI and the library share: a flight
configuration outside its stated ranges, a CG moved off the aircraft, commands that fight each other (and, typed
on ``fly``, one that never fires), numbers Python's ``float`` reads but nobody means (``1_0``), a name given
twice, a design flown on another aircraft or whose aircraft is a path."""

from __future__ import annotations

import math

import pytest

from flightsmc.errors import SimulationError
from flightsmc.flight.closed_loop import Command, FlightConfig
from flightsmc.safe_io import strict_float
from flightsmc.scenario import parse_assignments

REFUSED = {
    "a billion-second flight": ({"duration_s": 1e9}, "duration_s"),
    "a law that never runs": ({"duration_s": 5.0, "controller_hz": 0.1}, "runs the law not once"),
    "an effectiveness of 1e9": ({"actuator_gain": {"elevator": 1e9}}, "actuator_gain['elevator']"),
    "a negative effectiveness": ({"actuator_gain": {"elevator": -0.5}}, "actuator_gain['elevator']"),
    "a lag of 1e9 s": ({"actuator_tau_s": {"elevator": 1e9}}, "actuator_tau_s['elevator']"),
    "a NaN lag": ({"actuator_tau_s": {"elevator": math.nan}}, "actuator_tau_s['elevator']"),
    "a negative lag": ({"actuator_tau_s": {"elevator": -0.1}}, "actuator_tau_s['elevator']"),
    "a NaN mass change": ({"mass_delta_lbs": math.nan}, "mass_delta_lbs"),
    "a NaN property": ({"properties": {"inertia/weight-lbs": math.nan}}, "properties['inertia/weight-lbs']"),
    "negative sensor noise": ({"sensor_noise": {"theta": -1e-3}}, "sensor_noise['theta']"),
    "no bank left": ({"bank_limit_deg": 0.0}, "bank_limit_deg"),
    "an empty pitch range": ({"pitch_limits_deg": (10.0, -10.0)}, "pitch_limits_deg"),
    "two commands on one output": ({"commands": (Command("theta", amplitude=0.1), Command("theta", amplitude=-0.1))},
                                   "more than one command on ['theta']"),
}


@pytest.mark.parametrize("case", REFUSED)
def test_a_flight_configuration_outside_its_ranges_is_refused(case):
    fields, message = REFUSED[case]
    with pytest.raises(SimulationError, match=message.replace("[", r"\[").replace("]", r"\]").replace("(", r"\(")):
        FlightConfig(**fields)


def test_the_ranges_hold_what_flights_use():
    FlightConfig(duration_s=60.0, controller_hz=60.0, actuator_gain={"elevator": 0.0, "throttle": 1.5},
                 actuator_tau_s={"elevator": 0.05}, commands=(Command("theta", "doublet", 0.05, start_s=2.0),
                                                               Command("V", amplitude=10.0, start_s=15.0)))


@pytest.mark.parametrize("text", ["theta=step:1_0", "theta=step:0.1@", "theta=doublet:0.1@2/", "theta=step: ",
                                  "theta=step:0x10"])
def test_a_command_reads_plain_numbers_only(text):
    with pytest.raises(SimulationError, match="--command"):
        Command.parse(text)


def test_assignments_are_plain_numbers_each_name_once():
    assert parse_assignments("elevator=0.5, throttle=1e-1", "--actuator-gain") == {"elevator": 0.5, "throttle": 0.1}
    with pytest.raises(SimulationError, match="'elevator' is given twice"):
        parse_assignments("elevator=0.5,elevator=2", "--actuator-gain")
    with pytest.raises(SimulationError, match="NAME=NUMBER"):
        parse_assignments("elevator=1_0", "--actuator-gain")
    assert strict_float(" -2.5e3 ") == -2500.0
    for bad in ("1_0", "", "1 0", "0x1", "1e", "--1"):
        with pytest.raises(ValueError):
            strict_float(bad)


@pytest.mark.jsbsim
def test_a_cg_shift_off_the_aircraft_is_refused_in_one_line(tmp_path, capsys):
    """``fly --cg-shift-in 1e9`` flew 'completed, stable, better than nominal'; a shift beyond a quarter of the
    F-16's mean aerodynamic chord (11.32 ft) is refused, and the output folder is not left behind."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.cli import main
    from flightsmc.methods import design

    path = design(f16_longitudinal_att(), "static", flight_tuning=False).save(tmp_path / "design.json")
    out = tmp_path / "fly"
    assert main(["fly", str(path), "--cg-shift-in", "1e9", "--duration", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mean aerodynamic chord" in err and "Traceback" not in err, err
    assert not out.exists()
    assert main(["fly", str(path), "--cg-shift-in", "3", "--duration", "2", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["fly", str(path), "--command", "theta=step:0.05@100", "--duration", "5", "--out",
                 str(tmp_path / "late")]) == 2  # a command typed for the flight that can never fire
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "starts at or after the end of the 5 s flight" in err, err


@pytest.mark.jsbsim
def test_a_design_is_flown_only_on_its_own_aircraft_unless_asked():
    """The F-16's longitudinal_att design trimmed onto the c172x (whose channel has the same signal names) was flown
    there: only names and shapes were checked."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.flight.closed_loop import fly
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    d = design(f16_longitudinal_att(), "static", flight_tuning=False)
    c172 = trim("c172x", "vc_kts=100,alt_ft=3000")
    with pytest.raises(SimulationError, match="made for aircraft 'f16', not 'c172x'"):
        fly(d, c172, FlightConfig(duration_s=1.0))
    run = fly(d, c172, FlightConfig(duration_s=1.0, plant_mismatch=True))
    assert run.t.size > 0


def test_a_design_files_aircraft_is_a_name_never_a_path(tmp_path, capsys):
    import json

    from reference_systems import f16_longitudinal_att

    from flightsmc.cli import main
    from flightsmc.methods import design

    path = design(f16_longitudinal_att(), "static", flight_tuning=False).save(tmp_path / "design.json")
    d = json.loads(path.read_text())
    d["triple"]["operating_point"]["aircraft"] = "/etc/passwd"
    path.write_text(json.dumps(d))
    assert main(["fly", str(path), "--duration", "1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must be a plain name" in err and "/etc/passwd" in err, err
    assert not (tmp_path / "out").exists()


def test_a_design_is_asked_of_a_triple_of_bounded_size():
    """A 300-state triple ran ``design --method auto`` silently for 4 minutes and then asked for 58 GiB; a path
    where a triple belongs ended in ``'str' object has no attribute 'A'``."""
    import numpy as np

    from flightsmc.errors import DesignError
    from flightsmc.methods import MAX_DESIGN_STATES, design
    from flightsmc.triple import DesignTriple

    n = MAX_DESIGN_STATES + 1
    big = DesignTriple(A=-np.eye(n), B=np.eye(n, 2), C=np.eye(3, n))
    with pytest.raises(DesignError, match=f"the triple has {n} states"):
        design(big)
    with pytest.raises(DesignError, match="triple: expected DesignTriple"):
        design("t.json")


@pytest.mark.jsbsim
def test_a_design_is_flown_at_a_rate_where_its_sampled_loop_holds(tmp_path, capsys):
    """A design verified at one rate was flown at any other without a word. The F-16 static design verified at
    60 Hz has a sampled spectral radius of about 1.66 held over 0.1 s (measured; > 1: unstable): ``fly
    --controller-hz 10`` is refused in one line before any output, ``--plant-mismatch ok`` flies it for a study,
    and a rate where the loop still meets its requirement (30 Hz: radius 0.98) flies as asked."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.cli import main
    from flightsmc.methods import design
    from flightsmc.sampled import check_design

    d = design(f16_longitudinal_att(), "static", flight_tuning=False)
    assert d.info["sampled"]["hz"] == 60.0 and not check_design(d, 10.0)["ok"] and check_design(d, 30.0)["ok"]
    path = d.save(tmp_path / "design.json")
    out = tmp_path / "fly10"
    assert main(["fly", str(path), "--controller-hz", "10", "--duration", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "verified at 60 Hz; flown at 10 Hz" in err, err
    assert not out.exists()
    assert main(["fly", str(path), "--controller-hz", "10", "--plant-mismatch", "ok", "--duration", "1",
                 "--out", str(out)]) == 0
    assert main(["fly", str(path), "--controller-hz", "30", "--duration", "1", "--out", str(tmp_path / "f30")]) == 0
    assert "at 30 Hz" in capsys.readouterr().out


@pytest.mark.parametrize(("fields", "message"), [
    ({"seed": -1}, "seed must be an integer"), ({"seed": 2**31}, "seed must be an integer"),
    ({"seed": 1.5}, "seed must be an integer"), ({"severity": 9}, "severity must be an integer 0..7"),
    ({"windspeed_20ft_fps": 1e6}, "windspeed_20ft_fps"), ({"kind": "gale"}, "kind must be one of")])
def test_turbulence_is_checked_when_made(fields, message):
    from flightsmc.flight.closed_loop import Turbulence

    with pytest.raises(SimulationError, match=message):
        Turbulence(**fields)


def test_odd_design_options_are_refused_naming_them():
    """``--integral ,`` meant none, ``--output-scale theta=0`` wrote a design its own tuning calls infeasible, an
    unknown name in ``--output-scale`` was ignored."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.errors import DesignError
    from flightsmc.flight_tuning import FlightObjective
    from flightsmc.integral import parse_outputs

    with pytest.raises(DesignError, match="an empty output name"):
        parse_outputs(",")
    with pytest.raises(DesignError, match="an empty output name"):
        parse_outputs("theta,,V")
    assert parse_outputs(" theta , V ") == ("theta", "V") and parse_outputs("") == ()
    with pytest.raises(DesignError, match="output_scale of 'theta' must be a finite acceptable RMS > 0"):
        FlightObjective(output_scale={"theta": 0.0})
    from flightsmc.methods import design

    with pytest.raises(DesignError, match=r"output_scale: \['thetta'\] are not outputs"):
        design(f16_longitudinal_att(), "static", output_scale={"thetta": 0.01})


def test_an_exported_law_stays_out_of_jsbsims_own_properties():
    from flightsmc.flight.jsbsim_export import JSBSIM_NAMESPACES

    assert {"fcs", "velocities", "attitude", "propulsion"} <= JSBSIM_NAMESPACES


def test_a_design_whose_tuning_predicts_more_than_the_acceptable_rms_says_so():
    """The c172x longitudinal scenario's tuning predicted theta RMS 0.0196 rad against its acceptable 0.0125 and
    said nothing; the shortfall is a line of the design report and of every summary."""
    from flightsmc.margins import rms_shortfalls

    info = {"flight_tuning": {"predicted": {
        "turbulence": "light", "rms": {"outputs": {"q": 0.0123, "V": 3.98, "theta": 0.0196}},
        "scales": {"outputs": {"q": 0.0125, "V": 4.5, "theta": 0.0125}}}}}
    assert rms_shortfalls(info) == ["theta: predicted RMS 0.0196 in light turbulence > acceptable 0.0125"]
    assert rms_shortfalls({}) == []
    no_bound = {"flight_tuning": {"predicted": {"rms": {"outputs": {"x_i": 9.0}}, "scales": {"outputs": {}}}}}
    assert rms_shortfalls(no_bound) == []  # an integral the tuning does not score
