"""The sampled-data loop every design flies (flightsmc.sampled) and the sampled linear simulation.

The reference in every comparison is built independently of the package (tests/independent_loops.py).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from independent_loops import radius_by_hand
from reference_systems import thesis_examples, thesis_triple

from flightsmc.cli import main
from flightsmc.errors import DesignError
from flightsmc.linear_sim import sampled_linear_run, simulate_linear
from flightsmc.methods import METHODS, design
from flightsmc.sampled import (
    DEFAULT_CONTROLLER_HZ,
    DEFAULT_MIN_DECAY,
    SampledRequirement,
    design_loop,
    linearise_law,
    requirement_for,
)
from flightsmc.smc.compensator import CompensatorOptions, design_compensator
from flightsmc.smc.static import StaticOptions

EXAMPLES = sorted(thesis_examples())


@pytest.mark.parametrize("eid", EXAMPLES)
def test_every_thesis_design_flies_at_60_hz_and_its_radius_is_the_independent_one(eid, thesis_designs):
    d = thesis_designs[eid]
    s = d.info["sampled"]
    assert s["hz"] == DEFAULT_CONTROLLER_HZ and s["min_decay"] == DEFAULT_MIN_DECAY
    assert s["margin"] == pytest.approx(1.0 - s["spectral_radius"])
    assert s["ok"] and s["spectral_radius"] <= s["bound"] == pytest.approx(math.exp(-DEFAULT_MIN_DECAY / 60.0))
    assert s["spectral_radius"] == pytest.approx(radius_by_hand(d, 60.0), rel=1e-9)
    assert s["decay_rate"] == pytest.approx(-60.0 * math.log(s["spectral_radius"]))
    # Another rate: the generic loop follows the rate (the design is not redone).
    assert design_loop(d, 250.0).spectral_radius() == pytest.approx(radius_by_hand(d, 250.0), rel=1e-9)


@pytest.mark.parametrize("eid", [e for e in EXAMPLES if thesis_examples()[e]["expect"]["method"] in ("static",
                                                                                         "compensator")])
def test_the_searches_analytic_radius_is_the_generic_one(eid, thesis_designs):
    # static and compensator hold the sampled loop inside the N search (flightsmc.sampled.SurfaceCheck,
    # analytic); the registry then checks the final law generically (central differences of Controller.step).
    d = thesis_designs[eid]
    assert d.method in ("static", "compensator")
    assert d.info["sampled_spectral_radius"] == pytest.approx(d.info["sampled"]["spectral_radius"], rel=1e-9)


def test_linearisation_is_exact_for_a_linear_law_and_simulation_follows_the_loop_matrix(thesis_designs):
    # Inside the boundary layer the sampled run is x_k = M^k x_0 with M the loop matrix (S).
    d = thesis_designs["thesis-6.7.1"]
    law, tr = d.law(), d.triple
    loop = design_loop(d, 60.0)
    x0 = 1e-7 * law.delta * np.array([1.0, -0.5, 0.25, 2.0])
    run = sampled_linear_run(law, tr, x0, hz=60.0, duration=2.0)
    z = np.concatenate([x0, np.zeros(law.n_xc)])
    M = loop.matrix()
    expected = []
    for _ in run.t:
        expected.append(z[: tr.n])
        z = M @ z
    np.testing.assert_allclose(run.x, np.array(expected), rtol=0, atol=1e-6 * np.max(np.abs(run.x)))
    # The linearisation of Controller.step does not depend on the step once it is small against δ.
    J1, J2 = linearise_law(law, 1 / 60.0), linearise_law(law, 1 / 60.0, step=1e-5 * law.delta)
    np.testing.assert_allclose(J1.D_c, J2.D_c, rtol=1e-4, atol=1e-9)


def test_a_rate_too_slow_for_the_static_design_makes_the_reaching_gain_slower():
    tr = thesis_triple("thesis-4.9.2")
    fast = design(tr, "static")
    assert design_loop(fast, 5.0).spectral_radius() > 1.0  # the 60 Hz design does not fly at 5 Hz
    slow = design(tr, "static", controller_hz=5.0)
    assert slow.info["sampled"]["hz"] == 5.0 and slow.info["sampled"]["ok"]
    assert slow.info["N_gamma"] < 0.8 * fast.info["N_gamma"]
    # ... and keeps half the continuous loop's slowest decay (0.5 1/s, the sliding pole at -0.5).
    sigma_c = -max(complex(*p).real for p in slow.info["closed_loop_poles"])
    assert slow.info["sampled"]["decay_rate"] >= 0.5 * sigma_c * (1 - 1e-6)
    assert slow.info["sampled"]["spectral_radius"] == pytest.approx(radius_by_hand(slow, 5.0), rel=1e-9)


def test_a_rate_too_slow_for_any_compensator_gain_is_refused_by_its_search():
    with pytest.raises(DesignError, match=r"no reaching gain N keeps the sampled loop at controller_hz=10 Hz "
                                          r"stable enough.*raise controller_hz"):
        design(thesis_triple("thesis-5.5.1"), "compensator", controller_hz=10.0)


def test_thesis_gains_do_not_fly_at_60_hz():
    # §5.5.1's δ = 1e-5 with K_a = 3: ρ(0)/δ ~ 1e5 to 1e6, far beyond any controller rate.
    options = CompensatorOptions(alpha=15.0, K_g=1e-3, K_a=3.0, delta=1e-5)
    with pytest.raises(DesignError, match="sampled loop at controller_hz=60 Hz"):
        design_compensator(thesis_triple("thesis-5.5.1"), options)


def test_the_registry_refuses_a_design_whose_sampled_loop_is_unstable(tmp_path, capsys):
    # The observer's own search does not hold the sampled loop; the registry's final check does.
    with pytest.raises(DesignError, match=r"does not fly at controller_hz=30 Hz.*spectral radius 1\.0.*"
                                          r"grows at .* 1/s.*higher controller_hz"):
        design(thesis_triple("thesis-6.7.1"), "observer", controller_hz=30.0)
    e = thesis_examples()["thesis-6.7.1"]
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"format": "flightsmc.triple/1", "A": e["A"], "B": e["B"], "C": e["C"]}))
    assert main(["design", str(path), "--controller-hz", "30", "-o", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err
    assert "does not fly at controller_hz=30 Hz" in err and "Traceback" not in err


def test_every_method_takes_controller_hz_and_checks_it():
    for m in METHODS.values():
        assert "controller_hz" in m.option_names(), m.name
        assert m.make_options({}).controller_hz == DEFAULT_CONTROLLER_HZ
    for bad in (0.0, -60.0, math.nan, math.inf):
        with pytest.raises(DesignError, match="controller_hz must be a finite rate > 0 Hz"):
            StaticOptions(controller_hz=bad)
        with pytest.raises(DesignError, match="controller_hz must be a"):
            design(thesis_triple("thesis-6.7.1"), "observer", controller_hz=bad)


def test_requirement_means_the_same_decay_at_any_rate():
    for hz in (20.0, 60.0, 1000.0):
        r = SampledRequirement(hz=hz, min_decay=0.5)
        assert r.meets(math.exp(-0.5 / hz)) and not r.meets(math.exp(-0.49 / hz))
    # A design that accepts slowly growing zeros (gains["sigma"] > 0) may grow at most at sigma.
    class Grows:
        gains = {"sigma": 0.02}

    assert requirement_for(Grows(), 60.0).min_decay == -0.02


def test_sampled_simulation_differs_at_low_rates_and_converges_as_the_rate_grows(thesis_designs):
    d = thesis_designs["thesis-4.9.2"]  # fastest closed-loop pole 12.8 rad/s
    x0 = [1.0, 0.05, 0.01, 0.2]
    cont = simulate_linear(d.law(), d.triple, x0, duration=5.0, n_samples=5001)  # every 1 ms
    peak = np.max(np.linalg.norm(cont.y, axis=1))
    err = {}
    for hz in (10.0, 100.0, 1000.0):
        run = sampled_linear_run(d.law(), d.triple, x0, hz=hz, duration=5.0)
        assert run.metrics["controller_hz"] == hz and not run.metrics["diverged"]
        idx = np.round(run.t * 1000).astype(int)
        err[hz] = float(np.max(np.linalg.norm(run.y - cont.y[idx], axis=1))) / peak
    assert err[10.0] > 0.3 and err[1000.0] < 5e-3
    # The zero-order hold's error is first order in T.
    assert 5.0 < err[100.0] / err[1000.0] < 20.0


def test_simulate_command_with_controller_hz(tmp_path, capsys):
    e = thesis_examples()["thesis-4.9.2"]
    triple = tmp_path / "t.json"
    triple.write_text(json.dumps({"format": "flightsmc.triple/1", "A": e["A"], "B": e["B"], "C": e["C"]}))
    d = tmp_path / "d.json"
    assert main(["design", str(triple), "-o", str(d)]) == 0
    out = capsys.readouterr().out
    assert "sampled loop at 60 Hz: spectral radius" in out and "MIL-F-9490D" in out
    metrics = {}
    for hz in ("10", "1000", None):
        path = tmp_path / f"m{hz}.json"
        args = ["simulate", str(d), "--duration", "5", "--metrics", str(path)]
        assert main(args + (["--controller-hz", hz] if hz else [])) == 0
        metrics[hz] = json.loads(path.read_text())
    assert metrics["10"]["controller_hz"] == 10.0 and "controller_hz" not in metrics[None]
    # At 10 Hz the boundary layer is reached a whole sample late; at 1000 Hz within a sample or two.
    reach = {hz: m["reach_time_s"] for hz, m in metrics.items()}
    assert reach["10"] - reach[None] > 0.05 and abs(reach["1000"] - reach[None]) < 2e-3
    assert metrics["1000"]["y_final_norm"] == pytest.approx(metrics[None]["y_final_norm"], rel=0.02)
    assert main(["simulate", str(d), "--controller-hz", "0"]) == 2
    assert "controller rate must be a number > 0 Hz" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# JSBSim: the F-16 at M0.30 / 5000 ft and the ah1s at hover
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def f16():
    from flightsmc.flight.trim import trim

    return trim("f16", "mach=0.30,alt_ft=5000")


@pytest.mark.jsbsim
def test_f16_static_longitudinal_att_flies_at_60_hz(f16):
    from flightsmc.flight.linearise import linearise

    d = design(linearise(f16, "longitudinal_att"), "static", region="re_max=-1,abs_max=10", delta=0.3)
    assert d.info["sampled"]["ok"]
    assert d.info["sampled"]["spectral_radius"] == pytest.approx(radius_by_hand(d, 60.0), rel=1e-9)


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.parametrize("channel", ["longitudinal", "lateral"])
def test_f16_observer_flies_at_60_hz(f16, channel):
    # The longitudinal (q, V) channel's observer design did not fly at 60 Hz (spectral radius 1.016) before
    # the observer's flight tuning (flightsmc.smc.observer_tuning); this test was a strict xfail until then.
    from flightsmc.flight.linearise import linearise

    d = design(linearise(f16, channel), "observer")
    assert d.info["sampled"]["ok"]
    assert d.info["sampled"]["spectral_radius"] == pytest.approx(radius_by_hand(d, 60.0), rel=1e-9)


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.parametrize("channel", ["longitudinal", "lateral"])
def test_f16_observer_loop_is_the_independent_one_whether_or_not_it_flies(f16, channel):
    from flightsmc.flight.linearise import linearise
    from flightsmc.smc.observer import design_observer

    d = design_observer(linearise(f16, channel))
    assert design_loop(d, 60.0).spectral_radius() == pytest.approx(radius_by_hand(d, 60.0), rel=1e-9)


@pytest.mark.jsbsim
def test_model_following_loop_at_hover_is_the_independent_one():
    import dataclasses

    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import verified
    from flightsmc.smc.model_following import ModelFollowingOptions, design_model_following

    tp = trim("ah1s", "vt_fps=0,alt_ft=500")
    opts = ModelFollowingOptions()
    d = verified(design_model_following(linearise(tp, "full"), opts), opts.controller_hz)
    s = d.info["sampled"]
    assert s["ok"] and s["min_decay"] == -d.gains["sigma"] < 0  # the u-zero at hover grows, accepted (sigma)
    assert s["spectral_radius"] == pytest.approx(radius_by_hand(d, 60.0), rel=1e-9)
    # The N search's analytic loop (W1 integrators stepped as the runner does) is the generic one.
    assert d.info["static"]["sampled_spectral_radius"] == pytest.approx(s["spectral_radius"], rel=1e-9)
    with pytest.raises(DesignError, match="controller_hz must be a finite rate"):
        design_model_following(linearise(tp, "full"), dataclasses.replace(opts, controller_hz=0.0))
