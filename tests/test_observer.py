"""Observer-based dynamic output-feedback SMC for non-minimum-phase plants (thesis Chapter 6).

Published examples §6.7.1 and §6.7.2 (the thesis's printed K, L, S reproduce their stated
properties through this module's helpers), invariants of the construction (Proposition 6.1,
eq. 6.11, 6.15, 6.28, 6.34, Lemma 6.2), closed-loop regulation of nominal and ±10 % perturbed
plants with a 100 Hz sampled controller, bad input, JSON round trip.
"""

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla
from reference_systems import thesis_examples, thesis_triple

from flightsmc.analysis import analyze, invariant_zeros
from flightsmc.errors import DesignError, StructureError
from flightsmc.linear_sim import perturbed_plant, simulate_linear
from flightsmc.smc.laws import Controller
from flightsmc.smc.observer import (
    ObserverOptions,
    design_observer,
    lyapunov_P2,
    observer_canonical_form,
    observer_gain,
    regular_form,
    runtime_law,
    sliding_motion_poles,
)
from flightsmc.smcdesign import SMCDesign
from flightsmc.triple import DesignTriple

EXAMPLES = ["thesis-6.7.1", "thesis-6.7.2"]

#: K printed in thesis §6.7.1 (not in the reference JSON); K̃2 = I there.
K_6_7_1 = [[-5.6867, 0.1873], [1.6894, -0.4318], [0.0, -1.0], [-2.6894, 0.4318]]
#: L printed in thesis §6.7.1 for A22s = diag(-1, -2).
L_6_7_1 = [[-8.3761, 0.8065], [-3.9972, -0.6763], [-4.8497, -0.8133], [-2.6894, -0.1364]]

DT = 0.01  # 100 Hz controller
T_END = 15.0  # s


