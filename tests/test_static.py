"""Static output-feedback SMC of thesis Chapter 4: invariants, thesis §4.9.2, robustness, errors."""

import numpy as np
import pytest
from reference_systems import random_triple, thesis_examples, thesis_triple

from flightsmc.analysis import analyze
from flightsmc.errors import FlightSmcError, RegionError, StructureError, TripleError
from flightsmc.linear_sim import perturbed_plant, simulate_linear
from flightsmc.robust import PoleRegion, robustness_measures
from flightsmc.smc.static import StaticOptions, closed_loop_matrix, design_static, reachability_matrix
from flightsmc.triple import DesignTriple

X0_492 = [1.0, 0.05, 0.01, 0.2]  # the initial state of thesis §4.9.2


@pytest.fixture(scope="module")
def design_492():
    return design_static(thesis_triple("thesis-4.9.2"))


def _equivalent_poles(t, F):
    """Eigenvalues of the equivalent dynamics (I - B(FCB)^-1 FC) A of eq. 4.21: m zeros + sliding poles."""
    P = np.eye(t.n) - t.B @ np.linalg.solve(F @ t.C @ t.B, F @ t.C)
    return np.linalg.eigvals(P @ t.A)


def test_492_sliding_poles_are_the_zero_and_the_designed_ones(design_492):
    """§4.9.2: the zero at -1 is a sliding pole; the designed one lies in the default region."""
    d, t = design_492, thesis_triple("thesis-4.9.2")
    poles = np.sort_complex(d.sliding_poles)
    assert poles.size == t.n - t.m
    assert np.min(np.abs(poles - (-1.0))) < 1e-8
    designed = poles[np.argmax(np.abs(poles - (-1.0)))]
    assert PoleRegion(re_max=-0.5, abs_max=20.0).contains([designed])
    # Independent check through the equivalent-control dynamics of eq. 4.21.
    eq = np.sort_complex(_equivalent_poles(t, d.matrices["F"]))
    nonzero = eq[np.abs(eq) > 1e-8]
    np.testing.assert_allclose(np.sort_complex(nonzero), poles, atol=1e-7)
    assert np.sum(np.abs(eq) <= 1e-8) == t.m


def test_492_closed_loop_hurwitz_and_fastest_pole_bounded(design_492):
    d, t = design_492, thesis_triple("thesis-4.9.2")
    Acl = closed_loop_matrix(t.A, t.B, t.C, d.matrices["F"], d.matrices["G_l"])
    poles = np.linalg.eigvals(Acl)
    assert np.all(poles.real < 0)
    assert np.max(np.abs(poles)) <= StaticOptions().max_pole + 1e-9
    # G_l = FCAN + (alpha/2) F (eq. 4.76) as stored.
    F, N = d.matrices["F"], d.matrices["N"]
    np.testing.assert_allclose(d.matrices["G_l"], F @ t.C @ t.A @ N + 0.5 * d.gains["alpha"] * F, atol=1e-12)
    # The reported lambda_max(L(N)) is the symmetric part's largest eigenvalue, and N lowered it.
    L = reachability_matrix(F, t.C, t.A, N, d.gains["alpha"])
    lam = np.linalg.eigvalsh(0.5 * (L + L.T))[-1]
    assert lam == pytest.approx(d.info["lambda_max_L"], abs=1e-10)
    L0 = reachability_matrix(F, t.C, t.A, np.zeros_like(N), 0.0)
    assert lam < 0.1 * np.linalg.eigvalsh(0.5 * (L0 + L0.T))[-1]


def test_492_beats_the_thesis_robustness(design_492):
    """Table 4.2: the thesis's A11^s has K(W) = 1.9303 and nu = 2.4483 for ||K|| = 3.0028."""
    thesis = thesis_examples()["thesis-4.9.2"]["thesis"]
    K_thesis = np.array(thesis["K"])
    rob = design_492.robustness
    assert rob["K_W"] < 1.9303 / 1.5
    assert rob["nu"] < 2.4483
    # nu >= n for unit-norm eigenvectors (sqrt(n) * ||Q^-1||_F >= n); 2 is the optimum for n - m = 2.
    assert rob["nu"] >= 2.0 - 1e-9
    assert np.linalg.norm(design_492.matrices["K"]) <= 2.0 * np.linalg.norm(K_thesis)


