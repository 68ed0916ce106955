"""Closed-loop flight in JSBSim (headless): scenarios, recordings read back, determinism, bad input.

Short runs of the scenarios in scenarios/ with explicit tolerances on the metrics they write.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from rrd_reader import entity_paths, read_properties, read_series, recording_id

from flightsmc.catalogue import load_scenario
from flightsmc.errors import AircraftError, SimulationError, TrimError
from flightsmc.flight.closed_loop import FlightConfig, fly
from flightsmc.flight.linearise import linearise
from flightsmc.flight.trim import trim
from flightsmc.scenario import prepare_output_dir, run_scenario

pytestmark = pytest.mark.jsbsim

b737_lateral = load_scenario("b737_lateral")
c172x_lateral = load_scenario("c172x_lateral")
f16_lateral = load_scenario("f16_lateral")
f16_longitudinal = load_scenario("f16_longitudinal")

# Tracking tolerances of the 20 s regression runs (deviation units: rad, ft/s), light turbulence:
# a few times the RMS measured on this machine, so a broken loop (diverging, or the law's sign
# flipped) fails while turbulence seeds and round-off do not.
TOLERANCES = {
    "f16_longitudinal": {"theta": 0.02, "V": 12.0},
    "f16_lateral": {"phi": 0.08, "beta": 0.03},
    "b737_lateral": {"phi": 0.08, "beta": 0.03},
    "c172x_lateral": {"phi": 0.3, "beta": 0.06},
}

#: The least share of steps with ||s|| inside the boundary layer, where a scenario's design puts delta below the gusts
#: or its doublet takes s out for a while (f16_lateral: 78 % of these 20 s at M0.30, seed 1, on a 2-core AMD EPYC).
MIN_IN_LAYER = {"f16_longitudinal": 0.1, "f16_lateral": 0.7}


@pytest.fixture(scope="module")
def f16_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("f16_long")
    return out, run_scenario(f16_longitudinal.SPEC, out=out, duration_s=20.0, seed=3, quiet=True)


@pytest.mark.parametrize("module", [f16_longitudinal, f16_lateral, b737_lateral, c172x_lateral],
                         ids=lambda m: m.__name__)
@pytest.mark.slow
def test_scenario_short_run_is_stable_and_tracks(module, tmp_path):
    spec = module.SPEC
    summary = run_scenario(spec, out=tmp_path, duration_s=20.0, seed=1, quiet=True)
    assert len(summary["runs"]) == len(spec.flight_points)
    data = json.loads((tmp_path / "summary.json").read_text())
    for row in data["runs"]:
        assert row["stable"] and row["end_reason"] == "completed", row
        assert row["boundary_layer_reached"]
        # ||s|| stays in the boundary layer for most of the run (turbulence pushes it out now and then). The main job's
        # delta = 30 and K_gamma = 0.3 are given below the gust level, so that its observer's injection acts on them
        # at its bound: in the layer on 30-49 % of its 60 s runs and 15-66 % of these 20 s ones (see its docstring).
        assert row["boundary_layer_fraction"] >= MIN_IN_LAYER.get(spec.name, 0.8), row
        for name, tol in TOLERANCES[spec.name].items():
            assert row["tracking_rms"][name] < tol, (row["flight_point"], name, row["tracking_rms"][name])
        assert 0.0 <= row["saturation_fraction"] <= 1.0
        assert Path(row["rrd"]).exists()
        stem = Path(row["rrd"]).with_suffix("").name
        metrics = json.loads((tmp_path / f"{stem}.metrics.json").read_text())
        assert metrics["stable"] and metrics["controller_hz"] == pytest.approx(spec.controller_hz, rel=0.3)


@pytest.mark.slow
def test_recording_matches_metrics(f16_runs):
    """The series read back from the .rrd reproduce the metrics JSON (tracking RMS, ||s|| <= delta).

    The recording holds angles and rates in degrees, the metrics the design's units (rad, rad/s)."""
    out, summary = f16_runs
    row = summary["runs"][0]
    series = read_series(row["rrd"])
    metrics = json.loads((out / (Path(row["rrd"]).with_suffix("").name + ".metrics.json")).read_text())
    recorded_per_design_unit = {"q": 180.0 / np.pi, "V": 1.0, "theta": 180.0 / np.pi}
    for name, k in recorded_per_design_unit.items():
        t, measured = series[f"/outputs/{name}/measured"]
        _, ideal = series[f"/outputs/{name}/ideal"]
        rms = float(np.sqrt(np.mean((measured - ideal) ** 2))) / k
        assert rms == pytest.approx(metrics["tracking"][name]["rms"], rel=1e-9, abs=1e-12)
        _, error = series[f"/outputs/{name}/error"]
        np.testing.assert_allclose(error, ideal - measured, rtol=0, atol=1e-12)
    assert t[-1] == pytest.approx(20.0, abs=0.02)
    _, s_norm = series["/switching/norm"]
    _, delta = series["/switching/delta"]
    first = int(np.argmax(s_norm <= delta[0]))
    assert s_norm[first] <= delta[0] and t[first] == pytest.approx(metrics["reach_time_s"], abs=1e-6)
    for name in ("elevator", "throttle"):
        _, applied = series[f"/inputs/{name}/applied"]
        _, lo = series[f"/inputs/{name}/min"]
        _, hi = series[f"/inputs/{name}/max"]
        assert np.all(applied >= lo[0] - 1e-12) and np.all(applied <= hi[0] + 1e-12)
    assert {"/world/aircraft", "/world/trajectory", "/events", "/flight/alpha_deg"} <= entity_paths(row["rrd"])


