"""A design exported as a JSBSim <system> (export-jsbsim) and flown inside JSBSim (--controller jsbsim-xml).

The f16 longitudinal scenario's flights (scenarios/f16_longitudinal.py, channel longitudinal_att, 30 s)
flown with the exported system must match the Python controller's run: every recorded output within
1 % of its range for the static design and its compensator (issue: export as a JSBSim system; measured
about 1e-11 % and 1e-7 %), and within 1e-6 of its range for the observer-based designs, with integral
action and anti-windup, in light turbulence (issue 12, item 7; measured about 2e-14). Round-off only:
the system runs the law's own straight-line program (flightsmc.straight_line), the one the Python
runner executes, and samples the measurements at the end of the previous frame as the Python runner does.
"""

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from flightsmc.catalogue import load_scenario
from flightsmc.cli import build_parser
from flightsmc.errors import DesignError, SimulationError
from flightsmc.flight.closed_loop import Command, FlightConfig, Turbulence, fly
from flightsmc.flight.jsbsim_export import export_system, system_xml
from flightsmc.flight.jsbsim_runner import fly_jsbsim_xml, xml_session
from flightsmc.flight.linearise import linearise
from flightsmc.flight.trim import trim
from flightsmc.methods import design as design_method
from flightsmc.scenario import design_for, run_scenario
from flightsmc.smcdesign import SMCDesign, load_design

pytestmark = pytest.mark.jsbsim
f16_longitudinal = load_scenario("f16_longitudinal")

# The scenario's design until 9d5b3b9 (static), which the tests up to the observer ones are about; the scenario
# itself now flies an observer design with integral action (MAIN, the main job, flown at the end).
SPEC = replace(f16_longitudinal.SPEC, method="static", design_options={"region": "re_max=-1,abs_max=10", "delta": 0.3})
MAIN = f16_longitudinal.SPEC
# "warning" or "error" as a word (not inside a property name such as fcs/pitch-trim-error).
_PROBLEM = re.compile(r"(?<![\w/-])(warning|error)(?![\w/-])", re.IGNORECASE)


#: Issue 12's longitudinal flight: a q doublet of 0.05 rad/s (2 s each way, from 2 s), a V step of 10 ft/s at 15 s.
ISSUE_COMMANDS = (Command("q", "doublet", 0.05, start_s=2.0, width_s=2.0), Command("V", "step", 10.0, start_s=15.0))


@pytest.fixture(scope="module")
def trim_point():
    return trim(SPEC.aircraft, SPEC.design_point)


@pytest.fixture(scope="module")
def f16(trim_point):
    return trim_point, design_for(linearise(trim_point, SPEC.channel), method=SPEC.method, options=SPEC.design_options)


@pytest.fixture(scope="module")
def main_job(trim_point):
    """The README main job's design: observer-based with integral action on theta and V."""
    design = design_for(linearise(trim_point, MAIN.channel), method=MAIN.method,
                        options={"controller_hz": MAIN.controller_hz, **MAIN.options()})
    assert design.method == "observer" and design.info["integral"] == ["theta", "V"]
    return design


@pytest.fixture(scope="module")
def config():
    return FlightConfig(duration_s=30.0, controller_hz=SPEC.controller_hz, commands=SPEC.commands,
                        tracked=SPEC.tracked)


def _cli(argv):
    """The command's own function (its errors raise here, as main() would print them)."""
    args = build_parser().parse_args(argv)
    return args.func(args)


def _assert_matches(a, b, *, tol_pct=1.0):
    assert a.end_reason == b.end_reason == "completed"
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    for series, names in ((("y", a.y, b.y), a.outputs), (("u", a.u, b.u), a.inputs)):
        _, xa, xb = series
        for i, name in enumerate(names):
            span = float(np.ptp(xa[:, i]))
            assert span > 0, name
            dev = 100.0 * float(np.max(np.abs(xa[:, i] - xb[:, i]))) / span
            assert dev < tol_pct, (name, dev)


def test_cli_export_is_loaded_by_jsbsim_without_warnings(f16, tmp_path):
    tp, design = f16
    path = design.save(tmp_path / "design.json")
    out = tmp_path / "systems" / "flightsmc_long.xml"
    assert _cli(["export-jsbsim", str(path), "--aircraft", "f16", "--channel", SPEC.channel, "-o", str(out),
                 "--controller-hz", "60", "--tracked", "theta,V"]) == 0
    root = ET.parse(out).getroot()
    assert root.tag == "system" and root.get("name") == "flightsmc_longitudinal_att"
    system = system_xml(load_design(path), "f16", SPEC.channel, controller_hz=60.0, tracked=("theta", "V"))
    assert out.read_text() == system.xml  # the CLI writes exactly this system
    session = xml_session(tp, system)
    messages = session.load_messages
    assert not _PROBLEM.search(messages), messages
    for prop in [system.enable, *system.props["s"], *system.props["cmd"], *system.props["ref"],
                 *system.props["target"], *system.props["xm"]]:
        assert session.has(prop), prop
    session.set(system.enable, 1.0)
    for _ in range(12):  # late-bound property names would raise here
        session.fdm.run()
    assert session.get(f"{system.prefix}/phase") in (0.0, 1.0) and system.frames == 2


