"""Every design is held to stated requirements and says, requirement by requirement, whether it meets them.

The table (:func:`flightsmc.requirements.requirement_table`) is read on the loop the design flies, so it applies to
the sliding-mode designs and the LQG/LQI baselines alike. Its predicted rows are checked against properties of the
linear sampled loop, not against numbers taken from the code.
"""

import json
import math

import numpy as np
import pytest
from reference_systems import f16_longitudinal_att, thesis_triple

from flightsmc.catalogue import scenario_names
from flightsmc.cli import main
from flightsmc.errors import DesignError
from flightsmc.gusts import gust_model_for
from flightsmc.methods import design
from flightsmc.requirements import Requirements, design_unmet, predicted_unmet
from flightsmc.smcdesign import SMCDesign, load_design


def _rows(d, kind=None):
    return {r["requirement"]: r for r in d.info["requirements"] if kind is None or r["hard"] == (kind == "hard")}


def test_the_lqi_baseline_is_held_to_the_stated_acceptable_rms():
    """The baseline's table uses the requirements it is given, not its Bryson scales (which it keeps)."""
    req = Requirements(acceptable_rms={"theta": 0.005, "V": 1.2})
    d = design(f16_longitudinal_att(), "lqi", requirements=req)
    rows = _rows(d, "predicted")
    assert rows["theta: RMS, light turbulence"]["bound"] == 0.005
    assert rows["V: RMS, light turbulence"]["bound"] == 1.2
    assert rows["q: RMS, light turbulence"]["bound"] == pytest.approx(0.25 * 0.05)  # a quarter of 0.05 rad/s
    assert d.info["requirements_stated"]["acceptable_rms"] == {"theta": 0.005, "V": 1.2}
    for r in rows.values():
        assert r["met"] == (r["value"] <= r["bound"])
    assert predicted_unmet(d) == [r["text"] for r in rows.values() if not r["met"]]


def test_predicted_input_rms_scales_with_the_turbulence_intensity():
    """A linear loop's response to the Dryden gusts scales with their RMS: at 5000 ft the MIL-F-8785C intensity of
    every component is the probability-of-exceedance σ of its severity, so each input's kσ excursion and 2σ rate in
    moderate turbulence are those in light turbulence times σ(moderate)/σ(light) (within 1e-6)."""
    triple = f16_longitudinal_att()
    d = design(triple, "lqg", requirements=Requirements())
    light, moderate = (gust_model_for(triple, severity=s, windspeed_20ft_fps=w) for s, w in ((3, 15.0), (4, 30.0)))
    assert light.sigma_u == pytest.approx(light.sigma_w) and moderate.sigma_u == pytest.approx(moderate.sigma_w)
    ratio = moderate.sigma_w / light.sigma_w
    rows = _rows(d, "predicted")
    for u in triple.inputs:
        for what in ("3 sigma / headroom", "2 sigma rate / limit"):
            assert rows[f"{u}: {what}, moderate"]["value"] == pytest.approx(
                ratio * rows[f"{u}: {what}, light"]["value"], rel=1e-6)


def test_a_hard_requirement_the_design_misses_is_named_with_its_figure():
    """Margins stated above what the design has: the design is below its requirements, and says by how much."""
    d = design(f16_longitudinal_att(), "lqg", requirements=Requirements(phase_margin_deg=89.0))
    pm = d.robustness["disk_margin"]["simultaneous"]["phase_deg"]
    assert pm < 89.0
    assert f"all inputs at once: phase margin {pm:.3g} deg < 89 deg" in design_unmet(d)
    assert all(r["met"] for r in _rows(d, "hard").values() if "phase margin" not in r["requirement"])


def test_thesis_examples_are_held_to_margins_and_effectiveness():
    """A thesis triple has no flight condition: its table has the hard rows only (decay, disk margins per input and
    all at once, effectiveness per input), with the MIL-F-9490D bounds."""
    d = design(thesis_triple("thesis-4.9.2"))
    rows = d.info["requirements"]
    assert all(r["hard"] for r in rows)
    names = [r["requirement"] for r in rows]
    assert names[0].startswith("sampled loop decay") and "all inputs at once: phase margin" in names
    assert {r["bound"] for r in rows if r["unit"] == "dB"} == {6.0}
    assert {r["bound"] for r in rows if r["unit"] == "deg"} == {45.0}
    assert [r["bound"] for r in rows if "effectiveness" in r["requirement"]] == [[0.5, 1.5]] * d.triple.m


def test_the_design_file_carries_the_table_at_its_top(tmp_path):
    d = design(f16_longitudinal_att(), "lqi")
    d.save(tmp_path / "d.json")
    data = json.loads((tmp_path / "d.json").read_text())
    assert [r["met"] for r in data["requirements"]] == [r["met"] for r in d.info["requirements"]]
    assert "requirements" not in data["info"]
    assert load_design(tmp_path / "d.json").info["requirements"] == data["requirements"]
    data["requirements"] = [{"requirement": "x", "met": "yes"}]
    with pytest.raises(DesignError, match="requirements must be a list of objects with 'requirement'"):
        SMCDesign.from_dict(data)


