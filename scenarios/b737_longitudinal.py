"""Boeing 737 longitudinal sliding-mode control flown in JSBSim, with the engine lag in the design model.

Aircraft: JSBSim ``737``, channel ``longitudinal_att_engine``: elevator and throttle -> q, V, theta
and thrust (states vt, alpha, q, theta and the engine state, a first-order lag identified at the
design point from JSBSim throttle steps; see flightsmc.flight.engine). Thrust is the propulsive
body-x force ``forces/fbx-prop-lbs`` of both CFM56s, scaled to about throttle units, so the engine
state is measured and rank(CB) = 2. Flight conditions: designed at M0.45/10000 ft, flown at
M0.45/10000 ft and M0.60/20000 ft with light Dryden turbulence.
Purpose: the static output-feedback SMC of thesis Chapter 4 on a transport's longitudinal channel:
a pitch-attitude doublet (2 deg) then an airspeed step (10 ft/s), tracked through an LQR ideal
model (§7.3.1), the controller at 60 Hz against JSBSim's 120 Hz.

The design is tuned (:mod:`flightsmc.smc.static_tuning`) to the default requirements at the design point
(:class:`~flightsmc.requirements.Requirements`). Without the engine state (channel ``longitudinal_att``) the
throttle's lag is outside the design model and the airspeed loop rides the throttle's limits.

    python scenarios/b737_longitudinal.py --out out/b737_longitudinal [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="b737_longitudinal",
    aircraft="737",
    channel="longitudinal_att_engine",
    design_point="mach=0.45,alt_ft=10000",
    flight_points=("mach=0.45,alt_ft=10000", "mach=0.60,alt_ft=20000"),
    commands=(Command("theta", "doublet", 0.035, start_s=2.0, width_s=4.0),
              Command("V", "step", 10.0, start_s=20.0)),
    tracked=("theta", "V"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    requirements=Requirements(),
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
