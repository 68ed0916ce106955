"""Cessna 172 longitudinal sliding-mode control flown in JSBSim, designed at 100 KCAS/3000 ft.

Aircraft: JSBSim ``c172x``, channel ``longitudinal_att``: elevator and throttle -> q, V, theta. Designed at
100 KCAS/3000 ft, flown at 80, 100 and 120 KCAS at 3000 ft in light Dryden turbulence: a pitch-attitude doublet
(2.3 deg), then an airspeed step (5 ft/s), tracked through an LQR ideal model (§7.3.1), the controller at 60 Hz
against JSBSim's 120 Hz. At 120 KCAS the aircraft is 4 kt below its full-power level speed, so the airspeed step
takes the throttle near its stop: the point is where the airspeed loop runs out of authority.
Method: the static output-feedback SMC of thesis Chapter 4, tuned by the product's tuner from the requirements.
Requirements: an acceptable airspeed RMS of 4.5 ft/s (the gusts leave about 4 ft/s on this slow aircraft, above
the default), each input's 4σ excursion inside its headroom (the flown throttle moves more than the linear model
predicts near full power), held at 80 and 120 KCAS too with the engine's identified 1.4 s throttle lag.
The c172x's elevator has a 0.05 rad hysteresis that no linear model holds; the runner writes the elevator through
its inverse (the catalogue's ``backlash``, :mod:`flightsmc.flight.backlash`), for the SMC and the LQG alike.

    python scenarios/c172x_longitudinal.py --out out/c172x_longitudinal [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="c172x_longitudinal",
    aircraft="c172x",
    channel="longitudinal_att",
    design_point="vc_kts=100,alt_ft=3000",
    flight_points=("vc_kts=80,alt_ft=3000", "vc_kts=100,alt_ft=3000", "vc_kts=120,alt_ft=3000"),
    commands=(Command("theta", "doublet", 0.04, start_s=2.0, width_s=3.0),
              Command("V", "step", 5.0, start_s=15.0)),
    tracked=("theta", "V"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    requirements=Requirements(acceptable_rms={"V": 4.5}, limit_sigmas=4.0,
                              flight_points=("vc_kts=80,alt_ft=3000", "vc_kts=120,alt_ft=3000"),
                              actuator_tau_s={"throttle": 1.4}),
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
