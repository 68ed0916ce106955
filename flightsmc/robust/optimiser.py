"""The robust-placement optimiser of thesis §4.6 and Appendix C.1: residuals, Jacobians, Levenberg–Marquardt.

Both searches of :mod:`flightsmc.robust.placement` minimise a sum of squares over a gain
:math:`K` (of :math:`A_c = A - BKC`) through this module:

``normal_lyapunov`` (Theorem 4.1, eq. 4.64–4.74)
    :func:`lyapunov_residuals`: the residual (4.73) of :math:`P A_c + A_c P + Q = 0` with
    :math:`K = Y(P)^\\dagger rsQ_q(P, Q)` (4.74), over :math:`P, Q` (:class:`LyapunovParam`).
``eigvec_condition``
    :func:`kappa_residuals`: the eigenvalue condition numbers :math:`\\kappa_i - 1` (§4.6.2) over K.

each with the region penalty and the gain (and :math:`B_1`, C.14) residuals of :class:`Problem` and an
analytic Jacobian, minimised by :func:`levenberg_marquardt` with penalty continuation (:func:`minimise`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .measures import KAPPA_CAP, RobustnessMeasures, eigenvalue_conditions
from .regions import PoleRegion

__all__ = ["LyapunovParam", "Problem", "charpoly_residual", "kappa_residuals", "levenberg_marquardt",
           "lyapunov_residuals", "minimise"]


class Problem:
    """Data shared by both searches, Ac = A - B K C with K in R^{m x p}, and constants."""

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        region: PoleRegion,
        gain_weight: float,
        alpha: float = 1.0,
        B1: np.ndarray | None = None,
        B2: np.ndarray | None = None,
        beta: float = 0.0,
    ) -> None:
        self.A, self.B, self.C, self.region = A, B, C, region
        self.n, self.m, self.p = A.shape[0], B.shape[1], C.shape[0]
        self.gain_weight, self.alpha = gain_weight, alpha
        self.use_b1 = B1 is not None and B2 is not None and beta > 0
        self.B1, self.B2, self.beta = B1, B2, beta
        self.margin = region.interior_margin()
        self.w_pen = 1e3 / region.length_scale()
        self.bounds = region.shrunk(self.margin).bounds()
        self.sa = math.sqrt(alpha)
        self.sg = math.sqrt(gain_weight)
        mp = self.m * self.p
        # Jacobian of extra() with respect to rs K (constant)
        rows = [self.sg * np.eye(mp)]
        if self.use_b1:
            assert B2 is not None
            rows.append(-math.sqrt(beta) * np.kron(np.eye(self.m), B2.T))
        self.J_extra = np.vstack(rows)

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        return self.A - self.B @ K @ self.C

    def extra(self, K: np.ndarray) -> np.ndarray:
        """Gain and B1 residuals shared by both searches."""
        if not self.use_b1:
            return self.sg * K.ravel()
        assert self.B1 is not None and self.B2 is not None
        return np.concatenate(
            [self.sg * K.ravel(), math.sqrt(self.beta) * (self.B1 - K @ self.B2).ravel()]
        )

    def penalty(self, lam: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Violations of the shrunk region times ``w``; gradients g with dv = Re(g dλ)."""
        re_max, re_min, abs_max, zeta = self.bounds
        x = lam.real
        v = np.zeros(lam.shape)
        g = np.zeros(lam.shape, dtype=complex)
        t = x - re_max
        v += np.maximum(t, 0.0)
        g += t > 0
        if re_min > -math.inf:
            t = re_min - x
            v += np.maximum(t, 0.0)
            g -= t > 0
        if abs_max < math.inf or zeta > -math.inf:
            r = np.abs(lam)
            unit = np.conj(lam) / np.maximum(r, 1e-300)
            if abs_max < math.inf:
                t = r - abs_max
                v += np.maximum(t, 0.0)
                g += np.where(t > 0, unit, 0.0)
            if zeta > -math.inf:  # the shrunk region's zeta_min: min(zeta_min + 0.01, 0.999)
                t = zeta * r + x
                v += np.maximum(t, 0.0)
                g += np.where(t > 0, zeta * unit + 1.0, 0.0)
        return w * v, w * g

    def score(self, K: np.ndarray, meas: RobustnessMeasures) -> float:
        """Selection score: K_W, plus the weighted B1 residual when one is requested."""
        s = meas.K_W
        if self.use_b1:
            assert self.B1 is not None and self.B2 is not None
            s = self.alpha * s + self.beta * float(np.sum((self.B1 - K @ self.B2) ** 2))
        return s


