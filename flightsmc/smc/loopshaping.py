"""Glover–McFarlane H∞ loop shaping for the ideal model of model following (thesis §7.3.2).

The loop-shaping design procedure (McFarlane & Glover) in four steps:

1. shape the plant, G_s = W2 G W1 (:func:`shape_plant`), with W1 = diag(g_i (s + a_i)/s) (PI
   weights with alignment gains g_i) and W2 a constant diagonal output weight;
2. robustly stabilise the normalised left coprime factors of G_s (:func:`ncfsyn`): two Riccati
   equations (eq. 7.10) give γ_o = sqrt(1 + λmax(ZX)) (eq. 7.16) without iteration, and for a
   γ > γ_o the central controller (eq. 7.17) and its observer form (eq. 7.18);
3. the controller of the plant is K = W1 K∞ W2;
4. a constant prefilter gives unit steady-state gain from the reference to the controlled outputs
   (:func:`prefilter`).

python-control has no ``ncfsyn``; this module builds it on :func:`scipy.linalg.solve_continuous_are`.

Sign convention: the controllers here are for *positive* feedback u = K y, as in Skogestad &
Postlethwaite §9.4 and the thesis (eq. 7.17, 7.18).

References
----------
D. McFarlane and K. Glover, "A loop-shaping design procedure using H∞ synthesis", IEEE TAC 37(6),
1992. S. Skogestad and I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley 2005,
§9.4 (eq. 9.66–9.67, observer form 9.76–9.77; Example 9.3 gives γ_min = 2.34).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import DesignError
from ..ideal_model import require_stable_model, unit_gain_prefilter

__all__ = [
    "DEFAULT_A",
    "DEFAULT_W2_RATE",
    "ShapingWeights",
    "ShapedPlant",
    "NCFSynthesis",
    "shape_plant",
    "ncfsyn",
    "observer_controller",
    "prefilter",
    "alignment_gains",
    "robust_stability_gain",
]

#: W1 corners a_i of the thesis (§7.3.2), distinct on purpose: repeated corners give the shaped
#: plant repeated eigenvalues and zeros, which make its eigenvectors ill-conditioned.
DEFAULT_A = (5.0, 4.95, 4.88, 4.98)
#: W2 weight of the outputs beyond the m controlled ones (the thesis's rate outputs p, q).
DEFAULT_W2_RATE = 0.2
#: Smallest relative gap |a_i - a_j| / max(a_i, a_j) accepted between W1 corners.
MIN_CORNER_GAP = 1e-3


@dataclass(frozen=True)
class ShapingWeights:
    """The weights of G_s = W2 G W1.

    Attributes
    ----------
    a : tuple of float
        W1 corners (rad/s): W1_i(s) = g_i (s + a_i)/s, one per input, distinct and > 0.
    w2 : tuple of float
        W2 = diag(w2), one per output, > 0.
    gains : tuple of float
        Alignment gains g_i (> 0), one per input.
    """

    a: tuple[float, ...]
    w2: tuple[float, ...]
    gains: tuple[float, ...]

    def validate(self, m: int, p: int) -> None:
        """Check sizes, signs and distinct corners.

        Raises
        ------
        DesignError
            Naming the weight, what size it should have and what came, or the repeated corners.
        """
        for name, vals, size in (("W1 corners a", self.a, m), ("W1 alignment gains", self.gains, m),
                                 ("W2", self.w2, p)):
            if len(vals) != size:
                what = "inputs" if size == m and name != "W2" else "outputs"
                raise DesignError(f"{name}: expected {size} values (one per plant {what}), got {len(vals)}")
            arr = np.asarray(vals, dtype=float)
            if not np.all(np.isfinite(arr) & (arr > 0)):
                raise DesignError(f"{name}: expected finite values > 0, got {list(vals)}")
        a = np.asarray(self.a, dtype=float)
        for i in range(m):
            for j in range(i + 1, m):
                if abs(a[i] - a[j]) <= MIN_CORNER_GAP * max(a[i], a[j]):
                    raise DesignError(
                        f"W1 corners a[{i}] = {a[i]:g} and a[{j}] = {a[j]:g} are repeated: the shaped plant "
                        f"would have a repeated zero at -{a[i]:g} and repeated sliding modes whose eigenvectors "
                        "are ill-conditioned (thesis §7.3.2, Table 7.3); choose distinct corners, e.g. "
                        f"{list(DEFAULT_A[:m]) if m <= len(DEFAULT_A) else 'a_i = 5 - 0.05 i'}"
                    )


@dataclass(frozen=True)
class ShapedPlant:
    """G_s = W2 G W1 in state space, states [x; x_w] (plant, then W1 integrators).

    With W1 realised as x_w' = u_s, u = diag(g a) x_w + diag(g) u_s:

    .. code-block:: text

        A_s = [ A  B diag(g a) ]   B_s = [ B diag(g) ]   C_s = [ W2 C   W2 D diag(g a) ]
              [ 0      0       ]         [    I      ]

    and D_s = W2 D diag(g).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    weights: ShapingWeights

    @property
    def n(self) -> int:
        return self.A.shape[0]


