"""The manoeuvre's doublet stepped through the inputs' limits (flightsmc.manoeuvre), on a roll channel small enough to
reason about: aileron -> p (roll mode 1/(0.5 s + 1), 2 rad/s² of roll acceleration per unit aileron) -> phi,
aileron limited to ±1 and 1/s.
"""

from __future__ import annotations

import numpy as np
import pytest

import flightsmc.manoeuvre as manoeuvre
from flightsmc.discretise import zoh
from flightsmc.integral import augment
from flightsmc.manoeuvre import MANOEUVRE_RATE_SHARE, default_manoeuvres, manoeuvre_for
from flightsmc.triple import DesignTriple

T = 1.0 / 60.0


def _roll(rate_limit: float = 1.0) -> DesignTriple:
    A = np.array([[-2.0, 0.0], [1.0, 0.0]])
    B = np.array([[4.0], [0.0]])
    op = {"input_limits": {"aileron": [-1.0, 1.0]}, "input_rate_limits": {"aileron": rate_limit}, "u0": [0.0]}
    return DesignTriple(A=A, B=B, C=np.eye(2), states=("p", "phi"), inputs=("aileron",), outputs=("p", "phi"),
                        units={"p": "rad/s", "phi": "rad"}, operating_point=op)


def _law(gain: float) -> tuple[np.ndarray, ...]:
    """A static law u = -D_c e on e = y_m - y (the manoeuvre's sign): a roll-rate and bank-angle gain."""
    return np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), -gain * np.array([[0.2, 1.0]])


def test_a_gentle_law_flies_the_doublet_free_and_a_high_gain_one_limit_cycles_on_the_rate_limit():
    """The 0.1 rad bank doublet on the roll channel: a bank gain of 1 stays off the rate limit but for the
    feedforward's own steps (2 % of them; the feedforward alone 1.2 %), a gain of 40 rides it on 90 % of the steps
    and the position limit on 10 %, and the soft count (the tuning's) is never below the hard one (the table's)."""
    plant = _roll()
    m = manoeuvre_for(plant, T, {"phi": 0.1})
    Phi, Gamma = zoh(plant.A, plant.B, T)
    gentle, high = (m.shares(Phi, Gamma, plant.C, [_law(g)]) for g in (1.0, 40.0))
    assert gentle[0, 0, 0, 1] <= MANOEUVRE_RATE_SHARE and gentle[0, 0, 0, 0] == 0.0
    assert high[0, 0, 0, 1] > 5 * MANOEUVRE_RATE_SHARE
    for g in (1.0, 3.0, 10.0, 40.0):
        hard = m.shares(Phi, Gamma, plant.C, [_law(g)])
        soft = m.shares(Phi, Gamma, plant.C, [_law(g)], soft=True)
        assert np.all(soft >= hard - 1e-12), (g, soft, hard)


def test_stopping_once_the_loop_is_quiet_counts_what_the_whole_run_counts(monkeypatch):
    """Steps after the doublet are only skipped once no input has come near a limit for QUIET_S: the shares equal a
    run stepped to the end."""
    plant = _roll()
    m = manoeuvre_for(plant, T, {"phi": 0.1})
    Phi, Gamma = zoh(plant.A, plant.B, T)
    laws = [_law(g) for g in (1.0, 5.0, 40.0)]
    early = m.shares(Phi, Gamma, plant.C, laws)
    monkeypatch.setattr(manoeuvre, "QUIET_S", 1e9)
    full = m.shares(Phi, Gamma, plant.C, laws)
    np.testing.assert_array_equal(early, full)


def test_a_doublet_the_feedforward_alone_cannot_fly_is_beyond_the_inputs():
    """With a 0.02/s aileron the ideal model's own feedforward sits on the rate limit through a 0.1 rad doublet: no law
    is to blame for it, and the tuning does not chase it."""
    assert manoeuvre_for(_roll(), T, {"phi": 0.1}).beyond == ()
    assert manoeuvre_for(_roll(rate_limit=0.02), T, {"phi": 0.1}).beyond == ("phi",)


def test_integral_action_follows_the_models_running_integral():
    """On a plant with the integral of phi appended, the reference of int_phi is the running integral of the model's
    phi, and the defaults are the angles and rates the plant without integrals would hold, at twice their unit's
    typical command."""
    plant = _roll()
    aug = augment(plant, ("phi",))
    assert default_manoeuvres(plant) == default_manoeuvres(aug) == {"phi": pytest.approx(0.1)}
    m = manoeuvre_for(aug, T, {"phi": 0.1})
    i_phi, phi = aug.outputs.index("int_phi"), aug.outputs.index("phi")
    Y = m.Y_m[0]
    np.testing.assert_allclose(Y[1:, i_phi], np.cumsum(Y[:-1, phi]) * T, rtol=1e-12, atol=1e-15)


def test_an_airspeed_gets_no_doublet_by_default():
    """A 2 s doublet is not an airspeed manoeuvre (its loop is slower): only angles and angular rates get one."""
    plant = DesignTriple(A=-np.eye(2), B=np.eye(2), C=np.eye(2), states=("V", "theta"), inputs=("throttle", "elevator"),
                         outputs=("V", "theta"), units={"V": "ft/s", "theta": "rad"})
    assert default_manoeuvres(plant) == {"theta": pytest.approx(0.1)}
