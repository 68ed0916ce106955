"""Flight tuning of the static design (thesis Chapter 4): the surface gain K and per-channel reaching rates.

Inside the boundary layer the law of eq. 4.76 is the static output feedback
u = -(FCB)⁻¹ (G_l + κF) y with G_l = FCAN + (α/2)F and κ = ρ(0)/δ. With N from the family of
:func:`~flightsmc.smc.static.design_N` generalised to one rate per channel,

.. math::  N = W^+ (β W + Γ F C) C^+, \\quad W = FCA, \\quad Γ = \\mathrm{diag}(γ_i),

the reaching dynamics are ṡ = W(I - βC⁺C)x - (Γ + α/2 + κ) s: each s_i (one per input when
FCB = I, the default F2) converges at its own rate γ_i + α/2 + κ. One common rate, as eq. C.8's
search picks it, drives a slow actuator as hard as a fast one: on the F-16 the airspeed channel
reached at 9 rad/s, 0.27 throttle per ft/s of airspeed error, and light turbulence held the throttle
at a stop or its rate limit on 98 % of the steps. Here K (the surface: the sliding poles stay in
the region), β and the rates γ_i are refined by minimising the flight cost of
:class:`~flightsmc.flight_tuning.TuningProblem` (turbulence response against each output's acceptable
RMS, actuator headroom and rate limits, disk margin, a stable sampled loop).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..canonical import CanonicalForm
from ..flight_tuning import INFEASIBLE, TuningProblem, plant_set_cost, speed_penalty, staged_search
from ..gusts import DiscreteLoop
from ..robust import PoleRegion

__all__ = ["reaching_N", "static_loop", "tune_static"]


def reaching_N(A: np.ndarray, C: np.ndarray, F: np.ndarray, beta: float, gamma: np.ndarray) -> np.ndarray:
    """N = W⁺(βW + diag(γ) FC)C⁺ of the module notes (W = FCA)."""
    W = F @ C @ A
    return np.linalg.pinv(W) @ (beta * W + np.diag(gamma) @ F @ C) @ np.linalg.pinv(C)


def static_loop(B: np.ndarray, C: np.ndarray, F: np.ndarray, G_l: np.ndarray, T: float) -> DiscreteLoop:
    """The static law inside its boundary layer (κ = 0) as a sampled loop without controller states."""
    D_u = -np.linalg.solve(F @ C @ B, G_l)
    m, p = D_u.shape
    return DiscreteLoop(H_x=np.zeros((0, 0)), H_y=np.zeros((0, p)), C_u=np.zeros((m, 0)), D_u=D_u, T=T)


def tune_static(problem: TuningProblem, cf: CanonicalForm, K0: np.ndarray, F2: np.ndarray | None, *,
                alpha: float, gamma0: float, beta0: float, region: PoleRegion, max_pole: float,
                evals: int = 1200, restarts: int = 0, others: Sequence[TuningProblem] = ()
                ) -> tuple[np.ndarray, float, np.ndarray, dict]:
    """Refine the surface gain K, β and the per-channel rates γ from a first design (the flight tunings' search
    from the best of a grid of starts, :func:`~flightsmc.flight_tuning.staged_search`, ``evals`` evaluations and
    half as many per restart: deterministic, and the same on any machine). The law is scored on ``problem``'s
    plant and on each of ``others``, the costs added.

    The assignable sliding poles eig(Ã11 - A122 K C̃1) (eq. 4.58) stay in ``region``, every
    closed-loop pole within ``max_pole`` and every reaching rate γ_i within max_pole/3 (steep penalties beyond,
    :func:`~flightsmc.flight_tuning.speed_penalty`) (the cap of
    :func:`~flightsmc.smc.static.default_reach_rate`): a loop much faster than the linearised
    actuators meets their unmodelled lags and rate limits (the c172x aileron reached at 30 rad/s
    and sat at its stops 60 % of the time in light turbulence).

    Returns
    -------
    K : ndarray
    beta : float
    gamma : (m,) ndarray
    report : dict
        ``cost_initial``, ``cost``, ``evaluations`` and the predicted response of the tuned loop.
    """
    t = problem.triple
    A, B, C = t.A, t.B, t.C
    m = B.shape[1]
    nk = K0.size

    def matrices(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        K = x[:nk].reshape(K0.shape)
        beta, gamma = 1.0 / (1.0 + math.exp(-float(x[nk]))), np.exp(x[nk + 1:])  # β in (0, 1)
        F = cf.F(K, F2)
        G_l = F @ C @ A @ reaching_N(A, C, F, beta, gamma) + 0.5 * alpha * F
        return K, F, G_l, beta, gamma

    def cost(x: np.ndarray, factors: tuple[float, ...] | None = None, manoeuvre: bool = False) -> float:
        if not np.all(np.isfinite(x)) or abs(x[nk]) > 30 or np.any(np.abs(x[nk + 1:]) > 8):
            return INFEASIBLE
        try:
            K, F, G_l, _, gamma = matrices(x)
            # The assignable sliding poles stay in the region (the invariant zeros are sliding poles
            # wherever they are, eq. 4.58).
            viol = float(np.sum(region.violation(np.linalg.eigvals(cf.A11_tilde - cf.A122 @ K @ cf.C1_tilde))))
            if cf.A11_tilde.size == 0:
                viol = 0.0
            if viol > 0:
                return INFEASIBLE * (1.0 + viol)
            loop = static_loop(B, C, F, G_l, problem.T)
        except np.linalg.LinAlgError:
            return INFEASIBLE
        speed = float(np.max(np.abs(np.linalg.eigvals(A + B @ loop.D_u @ C))))
        return (plant_set_cost((problem, *others), [loop], factors=factors, manoeuvre=manoeuvre)
                + speed_penalty(speed, max_pole) + speed_penalty(float(np.max(gamma)), max_pole / 3))

    # Starts: the first design's K with a grid of β and (common) rates; the search runs from the best.
    logit = lambda b: math.log(min(max(b, 1e-3), 1 - 1e-3) / (1 - min(max(b, 1e-3), 1 - 1e-3)))  # noqa: E731
    starts = [np.concatenate([K0.ravel(), [logit(b)], np.full(m, math.log(max(g, 1e-4)))])
              for b in (beta0, 0.5, 0.0) for g in (gamma0, 3.0, 1.0, 0.3, 0.1)]
    x, stages = staged_search(cost, starts, evals, restarts=restarts, manoeuvre=problem.manoeuvre is not None)
    K, F, G_l, beta, gamma = matrices(x)
    return K, beta, gamma, stages | {
                            "gamma": gamma.tolist(), "beta": beta,
                            "predicted": problem.report(static_loop(B, C, F, G_l, problem.T))}
