"""`flightsmc fly`, the flight configuration parsers, the limit bookkeeping and the summary row fields."""

import json
from dataclasses import replace

import numpy as np
import pytest

from flightsmc.cli import main
from flightsmc.errors import SimulationError
from flightsmc.flight.closed_loop import Command, FlightConfig, Turbulence, fly
from flightsmc.flight.limits import LimitLog, classify_limits
from flightsmc.scenario import parse_assignments


def test_command_parse_step_and_doublet():
    c = Command.parse("q=doublet:0.05@2/3")
    assert (c.output, c.kind, c.amplitude, c.start_s, c.width_s) == ("q", "doublet", 0.05, 2.0, 3.0)
    t = np.array([1.9, 2.0, 4.9, 5.0, 7.9, 8.0])
    np.testing.assert_array_equal(c.values(t), [0, 0.05, 0.05, -0.05, -0.05, 0])
    s = Command.parse("V=step:10@15")
    assert (s.output, s.kind, s.amplitude, s.start_s) == ("V", "step", 10.0, 15.0)
    assert Command.parse("V=step:-3").start_s == 1.0  # START defaults to 1 s, WIDTH to 2 s
    assert Command.parse("p=doublet:0.1").width_s == 2.0


@pytest.mark.parametrize("text, match", [
    ("q", "expected OUT=step"), ("q=ramp:1", "kind must be 'step' or 'doublet'"),
    ("q=step:abc", "must be numbers"), ("q=step:1@2/3", "only a doublet has a /WIDTH"),
    ("q=step:inf", "finite"), ("q=doublet:1@2/0", "width_s must be a finite number > 0")])
def test_command_parse_refuses_with_one_line(text, match):
    with pytest.raises(SimulationError, match=match):
        Command.parse(text)


def test_a_lone_attitude_command_is_padded_with_an_output_the_model_can_hold():
    """(q, V, θ) with a θ doublet alone: the ideal model tracks (θ, V). Padding with q, the first other output,
    asked for a steady pitch rate under a held attitude (a singular steady-state gain, which `flightsmc fly`
    used to refuse); a q command alone keeps (q, V), and without commands the first outputs are kept."""
    from pathlib import Path

    from flightsmc.flight.closed_loop import tracked_outputs
    from flightsmc.triple import load_triple

    triple = load_triple(Path(__file__).parent / "data" / "f16_longitudinal_att_M030_5000_cli.json")
    assert triple.outputs == ("q", "V", "theta")
    on = lambda *texts: FlightConfig(commands=tuple(Command.parse(t) for t in texts))  # noqa: E731
    assert tracked_outputs(triple, on("theta=doublet:0.05@2/3")) == ("theta", "V")
    assert tracked_outputs(triple, on("q=doublet:0.05@2/3")) == ("q", "V")
    assert tracked_outputs(triple, on()) == ("q", "V")
    assert tracked_outputs(triple, replace(on("theta=doublet:0.05@2/3"), tracked=("theta", "q"))) == ("theta", "q")


def test_turbulence_presets():
    assert Turbulence.preset("none") is None
    light = Turbulence.preset("light", seed=4)
    assert (light.severity, light.windspeed_20ft_fps, light.seed) == (3, 15.0, 4)
    assert (Turbulence.preset("moderate").severity, Turbulence.preset("severe").windspeed_20ft_fps) == (4, 45.0)
    with pytest.raises(SimulationError, match="one of none, light, moderate, severe"):
        Turbulence.preset("heavy")


def test_parse_assignments():
    assert parse_assignments("elevator=0.8, throttle=0.6", "--actuator-gain") == {"elevator": 0.8, "throttle": 0.6}
    assert parse_assignments(None, "--x") == {}
    for bad in ("elevator", "elevator=x", "=1", "elevator=nan"):
        with pytest.raises(SimulationError, match="--actuator-gain: expected NAME=NUMBER"):
            parse_assignments(bad, "--actuator-gain")


def test_limit_classification_tells_position_from_rate():
    lo, hi = np.array([-1.0]), np.array([1.0])
    demand = np.array([[0.5], [1.5], [1.5], [0.2], [0.0]])
    cmd = np.array([[0.5], [0.8], [1.0], [0.6], [0.0]])  # step 1: slewing toward the stop; 3: rate-limited down
    pos, rate = classify_limits(demand, cmd, lo, hi)
    np.testing.assert_array_equal(pos[:, 0], [False, True, True, False, False])
    np.testing.assert_array_equal(rate[:, 0], [False, True, False, True, False])
    log = LimitLog(t=np.arange(5) * 0.1, position=pos, rate=rate, demand=demand, inputs=("elevator",), lo=lo,
                   hi=hi, rate_per_s=np.array([4.0]))
    fr = log.fractions()["elevator"]
    assert fr == {"position_limited_fraction": 0.4, "rate_limited_fraction": 0.4}
    assert log.saturation_fraction() == pytest.approx(0.6)
    texts = [e[2] for e in log.events()]
    assert any("position limit" in t and "[-1, +1]" in t for t in texts)
    assert any("rate-limited at 4/s" in t for t in texts)
    assert log.intervals(0.5) == (("elevator", 0.1, 0.4),)


