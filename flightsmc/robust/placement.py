"""Robust (normal-matrix) pole placement: thesis §4.6, Theorem 4.1 and Appendix C.3.

The sliding motion of an output-feedback sliding-mode controller is governed by a closed loop

.. math::  A_c = A_q - B_q K_q C_q                                    \\qquad (4.66)

of a *working triple* :math:`(A_q, B_q, C_q)` (§4.6.1). Eigenvalues of a normal matrix are the
least sensitive to perturbations of its entries, so :math:`K_q` is chosen to put every eigenvalue
of :math:`A_c` inside a user region *and* to make :math:`A_c` as nearly normal as possible.

Two searches are run (:mod:`flightsmc.robust.optimiser` holds their residuals and the
Levenberg–Marquardt iteration) and the better result (smaller eigenvector condition number
:math:`K(W)` among those strictly inside the region) is returned:

``normal_lyapunov`` (thesis Theorem 4.1, eq. 4.64–4.74, Appendix C.1)
    For :math:`P > 0` and :math:`Q = Q^T > 0` the equation :math:`P^T A_c + A_c P = -Q` (4.64)
    has a unique solution, and it is symmetric negative definite. Writing it for
    :math:`A_c = A_q - B_q K_q C_q` gives the linear equation :math:`Y(P)\\,rsK_q = rsQ_q(P, Q)`
    (4.67–4.68), solved for :math:`K_q` in the least-squares sense (4.72, 4.74); :math:`P` and
    :math:`Q` are then moved by Levenberg–Marquardt (C.3) to minimise the residual (4.73). A zero
    residual means the closed loop *is* the symmetric negative-definite solution, hence normal.
``eigvec_condition``
    Direct minimisation, over :math:`K_q`, of the Frobenius robustness measure
    :math:`\\nu(A_c)` (§4.6.2 item 5) through the eigenvalue condition numbers
    :math:`\\kappa_i` (:math:`\\nu^2 = n\\sum_i \\kappa_i^2`), with a penalty that keeps the poles
    in the region and a small gain penalty ``gain_weight * ||K||_F**2``.

Both use analytic Jacobians (eigenvalue/eigenvector perturbation theory for the second, the
derivative of the least-squares solution for the first), so a working triple of 8 states takes
a fraction of a second.

References
----------
.. [1] Thesis *Robust Sliding Mode Control Using Output Information*, §4.6 and Appendix C.1, C.3.
.. [2] W. Changsheng, "Robust pole assignment ... normal matrix", thesis ref. [17].
.. [3] J. Kautsky, N. K. Nichols and P. Van Dooren, "Robust pole assignment in linear state
   feedback", Int. J. Control 41 (1985) 1129–1155 (thesis ref. [68]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import place_poles

from ..errors import DesignError, RegionError
from ..formatting import format_complex
from ..triple import as_matrix
from .measures import RobustnessMeasures, robustness_measures
from .optimiser import (
    LyapunovParam,
    Problem,
    charpoly_residual,
    kappa_residuals,
    levenberg_marquardt,
    lyapunov_residuals,
    minimise,
)
from .regions import DEFAULT_REGION, PoleRegion

__all__ = ["OutputFeedbackPlacement", "StateFeedbackPlacement", "place_output_feedback", "place_state_feedback"]

_EPS = np.finfo(float).eps


def _pole_list(poles: np.ndarray) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in poles]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class OutputFeedbackPlacement:
    """A static output-feedback gain placing the poles of :math:`A - BKC` robustly.

    Attributes
    ----------
    K : (m, p) numpy.ndarray
        The gain :math:`K_q` of (4.66).
    poles : (n,) numpy.ndarray of complex
        Eigenvalues of :math:`A - BKC`, sorted by real part then imaginary part.
    measures : RobustnessMeasures
        §4.6.2 measures of :math:`A - BKC`.
    method : str
        ``"normal_lyapunov"`` (Theorem 4.1 / eq. 4.73) or ``"eigvec_condition"``.
    region : PoleRegion
        The region the poles are inside.
    gain_norm : float
        :math:`\\|K\\|_F`.
    """

    K: np.ndarray
    poles: np.ndarray
    measures: RobustnessMeasures
    method: str
    region: PoleRegion
    gain_norm: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form; poles as ``[re, im]`` pairs."""
        return {
            "K": self.K.tolist(),
            "poles": _pole_list(self.poles),
            "measures": self.measures.to_dict(),
            "method": self.method,
            "region": self.region.to_dict(),
            "gain_norm": self.gain_norm,
        }