@pytest.mark.slow
def test_recording_is_named_and_says_what_was_flown(f16_runs):
    """Name and properties that tell several recordings apart (fly_points passes them). Each says the seed its
    turbulence flew with (the scenario's --seed 3 + the point's index), so that ``flightsmc fly --seed`` repeats it;
    before, every recording said the first point's seed."""
    _, summary = f16_runs
    names = set()
    for i, row in enumerate(summary["runs"]):
        props = read_properties(row["rrd"])
        run = props["run"]
        assert run["scenario"] == "f16_longitudinal" and run["aircraft"] == "f16"
        assert run["channel"] == "longitudinal_att" and run["design_point"] == "mach=0.3,alt_ft=5000"
        method = summary["method"]  # the scenario's design method (whichever the analysis picks)
        assert run["flight_point"] == row["flight_point"] and run["method"] == method
        assert run["seed"] == row["seed"] == 3 + i
        assert props["name"] == f"f16_longitudinal · f16 · {method} · {row['flight_point']}"
        assert props["metrics"]["tracking rms theta [deg]"] == pytest.approx(
            row["tracking_rms"]["theta"] * 180.0 / np.pi, rel=1e-12)
        assert props["metrics"]["stable"] is True
        names.add(props["name"])
        # The id says the method and controller too: an SMC and an LQG run of one point opened together stay
        # two recordings (the viewer merges recordings that share an id).
        assert recording_id(row["rrd"]) == f"f16_longitudinal-{method}-python-{Path(row['rrd']).stem}-seed{3 + i}"
    assert len(names) == len(summary["runs"])


def test_flight_recording_units_against_the_run(f16_design, tmp_path):
    """A flown run written and read back: angles and rates in degrees, V in ft/s, inputs as flown,
    limit markers on the clipped samples, every series name with a unit."""
    from rrd_reader import series_names

    from flightsmc.record import write_recording

    tp, design = f16_design
    spec = f16_longitudinal.SPEC
    run = fly(design, tp, FlightConfig(duration_s=8.0, controller_hz=60.0, commands=spec.commands,
                                       tracked=spec.tracked, turbulence=spec.turbulence))
    path = write_recording(tmp_path / "run.rrd", run.record("f16 · check", {"aircraft": "f16"}))
    series = read_series(path)
    k = {"rad/s": 180.0 / np.pi, "rad": 180.0 / np.pi, "ft/s": 1.0}
    for i, name in enumerate(run.outputs):
        _, measured = series[f"/outputs/{name}/measured"]
        np.testing.assert_allclose(measured, run.y[:, i] * k[run.units[name]], rtol=1e-12, atol=1e-12)
    for i, name in enumerate(run.inputs):
        _, applied = series[f"/inputs/{name}/applied"]
        np.testing.assert_allclose(applied, run.u[:, i], rtol=1e-12, atol=1e-15)
        if run.rate_limited[:, i].any():
            t_marked, _ = series[f"/inputs/{name}/rate_limited"]
            np.testing.assert_allclose(t_marked, run.t[run.rate_limited[:, i]], atol=1e-9)
    assert run.rate_limited.any()
    assert all(name.endswith("]") for name in series_names(path).values())
    assert read_properties(path)["run"] == {"aircraft": "f16", "flight_point": run.flight_point}


