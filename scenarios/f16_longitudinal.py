"""F-16 longitudinal sliding-mode control with integral action flown in JSBSim, designed at M0.30/5000 ft.

Aircraft: JSBSim ``f16`` (pitch fly-by-wire bypassed, see aircraft/f16.toml), channel ``longitudinal_att``:
elevator and throttle -> q, V, theta. Designed at M0.30/5000 ft (the thesis's init3005), flown there and at
M0.45/10000 ft and M0.50/15000 ft in light Dryden turbulence: a pitch-attitude doublet, then an airspeed step,
tracked through an LQR ideal model (§7.3.1).
Method: the observer-based output-feedback SMC of thesis Chapter 6 with integral action on the pitch-attitude and
airspeed errors (:mod:`flightsmc.integral`); everything else is the tuner's, from the requirements alone.
Requirements: acceptable RMS 5 mrad of pitch attitude and 1.2 ft/s of airspeed in light turbulence; each input's
2.5σ excursion inside its headroom and its 2σ rate inside its limit in light and moderate turbulence; held at the
design point and at the two other points flown, with a 0.05 s elevator and a 0.5 s throttle lag (the slowest
actuators the campaigns draw); every mode decaying at 0.045 1/s or faster. The controller runs at 60 Hz (the
F-16's flight control computer runs at 64 Hz) against JSBSim's 120 Hz; one Rerun recording and one metrics JSON
per flight point. ``--method lqi`` flies the LQI baseline tuned to the same requirements on the same flights.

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
    design_options={"integral": "theta,V"},
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
