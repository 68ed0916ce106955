"""Integral action for any design (flightsmc.integral): the augmented triple, zero steady-state error under
constant disturbances in sampled linear simulations, back-calculation anti-windup, JSON, CLI."""

import dataclasses
import re

import numpy as np
import pytest
from reference_systems import f16_longitudinal_att, thesis_triple

from flightsmc.cli import main
from flightsmc.errors import DesignError
from flightsmc.integral import augment, default_integral_outputs, plant_of
from flightsmc.linear_sim import simulate_sampled
from flightsmc.methods import design
from flightsmc.smcdesign import load_design

T = 1.0 / 60.0
#: The F-16 static surface with integrals: sliding poles left of -0.5 (the scenario's -1 makes the integral
#: modes fast enough to ride the elevator rate limit in flight).
# The region-based static design, without flight tuning: these tests are about the integral wrapper and its
# anti-windup on a fixed law (the tuned design is judged in flight, tests/test_flight_tuning.py).
F16_STATIC = {"region": "re_max=-0.5,abs_max=10", "delta": 0.3, "flight_tuning": False}


@pytest.fixture(scope="module")
def f16():
    return f16_longitudinal_att()


def test_augment_and_plant_of(f16):
    aug = augment(f16, ("theta", "V"))
    assert aug.states == (*f16.states, "int_theta", "int_V") and aug.outputs == (*f16.outputs, "int_theta", "int_V")
    assert aug.units["int_theta"] == "rad*s" and aug.units["int_V"] == "ft/s*s"
    # z' = C_z x, z measured, inputs do not reach z directly.
    np.testing.assert_array_equal(aug.A[4:, :4], f16.C[[2, 1]])
    np.testing.assert_array_equal(aug.A[:, 4:], 0.0)
    np.testing.assert_array_equal(aug.B[4:], 0.0)
    np.testing.assert_array_equal(aug.C[3:], np.hstack([np.zeros((2, 4)), np.eye(2)]))
    back = plant_of(aug, ("theta", "V"))
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(back, name), getattr(f16, name))
    assert (back.states, back.inputs, back.outputs) == (f16.states, f16.inputs, f16.outputs)


def test_default_integrals_skip_a_rate_beside_its_angle(f16):
    assert default_integral_outputs(f16) == ("V", "theta")
    assert default_integral_outputs(dataclasses.replace(f16, operating_point={"tracked": "theta"})) == ("theta",)


