"""F-16 longitudinal sliding-mode control flown in JSBSim, designed at M0.30/5000 ft.

Aircraft: JSBSim ``f16`` (pitch fly-by-wire bypassed, see aircraft/f16.toml), channel
``longitudinal_att``: elevator and throttle -> q, V, theta (states vt, alpha, q, theta; no
air-relative alpha among the outputs, so gusts reach the law only through q, V and theta).
Flight conditions: designed at M0.30/5000 ft (the thesis's init3005), flown at M0.30/5000 ft,
M0.45/10000 ft and M0.50/15000 ft with light Dryden turbulence.
Purpose: the static output-feedback SMC of thesis Chapter 4 (robust normal-matrix surface) with
model following of the output error (§7.3.1): a pitch-attitude doublet then an airspeed step,
tracked through an LQR ideal model; the controller runs at 60 Hz (the F-16's digital flight
control computer runs at 64 Hz) against JSBSim's 120 Hz; one Rerun recording and one metrics JSON per flight point.

The boundary layer δ = 0.3 is about twice the RMS of ‖s‖ that light turbulence produces here
(≈ 0.14, measured), so that turbulence does not push the switching term out of its linear
region (chattering); δ hardly changes the response (§2.3.5).

    python scenarios/f16_longitudinal.py --out out/f16_longitudinal [--duration 60] [--seed 0] [--spawn]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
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
    design_options={"region": "re_max=-1,abs_max=10", "delta": 0.3},
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
