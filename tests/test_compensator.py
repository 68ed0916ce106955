"""Dynamic-compensator sliding-mode design (thesis Chapter 5).

Published example: thesis §5.5.1 (Kimura–Davison fails on the working triple, one stable zero at
-0.08). The thesis reports augmented reduced poles -0.4443 ± 1.8304j, -2, H = -7.1134 and a
sliding mode within about 4 s with K_g = 0.001, K_a = 3, α = 15, δ = 1e-5; those figures come
from its own region and optimiser and are for comparison only, not targets. Every example of
``tests/data`` whose expected method is ``compensator`` runs the same checks.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from reference_systems import random_triple, thesis_examples, thesis_triple

from flightsmc.analysis import analyze
from flightsmc.errors import DesignError, StructureError
from flightsmc.linear_sim import perturbed_plant, simulate_linear
from flightsmc.robust import DEFAULT_REGION, PoleRegion
from flightsmc.smc.compensator import (
    CompensatorOptions,
    augmented_plant,
    design_compensator,
    minimal_order,
    runtime_law,
)
from flightsmc.smc.static import StaticOptions, design_static
from flightsmc.smcdesign import SMCDesign
from flightsmc.triple import DesignTriple

COMPENSATOR_EXAMPLES = sorted(k for k, e in thesis_examples().items() if e["expect"].get("method") == "compensator")

#: Sliding-pole regions per example. §5.5.1: the working triple Ã11 has open-loop poles ±5 rad/s,
#: and with ±20 % independent perturbations of every entry of A and B (unmatched ones included)
#: sliding poles much slower than that are not robust: re_max = -3 keeps all 200 seeds checked
#: during development stable. Other examples use the default region.
REGIONS = {"thesis-5.5.1": PoleRegion(re_max=-3.0, abs_max=20.0)}

#: The thesis's simulation gains (§5.5.1). The thesis designs and simulates in continuous time, and so do
#: these tests (controller_hz=None: no sampled constraint): with δ = 1e-5 the boundary-layer gain
#: ρ(0)/δ of eq. 2.33 is some 1e5 to 1e6, which no realistic controller rate holds
#: (test_thesis_gains_do_not_fly_at_60_hz).
THESIS_GAINS = {"alpha": 15.0, "K_g": 1e-3, "K_a": 3.0, "delta": 1e-5, "controller_hz": None}

#: 20 s: reaching takes well under 1 s with these gains (the thesis reports about 4 s) and the
#: slowest observable sliding pole decays at least as fast as exp(-3 t) for §5.5.1 (exp(-0.5 t)
#: for the default region), so ‖y‖ falls far below 1e-2 ‖y0‖ with a wide margin; the unobservable
#: invariant zero at -0.08 of §5.5.1 does not appear in y.
DURATION_S = 20.0


@pytest.fixture(scope="module", params=COMPENSATOR_EXAMPLES)
def example(request):
    key = request.param
    triple = thesis_triple(key)
    options = CompensatorOptions(region=REGIONS.get(key, DEFAULT_REGION), **THESIS_GAINS)
    return key, triple, design_compensator(triple, options)


def _augmented_sliding_poles(plant: DesignTriple, M) -> np.ndarray:
    """Nonzero eigenvalues of the equivalent-control closed loop [I - B̃(F̃C̃B̃)⁻¹F̃C̃]Ã (eq. 4.21 on 5.4)."""
    At, Bt, Ct = augmented_plant(plant.A, plant.B, plant.C, M["H"], M["D"])
    Ft = np.hstack([M["F_c"], M["F"]])
    P = np.eye(At.shape[0]) - Bt @ np.linalg.solve(Ft @ Ct @ Bt, Ft @ Ct)
    ev = np.linalg.eigvals(P @ At)
    return np.sort_complex(ev[np.argsort(np.abs(ev))][plant.m:])


def test_minimal_order_formula():
    # p + m' + r + q - 1 >= n (augmented working triple of eq. 5.13); §5.5.1: n=5, p=3, m'=1, r=1.
    assert minimal_order(5, 3, 1, 1) == 1
    assert minimal_order(6, 3, 2, 0) == 2
    assert minimal_order(4, 3, 2, 0) == 0


def test_analysis_says_kimura_davison_fails(example):
    key, triple, design = example
    an = analyze(triple)
    assert an.kimura_davison is False
    assert an.method == "compensator"
    expected_q = thesis_examples()[key]["expect"].get("compensator_order_min")
    q = design.info["order"]
    assert q == minimal_order(an.n, an.p, an.m_prime, an.r)
    if expected_q is not None:
        assert q == expected_q  # §5.5.1: "a compensator of minimum first order is necessary"
    assert design.method == "compensator"
    M, n, m, p = design.matrices, triple.n, triple.m, triple.p
    assert M["H"].shape == (q, q) and M["D"].shape == (q, p)
    assert M["F"].shape == (m, p) and M["F_c"].shape == (m, q)
    assert M["G_l"].shape == (m, q + p) and M["N"].shape == (q + n, q + p)
    assert design.info["lemma_5_1"] == {"controllable_A1_B1": True, "observable_A1_C1": True}
    assert design.info["kimura_davison_augmented"]["holds"]


def test_augmented_reduced_closed_loop_stable(example):
    key, triple, design = example
    poles = design.sliding_poles
    assert poles.size == triple.n - triple.m + design.info["order"]
    assert np.all(poles.real < 0)
    # The invariant zeros stay in the sliding motion (§5.3.1).
    for z in analyze(triple).invariant_zeros:
        assert np.min(np.abs(poles - z)) < 1e-6
    # The poles placed on the augmented working triple are inside the region.
    working = np.array([complex(*z) for z in design.info["working_poles"]])
    assert REGIONS.get(key, DEFAULT_REGION).contains(working, tol=1e-6)
    # Independent check in the original coordinates: the equivalent-control dynamics of the
    # augmented plant (5.4) on s = F_c x_c + F y = 0 have exactly these poles.
    np.testing.assert_allclose(_augmented_sliding_poles(triple, design.matrices), poles, atol=1e-6)
    cl = np.array([complex(*z) for z in design.info["closed_loop_poles"]])
    assert cl.size == triple.n + design.info["order"] and np.all(cl.real < 0)
    assert np.isfinite(design.robustness["K_W"]) and design.robustness["K_W"] >= 1.0


def test_nominal_and_perturbed_loops_reach_and_regulate(example):
    _, triple, design = example
    law = design.law()
    x0 = np.ones(triple.n) / np.sqrt(triple.n)
    plants = [("nominal", triple)] + [(f"seed {k}", perturbed_plant(triple, fraction=0.2, seed=k))
                                      for k in range(20)]
    for label, plant in plants:
        mt = simulate_linear(law, plant, x0, duration=DURATION_S).metrics
        assert not mt["diverged"], label
        assert mt["reach_time_s"] is not None, label
        assert mt["y_final_norm"] < 1e-2 * mt["y0_norm"], (label, mt)


def test_order_too_small_says_which_condition_fails():
    triple = thesis_triple("thesis-5.5.1")
    with pytest.raises(StructureError, match=r"q=0 is too small: Kimura-Davison still fails.*"
                                             r"p \+ m' \+ r \+ q - 1 = 4 < n = 5.*smallest order.*q=1"):
        design_compensator(triple, CompensatorOptions(order=0))


def test_static_feasible_plant_accepts_order_one():
    triple = random_triple(5, 2, 4, seed=0)
    an = analyze(triple)
    assert an.method == "static"
    static = design_static(triple, StaticOptions(region=DEFAULT_REGION))
    comp = design_compensator(triple, CompensatorOptions(order=1))
    assert comp.info["order"] == 1 and comp.matrices["H"].shape == (1, 1)
    assert np.all(comp.sliding_poles.real < 0)
    # Thesis §5.5.2: the extra freedom should not cost normality (K(W) of the sliding matrix).
    print(f"K_W static {static.robustness['K_W']:.4g}, compensator {comp.robustness['K_W']:.4g}")
    assert comp.robustness["K_W"] <= 1.2 * static.robustness["K_W"]
    with pytest.raises(DesignError, match="static design"):
        design_compensator(triple, CompensatorOptions(order=0))


def test_json_round_trip_gives_the_same_law(example):
    _, triple, design = example
    back = SMCDesign.from_dict(json.loads(json.dumps(design.to_dict())))
    assert back.method == "compensator"
    a, b = design.law(), back.law()
    rng = np.random.default_rng(1)
    y, xc = rng.normal(size=triple.p), rng.normal(size=a.n_xc)
    assert a.n_xc == b.n_xc == design.info["order"]
    np.testing.assert_allclose(b.u(y, xc), a.u(y, xc), rtol=1e-12)
    np.testing.assert_allclose(b.s(y, xc), a.s(y, xc), rtol=1e-12)
    np.testing.assert_allclose(b.xc_dot(y, xc), a.xc_dot(y, xc), rtol=1e-12)
    # s = F_c x_c + F y and ẋ_c = H x_c + D y (eq. 5.6, 5.2).
    M = design.matrices
    np.testing.assert_allclose(a.s(y, xc), M["F_c"] @ xc + M["F"] @ y)
    np.testing.assert_allclose(a.xc_dot(y, xc), M["H"] @ xc + M["D"] @ y)


def test_runtime_law_rejects_wrong_shapes(example):
    _, triple, design = example
    bad = dict(design.matrices)
    bad["G_l"] = np.zeros((triple.m, triple.p))
    with pytest.raises(DesignError, match=r"matrices.G_l must be 2x4"):
        runtime_law(triple, bad, design.gains)
    missing = {k: v for k, v in design.matrices.items() if k != "F_c"}
    with pytest.raises(DesignError, match="F_c"):
        runtime_law(triple, missing, design.gains)


def test_structure_errors():
    # Unstable zero (thesis §6.7.2): a compensator cannot move it.
    with pytest.raises(StructureError, match="observer"):
        design_compensator(thesis_triple("thesis-6.7.2"))
    # rank(CB) < m.
    A = np.diag([-1.0, -2.0, -3.0, -4.0])
    B = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    C = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    with pytest.raises(StructureError, match=r"rank\(CB\)=1 < m=2.*observer"):
        design_compensator(DesignTriple(A=A + np.diag(np.ones(3), 1), B=B, C=C))
    # Square plant: §5.3.2.
    with pytest.raises(StructureError, match="square"):
        design_compensator(random_triple(4, 2, 2, seed=3))


def test_options_are_checked():
    with pytest.raises(DesignError, match="order"):
        CompensatorOptions(order=-1)
    with pytest.raises(DesignError, match="delta"):
        CompensatorOptions(delta=0.0)
    with pytest.raises(TypeError):
        CompensatorOptions(oder=1)  # type: ignore[call-arg]


def test_D2_moves_only_the_compensator_poles():
    # §5.3.1: D2 has no role in the sliding motion; the observer-gain choice puts eig(H) where asked.
    triple = thesis_triple("thesis-5.5.1")
    region = REGIONS["thesis-5.5.1"]
    base = design_compensator(triple, CompensatorOptions(region=region))
    h1 = np.linalg.eigvals(np.atleast_2d(base.info["H1_tilde"]))
    fast = PoleRegion(re_max=float(np.min(h1.real)) - 2.0, abs_max=25.0)
    moved = design_compensator(triple, CompensatorOptions(region=region, compensator_region=fast))
    assert "observer gain" in moved.info["D2_choice"]
    assert fast.contains(np.linalg.eigvals(moved.matrices["H"]), tol=1e-6)
    np.testing.assert_allclose(moved.sliding_poles, base.sliding_poles, atol=1e-8)
    np.testing.assert_allclose(_augmented_sliding_poles(triple, moved.matrices), base.sliding_poles, atol=1e-6)
