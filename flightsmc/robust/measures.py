"""The robustness measures of thesis §4.6.2: how far a closed loop is from normal.

One home for the eigenvector and eigenvalue condition numbers every design uses:
:func:`eigenvector_condition` (:math:`K(W)`), :func:`eigenvalue_conditions` (:math:`\\kappa_i`)
and the six measures of :func:`robustness_measures`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike

from ..errors import DesignError
from ..triple import as_matrix

__all__ = [
    "KAPPA_CAP",
    "RobustnessMeasures",
    "eigenvalue_conditions",
    "eigenvector_condition",
    "frame_condition",
    "robustness_measures",
]

_EPS = np.finfo(float).eps

#: Eigenvalue condition numbers are clipped here inside the robust optimiser's residuals (a
#: defective matrix has κ_i = inf).
KAPPA_CAP = 1e12


@dataclass(frozen=True)
class RobustnessMeasures:
    """The non-normality measures of thesis §4.6.2 for a closed loop :math:`A_c`.

    Attributes
    ----------
    Delta2, DeltaF : float
        :math:`\\Delta_{2,F} = \\|A_cA_c^T - A_c^TA_c\\|_{2,F}^{1/2} / \\|A_c\\|_{2,F}`; 0 when normal.
    K_W : float
        :math:`K(W) = \\|W\\|_2\\|W^{-1}\\|_2`, unit-norm eigenvectors; 1 when normal.
    MS : float
        Skewness :math:`\\|T\\|_2/\\|A_c\\|_2`, complex Schur :math:`A_c = S(D+T)S^*`; 0 when normal.
    delta : float
        :math:`\\|\\phi M_r - M_r\\phi\\|_2/\\|A_c\\|_2`, polar :math:`A_c = \\phi M_r`; 0 when normal.
    nu : float
        :math:`\\nu = n^{1/2}\\|Q_r^{-1}\\|_F`, unit-norm eigenvectors :math:`Q_r`. Its optimum is
        ``n`` (a unitary :math:`Q_r` has :math:`\\|Q_r^{-1}\\|_F = n^{1/2}`), which is 1 only for
        n = 1; the thesis's "ν = 1 when normal" holds for its 1x1 sub-system only. Always
        :math:`K(W) \\le \\nu \\le n K(W)`.
    """

    Delta2: float
    DeltaF: float
    K_W: float
    MS: float
    delta: float
    nu: float

    def to_dict(self) -> dict[str, float]:
        """The six measures by name."""
        return {
            "Delta2": self.Delta2,
            "DeltaF": self.DeltaF,
            "K_W": self.K_W,
            "MS": self.MS,
            "delta": self.delta,
            "nu": self.nu,
        }


def _eigvec_frame(M: np.ndarray, T: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Unit-norm eigenvector matrix; the Schur vectors when ``M`` is numerically normal.

    For a normal matrix with repeated eigenvalues the eigenvectors are not unique and a general
    eigensolver may return a skewed basis; the Schur vectors are then an orthonormal eigenbasis.
    """
    off = np.linalg.norm(np.triu(T, 1))
    if off <= 1e3 * _EPS * max(np.linalg.norm(M), _EPS):
        return S
    _, W = np.linalg.eig(M)
    return W / np.linalg.norm(W, axis=0)