def test_492_regulates_nominal_and_perturbed_plants(design_492):
    """§4.9.2 Step 6: from x0 the loop reaches the boundary layer and y -> 0, nominal and ±20 %."""
    t = thesis_triple("thesis-4.9.2")
    law = design_492.law()
    plants = [t] + [perturbed_plant(t, fraction=0.2, seed=k, matched_only=k % 2 == 1) for k in range(20)]
    for plant in plants:
        run = simulate_linear(law, plant, X0_492, duration=25.0, n_samples=1001)
        m = run.metrics
        assert not m["diverged"]
        assert m["reach_time_s"] is not None and m["reach_time_s"] < 10.0
        assert m["y_final_norm"] < 1e-3 * m["y0_norm"]


def test_region_is_respected_and_thesis_like_region():
    t = thesis_triple("thesis-4.9.2")
    region = PoleRegion(re_max=-3.0, abs_max=3.5)
    d = design_static(t, StaticOptions(region=region))
    designed = [p for p in d.sliding_poles if abs(p + 1.0) > 1e-6]
    assert region.contains(designed)


@pytest.mark.parametrize("seed", range(6))
def test_random_non_square_triples(seed):
    """Invariant on random triples with rank(CB) = m that pass Kimura-Davison: Hurwitz loop and
    sliding poles = invariant zeros U poles inside the region."""
    t = random_triple(6, 2, 5, seed=seed)
    an = analyze(t)
    if an.method != "static":
        pytest.skip(f"random triple {seed} is not a static case: {an.reason}")
    region = PoleRegion(re_max=-1.0, abs_max=15.0)
    d = design_static(t, StaticOptions(region=region))
    zeros = an.invariant_zeros
    rest = list(d.sliding_poles)
    for z in zeros:
        i = int(np.argmin(np.abs(np.array(rest) - z)))
        assert abs(rest[i] - z) < 1e-6
        rest.pop(i)
    assert region.contains(rest, tol=1e-6)
    Acl = closed_loop_matrix(t.A, t.B, t.C, d.matrices["F"], d.matrices["G_l"])
    assert np.all(np.linalg.eigvals(Acl).real < 0)


def test_square_plant_sliding_poles_are_the_zeros():
    """§4.5: for p = m the sliding poles are the invariant zeros, whatever F."""
    t = random_triple(4, 2, 2, seed=3)
    an = analyze(t)
    assert an.method == "static", an.reason
    d = design_static(t)
    np.testing.assert_allclose(np.sort_complex(d.sliding_poles), np.sort_complex(an.invariant_zeros), atol=1e-7)


def test_robustness_is_that_of_the_sliding_matrix(design_492):
    from flightsmc.canonical import canonical_form

    t = thesis_triple("thesis-4.9.2")
    cf = canonical_form(t.A, t.B, t.C)
    meas = robustness_measures(cf.sliding_matrix(design_492.matrices["K"]))
    assert meas.K_W == pytest.approx(design_492.robustness["K_W"], rel=1e-9)


