"""Flight tuning of the compensator design (thesis Chapter 5): K̂1, the free blocks and per-channel reaching rates.

The thesis chooses the augmented gain K̂1 = [K1 K_c1; D̃1 H̃1] (eq. 5.13) by a robust pole placement in a
region, D2 by the observer-gain approach of §5.3.1 and N by eq. C.8's trade-off. Chosen so, the F-16's
``longitudinal_att`` compensator reached at the region's rate with one rate for both channels and rode the
throttle's stops 99 % of the steps in light turbulence before diverging; the c172x's lateral one diverged at
every point flown. As the static design does (:mod:`flightsmc.smc.static_tuning`), K̂1, the free blocks
K2, K_c2 of eq. 4.60 / §5.3.1, β and one reaching rate per channel are refined here by minimising the flight
cost of :class:`~flightsmc.flight_tuning.TuningProblem` (turbulence response against each output's acceptable
RMS, actuator headroom and rate limits, disk margin, a stable sampled loop).

With D2 held at the first design's, the augmented sliding motion A11ᵈ keeps its eigenvalues at the invariant
zeros and eig(Â1 - B̂1 K̂1 Ĉ1) (eq. 5.12), which stay in the region; the compensator's own poles
eig(H) = eig(H̃1 + D2 K_c) stay in the compensator region. Inside the boundary layer the law of eq. 5.20 is
u = -(FCB)⁻¹ G_l ỹ with ỹ = [x_c; y], and x_c advances by the runner's Heun step with y held
(:meth:`~flightsmc.sampled.SurfaceLawTemplate.compensator`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..canonical import CanonicalForm
from ..errors import DesignError
from ..flight_tuning import INFEASIBLE, TuningProblem, plant_set_cost, speed_penalty, staged_search
from ..gusts import DiscreteLoop
from ..robust import PoleRegion
from ..sampled import SurfaceLawTemplate
from .compensator import augmented_plant, augmented_working_triple, split_gain
from .laws import StaticSMCLaw, reaching_k
from .static_tuning import reaching_N

__all__ = ["CompensatorGains", "TunedCompensator", "balanced", "boundary_delta", "compensator_gains",
           "compensator_loop", "tune_compensator"]


@dataclass(frozen=True)
class CompensatorGains:
    """The matrices one choice of (K̂1, K2, K_c2, D2, β, γ) gives (eq. 5.2–5.20).

    Attributes
    ----------
    K, K_c : ndarray
        Hyperplane gains K = T_m'[K1; K2], K_c = T_m'[K_c1; K_c2] (eq. 4.60).
    H, D : ndarray
        The compensator ẋ_c = H x_c + D y: H = H̃1 + D2 K_c, D = [D̃1 + D2 K, D2] T_oᵀ (eq. 5.11, 5.8).
    F, F_t : ndarray
        F = F2 [K I] T_oᵀ (eq. 4.31) and F̃ = [F2 K_c  F] (eq. 5.15, 5.19).
    A_t, B_t, C_t : ndarray
        The augmented plant of eq. 5.4.
    N, G_l : ndarray
        N = W⁺(βW + diag(γ) F̃C̃)C̃⁺ with W = F̃C̃Ã and G_l = F̃C̃ÃN + (α/2)F̃ (eq. 5.20).
    """

    K: np.ndarray
    K_c: np.ndarray
    H: np.ndarray
    D: np.ndarray
    F: np.ndarray
    F_t: np.ndarray
    A_t: np.ndarray
    B_t: np.ndarray
    C_t: np.ndarray
    N: np.ndarray
    G_l: np.ndarray


@dataclass(frozen=True)
class TunedCompensator:
    """What :func:`tune_compensator` found.

    Attributes
    ----------
    K_hat, K2, K_c2, D2 : ndarray
        In the :func:`balanced` compensator coordinates.
    F2 : ndarray
        The surface scaling of eq. 4.31, B2⁻¹ (FCB = I: one surface component, and one reaching rate, per input).
    beta : float
    gamma : (m,) ndarray
    gains : CompensatorGains
        The matrices these give.
    loop : DiscreteLoop
        Their sampled loop inside the boundary layer without the switching term (:func:`compensator_loop`).
    report : dict
        ``cost_initial``, ``cost``, ``evaluations``, ``gamma``, ``beta`` and the predicted response of ``loop``.
    """

    K_hat: np.ndarray
    K2: np.ndarray
    K_c2: np.ndarray
    D2: np.ndarray
    F2: np.ndarray
    beta: float
    gamma: np.ndarray
    gains: CompensatorGains
    loop: DiscreteLoop
    report: dict


def compensator_gains(A: np.ndarray, B: np.ndarray, C: np.ndarray, cf: CanonicalForm, K_hat: np.ndarray,
                      K2: np.ndarray, Kc2: np.ndarray, D2: np.ndarray, *, beta: float, gamma: np.ndarray,
                      alpha: float, F2: np.ndarray | None = None) -> CompensatorGains:
    """The compensator, surface and reaching matrices of one parameter choice (module notes); ``F2`` the scaling
    of eq. 4.31 and 5.15 (F = F2 [K I] T_oᵀ, F_c = F2 K_c; identity by default)."""
    K1, Kc1, D1t, H1t = split_gain(K_hat, cf.m_prime, cf.p - cf.m)
    K = cf.T_m @ np.vstack([K1, K2])
    K_c = cf.T_m @ np.vstack([Kc1, Kc2])
    H = H1t + D2 @ K_c
    D = np.hstack([D1t + D2 @ K, D2]) @ cf.T_o.T
    F = cf.F(K, F2)
    F_t = np.hstack([K_c if F2 is None else F2 @ K_c, F])
    A_t, B_t, C_t = augmented_plant(A, B, C, H, D)
    N = reaching_N(A_t, C_t, F_t, beta, gamma)
    G_l = F_t @ C_t @ A_t @ N + 0.5 * alpha * F_t
    return CompensatorGains(K=K, K_c=K_c, H=H, D=D, F=F, F_t=F_t, A_t=A_t, B_t=B_t, C_t=C_t, N=N, G_l=G_l)


def balanced(cf: CanonicalForm, C: np.ndarray, K_hat: np.ndarray, K2: np.ndarray, Kc2: np.ndarray, D2: np.ndarray,
             F2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(K̂1, K_c2, D2) in the compensator coordinates x_c = S x_c' in which each column of F_c = F2 K_c has the norm
    ‖FC‖ of the output part of the surface.

    The change of coordinates H' = S⁻¹HS, D' = S⁻¹D, F_c' = F_c S (K̂1' = blkdiag(I, S⁻¹) K̂1 blkdiag(I, S),
    K_c2' = K_c2 S, D2' = S⁻¹D2) leaves the compensator's transfer from y to s and every pole of eq. 5.12 as they
    are; but ρ of eq. 4.80 grows with ‖F̃C̃‖ and ‖ỹ‖, which do depend on the scale of x_c. Left free, a search
    drifts to |K_c| ~ 10³ (the F-16's lateral channel) and the switching term, ρ/δ at s = 0, to 145 times the
    surface: the sampled loop grew at 33 1/s.
    """
    mp, pm = cf.m_prime, cf.p - cf.m
    K1, Kc1, D1t, H1t = split_gain(K_hat, mp, pm)
    K = cf.T_m @ np.vstack([K1, K2])
    F_c = F2 @ cf.T_m @ np.vstack([Kc1, Kc2])
    target = float(np.linalg.norm(cf.F(K, F2) @ C, 2))
    cols = np.linalg.norm(F_c, axis=0)
    c = np.where(cols > 1e-12, target / np.maximum(cols, 1e-300), 1.0)
    S, S_inv = np.diag(c), np.diag(1.0 / c)
    return (np.block([[K1, Kc1 @ S], [S_inv @ D1t, S_inv @ H1t @ S]]), Kc2 @ S, S_inv @ D2)


