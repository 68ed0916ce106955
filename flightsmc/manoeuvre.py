"""A manoeuvre on the sampled loop with its inputs' limits: a doublet of a held output, flown linear but for the
limits, as the runners fly it.

The loop that meets its margins in turbulence can still ride its actuators' limits on a large command: a saturated
high-gain loop limit-cycles on its rate limits (the 737's default static lateral design in a 0.1 rad bank
doublet: the aileron rate-limited on 85 % of the steps, in flight as here). The turbulence's covariances cannot see
it, because the limits are what makes it; so the doublet is stepped through the limits here, for the requirement
table (:func:`~flightsmc.requirements.requirement_table`) and for the tuning that must avoid it
(:class:`~flightsmc.flight_tuning.TuningProblem`).

Each step: the ideal model's output y_m and feedforward U_ff (the runners' LQR model of the held outputs,
:func:`~flightsmc.ideal_model.lqr_ideal_model`, each input weighed by a quarter of its range and the demand seen
through the command lag), the law on the error e = y_m - y (u = U_ff - C_c x_c - D_c e,
x_c' = A_c x_c + B_c e), each command moved at most its rate limit × T and clipped to its limits from trim, the
plant held over T (Φ, Γ). A doublet the feedforward alone cannot fly inside the limits asks more than the inputs
have; :attr:`Manoeuvre.beyond` names it, and no law is blamed for it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .defaults import COMMAND_LAG_S, MODEL_INPUT_SHARE
from .errors import DesignError
from .ideal_model import lqr_ideal_model, unit_scale
from .integral import INTEGRAL_PREFIX, default_integral_outputs, plant_of
from .safe_io import expect
from .triple import DesignTriple

__all__ = ["MANOEUVRE_POSITION_SHARE", "MANOEUVRE_RATE_SHARE", "Manoeuvre", "checked_manoeuvre", "default_manoeuvres",
           "manoeuvre_for"]

#: Largest share of a manoeuvre's steps an input may spend at its position limit [-].
MANOEUVRE_POSITION_SHARE = 0.05
#: Largest share of a manoeuvre's steps an input may spend at its rate limit [-].
MANOEUVRE_RATE_SHARE = 0.10
#: The doublet: +amplitude from 2 s, -amplitude from 4 s, 0 from 6 s, flown for 20 s [s].
DOUBLET_S, MANOEUVRE_S = (2.0, 4.0, 6.0), 20.0
#: Width of the ramp by which a soft count (:meth:`Manoeuvre.shares` ``soft``) takes a step as limited, up to each
#: limit from this share inside it: of the rate limit's step, or of the position range [-].
SOFT_WIDTH = 0.1
#: How long after the doublet no input may come near a limit for the loop to be taken as settled [s].
QUIET_S = 2.0


def checked_manoeuvre(given: Any, what: str) -> dict[str, float]:
    """``given`` (``what`` names it in the message) as a mapping of output name to doublet amplitude, each a finite
    number > 0 in the output's unit.

    Raises
    ------
    DesignError
        If it is not a mapping, a name is not a string or an amplitude is not a finite number > 0.
    """
    expect(given, Mapping, what, DesignError, hint="a mapping like {'phi': 0.2}; {} for none")
    out = {}
    for k, v in given.items():
        if not isinstance(k, str) or isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                math.isfinite(v) and v > 0):
            raise DesignError(f"{what} of {k!r} must be a finite number > 0 (its doublet amplitude in the output's "
                              f"unit), got {v!r}")
        out[k] = float(v)
    return out


def default_manoeuvres(triple: DesignTriple) -> dict[str, float]:
    """The doublet amplitude of each angle or angular rate integral action would hold
    (:func:`~flightsmc.integral.default_integral_outputs` of the plant without integrals): twice its unit's typical
    command (:func:`~flightsmc.ideal_model.unit_scale`: 0.1 rad, 0.1 rad/s). An airspeed's loop is slower than a
    2 s doublet, and the limit cycles a manoeuvre finds are the fast loops' (a speed doublet is asked by name);
    none when no output can be held."""
    base, _ = _without_integrals(triple)
    try:
        held = default_integral_outputs(base)
    except DesignError:
        return {}
    return {o: 2.0 * unit_scale(base.units.get(o, "")) for o in held if "rad" in base.units.get(o, "")}


def _without_integrals(plant: DesignTriple) -> tuple[DesignTriple, dict[str, str]]:
    """(the plant without the integrals of integral action, each integral's output name to the output it
    integrates)."""
    integrals = {o: o[len(INTEGRAL_PREFIX):] for o in plant.outputs
                 if o.startswith(INTEGRAL_PREFIX) and o in plant.states and o[len(INTEGRAL_PREFIX):] in plant.outputs}
    return (plant_of(plant, list(integrals.values())) if integrals else plant), integrals


@dataclass(frozen=True)
class Manoeuvre:
    """The doublets of a plant at one controller rate, ready to fly on any law.

    Attributes
    ----------
    outputs : tuple of str
        The output of each doublet, in order.
    amplitudes : tuple of float
        Each doublet's amplitude, in the output's unit.
    Y_m, U_ff : ndarray
        The ideal model's outputs (D, steps + 1, p) and feedforward (D, steps + 1, m) of each doublet.
    lo, hi : ndarray
        Each input's limits from trim (m,).
    step_max : ndarray
        Each input's largest move in one step, its rate limit × T (m,).
    beyond : tuple of str
        The doublets whose feedforward alone is at a limit on more than the allowed share of the steps.
    """

    outputs: tuple[str, ...]
    amplitudes: tuple[float, ...]
    Y_m: np.ndarray
    U_ff: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    step_max: np.ndarray
    beyond: tuple[str, ...]

    @property
    def flyable(self) -> tuple[str, ...]:
        """The doublets not :attr:`beyond` the inputs: those a law can be blamed for."""
        return tuple(o for o in self.outputs if o not in self.beyond)

    def shares(self, Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray, laws: Sequence[Sequence[np.ndarray]], *,
               soft: bool = False, only: Sequence[str] | None = None) -> np.ndarray:
        """(position-limited, rate-limited) share of the steps of each input in each doublet flown by each law,
        (L, D, m, 2); a loop that diverges counts every step as limited.

        Parameters
        ----------
        Phi, Gamma, C : ndarray
            The plant held over T and its outputs.
        laws : sequence of (A_c, B_c, C_c, D_c)
            The linearised laws (one controller size), on the error y_m - y.
        soft : bool
            Count a step by how near the limit it is, from 0 at :data:`SOFT_WIDTH` of the limit's step or range
            inside it to 1 at the limit: a share the tuning's search can follow, at least the hard count.
        only : sequence of str, optional
            The doublets flown (default all), by output name.
        """
        pick = [i for i, o in enumerate(self.outputs) if only is None or o in only]
        Y_m, U_ff = self.Y_m[pick], self.U_ff[pick]
        return np.stack([self._fly(Phi, Gamma, C, *(np.asarray(M, float) for M in law), Y_m, U_ff, soft)
                         for law in laws])

    def _fly(self, Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray, A_c: np.ndarray, B_c: np.ndarray,
             C_c: np.ndarray, D_c: np.ndarray, Y_m: np.ndarray, U_ff: np.ndarray, soft: bool) -> np.ndarray:
        """:meth:`shares` of one law, every doublet at once: z = [x; x_c], the demand K z + d_k and
        z' = A z + B u + w_k, with what the model gives (d_k = U_ff - D_c y_m, w_k = [0; B_c y_m]) made up front.
        Once the doublet is over and no input has come near a limit for :data:`QUIET_S`, the loop is linear and
        decaying: the steps left count as free and are not stepped."""
        n, nc, m = Phi.shape[0], A_c.shape[0], Gamma.shape[1]
        K = np.hstack([D_c @ C, -C_c])
        A = np.block([[Phi, np.zeros((n, nc))], [-B_c @ C, A_c]])
        B = np.vstack([Gamma, np.zeros((nc, m))])
        d = U_ff - Y_m @ D_c.T
        w = np.concatenate([np.zeros((*Y_m.shape[:2], n)), Y_m @ B_c.T], axis=2)
        D, n_steps = Y_m.shape[0], Y_m.shape[1] - 1
        z, u = np.zeros((D, n + nc)), np.zeros((D, m))
        steps, moves = np.zeros((n_steps, D, m)), np.zeros((n_steps, D, m))
        s, lo, hi, KT, AT, BT = self.step_max, self.lo, self.hi, K.T, A.T, B.T
        near_s, near_lo, near_hi = (1.0 - SOFT_WIDTH) * s, lo + SOFT_WIDTH * (hi - lo), hi - SOFT_WIDTH * (hi - lo)
        T = MANOEUVRE_S / n_steps
        quiet, check = int(round(QUIET_S / T)), int(round(1.0 / T))
        free_from = int(round(DOUBLET_S[-1] / T)) + quiet
        for k in range(n_steps):
            step = steps[k] = d[:, k] + z @ KT - u
            moved = moves[k] = u + np.minimum(np.maximum(step, -s), s)
            u = np.minimum(np.maximum(moved, lo), hi)
            z = z @ AT + u @ BT + w[:, k + 1]
            if k >= free_from and k % check == 0:
                window = slice(k + 1 - quiet, k + 1)
                if not np.all(np.isfinite(z)):
                    break
                if (np.all(np.abs(steps[window]) < near_s)
                        and np.all((moves[window] > near_lo) & (moves[window] < near_hi))):
                    break
        if soft:  # ramped from SOFT_WIDTH inside each limit to the limit: at least the hard count
            at = np.stack([np.clip(np.maximum(moves - near_hi, near_lo - moves) / (SOFT_WIDTH * (hi - lo)), 0.0,
                                   1.0).sum(axis=0),
                           np.clip((np.abs(steps) - near_s) / (SOFT_WIDTH * s), 0.0, 1.0).sum(axis=0)], axis=-1)
        else:
            at = np.stack([((moves < lo) | (moves > hi)).sum(axis=0), (np.abs(steps) > s).sum(axis=0)], axis=-1)
        shares = at / float(n_steps)
        shares[~np.all(np.isfinite(z), axis=1)] = 1.0
        return shares


def _limited(U: np.ndarray, lo: np.ndarray, hi: np.ndarray, step_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position-limited, rate-limited) share of the steps of each input of a demand U (steps + 1, m) left alone."""
    return (np.mean((U[1:] < lo) | (U[1:] > hi), axis=0), np.mean(np.abs(np.diff(U, axis=0)) > step_max, axis=0))


