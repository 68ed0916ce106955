"""Observer-based dynamic output-feedback sliding-mode design for non-minimum-phase plants
(thesis Chapter 6).

Design procedure (§6.3–6.5, Appendix C.3):

1. the uncertainty distribution matrix K (n x p) with (A, K, C) minimum phase and CK = I_p
   (assumption A4, eq. 6.2): in the observer canonical form of Proposition 6.1 the zeros of
   (A, K, C) are the eigenvalues of 𝒜11 = Ã11 - Λ Ã21 with Λ = K̃1 K̃2⁻¹, so Λ is a robust
   "observer gain" of the pair (Ã11, Ã21) that puts those zeros in a region, keeps 𝒜11 as
   normal as possible and ‖ℬ1‖ = ‖B̃1 - Λ B̃2‖ small (K close to B, §6.6, eq. C.14–C.16);
2. the stable A22s, P̃2 of the Lyapunov equation 6.11 and the observer gain L of eq. 6.15,
   so that eig(A - LC) = eig(𝒜11) ∪ eig(A22s);
3. K_s for the pair (A11, A12) of the regular form (eq. 3.7) by robust state feedback
   (:func:`flightsmc.robust.place_state_feedback`, App. C.3), S = S2 [K_s I] T_r (eq. 6.28, S2 = I);
4. the control law u of eq. 6.22 with G_l = SA + (α/2)S, the injection ν(e_y) of eq. 6.10 with the
   boundary layer of eq. 2.33, δ chosen (unless given) so that no linearised closed-loop pole is
   faster than ``max_pole``;
5. Lemma 6.2 on the augmented reduced-order closed loop A_c of eq. 6.34 as a self-check;
6. when no regions are given, a few sliding/observer regions are designed and the combination
   whose linearised loop is most robust to ±10 % entry perturbations of A and B
   (:func:`worst_direction_abscissa`) is kept, preferring a compensator no faster than max_pole
   (so that a 100 Hz sampled controller can integrate it).

Sign convention. The thesis defines e_1 = x_1 - x̃_1, e_y = y - ỹ (after eq. 6.11) and states the
error dynamics 6.12; the compensator that produces exactly those error dynamics is

.. math::  \\dot{\\tilde x} = A\\tilde x + Bu + L e_y - K\\nu(e_y),\\qquad e_y = y - C\\tilde x

(eq. 6.14a with its "-LCe" read for e = x̃ - x, as in Edwards & Spurgeon), with
ν = -ρ K̃2ᵀP̃2 e_y / (‖K̃2ᵀP̃2 e_y‖ + δ) (eq. 6.10, 2.33) and the control of eq. 6.22 written
for the same convention, u = -(SB)⁻¹ [G_l x̃ + S L e_y - S K ν], so that ṡ = -(α/2) s with
s = S x̃ (Lemma 6.1). ρ solves ρ = K_f‖y‖ + K_g‖u‖ + K_γ exactly for the u it produces
(eq. 6.6 and the bound below eq. 6.10, K_γ = K_a + γ_o/‖K̃2‖).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla
from scipy.optimize import least_squares

from ..analysis import analyze, complex_pairs, invariant_zeros, is_observable
from ..canonical import null_space, rank_tol
from ..defaults import DEFAULT_MAX_POLE, ZERO_TOL
from ..errors import DesignError, FlightSmcError, RegionError, StructureError
from ..formatting import format_complex
from ..robust import DEFAULT_REGION, PoleRegion, place_state_feedback, robustness_measures
from ..smcdesign import SMCDesign
from ..straight_line import Expr, IfLe, Max, Prod, Program, Quot, Sqrt
from ..triple import DesignTriple

__all__ = [
    "DEFAULT_OBSERVER_REGION",
    "DEFAULT_A22S_POLE",
    "ObserverOptions",
    "ObserverCanonicalForm",
    "RegularForm",
    "ObserverSMCLaw",
    "observer_canonical_form",
    "observer_coordinates",
    "regular_form",
    "observer_gain",
    "lyapunov_P2",
    "sliding_motion_poles",
    "augmented_closed_loop",
    "lemma_6_2",
    "design_uncertainty_distribution",
    "elementwise_margin",
    "elementwise_sensitivity",
    "worst_direction_abscissa",
    "design_observer",
    "runtime_law",
]


#: Where the zeros of (A, K, C) (= eig 𝒜11, the reduced-order observer error poles of eq. 6.12a)
#: go by default: at least 4 times faster than the slowest sliding pole allowed by
#: :data:`~flightsmc.robust.DEFAULT_REGION` (re_max = -0.5), and below 20 rad/s like it.
DEFAULT_OBSERVER_REGION = PoleRegion(re_max=-2.0, abs_max=20.0)

#: Default eigenvalue of A22s = a I (thesis §6.7.2 uses A22s = -5 I).
DEFAULT_A22S_POLE = -5.0



# --------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverOptions:
    """Options of the observer-based design (defaults suit a 100 Hz flight controller).

    Attributes
    ----------
    region : PoleRegion, optional
        Where the compensator's sliding poles eig(A11 - A12 K_s) go (eq. 6.32). When None, the
        regions re_max ∈ {-0.5, -1, -2} with the abs_max of :data:`~flightsmc.robust.DEFAULT_REGION`
        are tried and the most robust design kept (see :func:`design_observer`).
    observer_region : PoleRegion, optional
        Where the zeros of (A, K, C), i.e. eig(𝒜11) (eq. 6.12a), go. When None, re_max ∈ {-2, -4}
        with the abs_max of :data:`DEFAULT_OBSERVER_REGION` are tried.
    A22s_poles : tuple of float, optional
        Real, negative eigenvalues of the diagonal A22s of eq. 6.9b (p of them, or one value
        used p times); all :data:`DEFAULT_A22S_POLE` when None.
    B1_weight : float
        β of eq. C.16: weight of ‖ℬ1‖²/‖B‖² (K close to B) against the non-normality of 𝒜11.
    alpha : float
        α > 0 of G_l = SA + (α/2)S (eq. 6.22): s decays like exp(-α t / 2) (Lemma 6.1).
    delta : float, optional
        Boundary layer δ of eq. 2.33 in ν(e_y); when None the smallest δ keeping every
        linearised closed-loop pole within ``max_pole`` is used.
    K_f, K_g, K_gamma : float
        Bounds of eq. 6.6 used by ρ = K_f‖y‖ + K_g‖u‖ + K_γ, K_γ = K_a + γ_o/‖K̃2‖ (§6.7).
    max_pole : float
        Bound on |λ| of the linearised closed loop (plant + compensator, boundary layer) [rad/s].
    seed : int
        Seed of the robust placements' multi-start.
    K : (n, p) array_like, optional
        A known uncertainty distribution matrix (§6.6); designed when None.
    K_s : (m, n-m) array_like, optional
        A given sliding gain (in the regular-form coordinates); designed when None.
    time_budget_s : float
        Wall-clock guard of each robust placement. It only stops pathological searches: the
        searches are bounded by evaluation counts, and a design that hits the guard depends on
        machine speed, so the default (30 s) is far above a normal design's time.
    uncertainty : float
        Relative size f of the entry perturbations of A and B (±10 % by default) at which the
        candidate designs are compared (:func:`worst_direction_abscissa`).
    controller_hz : float
        Rate the law runs at [Hz] (zero-order hold): the flight tuning and the sampled-loop checks
        are made at it.
    flight_tuning : bool
        Refine K, K_s, A22s and the injection gain for flight (:mod:`flightsmc.smc.observer_tuning`)
        when the triple has a flight condition (a JSBSim linearisation); the thesis examples have none.
    turbulence : {"light", "moderate", "severe"}
        The turbulence the flight tuning designs for.
    output_scale : mapping, optional
        Acceptable RMS of each output in that turbulence (see
        :class:`~flightsmc.flight_tuning.FlightObjective`).
    tuning_evals : int
        Cost evaluations of the flight tuning.
    complementary : mapping, optional
        Air-data outputs (``{"V": 0.1}``) the law reads through a complementary filter of that crossover
        [rad/s] (air data below it, inertial speed above: gusts are not chased); the design records it
        in ``info["complementary"]`` and the flight runners apply it.
    sensor_noise : mapping, optional
        RMS of the white noise on each measured output (``{"theta": 0.0005}``) that the flight tuning
        charges the law for (:class:`~flightsmc.flight_tuning.FlightObjective`).
    boundary_sigmas : float
        With flight tuning and ``delta`` unset, δ is this many times the predicted RMS of ‖σ‖ in the
        design turbulence (and K_γ = g δ keeps the tuned injection gain g): turbulence then stays in the
        boundary layer, where the tuned loop is the one that flies.
    """

    region: PoleRegion | None = None
    observer_region: PoleRegion | None = None
    A22s_poles: tuple[float, ...] | None = None
    B1_weight: float = 1.0
    alpha: float = 2.5
    delta: float | None = None
    K_f: float = 0.0
    K_g: float = 0.0
    K_gamma: float = 1.0
    max_pole: float = DEFAULT_MAX_POLE
    seed: int = 0
    K: Any = field(default=None, compare=False)
    K_s: Any = field(default=None, compare=False)
    time_budget_s: float = 30.0
    uncertainty: float = 0.1
    controller_hz: float = 60.0
    flight_tuning: bool = True
    turbulence: str = "light"
    output_scale: Any = field(default=None, compare=False)
    tuning_evals: int = 4000
    boundary_sigmas: float = 3.0
    complementary: Any = field(default=None, compare=False)
    sensor_noise: Any = field(default=None, compare=False)

    def __post_init__(self) -> None:
        for name in ("B1_weight", "K_f", "K_g", "K_gamma", "uncertainty"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise DesignError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.alpha, (int, float)) and math.isfinite(self.alpha) and self.alpha > 0):
            raise DesignError(f"alpha must be > 0 (Lemma 6.1 needs a positive α), got {self.alpha!r}")
        if self.delta is not None and not (math.isfinite(self.delta) and self.delta > 0):
            raise DesignError(f"delta (boundary layer of eq. 2.33) must be > 0 or None, got {self.delta!r}")
        if not (math.isfinite(self.max_pole) or self.max_pole == math.inf) or not self.max_pole > 0:
            raise DesignError(f"max_pole must be > 0 rad/s, got {self.max_pole!r}")
        if not (math.isfinite(self.time_budget_s) and self.time_budget_s > 0):
            raise DesignError(f"time_budget_s must be > 0 s, got {self.time_budget_s!r}")
        if not (isinstance(self.controller_hz, (int, float)) and math.isfinite(self.controller_hz)
                and 0 < self.controller_hz <= 10000):
            raise DesignError(f"controller_hz must be a rate in (0, 10000] Hz, got {self.controller_hz!r}")
        if not (isinstance(self.tuning_evals, int) and 0 <= self.tuning_evals <= 100000):
            raise DesignError(f"tuning_evals must be an integer in [0, 100000], got {self.tuning_evals!r}")
        if not (math.isfinite(self.boundary_sigmas) and self.boundary_sigmas > 0):
            raise DesignError(f"boundary_sigmas must be > 0, got {self.boundary_sigmas!r}")
        if self.A22s_poles is not None:
            poles = tuple(float(v) for v in np.atleast_1d(self.A22s_poles))
            if not poles or not all(math.isfinite(v) and v < 0 for v in poles):
                raise DesignError(f"A22s_poles must be negative real numbers, got {self.A22s_poles!r}")
            object.__setattr__(self, "A22s_poles", poles)


# --------------------------------------------------------------------------------------------
# Coordinate forms
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RegularForm:
    """The regular form of eq. 3.7: x_r = T_r x with T_r orthogonal, T_r B = [0; B2].

    Attributes
    ----------
    T_r : (n, n) ndarray
        Orthogonal; the identity when B already is [0; B2] (as in the thesis examples).
    A11, A12, A21, A22 : ndarray
        Partition of T_r A T_rᵀ with A11 of size n-m.
    B2 : (m, m) ndarray
        Nonsingular.
    """

    T_r: np.ndarray
    A11: np.ndarray
    A12: np.ndarray
    A21: np.ndarray
    A22: np.ndarray
    B2: np.ndarray


def regular_form(A: np.ndarray, B: np.ndarray, *, rtol: float = 1e-9) -> RegularForm:
    """Regular form (eq. 3.7) of (A, B) by an orthogonal T_r (QR of B).

    Raises
    ------
    StructureError
        If B does not have full column rank.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n, m = B.shape
    if rank_tol(B, rtol=rtol) < m:
        raise StructureError(f"B has rank {rank_tol(B, rtol=rtol)} < m={m}: remove redundant inputs")
    scale = max(float(np.linalg.norm(B)), 1e-300)
    top = B[: n - m]
    if np.all(np.abs(top) <= 1e-14 * scale) and rank_tol(B[n - m:], rtol=rtol) == m:
        T_r = np.eye(n)
    else:
        Q, _ = np.linalg.qr(B, mode="complete")
        T_r = Q[:, ::-1].T
    Ar = T_r @ A @ T_r.T
    Br = T_r @ B
    return RegularForm(T_r=T_r, A11=Ar[: n - m, : n - m], A12=Ar[: n - m, n - m:],
                       A21=Ar[n - m:, : n - m], A22=Ar[n - m:, n - m:], B2=Br[n - m:].copy())


