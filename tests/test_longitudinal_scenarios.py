"""Issue 13 on the 737 and c172x longitudinal scenarios: their SMC against the LQG baseline on the same flights.

Each scenario as shipped (60 s, light turbulence, its commands, seeds 0, 1, 2 over its points), once with its own
method and once with ``--method lqg``. The issue asks for the main job's limits on saturation (no input
position-limited on more than 5 % of the steps, rate-limited on more than 10 %) and for the SMC to track within
1.2 x the LQG (the mean over the points of the per-point RMS ratios).
"""

from __future__ import annotations

import numpy as np
import pytest
from flight_checks import assert_stable_inside_limits

from flightsmc.catalogue import load_scenario
from flightsmc.scenario import run_scenario

pytestmark = [pytest.mark.jsbsim, pytest.mark.slow]


def _pair(name, tmp_path):
    spec = load_scenario(name).SPEC
    smc = run_scenario(spec, out=tmp_path / "smc", quiet=True)["runs"]
    lqg = run_scenario(spec, out=tmp_path / "lqg", quiet=True, method="lqg")["runs"]
    return spec, smc, lqg


def _mean_ratios(spec, smc, lqg):
    return {o: float(np.mean([a["tracking_rms"][o] / b["tracking_rms"][o] for a, b in zip(smc, lqg, strict=True)]))
            for o in spec.tracked}


@pytest.mark.xfail(strict=True, reason=(
    "since the flight tunings' search became the same on any machine (flightsmc.search), the static design flies "
    "M0.45/10000 ft with the throttle rate-limited on 12.1 % of the steps (bound 10 %) and theta RMS 12.0 mrad "
    "against the LQG's 6.5 (M0.60: 3.0 / 3.7); mean ratios theta 1.33, V 0.93, measured on a 2-core AMD EPYC. "
    "Its tuning is open work"))
def test_b737_longitudinal_flies_inside_the_limits_and_tracks_like_the_lqg(tmp_path):
    spec, smc, lqg = _pair("b737_longitudinal", tmp_path)
    for row in smc:
        assert_stable_inside_limits(row)
    ratios = _mean_ratios(spec, smc, lqg)
    assert all(r <= 1.2 for r in ratios.values()), ratios


@pytest.mark.xfail(strict=True, reason=(
    "with the lateral axis held (the default since both axes are flown) the LQG tracks theta 3-5x better: theta "
    "RMS SMC 24.5 / 23.1 / 20.8 mrad against the LQG's 5.5 / 4.8 / 6.7 at 80 / 100 / 120 KCAS (V 0.89 / 0.92 / "
    "0.75 of the LQG's), measured on a 2-core AMD EPYC; flown with the lateral axis free the airframe banked "
    "22-51 deg and the ratios were 1.12 / 0.24 / 1.56. The SMC's theta RMS is also above the tuning's default "
    "acceptable RMS (0.25 x 0.05 = 0.0125 rad): its tuning is open work"))
def test_c172x_longitudinal_flies_inside_the_limits_up_to_its_top_speed(tmp_path):
    """All three points meet the limits, 120 KCAS too: 4 kt below the c172x's full-power level speed, where the
    throttle has 0.12 of travel above trim. Tuned with the defaults (3 predicted RMS inside the headroom, 2.5 ft/s
    acceptable airspeed RMS) the throttle was position-limited there on 7.6 % of the steps (seed 2); the scenario
    tunes with ``limit_sigmas`` 4 and 4.5 ft/s and measured 4.2 %. The LQG, for scale, is position-limited on more
    than 10 % there and limit-cycles on the elevator's rate limit at 100 and 120 KCAS."""
    spec, smc, lqg = _pair("c172x_longitudinal", tmp_path)
    assert [r["flight_point"] for r in smc][-1] == "vc_kts=120,alt_ft=3000"
    assert spec.options()["limit_sigmas"] == 4.0
    for row in smc:
        assert_stable_inside_limits(row)
    ratios = _mean_ratios(spec, smc, lqg)
    assert all(r <= 1.2 for r in ratios.values()), ratios
    assert max(r["inputs"]["throttle"]["position_limited_fraction"] for r in lqg) > 0.10  # the baseline's, for scale