@dataclass(frozen=True, eq=False)
class StateFeedbackPlacement:
    """A state-feedback gain placing the poles of :math:`A - BK` robustly (App. C.3).

    Attributes
    ----------
    K : (m, n) numpy.ndarray
        The gain :math:`K_q` of (C.9).
    poles : (n,) numpy.ndarray of complex
        Eigenvalues of :math:`A - BK`.
    measures : RobustnessMeasures
        §4.6.2 measures of :math:`A - BK`.
    B1_residual_norm : float or None
        :math:`\\|B_1 - K B_2\\|_F` (C.14) when ``B1`` and ``B2`` were given.
    method : str
        ``"normal_lyapunov"`` or ``"eigvec_condition"``.
    region : PoleRegion
        The region the poles are inside.
    """

    K: np.ndarray
    poles: np.ndarray
    measures: RobustnessMeasures
    B1_residual_norm: float | None
    method: str = "eigvec_condition"
    region: PoleRegion = DEFAULT_REGION

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form; poles as ``[re, im]`` pairs."""
        return {
            "K": self.K.tolist(),
            "poles": _pole_list(self.poles),
            "measures": self.measures.to_dict(),
            "B1_residual_norm": self.B1_residual_norm,
            "method": self.method,
            "region": self.region.to_dict(),
        }



# --------------------------------------------------------------------------------------------
# Search
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Candidate:
    K: np.ndarray
    method: str
    poles: np.ndarray
    max_violation: float
    measures: RobustnessMeasures | None = None


def _candidate(prob: Problem, K: np.ndarray, method: str) -> _Candidate:
    if not np.isfinite(K).all():  # never chosen: _choose reports the best finite candidate, or a RegionError
        return _Candidate(K, method, np.full(prob.n, np.nan + 0j), math.inf)
    poles = _sorted_poles(np.linalg.eigvals(prob.closed_loop(K)))
    v = prob.region.violation(poles)
    vmax = float(np.max(v)) if v.size else 0.0
    meas = robustness_measures(prob.closed_loop(K)) if vmax == 0.0 else None
    return _Candidate(K, method, poles, vmax, meas)


def _sorted_poles(poles: np.ndarray) -> np.ndarray:
    poles = np.asarray(poles, dtype=complex)
    return poles[np.lexsort((poles.imag, poles.real))]


def _pole_placement_starts(prob: Problem) -> list[np.ndarray]:
    """Gains from scipy's robust pole placement (Tits–Yang) when the problem reduces to one.

    rank C = n: K C ranges over all m x n gains, so place (A, B) and map back with C^+;
    rank B = n: the dual (A^T, C^T) is placed instead.
    """
    n = prob.n
    targets = prob.region.targets(n)
    starts = []
    rank_b = np.linalg.matrix_rank(prob.B)
    rank_c = np.linalg.matrix_rank(prob.C)
    try:
        if rank_c == n and rank_b == prob.m:
            Ks = place_poles(prob.A, prob.B, targets, method="YT").gain_matrix
            starts.append(Ks @ np.linalg.pinv(prob.C))
        if rank_b == n and rank_c == prob.p:
            G = place_poles(prob.A.T, prob.C.T, targets, method="YT").gain_matrix
            starts.append(np.linalg.pinv(prob.B) @ G.T)
    except (ValueError, np.linalg.LinAlgError):
        pass
    return starts


def _exact_normal(prob: Problem) -> np.ndarray | None:
    """K making A - B K C the nearest symmetric matrix with spectrum in the region, if reachable.

    Needs rank B = rank C = n, so that B K C ranges over all n x n matrices. The target is
    sym(A) with its eigenvalues clipped into the region's real segment: symmetric, hence normal
    (K_W = 1), and the exact solution of (4.64) with P = I, Q = -2 A_c.
    """
    n = prob.n
    if np.linalg.matrix_rank(prob.B) < n or np.linalg.matrix_rank(prob.C) < n:
        return None
    lo, hi = prob.region.real_interval(prob.margin)
    w, V = np.linalg.eigh(0.5 * (prob.A + prob.A.T))
    T = (V * np.clip(w, lo, hi)) @ V.T
    T = 0.5 * (T + T.T)
    return np.linalg.pinv(prob.B) @ (prob.A - T) @ np.linalg.pinv(prob.C)


def _search(prob: Problem, *, seed: int, max_iter: int, n_starts: int) -> list[_Candidate]:
    """Run both searches; return every candidate (deterministic for a seed: bounded by evaluation counts, never by
    the clock, so that a slower machine gets the same design).

    Method 1 runs from its starts with ``max_iter // 4`` evaluations per penalty stage. Method 2
    explores every start with ``max_iter // 6`` per stage, then polishes the two most promising
    results (fewest violations, then smallest cost) with ``max_iter`` more at the final weight.
    """
    n, m, p = prob.n, prob.m, prob.p
    rng = np.random.default_rng(seed)
    cands: list[_Candidate] = []

    def done() -> bool:
        feas = [c.measures.K_W for c in cands if c.measures is not None]
        return bool(feas and min(feas) <= 1.0 + 1e-10 and not prob.use_b1)

    K_exact = _exact_normal(prob)
    if K_exact is not None:
        cands.append(_candidate(prob, K_exact, "normal_lyapunov"))
        if done():
            return cands

    # Method 1: Theorem 4.1, LM on (4.73) over P = LL^T + eps I, Q = RR^T + eps I
    par = LyapunovParam(n)
    sigma = -float(prob.region.targets(1)[0])  # P = I, Q = 2 sigma I aims at Ac = -sigma I

    def lyap(th: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        return lyapunov_residuals(prob, par, th, w)[:2]

    lyap_starts = [par.pack(np.eye(n), math.sqrt(2 * sigma) * np.eye(n))]
    for _ in range(max(n_starts - 1, 0)):
        L0 = np.eye(n) + 0.3 * np.tril(rng.normal(size=(n, n)))
        R0 = math.sqrt(2 * sigma) * (np.eye(n) + 0.3 * np.tril(rng.normal(size=(n, n))))
        lyap_starts.append(par.pack(L0, R0))
    lyap_cands: list[_Candidate] = []
    for x0 in lyap_starts:
        x = minimise(prob, lyap, x0, max(5, max_iter // 4))
        K = lyapunov_residuals(prob, par, x, prob.w_pen)[2]
        lyap_cands.append(_candidate(prob, K, "normal_lyapunov"))
    cands += lyap_cands
    if done():
        return cands

    # Method 2: eigenvector conditioning over K; explore then polish
    def kappa(th: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        return kappa_residuals(prob, th, w)

    scale = (1.0 + np.linalg.norm(prob.A, 2)) / max(
        np.linalg.norm(prob.B, 2) * np.linalg.norm(prob.C, 2), _EPS
    )
    starts = ([K_exact] if K_exact is not None else []) + _pole_placement_starts(prob)
    starts += [np.zeros((m, p))] + [c.K for c in lyap_cands]
    starts += [scale * rng.normal(size=(m, p)) / math.sqrt(m * p) for _ in range(n_starts)]
    explored: list[tuple[bool, float, int, np.ndarray]] = []
    for i, K0 in enumerate(starts):
        x = minimise(prob, kappa, K0.ravel(), max(5, max_iter // 6))
        r = kappa(x, prob.w_pen)[0]
        explored.append((bool(np.any(r[n : 2 * n] > 0)), float(np.sum(r**2)), i, x))
    explored.sort(key=lambda e: e[:3])
    if all(e[0] for e in explored):
        # rescue: no start reached the region; assign the characteristic polynomial of
        # in-region target poles (a smooth, well-posed system when p + m - 1 >= n), then polish
        lo, hi = prob.region.real_interval(prob.margin)
        mag = float(np.mean(np.abs(np.linalg.eigvals(prob.A)))) + abs(hi)
        for k in range(4 * max(n_starts, 1)):
            targets = prob.region.targets(n)
            if k % 2:  # random conjugate pairs left of re_max, clipped into the region below
                re = hi - 0.05 * abs(hi) - rng.uniform(0.0, 2.0 * mag, size=n // 2)
                im = rng.uniform(0.0, 2.0 * mag, size=n // 2)
                targets = np.concatenate([re + 1j * im, re - 1j * im, targets[: n % 2]])
            K0 = scale * rng.normal(size=(m, p)) / math.sqrt(m * p)
            x = levenberg_marquardt(charpoly_residual(prob, targets), K0.ravel(), max_iter // 2)
            r = kappa(x, prob.w_pen)[0]
            if not np.any(r[n : 2 * n] > 0):
                explored.insert(0, (False, float(np.sum(r**2)), -1, x))
                break
    for *_, x0 in explored[:2]:
        x = minimise(prob, kappa, x0, max_iter // 2, stages=(1.0, 30.0))
        cands.append(_candidate(prob, x.reshape(m, p), "eigvec_condition"))
        if done():
            break
    return cands


def _choose(prob: Problem, cands: list[_Candidate], what: str) -> _Candidate:
    feasible = [c for c in cands if c.measures is not None]
    if feasible:
        return min(feasible, key=lambda c: prob.score(c.K, c.measures))  # type: ignore[arg-type]
    best = min(cands, key=lambda c: c.max_violation)
    n, m, p = prob.n, prob.m, prob.p
    poles = format_complex(best.poles)
    raise RegionError(
        f"no {what} put all {n} poles of the closed loop inside the region "
        f"{prob.region.text()!r}: the best max violation found is {best.max_violation:.4g} rad/s "
        f"with poles [{poles}]; widen the region (move re_max toward 0, lower re_min, raise "
        f"abs_max, lower zeta_min) or use a compensator — the working triple may not satisfy "
        f"Kimura–Davison p+m-1>=n (here p+m-1 = {p + m - 1}, n = {n})"
    )


def _matrices(
    A: ArrayLike, B: ArrayLike, C: ArrayLike | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Am = as_matrix(A, "A", square=True, error=DesignError)
    n = Am.shape[0]
    Bm = as_matrix(B, "B", error=DesignError)
    if Bm.shape[0] != n:
        raise DesignError(f"B: expected {n} rows to match A ({n}x{n}), got {Bm.shape[0]}")
    Cm = np.eye(n) if C is None else as_matrix(C, "C", error=DesignError)
    if Cm.shape[1] != n:
        raise DesignError(f"C: expected {n} columns to match A ({n}x{n}), got {Cm.shape[1]}")
    return Am, Bm, Cm


def _check_options(**opts: float) -> None:
    for name, value in opts.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise DesignError(f"{name}: expected a finite number >= 0, got {value!r}")


def place_output_feedback(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    region: PoleRegion,
    *,
    seed: int = 0,
    gain_weight: float = 1e-4,
    max_iter: int = 40,
    n_starts: int = 2,
) -> OutputFeedbackPlacement:
    """Robust static output feedback: poles of :math:`A - BKC` in ``region``, nearly normal.

    Runs the Theorem 4.1 search (``normal_lyapunov``: Levenberg–Marquardt over :math:`P, Q` on
    the residual (4.73), :math:`K = Y(P)^\\dagger rsQ_q(P, Q)` (4.74)) and the direct
    eigenvector-conditioning search (``eigvec_condition``), each from several starts, and keeps
    the gain with the smallest :math:`K(W)` among those with every pole inside the region.

    Starts: for method 1, :math:`P = I, Q = 2\\sigma I` (closed-loop target :math:`-\\sigma I`
    in the region) and ``n_starts - 1`` seeded perturbations; for method 2, a Tits–Yang
    pole-placement gain when rank C = n (state feedback in disguise) or rank B = n (its dual),
    zero, the best method-1 gain and ``n_starts`` seeded random gains. When rank B = rank C = n
    any closed loop is reachable and the nearest symmetric matrix with spectrum in the region
    is assigned exactly (:math:`K(W) = 1`). If no start reaches the region, up to
    ``4 * n_starts`` seeded characteristic-polynomial assignments (in-region targets) are tried
    as rescue starts before :class:`RegionError` is raised.

    Parameters
    ----------
    A : (n, n) array_like
        :math:`A_q` of the working triple, e.g. :math:`\\tilde A_{11}` (§4.6.1).
    B : (n, m) array_like
        :math:`B_q`, e.g. :math:`\\tilde B_1`.
    C : (p, n) array_like
        :math:`C_q`, e.g. :math:`\\tilde C_1`.
    region : PoleRegion
        Where the closed-loop poles must lie; validated first.
    seed : int
        Seed of the random starts; the result is a deterministic function of the inputs and
        ``seed`` on any machine.
    gain_weight : float
        Weight of ``||K||_F**2`` in the eigvec_condition and normal_lyapunov costs (keeps gains
        moderate; the cost of normality is O(1)).
    max_iter : int
        Residual evaluations allowed per Levenberg–Marquardt run.
    n_starts : int
        Number of seeded random starts per method.

    Returns
    -------
    OutputFeedbackPlacement
        For an empty working triple (n = 0) an empty (m, p) gain, no poles, optimal measures.

    Raises
    ------
    RegionError
        When the region is invalid, or when no gain found puts every pole inside it (the
        message gives the best max violation, the poles reached and what to try).
    DesignError
        On inconsistent shapes or bad options.
    """
    region.validate()
    Am, Bm, Cm = _matrices(A, B, C)
    _check_options(gain_weight=gain_weight, max_iter=max_iter)
    n, m, p = Am.shape[0], Bm.shape[1], Cm.shape[0]
    if n == 0:
        return OutputFeedbackPlacement(
            _frozen(np.zeros((m, p))), _frozen(np.zeros(0, complex)), robustness_measures(Am),
            "normal_lyapunov", region, 0.0,
        )
    prob = Problem(Am, Bm, Cm, region, float(gain_weight))
    cands = _search(prob, seed=seed, max_iter=int(max_iter), n_starts=int(n_starts))
    best = _choose(prob, cands, f"static output-feedback gain K ({m}x{p})")
    assert best.measures is not None
    return OutputFeedbackPlacement(
        _frozen(best.K), _frozen(best.poles), best.measures, best.method, region,
        float(np.linalg.norm(best.K)),
    )


def place_state_feedback(
    A: ArrayLike,
    B: ArrayLike,
    region: PoleRegion,
    *,
    B1: ArrayLike | None = None,
    B2: ArrayLike | None = None,
    alpha: float = 1.0,
    beta: float = 1.0,
    seed: int = 0,
    gain_weight: float = 1e-4,
    max_iter: int = 40,
    n_starts: int = 2,
) -> StateFeedbackPlacement:
    """Robust multi-objective state feedback, thesis Appendix C.3 (eq. C.9–C.16).

    :math:`A_c = A - BK` (C.9) with every pole in ``region`` and as nearly normal as possible
    (J1: the Theorem 4.1 residual (C.13) in the ``normal_lyapunov`` search, the eigenvalue
    condition numbers in the ``eigvec_condition`` search), and optionally
    :math:`\\|\\mathcal B_1\\| = \\|B_1 - K B_2\\|` (C.14, J2 of C.15) small: the cost is
    :math:`J = \\alpha J_1 + \\beta J_2` (C.16). Used by the observer-based design (Chapter 6)
    for :math:`K_s` and for choosing the uncertainty distribution matrix.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    region : PoleRegion
    B1 : (m, r) array_like, optional
    B2 : (n, r) array_like, optional
        Both or neither; with them the selection score is
        ``alpha * K_W + beta * ||B1 - K B2||_F**2`` instead of ``K_W``.
    alpha, beta : float
        Weights of J1 and J2 (C.16); ``beta`` is ignored without ``B1``/``B2``.
    seed, gain_weight, max_iter, n_starts
        As for :func:`place_output_feedback`.

    Returns
    -------
    StateFeedbackPlacement

    Raises
    ------
    RegionError
        Invalid region, or no gain found puts every pole inside it.
    DesignError
        On inconsistent shapes or bad options.
    """
    region.validate()
    Am, Bm, _ = _matrices(A, B, None)
    _check_options(alpha=alpha, beta=beta, gain_weight=gain_weight, max_iter=max_iter)
    n, m = Am.shape[0], Bm.shape[1]
    if (B1 is None) != (B2 is None):
        raise DesignError("B1 and B2: give both (the residual B1 - K B2 of C.14) or neither")
    B1m = B2m = None
    if B1 is not None and B2 is not None:
        B1m, B2m = np.atleast_2d(np.array(B1, float)), np.atleast_2d(np.array(B2, float))
        if B2m.shape[0] != n or B1m.shape != (m, B2m.shape[1]):
            raise DesignError(
                f"B1, B2: expected B2 of shape ({n}, r) and B1 of shape ({m}, r), got "
                f"B1 {B1m.shape} and B2 {B2m.shape}"
            )
    if n == 0:
        K = _frozen(np.zeros((m, 0)))
        res = None if B1m is None else float(np.linalg.norm(B1m))
        return StateFeedbackPlacement(K, _frozen(np.zeros(0, complex)), robustness_measures(Am),
                                      res, "normal_lyapunov", region)
    prob = Problem(Am, Bm, np.eye(n), region, float(gain_weight), float(alpha), B1m, B2m,
                    float(beta) if B1m is not None else 0.0)
    cands = _search(prob, seed=seed, max_iter=int(max_iter), n_starts=int(n_starts))
    best = _choose(prob, cands, f"state-feedback gain K ({m}x{n})")
    assert best.measures is not None
    res = None if B1m is None or B2m is None else float(np.linalg.norm(B1m - best.K @ B2m))
    return StateFeedbackPlacement(_frozen(best.K), _frozen(best.poles), best.measures, res,
                                  best.method, region)