def square_4x2_triple() -> DesignTriple:
    """A square 4-state, 2-input, 2-output plant with one stable (-2) and one unstable (+1) zero.

    Built in canonical coordinates (the 2x2 zero-dynamics block is diag(-2, 1), B = [0; B2],
    C = [0 I]), then the zero-dynamics states are rotated so the form is not trivially visible.
    Open loop: poles -6.6, -5.1, -0.10, +2.78.
    """
    A0 = np.array([[-2.0, 0.0, 1.0, 3.0], [0.0, 1.0, 3.0, 1.0], [1.0, 3.0, -4.0, 0.3], [3.0, 1.0, 0.2, -4.0]])
    B0 = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.2], [0.1, 1.0]])
    C0 = np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    th = 0.4
    T = np.eye(4)
    T[:2, :2] = [[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]
    return DesignTriple(A=T @ A0 @ T.T, B=T @ B0, C=C0 @ T.T, states=("x1", "x2", "y1", "y2"),
                        inputs=("u1", "u2"), outputs=("y1", "y2"))


@pytest.fixture(scope="module")
def designs():
    """One default design per example (each takes about a second)."""
    out = {eid: design_observer(thesis_triple(eid)) for eid in EXAMPLES}
    out["square"] = design_observer(square_4x2_triple())
    return out


def zoh_run(law, plant: DesignTriple, x0, *, duration=T_END, dt=DT):
    """The law as a 100 Hz sampled controller (:class:`Controller`, zero-order hold) on the plant.

    Returns t, y, u, e_y (= y - C x̃) and σ (= K̃2ᵀ P̃2 e_y, the observer's switching function).
    """
    n, m = plant.n, plant.m
    Md = sla.expm(np.block([[plant.A, plant.B], [np.zeros((m, n + m))]]) * dt)
    Ad, Bd = Md[:n, :n], Md[:n, n:]
    ctl = Controller(law, dt)
    x = np.asarray(x0, float)
    ys, us, eys, sig = [], [], [], []
    for _ in range(int(round(duration / dt)) + 1):
        y = plant.C @ x
        eys.append(law.e_y(y, ctl.xc))
        sig.append(law.sigma(y, ctl.xc))
        u, _ = ctl.step(y)
        ys.append(y)
        us.append(u)
        x = Ad @ x + Bd @ u
    t = np.arange(len(ys)) * dt
    return t, np.array(ys), np.array(us), np.array(eys), np.array(sig)


def chattering(t, u, sigma, delta):
    """(reach time, total variation of u per second after it, max ‖u‖₁ after it).

    Reaching: first sample with ‖σ‖ <= δ (the boundary layer of eq. 2.33 in ν(e_y)).
    """
    inside = np.nonzero(np.linalg.norm(sigma, axis=1) <= delta)[0]
    assert inside.size, "the observer never reached its boundary layer"
    k = inside[0]
    tv = float(np.sum(np.abs(np.diff(u[k:], axis=0)))) / (t[-1] - t[k])
    return float(t[k]), tv, float(np.max(np.sum(np.abs(u[k:]), axis=1)))


# -- §6.7: analysis ---------------------------------------------------------------------------


@pytest.mark.parametrize("example_id, unstable", [("thesis-6.7.1", [1j, -1j]), ("thesis-6.7.2", [1.2])])
def test_analysis_picks_observer_and_reports_unstable_zeros(example_id, unstable, designs):
    """§6.7.1: zeros ±i; §6.7.2: zero 1.2 — the static design is impossible, observer is picked."""
    an = analyze(thesis_triple(example_id))
    assert an.method == "observer"
    assert not an.minimum_phase
    np.testing.assert_allclose(np.sort_complex(an.invariant_zeros), np.sort_complex(unstable), atol=1e-6)
    reported = np.array([complex(*z) for z in designs[example_id].info["unstable_zeros"]])
    np.testing.assert_allclose(np.sort_complex(reported), np.sort_complex(unstable), atol=1e-6)
    assert designs[example_id].method == "observer"


# -- §6.7: structure of the designs -----------------------------------------------------------


@pytest.mark.parametrize("example_id", EXAMPLES + ["square"])
def test_design_invariants(example_id, designs):
    """A4 (CK full rank, (A, K, C) minimum phase), eq. 6.11, 6.15, 6.28, 6.34 and Lemma 6.2."""
    d = designs[example_id]
    t = d.triple
    A, B, C = t.A, t.B, t.C
    n, m, p = t.n, t.m, t.p
    M = d.matrices
    K, L, S, K_s, A22s, P2 = (np.asarray(M[k]) for k in ("K", "L", "S", "K_s", "A22s", "P2"))
    assert K.shape == (n, p) and L.shape == (n, p) and S.shape == (m, n)
    assert A22s.shape == (p, p) and P2.shape == (p, p) and K_s.shape == (m, n - m)
    # A4: CK = I (K̃2 = I as in §6.7) and (A, K, C) minimum phase with zeros = eig(𝒜11) (Prop. 6.1).
    np.testing.assert_allclose(C @ K, np.eye(p), atol=1e-9)
    ocf = observer_canonical_form(A, B, C, K)
    zeros = invariant_zeros(A, K, C)
    assert np.all(zeros.real < -0.1)
    np.testing.assert_allclose(np.sort_complex(zeros), ocf.zeros, atol=1e-6)
    np.testing.assert_allclose(C @ ocf.T_inv, np.hstack([np.zeros((p, n - p)), np.eye(p)]), atol=1e-9)
    # eq. 6.15: A - LC is stable with spectrum eig(𝒜11) ∪ eig(A22s).
    obs = np.sort_complex(np.linalg.eigvals(A - L @ C))
    np.testing.assert_allclose(obs, np.sort_complex(np.concatenate([ocf.zeros, np.linalg.eigvals(A22s)])),
                               atol=1e-6)
    assert np.all(obs.real < 0)
    # eq. 6.11 with Q̃2 = I.
    np.testing.assert_allclose(P2 @ A22s + A22s.T @ P2, -np.eye(p), atol=1e-10)
    assert np.all(np.linalg.eigvalsh(P2) > 0)
    # eq. 6.28 (S2 = I): the compensator's sliding motion on S is eig(A11 - A12 K_s), stable.
    rf = regular_form(A, B)
    np.testing.assert_allclose(S, np.hstack([K_s, np.eye(m)]) @ rf.T_r, atol=1e-12)
    slide = sliding_motion_poles(A, B, S)
    np.testing.assert_allclose(slide, np.sort_complex(np.linalg.eigvals(rf.A11 - rf.A12 @ K_s)), atol=1e-6)
    assert np.all(slide.real < 0)
    # eq. 6.34: the augmented reduced-order closed loop has poles eig(𝒜11) ∪ eig(A11^s).
    np.testing.assert_allclose(d.sliding_poles, np.sort_complex(np.concatenate([ocf.zeros, slide])), atol=1e-6)
    assert len(d.sliding_poles) == 2 * n - p - m
    assert d.info["lemma_6_2"]["holds"] and d.info["lemma_6_2"]["A_c_stable"]
    assert set(d.robustness) == {"Delta2", "DeltaF", "K_W", "MS", "delta", "nu"}
    # The linearised closed loop (boundary layer) is stable and no pole is faster than max_pole.
    cl = np.array([complex(*z) for z in d.info["closed_loop_poles"]])
    assert np.all(cl.real < 0) and np.max(np.abs(cl)) <= d.info["max_pole"] * (1 + 1e-9)
    assert d.info["sampled_ok"]


# -- §6.7.2 / §6.7.1: the thesis's printed matrices --------------------------------------------


def test_thesis_6_7_2_printed_K_L_S_reproduce_checked_facts():
    """§6.7.2: zeros of (A, K, C) = {-5.5}; eig(A - LC) = {-5 (x4), -5.5}; poles on S x = 0 = {-3, -4, -4.5}."""
    t = thesis_triple("thesis-6.7.2")
    th = thesis_examples()["thesis-6.7.2"]["thesis"]
    K, L, S = (np.array(th[k]) for k in ("K", "L", "S"))
    np.testing.assert_allclose(invariant_zeros(t.A, K, t.C), [-5.5], atol=1e-9)
    ocf = observer_canonical_form(t.A, t.B, t.C, K)
    np.testing.assert_allclose(ocf.zeros, [-5.5], atol=1e-9)
    np.testing.assert_allclose(ocf.K2, np.eye(4), atol=1e-12)
    assert np.linalg.norm(ocf.B1, 2) == pytest.approx(1.34, abs=1e-9)  # "‖ℬ1‖ is equal to 1.34"
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(t.A - L @ t.C).real), [-5.5, -5, -5, -5, -5], atol=1e-3)
    # The printed L is eq. 6.15 for A22s = -5 I, P̃2 = 0.1 I (to the 4 printed digits).
    np.testing.assert_allclose(observer_gain(ocf, -5.0 * np.eye(4)), L, atol=1e-3)
    np.testing.assert_allclose(lyapunov_P2(-5.0 * np.eye(4)), 0.1 * np.eye(4), atol=1e-12)
    np.testing.assert_allclose(sliding_motion_poles(t.A, t.B, S), [-4.5, -4.0, -3.0], atol=1e-3)