def shape_plant(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | None = None, *,
                weights: ShapingWeights) -> ShapedPlant:
    """The shaped plant G_s = W2 G W1 (thesis §7.3.2 step 1, Fig. 7.1).

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (p, m) array_like
        The plant G.
    weights : ShapingWeights

    Raises
    ------
    DesignError
        If a weight has the wrong size, a non-positive entry or repeated corners.
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    D = np.zeros((p, m)) if D is None else np.asarray(D, dtype=float)
    weights.validate(m, p)
    a, g, w2 = (np.asarray(v, dtype=float) for v in (weights.a, weights.gains, weights.w2))
    ga = np.diag(g * a)
    W2 = np.diag(w2)
    A_s = np.block([[A, B @ ga], [np.zeros((m, n)), np.zeros((m, m))]])
    B_s = np.vstack([B @ np.diag(g), np.eye(m)])
    C_s = np.hstack([W2 @ C, W2 @ D @ ga])
    D_s = W2 @ D @ np.diag(g)
    return ShapedPlant(A=A_s, B=B_s, C=C_s, D=D_s, weights=weights)


def alignment_gains(A: np.ndarray, B: np.ndarray, C: np.ndarray, a: Sequence[float], *, crossover: float,
                    pairs: Sequence[int] | None = None, w2: Sequence[float] | None = None) -> tuple[float, ...]:
    """Per-channel alignment gains g_i that put each paired loop's crossover at ``crossover``.

    Input i is paired with output ``pairs[i]`` (default i, the thesis's Table 7.2 pilot pairing);
    g_i = 1 / |w2_j G_ji(jω_c) (jω_c + a_i)/(jω_c)| so that the shaped diagonal element has unit
    gain at ω_c (the thesis's "alignment gain", §7.3.2).

    Raises
    ------
    DesignError
        If a paired element has no gain at ω_c (the input does not drive that output).
    """
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    m, p = B.shape[1], C.shape[0]
    pairs = list(range(m)) if pairs is None else list(pairs)
    w2v = np.ones(p) if w2 is None else np.asarray(w2, dtype=float)
    s = 1j * crossover
    G = C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B)
    gains = []
    for i, j in enumerate(pairs):
        mag = abs(w2v[j] * G[j, i] * (s + a[i]) / s)
        if not mag > 1e-12:
            raise DesignError(f"input {i} has no gain on its paired output {j} at {crossover:g} rad/s: "
                              "no alignment gain; pass the gains explicitly or pair it with another output")
        gains.append(float(1.0 / mag))
    return tuple(gains)


@dataclass(frozen=True)
class NCFSynthesis:
    """The result of :func:`ncfsyn` (positive feedback u = K y).

    Attributes
    ----------
    gamma_min : float
        γ_o = sqrt(1 + λmax(ZX)) (eq. 7.16): the inverse of the largest normalised coprime stability margin.
    gamma : float
        The γ the controller is built for (``factor`` γ_o).
    X, Z : (n, n) ndarray
        Control and filter Riccati solutions (eq. 7.10).
    F : (m, n) ndarray
        State feedback of the right coprime factors, -S⁻¹(DᵀC + BᵀX) (eq. 7.9a).
    H : (n, p) ndarray
        Output injection of the left coprime factors, -(BDᵀ + ZCᵀ)R⁻¹ (eq. 7.9b).
    A_K, B_K, C_K, D_K : ndarray
        Central controller K∞ (eq. 7.17).
    K_s, H_s : ndarray or None
        Observer form (eq. 7.18): x̂' = A x̂ + H_s(C x̂ - y) + B u, u = K_s x̂ (only for D = 0).
    """

    gamma_min: float
    gamma: float
    X: np.ndarray
    Z: np.ndarray
    F: np.ndarray
    H: np.ndarray
    A_K: np.ndarray
    B_K: np.ndarray
    C_K: np.ndarray
    D_K: np.ndarray
    K_s: np.ndarray | None
    H_s: np.ndarray | None

    @property
    def epsilon_max(self) -> float:
        """Largest normalised coprime-factor stability margin 1/γ_o."""
        return 1.0 / self.gamma_min


def _care(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, what: str) -> np.ndarray:
    try:
        X = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the {what} Riccati equation (eq. 7.10) has no stabilising solution ({exc}): "
                          "the shaped plant needs to be stabilisable and detectable, with no "
                          "uncontrollable or unobservable mode on the imaginary axis") from None
    return 0.5 * (X + X.T)


def ncfsyn(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | None = None, *,
           factor: float = 1.1) -> NCFSynthesis:
    """Normalised-coprime-factor robust stabilisation of a (shaped) plant (thesis eq. 7.9–7.18).

    Solves (with S = I + DᵀD, R = I + DDᵀ, Φ = A - BS⁻¹DᵀC)

    .. math::  Φᵀ X + X Φ - X B S⁻¹ Bᵀ X + Cᵀ R⁻¹ C = 0,\\qquad
               Φ Z + Z Φᵀ - Z Cᵀ R⁻¹ C Z + B S⁻¹ Bᵀ = 0

    (eq. 7.10; the thesis prints CᵀRC and BSBᵀ, which agree with these for D = 0), takes
    γ_o = sqrt(1 + λmax(ZX)) (eq. 7.16), and for γ = factor·γ_o builds the central controller
    (eq. 7.17, W = (1 - γ²)I + XZ) and, when D = 0, its observer form (eq. 7.18).

    Parameters
    ----------
    A : (n, n), B : (n, m), C : (p, n), D : (p, m) array_like
    factor : float
        γ / γ_o, > 1 (1.1 is customary; γ_o itself gives a singular W).

    Raises
    ------
    DesignError
        If ``factor`` ≤ 1 or a Riccati equation has no stabilising solution.
    """
    if not (np.isfinite(factor) and factor > 1.0):
        raise DesignError(f"factor (gamma / gamma_min) must be > 1, got {factor}: at gamma_min the central "
                          "controller's W = (1 - gamma^2) I + XZ is singular")
    A, B, C = (np.asarray(M, dtype=float) for M in (A, B, C))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    D = np.zeros((p, m)) if D is None else np.asarray(D, dtype=float)
    S = np.eye(m) + D.T @ D
    R = np.eye(p) + D @ D.T
    Si, Ri = np.linalg.inv(S), np.linalg.inv(R)
    Phi = A - B @ Si @ D.T @ C
    X = _care(Phi, B, C.T @ Ri @ C, S, "control")
    Z = _care(Phi.T, C.T, B @ Si @ B.T, R, "filter")
    lam = float(np.max(np.linalg.eigvals(Z @ X).real))
    gamma_min = float(np.sqrt(1.0 + max(lam, 0.0)))
    gamma = factor * gamma_min
    F = -Si @ (D.T @ C + B.T @ X)
    H = -(B @ D.T + Z @ C.T) @ Ri
    W = (1.0 - gamma**2) * np.eye(n) + X @ Z
    WinvT = np.linalg.inv(W.T)
    A_K = A + B @ F + gamma**2 * WinvT @ Z @ C.T @ (C + D @ F)
    B_K = gamma**2 * WinvT @ Z @ C.T
    C_K = B.T @ X
    D_K = -D.T
    K_s = H_s = None
    if not np.any(D):
        K_s, H_s = observer_controller(B, C, X, Z, gamma)
    return NCFSynthesis(gamma_min=gamma_min, gamma=gamma, X=X, Z=Z, F=F, H=H, A_K=A_K, B_K=B_K,
                        C_K=C_K, D_K=D_K, K_s=K_s, H_s=H_s)


def observer_controller(B: np.ndarray, C: np.ndarray, X: np.ndarray, Z: np.ndarray,
                        gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """K_s = -Bᵀ[I - γ⁻²I - γ⁻²XZ]⁻¹X and H_s = -ZCᵀ (thesis eq. 7.18; S&P eq. 9.76–9.77, D = 0)."""
    n = X.shape[0]
    M = (1.0 - gamma**-2) * np.eye(n) - gamma**-2 * X @ Z
    K_s = -B.T @ np.linalg.solve(M, X)
    H_s = -Z @ C.T
    return K_s, H_s


def robust_stability_gain(A: np.ndarray, B: np.ndarray, C: np.ndarray, A_K: np.ndarray, B_K: np.ndarray,
                          C_K: np.ndarray, D_K: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """State space of [I; K](I - GK)⁻¹[I, G] for the strictly proper G = (A, B, C) under u = K y.

    Its H∞ norm is 1/b(G, K), the inverse of the normalised coprime stability margin; the
    controller of :func:`ncfsyn` makes it at most γ. Inputs [w_y; w_u] (at the plant output and
    input), outputs [y; u]. Returns (A_cl, B_cl, C_cl, D_cl).
    """
    m, p = B.shape[1], C.shape[0]
    nk = A_K.shape[0]
    D_K = np.zeros((m, p)) if D_K is None else D_K
    # y = C x + w_y;  u = C_K x_K + D_K y;  x' = A x + B (u + w_u);  x_K' = A_K x_K + B_K y.
    A_cl = np.block([[A + B @ D_K @ C, B @ C_K], [B_K @ C, A_K]])
    B_cl = np.block([[B @ D_K, B], [B_K, np.zeros((nk, m))]])
    C_cl = np.block([[C, np.zeros((p, nk))], [D_K @ C, C_K]])
    D_cl = np.block([[np.eye(p), np.zeros((p, m))], [D_K, np.zeros((m, m))]])
    return A_cl, B_cl, C_cl, D_cl


def prefilter(A_m: np.ndarray, B_m: np.ndarray, C_c: np.ndarray) -> np.ndarray:
    """Constant prefilter L_r = [C_c (-A_m)⁻¹ B_m]⁻¹ for unit steady-state gain (§7.3.1, Fig. 7.5).

    Parameters
    ----------
    A_m : (n, n) array_like
        Closed-loop (ideal model) matrix, Hurwitz.
    B_m : (n, q) array_like
        Where the reference enters (q = number of controlled outputs).
    C_c : (q, n) array_like
        The controlled outputs.

    Raises
    ------
    DesignError
        If A_m is not Hurwitz or the steady-state gain is singular.
    """
    require_stable_model(A_m)
    return unit_gain_prefilter(C_c @ np.linalg.solve(-A_m, B_m))
