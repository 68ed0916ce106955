"""The closed-form equations of the observer-based design (thesis Chapter 6) for a chosen K and K_s.

The observer gain L of eq. 6.15, P̃2 of eq. 6.11, the ideal sliding motion of eq. 6.25, the augmented
reduced-order closed loop A_c and Γ of eq. 6.34 with the conditions of Lemma 6.2, and the law linearised
near the origin. The design procedure that chooses K, K_s and δ is :mod:`flightsmc.smc.observer`; the
coordinate forms they use are in :mod:`flightsmc.canonical`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..canonical import ObserverCanonicalForm, RegularForm, null_space, rank_tol
from ..errors import DesignError

__all__ = ["augmented_closed_loop", "lemma_6_2", "linearised_loop", "lyapunov_P2", "observer_gain",
           "sliding_motion_poles"]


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


def linearised_loop(A: np.ndarray, B: np.ndarray, C: np.ndarray, K: np.ndarray, L: np.ndarray,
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
