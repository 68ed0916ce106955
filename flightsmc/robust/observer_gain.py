"""Cost-refined robust state feedback (thesis App. C.3, eq. C.16) and the uncertainty distribution K of the
observer-based design (assumption A4, §6.6, Proposition 6.1).

:func:`refined_state_feedback` starts from :func:`~flightsmc.robust.placement.place_state_feedback` and
refines by :func:`scipy.optimize.least_squares` on a cost that keeps the gain's size visible;
:func:`design_uncertainty_distribution` uses it on the dual pair of the observer coordinates to place
the zeros of (A, K, C). The observer design (:mod:`flightsmc.smc.observer`) uses both, for K and K_s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from ..analysis import is_observable
from ..canonical import observer_coordinates
from ..errors import RegionError, StructureError
from .measures import eigenvalue_conditions
from .placement import place_state_feedback
from .regions import PoleRegion

__all__ = ["design_uncertainty_distribution", "refined_state_feedback"]

#: The eigenvalue condition numbers of this cost are clipped here (the optimiser of
#: :mod:`flightsmc.robust.optimiser` clips at :data:`~flightsmc.robust.measures.KAPPA_CAP`).
_KAPPA_CAP = 1e8


def _kappas(M: np.ndarray) -> np.ndarray:
    """κ_i of M (:func:`~flightsmc.robust.measures.eigenvalue_conditions`) capped at 1e8."""
    return eigenvalue_conditions(M, cap=_KAPPA_CAP)


def _aim(region: PoleRegion) -> PoleRegion:
    """The region pulled 1 % of |re_max| inside (the refinement aims here)."""
    assert region.re_max is not None
    return region.shrunk(0.01 * abs(region.re_max))


def _gain_scale(A: np.ndarray, B: np.ndarray, region: PoleRegion) -> float:
    """s0 = (‖A‖₂ + 2|re_max|) / ‖B‖₂: the size of a gain that moves poles by the size of A."""
    assert region.re_max is not None
    return (float(np.linalg.norm(A, 2)) + 2.0 * abs(region.re_max)) / max(float(np.linalg.norm(B, 2)), 1e-300)


def refined_state_feedback(
    A: np.ndarray, B: np.ndarray, region: PoleRegion, *, seed: int, extra: Any = None, label: str = "K",
) -> tuple[np.ndarray, dict[str, Any]]:
    """Gain K with eig(A - BK) in ``region``, A - BK nearly normal and K moderate (App. C.3, C.16).

    Candidates: :func:`~flightsmc.robust.placement.place_state_feedback` (Theorem 4.1 / eigenvector
    conditioning, eq. C.9–C.13) with its own small gain weight and with a weight that makes the
    gain count at its natural scale s0 (:func:`_gain_scale`); the one of least J and the open loop
    (K = 0, for the least gain that does the job) are then refined by least squares (App. C.1) on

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
    aim = _aim(region)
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

    cands: list[tuple[str, np.ndarray]] = []
    last_error: RegionError | None = None
    for gw in (1e-4, 1.0 / s0**2):
        try:
            with np.errstate(all="ignore"):
                pl = place_state_feedback(A, B, region, seed=seed, gain_weight=gw)
            cands.append((f"place_state_feedback ({pl.method}, gain weight {gw:.3g})", np.array(pl.K)))
        except RegionError as exc:
            last_error = exc
    refined: list[tuple[str, np.ndarray]] = []
    ranked = sorted(cands, key=lambda c: J_of(c[1]) + (0.0 if region.contains(np.linalg.eigvals(A - B @ c[1]))
                                                         else 1e12))
    # Refine the best candidate and, for the least gain that does the job, the open loop (K = 0).
    for name, K0 in [*ranked[:1], ("zero gain", np.zeros((m, n)))]:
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
    seed: int = 0,
) -> tuple[np.ndarray, dict[str, Any]]:
    """K (n x p) with (A, K, C) minimum phase, CK = I, zeros robustly in ``region``, K close to B.

    With T_c of eq. 6.8 and K = T_c⁻¹ [Λ; I_p] (so K̃2 = CK = I as in §6.7), the zeros of (A, K, C)
    are eig(𝒜11), 𝒜11 = Ã11 - Λ Ã21 (Proposition 6.1). Λ is the dual robust state feedback
    𝒜11ᵀ = Ã11ᵀ - Ã21ᵀ Λᵀ of App. C.3 (:func:`refined_state_feedback`), with the cost of eq. C.16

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
    seed : int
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
    Kq, info = refined_state_feedback(A11t.T, A21t.T, region, seed=seed,
                            extra=(lambda Kq: sb * (B1t - Kq.T @ B2t)) if B1_weight > 0 else None, label="Λᵀ")
    Lam = Kq.T
    K = np.linalg.solve(T_c, np.vstack([Lam, np.eye(p)]))
    info.update(B1_norm=float(np.linalg.norm(B1t - Lam @ B2t, 2)), Lambda=Lam)
    return K, info
