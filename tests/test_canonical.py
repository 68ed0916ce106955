"""Canonical form of thesis §4.2.2: structure, invariants and the working triples of the examples."""

import numpy as np
import pytest
from reference_systems import random_triple, thesis_triple

from flightsmc.analysis import invariant_zeros
from flightsmc.canonical import canonical_form
from flightsmc.errors import StructureError


@pytest.mark.parametrize("example_id", ["thesis-4.9.2", "thesis-5.5.1", "thesis-6.7.1", "thesis-6.7.2"])
def test_structure_of_eq_4_6_to_4_9(example_id):
    t = thesis_triple(example_id)
    cf = canonical_form(t.A, t.B, t.C)
    n, m, p, r = cf.n, cf.m, cf.p, cf.r
    T_inv = np.linalg.inv(cf.T)
    # Similarity holds and the structural zeros are exact.
    np.testing.assert_allclose(cf.A, cf.T @ t.A @ T_inv, atol=1e-9)
    np.testing.assert_allclose(cf.B[: n - m], 0.0, atol=1e-12)
    np.testing.assert_allclose(cf.C[:, : n - p], 0.0, atol=1e-12)
    np.testing.assert_allclose(cf.T_o @ cf.T_o.T, np.eye(p), atol=1e-12)  # T_o orthogonal
    assert abs(np.linalg.det(cf.B2)) > 1e-9
    # Invariant zeros are the eigenvalues of A11o (§4.2.2) and survive the transformation.
    zeros = np.sort_complex(cf.invariant_zeros)
    np.testing.assert_allclose(zeros, np.sort_complex(invariant_zeros(t.A, t.B, t.C)), atol=1e-7)
    # (A22o, A21o) observable: rank of the observability matrix is n - p - r.
    A22o = cf.A11[r: n - p, r: n - p]
    A21o = cf.A11[n - p:, r: n - p]
    if n - p - r:
        O = np.vstack([A21o @ np.linalg.matrix_power(A22o, k) for k in range(n - p - r)])
        assert np.linalg.matrix_rank(O) == n - p - r
    # Eq. 4.58: spectrum of A11^s = zeros U spectrum of the working closed loop, for any K.
    K = np.random.default_rng(0).normal(size=(m, p - m))
    lhs = np.sort_complex(np.linalg.eigvals(cf.sliding_matrix(K))) if n - m else np.zeros(0)
    A11t, _, C1t = cf.working_triple
    rhs = np.concatenate([cf.invariant_zeros, np.linalg.eigvals(A11t - cf.A122 @ K @ C1t)])
    np.testing.assert_allclose(lhs, np.sort_complex(rhs), atol=1e-8)


def test_example_4_9_2_working_triple():
    """§4.9.2: Ã11 = 0, B̃1 = -1, C̃1 = 1 after eliminating the zero at -1 (m' = 1)."""
    cf = canonical_form(*[getattr(thesis_triple("thesis-4.9.2"), k) for k in "ABC"])
    assert cf.r == 1 and cf.m_prime == 1
    np.testing.assert_allclose(cf.invariant_zeros, [-1.0], atol=1e-12)
    A11t, B1t, C1t = cf.working_triple
    np.testing.assert_allclose(A11t, [[0.0]], atol=1e-12)
    np.testing.assert_allclose(np.abs(B1t), [[1.0]], atol=1e-12)
    np.testing.assert_allclose(np.abs(C1t), [[1.0]], atol=1e-12)
    # Eq. 4.59: A122 T_m' = [B̃1 0].
    np.testing.assert_allclose((cf.A122 @ cf.T_m)[:, 1:], 0.0, atol=1e-12)


def test_square_plant_working_triple_is_empty():
    """§4.5: p = m, the sliding poles are the eigenvalues of A11 (the invariant zeros)."""
    t = random_triple(4, 2, 2, seed=3)
    cf = canonical_form(t.A, t.B, t.C)
    assert cf.square and cf.r == 2 and cf.A11_tilde.shape == (0, 0) and cf.kimura_davison
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(cf.A11)), np.sort_complex(cf.invariant_zeros))


def test_rank_deficient_CB_is_refused():
    with pytest.raises(StructureError, match=r"rank\(CB\)=0 < m=1.*observer"):
        canonical_form(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))


def test_round_off_output_block_counts_as_zero():
    """Regression (found on the ah1s hover triple): an A211 block of pure round-off next to an O(1)
    A11 must not count as full rank; all n - p states of (A11, A211) are then unobservable, r = n - p."""
    rng = np.random.default_rng(5)
    n, m, p = 5, 2, 3
    A = rng.normal(size=(n, n))
    A[: n - p, : n - p] = np.diag([-1.0, -2.0])
    A[n - p: n - m, : n - p] = 1e-17 * rng.normal(size=(p - m, n - p))
    B = np.vstack([np.zeros((n - m, m)), np.eye(m)])
    C = np.hstack([np.zeros((p, n - p)), np.eye(p)])
    cf = canonical_form(A, B, C)
    assert cf.r == n - p
    np.testing.assert_allclose(np.sort(cf.invariant_zeros.real), [-2.0, -1.0], atol=1e-9)