@pytest.mark.slow
def test_same_seed_gives_the_same_recording(f16_runs, tmp_path):
    out, summary = f16_runs
    spec = replace(f16_longitudinal.SPEC, flight_points=f16_longitudinal.SPEC.flight_points[:1])
    again = run_scenario(spec, out=tmp_path, duration_s=20.0, seed=3, quiet=True)
    a, b = read_series(summary["runs"][0]["rrd"]), read_series(again["runs"][0]["rrd"])
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key][1], b[key][1], err_msg=key)
    other = run_scenario(spec, out=tmp_path / "other", duration_s=20.0, seed=4, quiet=True)
    c = read_series(other["runs"][0]["rrd"])
    assert not np.array_equal(a["/outputs/V/measured"][1], c["/outputs/V/measured"][1])


@pytest.fixture(scope="module")
def f16_design():
    from flightsmc.scenario import design_for

    spec = f16_longitudinal.SPEC
    tp = trim(spec.aircraft, spec.design_point)
    return tp, design_for(linearise(tp, spec.channel), method="auto", options=spec.design_options)


def test_regulation_from_an_offset(f16_design):
    """No command: from q = 0.05 rad/s off trim the loop returns to trim (thesis-style regulation)."""
    tp, design = f16_design
    run = fly(design, tp, FlightConfig(duration_s=15.0, initial_offset={"q": 0.05}))
    assert run.stable and run.metrics["reach_time_s"] is not None
    assert abs(run.y[-1, 0]) < 1e-3 and abs(run.y[-1, 2]) < 2e-3  # q [rad/s], theta [rad]


def test_a_destabilising_law_ends_the_run_with_a_reason(f16_design):
    """The law's sign flipped: the run must end with a divergence reason, not an exception."""
    tp, design = f16_design
    bad = replace(design, matrices=dict(design.matrices) | {"G_l": -10.0 * design.matrices["G_l"]})
    run = fly(bad, tp, FlightConfig(duration_s=60.0, controller_hz=60.0, initial_offset={"q": 0.05}))
    assert not run.stable and run.end_reason.startswith("diverged")
    assert run.events[-1][1] == "ERROR"


def test_a_rolled_over_longitudinal_flight_is_departed_and_its_peaks_hold_the_last_frame(f16_design):
    """A longitudinal law leaves the lateral axis to the aircraft: started rolling at 1 rad/s, the F-16 banks to 14°
    with α and n_z in range (measured). With a 10° bank limit the run ends where it passes it, as departed (not
    stable), and the bank peak is the frame that ended it, beyond the limit (every recorded step lies inside)."""
    tp, design = f16_design
    run = fly(design, tp, FlightConfig(duration_s=20.0, initial_offset={"p": 1.0}, bank_limit_deg=10.0))
    assert not run.stable and run.end_reason.startswith("departed: bank"), run.end_reason
    assert 10.0 < run.metrics["flight_peaks"]["phi_deg"] < 10.5
    assert run.events[-1][1] == "ERROR" and "departed" in run.events[-1][2]


