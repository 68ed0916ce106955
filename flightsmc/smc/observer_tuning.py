"""Flight tuning of the observer-based design (thesis Chapter 6): K, K_s, A22s and the injection gain.

The thesis fixes the structure (eq. 6.10, 6.14, 6.22) and leaves K (through Λ = K̃1K̃2⁻¹, with K̃2 = I),
K_s, A22s and the boundary-layer injection gain K_γ/δ free, asking only that (A, K, C) be minimum
phase and A11 - A12 K_s stable. Chosen by the regions alone (robust placement) they can fly badly:
on the F-16's (q, V) channel the default choice had an unstable compensator pole at +30 rad/s and
diverged in JSBSim at 60 Hz, and a choice tuned for margins alone chased gusts into the throttle's
rate limit. Here they are refined by minimising :meth:`~flightsmc.flight_tuning.TuningProblem.cost`
— turbulence response against each output's acceptable RMS, actuator headroom and rate limits,
simultaneous disk phase margin, a stable compensator and a stable sampled loop — worst over the
injection levels 1, ½ and 0 of the boundary layer ν ≈ -(K_γ/δ) σ: the effective gain of
σ/(‖σ‖ + δ) falls as ‖σ‖ grows, so the loop must fly at every gain of that sector, not at one.

In the boundary layer the law is linear (see :func:`observer_loop`), and its compensator's own matrix
A_c = A - B(SB)⁻¹G_l - (I - B(SB)⁻¹S) L_i C, L_i = L + K G_ν, is what the runners integrate by Heun
steps with the measurement held.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..canonical import RegularForm, observer_canonical_form, observer_coordinates
from ..flight_tuning import INFEASIBLE, TuningProblem, plant_set_cost, speed_penalty, staged_search
from ..gusts import DiscreteLoop
from .observer_equations import lyapunov_P2, observer_gain

__all__ = ["ObserverParameters", "observer_loop", "tune_observer"]


@dataclass(frozen=True)
class ObserverParameters:
    """The free parameters of the observer design and the matrices they give.

    Attributes
    ----------
    K : (n, p) ndarray
        Uncertainty distribution, CK = I (K = T_c⁻¹ [Λ; I], eq. 6.8).
    K_s : (m, n-m) ndarray
    a22 : (p,) ndarray
        A22s = diag(a22), negative.
    g : float
        Injection gain K_γ/δ of the boundary layer.
    L, S, G_l, P2, G_nu : ndarray
        Eq. 6.15, 6.28, 6.22, 6.11 and the boundary-layer injection G_ν = g K̃2ᵀ P̃2.
    K_zeros, sliding : ndarray
        eig(𝒜11) (the zeros of (A, K, C)) and eig(A11 - A12 K_s).
    """

    K: np.ndarray
    K_s: np.ndarray
    a22: np.ndarray
    g: float
    L: np.ndarray
    S: np.ndarray
    G_l: np.ndarray
    P2: np.ndarray
    G_nu: np.ndarray
    K_zeros: np.ndarray
    sliding: np.ndarray


def parameters(A: np.ndarray, B: np.ndarray, C: np.ndarray, rf: RegularForm, Lam: np.ndarray, K_s: np.ndarray,
               a22: np.ndarray, g: float, alpha: float) -> ObserverParameters:
    """The design's matrices for Λ, K_s, A22s = diag(a22) and injection gain g (steps 1–4 of the design)."""
    p = C.shape[0]
    T_c, _, _ = observer_coordinates(A, B, C)
    K = np.linalg.solve(T_c, np.vstack([Lam, np.eye(p)]))
    ocf = observer_canonical_form(A, B, C, K)
    A22s = np.diag(a22)
    P2 = lyapunov_P2(A22s)
    L = observer_gain(ocf, A22s)
    m = B.shape[1]
    S = np.hstack([K_s, np.eye(m)]) @ rf.T_r
    return ObserverParameters(K=K, K_s=K_s, a22=np.asarray(a22, float), g=float(g), L=L, S=S,
                              G_l=S @ A + 0.5 * alpha * S, P2=P2, G_nu=g * ocf.K2.T @ P2, K_zeros=ocf.zeros,
                              sliding=np.linalg.eigvals(rf.A11 - rf.A12 @ K_s))


def observer_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray, S: np.ndarray,
                  G_l: np.ndarray, G_nu: np.ndarray, T: float) -> tuple[DiscreteLoop, np.ndarray]:
    """The observer law inside its boundary layer (ν = -G_ν e_y) as the runners step it, and A_c.

    u = -(SB)⁻¹[G_l x̃ + S L_i e_y] = F_c x̃ + D_c e_y, e_y = y - C x̃, and x̃' = A_c x̃ + B_c y with
    A_c = A + B F_c - (B D_c + L_i) C, B_c = B D_c + L_i; one Heun step of length T with y held is
    x̃+ = (I + T A_c + T²A_c²/2) x̃ + (T I + T² A_c/2) B_c y.
    """
    n = A.shape[0]
    SB_inv = np.linalg.inv(S @ B)
    L_i = L + K @ G_nu
    F_c, D_c = -SB_inv @ G_l, -SB_inv @ S @ L_i
    A_c = A + B @ F_c - (B @ D_c + L_i) @ C
    B_c = B @ D_c + L_i
    H_x = np.eye(n) + T * A_c + 0.5 * T * T * A_c @ A_c
    H_y = (T * np.eye(n) + 0.5 * T * T * A_c) @ B_c
    return DiscreteLoop(H_x=H_x, H_y=H_y, C_u=F_c - D_c @ C, D_u=D_c, T=T), A_c


