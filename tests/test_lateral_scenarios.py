"""The lateral scenarios, declared by requirements alone, against the baseline tuned to the same requirements.

Each scenario as shipped (60 s, light turbulence, its bank or roll-rate doublet, seeds 0, 1, 2 over its points), once
with its own method and once with the LQI (the LQG on the thesis's (p, beta) channel, where the LQI's integrators meet
the slow right-half-plane zero and its tuning finds no loop decaying at 0.02 1/s). The by-construction issue asks the
SMC to fly inside the limits (no input position-limited on more than 5 % of the steps, rate-limited on more than
10 %) and to track within 1.2 x the baseline (the mean over the points of the per-point RMS ratios).
"""

from __future__ import annotations

import pytest
from flight_checks import assert_stable_inside_limits, mean_ratios

from flightsmc.catalogue import load_scenario
from flightsmc.scenario import run_scenario

pytestmark = [pytest.mark.jsbsim, pytest.mark.slow]

#: The baseline each scenario is held against. Measured on a 2-core AMD EPYC, tracking RMS [mrad, mrad/s] per point,
#: the SMC's against the baseline's:
#: - b737_lateral: phi 4.9 / 3.7 against 5.4 / 4.2, beta 7.6 / 3.9 against 7.7 / 4.0 (M0.45, M0.60);
#: - f16_lateral: phi 3.1 / 5.5 / 1.5 against 3.0 / 61 / 64, beta 10.4 / 13.5 / 3.7 against 10.0 / 13.7 / 7.2
#:   (M0.30, M0.45, M0.50: the LQI, tuned at M0.30 with the same plant set, rides the aileron's stops at the others);
#: - f16_thesis_lateral: p 11.1 / 12.6 / 8.1 against 9.9 / 18.9 / 19.9, beta 9.6 / 14.2 / 3.5 against 8.9 / 13.4 /
#:   3.4 (M0.30, M0.45, M0.50).
BASELINE = {"b737_lateral": "lqi", "f16_lateral": "lqi", "c172x_lateral": "lqi", "f16_thesis_lateral": "lqg"}

#: Scenarios whose SMC misses the acceptance, with the figures.
MISSES = {"c172x_lateral": (
    "the static SMC flies inside every limit (rudder rate-limited on at most 6.7 % of the steps) and holds sideslip "
    "better than the LQI (beta 17.2 / 16.0 / 16.4 mrad against 22.0 / 20.7 / 20.5) but tracks the bank doublet 4.3x "
    "worse (phi 16.5 / 13.5 / 10.3 mrad against 3.7 / 3.2 / 2.6 at 80 / 100 / 120 KCAS, seeds 0-2, measured on a "
    "2-core AMD EPYC; its predicted phi RMS in the turbulence is 11.4 mrad against the LQI's 1.9). With integral "
    "action on beta and phi, as the LQI has, it tracks within 1.5x (phi 4.7 / 6.3 / 3.0) but its first design "
    "(the robust placement the tuning starts from) moves under a 1e-9 change of the linearisation")}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=MISSES[n]))
                                  if n in MISSES else n for n in BASELINE])
def test_a_lateral_scenario_flies_inside_the_limits_and_tracks_like_its_baseline(name, tmp_path):
    spec = load_scenario(name).SPEC
    smc = run_scenario(spec, out=tmp_path / "smc", quiet=True)["runs"]
    base = run_scenario(spec, out=tmp_path / "base", quiet=True, method=BASELINE[name])["runs"]
    for row in smc:
        assert_stable_inside_limits(row)
    ratios = mean_ratios(spec.tracked, smc, base)
    assert all(r <= 1.2 for r in ratios.values()), ratios