@dataclass(frozen=True)
class ObserverCanonicalForm:
    """The observer canonical form (𝒜, ℬ, 𝒞, K̃) of Proposition 6.1.

    x_o = T x with T = T_b T_c, T_c = [N_c; C] (eq. 6.8) and
    T_b = [[I, -K̃1 K̃2⁻¹], [0, I]]; then 𝒞 = C T⁻¹ = [0 I_p] and T K = [0; K̃2].

    Attributes
    ----------
    T, T_inv : (n, n) ndarray
        T̃ and its inverse; T_inv = [T1 T2] (eq. 6.16) with T1 of n-p columns.
    T_c : (n, n) ndarray
    A11, A12, A21, A22 : ndarray
        𝒜 partitioned with 𝒜11 of size n-p; eig(𝒜11) are the zeros of (A, K, C).
    B1, B2 : ndarray
        ℬ1 (n-p x m) and ℬ2 (p x m).
    K2 : (p, p) ndarray
        K̃2 = CK, nonsingular.
    Lambda : (n-p, p) ndarray
        K̃1 K̃2⁻¹ (the "observer gain" of the pair (Ã11, Ã21)).
    """

    T: np.ndarray
    T_inv: np.ndarray
    T_c: np.ndarray
    A11: np.ndarray
    A12: np.ndarray
    A21: np.ndarray
    A22: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    K2: np.ndarray
    Lambda: np.ndarray

    @property
    def T1(self) -> np.ndarray:
        """First n-p columns of T̃⁻¹ (eq. 6.16): e = T1 e_1 once e_y = 0 (eq. 6.17)."""
        return self.T_inv[:, : self.A11.shape[0]]

    @property
    def zeros(self) -> np.ndarray:
        """eig(𝒜11): the invariant zeros of (A, K, C)."""
        return np.sort_complex(np.linalg.eigvals(self.A11)) if self.A11.size else np.zeros(0, complex)


