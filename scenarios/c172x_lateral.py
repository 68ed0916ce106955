"""Cessna 172 lateral-directional sliding-mode control flown in JSBSim (the light-aircraft scenario).

Aircraft: JSBSim ``c172x``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi. Designed at 100 KCAS/3000
ft, flown at 80, 100 and 120 KCAS at 3000 ft in light Dryden turbulence: a bank-angle doublet (0.2 rad, 4 s each way)
with sideslip held at zero, tracked through an LQR ideal model (§7.3.1), the controller at every JSBSim frame (120 Hz).
Method: the static output-feedback SMC of thesis Chapter 4, tuned by the product's tuner.
Requirements: the defaults, held at 80 and 120 KCAS too, and the bank doublet flown inside the aileron's rate limit.

    python scenarios/c172x_lateral.py --out out/c172x_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="c172x_lateral",
    aircraft="c172x",
    channel="lateral_full",
    design_point="vc_kts=100,alt_ft=3000",
    flight_points=("vc_kts=80,alt_ft=3000", "vc_kts=100,alt_ft=3000", "vc_kts=120,alt_ft=3000"),
    commands=(Command("phi", "doublet", 0.2, start_s=2.0, width_s=4.0),),
    tracked=("phi", "beta"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    requirements=Requirements(flight_points=("vc_kts=80,alt_ft=3000", "vc_kts=120,alt_ft=3000"),
                              manoeuvre={"phi": 0.2}),
    duration_s=60.0,
    controller_hz=120.0,  # every JSBSim frame
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
