"""Static output-feedback sliding-mode design (thesis Chapter 4, §4.4–4.8).

Design procedure (§4.8):

1. canonical form and working triple (Ã11, B̃1, C̃1) (:mod:`flightsmc.canonical`);
2. robust output feedback K1 placing the assignable sliding poles in a region
   (:func:`flightsmc.robust.place_output_feedback`), K = T_m'[K1; K2] (eq. 4.60); the free
   block K2 and K1 are then polished so that the whole sliding matrix A11ˢ = A11 - A12 K C1
   (eq. 4.29), invariant zeros included, is as normal as possible — the thesis sets K2 = 0;
3. F = F2 [K I] T_oᵀ (eq. 4.31);
4. N trading λmax(L(N)) against ‖N‖ (eq. 4.81, C.8) with the fastest closed-loop pole bounded;
5. ρ of eq. 4.80 with the limit K_g < 1/k checked, and the boundary layer δ of eq. 2.33.

The sampled loop at ``controller_hz`` (:mod:`flightsmc.sampled`: the plant held over T, the law inside its
boundary layer as the runner steps it) is a constraint of step 4: only an N whose sampled loop meets
its requirement is feasible.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

from ..analysis import analyze, complex_pairs, require_regular_form_assumptions
from ..canonical import CanonicalForm, canonical_form
from ..defaults import DEFAULT_MAX_POLE
from ..errors import DesignError, StructureError
from ..flight_tuning import FlightTuningOptions, check_tuning_extras
from ..robust import DEFAULT_REGION, PoleRegion, eigenvector_condition, place_output_feedback, robustness_measures
from ..sampled import (
    DEFAULT_CONTROLLER_HZ,
    SampledRequirement,
    SurfaceCheck,
    SurfaceLawTemplate,
    SurfaceSampling,
    check_rate,
)
from ..smcdesign import SMCDesign
from ..triple import DesignTriple
from .laws import StaticSMCLaw, check_matched_bound, reaching_k

__all__ = [
    "StaticOptions",
    "design_static",
    "design_N",
    "reachability_matrix",
    "reachability_lambda_max",
    "closed_loop_matrix",
    "runtime_law",
]



@dataclass(frozen=True)
class StaticOptions(FlightTuningOptions):
    """Options of the static design (all have defaults suited to a 100 Hz flight controller).

    Attributes
    ----------
    region : PoleRegion
        Where the assignable sliding poles go.
    alpha : float
        Convergence rate α of eq. 4.77 (≥ 0).
    delta : float, optional
        Boundary-layer constant δ of eq. 2.33 (> 0); when None, ``boundary_sigmas`` times the
        predicted RMS of ‖s‖ in the design turbulence after flight tuning, else 0.01.
    K_f, K_g, K_a : float
        Uncertainty bounds of eq. 4.5 used by ρ (eq. 4.80).
    rho_N : float
        Weight ρ on ‖N‖₂ in J(N) = λmax(L(N)) + ρ‖N‖ (eq. C.8).
    max_pole : float
        Bound on |λ| of the linear closed loop A - B(FCB)⁻¹G_l C [rad/s].
    seed : int
        Seed of the robust placement's multi-start.
    reach_rate : float, optional
        Least rate γ + α/2 of the reaching dynamics [1/s]; default three times the fastest
        sliding pole (|λ|), capped at max_pole / 3.
    F2 : {"inverse_B2", "identity"}
        The scaling F2 of eq. 4.31. It moves no sliding pole; ``inverse_B2`` (default) gives
        FCB = I, which minimises k = ||FC|| ||(FCB)⁻¹|| over the two choices and so admits the
        largest matched-uncertainty bound K_g < 1/k (eq. 4.80) on badly scaled inputs; the thesis
        takes ``identity``.
    controller_hz : float or None
        Rate [Hz] the law runs at (zero-order hold): the N search keeps only gains whose sampled loop
        meets :class:`~flightsmc.sampled.SampledRequirement` at this rate, and the flight tuning is
        made at it. ``None``: a continuous-time design with no sampled constraint and no flight tuning
        (the thesis's own setting; :func:`flightsmc.methods.design` gives every design its default
        rate, since its designs must fly).
    flight_tuning : bool
        Refine the surface gain K, β and one reaching rate per channel for flight
        (:mod:`flightsmc.smc.static_tuning`) when the triple has a flight condition.
    turbulence : {"light", "moderate", "severe"}
        The turbulence the flight tuning designs for.
    output_scale : mapping, optional
        Acceptable RMS of each output in that turbulence (:class:`~flightsmc.flight_tuning.FlightObjective`).
    tuning_evals : int
        Cost evaluations of the flight tuning.
    tuning_restarts, effectiveness, tuning_plants
        As :class:`~flightsmc.smc.observer.ObserverOptions`: restarts of the tuning's last stage, the
        effectiveness factors it scores, and linearisations at the other flight points it also scores.
    complementary : mapping, optional
        Air-data outputs (``{"V": 0.1}``) the law reads through a complementary filter of that crossover
        [rad/s] (air data below it, inertial speed above: gusts are not chased); the design records it
        in ``info["complementary"]`` and the flight runners apply it.
    sensor_noise : mapping, optional
        RMS of the white noise on each measured output (``{"theta": 0.0005}``) that the flight tuning
        charges the law for (:class:`~flightsmc.flight_tuning.FlightObjective`).
    boundary_sigmas : float
        See ``delta``.
    decay_rate : float, optional
        Least decay rate [1/s] of the tuned sampled loop (default
        :func:`~flightsmc.flight_tuning.tuning_decay_rate`: 0.02 with integral action, 0.01 without).
    """

    region: PoleRegion | None = None
    alpha: float = 0.0
    delta: float | None = None
    K_f: float = 1e-3
    K_g: float = 1e-3
    K_a: float = 1e-3
    rho_N: float = 1e-3
    max_pole: float = DEFAULT_MAX_POLE
    seed: int = 0
    reach_rate: float | None = None
    F2: str = "inverse_B2"
    controller_hz: float | None = DEFAULT_CONTROLLER_HZ
    tuning_evals: int = 1200

    def __post_init__(self) -> None:
        if self.controller_hz is not None:
            check_rate(self.controller_hz)
        if self.F2 not in ("inverse_B2", "identity"):
            raise DesignError(f"F2 must be 'inverse_B2' or 'identity', got {self.F2!r}")
        for name in ("alpha", "K_f", "K_g", "K_a", "rho_N"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise DesignError(f"{name} must be a finite number >= 0, got {value}")
        if self.delta is not None and not (np.isfinite(self.delta) and self.delta > 0):
            raise DesignError(f"delta (boundary layer of eq. 2.33) must be > 0, got {self.delta}")
        if not (isinstance(self.tuning_evals, int) and 0 <= self.tuning_evals <= 100000):
            raise DesignError(f"tuning_evals must be an integer in [0, 100000], got {self.tuning_evals!r}")
        check_tuning_extras(self)
        if self.reach_rate is not None and not (np.isfinite(self.reach_rate) and self.reach_rate >= 0):
            raise DesignError(f"reach_rate must be a finite number >= 0 1/s, got {self.reach_rate}")
        if not (np.isfinite(self.max_pole) and self.max_pole > 0):
            raise DesignError(f"max_pole must be > 0 rad/s, got {self.max_pole}")


def reachability_matrix(F: np.ndarray, C: np.ndarray, A: np.ndarray, N: np.ndarray,
                        alpha: float) -> np.ndarray:
    """L(N) = (FC)ᵀ [FCA(I - NC) - (α/2) FC] of eq. 4.81 (not symmetrised)."""
    FC = F @ C
    n = A.shape[0]
    return FC.T @ (FC @ A @ (np.eye(n) - N @ C) - 0.5 * alpha * FC)


def reaching_obstruction(F: np.ndarray, C: np.ndarray, A: np.ndarray) -> float:
    """‖FCA V‖ / ‖FCA‖ with V an orthonormal basis of ker C: 0 iff L(N) ≤ 0 (eq. 4.81) is attainable.

    For x ∈ ker C, xᵀL(N)x = 0 and L(N)x = (FC)ᵀFCA x whatever N is, so a direction y with
    FCy = FCAx gives (x + εy)ᵀL(N)(x + εy) = ε‖FCAx‖² + O(ε²) > 0: λmax(L(N)) ≤ 0 for some N
    requires FCA to vanish on ker C. Conversely, when it does (FCA = XC) and FCA has full row
    rank, N with FCA N = X - (α/2 + c)F for any c ≥ 0 makes FCA(I - NC) - (α/2)FC = -c FC and
    L(N) = -c (FC)ᵀFC ≤ 0. A positive value is a property of the triple and surface, not of N.
    """
    V = sla.null_space(C)
    W = F @ C @ A
    scale = float(np.linalg.norm(W, 2))
    if V.size == 0 or scale == 0.0:
        return 0.0
    return float(np.linalg.norm(W @ V, 2)) / scale


def reachability_lambda_max(F: np.ndarray, C: np.ndarray, A: np.ndarray, N: np.ndarray, alpha: float) -> float:
    """λmax of the symmetric part of L(N) (eq. 4.81, :func:`reachability_matrix`): ≤ 0 when the reachability
    condition holds."""
    L = reachability_matrix(F, C, A, N, alpha)
    return float(np.linalg.eigvalsh(0.5 * (L + L.T))[-1])


def closed_loop_matrix(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray,
                       G_l: np.ndarray) -> np.ndarray:
    """A - B(FCB)⁻¹G_l C: the linear part of the closed loop under eq. 4.76."""
    return A - B @ np.linalg.solve(F @ C @ B, G_l @ C)


def design_N(A: np.ndarray, B: np.ndarray, C: np.ndarray, F: np.ndarray, *, alpha: float,
             rho_N: float, max_pole: float, min_rate: float = 0.0,
             sampled: SurfaceCheck | None = None) -> dict[str, object]:
    """Design N for the reaching law (eq. 4.76, 4.81) by the trade-off of eq. C.8.

    L(N) ≤ 0 holds exactly only when FCA(I - NC) maps ker(FC) to zero. With W = FCA, the
    family N(β, γ) = W⁺(βW + γ FC)C⁺ gives FCA(I - NC) = W(I - βC⁺C) - γ FC, so that
    λmax(L(N)) decays like 1/γ while ‖N‖ and the fastest closed-loop pole grow like γ; β = 1
    cancels the measured part of W (smallest λmax), β = 0 keeps the gain small.
    (β, γ) are chosen to minimise J = λmax(L) + ρ‖N‖₂ (eq. C.8) over those that keep
    A - B(FCB)⁻¹G_l C Hurwitz with every |λ| ≤ max_pole, and with the reaching rate
    γ + α/2 of ṡ ≈ -(γ + α/2)s at least ``min_rate`` [1/s] (without it, a plant whose outputs
    span the state would get L(N) ≤ 0 for any γ > 0 and the cheapest, slowest, γ would win).
    N = 0 is a candidate when α/2 alone meets ``min_rate``. With ``sampled``, a candidate is feasible
    only if the sampled loop of its law (:class:`~flightsmc.sampled.SurfaceCheck`) meets its requirement
    and keeps half the decay rate of its continuous loop (:meth:`~flightsmc.sampled.SurfaceCheck.bound`).

    Returns
    -------
    dict
        ``N``, ``G_l``, ``beta``, ``gamma``, ``lambda_max_L``, ``N_norm``, ``closed_loop_poles``, ``J``,
        ``L_obstruction`` (:func:`reaching_obstruction`: > 0 means no N at all gives L(N) ≤ 0),
        ``sampled_spectral_radius`` (None without ``sampled``).

    Raises
    ------
    DesignError
        If no candidate is feasible; the message says which constraint none met.
    """
    n, p = A.shape[0], C.shape[0]
    FC = F @ C
    W = FC @ A
    W_pinv = np.linalg.pinv(W)
    C_pinv = np.linalg.pinv(C)
    N0 = W_pinv @ W @ C_pinv
    N1 = W_pinv @ FC @ C_pinv

    def evaluate(N: np.ndarray) -> dict[str, object]:
        G_l = F @ C @ A @ N + 0.5 * alpha * F
        Acl = closed_loop_matrix(A, B, C, F, G_l)
        poles = np.linalg.eigvals(Acl)
        lam = reachability_lambda_max(F, C, A, N, alpha)
        N_norm = float(np.linalg.norm(N, 2)) if N.size else 0.0
        continuous = bool(np.all(poles.real < 0) and np.max(np.abs(poles)) <= max_pole)
        radius = sampled.radius(G_l) if sampled is not None and continuous else None
        ok = continuous and (radius is None or radius <= sampled.bound(poles))
        return {"N": N, "G_l": G_l, "lambda_max_L": lam, "N_norm": N_norm, "closed_loop_poles": poles,
                "J": lam + rho_N * N_norm, "feasible": ok, "continuous": continuous,
                "sampled_spectral_radius": radius}

    best = evaluate(np.zeros((n, p)))
    best["gamma"], best["beta"] = 0.0, 0.0
    if not best["feasible"] or 0.5 * alpha < min_rate:
        best["J"] = np.inf
    g_min = max(min_rate - 0.5 * alpha, 1e-4)
    candidates = []
    for beta in (1.0, 0.5, 0.0):
        for g in np.geomspace(g_min, max(max_pole * 4, 2 * g_min), 97):
            ev = evaluate(beta * N0 + g * N1)
            ev["gamma"], ev["beta"] = float(g), beta
            candidates.append(ev)
            if ev["feasible"] and ev["J"] < best["J"]:
                best = ev
    if not np.isfinite(best["J"]):
        hurwitz = [e for e in candidates if np.all(e["closed_loop_poles"].real < 0)]
        fit = [e for e in candidates if e["continuous"]]
        if sampled is not None and fit:
            req = sampled.requirement
            near = min(fit, key=lambda e: float(e["sampled_spectral_radius"]) / sampled.bound(e["closed_loop_poles"]))
            raise DesignError(
                f"no reaching gain N keeps the sampled loop at controller_hz={req.hz:g} Hz stable enough: of the "
                f"gains whose continuous loop is Hurwitz within max_pole={max_pole:g} rad/s, the nearest has "
                f"spectral radius {float(near['sampled_spectral_radius']):.6g} where "
                f"{sampled.bound(near['closed_loop_poles']):.6g} is required ({req.text()}, and half the "
                "continuous loop's slowest decay kept); raise controller_hz, lower max_pole, raise delta "
                "(a smaller boundary-layer gain rho(0)/delta), or move the sliding poles closer to the origin"
            )
        if hurwitz:
            slowest = min(float(np.max(np.abs(e["closed_loop_poles"]))) for e in hurwitz)
            found = f"Hurwitz candidates exist but their fastest pole is at least {slowest:.3g} rad/s"
        else:
            least = min(float(np.max(e["closed_loop_poles"].real)) for e in candidates)
            found = f"no candidate is Hurwitz (least unstable: max Re = {least:.3g})"
        raise DesignError(
            "no reaching gain N keeps the linear closed loop A - B(FCB)^-1 G_l C Hurwitz with "
            f"|poles| <= max_pole={max_pole:g} rad/s ({found}); raise max_pole, raise alpha, or "
            "move the sliding poles left"
        )
    if best["gamma"] > 0:
        g_lo, g_hi, beta = max(best["gamma"] / 1.1, g_min), best["gamma"] * 1.1, best["beta"]

        def J_of(logg: float) -> float:
            ev = evaluate(beta * N0 + np.exp(logg) * N1)
            return float(ev["J"]) if ev["feasible"] else 1e300

        res = so.minimize_scalar(J_of, bounds=(np.log(g_lo), np.log(g_hi)), method="bounded",
                                 options={"xatol": 1e-4})
        if res.fun < best["J"]:
            best = evaluate(beta * N0 + np.exp(res.x) * N1)
            best["gamma"], best["beta"] = float(np.exp(res.x)), beta
    best.pop("feasible")
    best.pop("continuous")
    best["L_obstruction"] = reaching_obstruction(F, C, A)
    return best


def default_reach_rate(sliding_poles: np.ndarray, opts: StaticOptions) -> float:
    """The reaching-rate bound: ``opts.reach_rate`` or 3 max|λ_sliding| capped at max_pole/3."""
    if opts.reach_rate is not None:
        return float(opts.reach_rate)
    fastest = float(np.max(np.abs(sliding_poles))) if np.size(sliding_poles) else 1.0
    return min(3.0 * fastest, opts.max_pole / 3.0)


#: Schur departure from normality MS (§4.6.2, ‖strict upper triangle of the Schur form‖ / ‖A‖) up to which a
#: sliding matrix counts as normal: an exactly normal placement carried through the canonical coordinates keeps MS
#: at rounding level (1e-9 on the c172x's lateral channel).
NORMAL_MS = 1e-6


def _polish_K(cf: CanonicalForm, K0: np.ndarray, region: PoleRegion, *, gain_weight: float,
              max_evals: int = 1200) -> np.ndarray:
    """Refine K so that A11ˢ = A11 - A12 K C1 (zeros included) is as normal as possible.

    Minimises log K(W) of A11ˢ + gain_weight ‖K‖_F² / max(‖K0‖_F, 1)² with the assignable poles
    eig(Ã11 - A122 K C̃1) kept inside ``region`` (Nelder–Mead restarts, ``max_evals`` cost
    evaluations in all, so that the result depends on the inputs only, never on machine load);
    returns K0 if nothing better is found, and at once when A11ˢ is already normal (its Schur departure MS of §4.6.2
    at most :data:`NORMAL_MS`: the optimum, where the gain term alone would walk the poles onto the region's
    boundary and K(W) of a repeated pole is whatever basis the eigensolver returns, so that rounding decides).
    The free block K2 of eq. 4.60, which the thesis sets to zero, is part of the search: it moves no pole but
    changes the eigenvectors.
    """
    m, q = K0.shape
    if K0.size == 0 or cf.n - cf.m == 1 or robustness_measures(cf.sliding_matrix(K0)).MS <= NORMAL_MS:
        return K0
    A11t, A122, C1t = cf.A11_tilde, cf.A122, cf.C1_tilde
    K0_norm2 = max(float(np.sum(K0**2)), 1.0)
    best = {"J": np.inf, "k": K0.ravel().copy()}

    def cost(k: np.ndarray) -> float:
        K = k.reshape(m, q)
        if A11t.size:
            viol = region.violation(np.linalg.eigvals(A11t - A122 @ K @ C1t))
            if np.any(viol > 0):
                return 1e6 * (1.0 + float(np.sum(viol)))
        kw = eigenvector_condition(cf.sliding_matrix(K))
        J = float(np.log(kw) + gain_weight * np.sum(K**2) / K0_norm2) if np.isfinite(kw) else 1e6
        if J < best["J"]:
            best["J"], best["k"] = J, k.copy()
        return J

    cost(K0.ravel())
    per_run = max(max_evals // 3, 50)
    for _ in range(3):
        J_before = best["J"]
        so.minimize(cost, best["k"], method="Nelder-Mead",
                    options={"maxfev": per_run, "xatol": 1e-8, "fatol": 1e-10})
        if best["J"] > J_before - 1e-9:
            break
    return best["k"].reshape(m, q)


def _whole_sliding_matrix_search(cf: CanonicalForm, K: np.ndarray, region: PoleRegion, *,
                                 seed: int) -> tuple[np.ndarray, str]:
    """Also place the whole sliding matrix A11ˢ = A11 - A12 K C1 (zeros included) when the zeros
    lie in the region, and keep whichever K gives the better-conditioned A11ˢ.

    The zeros do not move with K (eq. 4.58), so when they are inside the region the triple
    (A11, A12, C1) is itself a valid placement problem whose optimum accounts for how the zeros'
    eigenvectors couple with the assigned ones, which the working triple alone cannot see.
    """
    if K.size == 0 or cf.n - cf.m < 2 or (cf.r and not region.contains(cf.invariant_zeros)):
        return K, "working triple"
    try:
        whole = place_output_feedback(cf.A11, cf.A12, cf.C1, region, seed=seed)
    except DesignError:
        return K, "working triple"
    if eigenvector_condition(cf.sliding_matrix(whole.K)) < eigenvector_condition(cf.sliding_matrix(K)):
        return whole.K, f"whole sliding matrix ({whole.method})"
    return K, "working triple"


def design_static(triple: DesignTriple, options: StaticOptions | None = None, *,
                  sampling: SurfaceSampling | None = None) -> SMCDesign:
    """Static output-feedback sliding-mode design of thesis Chapter 4.

    Parameters
    ----------
    triple : DesignTriple
        Plant (A, B, C); D is ignored (the law is designed for y = Cx).
    options : StaticOptions, optional
    sampling : SurfaceSampling, optional
        The sampled loop the N search must keep within its requirement; default the law of eq. 4.76
        on ``triple`` at ``options.controller_hz`` (none when that is None). A design that flies the
        surface inside another law (model following) passes its own.

    Returns
    -------
    SMCDesign
        ``method="static"`` with matrices ``F``, ``G_l``, ``N``, ``K``, ``T``.

    Raises
    ------
    StructureError
        If the triple is uncontrollable, rank(CB) < m, has zeros outside the open left half
        plane, or fails Kimura–Davison on the working triple; the message names the condition
        and the method to try instead.
    RegionError
        If the region is empty or the working triple cannot reach it.
    DesignError
        If no N keeps the closed loop Hurwitz or K_g ≥ 1/k.
    """
    opts = options or StaticOptions()
    region = opts.region if opts.region is not None else DEFAULT_REGION
    region.validate()
    an = analyze(triple)
    A, B, C = triple.A, triple.B, triple.C
    require_regular_form_assumptions(
        an, method="static",
        zeros_effect="they would be sliding poles (eq. 4.58), so the static design cannot be stable")
    if not an.kimura_davison:
        raise StructureError(
            f"Kimura-Davison fails on the working triple: p + m' + r - 1 = "
            f"{an.p + an.m_prime + an.r - 1} < n = {an.n} (§4.4); try method='compensator' (Chapter 5)"
        )
    cf = canonical_form(A, B, C)
    m, p, r = cf.m, cf.p, cf.r
    A11t, B1t, C1t = cf.working_triple
    placement = None
    if A11t.shape[0] and B1t.shape[1]:
        placement = place_output_feedback(A11t, B1t, C1t, region, seed=opts.seed)
        K1 = placement.K
    else:
        K1 = np.zeros((cf.m_prime, p - m))
    K = _polish_K(cf, cf.K_from_K1(K1), region, gain_weight=1e-2)
    K, sliding_search = _whole_sliding_matrix_search(cf, K, region, seed=opts.seed)
    F = cf.F(K, np.linalg.inv(cf.B2) if opts.F2 == "inverse_B2" else None)
    A11s = cf.sliding_matrix(K)
    sliding_poles = np.sort_complex(np.linalg.eigvals(A11s)) if A11s.size else np.zeros(0, complex)
    FC_norm = float(np.linalg.norm(F @ C, 2))
    k = reaching_k(F @ C, F @ C @ B)
    check_matched_bound(opts.K_g, k, equation="4.80")
    if sampling is None and opts.controller_hz is not None:
        sampling = SurfaceSampling.on(A, B, C, SurfaceLawTemplate.static(m, p), SampledRequirement(opts.controller_hz))
    check = None if sampling is None else sampling.for_surface(
        F, F @ C @ B, {"K_a": opts.K_a, "K_g": opts.K_g, "delta": 0.01 if opts.delta is None else opts.delta},
        FC_norm=FC_norm, k=k)
    reach = design_N(A, B, C, F, alpha=opts.alpha, rho_N=opts.rho_N, max_pole=opts.max_pole,
                     min_rate=default_reach_rate(sliding_poles, opts), sampled=check)
    N, G_l = reach["N"], reach["G_l"]
    F2 = np.linalg.inv(cf.B2) if opts.F2 == "inverse_B2" else None
    tuned = _flight_tuning(triple, cf, K, F2, opts, region, reach)
    delta = 0.01 if opts.delta is None else opts.delta
    if tuned is not None:
        K, N, G_l, tuning_report, delta = tuned
        F = cf.F(K, F2)
        A11s = cf.sliding_matrix(K)
        sliding_poles = np.sort_complex(np.linalg.eigvals(A11s)) if A11s.size else np.zeros(0, complex)
        FC_norm = float(np.linalg.norm(F @ C, 2))
        k = reaching_k(F @ C, F @ C @ B)
        check_matched_bound(opts.K_g, k, equation="4.80")
        reach = reach | {"N": N, "G_l": G_l, "lambda_max_L": reachability_lambda_max(F, C, A, N, opts.alpha),
                         "N_norm": float(np.linalg.norm(N, 2)), "gamma": tuning_report["gamma"],
                         "beta": tuning_report["beta"], "L_obstruction": reaching_obstruction(F, C, A)}
    Acl = closed_loop_matrix(A, B, C, F, G_l)
    cl_poles = np.linalg.eigvals(Acl)
    if not np.all(cl_poles.real < 0):
        raise DesignError(f"internal check failed: closed loop not Hurwitz (poles {cl_poles})")
    measures = robustness_measures(A11s) if A11s.size else None
    working = robustness_measures(A11t - B1t @ K1 @ C1t) if A11t.size else None
    info = {
        "reason": an.reason,
        "region": region.to_dict(),
        "r": r,
        "m_prime": cf.m_prime,
        "working_triple": {"A11_tilde": A11t, "B1_tilde": B1t, "C1_tilde": C1t},
        "K1": K1,
        "placement_method": None if placement is None else placement.method,
        "sliding_search": sliding_search,
        "robustness_working": None if working is None else working.to_dict(),
        "robustness_open_loop": robustness_measures(A).to_dict(),
        "lambda_max_L": reach["lambda_max_L"],
        "L_obstruction": reach["L_obstruction"],
        "N_norm": reach["N_norm"],
        "N_gamma": reach["gamma"],
        "N_beta": reach["beta"],
        "rho_N": opts.rho_N,
        "max_pole": opts.max_pole,
        "reach_rate": default_reach_rate(sliding_poles, opts),
        "closed_loop_poles": complex_pairs(np.sort_complex(cl_poles)),
        "k": k,
        "FC_norm": FC_norm,
        "sampled_spectral_radius": reach["sampled_spectral_radius"],
    }
    if tuned is not None:
        info["flight_tuning"] = tuning_report
    if opts.complementary:
        info["complementary"] = {str(k): float(v) for k, v in opts.complementary.items()}
    return SMCDesign(
        method="static",
        triple=triple,
        analysis=an.to_dict(),
        matrices={"F": F, "G_l": G_l, "N": N, "K": K, "T": cf.T},
        gains={"alpha": opts.alpha, "delta": delta, "K_f": opts.K_f, "K_g": opts.K_g,
               "K_a": opts.K_a},
        sliding_poles=sliding_poles,
        robustness={} if measures is None else measures.to_dict(),
        info=info,
    )


def _flight_tuning(triple: DesignTriple, cf: CanonicalForm, K: np.ndarray, F2: np.ndarray | None,
                   opts: StaticOptions, region: PoleRegion, reach: Mapping[str, Any]
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict, float] | None:
    """(K, N, G_l, report, δ) refined for flight (:mod:`flightsmc.smc.static_tuning`), or None when the
    triple has no flight condition or the tuning is off."""
    from ..flight_tuning import has_flight_condition, plant_labels, tuning_problems
    from .static_tuning import reaching_N, static_loop, tune_static

    if not opts.flight_tuning or opts.tuning_evals == 0 or K.size == 0 or opts.controller_hz is None:
        return None
    if not has_flight_condition(triple):
        return None  # a thesis example: the region-based design stands
    problem, others = tuning_problems(triple, opts)
    A, B, C = triple.A, triple.B, triple.C
    K_t, beta, gamma, report = tune_static(problem, cf, K, F2, alpha=opts.alpha, gamma0=float(reach["gamma"]) or 1.0,
                                           beta0=float(reach["beta"]), region=region, max_pole=opts.max_pole,
                                           evals=opts.tuning_evals, restarts=opts.tuning_restarts, others=others)
    F = cf.F(K_t, F2)
    N = reaching_N(A, C, F, beta, gamma)
    G_l = F @ C @ A @ N + 0.5 * opts.alpha * F
    delta = opts.delta
    if delta is None:
        delta, s_rms = problem.boundary_layer(static_loop(B, C, F, G_l, problem.T), F, np.zeros((F.shape[0], 0)),
                                              opts.boundary_sigmas)
        report["delta_rule"] = f"delta = {opts.boundary_sigmas:g} x predicted RMS of ||s|| ({s_rms:.4g})"
    if opts.tuning_plants:
        report["plants"] = plant_labels(opts.tuning_plants)
    return K_t, N, G_l, report, float(delta)


def runtime_law(triple: DesignTriple, matrices: Mapping[str, np.ndarray],
               gains: Mapping[str, float]) -> StaticSMCLaw:
    """The runtime law of eq. 4.76 from a design's matrices and gains."""
    F, G_l = np.asarray(matrices["F"]), np.asarray(matrices["G_l"])
    if F.shape != (triple.m, triple.p) or G_l.shape != (triple.m, triple.p):
        raise DesignError(
            f"matrices.F and matrices.G_l must be {triple.m}x{triple.p} for this plant, got "
            f"{F.shape[0]}x{F.shape[1]} and {G_l.shape[0]}x{G_l.shape[1]}"
        )
    return StaticSMCLaw.from_surface(F, G_l, F @ triple.C, F @ triple.C @ triple.B, gains, default_delta=0.01)