def test_thesis_6_7_1_printed_design_regulates_nominal_plant():
    """§6.7.1: 𝒜11 poles {-5.5, -4}, P̃2 = diag(0.5, 0.25), printed L; K_s = [[0 0], [7 12]] gives
    S = [[0 0 1 0], [7 12 0 1]] with sliding poles {-3, -4}; outputs settle in about 3 s.

    K_g = 0 here: with the thesis's K and S, ‖(SB)⁻¹SK‖ = 22.5, so the thesis's K_g = 0.5 admits no
    ρ = K_f‖y‖ + K_g‖u‖ + K_γ for the u it produces (eq. 6.6 read literally needs K_g < 0.044).
    max_pole = inf: δ = 1e-3 makes the compensator's own pole ~2.7e4 rad/s (continuous time only).
    """
    t = thesis_triple("thesis-6.7.1")
    ocf = observer_canonical_form(t.A, t.B, t.C, K_6_7_1)
    np.testing.assert_allclose(ocf.zeros, [-5.5, -4.0], atol=1e-3)
    A22s = np.diag([-1.0, -2.0])
    np.testing.assert_allclose(lyapunov_P2(A22s), np.diag([0.5, 0.25]), atol=1e-12)
    np.testing.assert_allclose(observer_gain(ocf, A22s), L_6_7_1, atol=1e-3)
    th = thesis_examples()["thesis-6.7.1"]["thesis"]
    d = design_observer(t, ObserverOptions(K=K_6_7_1, K_s=th["K_s"], A22s_poles=(-1.0, -2.0), alpha=th["alpha"],
                                           K_gamma=th["K_gamma"], delta=th["delta"], K_g=0.0,
                                           max_pole=math.inf))
    np.testing.assert_allclose(d.matrices["S"], [[0, 0, 1, 0], [7, 12, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(d.sliding_poles, [-5.5, -4.0, -4.0, -3.0], atol=1e-3)
    assert d.info["M_norm"] == pytest.approx(22.49, abs=0.01)
    assert d.info["compensator_fastest"] > 1e4
    run = simulate_linear(d.law(), t, [0.0, 1.0, 0.0, 0.0], duration=6.0)
    assert not run.metrics["diverged"]
    y = np.linalg.norm(run.y, axis=1)
    assert np.max(y[run.t >= th["output_settle_s"] + 1.0]) <= 0.02 * np.max(y)


# -- regulation, nominal and perturbed ---------------------------------------------------------


@pytest.mark.parametrize("example_id", EXAMPLES + ["square"])
def test_regulates_nominal_and_perturbed_plants_without_chattering(example_id, designs):
    """Nominal and 20 seeded ±10 % perturbed plants (every entry of A and B), x0 = 1/√n per state,
    100 Hz sampled controller, T = 15 s: ‖y(T)‖ <= 1e-3 max‖y‖ and ‖e_y(T)‖ <= 1e-3 max‖e_y‖; σ reaches
    the boundary layer ‖σ‖ <= δ within 6 s.

    Chattering: after reaching, the total variation of u per second is at most max_pole x max‖u‖₁.
    A response whose modes are no faster than max_pole (30 rad/s) varies at most about that fast;
    switching at the 100 Hz sample rate would give about 2/dt = 200 x the amplitude per second.
    """
    d = designs[example_id]
    t = d.triple
    law = d.law()
    x0 = np.ones(t.n) / math.sqrt(t.n)
    for seed in [None, *range(20)]:
        plant = t if seed is None else perturbed_plant(t, fraction=0.1, seed=seed)
        tt, y, u, ey, sig = zoh_run(law, plant, x0)
        y_n, ey_n = np.linalg.norm(y, axis=1), np.linalg.norm(ey, axis=1)
        assert np.all(np.isfinite(y_n)), f"seed {seed}: diverged"
        assert y_n[-1] <= 1e-3 * np.max(y_n), f"seed {seed}: ‖y(T)‖ = {y_n[-1]:.3g}"
        assert ey_n[-1] <= 1e-3 * np.max(ey_n), f"seed {seed}: ‖e_y(T)‖ = {ey_n[-1]:.3g}"
        t_reach, tv, u_amp = chattering(tt, u, sig, d.gains["delta"])
        assert t_reach <= 6.0, f"seed {seed}: boundary layer reached at {t_reach:.2f} s"
        assert tv <= d.info["max_pole"] * u_amp, f"seed {seed}: TV(u)/s = {tv:.3g} vs amplitude {u_amp:.3g}"


@pytest.mark.parametrize("example_id", EXAMPLES)
def test_continuous_time_run_settles(example_id, designs):
    """The same law in :func:`simulate_linear` (LSODA): y settles to 2 % within 10 s, s = S x̃ stays 0."""
    d = designs[example_id]
    t = d.triple
    run = simulate_linear(d.law(), t, np.ones(t.n) / math.sqrt(t.n), duration=12.0)
    m = run.metrics
    assert not m["diverged"]
    assert m["settling_time_s"] is not None and m["settling_time_s"] <= 10.0
    assert m["y_final_norm"] <= 1e-3 * m["y0_norm"]
    assert m["s_final_norm"] <= 1e-9  # ṡ = -(α/2) s from s(0) = 0 (Lemma 6.1)


def test_thesis_boundary_layer_chatters_at_100_Hz():
    """δ is chosen so the compensator stays integrable at 100 Hz. The thesis's own §6.7.2 design
    (printed K and S, A22s = -5 I, K_γ = 10) with its δ = 1e-4 (compensator pole 1e4 rad/s) never
    enters the boundary layer in the sampled loop and chatters (measured TV(u)/s ≈ 8.5 x max‖u‖₁,
    ‖y(6 s)‖ ≈ 2e-3); the same design with the δ chosen for max_pole = 30 rad/s does not
    (≈ 0.6 x, ‖y(6 s)‖ ≈ 2e-6)."""
    t = thesis_triple("thesis-6.7.2")
    th = thesis_examples()["thesis-6.7.2"]["thesis"]
    K, S = np.array(th["K"]), np.array(th["S"])
    x0 = np.ones(t.n) / math.sqrt(t.n)
    out = {}
    for name, delta, max_pole in [("thesis", 1e-4, math.inf), ("designed", None, 30.0)]:
        d = design_observer(t, ObserverOptions(K=K, K_s=S[:, :3], A22s_poles=(-5.0,), K_gamma=10.0, delta=delta,
                                               max_pole=max_pole))
        tt, y, u, _, sig = zoh_run(d.law(), t, x0, duration=6.0)
        late = tt >= 3.0
        tv = np.sum(np.abs(np.diff(u[late], axis=0))) / 3.0
        amp = np.max(np.sum(np.abs(u[late]), axis=1))
        out[name] = (tv / amp, np.linalg.norm(y[-1]), np.min(np.linalg.norm(sig[late], axis=1)), d)
    ratio, y_end, sig_min, d = out["thesis"]
    assert d.info["compensator_fastest"] > 1e3 and sig_min > d.gains["delta"] and ratio > 5.0
    ratio_d, y_end_d, _, _ = out["designed"]
    assert ratio_d < 1.0 and y_end_d < 1e-2 * y_end


# -- rank(CB) < m (§6.6) -----------------------------------------------------------------------


def test_rank_CB_below_m_is_designed():
    """§6.6: rank(CB) = 1 < m = 2 (u2 acts on an unmeasured state) is allowed; SB stays invertible."""
    A = [[-1.0, 1.0, 0.0, 0.0], [0.0, 0.5, 1.0, 0.0], [0.0, 0.0, -0.5, 1.0], [1.0, 0.0, 0.3, -1.0]]
    B = [[0.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]
    C = [[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    t = DesignTriple(A=A, B=B, C=C)
    an = analyze(t)
    assert an.rank_CB == 1 and an.method == "observer"
    d = design_observer(t, ObserverOptions(max_pole=math.inf))
    assert np.all(d.sliding_poles.real < 0)
    assert abs(np.linalg.det(d.matrices["S"] @ t.B)) > 1e-6
    run = simulate_linear(d.law(), t, np.ones(4) / 2.0, duration=15.0)
    assert not run.metrics["diverged"] and run.metrics["y_final_norm"] <= 1e-3 * max(np.linalg.norm(run.y, axis=1))


# -- bad input ---------------------------------------------------------------------------------


def test_rank_CB_zero_is_refused():
    """§6.6: 'the case where the rank of CB equals zero may not be solved using this method'."""
    A = np.diag([1.0, -1.0, -2.0]) + np.diag([1.0, 1.0], 1)
    t = DesignTriple(A=A, B=[[0.0], [0.0], [1.0]], C=[[1.0, 0.0, 0.0]])
    with pytest.raises(StructureError, match=r"rank\(CB\)=0.*§6\.6"):
        design_observer(t)


def test_unobservable_triple_is_refused():
    """Assumption A3 of §6.2: (A, C) observable."""
    t = DesignTriple(A=np.diag([-1.0, 2.0, -3.0]), B=[[1.0], [1.0], [1.0]], C=[[1.0, 0.0, 1.0]])
    with pytest.raises(StructureError, match=r"\(A, C\) is not observable \(assumption A3"):
        design_observer(t)


def test_uncontrollable_triple_is_refused():
    t = DesignTriple(A=np.diag([-1.0, 2.0, -3.0]), B=[[1.0], [0.0], [1.0]], C=[[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
    with pytest.raises(StructureError, match=r"\(A, B\) is not controllable \(assumption A3"):
        design_observer(t)


def test_given_K_must_satisfy_assumption_A4():
    t = thesis_triple("thesis-6.7.2")
    with pytest.raises(StructureError, match=r"not minimum phase \(assumption A4"):
        design_observer(t, ObserverOptions(K=np.linalg.pinv(t.C)))  # Λ = 0: the zero 1.2 stays (Prop. 6.1)
    K = np.linalg.pinv(t.C)
    K[:, 3] = 0.0
    with pytest.raises(StructureError, match=r"rank\(CK\)=3 < p=4"):
        design_observer(t, ObserverOptions(K=K))


def test_lemma_6_2_violation_fails_loudly():
    """A K_s that leaves A11 - A12 K_s unstable makes A_c of eq. 6.34 non-Hurwitz."""
    t = thesis_triple("thesis-6.7.1")
    with pytest.raises(DesignError, match=r"Lemma 6\.2 is violated: A_c of eq\. 6\.34 is not Hurwitz"):
        design_observer(t, ObserverOptions(K_s=np.zeros((2, 2))))
    with pytest.raises(DesignError, match=r"Lemma 6\.2 is violated: .*K_f=100 exceeds"):
        design_observer(t, ObserverOptions(K_f=100.0, region=None))


def test_options_and_runtime_shapes_are_checked(designs):
    with pytest.raises(DesignError, match="alpha must be > 0"):
        ObserverOptions(alpha=0.0)
    with pytest.raises(DesignError, match="A22s_poles must be negative"):
        ObserverOptions(A22s_poles=(1.0,))
    d = designs["thesis-6.7.2"]
    bad = dict(d.matrices, L=np.zeros((4, 4)))
    with pytest.raises(DesignError, match=r"matrices\.L must be 5x4 for this plant, got 4x4"):
        runtime_law(d.triple, bad, d.gains)
    missing = {k: v for k, v in d.matrices.items() if k != "P2"}
    with pytest.raises(DesignError, match=r"matrices\.P2 is missing"):
        runtime_law(d.triple, missing, d.gains)


# -- JSON --------------------------------------------------------------------------------------


def test_json_round_trip_gives_the_same_control(designs):
    d = designs["thesis-6.7.2"]
    data = json.loads(json.dumps(d.to_dict()))
    assert data["method"] == "observer"
    assert {"K", "L", "A22s", "P2", "S", "K_s"} <= set(data["matrices"])
    assert {"alpha", "delta", "K_f", "K_g", "K_gamma"} <= set(data["gains"])
    back = SMCDesign.from_dict(data)
    a, b = d.law(), back.law()
    rng = np.random.default_rng(3)
    for _ in range(5):
        y, xc = rng.normal(size=d.triple.p), rng.normal(size=d.triple.n)
        np.testing.assert_allclose(b.u(y, xc), a.u(y, xc), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.xc_dot(y, xc), a.xc_dot(y, xc), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.sliding_poles, d.sliding_poles, atol=1e-12)


@pytest.mark.parametrize("example", ["thesis-6.7.1", "thesis-6.7.2"])
def test_compensator_stability_is_reported_and_warned(example):
    # Issue 12: the observer-form compensator's own poles are reported; an unstable one comes with a warning.
    from reference_systems import thesis_triple

    from flightsmc.methods import design

    d = design(thesis_triple(example), "observer")
    poles = np.array([complex(*z) for z in d.info["compensator_poles"]])
    assert d.info["compensator_stable"] == bool(np.all(poles.real < 0))
    warned = any("compensator's own dynamics are unstable" in w for w in d.info.get("warnings", []))
    assert warned == (not d.info["compensator_stable"])