def _eig(Ac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, unit eigenvectors X and Y = X^{-1} (pinv when X is singular)."""
    lam, X = np.linalg.eig(Ac)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        Y = np.linalg.pinv(X)
    return lam, X, Y


def _finite(r: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if not (np.isfinite(r).all() and np.isfinite(J).all()):
        r = np.nan_to_num(r, nan=KAPPA_CAP, posinf=KAPPA_CAP, neginf=-KAPPA_CAP)
        J = np.nan_to_num(J, nan=0.0, posinf=0.0, neginf=0.0)
    return r, J


# Method 2: eigenvector conditioning --------------------------------------------------------


@np.errstate(over="ignore", invalid="ignore", divide="ignore")  # non-finite values are capped by _finite
def kappa_residuals(prob: Problem, theta: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
    """Residuals [sqrt(alpha)(kappa_i - 1); penalty; gain; B1] and their analytic Jacobian.

    With unit right eigenvectors X and Y = X^{-1}, kappa_i = ||Y[i, :]|| is the condition number
    of eigenvalue i and nu^2 = n sum kappa_i^2. For dA the eigen-perturbation is M = Y dA X,
    dλ_i = M_ii, dX = X Cm with Cm_ij = M_ij/(λ_j - λ_i) (i != j) and Cm_ii fixing ||x_i|| = 1;
    then dY = -Cm Y and dkappa_i = -Re(sum_j Cm_ij conj(Y_i)·Y_j)/kappa_i. For K[a, b],
    dA = -B[:, a] C[b, :] is rank one, M = -(YB)[:, a] (CX)[b, :], so every sum is a product
    of n x m and p x n matrices.
    """
    m, p = prob.m, prob.p
    K = theta.reshape(m, p)
    lam, X, Y = _eig(prob.closed_loop(K))
    kappa = np.linalg.norm(Y, axis=1)
    YB = Y @ prob.B  # (n, m)
    CX = prob.C @ X  # (p, n)
    diff = lam[None, :] - lam[:, None]  # [i, j] = λ_j - λ_i
    tiny = 1e-12 * max(1.0, float(np.max(np.abs(lam))))
    ok = np.abs(diff) > tiny
    D = np.where(ok, 1.0 / np.where(ok, diff, 1.0), 0.0)
    G = X.conj().T @ X
    H = Y.conj() @ Y.T
    # cii[a, b, i] = Re(((G * D^T) @ YB)[i, a] CX[b, i]);  S1[a, b, i] = -YB[i, a] (CX (D*H)^T)[b, i]
    GDY = (G * D.T) @ YB  # (n, m)
    CDH = CX @ (D * H).T  # (p, n)
    cii = np.real(GDY.T[:, None, :] * CX[None, :, :])
    S1 = -(YB.T[:, None, :] * CDH[None, :, :])
    dkappa = -(np.real(S1) + cii * np.real(np.diag(H))) / kappa
    dlam = -(YB.T[:, None, :] * CX[None, :, :])  # (m, p, n)
    r_pen, g = prob.penalty(lam, w)
    mp = m * p
    r = np.concatenate([prob.sa * (eigenvalue_conditions(None, cap=KAPPA_CAP, Y=Y) - 1.0), r_pen, prob.extra(K)])
    J = np.vstack(
        [
            prob.sa * dkappa.reshape(mp, -1).T,
            np.real(g[:, None] * dlam.reshape(mp, -1).T),
            prob.J_extra,
        ]
    )
    return _finite(r, J)


# Method 1: Theorem 4.1 / eq. 4.73 ---------------------------------------------------------


class LyapunovParam:
    """P = L L^T + eps I and Q = R R^T + eps I from the lower triangles of L and R."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.rows = np.tril_indices(n)
        self.size = n * (n + 1) // 2

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        L = np.zeros((self.n, self.n))
        R = np.zeros((self.n, self.n))
        L[self.rows] = theta[: self.size]
        R[self.rows] = theta[self.size :]
        return L, R

    def pack(self, L: np.ndarray, R: np.ndarray) -> np.ndarray:
        return np.concatenate([L[self.rows], R[self.rows]])

    def directions(self, L: np.ndarray) -> np.ndarray:
        """d(L L^T) for each lower-triangular entry L[i, j]: e_i l_j^T + l_j e_i^T, (N, n, n)."""
        i, j = self.rows
        E = np.zeros((self.size, self.n, self.n))
        E[np.arange(self.size), i, :] = L[:, j].T
        return E + E.transpose(0, 2, 1)


def _kron(X: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """np.kron for 2-D arrays without its generic overhead."""
    return (X[:, None, :, None] * Z[None, :, None, :]).reshape(
        X.shape[0] * Z.shape[0], X.shape[1] * Z.shape[1]
    )


@np.errstate(over="ignore", invalid="ignore", divide="ignore")  # non-finite values are capped by _finite
def lyapunov_residuals(
    prob: Problem, par: LyapunovParam, theta: np.ndarray, w: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual of (4.73) normalised by ||Q||_F, penalty and extras, their Jacobian, and K.

    For P, Q the gain is K = Y(P)^† rsQ_q (4.74) with Y = P B ⊗ C^T + B ⊗ P C^T (4.67, P
    symmetric; ^† through the normal equations 4.71 with a 1e-12 relative ridge). The residual
    matrix is R = P Ac + Ac P + Q; (P, Q) -> (cP, cQ) leaves K and R/||Q||_F unchanged, so the
    normalised residual cannot be reduced by shrinking P and Q. Differentiating the normal
    equations gives (Y^T Y) dK = L*(E) + B^T dP R C^T + B^T R dP C^T with
    E = dQ + dP Ac + Ac dP and L*(E) = B^T P E C^T + B^T E P C^T; then dR = E - L(dK).
    """
    n, m, p = prob.n, prob.m, prob.p
    A, B, C = prob.A, prob.B, prob.C
    L, Rf = par.unpack(theta)
    eye = np.eye(n)
    P = L @ L.T + 1e-8 * eye
    Q = Rf @ Rf.T + 1e-8 * eye
    PB, PCt = P @ B, P @ C.T
    Y = _kron(PB, C.T) + _kron(B, PCt)
    G = Y.T @ Y
    G[np.diag_indices_from(G)] += 1e-12 * np.trace(G) + 1e-300
    Yp = np.linalg.solve(G, Y.T)
    k = Yp @ (Q + P @ A + A @ P).ravel()
    K = k.reshape(m, p)
    Ac = A - B @ K @ C
    Rres = P @ Ac + Ac @ P + Q
    s = np.linalg.norm(Q)
    N = par.size
    t = 2 * N
    dP = np.zeros((t, n, n))
    dQ = np.zeros((t, n, n))
    dP[:N] = par.directions(L)
    dQ[N:] = par.directions(Rf)
    E = dQ + dP @ Ac + Ac @ dP
    F = B.T @ dP @ (Rres @ C.T) + (B.T @ Rres) @ dP @ C.T
    dk = E.reshape(t, -1) @ Yp.T + F.reshape(t, -1) @ (Yp @ Yp.T)
    dK = dk.reshape(t, m, p)
    dR = E - PB @ dK @ C - B @ dK @ PCt.T
    ds = (dQ.reshape(t, -1) @ Q.ravel()) / s
    r1 = prob.sa * Rres.ravel() / s
    J1 = prob.sa * (dR.reshape(t, -1).T / s - np.outer(Rres.ravel(), ds) / s**2)
    lam, X, Yv = _eig(Ac)
    dlam = -np.sum((Yv @ B) @ dK * (C @ X).T[None], axis=2)
    r_pen, g = prob.penalty(lam, w)
    r = np.concatenate([r1, r_pen, prob.extra(K)])
    J = np.vstack([J1, np.real(g[:, None] * dlam.T), prob.J_extra @ dk.T])
    r, J = _finite(r, J)
    return r, J, K





#: Penalty continuation: the region penalty weight rises through these fractions of its final
#: value (1000 / |re_max|), one short Levenberg–Marquardt run each. A stiff hinge penalty from the
#: start makes LM zig-zag along the region boundary; the continuation converges in a few dozen
#: evaluations instead of hundreds.
_PENALTY_STAGES = (1e-3, 1e-2, 1e-1, 1.0)


def levenberg_marquardt(
    f: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x: np.ndarray, nfev: int
) -> np.ndarray:
    """Minimise ||r(x)||^2 by the damped Gauss–Newton iteration (C.3) of Appendix C.1.

    :math:`x^{i+1} = x^i - [J^TJ + \\lambda_i \\,\\mathrm{diag}(J^TJ)]^{-1}J^T r` (Marquardt's
    scaled form of C.3 with :math:`\\omega_i = 1`): a step is kept only when it lowers the
    cost and its residual, cost and :math:`J^TJ` are finite (:func:`_evaluate`),
    :math:`\\lambda_i` shrinks after a success and grows tenfold after a failure. At most
    ``nfev`` evaluations of ``f``, which returns the residual and its Jacobian.

    Why not :func:`scipy.optimize.least_squares`: it is a different iteration (MINPACK's trust
    region, its own scaling and stopping rules), so swapping it in moves every design. Measured
    (``least_squares(method="lm")``, the same analytic Jacobians and evaluation budget, region
    re_max=-1, abs_max=30) on the thesis example triples and the tests' random triples: of 12
    placements both solve, K(W) changed in 10 (by -61 % to +66 %; lower in 7, higher in 3), ‖K‖ by
    up to 2.7x, and one placement (6.7.1 output feedback) became feasible. A change of optimiser is
    a change of the designs, to be made on purpose with the thesis-reference tests re-judged, not
    in a refactor; this one keeps the behaviour.
    """
    first = _evaluate(f, x)
    if first is None:
        return x
    r, J, cost = first
    lam = 1e-3
    for _ in range(nfev - 1):
        g = J.T @ r
        H = J.T @ J
        d = np.diag(H).copy()
        d = np.maximum(d, 1e-12 * max(float(d.max()), 1e-300))
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                step = -np.linalg.solve(H + lam * np.diag(d), g)
        except np.linalg.LinAlgError:
            step = None
        trial = None if step is None else _evaluate(f, x + step)
        if trial is not None and trial[2] < cost:
            assert step is not None
            r_new, J_new, cost_new = trial
            small = cost - cost_new <= 1e-12 * cost or float(step @ step) <= 1e-24 * (
                1.0 + float(x @ x)
            )
            x, r, J, cost = x + step, r_new, J_new, cost_new
            lam = max(lam / 3.0, 1e-9)
            if small:
                break
        else:
            lam *= 10.0
            if lam > 1e12:
                break
    return x


def _evaluate(
    f: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """``f(x)`` with its cost, or None where x, the cost or the Gauss–Newton matrix is not finite.

    A step that overflows (a near-singular normal matrix at small damping gives one) is a failed
    step, as one that raises the cost is: the iteration raises its damping instead of carrying
    inf or NaN into the next eigen-decomposition, and never stands on a point whose J^T J it
    cannot form.
    """
    if not np.isfinite(x).all():
        return None
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            r, J = f(x)
            cost = float(r @ r)
            gauss_newton_finite = bool(np.isfinite(J.T @ J).all())
    except np.linalg.LinAlgError:
        return None
    if not (math.isfinite(cost) and gauss_newton_finite):
        return None
    return r, J, cost


def minimise(
    prob: Problem,
    f: Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    nfev: int,
    stages: tuple[float, ...] = _PENALTY_STAGES,
) -> np.ndarray:
    """Levenberg–Marquardt with penalty continuation over ``stages``."""
    x = x0
    for s in stages:
        w = s * prob.w_pen
        x = levenberg_marquardt(lambda th, w=w: f(th, w), x, nfev)
    return x


def charpoly_residual(
    prob: Problem, targets: np.ndarray
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Residual det(sI - A + BKC) - prod(s - targets), coefficients scaled by powers of |target|.

    The Jacobian is by forward differences (only m p columns).
    """
    n, m, p = prob.n, prob.m, prob.p
    s = float(np.max(np.abs(targets)))
    sc = s ** np.arange(1, n + 1)
    want = np.real(np.poly(targets))[1:] / sc

    def res(th: np.ndarray) -> np.ndarray:
        lam = np.linalg.eigvals(prob.closed_loop(th.reshape(m, p)))
        return np.real(np.poly(lam))[1:] / sc - want

    def f(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = res(th)
        h = 1e-7 * (1.0 + np.abs(th))
        J = np.column_stack([(res(th + h[i] * e) - r) / h[i] for i, e in enumerate(np.eye(th.size))])
        return r, J

    return f
