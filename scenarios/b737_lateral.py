"""Boeing 737 lateral-directional sliding-mode control flown in JSBSim (the transport scenario).

Aircraft: JSBSim ``737``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi. Designed at M0.45/10000 ft,
flown there and at M0.60/20000 ft in light Dryden turbulence: a bank-angle doublet (0.15 rad, 5 s each way) with
sideslip held at zero, tracked through an LQR ideal model (§7.3.1), the controller at every JSBSim frame (120 Hz).
Method: the static output-feedback SMC of thesis Chapter 4 (the (p, beta) channel alone has rank(CB) = 1 here:
aileron and rudder make almost no side force; r and phi measured too give 2), tuned by the product's tuner.
Requirements: the defaults, held at M0.60/20000 ft too, and the bank doublet flown inside the aileron's limits.

    python scenarios/b737_lateral.py --out out/b737_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="b737_lateral",
    aircraft="737",
    channel="lateral_full",
    design_point="mach=0.45,alt_ft=10000",
    flight_points=("mach=0.45,alt_ft=10000", "mach=0.60,alt_ft=20000"),
    commands=(Command("phi", "doublet", 0.15, start_s=2.0, width_s=5.0),),
    tracked=("phi", "beta"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    requirements=Requirements(flight_points=("mach=0.60,alt_ft=20000",), manoeuvre={"phi": 0.15}),
    duration_s=60.0,
    controller_hz=120.0,  # every JSBSim frame
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
