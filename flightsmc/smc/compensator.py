"""Dynamic-compensator output-feedback sliding-mode design (thesis Chapter 5, §5.2–5.4).

The plant (A, B, C) is augmented with a compensator of order q driven by the output,

.. code-block:: text

    ẋ_c = H x_c + D y                          (5.2)
    z = [x_c; x],  ỹ = [x_c; y]                 (5.3)
    Ã = [H  DC; 0  A],  B̃ = [0; B],  C̃ = [I_q 0; 0 C]     (5.4)
    s = F_c x_c + F y = F̃ ỹ,   F̃ = [F_c  F]    (5.6, 5.19)

Design procedure:

1. canonical form of (A, B, C) and its working triple (Ã11, B̃1, C̃1) (:mod:`flightsmc.canonical`);
2. the smallest order q for which the augmented working triple (Â1, B̂1, Ĉ1) of eq. 5.13,

   .. code-block:: text

       Â1 = [Ã11 0; 0 0_q],   B̂1 = [B̃1 0; 0 -I_q],   Ĉ1 = [C̃1 0; 0 I_q],

   satisfies Kimura–Davison, (m' + q) + (p - m + q) - 1 >= (n - m - r) + q, i.e.
   **p + m' + r + q - 1 >= n** (the static condition of §4.4 with q added on the left), so
   q_min = n - (p + m' + r - 1); Lemma 5.1 (controllability of (Â1, B̂1), observability of
   (Â1, Ĉ1)) is checked numerically;
3. robust output feedback K̂1 = [K1 K_c1; D̃1 H̃1] placing eig(Â1 - B̂1 K̂1 Ĉ1) = eig(Ã11ᵈ)
   (eq. 5.12) in the region (:func:`flightsmc.robust.place_output_feedback`);
   K = T_m'[K1; K2], K_c = T_m'[K_c1; K_c2] (eq. 4.60). K̂1 and the free blocks K2, K_c2 (zero
   in the thesis) are then polished so that the whole reduced matrix A11ᵈ, invariant zeros
   included, is as normal as possible (starts: the placement and, when the static design exists,
   its gain embedded as [K1 0; 0 H̃1]); if the polished gain admits no reaching law (step 6) the
   unpolished placement is used;
4. D2 so that H = H̃1 + D2 K_c is stable (observer-gain approach of §5.3.1, eq. 5.11b), then
   D1 = D̃1 + D2 K (eq. 5.11a) and D = [D1 D2] T_oᵀ (eq. 5.8);
5. F = F2 [K I] T_oᵀ (eq. 4.31), F_c = F2 K_c (eq. 5.15), F2 = I;
6. N of eq. 5.20 on the augmented triple (Ã, B̃, C̃) by the trade-off of eq. C.8
   (:func:`flightsmc.smc.static.design_N`), the K_g limit of eq. 5.22 and the closed loop
   checked Hurwitz; only an N whose sampled loop at ``controller_hz`` (the plant held over T, x_c
   advanced by the runner's Heun step with y held) meets its requirement is feasible
   (:mod:`flightsmc.sampled`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

from ..analysis import analyze, complex_pairs, is_controllable, is_observable, require_regular_form_assumptions
from ..canonical import CanonicalForm, canonical_form
from ..defaults import DEFAULT_MAX_POLE
from ..errors import DesignError, RegionError, StructureError
from ..flight_tuning import FlightTuningOptions, check_tuning_extras, default_sensor_noise
from ..robust import (
    DEFAULT_REGION,
    PoleRegion,
    eigenvector_condition,
    place_output_feedback,
    place_state_feedback,
    robustness_measures,
)
from ..sampled import DEFAULT_CONTROLLER_HZ, SampledRequirement, SurfaceLawTemplate, SurfaceSampling
from ..smcdesign import SMCDesign
from ..straight_line import Expr, Program
from ..triple import DesignTriple
from .laws import StaticSMCLaw, check_matched_bound, reaching_k
from .static import StaticOptions, closed_loop_matrix, design_N, reachability_lambda_max, reaching_obstruction

__all__ = [
    "CompensatorOptions",
    "CompensatorSMCLaw",
    "FirstDesign",
    "minimal_order",
    "split_gain",
    "tuned_static_start",
    "augmented_working_triple",
    "augmented_plant",
    "reduced_matrix",
    "design_compensator",
    "runtime_law",
]


@dataclass(frozen=True)
class CompensatorOptions(FlightTuningOptions):
    """Options of the compensator design (the shared ones as in :class:`StaticOptions`).

    Attributes
    ----------
    region : PoleRegion
        Where the poles of the augmented reduced-order closed loop Ã11ᵈ (eq. 5.12) go
        (default :data:`flightsmc.robust.DEFAULT_REGION`).
    alpha, delta, K_f, K_g, K_a, rho_N, max_pole, seed
        As in :class:`~flightsmc.smc.static.StaticOptions`, for the augmented system
        (eq. 5.20–5.22); ``max_pole`` bounds |λ| of the full augmented linear closed loop.
    order : int or None
        Compensator order q. ``None``: the smallest q >= 1 for which Kimura–Davison holds on
        the augmented working triple (q_min = n - (p + m' + r - 1), at least 1). A larger q
        adds design freedom where the static design works but is too fragile (thesis §5.5.2).
    compensator_region : PoleRegion or None
        Where the compensator poles eig(H) must lie; D2 is chosen by the observer-gain
        approach of §5.3.1 only when eig(H̃1) is outside it (otherwise D2 = 0, H = H̃1).
        ``None``: the same region as ``region``.
    controller_hz : float or None
        As in :class:`~flightsmc.smc.static.StaticOptions`: the rate the N search holds the sampled loop at
        and the flight tuning is made at (``None``: continuous time, no sampled constraint, no flight tuning).
    flight_tuning : bool
        Refine K̂1, the free blocks K2, K_c2, β and one reaching rate per channel for flight
        (:mod:`flightsmc.smc.compensator_tuning`) when the triple has a flight condition.
    turbulence, output_scale, tuning_evals, tuning_restarts, effectiveness, tuning_plants, complementary, \
sensor_noise, boundary_sigmas, decay_rate
        As in :class:`~flightsmc.smc.static.StaticOptions` (``delta`` None: ``boundary_sigmas`` times the
        predicted RMS of ‖s‖ in the design turbulence after flight tuning, else 0.01), except that
        ``sensor_noise`` None charges the law for :func:`~flightsmc.flight_tuning.default_sensor_noise`.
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
    order: int | None = None
    compensator_region: PoleRegion | None = None
    controller_hz: float | None = DEFAULT_CONTROLLER_HZ

    def __post_init__(self) -> None:
        # The shared options are validated by StaticOptions (same names, same messages).
        StaticOptions(region=self.region, alpha=self.alpha, delta=self.delta, K_f=self.K_f,
                      K_g=self.K_g, K_a=self.K_a, rho_N=self.rho_N, max_pole=self.max_pole,
                      seed=self.seed, controller_hz=self.controller_hz, turbulence=self.turbulence,
                      tuning_evals=self.tuning_evals, tuning_restarts=self.tuning_restarts,
                      effectiveness=self.effectiveness, tuning_plants=self.tuning_plants,
                      decay_rate=self.decay_rate)
        check_tuning_extras(self)
        if self.order is not None and (isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer))
                                       or self.order < 0):
            raise DesignError(f"order (compensator order q) must be an integer >= 0 or None, got {self.order!r}")


