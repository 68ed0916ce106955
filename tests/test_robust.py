"""Robust pole placement and robustness measures (thesis §4.6, Table 4.2, Appendix C.1/C.3)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sla

from flightsmc.errors import DesignError, RegionError
from flightsmc.robust import (
    DEFAULT_REGION,
    PoleRegion,
    RobustnessMeasures,
    place_output_feedback,
    place_state_feedback,
    robustness_measures,
)

SQRT2 = math.sqrt(2.0)


def _measures_by_definition(Ac: np.ndarray) -> tuple[float, ...]:
    """The six §4.6.2 measures straight from their definitions, with numpy/scipy only."""
    n = Ac.shape[0]
    comm = Ac @ Ac.T - Ac.T @ Ac
    d2 = math.sqrt(np.linalg.norm(comm, 2)) / np.linalg.norm(Ac, 2)
    dF = math.sqrt(np.linalg.norm(comm, "fro")) / np.linalg.norm(Ac, "fro")
    _, W = np.linalg.eig(Ac)
    W = W / np.linalg.norm(W, axis=0)
    kw = np.linalg.cond(W)
    T, _ = sla.schur(Ac.astype(complex), output="complex")
    ms = np.linalg.norm(np.triu(T, 1), 2) / np.linalg.norm(Ac, 2)
    phi, Mr = sla.polar(Ac, side="right")
    delta = np.linalg.norm(phi @ Mr - Mr @ phi, 2) / np.linalg.norm(Ac, 2)
    nu = math.sqrt(n) * np.linalg.norm(np.linalg.inv(W), "fro")
    return d2, dF, kw, ms, delta, nu


def _as_tuple(m: RobustnessMeasures) -> tuple[float, ...]:
    return (m.Delta2, m.DeltaF, m.K_W, m.MS, m.delta, m.nu)


# --------------------------------------------------------------------------------------------
# §4.6.2 measures
# --------------------------------------------------------------------------------------------


def test_normal_matrices_give_the_optimal_values():
    # §4.6.2: a normal matrix has Delta = MS = delta = 0 and K(W) = 1. nu = n^(1/2) ||Q_r^-1||_F
    # is n (not 1) for a unitary Q_r, so its optimum is n; the thesis's "nu = 1" is the n = 1 case.
    rng = np.random.default_rng(0)
    Qo = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    sym = Qo @ np.diag([-1.0, -2.0, -2.0]) @ Qo.T  # repeated eigenvalue on purpose
    rot = 3.0 * np.array([[math.cos(0.7), -math.sin(0.7)], [math.sin(0.7), math.cos(0.7)]])
    for M in (sym, rot):
        n = M.shape[0]
        m = _as_tuple(robustness_measures(M))
        np.testing.assert_allclose(m[2:], (1, 0, 0, n), atol=1e-12)
        # Delta takes the square root of ||A A^T - A^T A|| ~ 1e-16: roundoff shows as ~1e-8
        np.testing.assert_allclose(m[:2], (0, 0), atol=1e-7)


def test_zero_scalar_and_empty_matrices_are_optimal():
    # Table 4.2 column "Closed-loop matrix Ã11^s": the scalar sub-system attains the optimum.
    assert _as_tuple(robustness_measures([[-3.0082]])) == (0, 0, 1, 0, 0, 1)
    assert _as_tuple(robustness_measures(np.zeros((3, 3)))) == (0, 0, 1, 0, 0, 3)
    assert _as_tuple(robustness_measures(np.zeros((0, 0)))) == (0, 0, 1, 0, 0, 1)


def test_jordan_block_is_far_from_normal_and_does_not_raise():
    J = np.array([[-1.0, 1.0], [0.0, -1.0]])
    m = robustness_measures(J)
    assert m.K_W > 1e6 and m.nu > 1e6
    assert m.Delta2 > 0.5 and m.DeltaF > 0.5 and m.MS > 0.3 and m.delta > 0.1


def test_table_4_2_closed_loop_A11s():
    # Thesis §4.9.2: A11^s = A11 - A12 K C1 with K = [0, -3.0028]^T.
    A11 = np.array([[-1.0, -1.4142], [0.0, 0.0]])
    A12 = np.array([[1.4142, 0.0], [0.0, -1.0]])
    C1 = np.array([[0.0, 1.0]])
    K = np.array([[0.0], [-3.0028]])
    A11s = A11 - A12 @ K @ C1
    got = _as_tuple(robustness_measures(A11s))
    # the definitions, computed independently, are what the function must give
    np.testing.assert_allclose(got, _measures_by_definition(A11s), rtol=1e-10)
    # and every printed cell of this column agrees with the definitions within 1e-3
    printed = (0.5561, 0.6388, 1.9303, 0.4223, 0.2439, 2.4483)
    np.testing.assert_allclose(got, printed, atol=1e-3)


def test_table_4_2_open_loop_A():
    # Table 4.2 column "Open-loop matrix A" (§4.9.2 regular form, 1.4142 = sqrt 2,
    # 0.7071 = 1/sqrt 2): A is then nilpotent and defective. Cells that agree with the
    # definitions: MS = 1 (Schur T = the whole matrix), K(W) and nu "huge" (printed 1.0476e53,
    # here about 1e12: the size of such numbers is decided by rounding). Cells that do not:
    # Delta2 (printed 0.9603, definition 0.9935), DeltaF (0.9603 vs 1.0819), delta (1 vs
    # 0.9704). We assert the definitions.
    s = SQRT2
    A = np.array([[-1, -s, s, 0], [0, 0, 0, -1], [-1 / s, -1, 1, 0], [-1 / s, 0, 1, 0]])
    m = robustness_measures(A)
    d2, dF, _, ms, delta, _ = _measures_by_definition(A)
    np.testing.assert_allclose([m.Delta2, m.DeltaF, m.delta], [d2, dF, delta], rtol=1e-10)
    np.testing.assert_allclose([m.Delta2, m.DeltaF, m.delta], [0.9935, 1.0819, 0.9704], atol=1e-4)
    assert abs(m.MS - 1.0) < 1e-6 and abs(ms - 1.0) < 1e-6
    assert m.K_W > 1e8 and m.nu > 1e8


def test_K_W_matches_numpy_cond_is_scale_invariant_and_bounds_nu():
    rng = np.random.default_rng(3)
    for n in (2, 4, 7):
        M = rng.normal(size=(n, n))
        m = robustness_measures(M)
        _, W = np.linalg.eig(M)
        assert m.K_W == pytest.approx(np.linalg.cond(W / np.linalg.norm(W, axis=0)), rel=1e-9)
        for c in (1e-3, -7.0, 1e4):
            assert robustness_measures(c * M).K_W == pytest.approx(m.K_W, rel=1e-7)
            assert robustness_measures(c * M).Delta2 == pytest.approx(m.Delta2, rel=1e-9)
        # ||W||_2 <= ||W||_F = sqrt(n) and ||W||_2 >= 1 (unit columns) give K_W <= nu <= n K_W
        assert m.K_W <= m.nu * (1 + 1e-12) and m.nu <= n * m.K_W * (1 + 1e-12)


def test_measures_reject_non_square():
    with pytest.raises(DesignError, match="square"):
        robustness_measures(np.ones((2, 3)))


# --------------------------------------------------------------------------------------------
# PoleRegion
# --------------------------------------------------------------------------------------------


def test_parse_good_strings():
    assert PoleRegion.parse("re_max=-0.45,abs_max=0.8") == PoleRegion(re_max=-0.45, abs_max=0.8)
    r = PoleRegion.parse(" zeta_min = 0.6 , re_max=-1, re_min=-30 ")
    assert r.to_dict() == {"re_max": -1.0, "re_min": -30.0, "abs_max": None, "zeta_min": 0.6}
    assert PoleRegion.parse(DEFAULT_REGION.text()) == DEFAULT_REGION == PoleRegion.DEFAULT


@pytest.mark.parametrize(
    "text, match",
    [
        ("re_max=-1,foo=2", r"unknown key 'foo'.*valid keys are re_max, re_min, abs_max, zeta_min"),
        ("re_max=abc", r"re_max expects a finite number, got 'abc'.*valid keys"),
        ("re_max=-1,abs_max=nan", r"abs_max expects a finite number"),
        ("re_max", r"key 're_max' has no value"),
        ("re_max=-1,re_max=-2", r"given twice"),
        ("", r"valid keys are"),
    ],
)
def test_parse_errors(text, match):
    with pytest.raises(RegionError, match=match):
        PoleRegion.parse(text)


@pytest.mark.parametrize(
    "fields, match",
    [
        (dict(re_max=-1.0, re_min=-0.5), r"re_min=-0.5 >= re_max=-1"),
        (dict(re_max=0.2), r"open left half plane"),
        (dict(re_max=0.0), r"open left half plane"),
        (dict(re_max=-1.0, abs_max=-3.0), r"abs_max=-3 <= 0"),
        (dict(re_max=-2.0, abs_max=1.5), r"no point of the disc"),
        (dict(re_max=-1.0, zeta_min=1.0), r"zeta_min=1 is outside \[0, 1\)"),
        (dict(re_max=-1.0, zeta_min=-0.1), r"outside \[0, 1\)"),
        (dict(abs_max=3.0), r"re_max is required"),
    ],
)
def test_empty_regions_raise(fields, match):
    """An empty region is refused when it is made (the dataclass validates itself), by :meth:`PoleRegion.validate`
    and by the placement given one that was mutated past its check."""
    with pytest.raises(RegionError, match=match):
        PoleRegion(**fields)
    region = object.__new__(PoleRegion)
    for key in PoleRegion.KEYS:
        object.__setattr__(region, key, fields.get(key))
    with pytest.raises(RegionError, match=match):
        region.validate()
    with pytest.raises(RegionError, match=match):
        place_output_feedback(np.eye(2), np.eye(2), np.eye(2), region)


def test_contains_and_violation():
    r = PoleRegion(re_max=-1.0, abs_max=5.0, zeta_min=0.5)
    inside = np.array([-2.0, -1.5 + 1.0j, -1.5 - 1.0j])
    assert r.contains(inside) and np.all(r.violation(inside) == 0)
    v = r.violation([-0.5, -6.0, -1.0 + 4.0j])
    assert v[0] == pytest.approx(0.5) and v[1] == pytest.approx(1.0)
    assert v[2] == pytest.approx(0.5 * math.hypot(1, 4) - 1.0)  # |λ|(zeta_min - zeta)
    assert r.contains([])


# --------------------------------------------------------------------------------------------
# Output-feedback placement (§4.6.1, Theorem 4.1/4.2)
# --------------------------------------------------------------------------------------------


def _random_triple(n, m, p, seed):
    r = np.random.default_rng(seed)
    return r.normal(size=(n, n)), r.normal(size=(n, m)), r.normal(size=(p, n))


@pytest.mark.parametrize("n, m, p, seed", [(3, 2, 2, 100), (3, 2, 2, 101), (4, 3, 2, 100),
                                           (4, 3, 2, 103), (3, 1, 3, 102), (4, 2, 3, 101)])
def test_kimura_davison_triples_reach_the_region(n, m, p, seed):
    # Theorem 4.2: controllable, observable, p + m - 1 >= n => the poles can be placed.
    A, B, C = _random_triple(n, m, p, seed)
    assert p + m - 1 >= n
    assert np.linalg.matrix_rank(control.ctrb(A, B)) == n
    assert np.linalg.matrix_rank(control.obsv(A, C)) == n
    res = place_output_feedback(A, B, C, DEFAULT_REGION)
    poles = np.linalg.eigvals(A - B @ res.K @ C)
    assert DEFAULT_REGION.contains(poles, tol=0.0)
    assert res.K.shape == (m, p)
    assert res.measures.K_W == pytest.approx(robustness_measures(A - B @ res.K @ C).K_W)
    assert res.method in {"normal_lyapunov", "eigvec_condition"}
    assert res.gain_norm == pytest.approx(np.linalg.norm(res.K))
    assert res.to_dict()["measures"]["K_W"] == res.measures.K_W


def test_thesis_4_9_2_working_triple_is_exactly_normal():
    # §4.9.2: Ã11 = 0, B̃1 = -1, C̃1 = 1; the thesis places the pole near -3 with K1 = -3.0028.
    region = PoleRegion(re_max=-3.0, abs_max=20.0)
    res = place_output_feedback([[0.0]], [[-1.0]], [[1.0]], region)
    assert res.poles[0].real == pytest.approx(res.K[0, 0])  # pole = 0 - (-1) K (1)
    assert -3.1 < res.poles[0].real < -3.0
    assert _as_tuple(res.measures) == (0, 0, 1, 0, 0, 1)


def test_square_b_and_full_c_reach_a_normal_closed_loop():
    # m = n and rank C = n: B K C covers every n x n matrix, so a symmetric (normal) closed loop
    # with spectrum in the region is assigned exactly (Theorem 4.1 with P = I).
    A, B, C = _random_triple(4, 4, 4, 7)
    res = place_output_feedback(A, B, C, DEFAULT_REGION)
    assert abs(res.measures.K_W - 1.0) < 1e-6 and res.measures.DeltaF < 1e-6
    assert DEFAULT_REGION.contains(res.poles, tol=0.0)
    sf = place_state_feedback(A, B, DEFAULT_REGION)
    assert abs(sf.measures.K_W - 1.0) < 1e-6


def test_state_feedback_cases_beat_plain_pole_placement():
    region = PoleRegion(re_max=-1.0, abs_max=10.0)
    rng = np.random.default_rng(5)
    for _ in range(3):
        A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
        K_plain = control.place(A, B, [-1.5, -2.0, -2.5, -3.0, -3.5])
        kw_plain = robustness_measures(A - B @ K_plain).K_W
        of = place_output_feedback(A, B, np.eye(5), region)
        sf = place_state_feedback(A, B, region)
        assert of.measures.K_W <= kw_plain and sf.measures.K_W <= kw_plain
        assert region.contains(of.poles, tol=0.0) and region.contains(sf.poles, tol=0.0)


def test_ill_conditioned_chain_of_integrators():
    # single input: eigenvectors follow from the poles; clustered poles give a Vandermonde-like
    # frame. The search moves the poles inside the region to a far better conditioned set.
    region = PoleRegion(re_max=-1.0, abs_max=10.0)
    A = np.diag(np.ones(3), 1)
    B = np.array([[0.0], [0.0], [0.0], [1.0]])
    kw_plain = robustness_measures(A - B @ control.place(A, B, [-1.0, -1.1, -1.2, -1.3])).K_W
    res = place_state_feedback(A, B, region)
    assert kw_plain > 1e4
    assert res.measures.K_W < kw_plain / 100


def test_deterministic_for_a_seed():
    A, B, C = _random_triple(4, 3, 2, 100)
    a = place_output_feedback(A, B, C, DEFAULT_REGION, seed=3)
    b = place_output_feedback(A, B, C, DEFAULT_REGION, seed=3)
    np.testing.assert_array_equal(a.K, b.K)
    assert a.method == b.method


def test_empty_working_triple():
    res = place_output_feedback(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0)), DEFAULT_REGION)
    assert res.K.shape == (2, 3) and res.poles.size == 0 and res.gain_norm == 0.0


def test_unreachable_region_raises_with_advice():
    # SISO, 3 states: one gain moves the poles along a root locus only; a tiny far-left box
    # cannot hold all three.
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -3.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    region = PoleRegion(re_max=-100.0, re_min=-101.0, abs_max=101.0)
    with pytest.raises(RegionError, match=r"best max violation .* Kimura–Davison p\+m-1>=n"):
        place_output_feedback(A, B, C, region)


def test_shape_errors():
    with pytest.raises(DesignError, match="B: expected 3 rows"):
        place_output_feedback(np.eye(3), np.ones((2, 1)), np.ones((1, 3)), DEFAULT_REGION)


def test_8_states_4_inputs_2_outputs_lands_in_the_region():
    # The size of the 12x4x6 benchmark's working triple (speed is measured by `flightsmc bench --design`,
    # not asserted here: the machines are shared).
    A, B, C = _random_triple(8, 4, 2, 200)
    A = A - 2.0 * np.eye(8)
    res = place_output_feedback(A, B, C, DEFAULT_REGION)
    assert DEFAULT_REGION.contains(res.poles, tol=0.0)
    again = place_output_feedback(A, B, C, DEFAULT_REGION)
    np.testing.assert_array_equal(again.K, res.K)  # deterministic


# --------------------------------------------------------------------------------------------
# Appendix C.3: multi-objective state feedback
# --------------------------------------------------------------------------------------------


def test_state_feedback_b1_residual_is_reduced():
    rng = np.random.default_rng(11)
    A, B = rng.normal(size=(4, 4)), rng.normal(size=(4, 2))
    B2 = rng.normal(size=(4, 1))
    B1 = rng.normal(size=(2, 1))
    region = PoleRegion(re_max=-0.5, abs_max=10.0)
    plain = place_state_feedback(A, B, region, B1=B1, B2=B2, beta=0.0)
    multi = place_state_feedback(A, B, region, B1=B1, B2=B2, beta=10.0)
    assert region.contains(multi.poles, tol=0.0)
    assert multi.B1_residual_norm == pytest.approx(np.linalg.norm(B1 - multi.K @ B2))
    assert multi.B1_residual_norm < 0.5 * plain.B1_residual_norm
    assert place_state_feedback(A, B, region).B1_residual_norm is None


def test_state_feedback_b1_without_b2_is_an_error():
    with pytest.raises(DesignError, match="give both"):
        place_state_feedback(np.eye(2), np.eye(2), DEFAULT_REGION, B1=np.ones((2, 1)))


# --------------------------------------------------------------------------------------------
# The shared pieces (issue 16): one shrink rule, one K(W), one kappa_i
# --------------------------------------------------------------------------------------------


def test_shrunk_moves_each_bound_inwards_by_the_margin():
    region = PoleRegion(re_max=-0.5, re_min=-8.0, abs_max=20.0, zeta_min=0.4)
    aim = region.shrunk(0.05)
    assert (aim.re_max, aim.re_min, aim.abs_max) == pytest.approx((-0.55, -7.95, 19.95), abs=1e-15)
    assert aim.zeta_min == pytest.approx(0.41, abs=1e-15)
    # every point of the shrunk region is inside the region, and the boundary of the region is not
    assert region.contains([-0.55, -7.95, complex(-3.0, 1.0)])
    assert not aim.contains([-0.5, -8.0])
    assert PoleRegion(re_max=-1.0).shrunk(0.1) == PoleRegion(re_max=-1.1)  # unset bounds stay unset
    assert PoleRegion(re_max=-1.0, zeta_min=0.995).shrunk(0.1).zeta_min == 0.999


def test_shrunk_relative_scales_each_bound_by_the_fraction():
    region = PoleRegion(re_max=-0.5, re_min=-8.0, abs_max=20.0, zeta_min=0.4)
    aim = region.shrunk(0.01, relative=True)
    assert (aim.re_max, aim.re_min, aim.abs_max, aim.zeta_min) == pytest.approx(
        (-0.505, -7.92, 19.8, 0.404), rel=1e-15)


def test_eigenvector_condition_is_numpy_cond_of_the_unit_eigenvectors():
    from flightsmc.robust import eigenvector_condition

    rng = np.random.default_rng(3)
    for n in (2, 4, 7):
        M = rng.normal(size=(n, n))
        _, W = np.linalg.eig(M)
        assert eigenvector_condition(M) == np.linalg.cond(W / np.linalg.norm(W, axis=0))
    assert eigenvector_condition(np.array([[-3.0]])) == 1.0
    assert eigenvector_condition(np.array([[-1.0, 1.0], [0.0, -1.0]])) > 1e7  # a Jordan block: W (nearly) singular


def test_eigenvalue_conditions_are_one_for_a_normal_matrix_and_capped():
    from flightsmc.robust import eigenvalue_conditions

    Q, _ = np.linalg.qr(np.random.default_rng(4).normal(size=(4, 4)))
    normal = Q @ np.diag([-1.0, -2.0, -3.0, -4.0]) @ Q.T
    assert eigenvalue_conditions(normal) == pytest.approx(np.ones(4), abs=1e-10)
    jordan = np.array([[-1.0, 1.0], [0.0, -1.0]])
    assert np.all(eigenvalue_conditions(jordan, cap=1e3) == 1e3)
    # nu^2 = n sum kappa_i^2 (§4.6.2) on a non-normal matrix
    M = np.array([[-1.0, 5.0, 0.0], [0.0, -2.0, 3.0], [0.0, 0.0, -4.0]])
    assert robustness_measures(M).nu == pytest.approx(math.sqrt(3 * np.sum(eigenvalue_conditions(M) ** 2)), rel=1e-9)


@pytest.mark.parametrize("beyond", ["raises", "inf", "nan"])
def test_levenberg_marquardt_rejects_a_step_it_cannot_evaluate(beyond):
    """A step into a region where the residual overflows (inf, NaN) or its evaluation raises LinAlgError (an
    eigen-decomposition of a non-finite matrix) is a failed step: the damping rises and the iteration goes on from
    the last good point, ending finite and lower, never in a traceback. Minimum of (x - 100)² with the domain
    |x| <= 10: the undamped first step (to 99.9) is outside it."""
    from flightsmc.robust.optimiser import levenberg_marquardt

    def f(x):
        if abs(x[0]) > 10:
            if beyond == "raises":
                raise np.linalg.LinAlgError("Array must not contain infs or NaNs")
            return np.array([math.inf if beyond == "inf" else math.nan]), np.ones((1, 1))
        return np.array([x[0] - 100.0]), np.ones((1, 1))

    x = levenberg_marquardt(f, np.array([0.0]), 60)
    assert np.isfinite(x).all() and 9.0 < x[0] <= 10.0


def test_a_design_does_not_depend_on_the_clock(monkeypatch, uncached_design):
    """The placements are bounded by evaluation counts only: with a clock that jumps 1000 s at every reading (a very
    slow machine) the static and the observer-based designs are the same to the bit."""
    import itertools
    import time

    from reference_systems import thesis_triple

    def designs():
        return [uncached_design(thesis_triple(eid), method, flight_tuning=False)
                for eid, method in (("thesis-4.9.2", "static"), ("thesis-6.7.1", "observer"))]

    before = designs()
    ticks = itertools.count(0.0, 1000.0)
    monkeypatch.setattr(time, "perf_counter", lambda: next(ticks))
    after = designs()
    for a, b in zip(before, after, strict=True):
        assert a.matrices.keys() == b.matrices.keys()
        for name in a.matrices:
            np.testing.assert_array_equal(a.matrices[name], b.matrices[name], err_msg=name)
        assert a.gains == b.gains