def test_design_command_prints_the_requirement_table(tmp_path, capsys):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(f16_longitudinal_att().to_dict()))
    assert main(["design", str(path), "--method", "lqi", "--output-scale", "theta=0.005", "-o",
                 str(tmp_path / "d.json")]) == 0
    out = capsys.readouterr().out
    assert "requirements (a hard one unmet refuses the design" in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("theta: RMS, light turbulence"))
    assert "0.005 rad" in line and line.split()[-1] in ("yes", "NO")


@pytest.mark.parametrize("given, message", [
    ({"turbulence": "heavy"}, "turbulence must be one of"),
    ({"limit_turbulence": ("light", "gusty")}, "each of limit_turbulence must be one of"),
    ({"effectiveness": (1.2, 2.0)}, "0 <= lo <= 1 <= hi"),
    ({"acceptable_rms": {"theta": -1.0}}, "acceptable RMS of 'theta' must be a finite number > 0"),
    ({"limit_sigmas": 0.5}, "limit_sigmas must be a finite number >= 1"),
    ({"phase_margin_deg": math.nan}, "phase_margin_deg must be a finite number > 0"),
    ({"decay_rate": 0.0}, "decay_rate must be a finite number > 0"),
    ({"flight_points": ("mach=0.45,alt_ft=10000", 3)}, "flight_points must be flight-point texts"),
    ({"actuator_tau_s": {"throttle": 0.5}}, "actuator_tau_s puts lags on the plants of flight_points"),
    ({"flight_points": ("mach=0.5,alt_ft=15000",), "actuator_tau_s": {"throttle": -1}}, "lag of 'throttle' must be"),
])
def test_nonsense_requirements_are_refused(given, message):
    with pytest.raises(DesignError, match=message):
        Requirements(**given)


def test_an_acceptable_rms_of_an_output_the_triple_lacks_is_refused():
    with pytest.raises(DesignError, match=r"acceptable RMS of \['alpha'\], which are not outputs"):
        design(f16_longitudinal_att(), "lqg", requirements=Requirements(acceptable_rms={"alpha": 0.01}))


def test_a_scenario_declares_requirements_and_holds_every_method_to_them():
    """The main job states its requirements once: its own method is tuned for them (they reach its options), and so
    is a baseline flown in its place (flight-tuned, with the same plant set and budget), both held to them."""
    from flightsmc.catalogue import load_scenario
    from flightsmc.methods import method

    spec = load_scenario("f16_longitudinal").SPEC
    req = spec.requirements
    assert spec.held_to() is req and req.acceptable_rms == {"theta": 0.005, "V": 1.2}
    own = spec.options()
    assert own["output_scale"] == req.acceptable_rms and own["decay_rate"] == req.decay_rate
    assert own["tuning_points"] == req.flight_points and own["tuning_actuator_tau_s"] == req.actuator_tau_s
    lqi = spec.options("lqi")
    assert lqi["flight_tuning"] is True and lqi["output_scale"] == req.acceptable_rms
    own_budget = method("observer").make_options({})
    assert lqi["tuning_points"] == req.flight_points and lqi["tuning_evals"] == own_budget.tuning_evals
    assert lqi["tuning_restarts"] == own_budget.tuning_restarts
    assert not {"delta", "K_gamma", "integral"} & set(lqi)
    # Declared by requirements alone: the scenario chooses the structure (integral outputs), never a tuned number.
    assert set(spec.design_options) == {"integral"} and not spec.method_options


def test_the_tuned_baselines_loop_is_the_law_that_flies():
    """The flight tuning scores the LQG as baseline_tuning.baseline_loop writes it; linearised over one period, the
    runtime law of the tuned design is that loop (1e-9)."""
    from flightsmc.baseline_tuning import baseline_loop
    from flightsmc.sampled import linearise_law

    triple = f16_longitudinal_att()
    d = design(triple, "lqg", flight_tuning=True, tuning_evals=60)
    T = 1.0 / d.controller_hz
    g = {k: d.matrices[k] for k in ("K", "L_c", "Phi", "Gamma")} | {"K_i": np.zeros((triple.m, 0))}
    loop, law = baseline_loop(g, triple.C, T), linearise_law(d.law(), T)
    for a, b in ((loop.H_x, law.A_c), (loop.H_y, law.B_c), (loop.C_u, law.C_c), (loop.D_u, law.D_c)):
        np.testing.assert_allclose(a, b, rtol=1e-7, atol=1e-9)