def robustness_measures(Ac: ArrayLike) -> RobustnessMeasures:
    """The six robustness measures of thesis §4.6.2.

    Parameters
    ----------
    Ac : (n, n) array_like
        Closed-loop matrix, e.g. :math:`A_q - B_q K_q C_q` (4.66).

    Returns
    -------
    RobustnessMeasures
        For ``Ac == 0`` (any size) and for 1x1 and empty matrices the optimal values
        ``(0, 0, 1, 0, 0, n)`` (``nu = 1`` for n <= 1).

    Notes
    -----
    For a defective (or numerically defective) matrix the eigenvector frame :math:`W` is
    (nearly) singular: ``K_W`` and ``nu`` are then large finite numbers (typically 1e8–1e17, as
    rounding decides), and both are ``inf`` when the computed :math:`W` is exactly singular. The
    function never raises for such matrices. Both are computed from the singular values
    :math:`s_i` of :math:`W`: :math:`K(W) = s_1/s_n`, :math:`\\nu = \\sqrt{n\\sum_i s_i^{-2}}`.

    Raises
    ------
    DesignError
        When ``Ac`` is not square or has non-finite entries.
    """
    M = as_matrix(Ac, "Ac", square=True, complex_ok=True, error=DesignError)
    n = M.shape[0]
    if n == 0 or not np.any(M):
        return RobustnessMeasures(0.0, 0.0, 1.0, 0.0, 0.0, float(max(n, 1)))
    if n == 1:
        return RobustnessMeasures(0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    MH = M.conj().T
    comm = M @ MH - MH @ M
    n2, nF = np.linalg.norm(M, 2), np.linalg.norm(M, "fro")
    Delta2 = math.sqrt(np.linalg.norm(comm, 2)) / n2
    DeltaF = math.sqrt(np.linalg.norm(comm, "fro")) / nF
    T, S = sla.schur(M.astype(complex), output="complex")
    MS = np.linalg.norm(np.triu(T, 1), 2) / n2
    phi, Mr = sla.polar(M, side="right")
    delta = np.linalg.norm(phi @ Mr - Mr @ phi, 2) / n2
    W = _eigvec_frame(M, T, S)
    s = np.linalg.svd(W, compute_uv=False)
    K_W = frame_condition(s)
    nu = math.inf if s[-1] <= 0.0 else float(math.sqrt(n * np.sum(s**-2.0)))
    return RobustnessMeasures(float(Delta2), float(DeltaF), K_W, float(MS), float(delta), nu)


def frame_condition(s: np.ndarray) -> float:
    """:math:`K(W) = \\|W\\|_2\\|W^{-1}\\|_2 = s_1/s_n` from the singular values ``s`` of W (descending);
    ``inf`` when W is singular (s_n = 0)."""
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def eigenvector_condition(M: ArrayLike) -> float:
    """:math:`K(W)` of §4.6.2: the 2-norm condition number of the unit-column eigenvector matrix of M.

    1 for n <= 1 (and for a normal M with distinct eigenvalues, to rounding); ``inf`` when the
    computed W is singular. Equals ``np.linalg.cond(W)`` (both are :math:`s_1/s_n` of the same SVD).
    The cheap measure the designs' polishes compare; :func:`robustness_measures` reports the same
    number but takes the Schur vectors of a numerically normal M (then W is not unique).
    """
    M = np.asarray(M)
    if M.shape[0] <= 1:
        return 1.0
    _, W = np.linalg.eig(M)
    return frame_condition(np.linalg.svd(W / np.linalg.norm(W, axis=0), compute_uv=False))


def eigenvalue_conditions(M: ArrayLike | None, *, cap: float = KAPPA_CAP, Y: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalue condition numbers :math:`\\kappa_i = \\|y_i\\|`, the rows of :math:`Y = X^{-1}` for unit right
    eigenvectors X (§4.6.2: :math:`\\nu^2 = n\\sum_i\\kappa_i^2`; all :math:`\\kappa_i = 1` exactly when M is normal).

    Parameters
    ----------
    M : (n, n) array_like, optional
        The matrix; ignored when ``Y`` is given.
    cap : float
        Every κ_i is clipped to at most ``cap`` (non-finite ones become ``cap``; all are ``cap`` when X is
        singular). The robust optimiser uses :data:`KAPPA_CAP`; the observer's gain placement 1e8.
    Y : (n, n) ndarray, optional
        :math:`X^{-1}` when the caller has the eigen-decomposition already (the optimiser's Jacobian needs it).

    Returns
    -------
    numpy.ndarray
        ``(n,)`` floats in [1, cap].
    """
    if Y is None:
        M = np.asarray(M)
        if M.shape[0] <= 1:
            return np.ones(M.shape[0])
        _, X = np.linalg.eig(M)
        X = X / np.linalg.norm(X, axis=0)
        try:
            Y = np.linalg.inv(X)
        except np.linalg.LinAlgError:
            return np.full(M.shape[0], cap)
    k = np.linalg.norm(Y, axis=1)
    return np.minimum(np.where(np.isfinite(k), k, cap), cap)