def test_departure_reasons_name_the_limit_crossed():
    from flightsmc.flight.closed_loop import departure_reason
    from flightsmc.flight.envelope import Envelope

    env = Envelope().with_overrides({"bank_limit_deg": 60.0, "pitch_limits_deg": (-30.0, 45.0),
                                     "speed_limits_fps": (200.0, 1500.0), "altitude_limits_ft": (1000.0, 40000.0)})
    inside = {"nan": False, "alpha": 5.0, "nz": 1.0, "agl": 5000.0, "phi": np.radians(59.0), "theta": np.radians(44.0),
              "p": np.radians(299.0), "q": 0.0, "r": 0.0, "vt": 600.0, "h": 5000.0}
    assert departure_reason(env, **inside) is None
    assert departure_reason(env, **inside | {"phi": np.radians(-61.0)}) == "departed: bank -61.0 deg beyond +-60"
    assert departure_reason(env, **inside | {"theta": np.radians(-31.0)}).startswith("departed: pitch -31.0 deg")
    assert departure_reason(env, **inside | {"alpha": 41.0}).startswith("diverged: alpha 41.0")
    assert departure_reason(env, **inside | {"nan": True}) == "diverged: NaN in the outputs"
    assert departure_reason(env, **inside | {"r": np.radians(-301.0)}) == "departed: yaw rate -301 deg/s beyond +-300"
    assert departure_reason(env, **inside | {"vt": 150.0}) == "departed: airspeed 150 ft/s outside (200.0, 1500.0)"
    assert departure_reason(env, **inside | {"h": 41000.0}).startswith("departed: altitude 41000 ft outside")


def test_the_envelope_is_the_aircrafts_unless_the_flight_says_otherwise(tmp_path):
    """An aircraft file states its own envelope (``[envelope_limits]``); a FlightConfig field overrides it; a bad
    limit is refused in one line naming the key."""
    from flightsmc.errors import AircraftError
    from flightsmc.flight.aircraft import CATALOGUE_DIR, load_aircraft

    text = (CATALOGUE_DIR / "f16.toml").read_text()
    own = tmp_path / "f16.toml"
    own.write_text(text + "\n[envelope_limits]\nbank_limit_deg = 45.0\nspeed_limits_fps = [300.0, 1200.0]\n")
    env = load_aircraft(own).envelope_limits
    assert env.bank_limit_deg == 45.0 and env.speed_limits_fps == (300.0, 1200.0) and env.nz_limits == (-4.0, 9.5)
    assert env.with_overrides({"bank_limit_deg": 30.0, "nz_limits": None}).bank_limit_deg == 30.0
    assert load_aircraft("f16").envelope_limits.bank_limit_deg == 90.0  # the default where the file says nothing
    own.write_text(text + "\n[envelope_limits]\nbank_limit = 45.0\n")
    with pytest.raises(AircraftError, match=r"unknown key\(s\) \['bank_limit'\]; the known ones are"):
        load_aircraft(own)
    own.write_text(text + "\n[envelope_limits]\nspeed_limits_fps = [300.0, 200.0]\n")
    with pytest.raises(AircraftError, match=r"speed_limits_fps: expected \(lo, hi\) with lo < hi"):
        load_aircraft(own)


def test_a_tumble_is_a_departure_on_the_body_rate_limit(f16_design):
    """Started rolling at 1 rad/s (57 deg/s) with a 30 deg/s body-rate limit: the run ends at once on the roll
    rate, its reason naming it."""
    tp, design = f16_design
    run = fly(design, tp, FlightConfig(duration_s=5.0, initial_offset={"p": 1.0}, body_rate_limit_dps=30.0,
                                       free_axes=True))
    assert not run.stable and run.end_reason.startswith("departed: roll rate"), run.end_reason


def test_bad_input_is_refused_before_flying(f16_design, tmp_path):
    tp, design = f16_design
    from flightsmc.flight.aircraft import load_aircraft

    f16 = load_aircraft("f16")
    with pytest.raises(SimulationError, match="made for aircraft 'f16', not 'c172x'"):
        load_aircraft("c172x").check_fits(design.plant, "lateral_full", SimulationError)
    with pytest.raises(SimulationError, match="do not match channel 'lateral_full'"):
        f16.check_fits(design.plant, "lateral_full", SimulationError)
    with pytest.raises(AircraftError, match="no channel 'nope'"):
        f16.check_fits(design.plant, "nope", SimulationError)
    with pytest.raises(TrimError):
        trim("f16", "mach=0.5,alt_ft=60000")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SimulationError, match="cannot create the output directory"):
        prepare_output_dir(blocker / "sub")
    created = prepare_output_dir(tmp_path / "new" / "dir")
    assert created.is_dir()
    with pytest.raises(SimulationError, match=r"command on .alpha.: the design.s outputs are"):
        from flightsmc.flight.closed_loop import Command

        fly(design, tp, FlightConfig(duration_s=1.0, commands=(Command("alpha", "step", 0.01),)))