def test_a_flight_tuned_lqi_scores_no_worse_than_brysons_on_the_same_cost():
    """Held to the same requirements (θ 5 mrad, V 1.2 ft/s, 2.5σ), the tuned LQI's loop costs no more on the flight
    tuning's objective than the LQI with the default Bryson scales (one of the tuning's starts), and the tuning's
    own report says so."""
    from flightsmc.baseline import LQIOptions, lqi_gains
    from flightsmc.baseline_tuning import baseline_loop
    from flightsmc.flight_tuning import tuning_problems
    from flightsmc.integral import augment

    triple = f16_longitudinal_att()
    req = Requirements(acceptable_rms={"theta": 0.005, "V": 1.2}, limit_sigmas=2.5)
    tuned = design(triple, "lqi", integral="theta,V", flight_tuning=True, tuning_evals=200, requirements=req)
    ft = tuned.info["flight_tuning"]
    assert ft["output_scale"].keys() == {"q", "V", "theta"}
    opts = LQIOptions(integral=("theta", "V"), output_scale=req.acceptable_rms, limit_sigmas=2.5)
    problem, _ = tuning_problems(augment(triple, ("theta", "V")), opts)
    T = 1.0 / 60.0
    default = baseline_loop(lqi_gains(triple, LQIOptions(integral=("theta", "V")), ("theta", "V")), triple.C, T)
    ours = baseline_loop(lqi_gains(triple, LQIOptions(integral=("theta", "V"), output_scale=ft["output_scale"],
                                                      input_scale=ft["input_scale"]), ("theta", "V")), triple.C, T)
    assert problem.cost([ours]) == pytest.approx(ft["cost"], rel=1e-9)  # the cost the tuning reports
    assert problem.cost([ours]) <= problem.cost([default]) * (1 + 1e-9)
    assert tuned.info["requirements_stated"]["acceptable_rms"] == {"theta": 0.005, "V": 1.2}


def test_a_thesis_design_misses_its_hard_requirements_only_where_the_baseline_does_too(thesis_designs):
    """Issue rule: a design below MIL-F-9490D's margins or the effectiveness range counts only where the product's
    baseline on the same triple and requirements misses them too. Measured here: §4.9.2 static meets them all (the
    LQG: 5.9 dB / 36°); §5.5.1, §6.7.1 and §6.7.2 miss them, and so does the LQG on each (2.4 dB / 16°, 4.7 dB /
    30°, 1.6 dB / 10° all inputs at once)."""
    for eid, d in thesis_designs.items():
        if design_unmet(d):
            assert design_unmet(design(thesis_triple(eid), "lqg")), eid


#: Shipped scenarios whose design is below its hard requirements, with the figures (measured on a 2-core EPYC).
BELOW = {"b737_longitudinal": "its static design, tuned to the default requirements, has 40.1 deg of throttle disk "
                              "phase margin (40.0 deg all inputs at once) against 45",
         "ah1s_model_following": "the loop-shaping design of Chapter 7, made at hover, is not verified at a rate yet: "
                                 "it has no requirement table"}


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=BELOW[n]))
                                  if n in BELOW else n
                                  for n in scenario_names() if n != "thesis_static_linear"])  # §4.9.2: above
def test_every_shipped_scenario_meets_its_hard_requirements(name):
    """Each scenario's design as its script makes it (a ``SPEC``, or the script's own ``design()``)."""
    from flightsmc.catalogue import load_scenario
    from flightsmc.scenario import design_scenario

    module = load_scenario(name)
    d = design_scenario(module.SPEC)[3] if hasattr(module, "SPEC") else module.design()[0]
    assert d.info["requirements"] and all(r["met"] for r in d.info["requirements"] if r["hard"]), design_unmet(d)


@pytest.mark.jsbsim
def test_the_table_reports_the_law_on_every_plant_of_its_plant_set():
    """A design tuned on a plant set reports its table at each other plant too (named by flight point and lags, not
    enforced: the design point's rows decide), and the tuning held the law stable at the required decay on each."""
    from flightsmc.catalogue import load_scenario
    from flightsmc.scenario import design_scenario

    spec = load_scenario("c172x_longitudinal").SPEC
    d = design_scenario(spec)[3]
    rows = d.info["requirements"]
    at = {r["plant"] for r in rows if "plant" in r}
    assert at == {f"{p} with lags throttle 1.4 s" for p in ("vc_kts=80,alt_ft=3000", "vc_kts=120,alt_ft=3000")}
    assert all(r["hard"] is False for r in rows if "plant" in r)
    for where in at:
        decay = next(r for r in rows if r["requirement"] == f"sampled loop decay at 60 Hz at {where}")
        assert decay["met"] and decay["value"] >= decay["bound"], where
        assert any(r["requirement"] == f"throttle: phase margin at {where}" for r in rows)


def test_the_run_table_lists_the_design_points_shortfalls_and_counts_the_plant_sets(capsys):
    """The printed summary names what the design point misses and only counts the rows at the other plants of its
    set (summary.json and the design's table keep them all)."""
    from flightsmc.scenario import print_table

    elsewhere = ["at mach=0.45,alt_ft=10000: V: predicted RMS 4.4 ft/s > 1.2",
                 "at mach=0.5,alt_ft=15000: V: predicted RMS 3.5 ft/s > 1.2"]
    print_table({"runs": [], "predicted_unmet": ["V: predicted RMS 3.9 ft/s > 1.2", *elsewhere],
                 "plant_set_unmet": elsewhere})
    out = capsys.readouterr().out.splitlines()
    assert "predicted on its linear loop, not met: V: predicted RMS 3.9 ft/s > 1.2" in out
    assert any(line.startswith("predicted at the other plants of its set, not met: 2 more") for line in out)
    assert not any("mach=0.45" in line for line in out)