@pytest.mark.jsbsim
def test_actuator_gain_scales_the_applied_deviation(f16_long_design):
    tp, design = f16_long_design
    from flightsmc.flight.fdm import trimmed_session

    s = trimmed_session(tp)
    cfg = FlightConfig(duration_s=3.0, controller_hz=60.0, commands=(Command("theta", "step", 0.05, start_s=0.5),),
                       tracked=("theta", "V"), actuator_gain={"elevator": 0.5})
    run = fly(design, tp, cfg, session=s)
    u0 = tp.inputs["elevator"]
    # The last command written to JSBSim is the one of the step before the final sample: JSBSim holds
    # u0 + 0.5 (cmd - u0), the applied deviation halved.
    i = list(run.inputs).index("elevator")
    assert abs(run.u[-2, i]) > 1e-3
    assert s.get("fcs/elevator-cmd-norm") == pytest.approx(u0 + 0.5 * run.u[-2, i], abs=1e-12)
    with pytest.raises(SimulationError, match="actuator_gain: elevator=0.0"):
        fly(design, tp, FlightConfig(duration_s=1.0, actuator_gain={"elevator": 0.0}))
    with pytest.raises(SimulationError, match=r"actuator_gain: \['aileron'\] are not signals"):
        fly(design, tp, FlightConfig(duration_s=1.0, actuator_gain={"aileron": 0.9}))


@pytest.fixture(scope="module")
def f16_long_design():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    return tp, design(linearise(tp, "longitudinal_att"), "static", region="re_max=-1,abs_max=10", delta=0.3)


