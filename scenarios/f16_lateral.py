"""F-16 lateral-directional sliding-mode control flown in JSBSim, designed at M0.30/5000 ft.

Aircraft: JSBSim ``f16``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi (the model's roll-rate loop
and yaw damper stay in the plant). Designed at M0.30/5000 ft, flown there, at M0.45/10000 ft and at M0.50/15000 ft in
light Dryden turbulence: a bank-angle doublet (0.2 rad, 4 s each way) with sideslip held at zero, tracked through an
LQR ideal model (§7.3.1), the controller at 60 Hz.
Method: the static output-feedback SMC of thesis Chapter 4 (the (p, beta) channel alone has a right-half-plane zero
near +0.004; r and phi measured too remove it), tuned by the product's tuner.
Requirements: the defaults, held at the other two points too, and the bank doublet flown inside the inputs' limits.

    python scenarios/f16_lateral.py --out out/f16_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="f16_lateral",
    aircraft="f16",
    channel="lateral_full",
    design_point="mach=0.30,alt_ft=5000",
    flight_points=("mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
    commands=(Command("phi", "doublet", 0.2, start_s=2.0, width_s=4.0),),
    tracked=("phi", "beta"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    requirements=Requirements(flight_points=("mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
                              manoeuvre={"phi": 0.2}),
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