@pytest.mark.jsbsim
def test_default_integrals_of_a_lateral_channel_are_the_angles_and_the_lqi_on_them_decays():
    """On lateral_full (p, beta, r, phi) the rank test alone accepts p, whose integral is nearly phi (phi' = p +
    r tan(theta)); the default integrates beta and phi, and the flight-tuned LQI on them finds a loop decaying at its
    least decay rate (on (p, beta) it found none at 0.02 1/s)."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    lat = linearise(trim("c172x", "vc_kts=100,alt_ft=3000"), "lateral_full")
    assert lat.outputs == ("p", "beta", "r", "phi") and default_integral_outputs(lat) == ("beta", "phi")
    d = design(lat, "lqi", controller_hz=120.0, flight_tuning=True, tuning_evals=300)
    assert d.info["integral"] == ["beta", "phi"] and d.info["sampled"]["decay_rate"] >= 0.02


@pytest.mark.parametrize("outputs, match", [
    (("Vt",), r"integral action on \['Vt'\]: not outputs of the triple; its outputs are \['q', 'V', 'theta'\]"),
    (("alpha",), r"\['alpha'\]: states, not outputs"),
    (("q", "theta"), r"cannot hold these outputs' integrals together .* transmission zero at s = 0"),
    (("q", "V", "theta"), "3 outputs .* but only 2 inputs"),
    (("V", "V"), "named twice"),
])
def test_bad_integrals_are_refused(f16, outputs, match):
    with pytest.raises(DesignError, match=match):
        design(f16, "static", integral=outputs, **F16_STATIC)


def test_methods_that_do_not_take_integral_action_say_why(f16):
    with pytest.raises(DesignError, match="model_following integrates the errors already"):
        design(f16, "model_following", integral="theta")


def _unmatched(triple, d):
    """The part of the state disturbance d outside range(B): what no input can cancel directly."""
    B = triple.B
    return d - B @ np.linalg.lstsq(B, d, rcond=None)[0]


CASES = [  # (label, triple factory, method, design options, integrated outputs)
    ("f16 lqi", f16_longitudinal_att, "lqi", {}, ("V", "theta")),
    ("f16 static", f16_longitudinal_att, "static", F16_STATIC, ("theta", "V")),
    ("thesis 5.5.1 compensator", lambda: thesis_triple("thesis-5.5.1"), "compensator", {}, ("y1", "y3")),
    ("thesis 6.7.1 observer", lambda: thesis_triple("thesis-6.7.1"), "observer", {}, ("y1", "y2")),
]


def _disturbances(triple):
    rng = np.random.default_rng(1)
    return {"input": {"input_disturbance": 0.02 * np.ones(triple.m)},
            "unmatched state": {"state_disturbance": _unmatched(triple, 0.01 * rng.normal(size=triple.n))},
            "output equation": {"output_disturbance": 0.01 * rng.normal(size=triple.p)}}


@pytest.mark.slow
@pytest.mark.parametrize("label, make, method, options, outputs", CASES, ids=[c[0] for c in CASES])
def test_constant_disturbances_leave_no_steady_state_error_on_the_integrated_outputs(label, make, method, options,
                                                                                      outputs):
    """Sampled at 60 Hz for 120 s from rest under a constant input, unmatched state or output-equation (sensor
    offset) disturbance: with integral action every integrated (measured) output ends below 1e-9 of its peak;
    without it at least one ends above 1e-3 of its peak."""
    triple = make()
    with_i = design(triple, method, integral=outputs, **options)
    plain = design(triple, "lqg" if method == "lqi" else method, **options)
    idx = triple.index("outputs", list(outputs))
    for what, dist in _disturbances(triple).items():
        runs = {k: simulate_sampled(d.law(), triple, np.zeros(triple.n), dt=T, duration=120.0, **dist)
                for k, d in (("with", with_i), ("without", plain))}
        for k, run in runs.items():
            assert np.all(np.isfinite(run.y)), (what, k)
        y = runs["with"].y[:, idx]
        assert np.all(np.abs(y[-1]) <= 1e-9 * np.abs(y).max(axis=0)), (what, y[-1])
        y0 = runs["without"].y[:, idx]
        assert np.any(np.abs(y0[-1]) > 1e-3 * np.abs(y0).max(axis=0)), (what, y0[-1])


@pytest.mark.parametrize("method, options", [("lqi", {}), ("static", F16_STATIC)], ids=["lqi", "static"])
def test_anti_windup_keeps_the_integrators_bounded_and_the_overshoot_small(f16, method, options):
    """theta 0.1 rad off with the elevator limited to +-0.02: back-calculation keeps every |z| within 5 % of the
    largest the unlimited loop reaches and the theta overshoot below half of that without it (tracking time
    1e12 s: no back-calculation; the LQI estimator is fed the applied input in both)."""
    d = design(f16, method, integral=("theta", "V"), **options)
    x0 = np.array([0.0, 0.0, 0.0, 0.1])
    limited = {"u_min": [-0.02, -0.2], "u_max": [0.02, 0.8]}
    free = simulate_sampled(d.law(), f16, x0, dt=T, duration=60.0)
    aw = simulate_sampled(d.law(), f16, x0, dt=T, duration=60.0, **limited)
    wound = dataclasses.replace(d, gains=dict(d.gains) | {"tracking_time_s": 1e12})
    no_aw = simulate_sampled(wound.law(), f16, x0, dt=T, duration=60.0, **limited)
    assert np.mean(np.any(aw.u != aw.u_demand, axis=1)) > 0.02  # the elevator did saturate
    z = {k: np.abs(r.xc[:, :2]).max(axis=0) for k, r in (("free", free), ("aw", aw), ("no_aw", no_aw))}
    assert np.all(z["aw"] <= 1.05 * z["free"]), z
    assert np.any(z["no_aw"] > 1.5 * z["free"]), z
    overshoot = {k: -r.y[:, 2].min() for k, r in (("aw", aw), ("no_aw", no_aw))}
    assert overshoot["aw"] < 0.5 * overshoot["no_aw"], overshoot
    assert np.abs(aw.y[-1]).max() < 1e-9  # and it still settles


def test_integral_design_round_trips_and_names_its_plant(f16, tmp_path):
    d = design(f16, "static", integral="theta,V", **F16_STATIC)
    assert d.info["integral"] == ["theta", "V"] and d.gains["tracking_time_s"] == 1.0
    assert d.triple.n == 6 and d.plant.outputs == f16.outputs and d.law().p == 3
    back = load_design(d.save(tmp_path / "d.json"))
    assert back.info["integral"] == ["theta", "V"] and back.triple.outputs == d.triple.outputs
    a, b = back.law(), d.law()
    np.testing.assert_array_equal(a.G_z, b.G_z)
    xc = np.array([0.01, -0.2])
    for y in np.random.default_rng(2).normal(size=(5, 3)) * [0.05, 5.0, 0.05]:
        np.testing.assert_array_equal(a.u(y, xc), b.u(y, xc))


def test_integral_gain_of_lqi_is_minus_K_i(f16):
    d = design(f16, "lqi")
    np.testing.assert_allclose(d.law().G_z, -d.matrices["K_i"], rtol=1e-6, atol=1e-9)


def test_export_writes_integral_designs_with_their_anti_windup(f16):
    """The exported system flies the plant's signals, integrates z itself and back-calculates it from the
    excess of each input (flown against the Python runner in tests/test_jsbsim_export.py)."""
    from flightsmc.flight.jsbsim_export import system_xml

    d = design(f16, "static", integral="theta", **F16_STATIC)
    system = system_xml(d, "f16", "longitudinal_att")
    P = system.prefix
    assert system.outputs == f16.outputs and system.props["xc"] == [f"{P}/xc0"]
    assert system.props["excess"] == [f"{P}/excess/elevator", f"{P}/excess/throttle"]
    for prop in system.props["excess"]:
        assert f"<p>{prop}</p>" in system.xml  # read by the anti-windup update


@pytest.mark.parametrize("args, match", [
    (["--integral", "q,theta"], "transmission zero at s = 0"),
    (["--method", "model_following", "--integral", "theta"], "model_following integrates the errors already"),
    (["--integral", "beta"], r"integral action on \['beta'\]: not outputs of the triple"),
])
def test_design_cli_integral_errors_exit_2_with_one_line(tmp_path, capsys, args, match):
    path = f16_longitudinal_att().save(tmp_path / "t.json")
    rc = main(["design", str(path), "--method", "static", "--region", "re_max=-0.5,abs_max=10", *args,
               "-o", str(tmp_path / "d.json")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and re.search(match, err), err


def test_design_cli_writes_an_integral_static_design(tmp_path, capsys):
    path = f16_longitudinal_att().save(tmp_path / "t.json")
    # With this region the tuned design ends 0.5 deg short of the 45 deg phase margin: --accept-unmet writes it.
    rc = main(["design", str(path), "--method", "static", "--region", "re_max=-0.5,abs_max=10", "--integral",
               "theta,V", "--accept-unmet", "-o", str(tmp_path / "d.json")])
    assert rc == 0 and "integral action on theta, V" in capsys.readouterr().out
    assert load_design(tmp_path / "d.json").plant.outputs == ("q", "V", "theta")


@pytest.mark.slow
@pytest.mark.parametrize("method", ["static", "compensator"])
def test_design_cli_with_integral_action_and_the_defaults_designs_the_f16(tmp_path, capsys, method):
    """``flightsmc design t.json --integral theta,V`` with the defaults (flight tuning, the default region): the
    Levenberg–Marquardt placement once overflowed here and ended in LinAlgError; now it designs, exit 0."""
    path = f16_longitudinal_att().save(tmp_path / "t.json")
    rc = main(["design", str(path), "--method", method, "--integral", "theta,V", "-o", str(tmp_path / "d.json")])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "integral action on theta, V" in captured.out and "Traceback" not in captured.err
    d = load_design(tmp_path / "d.json")
    assert d.info["integral"] == ["theta", "V"] and d.info["sampled"]["spectral_radius"] < 1.0


@pytest.mark.jsbsim
def test_integral_static_smc_holds_theta_and_V_under_a_cg_shift():
    """JSBSim, CG 3 in aft, no turbulence, theta doublet and V step: steady-state error (last 10 s of 60 s)
    below 2e-5 rad and 1e-3 ft/s with the integral surface, an order of magnitude more theta without it."""
    from flightsmc.flight.closed_loop import Command, FlightConfig, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    triple = linearise(tp, "longitudinal_att")
    cfg = FlightConfig(duration_s=60.0, controller_hz=60.0, cg_shift_in=3.0, tracked=("theta", "V"),
                       commands=(Command("theta", "doublet", 0.05, 2.0, 3.0), Command("V", "step", 10.0, 15.0)))
    ss = {k: fly(design(triple, "static", integral=i, **F16_STATIC), tp, cfg).metrics["steady_state_error"]
          for k, i in (("with", "theta,V"), ("without", None))}
    assert abs(ss["with"]["theta"]) < 2e-5 and abs(ss["with"]["V"]) < 1e-3  # rad, ft/s
    assert abs(ss["without"]["theta"]) > 2e-4