def minimal_order(n: int, p: int, m_prime: int, r: int) -> int:
    """Smallest q with Kimura–Davison on the augmented working triple of eq. 5.13.

    (Â1, B̂1, Ĉ1) has n - m - r + q states, m' + q inputs and p - m + q outputs, so
    m̂ + p̂ - 1 >= n̂ reads p + m' + r + q - 1 >= n and q_min = max(0, n - (p + m' + r - 1)).
    """
    return max(0, n - (p + m_prime + r - 1))


def augmented_working_triple(cf: CanonicalForm, q: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Â1, B̂1, Ĉ1) of eq. 5.13 for a compensator of order q.

    Returns
    -------
    A1h : (n-m-r+q, n-m-r+q) ndarray
        blkdiag(Ã11, 0_q).
    B1h : (n-m-r+q, m'+q) ndarray
        blkdiag(B̃1, -I_q).
    C1h : (p-m+q, n-m-r+q) ndarray
        blkdiag(C̃1, I_q).
    """
    A11t, B1t, C1t = cf.working_triple
    return (sla.block_diag(A11t, np.zeros((q, q))), sla.block_diag(B1t, -np.eye(q)),
            sla.block_diag(C1t, np.eye(q)))


def augmented_plant(A: np.ndarray, B: np.ndarray, C: np.ndarray, H: np.ndarray,
                    D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Ã, B̃, C̃) of eq. 5.4 with state z = [x_c; x] and output ỹ = [x_c; y]."""
    q, n, m, p = H.shape[0], A.shape[0], B.shape[1], C.shape[0]
    At = np.block([[H, D @ C], [np.zeros((n, q)), A]])
    Bt = np.vstack([np.zeros((q, m)), B])
    Ct = np.block([[np.eye(q), np.zeros((q, n))], [np.zeros((p, q)), C]])
    return At, Bt, Ct


def reduced_matrix(cf: CanonicalForm, K: np.ndarray, K_c: np.ndarray, D1_tilde: np.ndarray,
                   H1_tilde: np.ndarray) -> np.ndarray:
    """A11ᵈ = [A11 - A12 K C1, -A12 K_c; D̃1 C1, H̃1]: the augmented sliding motion (eq. 5.10–5.11).

    Its eigenvalues are the invariant zeros (eig A11o) and those of Ã11ᵈ (eq. 5.12).
    """
    return np.block([[cf.A11 - cf.A12 @ K @ cf.C1, -cf.A12 @ K_c], [D1_tilde @ cf.C1, H1_tilde]])


def split_gain(K_hat: np.ndarray, mp: int, pm: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """K̂1 = [K1 K_c1; D̃1 H̃1] of eq. 5.13 into (K1, K_c1, D̃1, H̃1)."""
    return K_hat[:mp, :pm], K_hat[:mp, pm:], K_hat[mp:, :pm], K_hat[mp:, pm:]


def _polish(cf: CanonicalForm, starts: list[np.ndarray], q: int, region: PoleRegion, *,
            gain_weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refine K̂1 and the free blocks K2, K_c2 so that A11ᵈ (zeros included) is as normal as possible.

    The augmented counterpart of :func:`flightsmc.smc.static._polish_K`: minimises
    log K(W) of A11ᵈ + gain_weight ‖·‖_F² over K̂1 (eq. 5.13) and, when they act (r > 0 and
    m' < m), the free blocks K2, K_c2 of eq. 4.60 / §5.3.1 (they only move the coupling to the
    zero block), with eig(Â1 - B̂1 K̂1 Ĉ1) kept inside ``region``. Each start is polished and the
    best result kept.

    Returns
    -------
    (K_hat, K2, K_c2)
    """
    A1h, B1h, C1h = augmented_working_triple(cf, q)
    m, mp, pm = cf.m, cf.m_prime, cf.p - cf.m
    shape = (mp + q, pm + q)
    free = cf.r > 0 and m > mp
    n_free = (m - mp) * (pm + q) if free else 0

    def unpack(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        K_hat = v[: shape[0] * shape[1]].reshape(shape)
        rest = v[shape[0] * shape[1]:]
        if free:
            K2 = rest[: (m - mp) * pm].reshape(m - mp, pm)
            Kc2 = rest[(m - mp) * pm:].reshape(m - mp, q)
        else:
            K2, Kc2 = np.zeros((m - mp, pm)), np.zeros((m - mp, q))
        return K_hat, K2, Kc2

    def full(K_hat: np.ndarray, K2: np.ndarray, Kc2: np.ndarray) -> np.ndarray:
        K1, Kc1, D1t, H1t = split_gain(K_hat, mp, pm)
        return reduced_matrix(cf, cf.T_m @ np.vstack([K1, K2]), cf.T_m @ np.vstack([Kc1, Kc2]), D1t, H1t)

    scale = max(max(float(np.linalg.norm(s)) for s in starts), 1.0)

    def cost(v: np.ndarray) -> float:
        K_hat, K2, Kc2 = unpack(v)
        viol = region.violation(np.linalg.eigvals(A1h - B1h @ K_hat @ C1h))
        if np.any(viol > 0):
            return 1e6 * (1.0 + float(np.sum(viol)))
        kw = eigenvector_condition(full(K_hat, K2, Kc2))
        if not np.isfinite(kw):
            return 1e6
        return float(np.log(kw) + gain_weight * np.sum(v**2) / scale**2)

    best_v, best_J = None, np.inf
    for K_start in starts:
        v = np.concatenate([K_start.ravel(), np.zeros(n_free)])
        J = cost(v)
        for _ in range(3):  # evaluation-bounded, so the result never depends on machine load
            res = so.minimize(cost, v, method="Nelder-Mead",
                              options={"maxfev": min(100 * v.size, 1000), "xatol": 1e-8, "fatol": 1e-10})
            if res.fun < J - 1e-12:
                v, J = res.x, float(res.fun)
            else:
                break
        if J < best_J:
            best_v, best_J = v, J
    assert best_v is not None
    return unpack(best_v)


def _static_embedding(cf: CanonicalForm, q: int, region: PoleRegion, seed: int,
                      K1: np.ndarray | None = None) -> np.ndarray | None:
    """K̂1 = [K1 0; 0 H̃1] from the static working-triple placement (or the given K1), when Kimura–Davison holds.

    Then Ã11ᵈ = blkdiag(Ã11 - B̃1 K1 C̃1, H̃1): a start that is never less normal than the static
    design, so the compensator design does not lose to it (thesis §5.5.2 expects it to win).
    """
    A11t, B1t, C1t = cf.working_triple
    if not cf.kimura_davison or A11t.shape[0] == 0 or B1t.shape[1] == 0:
        return None
    if K1 is None:
        try:
            K1 = np.array(place_output_feedback(A11t, B1t, C1t, region, seed=seed).K)
        except RegionError:
            return None
    lo = region.re_max * 1.5
    if region.abs_max is not None:
        lo = max(lo, -0.9 * region.abs_max)
    H1t = np.diag(lo * (1.0 + 0.05 * np.arange(q)))
    if not region.contains(np.diag(H1t)):
        return None
    return np.block([[K1, np.zeros((cf.m_prime, q))], [np.zeros((q, cf.p - cf.m)), H1t]])


def _choose_D2(cf: CanonicalForm, H1t: np.ndarray, Kc1: np.ndarray, region: PoleRegion,
               seed: int) -> tuple[np.ndarray, str]:
    """D2 (q x m) with eig(H̃1 + D2 K_c) in ``region`` (observer-gain approach, §5.3.1).

    H = H̃1 + D2 K_c = H̃1 + E1 K_c1 with E1 = (D2 T_m')[:, :m']; E1 is a robust observer gain
    of the pair (H̃1, K_c1) (dual state feedback, :func:`place_state_feedback`), the other
    columns of D2 T_m' are zero. D2 = 0 when eig(H̃1) is already in the region.
    """
    q, m, mp = H1t.shape[0], cf.m, cf.m_prime
    if region.contains(np.linalg.eigvals(H1t)):
        return np.zeros((q, m)), "D2 = 0: eig(H1_tilde) already in the compensator region"
    try:
        placement = place_state_feedback(H1t.T, Kc1.T, region, seed=seed)
    except RegionError as exc:
        observable = is_observable(H1t, Kc1) if Kc1.size else False
        raise DesignError(
            f"no D2 makes the compensator H = H1_tilde + D2 K_c stable in the compensator region "
            f"{region.text()} (eig(H1_tilde) = {np.round(np.linalg.eigvals(H1t), 4).tolist()}, "
            f"(H1_tilde, K_c1) observable: {observable}; §5.3.1): {exc}. Try another seed, a wider "
            "compensator_region, or a different order"
        ) from None
    E = np.zeros((q, m))
    E[:, :mp] = -placement.K.T
    return E @ cf.T_m.T, f"observer gain on (H1_tilde, K_c1): eig(H) placed by {placement.method}"


def _order(cf: CanonicalForm, requested: int | None) -> tuple[int, int]:
    """(q, q_min) with the errors for a too-small order."""
    n, p, mp, r = cf.n, cf.p, cf.m_prime, cf.r
    q_min = minimal_order(n, p, mp, r)
    if requested is None:
        return max(q_min, 1), q_min
    q = int(requested)
    if q > n:  # refused before any design work: the augmented problem grows as (n + q)^2
        raise DesignError(f"compensator order q={q} exceeds the limit q <= n = {n} (the plant's state count; the "
                          f"smallest order that works is q={max(q_min, 1)})")
    if q < q_min:
        nh, mh, ph = n - cf.m - r + q, mp + q, p - cf.m + q
        raise StructureError(
            f"compensator order q={q} is too small: Kimura-Davison still fails on the augmented "
            f"working triple (A1_hat, B1_hat, C1_hat) of eq. 5.13 — inputs + outputs - 1 = "
            f"{mh} + {ph} - 1 = {mh + ph - 1} < {nh} states, i.e. p + m' + r + q - 1 = "
            f"{p + mp + r + q - 1} < n = {n} (p={p}, m'={mp}, r={r}); the smallest order that "
            f"works is q={max(q_min, 1)}"
        )
    if q == 0:
        raise DesignError("order q=0 is the static design of Chapter 4: use method='static', or order >= 1")
    return q, q_min


def _lemma_5_1(A1h: np.ndarray, B1h: np.ndarray, C1h: np.ndarray) -> dict[str, bool]:
    """Lemma 5.1: (Â1, B̂1) controllable and (Â1, Ĉ1) observable; DesignError otherwise."""
    ctrb = is_controllable(A1h, B1h)
    obsv = is_observable(A1h, C1h)
    if not (ctrb and obsv):
        failed = [w for w, ok in (("(A1_hat, B1_hat) controllable", ctrb),
                                  ("(A1_hat, C1_hat) observable", obsv)) if not ok]
        raise DesignError(
            f"Lemma 5.1 violated on the augmented working triple of eq. 5.13: not {' and not '.join(failed)}; "
            "Lemma 5.1 guarantees both when (A, B) is controllable, so the canonical form is "
            "numerically unreliable for this triple: rescale the states or inputs"
        )
    return {"controllable_A1_B1": ctrb, "observable_A1_C1": obsv}


def _realise(cf: CanonicalForm, triple: DesignTriple, q: int, K_hat: np.ndarray, K2: np.ndarray,
             Kc2: np.ndarray, opts: CompensatorOptions, comp_region: PoleRegion, *,
             tuned: Mapping[str, Any] | None = None) -> dict[str, object]:
    """Steps 4-6 for one gain K̂1: D2, H, D (5.11, 5.8), F, F_c (4.31, 5.15), N (5.20), checks.

    ``tuned`` (the flight tuning's ``D2``, ``beta``, ``gamma``) takes D2 and N = W⁺(βW + diag(γ)F̃C̃)C̃⁺
    (:mod:`flightsmc.smc.compensator_tuning`) instead of steps 4 and 6's choices."""
    from .compensator_tuning import compensator_gains

    A, B, C = triple.A, triple.B, triple.C
    m, p, mp = cf.m, cf.p, cf.m_prime
    K1, Kc1, D1t, H1t = split_gain(K_hat, mp, p - m)
    if tuned is None:
        D2, D2_how = _choose_D2(cf, H1t, Kc1, comp_region, opts.seed)
    else:
        D2, D2_how = np.asarray(tuned["D2"]), str(tuned["D2_how"])
    g = compensator_gains(A, B, C, cf, K_hat, K2, Kc2, D2, beta=0.0 if tuned is None else float(tuned["beta"]),
                          gamma=np.zeros(m) if tuned is None else np.asarray(tuned["gamma"]), alpha=opts.alpha,
                          F2=None if tuned is None else tuned["F2"])
    K, K_c, H, D, F = g.K, g.K_c, g.H, g.D, g.F
    D1 = D1t + D2 @ K
    F_c = g.F_t[:, :q].copy()
    # The sliding motion from its definition (5.10) and from the working triple (5.12).
    A11d = np.block([[cf.A11 - cf.A12 @ K @ cf.C1, -cf.A12 @ K_c],
                     [(D1 - D2 @ K) @ cf.C1, H - D2 @ K_c]])
    A1h, B1h, C1h = augmented_working_triple(cf, q)
    A11d_t = A1h - B1h @ K_hat @ C1h
    poles = np.linalg.eigvals(A11d)
    if not np.all(poles.real < 0):
        raise DesignError(f"internal check failed: augmented sliding motion not stable (poles {poles})")
    At, Bt, Ct = g.A_t, g.B_t, g.C_t
    Ft = g.F_t
    FC_norm = float(np.linalg.norm(Ft @ Ct, 2))
    k = reaching_k(Ft @ Ct, Ft @ Ct @ Bt)
    check_matched_bound(opts.K_g, k, equation="5.22", k_text="||F~C~|| ||(F~C~B~)^-1||")
    if tuned is None:
        check = None
        if opts.controller_hz is not None:
            req = SampledRequirement(opts.controller_hz)
            sampling = SurfaceSampling.on(A, B, C, SurfaceLawTemplate.compensator(H, D, m, req.period), req)
            delta = 0.01 if opts.delta is None else opts.delta
            check = sampling.for_surface(Ft, Ft @ Ct @ Bt, {"K_a": opts.K_a, "K_g": opts.K_g, "delta": delta},
                                         FC_norm=FC_norm, k=k)
        reach = design_N(At, Bt, Ct, Ft, alpha=opts.alpha, rho_N=opts.rho_N, max_pole=opts.max_pole, sampled=check)
    else:
        reach = {"N": g.N, "G_l": g.G_l, "lambda_max_L": reachability_lambda_max(Ft, Ct, At, g.N, opts.alpha),
                 "N_norm": float(np.linalg.norm(g.N, 2)), "gamma": list(map(float, tuned["gamma"])),
                 "beta": float(tuned["beta"]), "L_obstruction": reaching_obstruction(Ft, Ct, At),
                 "sampled_spectral_radius": tuned["spectral_radius"]}
    cl_poles = np.linalg.eigvals(closed_loop_matrix(At, Bt, Ct, Ft, reach["G_l"]))
    if not np.all(cl_poles.real < 0):
        raise DesignError(f"internal check failed: augmented closed loop not Hurwitz (poles {cl_poles})")
    return {"K_hat": K_hat, "K1": K1, "Kc1": Kc1, "D1t": D1t, "H1t": H1t, "K2": K2, "Kc2": Kc2,
            "K": K, "K_c": K_c, "D2": D2, "D2_how": D2_how, "H": H, "D1": D1, "D": D, "F": F,
            "F_c": F_c, "A11d": A11d, "A11d_t": A11d_t, "At": At, "FC_norm": FC_norm, "k": k,
            "reach": reach, "N": reach["N"], "G_l": reach["G_l"], "cl_poles": cl_poles}


def design_compensator(triple: DesignTriple, options: CompensatorOptions | None = None) -> SMCDesign:
    """Dynamic-compensator output-feedback sliding-mode design of thesis Chapter 5.

    Parameters
    ----------
    triple : DesignTriple
        Plant (A, B, C); D is ignored (the law is designed for y = Cx).
    options : CompensatorOptions, optional

    Returns
    -------
    SMCDesign
        ``method="compensator"`` with matrices (thesis symbols):

        - ``H`` (q, q), ``D`` (q, p): the compensator ẋ_c = H x_c + D y (eq. 5.2);
        - ``F`` (m, p), ``F_c`` (m, q): the surface s = F_c x_c + F y (eq. 4.31, 5.6, 5.15);
        - ``G_l`` (m, q+p): F̃C̃ÃN + (α/2)F̃ of eq. 5.20, acting on ỹ = [x_c; y];
        - ``N`` (q+n, q+p): the reaching design matrix of eq. 5.20;
        - ``K`` (m, p-m), ``K_c`` (m, q): the hyperplane gains (K = F2⁻¹F1, K_c = F2⁻¹F_c);
        - ``D_1`` (q, p-m), ``D_2`` (q, m): the partition of eq. 5.8;
        - ``T``: the canonical transformation.

        ``sliding_poles`` are the eigenvalues of A11ᵈ (the augmented reduced-order sliding
        motion, invariant zeros included) and ``robustness`` its §4.6.2 measures; ``info`` has
        those of Ã11ᵈ (eq. 5.12, without the zeros), the order, the Kimura–Davison numbers,
        Lemma 5.1 and the full closed-loop poles.

    Raises
    ------
    StructureError
        If (A, B) is uncontrollable, rank(CB) < m, a zero is not stable, the plant is square
        (§5.3.2: a compensator adds nothing), or the requested order is too small for
        Kimura–Davison on the augmented working triple (the message gives the smallest order).
    RegionError
        If the region is invalid or the augmented working triple cannot reach it.
    DesignError
        If Lemma 5.1 fails numerically, no D2 makes H stable, no N keeps the closed loop
        Hurwitz, or K_g >= 1/k.
    """
    opts = options or CompensatorOptions()
    region = opts.region if opts.region is not None else DEFAULT_REGION
    region.validate()
    comp_region = opts.compensator_region if opts.compensator_region is not None else region
    comp_region.validate()
    an = analyze(triple)
    require_regular_form_assumptions(
        an, method="compensator",
        zeros_effect="they stay in the augmented sliding motion (§5.3.1), which no compensator of eq. 5.2 can move")
    A, B, C = triple.A, triple.B, triple.C
    cf = canonical_form(A, B, C)
    n, m, p, r, mp = cf.n, cf.m, cf.p, cf.r, cf.m_prime
    if cf.square:
        raise StructureError(
            f"the plant is square (p = m = {m}): a compensator of eq. 5.2 leaves the sliding poles at "
            "the invariant zeros (§5.3.2) and adds no design freedom; use method='static'"
        )
    q, q_min = _order(cf, opts.order)

    # Step 2-3: the augmented working triple (5.13), Lemma 5.1, robust output feedback.
    A1h, B1h, C1h = augmented_working_triple(cf, q)
    lemma = _lemma_5_1(A1h, B1h, C1h)
    placement = place_output_feedback(A1h, B1h, C1h, region, seed=opts.seed)
    starts = [np.array(placement.K)]
    embedded = _static_embedding(cf, q, region, opts.seed)
    if embedded is not None:
        starts.append(embedded)
    polished = _polish(cf, starts, q, region.shrunk(0.01, relative=True), gain_weight=1e-2)
    free0 = (np.zeros((m - mp, p - m)), np.zeros((m - mp, q)))
    candidates = [("polished", polished), (placement.method, (starts[0], *free0))]

    # Steps 4-6 for each candidate, the polished one first; the first whose reaching law exists wins.
    errors = []
    for label, (K_hat, K2, Kc2) in candidates:
        try:
            real = _realise(cf, triple, q, K_hat, K2, Kc2, opts, comp_region)
            break
        except DesignError as exc:
            errors.append(f"{label}: {exc}")
    else:
        raise DesignError("; ".join(errors))
    real["gain_source"] = label
    tuned = _flight_tuning(triple, cf, q, real, opts, region, comp_region)
    delta = 0.01 if opts.delta is None else opts.delta
    if tuned is not None:
        real = _realise(cf, triple, q, tuned["K_hat"], tuned["K2"], tuned["K_c2"], opts, comp_region, tuned=tuned)
        real["gain_source"] = f"flight-tuned from {tuned['report']['start']}"
        delta = tuned["delta"]
    A11d, A11d_t, cl_poles, reach = real["A11d"], real["A11d_t"], real["cl_poles"], real["reach"]
    sliding_poles = np.sort_complex(np.linalg.eigvals(A11d))
    H, D, F, F_c, K, K_c, D1, D2 = (real[k] for k in ("H", "D", "F", "F_c", "K", "K_c", "D1", "D2"))
    K_hat, K1, Kc1, D1t, H1t, K2, Kc2 = (real[k] for k in ("K_hat", "K1", "Kc1", "D1t", "H1t", "K2", "Kc2"))
    N, G_l, k, FC_norm, At, D2_how = (real[k] for k in ("N", "G_l", "k", "FC_norm", "At", "D2_how"))
    measures = robustness_measures(A11d)
    working = robustness_measures(A11d_t)
    deficit = n - (p + mp + r - 1)
    if deficit > 0:
        reason = (f"Kimura-Davison fails on the working triple (p + m' + r - 1 = {p + mp + r - 1} < n = {n}); "
                  f"a compensator of order q={q} makes it hold on the augmented working triple (eq. 5.13)")
    else:
        reason = (f"Kimura-Davison already holds (p + m' + r - 1 = {p + mp + r - 1} >= n = {n}); "
                  f"a compensator of order q={q} adds design freedom for robustness (§5.5.2)")
    info = {
        "reason": reason,
        "region": region.to_dict(),
        "compensator_region": comp_region.to_dict(),
        "order": q,
        "order_min": q_min,
        "kimura_davison_augmented": {"p": p, "m_prime": mp, "r": r, "q": q, "n": n,
                                     "lhs_p_mp_r_q_1": p + mp + r + q - 1, "holds": p + mp + r + q - 1 >= n},
        "lemma_5_1": lemma,
        "r": r,
        "m_prime": mp,
        "augmented_working_triple": {"A1_hat": A1h, "B1_hat": B1h, "C1_hat": C1h},
        "K_hat": K_hat,
        "K1": K1, "K_c1": Kc1, "D1_tilde": D1t, "H1_tilde": H1t, "K2": K2, "K_c2": Kc2,
        "D2_choice": D2_how,
        "compensator_poles": complex_pairs(np.sort_complex(np.linalg.eigvals(H))),
        "placement_method": placement.method,
        "gain_source": real["gain_source"],
        "rejected_candidates": errors,
        "working_poles": complex_pairs(np.sort_complex(np.linalg.eigvals(A11d_t))),
        "robustness_working": working.to_dict(),
        "robustness_open_loop": robustness_measures(A).to_dict(),
        "robustness_open_loop_augmented": robustness_measures(At).to_dict(),
        "lambda_max_L": reach["lambda_max_L"],
        "L_obstruction": reach["L_obstruction"],
        "N_norm": reach["N_norm"],
        "N_gamma": reach["gamma"],
        "rho_N": opts.rho_N,
        "max_pole": opts.max_pole,
        "closed_loop_poles": complex_pairs(np.sort_complex(cl_poles)),
        "k": k,
        "FC_norm": FC_norm,
        "sampled_spectral_radius": reach["sampled_spectral_radius"],
    }
    if tuned is not None:
        info["flight_tuning"] = tuned["report"]
        info["N_beta"] = reach["beta"]
    if opts.complementary:
        info["complementary"] = {str(k): float(v) for k, v in opts.complementary.items()}
    return SMCDesign(
        method="compensator",
        triple=triple,
        analysis=an.to_dict(),
        matrices={"H": H, "D": D, "F": F, "F_c": F_c, "G_l": G_l, "N": N, "K": K, "K_c": K_c,
                  "D_1": D1, "D_2": D2, "T": cf.T},
        gains={"alpha": opts.alpha, "delta": delta, "K_f": opts.K_f, "K_g": opts.K_g,
               "K_a": opts.K_a},
        sliding_poles=sliding_poles,
        robustness=measures.to_dict(),
        info=info,
    )


@dataclass(frozen=True)
class FirstDesign:
    """A first compensator design the flight tuning starts from.

    Attributes
    ----------
    label : str
        Where it comes from (``info["flight_tuning"]["start"]`` names the one kept).
    K_hat, K2, K_c2, D2 : ndarray
        K̂1 of eq. 5.13, the free blocks of eq. 4.60 and D2 of eq. 5.11 (held by the tuning).
    D2_how : str
        How D2 was chosen (``info["D2_choice"]``).
    beta : float
    gamma : (m,) ndarray
        The reaching parameters to start from (:func:`~flightsmc.smc.static_tuning.reaching_N`).
    """

    label: str
    K_hat: np.ndarray
    K2: np.ndarray
    K_c2: np.ndarray
    D2: np.ndarray
    D2_how: str
    beta: float
    gamma: np.ndarray


def tuned_static_start(triple: DesignTriple, cf: CanonicalForm, q: int, opts: CompensatorOptions,
                        region: PoleRegion) -> FirstDesign | None:
    """The flight-tuned static design (Chapter 4, the same region, rate and tuning options) embedded as a first
    compensator design: K̂1 = [K1 0; 0 H̃1] with its surface K = T_m'[K1; K2], D2 = 0 and its β and rates γ. The
    compensator then leaves the loop as the static law flies it (x_c is observed by nothing), so its tuning starts
    where the static design ended and the compensator cannot fly worse than the static design it adds freedom to
    (thesis §5.5.2). None when Kimura–Davison fails or the static design cannot be made."""
    from .static import design_static

    if not cf.kimura_davison:
        return None
    shared = {f.name: getattr(opts, f.name) for f in dataclasses.fields(StaticOptions) if hasattr(opts, f.name)}
    shared["region"] = region
    if shared.get("sensor_noise") is None:
        shared["sensor_noise"] = default_sensor_noise(triple)
    try:
        d = design_static(triple, StaticOptions(**shared))
    except (StructureError, RegionError, DesignError):
        return None
    tuning = d.info.get("flight_tuning")
    if not tuning:
        return None
    K12 = cf.T_m.T @ np.asarray(d.matrices["K"])
    K_hat = _static_embedding(cf, q, region, opts.seed, K1=K12[: cf.m_prime])
    if K_hat is None:
        return None
    return FirstDesign("the flight-tuned static design", K_hat, K12[cf.m_prime:], np.zeros((cf.m - cf.m_prime, q)),
                       np.zeros((q, cf.m)), "D2 = 0: the flight-tuned static design embedded (K_c = 0, H = H1_tilde)",
                       float(tuning["beta"]), np.asarray(tuning["gamma"], float))


def _flight_tuning(triple: DesignTriple, cf: CanonicalForm, q: int, real: Mapping[str, Any],
                   opts: CompensatorOptions, region: PoleRegion, comp_region: PoleRegion) -> dict[str, Any] | None:
    """K̂1, K2, K_c2, D2, β, γ and δ refined for flight (:mod:`flightsmc.smc.compensator_tuning`) from the realised
    first design ``real`` and from :func:`tuned_static_start`, the better kept; None when the triple has no flight
    condition or the tuning is off."""
    from ..flight_tuning import INFEASIBLE, has_flight_condition, plant_labels, tuning_problems
    from .compensator_tuning import boundary_delta, tune_compensator

    if not opts.flight_tuning or opts.tuning_evals == 0 or opts.controller_hz is None:
        return None
    if not has_flight_condition(triple):
        return None  # a thesis example: the region-based design stands
    problem, others = tuning_problems(triple, opts, noise_default=True)
    reach = real["reach"]
    gamma0 = float(np.max(reach["gamma"])) if np.size(reach["gamma"]) else 0.0
    firsts = [FirstDesign("the thesis design", real["K_hat"], real["K2"], real["Kc2"], real["D2"], real["D2_how"],
                          float(reach.get("beta", 0.0)), np.full(cf.m, gamma0 or 1.0))]
    embedded = tuned_static_start(triple, cf, q, opts, region)
    if embedded is not None:
        firsts.append(embedded)
    best = None
    for first in firsts:
        result = tune_compensator(
            problem, cf, q, first.K_hat, first.K2, first.K_c2, first.D2, alpha=opts.alpha, gamma0=first.gamma,
            beta0=first.beta, region=region, compensator_region=comp_region, max_pole=opts.max_pole, K_g=opts.K_g,
            K_a=opts.K_a, delta=opts.delta, boundary_sigmas=opts.boundary_sigmas, evals=opts.tuning_evals,
            restarts=opts.tuning_restarts, others=others)
        J = INFEASIBLE if result.report["cost"] is None else float(result.report["cost"])
        if best is None or J < best[0]:
            best = (J, first, result)
    assert best is not None
    _, first, tuned = best
    report = tuned.report | {"start": first.label, "starts": [f.label for f in firsts]}
    delta, s_rms = boundary_delta(problem, tuned.gains, tuned.loop, opts.delta, opts.boundary_sigmas)
    if s_rms is not None:
        report["delta_rule"] = f"delta = {opts.boundary_sigmas:g} x predicted RMS of ||s|| ({s_rms:.4g})"
    if opts.tuning_plants:
        report["plants"] = plant_labels(opts.tuning_plants)
    return {"K_hat": tuned.K_hat, "K2": tuned.K2, "K_c2": tuned.K_c2, "beta": tuned.beta, "gamma": tuned.gamma,
            "D2": tuned.D2, "F2": tuned.F2, "D2_how": first.D2_how, "delta": delta, "report": report,
            "spectral_radius": problem.spectral_radius(tuned.loop)}


@dataclass(frozen=True)
class CompensatorSMCLaw:
    """The law of eq. 5.20–5.22 with the compensator state x_c of eq. 5.2.

    With ỹ = [x_c; y] and s = F_c x_c + F y,
    u = -(FCB)⁻¹ [G_l ỹ + ρ(ỹ) s/(‖s‖+δ)] and ẋ_c = H x_c + D y. The algebra is that of
    :class:`~flightsmc.smc.laws.StaticSMCLaw` on the augmented output (``static``), whose ρ is
    eq. 4.80 with F̃C̃ (eq. 5.22 is its K_f = 0 case; K_f multiplies ‖ỹ‖).

    Parameters
    ----------
    H : (q, q) ndarray
    D : (q, p) ndarray
    static : StaticSMCLaw
        Built with F̃ = [F_c F], G_l of shape (m, q+p), (F̃C̃B̃)⁻¹ = (FCB)⁻¹, ‖F̃C̃‖.
    """

    H: np.ndarray
    D: np.ndarray
    static: StaticSMCLaw
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", int(self.H.shape[0]))

    @property
    def m(self) -> int:
        return self.static.m

    @property
    def p(self) -> int:
        return self.D.shape[1]

    @property
    def delta(self) -> float:
        return self.static.delta

    def _y_tilde(self, y: np.ndarray, xc: np.ndarray | None) -> np.ndarray:
        xc = np.zeros(self.n_xc) if xc is None else np.asarray(xc, float)
        return np.concatenate([xc, np.asarray(y, float)])

    def s(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """s = F_c x_c + F y (eq. 5.6)."""
        return self.static.s(self._y_tilde(y, xc))

    def u(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """u of eq. 5.20 with ν of eq. 5.21 smoothed as in eq. 2.33."""
        return self.static.u(self._y_tilde(y, xc))

    def xc_dot(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """ẋ_c = H x_c + D y (eq. 5.2)."""
        xc = np.zeros(self.n_xc) if xc is None else np.asarray(xc, float)
        return self.H @ xc + self.D @ np.asarray(y, float)

    def stage(self, prog: Program, y: Sequence[Expr], x: Sequence[Expr], tag: str, *,
              control: bool = True) -> tuple[list[Expr], list[Expr], list[Expr]]:
        """(u, s, ẋ_c) as a straight-line program (:mod:`flightsmc.straight_line`): the static law
        on ỹ = [x_c; y] and ẋ_c = H x_c + D y."""
        u, s, _ = self.static.stage(prog, list(x) + list(y), [], tag) if control else ([], [], [])
        return u, s, prog.affine(f"{tag}xd", [(self.H, x), (self.D, y)])


def runtime_law(triple: DesignTriple, matrices: Mapping[str, np.ndarray],
                gains: Mapping[str, float]) -> CompensatorSMCLaw:
    """The runtime law of eq. 5.20–5.22 from a design's matrices ``H, D, F, F_c, G_l`` and gains.

    Raises
    ------
    DesignError
        If a matrix is missing or has the wrong shape for this plant (the message names it and
        the expected shape), or FCB is singular.
    """
    missing = [k for k in ("H", "D", "F", "F_c", "G_l") if k not in matrices]
    if missing:
        raise DesignError(f"a compensator design needs matrices {missing} (eq. 5.2, 5.6, 5.20)")
    M = {k: np.atleast_2d(np.asarray(matrices[k], dtype=float)) for k in ("H", "D", "F", "F_c", "G_l")}
    q = M["H"].shape[0]
    m, p = triple.m, triple.p
    expected = {"H": (q, q), "D": (q, p), "F": (m, p), "F_c": (m, q), "G_l": (m, q + p)}
    for name, shape in expected.items():
        if M[name].shape != shape:
            raise DesignError(
                f"matrices.{name} must be {shape[0]}x{shape[1]} for this plant (m={m}, p={p}) and a "
                f"compensator of order q={q}, got {M[name].shape[0]}x{M[name].shape[1]}"
            )
    FtCt = np.hstack([M["F_c"], M["F"] @ triple.C])
    law = StaticSMCLaw.from_surface(np.hstack([M["F_c"], M["F"]]), M["G_l"], FtCt, M["F"] @ triple.C @ triple.B,
                                    gains, default_delta=0.01)
    return CompensatorSMCLaw(H=M["H"], D=M["D"], static=law)
