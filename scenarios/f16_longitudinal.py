"""F-16 longitudinal sliding-mode control with integral action flown in JSBSim, designed at M0.30/5000 ft.

Aircraft: JSBSim ``f16`` (pitch fly-by-wire bypassed, see aircraft/f16.toml), channel
``longitudinal_att``: elevator and throttle -> q, V, theta (states vt, alpha, q, theta; no
air-relative alpha among the outputs, so gusts reach the law only through q, V and theta).
Flight conditions: designed at M0.30/5000 ft (the thesis's init3005), flown at M0.30/5000 ft,
M0.45/10000 ft and M0.50/15000 ft with light Dryden turbulence.
Purpose: the observer-based output-feedback SMC of thesis Chapter 6 with integral action on the
pitch-attitude and airspeed errors (an integral sliding surface on the triple augmented with their
integrals, :mod:`flightsmc.integral`) and model following of the output error (§7.3.1): a
pitch-attitude doublet then an airspeed step, tracked through an LQR ideal model. Requirements: acceptable
RMS 5 mrad of pitch attitude and 1.2 ft/s of airspeed in light turbulence, each input's 2.5σ excursion inside
its headroom, held at the design point and at the two other points flown with a 0.05 s elevator and a 0.5 s
throttle lag (the slowest actuators the campaigns draw), every mode decaying at 0.045 1/s or faster; the
design's free parameters (K, K_s, A22s) are tuned to them (:mod:`flightsmc.smc.observer_tuning`). The
boundary layer and switching gain are given, δ = 30 and K_γ = 0.3 (eq. 6.10, the observer's alone): an
injection gain K_γ/δ = 0.01 on σ inside the layer. The controller runs at 60 Hz (the F-16's digital flight
control computer runs at 64 Hz) against JSBSim's 120 Hz; one Rerun recording and one metrics JSON per flight
point. ``--method lqg`` flies the LQG baseline on the same flights, held to the same requirements.

    python scenarios/f16_longitudinal.py --out out/f16_longitudinal [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="f16_longitudinal",
    aircraft="f16",
    channel="longitudinal_att",
    design_point="mach=0.30,alt_ft=5000",
    flight_points=("mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
    commands=(Command("theta", "doublet", 0.05, start_s=2.0, width_s=3.0),
              Command("V", "step", 10.0, start_s=15.0)),
    tracked=("theta", "V"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    method="observer",
    requirements=Requirements(acceptable_rms={"theta": 0.005, "V": 1.2}, limit_sigmas=2.5, decay_rate=0.045,
                              flight_points=("mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
                              actuator_tau_s={"elevator": 0.05, "throttle": 0.5}),
    design_options={"integral": "theta,V", "tuning_restarts": 3},
    method_options={"observer": {"delta": 30.0, "K_gamma": 0.3}},
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
