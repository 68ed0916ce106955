"""F-16 lateral-directional sliding-mode control flown in JSBSim, designed at M0.30/5000 ft.

Aircraft: JSBSim ``f16``, channel ``lateral_full``: aileron and rudder -> p, beta, r, phi
(states beta, p, r, phi; the roll-rate loop and yaw damper of the model stay in the plant).
Flight conditions: designed at M0.30/5000 ft, flown at M0.30/5000 ft, M0.45/10000 ft and
M0.50/15000 ft with light Dryden turbulence.
Purpose: the static output-feedback SMC of thesis Chapter 4 with model following of the output
error (§7.3.1): a bank-angle doublet with sideslip held at zero (coordinated rolling), tracked
through an LQR ideal model, with the controller at 60 Hz. The (p, beta) channel alone has a
right-half-plane zero near +0.004 (see ``flightsmc analyze``): measuring r and phi as well
removes it, so the static design applies.

The surface gain and one reaching rate per channel are tuned for light turbulence
(:mod:`flightsmc.smc.static_tuning`), and the boundary layer δ is three times the predicted RMS of ‖s‖ in
it, so that turbulence stays in the linear region of the switching term (§2.3.5).

    python scenarios/f16_lateral.py --out out/f16_lateral [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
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
    design_options={"region": "re_max=-1,abs_max=10"},
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
