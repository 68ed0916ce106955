"""Exact discretisations shared by the sampled-data checks, the baselines, the ideal models and the gust model."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["zoh", "van_loan"]


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ẋ = A x + B u over T.

    Returns
    -------
    Phi : (n, n) ndarray
        e^{AT}.
    Gamma : (n, m) ndarray
        ∫₀ᵀ e^{As} ds B, from the exponential of the block matrix [A B; 0 0] T.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    B = B[:, None] if B.ndim == 1 else B
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * T)
    return E[:n, :n], E[:n, n:]


def van_loan(A: np.ndarray, W: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{AT}, ∫₀ᵀ e^{Aτ} W e^{Aᵀτ} dτ): the discrete state transition and the covariance that continuous
    white noise of intensity W adds over one period T (Van Loan's method)."""
    n = A.shape[0]
    M = np.block([[-A, W], [np.zeros((n, n)), A.T]]) * T
    E = sla.expm(M)
    Phi = E[n:, n:].T
    return Phi, Phi @ E[:n, n:]