@pytest.mark.jsbsim
def test_fly_command_writes_rows_with_every_field(f16_long_design, tmp_path, capsys):
    _, design = f16_long_design
    path = design.save(tmp_path / "d.json")
    out = tmp_path / "fly"
    rc = main(["fly", str(path), "--point", "mach=0.30,alt_ft=5000", "--point", "mach=0.45,alt_ft=10000",
               "--duration", "12", "--command", "theta=doublet:0.05@2/2", "--command", "V=step:5@6",
               "--turbulence", "light", "--seed", "2", "--actuator-gain", "elevator=0.9", "--cg-shift-in", "1",
               "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [r["flight_point"] for r in summary["runs"]] == ["mach=0.3,alt_ft=5000", "mach=0.45,alt_ft=10000"]
    # What the design misses of its requirements travels with its flights (the design file's own table).
    rows = design.info["requirements"]
    assert summary["unmet_requirements"] == [r["text"] for r in rows if r["hard"] and not r["met"]]
    assert summary["predicted_unmet"] == [r["text"] for r in rows if not r["hard"] and not r["met"]]
    for row in summary["runs"]:
        assert row["stable"] and row["end_reason"] == "completed"
        assert set(row["inputs"]) == {"elevator", "throttle"}
        for v in row["inputs"].values():
            assert 0 <= v["position_limited_fraction"] <= 1 and 0 <= v["rate_limited_fraction"] <= 1
            assert v["activity"] >= 0
        assert set(row["steady_state_error"]) == {"q", "V", "theta"}
        peaks = row["flight_peaks"]
        # As flown: alpha and theta near their trim values (a few degrees), n_z near 1 g.
        assert 0.5 < peaks["nz_g"] < 3 and 0 < peaks["alpha_deg"] < 20 and peaks["theta_deg"] < 30
        assert (out / row["rrd"].split("/")[-1]).exists()
    metrics = json.loads((out / "mach0p3_alt_ft5000.metrics.json").read_text())
    assert metrics["flight_point"] == "mach=0.3,alt_ft=5000" and metrics["design_point"] == "mach=0.3,alt_ft=5000"


@pytest.mark.jsbsim
def test_a_design_below_its_requirements_says_so_in_its_flights(f16_long_design, tmp_path):
    """A design written with --accept-unmet (here: its gain margins set below 6 dB) carries the shortfall into
    fly's summary.json and each recording's ``run`` property."""
    from rrd_reader import read_properties

    from flightsmc.margins import requirement_table
    from flightsmc.requirements import design_unmet

    _, design = f16_long_design
    dm = design.robustness["disk_margin"]
    low = {"loop_at_a_time": {k: {**v, "gain_db": 3.0} for k, v in dm["loop_at_a_time"].items()},
           "simultaneous": {**dm["simultaneous"], "gain_db": 2.5}}
    robustness = {**design.robustness, "disk_margin": low}
    rows = [{**r, "hard": True} for r in requirement_table(robustness)]  # the table as the weak loop would give
    weak = replace(design, robustness=robustness, info={**design.info, "requirements": rows})
    missed = design_unmet(weak)
    assert missed[0] == "elevator: gain margin 3 dB < 6 dB" and len(missed) == 3
    out = tmp_path / "fly"
    assert main(["fly", str(weak.save(tmp_path / "d.json")), "--duration", "2", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["unmet_requirements"] == missed
    assert read_properties(summary["runs"][0]["rrd"])["run"]["unmet_requirements"] == "; ".join(missed)


@pytest.mark.parametrize("args, match", [
    (["--duration", "nan"], "--duration: expected a finite number > 0"),
    (["--controller-hz", "0"], "--controller-hz: expected a finite number > 0"),
    (["--command", "q=wiggle:1"], "kind must be"),
    (["--actuator-lag", "elevator=-1"], "time constants must be >= 0"),
])
def test_fly_bad_options_exit_2_with_one_line(tmp_path, capsys, args, match):
    rc = main(["fly", str(tmp_path / "missing.json"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and match in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert err.startswith("flightsmc fly: error:")  # --command must not clobber the sub-command's name


def test_fly_refuses_a_design_without_an_aircraft(tmp_path, capsys):
    from reference_systems import thesis_triple

    from flightsmc.methods import design

    path = design(thesis_triple("thesis-4.9.2"), "static").save(tmp_path / "d.json")
    rc = main(["fly", str(path)])
    err = capsys.readouterr().err
    assert rc == 2 and "not linearised from a catalogue aircraft" in err


def test_complementary_airspeed_follows_the_air_data_slowly_and_the_inertial_speed_fast():
    from flightsmc.flight.closed_loop import ComplementaryAirspeed

    T, w = 1 / 60, 0.2
    f = ComplementaryAirspeed(index=0, crossover=w, T=T)
    t = np.arange(0, 200, T)
    inertial = 300.0 + 2.0 * np.sin(0.5 * t)  # the aircraft's own speed
    gust = 6.0 * np.sin(3.0 * t) + 1.5  # a fast gust on a steady 1.5 ft/s headwind
    est = np.array([f.update(v + g, v) for v, g in zip(inertial, gust, strict=True)])
    late = t > 50
    # The fast gust is attenuated by about ω_c/ω = 0.07 (first-order low-pass of the difference) ...
    assert np.std((est - inertial - 1.5)[late]) < 0.1 * np.std(gust[late])
    # ... the steady wind passes (V̂ is the air-relative speed at low frequency) ...
    assert np.mean((est - inertial)[late]) == pytest.approx(1.5, abs=0.05)
    # ... and with no gust the filter is the identity.
    g = ComplementaryAirspeed(index=0, crossover=w, T=T)
    assert all(g.update(v, v) == pytest.approx(v, abs=1e-12) for v in inertial[:100])


@pytest.mark.jsbsim
def test_complementary_filter_stops_the_throttle_chasing_gusts(f16_long_design):
    tp, design = f16_long_design
    base = FlightConfig(duration_s=30.0, controller_hz=60.0, turbulence=Turbulence.preset("light", seed=2))
    plain = fly(design, tp, base)
    filtered = fly(design, tp, replace(base, complementary={"V": 0.1}))
    assert plain.stable and filtered.stable
    act = {k: r.metrics["inputs"]["throttle"]["activity"] for k, r in (("plain", plain), ("cf", filtered))}
    assert act["cf"] < 0.5 * act["plain"], act
    with pytest.raises(SimulationError, match="reads 'velocities/q-rad_sec'"):
        fly(design, tp, replace(base, duration_s=1.0, complementary={"q": 0.1}))


def test_limit_events_merge_flickers():
    # A rate limit that lets go for one 1/60 s step and clips again is one stretch, not two events; after 1 s free
    # it is a new one.
    T = 1 / 60
    flags = np.zeros((300, 1), dtype=bool)
    flags[10:20], flags[21:30], flags[90:100] = True, True, True
    log = LimitLog(t=np.arange(300) * T, position=np.zeros_like(flags), rate=flags, demand=np.zeros((300, 1)),
                   inputs=("throttle",), lo=np.array([-0.2]), hi=np.array([0.8]), rate_per_s=np.array([1.0]))
    assert [round(e[0], 3) for e in log.events()] == [round(10 * T, 3), round(90 * T, 3)]
    assert len(log.events(merge_s=0.0)) == 3
    # Each episode says how long it lasted and how many steps it held: steps 10-29 (19 held), then 90-99 (10).
    texts = [e[2] for e in log.events()]
    assert f"rate-limited at 1/s for {20 * T:.3g} s (19 step(s))" in texts[0], texts
    assert f"for {10 * T:.3g} s (10 step(s))" in texts[1], texts