def boundary_delta(problem: TuningProblem, g: CompensatorGains, loop: DiscreteLoop, delta: float | None,
                   boundary_sigmas: float) -> tuple[float, float | None]:
    """(δ of eq. 2.33 as the design sets it, the predicted RMS of ‖s‖ it came from): ``delta`` (and None), or
    ``boundary_sigmas`` times the predicted RMS of ‖s‖ = ‖F y + F_c x_c‖ in the design turbulence (δ at least
    1e-9, :meth:`~flightsmc.flight_tuning.TuningProblem.boundary_layer`)."""
    if delta is not None:
        return float(delta), None
    return problem.boundary_layer(loop, g.F, g.F_t[:, :g.H.shape[0]], boundary_sigmas)


def compensator_loop(B: np.ndarray, C: np.ndarray, g: CompensatorGains, T: float, kappa: float = 0.0) -> DiscreteLoop:
    """The law of eq. 5.20 inside its boundary layer as the runners step it: u = -(FCB)⁻¹ (G_l + κ F̃) [x_c; y]
    with κ = ρ(0)/δ the switching term's gain at s = 0 (eq. 5.21, 2.33), x_c by one Heun step of
    ẋ_c = H x_c + D y with y held."""
    q, m = g.H.shape[0], B.shape[1]
    gain = -np.linalg.solve(g.F @ C @ B, g.G_l + kappa * g.F_t)
    tpl = SurfaceLawTemplate.compensator(g.H, g.D, m, T)
    return DiscreteLoop(H_x=tpl.A_c, H_y=tpl.B_y, C_u=gain[:, :q], D_u=gain[:, q:], T=T)