def manoeuvre_for(plant: DesignTriple, T: float, amplitudes: Mapping[str, float]) -> Manoeuvre | None:
    """The doublets of ``amplitudes`` (output name to amplitude) on ``plant`` at the step T [s] (module notes), with
    the ideal model of all their outputs together, built on the plant without the integrals of integral action (whose
    references are the model's running integrals); None when there are none or no ideal model holds them. The plant's
    ``operating_point`` gives each input's limits (``input_limits``, ``u0``) and rate limit (``input_rate_limits``)."""
    if not amplitudes:
        return None
    op = plant.operating_point
    limits, rates = op["input_limits"], op["input_rate_limits"]
    base, integrals = _without_integrals(plant)
    try:
        model = lqr_ideal_model(base, tuple(amplitudes), input_scale={
            u: MODEL_INPUT_SHARE * (limits[u][1] - limits[u][0]) for u in plant.inputs}).with_command_lag(COMMAND_LAG_S)
    except DesignError:  # no ideal model holds these outputs together: nothing to fly
        return None
    rows = [base.outputs.index(integrals.get(o, o)) for o in plant.outputs]
    summed = np.array([o in integrals for o in plant.outputs])
    u0 = np.asarray(op.get("u0", [0.0] * plant.m), dtype=float)
    lo = np.array([limits[u][0] for u in plant.inputs]) - u0
    hi = np.array([limits[u][1] for u in plant.inputs]) - u0
    step_max = np.array([float(rates[u]) for u in plant.inputs]) * T
    n = int(round(MANOEUVRE_S / T))
    t = np.arange(n + 1) * T
    up, down, end = DOUBLET_S
    shape = ((t >= up) & (t < down)).astype(float) - ((t >= down) & (t < end))
    Y, U, beyond = [], [], []
    for o, a in amplitudes.items():
        R = np.zeros((n + 1, len(model.tracked)))
        R[:, model.tracked.index(o)] = float(a) * shape
        Y_base, U_ff = model.trajectory(R, T)
        Y_m = Y_base[:, rows]  # the integrals of integral action follow the model's running integrals
        Y_m[:, summed] = np.vstack([np.zeros((1, int(summed.sum()))), np.cumsum(Y_m[:-1, summed], axis=0) * T])
        Y.append(Y_m)
        U.append(U_ff)
        pos, rate = _limited(U_ff, lo, hi, step_max)
        if np.any(pos > MANOEUVRE_POSITION_SHARE) or np.any(rate > MANOEUVRE_RATE_SHARE):
            beyond.append(o)
    return Manoeuvre(outputs=tuple(amplitudes), amplitudes=tuple(float(a) for a in amplitudes.values()),
                     Y_m=np.stack(Y), U_ff=np.stack(U), lo=lo, hi=hi, step_max=step_max, beyond=tuple(beyond))
