"""The Edwards–Spurgeon canonical (regular) form of thesis §4.2.2 and the working triple.

For a triple (A, B, C) with rank(CB) = m the transformation T = T_a T_b T_c gives

.. code-block:: text

        [ A11  A12 ]         [ 0  ]                           r   n-p-r  p-m
    A = [          ],    B = [    ],   C = [ 0  T_o ],   A11 = [ A11o A12o | A121m ]  r
        [ A21  A22 ]         [ B2 ]                              [ 0    A22o | A122m ]  n-p-r
                                                                 [ 0    A21o | A22m  ]  p-m

(eq. 4.6–4.9, 4.55), where the r eigenvalues of A11o are the invariant zeros and
(A22o, A21o) is observable. The working triple of the sliding-surface design is
(Ã11, A122, C̃1) of eq. 4.56–4.57, reduced to (Ã11, B̃1, C̃1) by T_m' when
rank(A122) = m' < m (eq. 4.59–4.61). For a square plant (p = m, §4.5) the working triple is empty
and the sliding poles are the invariant zeros.

The observer-based design of Chapter 6 uses two more coordinate forms, kept here beside it: the
regular form of eq. 3.7 (:func:`regular_form`, T_r B = [0; B2]) and the observer canonical form of
Proposition 6.1 (:func:`observer_coordinates` T_c = [N_c; C] of eq. 6.8, :func:`observer_canonical_form`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import DesignError, StructureError

__all__ = ["CanonicalForm", "ObserverCanonicalForm", "RegularForm", "canonical_form", "null_space",
           "observer_canonical_form", "observer_coordinates", "rank_tol", "regular_form", "unobservable_subspace"]


def rank_tol(M: np.ndarray, *, rtol: float = 1e-9) -> int:
    """Numerical rank of ``M``: singular values above ``rtol`` times the largest (and 1e-12)."""
    if M.size == 0:
        return 0
    sv = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(sv > max(rtol * sv[0], 1e-12)))


def null_space(M: np.ndarray, *, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis (columns) of the right null space of ``M``."""
    n = M.shape[1]
    if M.shape[0] == 0:
        return np.eye(n)
    _, sv, Vt = np.linalg.svd(M)
    r = int(np.sum(sv > max(rtol * (sv[0] if sv.size else 0.0), 1e-12)))
    return Vt[r:].T.copy()


