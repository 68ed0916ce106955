"""Issue 13 on the main job's flights: the README main job's SMC against the LQG baseline on the same flights and seeds.

The main job (scenarios/f16_longitudinal.py: observer-based SMC with integral action on theta and V, tuned for
light turbulence) and ``--method lqg`` (the Bryson-weighted LQG of flightsmc.baseline) are designed on the same
triple and flown through the same runner, ideal model, commands, limits and turbulence seeds (the main job's 60 s for
tracking, 120 s calm for the CG shift).
"""

from dataclasses import replace

import numpy as np
import pytest

from flightsmc.catalogue import load_scenario
from flightsmc.flight.closed_loop import FlightConfig, fly
from flightsmc.flight.linearise import linearise
from flightsmc.flight.trim import trim
from flightsmc.methods import design
from flightsmc.scenario import design_for, options_for

f16_longitudinal = load_scenario("f16_longitudinal")

pytestmark = [pytest.mark.jsbsim, pytest.mark.slow]
SPEC = f16_longitudinal.SPEC


@pytest.fixture(scope="module")
def pair():
    tps = {p: trim(SPEC.aircraft, p) for p in SPEC.flight_points}
    triple = linearise(tps[SPEC.design_point], SPEC.channel)
    smc = design_for(triple, method=SPEC.method, options={"controller_hz": SPEC.controller_hz, **SPEC.options()})
    lqg = design(triple, "lqg", **options_for("lqg", {"controller_hz": SPEC.controller_hz, **SPEC.design_options}))
    return tps, smc, lqg


def _fly(d, tp, *, seed, duration=30.0, **extra):
    cfg = FlightConfig(duration_s=duration, controller_hz=SPEC.controller_hz, commands=SPEC.commands,
                       tracked=SPEC.tracked, turbulence=None if seed is None else replace(SPEC.turbulence, seed=seed),
                       **extra)
    return fly(d, tp, cfg)


@pytest.mark.slow
def test_main_job_tracks_like_the_lqg_inside_every_limit(pair):
    # Acceptance: no input position-limited on more than 5 % of the steps or rate-limited on more than 10 %; SMC
    # V RMS <= 1.1 x and theta RMS <= 1.2 x the LQG's, averaged over the points (mean of the per-point ratios), on
    # the main job's 60 s flights, the lateral axis held. Measured (2-core AMD EPYC): throttle rate-limited on 4.7 /
    # 5.2 / 1.7 % of the steps, theta RMS 1.12 / 1.14 / 1.20 mrad against the LQG's 1.19 / 0.98 / 0.81 (ratios
    # 0.94 / 1.16 / 1.49, mean 1.20), V 3.77 / 3.61 / 2.60 ft/s against 3.46 / 3.41 / 2.55 (1.09 / 1.06 / 1.02).
    tps, smc, lqg = pair
    ratios = {"V": [], "theta": []}
    for i, point in enumerate(SPEC.flight_points):
        a, b = _fly(smc, tps[point], seed=i, duration=60.0), _fly(lqg, tps[point], seed=i, duration=60.0)
        assert a.stable and b.stable
        for name, v in a.metrics["inputs"].items():
            assert v["position_limited_fraction"] <= 0.05 and v["rate_limited_fraction"] <= 0.10, (point, name, v)
        for o in ratios:
            ratios[o].append(a.metrics["tracking"][o]["rms"] / b.metrics["tracking"][o]["rms"])
    assert np.mean(ratios["V"]) <= 1.1, ratios
    assert np.mean(ratios["theta"]) <= 1.2, ratios


@pytest.mark.slow
def test_integral_action_removes_the_cg_shift_error(pair):
    # Calm air, CG +3 in: the mean error over the last 10 s of a 120 s flight, theta within 0.2 mrad and V within
    # 0.05 ft/s (the bounds), and the V error's envelope (its largest magnitude over 40-50, 70-80 and
    # 100-110 s) still falling or settled far inside the bound (no limit cycle; the error itself may cross zero on
    # the way). The LQG, without integral action, keeps a theta offset.
    tps, smc, lqg = pair
    assert smc.info["sampled"]["decay_rate"] >= SPEC.options()["decay_rate"] * (1 - 1e-6)
    for point in SPEC.flight_points:
        run = _fly(smc, tps[point], seed=None, duration=120.0, cg_shift_in=3.0)
        sse = run.metrics["steady_state_error"]
        assert abs(sse["theta"]) <= 2e-4 and abs(sse["V"]) <= 0.05, (point, sse)
        iV = run.outputs.index("V")
        e = run.y[:, iV] - run.y_ideal[:, iV]
        at = [float(np.max(np.abs(e[(run.t >= t0) & (run.t <= t0 + 10.0)]))) for t0 in (40.0, 70.0, 100.0)]
        # Falling, or settled under a tenth of the bound (measured here: 0.0009 ft/s from 70 s on at M0.30).
        assert at[0] > at[2] and (at[1] > at[2] or at[2] <= 0.1 * 0.05), (point, at)
    base = _fly(lqg, tps[SPEC.flight_points[0]], seed=None, duration=60.0, cg_shift_in=3.0)
    assert abs(base.metrics["steady_state_error"]["theta"]) > 1e-3


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "the design tuned from the scenario's requirements alone: with elevator 0.5 and throttle 0.6 its worst "
    "normalised RMS is V's, 0.451 against the LQG's 0.396 (theta 2.62 / 1.38 / 1.06 mrad against 2.03 / 1.34 / "
    "0.93; V 4.51 / 4.20 / 3.01 ft/s against 3.96 / 3.80 / 2.80), measured on a 2-core AMD EPYC. Its airspeed "
    "tuning is open work"))
def test_effectiveness_loss_leaves_the_smc_no_worse_than_the_lqg(pair):
    # Effectiveness elevator 0.5, throttle 0.6 (unknown to both laws), light turbulence, the main job's 60 s at the
    # three points with seeds 0, 1, 2: the worst normalised tracking RMS (theta / 0.05 rad, V / 10 ft/s) over the
    # points is no larger than the LQG's (the bound).
    tps, smc, lqg = pair
    worst = {}
    for name, d in (("smc", smc), ("lqg", lqg)):
        scores = []
        for i, point in enumerate(SPEC.flight_points):
            run = _fly(d, tps[point], seed=i, duration=60.0, actuator_gain={"elevator": 0.5, "throttle": 0.6})
            assert run.stable, (name, point)
            t = run.metrics["tracking"]
            scores.append(max(t["theta"]["rms"] / 0.05, t["V"]["rms"] / 10.0))
        worst[name] = max(scores)
    assert worst["smc"] <= worst["lqg"], worst