def tune_compensator(problem: TuningProblem, cf: CanonicalForm, q: int, K_hat0: np.ndarray, K2_0: np.ndarray,
                     Kc2_0: np.ndarray, D2: np.ndarray, *, alpha: float, gamma0: float | np.ndarray, beta0: float,
                     region: PoleRegion, compensator_region: PoleRegion, max_pole: float, K_g: float,
                     K_a: float, delta: float | None, boundary_sigmas: float, evals: int = 1500,
                     restarts: int = 0, others: Sequence[TuningProblem] = ()) -> TunedCompensator:
    """Refine K̂1, K2, K_c2 (when they act), β and the rates γ from a first design (the flight tunings' search,
    :func:`~flightsmc.flight_tuning.staged_search`, ``evals`` evaluations and half as many per restart:
    deterministic, and the same on any machine). The law is scored on ``problem``'s
    plant and on each of ``others``, the costs added.

    Constraints (an infeasible cost otherwise): eig(Â1 - B̂1 K̂1 Ĉ1) in ``region`` (the assignable sliding poles,
    eq. 5.12), eig(H) in ``compensator_region`` and within ``max_pole`` (the Heun step stays accurate), every
    continuous closed-loop pole within ``max_pole`` and every reaching rate within max_pole/3 (steep penalties
    beyond those two, :func:`~flightsmc.flight_tuning.speed_penalty`), and the matched bound
    K_g < 1/k of eq. 5.22 (k = ‖F̃C̃‖ ‖(F̃C̃B̃)⁻¹‖). The cost is the worse of the loop without the switching term
    and with its gain κ = ρ(0)/δ at s = 0 (``K_a``, ``K_g``; ``delta``, or ``boundary_sigmas`` times the predicted
    RMS of ‖s‖ when None), the two ends of the boundary layer's sector.

    Returns
    -------
    TunedCompensator
    """
    t = problem.triple
    A, B, C = t.A, t.B, t.C
    m = B.shape[1]

    def boundary_gain(g: CompensatorGains, loop: DiscreteLoop) -> float:
        """κ = ρ(0)/δ of the law (eq. 4.80 with F̃C̃) and δ of :func:`boundary_delta`."""
        law = StaticSMCLaw.from_surface(g.F_t, g.G_l, g.F_t @ g.C_t, g.F @ C @ B, {"K_a": K_a, "K_g": K_g},
                                        default_delta=1.0)
        return law.rho(np.zeros(g.F_t.shape[1])) / boundary_delta(problem, g, loop, delta, boundary_sigmas)[0]

    F2 = np.linalg.inv(cf.B2)  # FCB = I: one surface component, and one reaching rate, per input
    A1h, B1h, C1h = augmented_working_triple(cf, q)
    free = cf.r > 0 and m > cf.m_prime
    sizes = [K_hat0.size, K2_0.size if free else 0, Kc2_0.size if free else 0]
    ends = np.cumsum(sizes)

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        K_hat = x[:ends[0]].reshape(K_hat0.shape)
        K2 = x[ends[0]:ends[1]].reshape(K2_0.shape) if free else K2_0
        Kc2 = x[ends[1]:ends[2]].reshape(Kc2_0.shape) if free else Kc2_0
        beta, gamma = 1.0 / (1.0 + math.exp(-float(x[ends[2]]))), np.exp(x[ends[2] + 1:])  # β in (0, 1)
        return K_hat, K2, Kc2, beta, gamma

    def cost(x: np.ndarray, factors: tuple[float, ...] | None = None, manoeuvre: bool = False) -> float:
        if not np.all(np.isfinite(x)) or abs(x[ends[2]]) > 30 or np.any(np.abs(x[ends[2] + 1:]) > 8):
            return INFEASIBLE
        K_hat, K2, Kc2, beta, gamma = unpack(x)
        viol = float(np.sum(region.violation(np.linalg.eigvals(A1h - B1h @ K_hat @ C1h))))
        try:
            K_hat, Kc2, D2_b = balanced(cf, C, K_hat, K2, Kc2, D2, F2)
            g = compensator_gains(A, B, C, cf, K_hat, K2, Kc2, D2_b, beta=beta, gamma=gamma, alpha=alpha, F2=F2)
            # A compensator state the surface no longer reads (a column of F_c that balancing could not scale up
            # to ‖FC‖) is cut off from the loop the cost scores, and its gain D from y can grow without bound
            # there: the F-16's order-1 compensator reached D = 8e11, stable on paper, and oscillated in flight.
            target = float(np.linalg.norm(g.F @ C, 2))
            if np.any(np.linalg.norm(g.F_t[:, :g.H.shape[0]], axis=0) < 1e-3 * target) or not np.all(np.isfinite(g.D)):
                return INFEASIBLE * 2.0
            comp = np.linalg.eigvals(g.H)
            viol += float(np.sum(compensator_region.violation(comp)))
            viol += max(0.0, K_g * reaching_k(g.F_t @ g.C_t, g.F @ C @ B) - 0.99)
            if viol > 0:
                return INFEASIBLE * (1.0 + viol)
            loop = compensator_loop(B, C, g, problem.T)
            gain = np.hstack([loop.C_u, loop.D_u])
            speed = max(float(np.max(np.abs(np.linalg.eigvals(g.A_t + g.B_t @ gain @ g.C_t)))),
                        float(np.max(np.abs(comp))))
            # The other end of the boundary layer's sector: the switching term's gain κ = ρ(0)/δ at s = 0, with
            # δ as the design will set it. A surface with a large compensator gain K_c has a large ‖F̃C̃‖, so a
            # large ρ(0) and κ: the sampled loop a design is verified on, and flies.
            kappa = boundary_gain(g, loop)
            loops = [loop, compensator_loop(B, C, g, problem.T, kappa)]
        except (np.linalg.LinAlgError, DesignError):
            return INFEASIBLE
        return (plant_set_cost((problem, *others), loops, factors=factors, manoeuvre=manoeuvre)
                + speed_penalty(speed, max_pole) + speed_penalty(float(np.max(gamma)), max_pole / 3))

    logit = lambda b: math.log(min(max(b, 1e-3), 1 - 1e-3) / (1 - min(max(b, 1e-3), 1 - 1e-3)))  # noqa: E731
    head = np.concatenate([K_hat0.ravel(), K2_0.ravel() if free else [], Kc2_0.ravel() if free else []])
    gamma0 = np.broadcast_to(np.asarray(gamma0, float), (m,))
    starts = [np.concatenate([head, [logit(beta0)], np.log(np.maximum(gamma0, 1e-4))])]
    starts += [np.concatenate([head, [logit(b)], np.full(m, math.log(max(gm, 1e-4)))])
               for b in (beta0, 0.5, 0.0) for gm in (float(np.max(gamma0)), 3.0, 1.0, 0.3, 0.1)]
    x, stages = staged_search(cost, starts, evals, restarts=restarts, manoeuvre=problem.manoeuvre is not None)
    K_hat, K2, Kc2, beta, gamma = unpack(x)
    K_hat, Kc2, D2 = balanced(cf, C, K_hat, K2, Kc2, D2, F2)
    g = compensator_gains(A, B, C, cf, K_hat, K2, Kc2, D2, beta=beta, gamma=gamma, alpha=alpha, F2=F2)
    loop = compensator_loop(B, C, g, problem.T)
    return TunedCompensator(K_hat=K_hat, K2=K2, K_c2=Kc2, D2=D2, F2=F2, beta=beta, gamma=gamma, gains=g, loop=loop,
                            report=stages | {"gamma": gamma.tolist(), "beta": beta, "predicted": problem.report(loop)})