def _orth(M: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of range(M) from the singular values above the absolute ``tol``."""
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    U, sv, _ = np.linalg.svd(M, full_matrices=False)
    return U[:, : int(np.sum(sv > tol))]


def unobservable_subspace(A: np.ndarray, C: np.ndarray, *, rtol: float = 1e-9) -> np.ndarray:
    """Orthonormal basis of the unobservable subspace of the pair (A, C).

    Grows an orthonormal basis Z of the observable directions span{Cᵀ, AᵀCᵀ, ...} (the
    controllable subspace of the dual pair) with re-orthogonalisation at each step, and
    returns its orthogonal complement. Ranks are judged against the pair's own scale
    max(‖A‖, ‖C‖, 1): a C block that is round-off next to A (as A211ᵇ is when the plant's
    zeros make it vanish) has rank 0, not full rank relative to its own tiny largest value.
    """
    n = A.shape[0]
    if C.shape[0] == 0:
        return np.eye(n)
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(C, 2), 1.0)
    tol = rtol * scale
    Z = _orth(C.T, tol)
    while 0 < Z.shape[1] < n:
        Znew = _orth(np.hstack([Z, A.T @ Z]), tol)
        if Znew.shape[1] == Z.shape[1]:
            break
        Z = Znew
    return null_space(Z.T, rtol=rtol) if Z.shape[1] < n else np.zeros((n, 0))


@dataclass(frozen=True)
class CanonicalForm:
    """The regular form of thesis eq. 4.6–4.9 with its partitions and transformations.

    Attributes
    ----------
    T : (n, n) ndarray
        T = T_a T_b T_c; canonical state x̄ = T x.
    T_c, T_b, T_a : (n, n) ndarray
        The successive transformations of §4.2.2 (eq. 4.10, 4.12, 4.13).
    T_obs : (n-p, n-p) ndarray
        Observability staircase of (A11ᵇ, A211ᵇ).
    A, B, C : ndarray
        The triple in canonical coordinates: B = [0; B2], C = [0 T_o].
    B2 : (m, m) ndarray
        Nonsingular input block.
    T_o : (p, p) ndarray
        Orthogonal output block.
    r : int
        Number of invariant zeros (eigenvalues of A11o).
    A11, A12, A21, A22 : ndarray
        Partition of eq. 4.6, A11 of size n-m.
    C1 : (p-m, n-m) ndarray
        [0 I_{p-m}] of eq. 4.20.
    A11o : (r, r) ndarray
        Block whose eigenvalues are the invariant zeros.
    A121, A122 : ndarray
        Rows of A12 (eq. 4.55): A122 of size (n-m-r) x m.
    A11_tilde, C1_tilde : ndarray
        Ã11 and C̃1 of eq. 4.56–4.57.
    T_m : (m, m) ndarray
        T_m' of eq. 4.59 (orthogonal): A122 T_m' = [B̃1 0].
    m_prime : int
        rank(A122).
    B1_tilde : (n-m-r, m') ndarray
        B̃1 of eq. 4.59.
    """

    T: np.ndarray
    T_c: np.ndarray
    T_b: np.ndarray
    T_a: np.ndarray
    T_obs: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B2: np.ndarray
    T_o: np.ndarray
    n: int
    m: int
    p: int
    r: int
    A11: np.ndarray
    A12: np.ndarray
    A21: np.ndarray
    A22: np.ndarray
    C1: np.ndarray
    A11o: np.ndarray
    A121: np.ndarray
    A122: np.ndarray
    A11_tilde: np.ndarray
    C1_tilde: np.ndarray
    T_m: np.ndarray
    m_prime: int
    B1_tilde: np.ndarray

    @property
    def square(self) -> bool:
        """True for a square plant (p = m, thesis §4.5)."""
        return self.p == self.m

    @property
    def invariant_zeros(self) -> np.ndarray:
        """Eigenvalues of A11o: the invariant zeros seen by the canonical form."""
        return np.linalg.eigvals(self.A11o) if self.r else np.zeros(0, dtype=complex)

    @property
    def working_triple(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Ã11, B̃1, C̃1): the triple whose output feedback K1 places the sliding poles."""
        return self.A11_tilde, self.B1_tilde, self.C1_tilde

    @property
    def kimura_davison(self) -> bool:
        """Kimura–Davison on the working triple: p + m' + r - 1 >= n (§4.4).

        A square plant (§4.5) has an empty working triple, so nothing needs placing and the
        condition holds trivially.
        """
        if self.n - self.m - self.r == 0:
            return True
        return self.p + self.m_prime + self.r - 1 >= self.n

    def sliding_matrix(self, K: np.ndarray) -> np.ndarray:
        """A11ˢ = A11 - A12 K C1 of eq. 4.29 / Σ of eq. 4.35a, for K of shape (m, p-m)."""
        return self.A11 - self.A12 @ K @ self.C1

    def K_from_K1(self, K1: np.ndarray, K2: np.ndarray | None = None) -> np.ndarray:
        """K = T_m' [K1; K2] of eq. 4.60 (K2 = 0 by default)."""
        if K2 is None:
            K2 = np.zeros((self.m - self.m_prime, self.p - self.m))
        return self.T_m @ np.vstack([K1, K2])

    def F(self, K: np.ndarray, F2: np.ndarray | None = None) -> np.ndarray:
        """Switching surface F = F2 [K I_m] T_oᵀ of eq. 4.31 (F2 = I by default)."""
        F2 = np.eye(self.m) if F2 is None else F2
        return F2 @ np.hstack([K, np.eye(self.m)]) @ self.T_o.T


def canonical_form(A: np.ndarray, B: np.ndarray, C: np.ndarray, *, rtol: float = 1e-9) -> CanonicalForm:
    """Transform (A, B, C) to the canonical form of thesis §4.2.2.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
        Full column rank.
    C : (p, n) array_like
        Full row rank, m <= p <= n.
    rtol : float
        Relative tolerance of the rank decisions.

    Returns
    -------
    CanonicalForm

    Raises
    ------
    StructureError
        If B or C is rank deficient, p < m, or rank(CB) < m (assumption A2).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = np.asarray(C, dtype=float)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if rank_tol(B, rtol=rtol) < m:
        raise StructureError(f"B has rank {rank_tol(B, rtol=rtol)} < m={m}: remove redundant inputs")
    if rank_tol(C, rtol=rtol) < p:
        raise StructureError(f"C has rank {rank_tol(C, rtol=rtol)} < p={p}: remove redundant outputs")
    if p < m:
        raise StructureError(f"p={p} outputs < m={m} inputs: the output-feedback designs need p >= m")
    CB = C @ B
    rank_CB = rank_tol(CB, rtol=rtol)
    if rank_CB < m:
        raise StructureError(
            f"rank(CB)={rank_CB} < m={m}: the canonical form of §4.2.2 needs rank(CB)=m; "
            "measure outputs with relative degree one in every input, or use method='observer' (§6.6)"
        )

    # T_c = [N_c; C] (eq. 4.10): the last p coordinates are the outputs themselves.
    N_c = null_space(C, rtol=rtol).T
    T_c = np.vstack([N_c, C])
    T_c_inv = np.linalg.inv(T_c)
    A_c = T_c @ A @ T_c_inv
    B_c = T_c @ B
    B_c1, B_c2 = B_c[: n - p], B_c[n - p:]

    # T_22 orthogonal with T_22 B_c2 = [0; B2] (eq. 4.11), from a full QR with the rows reversed.
    Q, _ = np.linalg.qr(B_c2, mode="complete")
    T_22 = Q[:, ::-1].T
    T_12 = -B_c1 @ np.linalg.solve(B_c2.T @ B_c2, B_c2.T)
    T_b = np.block([[np.eye(n - p), T_12], [np.zeros((p, n - p)), T_22]])
    T_b_inv = np.linalg.inv(T_b)
    A_b = T_b @ A_c @ T_b_inv

    # T_obs: unobservable part of (A11ᵇ, A211ᵇ) first (observability staircase).
    A11_b = A_b[: n - p, : n - p]
    A211_b = A_b[n - p: n - m, : n - p]
    V = unobservable_subspace(A11_b, A211_b, rtol=rtol)
    r = V.shape[1]
    W = null_space(V.T, rtol=rtol) if r else np.eye(n - p)
    T_obs_inv = np.hstack([V, W])
    T_obs = T_obs_inv.T
    T_a = sla.block_diag(T_obs, np.eye(p))
    T = T_a @ T_b @ T_c
    T_inv = np.linalg.inv(T)

    Abar = T @ A @ T_inv
    Bbar = T @ B
    Cbar = C @ T_inv
    # Clean the structural zeros the construction guarantees (round-off only).
    Bbar[: n - m] = 0.0
    Cbar[:, : n - p] = 0.0
    Abar[r: n - p, :r] = 0.0
    Abar[n - p: n - m, :r] = 0.0
    B2 = Bbar[n - m:].copy()
    T_o = Cbar[:, n - p:].copy()

    A11 = Abar[: n - m, : n - m]
    A12 = Abar[: n - m, n - m:]
    A21 = Abar[n - m:, : n - m]
    A22 = Abar[n - m:, n - m:]
    C1 = np.hstack([np.zeros((p - m, n - p)), np.eye(p - m)])
    A11o = A11[:r, :r]
    A121, A122 = A12[:r], A12[r:]
    A11_tilde = A11[r:, r:]
    C1_tilde = np.hstack([np.zeros((p - m, n - p - r)), np.eye(p - m)])

    # T_m' (eq. 4.59): orthogonal column operations with A122 T_m' = [B̃1 0].
    if A122.shape[0]:
        _, sv, Vt = np.linalg.svd(A122)
        m_prime = int(np.sum(sv > max(rtol * (sv[0] if sv.size else 0.0), 1e-12)))
        T_m = Vt.T
    else:
        m_prime, T_m = 0, np.eye(m)
    B1_tilde = (A122 @ T_m)[:, :m_prime]

    return CanonicalForm(
        T=T, T_c=T_c, T_b=T_b, T_a=T_a, T_obs=T_obs, A=Abar, B=Bbar, C=Cbar, B2=B2, T_o=T_o,
        n=n, m=m, p=p, r=r, A11=A11, A12=A12, A21=A21, A22=A22, C1=C1, A11o=A11o,
        A121=A121, A122=A122, A11_tilde=A11_tilde, C1_tilde=C1_tilde, T_m=T_m,
        m_prime=m_prime, B1_tilde=B1_tilde,
    )


# --------------------------------------------------------------------------------------------
# The regular form of eq. 3.7 and the observer canonical form of Proposition 6.1 (Chapter 6)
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