def observer_coordinates(A: np.ndarray, B: np.ndarray, C: np.ndarray,
                          *, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """T_c = [N_c; C] of eq. 6.8 with Ã = T_c A T_c⁻¹ and B̃ = T_c B."""
    p = C.shape[0]
    if rank_tol(C, rtol=rtol) < p:
        raise StructureError(f"C has rank {rank_tol(C, rtol=rtol)} < p={p}: remove redundant outputs")
    N_c = null_space(C, rtol=rtol).T
    T_c = np.vstack([N_c, C])
    T_c_inv = np.linalg.inv(T_c)
    return T_c, T_c @ A @ T_c_inv, T_c @ B


def observer_canonical_form(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray,
                            *, rtol: float = 1e-9) -> ObserverCanonicalForm:
    """Proposition 6.1: the observer canonical form of (A, B, C, K).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (p, n) array_like
        Full row rank.
    K : (n, p) array_like
        Uncertainty distribution matrix with CK nonsingular (assumption A4).

    Returns
    -------
    ObserverCanonicalForm

    Raises
    ------
    StructureError
        If C is rank deficient or rank(CK) < p.
    DesignError
        If K has the wrong shape.
    """
    A, B, C, K = (np.asarray(M, float) for M in (A, B, C, K))
    n, p = A.shape[0], C.shape[0]
    if K.shape != (n, p):
        raise DesignError(f"K: expected shape {n}x{p} (n x p), got {K.shape[0]}x{K.shape[1]}")
    T_c, At, Bt = observer_coordinates(A, B, C, rtol=rtol)
    Kt = T_c @ K
    K1t, K2t = Kt[: n - p], Kt[n - p:]
    rank_CK = rank_tol(K2t, rtol=rtol)
    if rank_CK < p:
        raise StructureError(
            f"rank(CK)={rank_CK} < p={p}: assumption A4 of §6.2 needs CK of full rank so that the "
            "observer canonical form of Proposition 6.1 exists; choose K with CK nonsingular"
        )
    Lam = K1t @ np.linalg.inv(K2t)
    T_b = np.block([[np.eye(n - p), -Lam], [np.zeros((p, n - p)), np.eye(p)]])
    T = T_b @ T_c
    T_inv = np.linalg.inv(T)
    Ao = T @ A @ T_inv
    Bo = T @ B
    return ObserverCanonicalForm(
        T=T, T_inv=T_inv, T_c=T_c,
        A11=Ao[: n - p, : n - p], A12=Ao[: n - p, n - p:], A21=Ao[n - p:, : n - p], A22=Ao[n - p:, n - p:],
        B1=Bo[: n - p], B2=Bo[n - p:], K2=K2t, Lambda=Lam,
    )


def observer_gain(ocf: ObserverCanonicalForm, A22s: np.ndarray) -> np.ndarray:
    """L = T̃⁻¹ [𝒜12; 𝒜22 - A22s] of eq. 6.15, so that T̃(A - LC)T̃⁻¹ = [[𝒜11, 0], [𝒜21, A22s]]."""
    p = ocf.A22.shape[0]
    A22s = np.asarray(A22s, float)
    if A22s.shape != (p, p):
        raise DesignError(f"A22s: expected shape {p}x{p} (p x p), got {A22s.shape[0]}x{A22s.shape[1]}")
    return ocf.T_inv @ np.vstack([ocf.A12, ocf.A22 - A22s])


def lyapunov_P2(A22s: np.ndarray, Q2: np.ndarray | None = None) -> np.ndarray:
    """P̃2 > 0 with P̃2 A22s + A22sᵀ P̃2 = -Q̃2 (eq. 6.11), Q̃2 = I by default.

    Raises
    ------
    DesignError
        If A22s is not Hurwitz (then no positive definite P̃2 exists).
    """
    A22s = np.asarray(A22s, float)
    p = A22s.shape[0]
    Q2 = np.eye(p) if Q2 is None else np.asarray(Q2, float)
    poles = np.linalg.eigvals(A22s)
    if np.any(poles.real >= 0):
        raise DesignError(f"A22s must be Hurwitz (eq. 6.9b), but it has eigenvalues {np.round(poles, 6).tolist()}")
    P2 = sla.solve_continuous_lyapunov(A22s.T, -Q2)
    return 0.5 * (P2 + P2.T)


def sliding_motion_poles(A: np.ndarray, B: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Poles of the ideal sliding motion on S x = 0: the n-m eigenvalues of the equivalent
    dynamics [I - B(SB)⁻¹S] A (eq. 6.25) restricted to ker S.

    Raises
    ------
    DesignError
        If SB is singular.
    """
    A, B, S = (np.asarray(M, float) for M in (A, B, S))
    SB = S @ B
    if rank_tol(SB) < SB.shape[0]:
        raise DesignError("SB is singular: the surface S x = 0 admits no equivalent control (eq. 6.21)")
    Peq = np.eye(A.shape[0]) - B @ np.linalg.solve(SB, S)
    N = null_space(S)
    return np.sort_complex(np.linalg.eigvals(N.T @ Peq @ A @ N))


def augmented_closed_loop(ocf: ObserverCanonicalForm, rf: RegularForm, K: np.ndarray,
                          K_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A_c and Γ of eq. 6.34 for z_1 = [e_1; x̃_1].

    A_c = [[𝒜11, 0], [A_e, A11ˢ]] with A_e = 𝒦1 K̃2⁻¹ 𝒜21 (eq. 6.32), A11ˢ = A11 - A12 K_s and
    Γ = [0; 𝒦1], 𝒦1 the first n-m rows of T_r K (the unmatched part of K, T = I in eq. 6.4).
    """
    n, p = K.shape
    m = rf.B2.shape[0]
    K1 = (rf.T_r @ K)[: n - m]
    A_e = K1 @ np.linalg.solve(ocf.K2, ocf.A21)
    A11s = rf.A11 - rf.A12 @ K_s
    A_c = np.block([[ocf.A11, np.zeros((n - p, n - m))], [A_e, A11s]])
    Gamma = np.vstack([np.zeros((n - p, p)), K1])
    return A_c, Gamma


def lemma_6_2(A_c: np.ndarray, Gamma: np.ndarray, Y_map: np.ndarray, *, K_f: float) -> dict[str, Any]:
    """The conditions of Lemma 6.2 for the augmented reduced-order closed loop A_c (eq. 6.34).

    Solves P1 A_c + A_cᵀ P1 + I = 0 (eq. 6.43). With ‖F_1‖ < K_f the perturbed Â_c = A_c + Γ_c of
    eq. 6.37 has Γ_c = Γ F_1 [C T̃1, C T_s] (eq. 6.36), so eq. 6.41 holds with
    υ = 1 - 2‖P1‖ ‖Γ‖ ‖[C T̃1, C T_s]‖ K_f, which must be positive.

    Parameters
    ----------
    A_c, Gamma : ndarray
        From :func:`augmented_closed_loop`.
    Y_map : (p, 2n-p-m) ndarray
        [C T̃1, C T_s]: the output y as a function of z_1 while both sliding modes hold.
    K_f : float

    Returns
    -------
    dict
        ``holds``, ``A_c_stable``, ``max_real_part``, ``P1_norm``, ``upsilon``, ``K_f_max``
        (the largest K_f for which υ > 0), ``bound_per_Kd`` (2‖P1^½ Γ‖²‖P1‖²/υ², the radius r of
        eq. 6.39 per unit K_d², ε → 0) and ``failed`` (which condition fails, or None).
    """
    poles = np.linalg.eigvals(A_c) if A_c.size else np.zeros(0, complex)
    max_re = float(np.max(poles.real)) if poles.size else -math.inf
    out: dict[str, Any] = {"A_c_stable": bool(max_re < 0), "max_real_part": max_re, "K_f": K_f}
    if not max_re < 0:
        out.update(holds=False, P1_norm=math.inf, upsilon=-math.inf, K_f_max=0.0, bound_per_Kd=math.inf,
                   failed=f"A_c of eq. 6.34 is not Hurwitz (max Re λ = {max_re:.4g})")
        return out
    P1 = sla.solve_continuous_lyapunov(A_c.T, -np.eye(A_c.shape[0]))
    P1 = 0.5 * (P1 + P1.T)
    P1_norm = float(np.linalg.norm(P1, 2))
    coupling = 2.0 * P1_norm * float(np.linalg.norm(Gamma, 2)) * float(np.linalg.norm(Y_map, 2))
    upsilon = 1.0 - coupling * K_f
    K_f_max = math.inf if coupling == 0 else 1.0 / coupling
    w, V = np.linalg.eigh(P1)
    P1_half = (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
    Kr = float(np.linalg.norm(P1_half @ Gamma, 2))
    holds = bool(upsilon > 0 and np.min(w) > 0)
    out.update(
        holds=holds, P1_norm=P1_norm, P1_min_eig=float(np.min(w)), upsilon=upsilon, K_f_max=K_f_max,
        bound_per_Kd=(2.0 * Kr**2 * P1_norm**2 / upsilon**2) if upsilon > 0 else math.inf,
        failed=None if holds else (
            f"υ = 1 - 2‖P1‖‖Γ‖‖[C T1, C T_s]‖ K_f = {upsilon:.4g} <= 0 (eq. 6.41): K_f={K_f:g} exceeds "
            f"{K_f_max:.4g}"
        ),
    )
    return out


# --------------------------------------------------------------------------------------------
# Choice of K (assumption A4, §6.6, Appendix C.3)
# --------------------------------------------------------------------------------------------


def _shrunk(region: PoleRegion) -> PoleRegion:
    """The region pulled 1 % of |re_max| inside (the optimiser aims here)."""
    assert region.re_max is not None
    mgn = 0.01 * abs(region.re_max)
    return PoleRegion(
        re_max=region.re_max - mgn,
        re_min=None if region.re_min is None else region.re_min + mgn,
        abs_max=None if region.abs_max is None else region.abs_max - mgn,
        zeta_min=None if region.zeta_min is None else min(region.zeta_min + 0.01, 0.999),
    )


_KAPPA_CAP = 1e8


def _kappas(M: np.ndarray) -> np.ndarray:
    """Eigenvalue condition numbers κ_i = ‖y_i‖ for unit right eigenvectors and Y = X⁻¹ (§4.6.2:
    ν² = n Σ κ_i²; all κ_i = 1 exactly when M is normal), capped at 1e8."""
    if M.shape[0] <= 1:
        return np.ones(M.shape[0])
    _, X = np.linalg.eig(M)
    X = X / np.linalg.norm(X, axis=0)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return np.full(M.shape[0], _KAPPA_CAP)
    k = np.linalg.norm(Y, axis=1)
    return np.minimum(np.where(np.isfinite(k), k, _KAPPA_CAP), _KAPPA_CAP)


def _gain_scale(A: np.ndarray, B: np.ndarray, region: PoleRegion) -> float:
    """s0 = (‖A‖₂ + 2|re_max|) / ‖B‖₂: the size of a gain that moves poles by the size of A."""
    assert region.re_max is not None
    return (float(np.linalg.norm(A, 2)) + 2.0 * abs(region.re_max)) / max(float(np.linalg.norm(B, 2)), 1e-300)


def _nearest_inside(poles: np.ndarray, region: PoleRegion) -> np.ndarray:
    """Each pole moved to a point of the region near it (used as a minimal-gain placement target)."""
    aim = _shrunk(region)
    assert aim.re_max is not None
    out = []
    for z in np.asarray(poles, complex):
        x, y = z.real, abs(z.imag)
        x = min(x, aim.re_max)
        if aim.re_min is not None:
            x = max(x, aim.re_min)
        if aim.zeta_min is not None and aim.zeta_min > 0:
            y = min(y, -x * math.sqrt(1 - aim.zeta_min**2) / aim.zeta_min)
        if aim.abs_max is not None and abs(complex(x, y)) > aim.abs_max:
            r = aim.abs_max / abs(complex(x, y))
            x, y = x * r, y * r
        out.append(complex(x, y if z.imag >= 0 else -y))
    # scipy's place_poles needs conjugate pairs and distinct real poles
    out = np.array(out)
    real = np.abs(out.imag) < 1e-12
    out[real] = out[real].real
    for i in np.flatnonzero(real):
        while np.sum(np.abs(out[real] - out[i]) < 1e-6) > 1:
            out[i] = out[i] - 1e-3 * abs(aim.re_max)
    return out


def _robust_gain(
    A: np.ndarray, B: np.ndarray, region: PoleRegion, *, seed: int, time_budget_s: float,
    extra: Any = None, label: str = "K",
) -> tuple[np.ndarray, dict[str, Any]]:
    """Gain K with eig(A - BK) in ``region``, A - BK nearly normal and K moderate (App. C.3, C.16).

    Candidates: :func:`~flightsmc.robust.place_state_feedback` (Theorem 4.1 / eigenvector
    conditioning, eq. C.9–C.13) with its own small gain weight and with a weight that makes the
    gain count at its natural scale s0 (:func:`_gain_scale`); a minimal-gain Tits–Yang placement
    moving only the poles outside the region; each then refined by least squares (App. C.1) on

        J(K) = Σ_i (κ_i(A - BK) - 1)² + (‖K‖_F / s0)² + ‖extra(K)‖²

    with the poles kept in the region by a penalty. The feasible candidate of least J is returned.
    ``place_state_feedback`` selects by K(W) alone, which for a nearly uncontrollable pair can pick
    gains thousands of times larger than needed; J keeps that trade visible (C.16).

    Raises
    ------
    RegionError
        If no candidate puts every pole inside the region.
    """
    n, m = B.shape
    s0 = _gain_scale(A, B, region)
    aim = _shrunk(region)
    w_pen = 1e3 / abs(region.re_max or 1.0)

    def extra_res(K: np.ndarray) -> np.ndarray:
        return np.zeros(0) if extra is None else np.asarray(extra(K), float).ravel()

    def J_of(K: np.ndarray) -> float:
        kap = _kappas(A - B @ K)
        return float(np.sum((kap - 1.0) ** 2) + np.sum((K / s0) ** 2) + np.sum(extra_res(K) ** 2))

    def residuals(theta: np.ndarray) -> np.ndarray:
        K = theta.reshape(m, n)
        M = A - B @ K
        return np.concatenate([_kappas(M) - 1.0, theta / s0, extra_res(K), w_pen * aim.violation(np.linalg.eigvals(M))])

    t0 = time.perf_counter()
    cands: list[tuple[str, np.ndarray]] = []
    last_error: RegionError | None = None
    for gw in (1e-4, 1.0 / s0**2):
        try:
            with np.errstate(all="ignore"):
                pl = place_state_feedback(A, B, region, seed=seed, gain_weight=gw, time_budget_s=time_budget_s / 3)
            cands.append((f"place_state_feedback ({pl.method}, gain weight {gw:.3g})", np.array(pl.K)))
        except RegionError as exc:
            last_error = exc
    refined: list[tuple[str, np.ndarray]] = []
    ranked = sorted(cands, key=lambda c: J_of(c[1]) + (0.0 if region.contains(np.linalg.eigvals(A - B @ c[1]))
                                                         else 1e12))
    # Refine the best candidate and, for the least gain that does the job, the open loop (K = 0).
    for name, K0 in [*ranked[:1], ("zero gain", np.zeros((m, n)))]:
        if time.perf_counter() - t0 > time_budget_s:
            break
        with np.errstate(all="ignore"):
            res = least_squares(residuals, K0.ravel(), method="trf", max_nfev=80, xtol=1e-10,
                                ftol=1e-12)
        refined.append((name + " + least-squares refinement of J (C.16)", res.x.reshape(m, n)))
    feasible = [(J_of(K), name, K) for name, K in cands + refined if region.contains(np.linalg.eigvals(A - B @ K))]
    if not feasible:
        if last_error is not None:
            raise last_error
        raise RegionError(f"no gain {label} put all poles of A - B {label} inside the region {region.text()!r}; "
                          "widen the region")
    J, name, K = min(feasible, key=lambda f: f[0])
    return K, {"method": name, "J": J, "gain_scale": s0, "kappa_max": float(np.max(_kappas(A - B @ K))),
               "gain_norm": float(np.linalg.norm(K)), "n_candidates": len(cands) + len(refined)}


def design_uncertainty_distribution(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, region: PoleRegion, *, B1_weight: float = 1.0,
    seed: int = 0, time_budget_s: float = 30.0,
) -> tuple[np.ndarray, dict[str, Any]]:
    """K (n x p) with (A, K, C) minimum phase, CK = I, zeros robustly in ``region``, K close to B.

    With T_c of eq. 6.8 and K = T_c⁻¹ [Λ; I_p] (so K̃2 = CK = I as in §6.7), the zeros of (A, K, C)
    are eig(𝒜11), 𝒜11 = Ã11 - Λ Ã21 (Proposition 6.1). Λ is the dual robust state feedback
    𝒜11ᵀ = Ã11ᵀ - Ã21ᵀ Λᵀ of App. C.3 (:func:`_robust_gain`), with the cost of eq. C.16

        J = Σ_i (κ_i(𝒜11) - 1)² + (‖Λ‖_F / s0)² + β ‖ℬ1‖_F² / ‖B‖_F²,   ℬ1 = B̃1 - Λ B̃2  (C.14)

    (κ_i the eigenvalue condition numbers: the first term is 0 iff 𝒜11 is normal, §4.6.2). In the
    dual the residual (C.14) is B̃1ᵀ - B̃2ᵀ Λᵀ, with the gain on the right, so it is added here
    rather than through ``place_state_feedback(B1=, B2=)``. ℬ1 cannot vanish when (A, B, C) has
    unstable zeros: ℬ1 = 0 means range B ⊂ range K, and then every zero of (A, B, C) is a zero
    of (A, K, C).

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    C : (p, n) array_like
        Full row rank, p < n.
    region : PoleRegion
        Where the zeros of (A, K, C) go.
    B1_weight : float
        β of eq. C.16.
    seed, time_budget_s
        Passed to the robust placement.

    Returns
    -------
    K : (n, p) ndarray
        With CK = I.
    info : dict
        ``method``, ``J``, ``B1_norm`` (‖ℬ1‖₂), ``kappa_max``, ``gain_norm``, ``Lambda``.

    Raises
    ------
    StructureError
        If (A, C) is not observable (then eig(𝒜11) contains the unobservable modes, whatever Λ).
    RegionError
        If no Λ puts eig(𝒜11) in the region.
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    n, p = A.shape[0], C.shape[0]
    if not is_observable(A, C):
        raise StructureError("(A, C) is not observable (assumption A3 of §6.2): the unobservable modes are "
                             "zeros of (A, K, C) for every K; use a minimal realisation or add outputs")
    T_c, At, Bt = observer_coordinates(A, B, C)
    q = n - p
    if q == 0:
        return np.linalg.solve(T_c, np.eye(p)), {"method": "trivial (p = n)", "B1_norm": 0.0, "J": 0.0}
    A11t, A21t = At[:q, :q], At[q:, :q]
    B1t, B2t = Bt[:q], Bt[q:]
    sb = math.sqrt(B1_weight) / max(float(np.linalg.norm(B)), 1e-300)
    Kq, info = _robust_gain(A11t.T, A21t.T, region, seed=seed, time_budget_s=time_budget_s,
                            extra=(lambda Kq: sb * (B1t - Kq.T @ B2t)) if B1_weight > 0 else None, label="Λᵀ")
    Lam = Kq.T
    K = np.linalg.solve(T_c, np.vstack([Lam, np.eye(p)]))
    info.update(B1_norm=float(np.linalg.norm(B1t - Lam @ B2t, 2)), Lambda=Lam)
    return K, info


# --------------------------------------------------------------------------------------------
# Runtime law
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverSMCLaw:
    """The nonlinear compensator of eq. 6.14 with the control law of eq. 6.22.

    State x_c = x̃ (n_xc = n), e_y = y - C x̃ and

    .. code-block:: text

        σ   = K̃2ᵀ P̃2 e_y                             (switching function of the observer, eq. 6.10)
        ν   = -ρ σ / (‖σ‖ + δ)                         (eq. 6.10 with the boundary layer of eq. 2.33)
        u   = -(SB)⁻¹ [G_l x̃ + S L e_y - S K ν]        (eq. 6.22, G_l = SA + (α/2) S)
        x̃'  = A x̃ + B u + L e_y - K ν                 (eq. 6.14a)
        ρ   = K_f ‖y‖ + K_g ‖u‖ + K_γ                 (eq. 6.6, solved exactly for this u)

    ``s`` is s = S x̃ of eq. 6.19; it obeys ṡ = -(α/2) s, so it stays 0 from x̃(0) = 0.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    S: np.ndarray
    G_l: np.ndarray
    SB_inv: np.ndarray
    K2T_P2: np.ndarray
    M: np.ndarray
    K_f: float
    K_g: float
    K_gamma: float
    delta: float
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", self.A.shape[0])

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def p(self) -> int:
        return self.C.shape[0]

    def e_y(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Output estimation error e_y = y - C x̃."""
        return np.asarray(y, float) - self.C @ xc

    def sigma(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """σ = K̃2ᵀ P̃2 e_y: zero on the observer's sliding surface S_e of eq. 6.13."""
        return self.K2T_P2 @ self.e_y(y, xc)

    def _evaluate(self, y: np.ndarray, xc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        y = np.asarray(y, float)
        ey = y - self.C @ xc
        sig = self.K2T_P2 @ ey
        v = sig / (np.linalg.norm(sig) + self.delta)
        u_lin = -self.SB_inv @ (self.G_l @ xc + self.S @ (self.L @ ey))
        b = self.M @ v  # u = u_lin - ρ b
        c = self.K_f * float(np.linalg.norm(y)) + self.K_gamma
        rho = _rho_fixed_point(c, self.K_g, u_lin, b)
        return u_lin - rho * b, -rho * v, ey, rho

    def rho(self, y: np.ndarray, xc: np.ndarray) -> float:
        """ρ(t, u, y) of eq. 6.6/6.10 at this (y, x̃)."""
        return self._evaluate(y, xc)[3]

    def nu(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """The injection ν(e_y) of eq. 6.10 (boundary layer δ)."""
        return self._evaluate(y, xc)[1]

    def u(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Control of eq. 6.22."""
        return self._evaluate(y, xc)[0]

    def s(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Switching function s = S x̃ of eq. 6.19."""
        return self.S @ xc

    def xc_dot(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Compensator dynamics of eq. 6.14a."""
        u, nu, ey, _ = self._evaluate(y, xc)
        return self.A @ xc + self.B @ u + self.L @ ey - self.K @ nu

    def stage(self, prog: Program, y: Sequence[Expr], x: Sequence[Expr], tag: str, *,
              control: bool = True) -> tuple[list[Expr], list[Expr], list[Expr]]:
        """The law as a straight-line program (:mod:`flightsmc.straight_line`): (u, s, x̃') at (y, x̃).

        With r = ρ σ/(‖σ‖ + δ) = -ν (eq. 6.10): u = -(SB)⁻¹(G_l x̃ + S L e_y) - (SB)⁻¹ S K r (eq. 6.22) and
        x̃' = A x̃ + B u + L e_y + K r (eq. 6.14a); ρ = K_f ‖y‖ + K_γ, or with K_g > 0 the fixed point of
        eq. 6.6 as :meth:`_evaluate` solves it. Without ``control`` (only x̃' is wanted: Heun's second
        stage) and with K_g = 0, u is folded into x̃' = (A + B G_x) x̃ + (L + B G_e) e_y + (K - B M) r,
        fewer terms where B has few nonzero rows.
        """
        ey = prog.affine(f"{tag}ey", [(np.eye(self.p), y), (-self.C, x)])
        sig = prog.affine(f"{tag}sig", [(self.K2T_P2, ey)])
        den = prog.let(f"{tag}den", prog.lin([(1.0, prog.norm(f"{tag}nsig", sig))], self.delta))
        Gx, Ge = -self.SB_inv @ self.G_l, -self.SB_inv @ self.S @ self.L
        if not control and self.K_g == 0.0:
            w = prog.let(f"{tag}w", prog.quot(prog.lin([(self.K_f, prog.norm(f"{tag}ny", y) if self.K_f else 0.0)],
                                                       self.K_gamma), den))
            r = [prog.let(f"{tag}r{i}", Prod((w, si))) for i, si in enumerate(sig)]
            B = self.B
            folded = [(self.A + B @ Gx, x), (self.L + B @ Ge, ey), (self.K - B @ self.M, r)]
            return [], [], prog.affine(f"{tag}xd", folded)
        ul = prog.affine(f"{tag}ul", [(Gx, x), (Ge, ey)])
        c = prog.lin([(self.K_f, prog.norm(f"{tag}ny", y) if self.K_f else 0.0)], self.K_gamma)
        if self.K_g == 0.0:
            w = prog.let(f"{tag}w", prog.quot(c, den))  # ρ / (‖σ‖ + δ)
            r = [prog.let(f"{tag}r{i}", Prod((w, si))) for i, si in enumerate(sig)]
        else:
            v = [prog.let(f"{tag}v{i}", Quot(si, den)) for i, si in enumerate(sig)]
            b = prog.affine(f"{tag}b", [(self.M, v)])
            rho = prog.let(f"{tag}rho", _rho_fixed_point_expr(prog, tag, prog.let(f"{tag}c", c), self.K_g, ul, b))
            r = [prog.let(f"{tag}r{i}", Prod((rho, vi))) for i, vi in enumerate(v)]
        mr = prog.affine(f"{tag}mr", [(self.M, r)])
        u = [prog.let(f"{tag}u{i}", prog.lin([(1.0, a), (-1.0, b)]))
             for i, (a, b) in enumerate(zip(ul, mr, strict=True))]
        s = prog.affine(f"{tag}s", [(self.S, x)])
        xdot = prog.affine(f"{tag}xd", [(self.A, x), (self.B, u), (self.L, ey), (self.K, r)])
        return u, s, xdot


def _rho_fixed_point(c: float, g: float, a: np.ndarray, b: np.ndarray) -> float:
    """The ρ >= c with ρ = c + g‖a - ρ b‖ (unique when g‖b‖ < 1).

    (ρ - c)² = g²‖a - ρb‖² is a quadratic whose larger root is the fixed point; its value at
    ρ = c is <= 0, so that root exists and is >= c.
    """
    if g == 0.0:
        return c
    bb = float(b @ b)
    ab = float(a @ b)
    aa = float(a @ a)
    g2 = g * g
    qa = 1.0 - g2 * bb
    if qa <= 1e-12:  # outside the design's guarantee g‖M‖ < 1: use the bound of ‖u‖ instead
        return (c + g * math.sqrt(aa)) / max(1.0 - g * math.sqrt(bb), 1e-3)
    qb = c - g2 * ab
    disc = max(qb * qb - qa * (c * c - g2 * aa), 0.0)
    return (qb + math.sqrt(disc)) / qa


def _rho_fixed_point_expr(prog: Program, tag: str, c: Expr, g: float, a: Sequence[Expr], b: Sequence[Expr]) -> Expr:
    """:func:`_rho_fixed_point` as a straight-line expression (both branches, the one taken evaluated)."""
    dot = lambda name, p, q: prog.let(name, prog.lin([(1.0, Prod((pi, qi))) for pi, qi in zip(p, q, strict=True)]))  # noqa: E731
    bb, ab, aa = dot(f"{tag}bb", b, b), dot(f"{tag}ab", a, b), dot(f"{tag}aa", a, a)
    g2 = g * g
    qa = prog.let(f"{tag}qa", prog.lin([(-g2, bb)], 1.0))
    qb = prog.let(f"{tag}qb", prog.lin([(1.0, c), (-g2, ab)]))
    disc = Max((prog.lin([(1.0, Prod((qb, qb))), (-1.0, Prod((qa, prog.lin([(1.0, Prod((c, c))), (-g2, aa)]))))]), 0.0))
    outside = Quot(prog.lin([(1.0, c), (g, Sqrt(aa))]), Max((prog.lin([(-g, Sqrt(bb))], 1.0), 1e-3)))
    return IfLe(qa, 1e-12, outside, Quot(prog.lin([(1.0, qb), (1.0, Sqrt(disc))]), qa))


def _mat(matrices: Mapping[str, Any], name: str, shape: tuple[int, int]) -> np.ndarray:
    if name not in matrices:
        raise DesignError(f"matrices.{name} is missing: an observer design needs K, L, S and P2")
    M = np.asarray(matrices[name], float)
    if M.ndim != 2 or M.shape != shape:
        got = "x".join(str(d) for d in M.shape)
        raise DesignError(f"matrices.{name} must be {shape[0]}x{shape[1]} for this plant, got {got}")
    return M


def runtime_law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float]) -> ObserverSMCLaw:
    """The runtime law (eq. 6.10, 6.14, 6.22) from a design's matrices and gains.

    Raises
    ------
    DesignError
        On a missing matrix, a wrong shape (naming the matrix and the expected shape), or SB
        singular for this plant.
    """
    n, m, p = triple.n, triple.m, triple.p
    K = _mat(matrices, "K", (n, p))
    L = _mat(matrices, "L", (n, p))
    S = _mat(matrices, "S", (m, n))
    P2 = _mat(matrices, "P2", (p, p))
    if "A22s" in matrices:
        _mat(matrices, "A22s", (p, p))
    if "K_s" in matrices:
        _mat(matrices, "K_s", (m, n - m))
    A, B, C = triple.A, triple.B, triple.C
    SB = S @ B
    if rank_tol(SB) < m:
        raise DesignError("SB is singular for this plant: the design does not match the triple")
    alpha = float(gains.get("alpha", 0.0))
    SB_inv = np.linalg.inv(SB)
    G_l = S @ A + 0.5 * alpha * S
    K2 = C @ K
    return ObserverSMCLaw(
        A=A, B=B, C=C, K=K, L=L, S=S, G_l=G_l, SB_inv=SB_inv, K2T_P2=K2.T @ P2,
        M=SB_inv @ S @ K, K_f=float(gains.get("K_f", 0.0)), K_g=float(gains.get("K_g", 0.0)),
        K_gamma=float(gains.get("K_gamma", 0.0)), delta=float(gains.get("delta", 1e-3)),
    )


# --------------------------------------------------------------------------------------------
# Design
# --------------------------------------------------------------------------------------------


def _linearised_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray,
                     S: np.ndarray, G_l: np.ndarray, G_nu: np.ndarray, *, A_p: np.ndarray | None = None,
                     B_p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The law near the origin, where ν = -G_nu e_y (inside the boundary layer of eq. 2.33).

    Returns the closed loop of [x; x̃] (plant (A_p, B_p, C), compensator designed on (A, B, C))
    and the compensator's own matrix (y held at zero), whose eigenvalues set the fastest
    dynamics a sampled implementation must integrate: with u = -(SB)⁻¹[G_l x̃ + S L_i e_y],
    L_i = L + K G_nu, the compensator is
    x̃' = [A - B(SB)⁻¹G_l - (I - B(SB)⁻¹S) L_i C] x̃ + (I - B(SB)⁻¹S) L_i y.
    """
    n = A.shape[0]
    A_p = A if A_p is None else A_p
    B_p = B if B_p is None else B_p
    SB_inv = np.linalg.inv(S @ B)
    Linj = L + K @ G_nu
    Ux = -SB_inv @ S @ Linj @ C
    Uxc = -SB_inv @ (G_l - S @ Linj @ C)
    loop = np.block([[A_p + B_p @ Ux, B_p @ Uxc], [B @ Ux + Linj @ C, A + B @ Uxc - Linj @ C]])
    comp = A - B @ SB_inv @ G_l - (np.eye(n) - B @ SB_inv @ S) @ Linj @ C
    return loop, comp


#: Range searched for the boundary layer δ when it is chosen automatically.
_DELTA_RANGE = (1e-6, 1e6)


def _pick_delta(excess: Any) -> float:
    """Smallest δ in :data:`_DELTA_RANGE` with excess(δ) <= 1 (bisection on log δ)."""
    d_min, d_max = _DELTA_RANGE
    hi = 1.0
    while excess(hi) > 1.0:
        hi *= 10.0
        if hi > d_max:
            raise DesignError(
                f"no boundary layer δ <= {d_max:g} keeps the linearised closed-loop poles within max_pole; "
                "lower K_gamma or raise max_pole"
            )
    lo = hi / 10.0
    while excess(lo) <= 1.0:
        if lo <= d_min:
            return d_min
        hi, lo = lo, lo / 10.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if excess(mid) <= 1.0:
            hi = mid
        else:
            lo = mid
        if hi / lo < 1.001:
            break
    return hi


#: re_max of the sliding regions tried when ``options.region`` is None (abs_max of DEFAULT_REGION).
_SLIDING_RE_MAX = (-0.5, -1.0, -2.0)
#: re_max of the observer regions tried when ``options.observer_region`` is None.
_OBSERVER_RE_MAX = (-2.0, -4.0)


def elementwise_sensitivity(A: np.ndarray, B: np.ndarray, Acl: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """First-order sensitivity of the closed-loop poles to relative perturbations of A and B.

    With every entry of A and B scaled by (1 + ε_ij), |ε_ij| <= f, a simple closed-loop pole λ_k
    moves by dλ_k = Σ ε_ij A_ij a_i b_j + Σ ε_ij B_ij a_i c_j to first order, with a the plant part
    of its left eigenvector (y_kᴴ x_k = 1), b the plant part of its right eigenvector and c the
    control it produces (u = U z). So Re λ_k can grow by at most f σ_k with
    σ_k = Σ |A_ij| |Re a_i b_j| + Σ |B_ij| |Re a_i c_j|.

    Parameters
    ----------
    A, B : ndarray
        Plant matrices.
    Acl : (n + n_c, n + n_c) ndarray
        Closed loop whose first n states are the plant's: Acl[:n] = [A + B U_x, B U_c].
    n : int

    Returns
    -------
    re, sigma : ndarray
        Re λ_k and σ_k for every closed-loop pole.
    """
    lam, X = np.linalg.eig(Acl)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return lam.real, np.full(lam.size, math.inf)
    BU = Acl[:n] - np.hstack([A, np.zeros((n, Acl.shape[0] - n))])
    U = np.linalg.lstsq(B, BU, rcond=None)[0]
    sigma = np.empty(lam.size)
    for k in range(lam.size):
        a, b, c = Y[k, :n], X[:n, k], U @ X[:, k]
        sigma[k] = (np.sum(np.abs(A) * np.abs(np.real(np.outer(a, b))))
                    + np.sum(np.abs(B) * np.abs(np.real(np.outer(a, c)))))
    return lam.real, sigma


def elementwise_margin(A: np.ndarray, B: np.ndarray, Acl: np.ndarray, n: int) -> float:
    """The relative entry perturbation f of A and B that the closed loop survives to first order:
    min_k (-Re λ_k)/σ_k (:func:`elementwise_sensitivity`)."""
    re, sigma = elementwise_sensitivity(A, B, Acl, n)
    with np.errstate(divide="ignore"):
        return float(np.min(np.where(sigma > 0, -re / sigma, math.inf)))


def worst_direction_abscissa(A: np.ndarray, B: np.ndarray, loop: Any, n: int, f: float) -> float:
    """Largest closed-loop real part over the first-order worst-case entry perturbations of size f.

    For each closed-loop pole λ_k (one of each conjugate pair) the plant is perturbed in the
    direction that increases Re λ_k most to first order (:func:`elementwise_sensitivity`):
    ΔA_ij = f sign(A_ij Re a_i b_j) A_ij, ΔB_ij = f sign(B_ij Re a_i c_j) B_ij, and the perturbed
    loop's spectral abscissa is computed exactly. ``loop(A_p, B_p)`` returns the closed loop with
    the plant replaced. A negative value means stable under all these structured perturbations.
    """
    Acl = loop(A, B)
    lam, X = np.linalg.eig(Acl)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return math.inf
    BU = Acl[:n] - np.hstack([A, np.zeros((n, Acl.shape[0] - n))])
    U = np.linalg.lstsq(B, BU, rcond=None)[0]
    worst = -math.inf
    for k in range(lam.size):
        if lam[k].imag < -1e-9:
            continue
        a, b, c = Y[k, :n], X[:n, k], U @ X[:, k]
        dA = f * np.sign(A * np.real(np.outer(a, b))) * A
        dB = f * np.sign(B * np.real(np.outer(a, c))) * B
        worst = max(worst, float(np.max(np.linalg.eigvals(loop(A + dA, B + dB)).real)))
    return worst


def design_observer(triple: DesignTriple, options: ObserverOptions | None = None) -> SMCDesign:
    """Observer-based dynamic output-feedback sliding-mode design of thesis Chapter 6.

    Parameters
    ----------
    triple : DesignTriple
        Plant (A, B, C) with m <= p < n (eq. 6.1), controllable and observable (A3), rank(CB) > 0
        (§6.6); D is ignored.
    options : ObserverOptions, optional

    When ``options.region`` (``observer_region``) is None, the sliding (observer) regions with
    re_max in :data:`_SLIDING_RE_MAX` (:data:`_OBSERVER_RE_MAX`) and the default abs_max are all
    designed and the combination with the smallest :func:`worst_direction_abscissa` of the
    linearised closed loop at ``options.uncertainty`` is kept, preferring those whose compensator
    is no faster than ``max_pole`` (``info["sampled_ok"]``) (``info["candidates"]`` lists
    them); a given region is used as is.

    Returns
    -------
    SMCDesign
        ``method="observer"`` with matrices ``K``, ``L``, ``A22s``, ``P2``, ``S``, ``K_s``, ``G_l``,
        ``T`` (T̃ of Prop. 6.1), ``T_r`` (regular form); gains ``alpha``, ``delta``, ``K_f``,
        ``K_g``, ``K_gamma``; ``sliding_poles`` = eig(A_c) of eq. 6.34; ``robustness`` = §4.6.2
        measures of A_c.

    Raises
    ------
    StructureError
        (A, B) uncontrollable, (A, C) unobservable, rank(CB) = 0, p < m or p = n, B or C rank
        deficient; a given K with rank(CK) < p or (A, K, C) not minimum phase.
    RegionError
        A region is invalid or cannot be reached.
    DesignError
        Lemma 6.2 fails on the design, no δ satisfies max_pole, K_g >= 1/‖(SB)⁻¹SK‖, or bad options.
    """
    t_start = time.perf_counter()
    opts = options or ObserverOptions()
    an = analyze(triple)
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    if not an.controllable:
        raise StructureError("(A, B) is not controllable (assumption A3 of §6.2): the sliding gain K_s needs "
                             "(A11, A12) controllable; remove uncontrollable states or add inputs")
    if not an.observable:
        raise StructureError("(A, C) is not observable (assumption A3 of §6.2): the compensator of eq. 6.14 "
                             "cannot reconstruct unobservable modes; use a minimal realisation or add outputs")
    if an.rank_CB == 0:
        raise StructureError("rank(CB)=0: the observer-based design needs rank(CB) > 0 (§6.6: the case "
                             "rank(CB)=0 may not be solved by this method); measure an output with relative "
                             "degree one, e.g. a rate")
    if p < m:
        raise StructureError(f"p={p} outputs < m={m} inputs: eq. 6.1 needs m <= p; drop inputs or add outputs")
    if p >= n:
        raise StructureError(f"p={p} outputs = n={n} states: eq. 6.1 needs p < n; with the whole state measured "
                             "use state feedback (or method='static' if the zeros allow)")
    if rank_tol(C) < p:
        raise StructureError(f"C has rank {rank_tol(C)} < p={p}: remove redundant outputs")
    rf = regular_form(A, B)
    if opts.K is not None:
        K_given = np.asarray(opts.K, float)
        if K_given.shape != (n, p):
            raise DesignError(f"options.K: expected shape {n}x{p} (n x p), got {'x'.join(map(str, K_given.shape))}")
    if opts.K_s is not None:
        K_s_given = np.asarray(opts.K_s, float)
        if K_s_given.shape != (m, n - m):
            raise DesignError(f"options.K_s: expected shape {m}x{n - m} (m x (n-m)), got "
                              f"{'x'.join(map(str, K_s_given.shape))}")
    slide_regions = [opts.region] if opts.region is not None else [
        PoleRegion(re_max=r, abs_max=DEFAULT_REGION.abs_max) for r in _SLIDING_RE_MAX]
    obs_regions = [opts.observer_region] if opts.observer_region is not None else [
        PoleRegion(re_max=r, abs_max=DEFAULT_OBSERVER_REGION.abs_max) for r in _OBSERVER_RE_MAX]
    if opts.K is not None:
        obs_regions = obs_regions[:1]
    if opts.K_s is not None:
        slide_regions = slide_regions[:1]
    for reg in slide_regions + obs_regions:
        reg.validate()

    # Step 1: K (assumption A4) and step 3: K_s (App. C.3) for each candidate region ----------
    K_cands: list[tuple[PoleRegion, np.ndarray, dict[str, Any]]] = []
    first_error: FlightSmcError | None = None
    for reg in obs_regions:
        if opts.K is not None:
            K_cands.append((reg, K_given, {"method": "given (§6.6)"}))
            continue
        try:
            K, k_info = design_uncertainty_distribution(A, B, C, reg, B1_weight=opts.B1_weight, seed=opts.seed,
                                                        time_budget_s=opts.time_budget_s)
            K_cands.append((reg, K, k_info))
        except RegionError as exc:
            first_error = first_error or exc
    Ks_cands: list[tuple[PoleRegion, np.ndarray, dict[str, Any]]] = []
    for reg in slide_regions:
        if opts.K_s is not None:
            Ks_cands.append((reg, K_s_given, {"method": "given"}))
            continue
        try:
            K_s, ks_info = _robust_gain(rf.A11, rf.A12, reg, seed=opts.seed, time_budget_s=opts.time_budget_s,
                                        label="K_s")
            Ks_cands.append((reg, K_s, ks_info))
        except RegionError as exc:
            first_error = first_error or exc
    results = []
    for obs_region, K, k_info in K_cands:
        for region, K_s, ks_info in Ks_cands:
            try:
                results.append(_assemble(triple, an, rf, opts, region, obs_region, K, k_info, K_s, ks_info))
            except FlightSmcError as exc:
                first_error = first_error or exc
    if not results:
        assert first_error is not None
        raise first_error
    best = min(results, key=lambda d: (not d.info["sampled_ok"], d.info["worst_direction_abscissa"]))
    tuned = _flight_tuned(triple, an, rf, opts, best)
    if tuned is not None:
        results.append(tuned)
        best = tuned
    info = dict(best.info)
    if opts.complementary:
        info["complementary"] = {str(k): float(v) for k, v in opts.complementary.items()}
    if not info["compensator_stable"]:
        unstable = [complex(*z) for z in info["compensator_poles"] if z[0] >= 0]
        info.setdefault("warnings", []).append(
            f"the compensator's own dynamics are unstable (poles {format_complex(unstable, 3)}"
            "): no stable one was found for these regions and this rate; it flies only while the loop is closed")
    info["candidates"] = [
        {"region": d.info["region"], "observer_region": d.info["observer_region"],
         "elementwise_margin": d.info["elementwise_margin"],
         "worst_direction_abscissa": d.info["worst_direction_abscissa"]}
        for d in results]
    info["design_time_s"] = time.perf_counter() - t_start
    return SMCDesign(method=best.method, triple=best.triple, analysis=best.analysis, matrices=best.matrices,
                     gains=best.gains, sliding_poles=best.sliding_poles, robustness=best.robustness, info=info)


def _flight_tuned(triple: DesignTriple, an: Any, rf: RegularForm, opts: ObserverOptions,
                  first: SMCDesign) -> SMCDesign | None:
    """The first design refined for flight (:mod:`flightsmc.smc.observer_tuning`), or None when the
    triple has no flight condition or the tuning is off."""
    from dataclasses import replace

    from ..flight_tuning import FlightObjective, TuningProblem, tuning_decay_rate
    from .observer_tuning import observer_loop, tune_observer

    if not opts.flight_tuning or opts.tuning_evals == 0 or (opts.K is not None and opts.K_s is not None):
        return None
    try:
        problem = TuningProblem(triple, opts.controller_hz,
                                FlightObjective(turbulence=opts.turbulence, output_scale=opts.output_scale,
                                                complementary=opts.complementary, decay_rate=tuning_decay_rate(triple),
                                                sensor_noise=opts.sensor_noise))
    except DesignError:
        return None  # no flight condition (a thesis example): the region-based design stands
    M, g = first.matrices, first.gains
    region = PoleRegion(**first.info["region"])
    obs_region = PoleRegion(**first.info["observer_region"])
    par, report = tune_observer(
        problem, rf, M["K"], M["K_s"], np.diag(M["A22s"]), g["K_gamma"] / g["delta"], alpha=opts.alpha,
        zero_re_max=obs_region.re_max if opts.observer_region is not None else -0.1,
        sliding_re_max=region.re_max if opts.region is not None else -0.2, max_pole=opts.max_pole,
        evals=opts.tuning_evals)
    delta, K_gamma = opts.delta, opts.K_gamma
    if opts.delta is None:
        loop, _ = observer_loop(triple.A, triple.B, triple.C, par.K, par.L, par.S, par.G_l, par.G_nu, problem.T)
        K2P2 = (triple.C @ par.K).T @ par.P2
        sigma_rms = problem.signal_rms(loop, K2P2, -K2P2 @ triple.C)
        delta = max(opts.boundary_sigmas * sigma_rms, 1e-9)
        K_gamma = par.g * delta
    tuned_opts = replace(opts, delta=delta, K_gamma=K_gamma, A22s_poles=tuple(par.a22.tolist()))
    design = _assemble(triple, an, rf, tuned_opts, region, obs_region, par.K,
                       {"method": "flight tuning (observer_tuning) from " + first.info["K_choice"].get("method", "")},
                       par.K_s, {"method": "flight tuning (observer_tuning)"})
    info = dict(design.info)
    info["flight_tuning"] = report | {"delta_rule": f"delta = {opts.boundary_sigmas:g} x predicted RMS of ||sigma||"
                                      if opts.delta is None else "given"}
    return replace(design, info=info)


def _assemble(triple: DesignTriple, an: Any, rf: RegularForm, opts: ObserverOptions, region: PoleRegion,
              obs_region: PoleRegion, K: np.ndarray, k_info: dict[str, Any], K_s: np.ndarray,
              ks_info: dict[str, Any]) -> SMCDesign:
    """Steps 2, 4 and 5 of the design for a chosen K and K_s (see :func:`design_observer`)."""
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    k_info = dict(k_info)
    ocf = observer_canonical_form(A, B, C, K)
    K_zeros = invariant_zeros(A, K, C)
    bad = [z for z in K_zeros if z.real >= -ZERO_TOL]
    if bad:
        raise StructureError(
            "(A, K, C) is not minimum phase (assumption A4 of §6.2): zeros "
            + format_complex(bad)
            + "; choose K so that 𝒜11 of Proposition 6.1 is stable (or leave options.K unset)"
        )

    # Step 2: A22s, P2, L (eq. 6.9b, 6.11, 6.15) ----------------------------------------------
    a22 = opts.A22s_poles if opts.A22s_poles is not None else (DEFAULT_A22S_POLE,)
    if len(a22) == 1:
        a22 = a22 * p
    if len(a22) != p:
        raise DesignError(f"A22s_poles: expected 1 or p={p} values, got {len(a22)}")
    A22s = np.diag(np.asarray(a22, float))
    P2 = lyapunov_P2(A22s)
    L = observer_gain(ocf, A22s)
    obs_poles = np.sort_complex(np.linalg.eigvals(A - L @ C))
    if np.any(obs_poles.real >= 0):  # pragma: no cover - guaranteed by the construction
        raise DesignError(f"internal check failed: A - LC is not Hurwitz (eigenvalues {obs_poles})")

    # Step 3: S (eq. 6.27, 6.28) ----------------------------------------------------------
    A11s = rf.A11 - rf.A12 @ K_s
    comp_poles = np.sort_complex(np.linalg.eigvals(A11s))
    S = np.hstack([K_s, np.eye(m)]) @ rf.T_r
    G_l = S @ A + 0.5 * opts.alpha * S

    # Step 4: Lemma 6.2 on A_c (eq. 6.34) -----------------------------------------------------
    A_c, Gamma = augmented_closed_loop(ocf, rf, K, K_s)
    T_s = rf.T_r.T @ np.vstack([np.eye(n - m), -K_s])
    Y_map = np.hstack([C @ ocf.T1, C @ T_s])
    lemma = lemma_6_2(A_c, Gamma, Y_map, K_f=opts.K_f)
    if not lemma["holds"]:
        raise DesignError(
            f"Lemma 6.2 is violated: {lemma['failed']}; eig(𝒜11) = {np.round(ocf.zeros, 4).tolist()}, "
            f"eig(A11 - A12 K_s) = {np.round(comp_poles, 4).tolist()}. Give a K with (A, K, C) minimum phase "
            "and a K_s that stabilises (A11, A12), or lower K_f"
        )
    sliding_poles = np.sort_complex(np.linalg.eigvals(A_c))

    # Step 5: gains, δ and the linearised closed loop -----------------------------------------
    SB_inv = np.linalg.inv(S @ B)
    M = SB_inv @ S @ K
    M_norm = float(np.linalg.norm(M, 2))
    if opts.K_g * M_norm >= 1.0:
        raise DesignError(
            f"K_g={opts.K_g:g} violates K_g < 1/‖(SB)⁻¹SK‖ = {1.0 / M_norm:.4g}: ρ = K_f‖y‖ + K_g‖u‖ + K_γ "
            "(eq. 6.6) then has no finite solution for the u it produces; lower K_g"
        )
    K2T_P2 = ocf.K2.T @ P2

    def loop(delta: float) -> tuple[np.ndarray, np.ndarray]:
        return _linearised_loop(A, B, C, K, L, S, G_l, (opts.K_gamma / delta) * K2T_P2)

    def speeds(delta: float) -> tuple[float, float]:
        cl, comp = loop(delta)
        return float(np.max(np.abs(np.linalg.eigvals(cl)))), float(np.max(np.abs(np.linalg.eigvals(comp))))

    cl_base, comp_base = speeds(math.inf)
    # The injection must keep the closed loop within max_pole, and must not make the compensator (the
    # dynamics a sampled controller integrates with y held) faster than max_pole, or more than 25 % faster
    # than the linear design already makes it.
    comp_cap = max(opts.max_pole, 1.25 * comp_base)

    def excess(delta: float) -> float:
        cl, comp = speeds(delta)
        return max(cl / opts.max_pole, comp / comp_cap)

    if opts.delta is None and opts.K_gamma == 0:
        delta, delta_source = 1.0, "K_gamma = 0: no injection at the origin, δ = 1 only scales ν away from it"
    elif opts.delta is None:
        if cl_base > opts.max_pole:
            raise DesignError(
                f"the linear closed loop already has a pole of |λ| = {cl_base:.4g} > max_pole={opts.max_pole:g} rad/s "
                "without injection (ν = 0); slow the regions (abs_max), A22s_poles or alpha, or raise max_pole"
            )
        delta = _pick_delta(excess)
        delta_source = (f"smallest δ with every linearised closed-loop pole |λ| <= max_pole={opts.max_pole:g} and the "
                        f"compensator no faster than {comp_cap:.4g} rad/s")

        def comp_abscissa(d: float) -> float:
            return float(np.max(np.linalg.eigvals(loop(d)[1]).real))

        if comp_abscissa(delta) >= 0 and comp_abscissa(_DELTA_RANGE[1]) < 0:
            # A stronger injection made the compensator's own dynamics unstable: take the smallest δ above that
            # keeps them stable (a stable compensator is chosen whenever one exists, issue 12).
            lo_d, hi_d = delta, _DELTA_RANGE[1]
            for _ in range(60):
                mid = math.sqrt(lo_d * hi_d)
                lo_d, hi_d = (lo_d, mid) if comp_abscissa(mid) < 0 else (mid, hi_d)
                if hi_d / lo_d < 1.001:
                    break
            delta = hi_d
            delta_source += "; raised to the smallest δ whose compensator is stable"
    else:
        delta = float(opts.delta)
        delta_source = "given"
        cl_speed = speeds(delta)[0]
        if cl_speed > opts.max_pole:
            raise DesignError(
                f"delta={delta:g} gives a linearised closed-loop pole of |λ| = {cl_speed:.4g} rad/s > "
                f"max_pole={opts.max_pole:g} (injection gain K_γ/δ = {opts.K_gamma / delta:.4g}); raise delta, lower "
                "K_gamma, or raise max_pole"
            )
    Acl, Acomp = loop(delta)
    cl_poles = np.sort_complex(np.linalg.eigvals(Acl))
    comp_self_poles = np.sort_complex(np.linalg.eigvals(Acomp))
    if np.any(cl_poles.real >= 0):
        raise DesignError(f"internal check failed: linearised closed loop not Hurwitz (poles {cl_poles})")
    bl_poles = np.sort_complex(np.linalg.eigvals(A22s - (opts.K_gamma / delta) * ocf.K2 @ K2T_P2))

    margin = elementwise_margin(A, B, Acl, n)
    G_nu = (opts.K_gamma / delta) * K2T_P2
    worst = worst_direction_abscissa(
        A, B, lambda Ap, Bp: _linearised_loop(A, B, C, K, L, S, G_l, G_nu, A_p=Ap, B_p=Bp)[0], n, opts.uncertainty)
    measures = robustness_measures(A_c)
    unstable = [z for z in an.invariant_zeros if z.real >= -ZERO_TOL]
    T_rK = rf.T_r @ K
    p_prime = rank_tol(T_rK[: n - m]) if n > m else 0
    info = {
        "reason": an.reason,
        "unstable_zeros": complex_pairs(np.array(unstable, dtype=complex)) if unstable else [],
        "region": region.to_dict(),
        "observer_region": obs_region.to_dict(),
        "K_choice": {k: v for k, v in k_info.items() if k != "Lambda"},
        "K_zeros": complex_pairs(K_zeros),
        "A11_observer_poles": complex_pairs(ocf.zeros),
        "B1_script_norm": float(np.linalg.norm(ocf.B1, 2)),
        "p_prime": int(p_prime),
        "A_minus_LC_poles": complex_pairs(obs_poles),
        "A22s_poles": list(a22),
        "compensator_sliding_poles": complex_pairs(comp_poles),
        "K_s_choice": ks_info,
        "robustness_A11_observer": robustness_measures(ocf.A11).to_dict(),
        "robustness_A11s": robustness_measures(A11s).to_dict(),
        "lemma_6_2": lemma,
        "delta_source": delta_source,
        "injection_gain": opts.K_gamma / delta,
        "boundary_layer_poles": complex_pairs(bl_poles),
        "M_norm": M_norm,
        "K_g_limit": 1.0 / M_norm if M_norm > 0 else math.inf,
        "max_pole": opts.max_pole,
        "closed_loop_poles": complex_pairs(cl_poles),
        "fastest_pole": float(np.max(np.abs(cl_poles))),
        "compensator_poles": complex_pairs(comp_self_poles),
        "compensator_stable": bool(np.all(comp_self_poles.real < 0)),
        "compensator_fastest": float(np.max(np.abs(comp_self_poles))),
        "compensator_fastest_without_injection": comp_base,
        "sampled_ok": bool(np.max(np.abs(comp_self_poles)) <= opts.max_pole),
        "elementwise_margin": margin,
        "worst_direction_abscissa": worst,
        "uncertainty": opts.uncertainty,
        "A_c": A_c,
        "Gamma": Gamma,
    }
    return SMCDesign(
        method="observer",
        triple=triple,
        analysis=an.to_dict(),
        matrices={"K": K, "L": L, "A22s": A22s, "P2": P2, "S": S, "K_s": K_s, "G_l": G_l, "T": ocf.T,
                  "T_r": rf.T_r},
        gains={"alpha": opts.alpha, "delta": delta, "K_f": opts.K_f, "K_g": opts.K_g, "K_gamma": opts.K_gamma},
        sliding_poles=sliding_poles,
        robustness=measures.to_dict(),
        info=info,
    )
