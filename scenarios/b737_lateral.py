"""Boeing 737 lateral-directional sliding-mode control flown in JSBSim (the transport scenario).

Aircraft: JSBSim ``737``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi (states
beta, p, r, phi). Flight conditions: designed at M0.45/10000 ft, flown at M0.45/10000 ft and
M0.60/20000 ft with light Dryden turbulence.
Purpose: static output-feedback SMC (thesis Chapter 4) on a transport: a bank-angle doublet with
sideslip held at zero, followed through an LQR ideal model (§7.3.1). The (p, beta) channel alone
has rank(CB) = 1 on this model (aileron and rudder make almost no side force); measuring r and phi
gives rank(CB) = 2. (The longitudinal channel, with the engine lag in the design model, is
scenarios/b737_longitudinal.py.)

The surface gain and one reaching rate per channel are tuned for light turbulence
(:mod:`flightsmc.smc.static_tuning`), and the boundary layer δ is three times the predicted RMS of ‖s‖ in
it, so that turbulence stays in the linear region of the switching term (§2.3.5).

    python scenarios/b737_lateral.py --out out/b737_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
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
    design_options={"region": "re_max=-0.6,abs_max=6"},
    duration_s=60.0,
    controller_hz=120.0,  # every JSBSim frame
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
