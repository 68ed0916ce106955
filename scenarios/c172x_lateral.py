"""Cessna 172 lateral-directional sliding-mode control flown in JSBSim (the light-aircraft scenario).

Aircraft: JSBSim ``c172x``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi
(states beta, p, r, phi). Flight conditions: designed at 100 KCAS/3000 ft, flown at 80, 100 and
120 KCAS at 3000 ft with light Dryden turbulence.
Purpose: static output-feedback SMC (thesis Chapter 4) on a light aircraft with an aileron rate
limit: a bank-angle doublet with sideslip held at zero, followed through an LQR ideal model
(§7.3.1). (The longitudinal channel, with the engine lag in the design model, is
scenarios/c172x_longitudinal.py.)

The surface gain and one reaching rate per channel are tuned for light turbulence
(:mod:`flightsmc.smc.static_tuning`), and the boundary layer δ is three times the predicted RMS of ‖s‖ in
it, so that turbulence stays in the linear region of the switching term (§2.3.5).

    python scenarios/c172x_lateral.py --out out/c172x_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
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
    design_options={"region": "re_max=-0.6,abs_max=6"},
    duration_s=60.0,
    controller_hz=120.0,  # every JSBSim frame
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