def test_uncertainty_hooks(f16_design):
    """Sensor noise and bias, an actuator lag and a property change are applied and validated."""
    tp, design = f16_design
    base = fly(design, tp, FlightConfig(duration_s=5.0, initial_offset={"q": 0.02}))
    noisy = fly(design, tp, FlightConfig(duration_s=5.0, initial_offset={"q": 0.02}, sensor_bias={"theta": 0.01},
                                         sensor_noise={"q": 1e-3}, actuator_tau_s={"elevator": 0.05}, noise_seed=1))
    assert noisy.stable
    # The recorded theta is the biased measurement: it starts 0.01 rad off trim.
    assert noisy.y[0, 2] - base.y[0, 2] == pytest.approx(0.01, abs=1e-9)
    with pytest.raises(SimulationError, match=r"sensor_noise: \['alpha'\] are not signals"):
        fly(design, tp, FlightConfig(duration_s=1.0, sensor_noise={"alpha": 0.1}))
    with pytest.raises(AircraftError, match="has no property 'aero/no-such-thing'"):
        fly(design, tp, FlightConfig(duration_s=1.0, properties={"aero/no-such-thing": 1.0}))


def test_command_values_match_value_at_every_time():
    from flightsmc.flight.closed_loop import Command

    t = np.arange(0, 12.0, 0.01)
    for c in (Command("q", "step", 0.1, start_s=1.0), Command("q", "doublet", -0.2, start_s=2.0, width_s=3.0)):
        np.testing.assert_array_equal(c.values(t), [c.value(tk) for tk in t])


@pytest.mark.slow
def test_the_f16_spiral_at_mach_0p8_is_a_departure_the_cli_reports(tmp_path, capsys):
    """A longitudinal design at M0.80/30000 ft (the CLI's defaults) flown in light turbulence with the lateral axis
    left to the airframe (``--free-axes``): the unstable spiral mode rolls the F-16 past 90° of bank with α and n_z
    in range. The row says departed, not stable, its bank peak beyond the limit; ``fly`` prints the reason and,
    with ``--fail-on-departure``, exits 1. With the default hold on the lateral axis the same flight completes."""
    from flightsmc.cli import main

    t, d, out = tmp_path / "t.json", tmp_path / "d.json", tmp_path / "out"
    assert main(["linearize", "f16", "--point", "mach=0.80,alt_ft=30000", "--channel", "longitudinal_att",
                 "-o", str(t)]) == 0
    assert main(["design", str(t), "-o", str(d)]) == 0
    capsys.readouterr()
    status = main(["fly", str(d), "--turbulence", "light", "--duration", "60", "--out", str(out),
                   "--fail-on-departure", "--free-axes"])
    row, = json.loads((out / "summary.json").read_text())["runs"]
    assert status == 1 and not row["stable"] and row["end_reason"].startswith("departed: bank"), row["end_reason"]
    assert row["flight_peaks"]["phi_deg"] > 90.0 and row["flight_peaks"]["alpha_deg"] < 20.0
    assert f"{row['flight_point']}: departed: bank" in capsys.readouterr().out
    held = tmp_path / "held"
    assert main(["fly", str(d), "--turbulence", "light", "--duration", "60", "--out", str(held),
                 "--fail-on-departure"]) == 0
    row, = json.loads((held / "summary.json").read_text())["runs"]
    assert row["stable"] and row["flight_peaks"]["phi_deg"] < 10.0, row
    assert "held by the LQG regulator of channel 'lateral_full'" in row["other_axes"]