# -- bad input ---------------------------------------------------------------------------------
def test_uncontrollable_is_refused():
    t = DesignTriple([[-1, 0, 0], [0, -2, 0], [0, 0, 1]], [[1, 0], [0, 1], [0, 0]],
                     [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(StructureError, match=r"not controllable.*add inputs"):
        design_static(t)


def test_rank_CB_deficient_is_refused():
    t = DesignTriple([[0, 1, 0], [0, 0, 1], [-1, -2, -3]], [[0, 0], [1, 0], [0, 1]],
                     [[1, 0, 0], [0, 1, 0]])
    with pytest.raises(StructureError, match=r"rank\(CB\)=1 < m=2.*observer"):
        design_static(t)


def test_unstable_zeros_are_refused_for_static():
    with pytest.raises(StructureError, match=r"invariant zero\(s\) 1\.2.*method='observer'"):
        design_static(thesis_triple("thesis-6.7.2"))


def test_kimura_davison_failure_points_to_compensator():
    with pytest.raises(StructureError, match=r"Kimura-Davison fails.*compensator"):
        design_static(thesis_triple("thesis-5.5.1"))


def test_nan_and_wrong_shapes():
    with pytest.raises(TripleError, match="A: expected finite numbers"):
        DesignTriple([[np.nan, 0], [0, 1]], [[1], [0]], [[1, 0]])
    with pytest.raises(TripleError, match="B: expected shape 2x"):
        DesignTriple([[0, 1], [0, 1]], [[1, 0, 0]], [[1, 0]])


@pytest.mark.parametrize("fields", [{"re_max": -2.0, "re_min": -1.0}, {"re_max": -5.0, "abs_max": 1.0}])
def test_empty_region_is_refused(fields):
    with pytest.raises(RegionError) as info:
        design_static(thesis_triple("thesis-4.9.2"), StaticOptions(region=PoleRegion(**fields)))
    assert isinstance(info.value, FlightSmcError)


def test_K_g_limit_is_checked():
    with pytest.raises(FlightSmcError, match=r"K_g=.* violates the limit K_g < 1/k"):
        design_static(thesis_triple("thesis-4.9.2"), StaticOptions(K_g=10.0))


def test_design_json_round_trip(design_492, tmp_path):
    from flightsmc.smcdesign import load_design

    path = design_492.save(tmp_path / "d.json")
    back = load_design(path)
    y = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(back.law().u(y), design_492.law().u(y), rtol=1e-12)
    np.testing.assert_allclose(back.sliding_poles, design_492.sliding_poles)


def test_reaching_condition_is_unattainable_on_492_for_any_N():
    # Eq. 4.81 asks λmax(L(N)) ≤ 0. For x in ker C, L(N)x = (FC)ᵀFCAx whatever N is, so unless FCA
    # vanishes on ker C some direction makes the quadratic form positive (reaching_obstruction).
    # In §4.9.2 it does not vanish for the thesis-like surface: the thesis's printed N (Step 5,
    # "chosen to satisfy (4.81)") and every other N leave λmax > 0 — the definition wins.
    from flightsmc.smc.static import reaching_obstruction

    t = thesis_triple("thesis-4.9.2")
    d = design_static(t, StaticOptions(region=PoleRegion(re_max=-3.0, abs_max=3.5)))
    F = d.matrices["F"]
    obstruction = reaching_obstruction(F, t.C, t.A)
    assert obstruction > 0.1
    assert d.info["L_obstruction"] == pytest.approx(obstruction)
    N_thesis = np.array([[0.1, 0, 0], [0.4848, 0.2018, 13.3649], [18.6242, 6.3225, 5.6101],
                         [6.6810, 2.1858, 15.2017]])
    rng = np.random.default_rng(0)
    for N in [N_thesis, d.matrices["N"]] + [10.0 ** rng.uniform(-1, 2) * rng.standard_normal((4, 3))
                                           for _ in range(200)]:
        L = reachability_matrix(F, t.C, t.A, N, 0.0)
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] > 0


def test_reaching_condition_is_met_when_the_outputs_span_the_state():
    from flightsmc.smc.static import reaching_obstruction

    t = random_triple(4, 2, 4, seed=1)
    d = design_static(t)
    assert reaching_obstruction(d.matrices["F"], t.C, t.A) == 0.0
    L = reachability_matrix(d.matrices["F"], t.C, t.A, d.matrices["N"], d.gains["alpha"])
    assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-9 * np.linalg.norm(L)