#: The injection levels (fractions of K_γ/δ) every tuned loop must fly at.
INJECTION_LEVELS = (1.0, 0.5, 0.0)


def tune_observer(problem: TuningProblem, rf: RegularForm, K0: np.ndarray, K_s0: np.ndarray, a22_0: Sequence[float],
                  g0: float, *, alpha: float, zero_re_max: float, sliding_re_max: float, max_pole: float,
                  evals: int = 1500, restarts: int = 0, others: Sequence[TuningProblem] = ()
                  ) -> tuple[ObserverParameters, dict]:
    """Refine (Λ, K_s, A22s, g) from a first design by the flight tunings' search on the flight cost (module notes,
    :func:`~flightsmc.flight_tuning.staged_search`).

    The zeros of (A, K, C) stay left of ``zero_re_max``, the sliding poles left of ``sliding_re_max``,
    every continuous closed-loop pole within ``max_pole``; ``evals`` cost evaluations in all (and half
    as many for each of ``restarts``), so the result depends on the inputs only, never on machine load.
    The law made from ``problem``'s triple is scored on ``problem``'s plant and on each of ``others``
    (the same channel linearised at other flight points), the costs added.

    Returns
    -------
    params : ObserverParameters
    report : dict
        ``cost`` before and after, ``evaluations``, the predicted response of the tuned loop.
    """
    t = problem.triple
    A, B, C = t.A, t.B, t.C
    n, p = t.n, t.p
    T_c, _, _ = observer_coordinates(A, B, C)
    Lam0 = (T_c @ K0)[: n - p]
    nl, nk = Lam0.size, K_s0.size
    x0 = np.concatenate([Lam0.ravel(), np.log(-np.asarray(a22_0, float) * np.ones(p)), K_s0.ravel(),
                         [math.log(max(g0, 1e-6))]])

    def unpack(x: np.ndarray) -> ObserverParameters:
        return parameters(A, B, C, rf, x[:nl].reshape(Lam0.shape), x[nl + p:nl + p + nk].reshape(K_s0.shape),
                          -np.exp(x[nl:nl + p]), float(np.exp(x[-1])), alpha)

    def cost(x: np.ndarray, factors: tuple[float, ...] | None = None, manoeuvre: bool = False) -> float:
        if not np.all(np.isfinite(x)) or np.any(np.abs(x[nl:nl + p]) > 8) or abs(x[-1]) > 12:
            return INFEASIBLE
        try:
            par = unpack(x)
        except Exception:  # noqa: BLE001 - a singular step of the search is just infeasible
            return INFEASIBLE
        viol = (max(0.0, float(np.max(par.K_zeros.real)) - zero_re_max)
                + max(0.0, float(np.max(par.sliding.real)) - sliding_re_max))
        if viol > 0:
            return INFEASIBLE * (1.0 + viol)
        made = [observer_loop(A, B, C, par.K, par.L, par.S, par.G_l, level * par.G_nu, problem.T)
                for level in INJECTION_LEVELS]
        loops = [loop for loop, _ in made]
        # The compensator's own poles and the observer error poles eig(A - L_i C) (those of the closed loop
        # besides the sliding poles and -α/2) within max_pole (a steep penalty beyond): Heun steps stay accurate.
        comp = np.linalg.eigvals(np.stack([A_c for _, A_c in made]))
        obs = np.linalg.eigvals(np.stack([A - (par.L + level * par.K @ par.G_nu) @ C for level in INJECTION_LEVELS]))
        speed = max(float(np.max(np.abs(comp))), float(np.max(np.abs(obs))))
        unstable = max(float(np.max(comp.real)), 0.0)
        return (plant_set_cost((problem, *others), loops, controller_unstable=unstable, factors=factors,
                               manoeuvre=manoeuvre)
                + speed_penalty(speed, max_pole))

    # Start from the first design's K, K_s and A22s, with the injection gain of least cost among a few
    # decades (the first design's δ is chosen for speed, not for flight: its gain can be far too high).
    starts = [np.concatenate([x0[:-1], [math.log(gs)]]) for gs in (g0, 1.0, 0.3, 3.0, 0.1, 10.0, 0.01)]
    x, stages = staged_search(cost, starts, evals, restarts=restarts, manoeuvre=problem.manoeuvre is not None)
    par = unpack(x)
    loop, _ = observer_loop(A, B, C, par.K, par.L, par.S, par.G_l, par.G_nu, problem.T)
    return par, stages | {"predicted": problem.report(loop)}
