"""Cessna 172 longitudinal sliding-mode control flown in JSBSim, designed at 100 KCAS/3000 ft.

Aircraft: JSBSim ``c172x``, channel ``longitudinal_att``: elevator and throttle -> q, V, theta
(states vt, alpha, q, theta). Flight conditions: designed at 100 KCAS/3000 ft, flown at 80, 100 and
120 KCAS at 3000 ft with light Dryden turbulence.
Purpose: the static output-feedback SMC of thesis Chapter 4 on a light aircraft's longitudinal
channel, its surface gain and one reaching rate per channel tuned for light turbulence
(:mod:`flightsmc.smc.static_tuning`) at the design point and on the linearisations at 80 and 120 KCAS
with the engine's identified 1.4 s lag on the throttle (at 120 KCAS the throttle trims at 0.88, 0.12
below full power), the search restarted once from its optimum: a pitch-attitude doublet (2.3 deg) then an airspeed step
(5 ft/s), tracked through an LQR ideal model (§7.3.1), the controller at 60 Hz against JSBSim's 120 Hz.
Two tuning options are the c172x's own. The acceptable airspeed RMS is 4.5 ft/s (``output_scale``; the default
2.5 ft/s is below what the gusts leave on this slow aircraft, 3.7-4.3 ft/s predicted at the three points), so the
search does not spend the throttle on a target it cannot reach. And the tuning keeps four predicted RMS of each
input inside its headroom (``limit_sigmas``, 3 by default): at 120 KCAS the flown throttle moves 1.3 times as much
as the linear model predicts (0.051 against 0.039 RMS) and sits 0.03-0.04 above trim after the airspeed step. With
the defaults the throttle was position-limited on 7.6 % of the steps at 120 KCAS (seed 2; 1.1-10.5 % over seeds
2-11), with these on 4.2 % (0.1-4.2 %); over those seeds the airspeed RMS is 2 % larger and the pitch-attitude
RMS 3 % smaller than with the defaults.

The c172x's elevator actuator has a 0.05 rad hysteresis (0.1246 of the normalised command), which no
linear model holds; the runner writes the elevator through its inverse (the catalogue's ``backlash``,
:mod:`flightsmc.flight.backlash`), for the SMC and the LQG alike. Without it (``--no-backlash-compensation``)
pitch-attitude errors of 0.014-0.019 rad remained in calm air; with it 0.003-0.007. The LQG baseline still
limit-cycles on the elevator's rate limit at 100 and 120 KCAS in turbulence, and at 120 KCAS in calm air too (its
Bryson weight on q puts an LQR pole at -87 rad/s); with ``--output-scale q=0.2`` it does not, and then tracks
pitch attitude better than this design (issue-13 note). At 120 KCAS the aircraft is
4 kt below its full-power level speed at 3000 ft (it does not trim at 125 KCAS), and the airspeed step with
the gusts takes the throttle near its stop: the point is where the airspeed loop runs out of authority.
The channel with the identified engine lag (``longitudinal_att_engine``, tau = 1.4 s) models the airspeed
better but its designs have diverged here: see the issue notes.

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
    design_options={"region": "re_max=-0.6,abs_max=6", "tuning_restarts": 1},
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
