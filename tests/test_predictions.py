"""The design's predicted input activity against what flies: each input's RMS excursion and RMS rate in Dryden
turbulence, predicted from the sampled loop (:func:`flightsmc.gusts.closed_loop_rms`, what the requirement table's
headroom and rate rows read), flown in JSBSim at the design point with no command (90 s, the first 10 s dropped).
The bound is 30 % in light and moderate turbulence.
"""

from __future__ import annotations

import numpy as np
import pytest

from flightsmc.catalogue import load_scenario
from flightsmc.flight.closed_loop import FlightConfig, Turbulence, fly
from flightsmc.flight_tuning import TURBULENCE_LEVELS
from flightsmc.gusts import DiscreteLoop, closed_loop_rms, gust_model_for
from flightsmc.sampled import linearise_law
from flightsmc.scenario import design_scenario

pytestmark = [pytest.mark.jsbsim, pytest.mark.slow]

CASES = [
    "f16_longitudinal",
    pytest.param("c172x_longitudinal", marks=pytest.mark.xfail(strict=True, reason=(
        "flown input activity 2-3.6x the prediction (light: elevator RMS 3.6x, rate 2.4x; throttle 2.5x / 2.0x; "
        "moderate the same), measured on a 2-core AMD EPYC over seeds 0-2: the runner writes the elevator through "
        "the inverse of its 0.05 rad hysteresis, which the linear loop does not hold, and the design plant has no "
        "throttle lag (the tuning's plant set has the engine's 1.4 s)"))),
    pytest.param("b737_longitudinal", marks=pytest.mark.xfail(strict=True, reason=(
        "flown rates 1.4-1.7x the prediction (light: elevator 1.64x, throttle 1.44x; moderate elevator 1.72x), "
        "excursions 1.2-1.4x, measured on a 2-core AMD EPYC over seeds 0-2: not yet explained"))),
]


@pytest.mark.parametrize("name", CASES)
def test_predicted_input_activity_is_what_flies(name):
    spec = load_scenario(name).SPEC
    _, tp, triple, d = design_scenario(spec)
    T = 1.0 / spec.controller_hz
    law = linearise_law(d.law(), T)
    loop = DiscreteLoop(H_x=law.A_c, H_y=law.B_c, C_u=law.C_c, D_u=law.D_c, T=T)
    for level in ("light", "moderate"):
        severity, wind = TURBULENCE_LEVELS[level]
        predicted = closed_loop_rms(d.plant, loop, gust_model_for(d.plant, severity=severity, windspeed_20ft_fps=wind))
        cfg = FlightConfig(duration_s=90.0, controller_hz=spec.controller_hz, commands=(), tracked=spec.tracked,
                           turbulence=Turbulence(kind="dryden", severity=severity, windspeed_20ft_fps=wind, seed=0))
        run = fly(d, tp, cfg)
        assert run.stable, (name, level)
        k = run.t >= 10.0
        for i, u in enumerate(run.inputs):
            excursion = float(np.std(run.u[k, i]))
            rate = float(np.sqrt(np.mean((np.diff(run.u[k, i]) / np.diff(run.t[k])) ** 2)))
            assert excursion == pytest.approx(predicted["inputs"][u], rel=0.3), (level, u, "excursion")
            assert rate == pytest.approx(predicted["input_rates"][u], rel=0.3), (level, u, "rate")
