"""The manoeuvre rows of the requirement table: a doublet of each tracked output flown on the sampled linear loop
with the inputs' position and rate limits (flightsmc.requirements.manoeuvre_shares), what the turbulence rows cannot
see. On the 737's lateral_full channel at M0.55/15 000 ft (a point no scenario uses) the CLI's default static design
meets every turbulence row but limit-cycles on the aileron's rate limit in a 0.1 rad bank doublet; the default LQG
does not. The rows say so, and the flight agrees.
"""

from __future__ import annotations

import pytest

from flightsmc.errors import DesignError
from flightsmc.requirements import MANOEUVRE_RATE_SHARE, Requirements


def _rows(d, name):
    return {r["requirement"]: r for r in d.info["requirements"] if r["requirement"].startswith(name)}


def test_a_manoeuvre_names_outputs_of_the_triple_with_positive_amplitudes():
    from types import SimpleNamespace

    triple = SimpleNamespace(outputs=("p", "beta", "r", "phi"), units={})
    assert Requirements(manoeuvre={"phi": 0.2}).manoeuvres(triple) == {"phi": 0.2}
    with pytest.raises(DesignError, match=r"manoeuvre of \['theta'\], which are not outputs"):
        Requirements(manoeuvre={"theta": 0.1}).manoeuvres(triple)
    with pytest.raises(DesignError, match="manoeuvre of 'phi'"):
        Requirements(manoeuvre={"phi": -0.1})


@pytest.mark.jsbsim
@pytest.mark.slow
def test_the_manoeuvre_rows_flag_the_design_that_limit_cycles_in_flight():
    from dataclasses import replace

    from flightsmc.flight.closed_loop import Command, FlightConfig, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("737", "mach=0.55,alt_ft=15000")
    triple = linearise(tp, "lateral_full")
    smc, lqg = design(triple, "static"), design(triple, "lqg")
    rate_row = "phi: doublet of 0.1 rad, rate-limited share"
    assert not any(not r["met"] for r in smc.info["requirements"] if ": RMS," in r["requirement"])  # turbulence: met
    assert _rows(smc, "phi: doublet")[rate_row]["value"] > 5 * MANOEUVRE_RATE_SHARE
    assert _rows(lqg, "phi: doublet")[rate_row]["met"]
    cfg = FlightConfig(duration_s=20.0, controller_hz=smc.controller_hz, tracked=("beta", "phi"), turbulence=None,
                       commands=(Command("phi", "doublet", 0.1, start_s=2.0, width_s=2.0),))
    flown = {name: fly(d, tp, replace(cfg, controller_hz=d.controller_hz)).metrics["inputs"]["aileron"]
             for name, d in (("smc", smc), ("lqg", lqg))}
    assert flown["smc"]["rate_limited_fraction"] > 5 * MANOEUVRE_RATE_SHARE, flown
    assert flown["lqg"]["rate_limited_fraction"] <= MANOEUVRE_RATE_SHARE, flown
