"""The manoeuvre rows of the requirement table and the tunings' manoeuvre term: a doublet of each held output flown on
the sampled linear loop with the inputs' position and rate limits (flightsmc.manoeuvre), what the turbulence rows
cannot see. On the 737's lateral_full channel at M0.55/15 000 ft (a point no scenario uses) a static design tuned for
turbulence alone meets every turbulence row but limit-cycles on the aileron's rate limit in a 0.1 rad bank doublet;
the rows say so and the flight agrees, and the default tuning, which flies the doublet too, does not.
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


def test_the_tunings_manoeuvre_option_is_checked_as_the_requirement_is():
    from flightsmc.baseline import LQIOptions
    from flightsmc.smc.static import StaticOptions

    assert StaticOptions(manoeuvre={"phi": 1}).manoeuvre == {"phi": 1.0}
    for options in (StaticOptions, LQIOptions):
        with pytest.raises(DesignError, match=r"manoeuvre of 'phi' must be a finite number > 0"):
            options(manoeuvre={"phi": float("nan")})
        with pytest.raises(DesignError, match="manoeuvre: expected Mapping, got the list"):
            options(manoeuvre=[0.1])


@pytest.mark.jsbsim
@pytest.mark.slow
def test_the_tuning_flies_the_manoeuvre_inside_the_limits_where_the_turbulence_alone_limit_cycles():
    """Tuned for turbulence alone (``manoeuvre={}``) the static design meets every turbulence row, and its manoeuvre
    rows flag the limit cycle that flies (measured: aileron rate-limited on 84.5 % of the steps predicted, 77-85 %
    flown); tuned by default, which scores the doublet too, it flies inside the limits (8.1 % predicted, 6 % flown on
    a 2-core AMD EPYC) and tracks the bank doublet like the default LQG (phi RMS 0.0031 rad against 0.0026, no
    turbulence): within half again its error, where the turbulence-only design's limit cycle leaves 40 times it."""
    from dataclasses import replace

    from flightsmc.flight.closed_loop import Command, FlightConfig, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("737", "mach=0.55,alt_ft=15000")
    triple = linearise(tp, "lateral_full")
    turbulence_only = design(triple, "static", manoeuvre={}, requirements=Requirements())
    smc, lqg = design(triple, "static"), design(triple, "lqg")
    rate_row = "phi: doublet of 0.1 rad, rate-limited share"
    for d in (turbulence_only, smc):
        assert not any(not r["met"] for r in d.info["requirements"] if ": RMS," in r["requirement"])
    assert _rows(turbulence_only, "phi: doublet")[rate_row]["value"] > 5 * MANOEUVRE_RATE_SHARE
    assert _rows(smc, "phi: doublet")[rate_row]["met"] and _rows(lqg, "phi: doublet")[rate_row]["met"]
    cfg = FlightConfig(duration_s=20.0, controller_hz=smc.controller_hz, tracked=("beta", "phi"), turbulence=None,
                       commands=(Command("phi", "doublet", 0.1, start_s=2.0, width_s=2.0),))
    flown = {name: fly(d, tp, replace(cfg, controller_hz=d.controller_hz)).metrics
             for name, d in (("turbulence_only", turbulence_only), ("smc", smc), ("lqg", lqg))}
    aileron = {name: m["inputs"]["aileron"]["rate_limited_fraction"] for name, m in flown.items()}
    assert aileron["turbulence_only"] > 5 * MANOEUVRE_RATE_SHARE, aileron
    assert aileron["smc"] <= MANOEUVRE_RATE_SHARE and aileron["lqg"] <= MANOEUVRE_RATE_SHARE, aileron
    phi = {name: m["tracking"]["phi"]["rms"] for name, m in flown.items()}
    assert phi["smc"] <= 1.5 * phi["lqg"] and phi["turbulence_only"] > 10 * phi["lqg"], phi
