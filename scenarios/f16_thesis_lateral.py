"""The thesis's F-16 lateral channel (Chapter 8): p and beta from aileron and rudder, flown in JSBSim.

Aircraft: JSBSim ``f16``, channel ``lateral``: aileron and rudder -> roll rate p and sideslip beta, the
thesis's measurements (§8.5; states beta, p, r, phi; the model's roll-rate loop and yaw damper stay in
the plant). The (p, beta) triple has a slow right-half-plane zero near +0.014 rad/s (and one near
-48), so ``--method auto`` picks the observer-based design of Chapter 6. Designed at M0.30/5000 ft and
flown at M0.30/5000 ft, M0.45/10000 ft and M0.50/15000 ft in light Dryden turbulence: a roll-rate
doublet of 0.1 rad/s (2 s each way from 2 s) with sideslip held, followed through an LQR ideal model
whose holding prefilter keeps the roll-rate demand (the bank angle integrates it): with a constant
prefilter the nearly singular D.C. gain asked -0.45 rad/s of roll rate for +0.1. The observer design
is tuned by the product's tuner to the default requirements; the controller runs at 60 Hz.

    python scenarios/f16_thesis_lateral.py --out out/f16_thesis_lateral [--duration 60] [--seed 0]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="f16_thesis_lateral",
    aircraft="f16",
    channel="lateral",
    design_point="mach=0.30,alt_ft=5000",
    flight_points=("mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
    commands=(Command("p", "doublet", 0.1, start_s=2.0, width_s=2.0),),
    tracked=("p", "beta"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    method="auto",
    requirements=Requirements(),
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