def test_malformed_designs_are_refused_before_writing(f16, tmp_path):
    _, design = f16
    out = tmp_path / "out.xml"
    wrong_F = replace(design, matrices=dict(design.matrices) | {"F": np.ones((2, 2))})
    with pytest.raises(DesignError, match=r"matrices\.F and matrices\.G_l must be 2x3"):
        export_system(wrong_F, out, "f16", SPEC.channel)
    assert not out.exists()
    with pytest.raises(DesignError, match="do not match channel 'lateral'"):
        export_system(design, out, "f16", "lateral")
    assert not out.exists()
    with pytest.raises(DesignError, match="made for aircraft 'f16', not 'c172x'"):
        export_system(design, out, "c172x", "lateral")
    assert not out.exists()
    short_y0 = dict(design.triple.operating_point) | {"y0": [0.0, 1.0]}
    with pytest.raises(DesignError, match="operating_point.y0 must list 3"):
        export_system(replace(design, triple=replace(design.triple, operating_point=short_y0)), out, "f16",
                      SPEC.channel)
    assert not out.exists()
    with pytest.raises(DesignError, match="model_following designs are not exported"):
        export_system(replace(design, method="model_following"), out, "f16", SPEC.channel)
    assert not out.exists()
    # Through the CLI: a design JSON with a wrong-size G_l is refused, nothing written.
    data = design.to_dict()
    data["matrices"]["G_l"] = [[1.0, 2.0]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(DesignError):
        _cli(["export-jsbsim", str(bad), "--aircraft", "f16", "--channel", SPEC.channel, "-o", str(out)])
    assert not out.exists()


def test_static_design_flown_in_jsbsim_matches_python(f16, config):
    tp, design = f16
    python = fly(design, tp, config)
    host = fly_jsbsim_xml(design, tp, config)  # ideal trajectory written by the host each period
    inside = fly_jsbsim_xml(design, tp, config, reference="xml")  # ideal model inside JSBSim too
    for run in (host, inside):
        _assert_matches(python, run)
        np.testing.assert_allclose(run.s, python.s, atol=1e-9)
        np.testing.assert_allclose(run.u_demand, python.u_demand, atol=1e-9)
        assert run.metrics["saturation_fraction"] == pytest.approx(python.metrics["saturation_fraction"])
        assert run.metrics["controller"] == "jsbsim-xml"


def test_enable_off_leaves_inputs_at_trim(f16):
    tp, design = f16
    system = system_xml(design, "f16", SPEC.channel, controller_hz=60.0, dt_s=tp.dt_s)
    session = xml_session(tp, system)
    session.set(system.props["ref"][0], 0.05)  # a pilot demand, but the system is switched out
    for _ in range(120):
        session.fdm.run()
    for name in design.triple.inputs:
        assert session.get_input(name) == tp.inputs[name], name
    for prop in system.props["cmd"] + system.props["xm"]:
        assert session.get(prop) == 0.0, prop
    session.set(system.enable, 1.0)
    for _ in range(120):
        session.fdm.run()
    assert session.get_input("elevator") != tp.inputs["elevator"]  # switched in, it acts


def test_compensator_design_flown_in_jsbsim_matches_python(f16, config):
    from flightsmc.smc.compensator import CompensatorOptions, design_compensator

    tp, static = f16
    design = design_compensator(static.triple, CompensatorOptions(order=1, flight_tuning=False))  # the law, untuned
    assert design.method == "compensator" and np.shape(design.matrices["H"]) == (1, 1)
    design = SMCDesign.from_dict(json.loads(json.dumps(design.to_dict())))  # through the JSON format
    _assert_matches(fly(design, tp, config), fly_jsbsim_xml(design, tp, config))


def test_scenario_runs_with_the_jsbsim_controller(tmp_path):
    summary = run_scenario(replace(SPEC, turbulence=None), out=tmp_path, duration_s=5.0,
                           flight_points=[SPEC.design_point], quiet=True, controller="jsbsim-xml")
    row = summary["runs"][0]
    assert row["stable"] and row["boundary_layer_reached"] and Path(row["rrd"]).exists()
    metrics = json.loads(next(tmp_path.glob("*.metrics.json")).read_text())
    assert metrics["controller"] == "jsbsim-xml"
    with pytest.raises(SimulationError, match="controller must be"):
        run_scenario(SPEC, out=tmp_path, controller="matlab")


def test_runner_refuses_what_the_system_does_not_model(f16):
    tp, design = f16
    with pytest.raises(SimulationError, match="sensor_noise is not modelled"):
        fly_jsbsim_xml(design, tp, FlightConfig(duration_s=1.0, sensor_noise={"q": 1e-3}))


def test_sparse_sampling_matches_the_python_run(tmp_path):
    """With ``sample_every = 4`` the XML runner reads the outputs and flight data only every 4th period
    (the law runs inside JSBSim in between); its samples equal the Python runner's at the same instants,
    and its limit fractions, over every step flown, the Python runner's."""

    from flightsmc.flight.closed_loop import FlightConfig, fly
    from flightsmc.flight.jsbsim_runner import fly_jsbsim_xml
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for

    spec = SPEC
    tp = trim(spec.aircraft, spec.design_point)
    design = design_for(linearise(tp, spec.channel), method="auto", options=spec.design_options)
    cfg = FlightConfig(duration_s=8.0, controller_hz=spec.controller_hz, commands=spec.commands,
                       tracked=spec.tracked, sample_every=4)
    py = fly(design, tp, cfg)
    xml = fly_jsbsim_xml(design, tp, cfg)
    assert py.t.shape == xml.t.shape
    np.testing.assert_allclose(xml.t, py.t, atol=1e-12)
    for i in range(py.y.shape[1]):
        span = max(float(np.ptp(py.y[:, i])), 1e-12)
        assert float(np.max(np.abs(xml.y[:, i] - py.y[:, i]))) <= 1e-6 * span
    assert py.metrics["saturation_fraction"] > 0  # a limit holds at some steps: there is something to count
    assert xml.metrics["saturation_fraction"] == pytest.approx(py.metrics["saturation_fraction"])
    for name, fractions in py.metrics["inputs"].items():
        for key in ("position_limited_fraction", "rate_limited_fraction"):
            assert xml.metrics["inputs"][name][key] == pytest.approx(fractions[key]), (name, key)


def _assert_same_flight(a, b, *, tol=1e-6):
    """The two runs end the same way at the same sample, and every recorded output, input, demand and
    switching function is within ``tol`` of its range."""
    assert a.end_reason == b.end_reason
    assert a.t.shape == b.t.shape and np.array_equal(a.t, b.t)
    for xa, xb, names in ((a.y, b.y, a.outputs), (a.u, b.u, a.inputs), (a.u_demand, b.u_demand, a.inputs)):
        for i, name in enumerate(names):
            span = float(np.ptp(xa[:, i]))
            assert span > 0, name
            assert float(np.max(np.abs(xa[:, i] - xb[:, i]))) <= tol * span, name
    assert a.s.shape == b.s.shape
    for i in range(a.s.shape[1]):  # at least 1e-9 absolute, for a switching function that stays at round-off
        assert float(np.max(np.abs(a.s[:, i] - b.s[:, i]))) <= max(tol * float(np.ptp(a.s[:, i])), 1e-9), i
    assert b.metrics["saturation_fraction"] == pytest.approx(a.metrics["saturation_fraction"])


@pytest.mark.slow
def test_observer_design_flown_in_jsbsim_matches_python(trim_point):
    """The f16 ``longitudinal`` channel (q, V) with methods.design(triple, "observer") at M0.30/5000 ft, flown
    30 s in light turbulence with issue 12's commands."""
    design = design_method(linearise(trim_point, "longitudinal"), "observer")
    assert design.method == "observer" and not design.info.get("integral")
    cfg = FlightConfig(duration_s=30.0, controller_hz=60.0, tracked=("q", "V"), commands=ISSUE_COMMANDS,
                       turbulence=Turbulence.preset("light", seed=1))
    python = fly(design, trim_point, cfg)
    assert python.end_reason == "completed"
    _assert_same_flight(python, fly_jsbsim_xml(design, trim_point, cfg))


@pytest.mark.slow
def test_main_job_flown_in_jsbsim_matches_python(trim_point, main_job):
    """Observer + integral action with anti-windup, light turbulence and the scenario's commands, 30 s; the
    ideal model written by the host and inside JSBSim; and with the complementary airspeed filter."""
    cfg = FlightConfig(duration_s=30.0, controller_hz=MAIN.controller_hz, commands=MAIN.commands,
                       tracked=MAIN.tracked, turbulence=MAIN.turbulence)
    python = fly(main_job, trim_point, cfg)
    assert python.end_reason == "completed"
    assert python.metrics["saturation_fraction"] > 0  # the limits clipped: the anti-windup ran
    for reference in ("host", "xml"):
        _assert_same_flight(python, fly_jsbsim_xml(main_job, trim_point, cfg, reference=reference))
    filtered = replace(cfg, complementary={"V": 0.1})
    run = fly(main_job, trim_point, filtered)
    assert np.max(np.abs(run.u - python.u)) > 1e-3  # the filter changes the flight ...
    _assert_same_flight(run, fly_jsbsim_xml(main_job, trim_point, filtered))  # ... in both runners alike


def test_integral_action_on_the_static_design_flown_in_jsbsim_matches_python(f16):
    tp, static = f16
    # Sliding poles left of -0.5 (tests/test_integral.py: at -1 the integral modes ride the elevator rate limit).
    design = design_method(static.plant, "static", integral="theta,V", region="re_max=-0.5,abs_max=10", delta=0.3,
                           flight_tuning=False)
    cfg = FlightConfig(duration_s=30.0, controller_hz=SPEC.controller_hz, commands=SPEC.commands,
                       tracked=SPEC.tracked, turbulence=SPEC.turbulence)
    python = fly(design, tp, cfg)
    assert python.end_reason == "completed" and python.metrics["saturation_fraction"] > 0
    _assert_same_flight(python, fly_jsbsim_xml(design, tp, cfg))


@pytest.mark.slow
def test_without_anti_windup_both_runners_agree(trim_point, main_job):
    cfg = FlightConfig(duration_s=10.0, controller_hz=MAIN.controller_hz, commands=MAIN.commands,
                       tracked=MAIN.tracked, turbulence=MAIN.turbulence, anti_windup=False)
    python = fly(main_job, trim_point, cfg)
    assert python.metrics["saturation_fraction"] > 0
    _assert_same_flight(python, fly_jsbsim_xml(main_job, trim_point, cfg))
    with_hook = system_xml(main_job, "f16", MAIN.channel, controller_hz=60.0, dt_s=trim_point.dt_s, ideal_model=None)
    with pytest.raises(SimulationError, match="anti-windup but the flight has anti_windup=False"):
        fly_jsbsim_xml(main_job, trim_point, cfg, system=with_hook)


def test_linear_combinations_round_in_jsbsim_as_in_python(f16):
    """The export writes a Lin as a <difference> of its later terms negated (cheaper in JSBSim 1.3 than <sum>):
    JSBSim must still compute bit for bit what the Python source of the same expression computes."""
    from flightsmc.flight.jsbsim_export import xml_expr
    from flightsmc.straight_line import Lin, Prod, python_expr

    tp, design = f16
    rng = np.random.default_rng(7)
    values = {f"a{i}": float(v) for i, v in enumerate(rng.normal(size=6) * 10.0 ** rng.integers(-3, 4, size=6))}
    coefs = [float(c) for c in rng.normal(size=8)]
    exprs = [
        Lin(((1.0, "a0"), (-1.0, "a1"), (coefs[0], "a2"), (coefs[1], "a3")), 0.1),
        Lin(((-1.0, "a0"), (1.0, "a4"), (coefs[2], "a5"))),
        Lin(((coefs[3], "a1"), (-1.0, Lin(((coefs[4], "a2"), (1.0, "a3")), -0.3)), (1.0, Prod(("a4", "a5"))))),
        Lin(((1.0, Lin(((1.0, "a0"), (coefs[5], "a1")))), (-1.0, Prod((coefs[6], "a2", "a3"))), (1.0, "a5")), 2.5),
        Lin((), 0.7),
    ]
    P = "flightsmc/test"
    lines = ['<?xml version="1.0"?>', '<system name="flightsmc_longitudinal_att">']
    lines += [f'  <property value="{v!r}">{P}/{k}</property>' for k, v in values.items()]
    lines.append('  <channel name="lin">')
    lines += [f'  <fcs_function name="{P}/out{i}"><function>{xml_expr(e, lambda n: f"{P}/{n}")}</function>'
              '</fcs_function>' for i, e in enumerate(exprs)]
    lines += ["  </channel>", "</system>\n"]
    system = replace(system_xml(design, "f16", SPEC.channel, controller_hz=60.0, dt_s=tp.dt_s), xml="\n".join(lines))
    session = xml_session(tp, system)
    assert not _PROBLEM.search(session.load_messages), session.load_messages
    session.fdm.run()
    for i, e in enumerate(exprs):
        assert session.get(f"{P}/out{i}") == eval(python_expr(e), {}, dict(values)), python_expr(e)  # noqa: S307
