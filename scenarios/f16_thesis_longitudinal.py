"""The thesis's F-16 longitudinal channel (Chapter 8): q and V from elevator and throttle, flown in JSBSim.

Aircraft: JSBSim ``f16`` (pitch fly-by-wire bypassed), channel ``longitudinal``: elevator and throttle ->
pitch rate q and airspeed V, the thesis's measurements (§8.3; states vt, alpha, q, theta). The (q, V)
triple has an invariant zero at the origin (holding q = 0 and V leaves the pitch attitude free), so it is
not minimum phase and ``--method auto`` picks the observer-based design of Chapter 6, as the thesis does.
Designed at M0.30/5000 ft (init3005) and flown at M0.30/5000 ft, M0.45/10000 ft and M0.50/15000 ft in
light Dryden turbulence: a pitch-rate doublet of 0.05 rad/s (2 s each way from 2 s) and an airspeed step
of 10 ft/s at 15 s, followed through an LQR ideal model whose holding prefilter keeps the pitch-rate
demand (the attitude integrates it) instead of the nearly singular D.C. gain that would ignore it.
The observer design's K, K_s, A22s and injection gain are tuned (:mod:`flightsmc.smc.observer_tuning`) to the
default requirements at the design point (:class:`~flightsmc.requirements.Requirements`); the controller runs at
60 Hz.

    python scenarios/f16_thesis_longitudinal.py --out out/f16_thesis_longitudinal [--duration 60] [--seed 0]
"""

import sys

from flightsmc.flight.closed_loop import Command, Turbulence
from flightsmc.requirements import Requirements
from flightsmc.scenario import ScenarioSpec, scenario_main

SPEC = ScenarioSpec(
    name="f16_thesis_longitudinal",
    aircraft="f16",
    channel="longitudinal",
    design_point="mach=0.30,alt_ft=5000",
    flight_points=("mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000"),
    commands=(Command("q", "doublet", 0.05, start_s=2.0, width_s=2.0), Command("V", "step", 10.0, start_s=15.0)),
    tracked=("q", "V"),
    turbulence=Turbulence(kind="dryden", severity=3, windspeed_20ft_fps=15.0),
    method="auto",
    requirements=Requirements(),
    duration_s=60.0,
    controller_hz=60.0,
)

if __name__ == "__main__":
    sys.exit(scenario_main(SPEC, __doc__))
