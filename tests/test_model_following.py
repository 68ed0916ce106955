"""Model-following SMC with a loop-shaping ideal model (thesis Ch. 7) on the JSBSim ah1s."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from flightsmc.analysis import invariant_zeros
from flightsmc.errors import DesignError
from flightsmc.smc.model_following import (
    ModelFollowingOptions,
    decoupling_figures,
    design_model_following,
    ideal_model_of,
    input_transformation,
)
from flightsmc.smcdesign import SMCDesign

_SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "ah1s_model_following.py"


def _scenario():
    spec = importlib.util.spec_from_file_location("ah1s_model_following", _SCENARIO)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_input_transformation_compresses_a_rank_deficient_CsBs():
    # C_s B_s of rank 1 with m = 2: T_s orthogonal, C_s B_s T_s = [C_s B_st, 0] (eq. 7.19).
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    B = np.array([[1.0, 2.0], [1.0, 2.0], [0.0, 1.0]])
    T_s, r = input_transformation(C, B)
    assert r == 1
    assert np.allclose(T_s.T @ T_s, np.eye(2))
    assert np.allclose((C @ B @ T_s)[:, 1:], 0.0, atol=1e-12)
    T_s, r = input_transformation(np.eye(2), np.eye(2))
    assert r == 2 and np.array_equal(T_s, np.eye(2))


def test_decoupling_figures():
    t = np.linspace(0, 10, 101)
    y = np.zeros((101, 2))
    y[:, 0] = 2.0 * (t >= 1)
    y[:, 1] = 0.1 * np.sin(t)
    fig = decoupling_figures(t, y, y, ("a", "b"), "a", {"a": 2.0, "b": 1.0})
    assert fig["steady_state_error_fraction"] == pytest.approx(0.0)
    assert fig["cross_coupling_fraction"] == pytest.approx(0.1, rel=1e-2)


@pytest.fixture(scope="module")
def hover():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim

    tp = trim("ah1s", "vt_fps=0,alt_ft=500")
    triple = linearise(tp, "full")
    des = design_model_following(triple, _scenario().OPTIONS)
    return triple, des, tp


@pytest.mark.jsbsim
def test_hover_design_structure(hover):
    triple, des, _ = hover
    # Thesis §7.4: the W1 corners are invariant zeros of the shaped plant, hence sliding poles.
    for a in (5.0, 4.95, 4.88, 4.98):
        assert np.min(np.abs(des.sliding_poles - (-a))) < 1e-6
    # The hover u-zero (+0.008 rad/s) is reported, not hidden.
    assert any(z[0] > 0 for z in des.info["slow_unstable_zeros"])
    assert any("right half plane" in w for w in des.info["warnings"])
    assert 1.0 <= des.gains["gamma_min"] < 4.0
    # The ideal model in plant-input coordinates: A_m = A_aug + B_aug L_x (IdealModel's contract) on
    # the loop's states, followed by the holding prefilter's states.
    im = ideal_model_of(des)
    n = des.triple.n
    assert n == triple.n + triple.m
    assert np.allclose(des.triple.A + des.triple.B @ im.L_x[:, :n], im.A_m[:n, :n], atol=1e-9)
    assert np.allclose(im.A_m[n:, :n], 0.0)
    assert im.tracked == ("hdot", "theta", "phi", "psidot")
    # The prefilter carries the slow zeros of the plant's four controlled channels, computed here
    # from the plant itself (the W1 zeros at -a_i are fast and stay out).
    idx = triple.index("outputs", list(im.tracked))
    plant_zeros = invariant_zeros(triple.A, triple.B, triple.C[idx])
    slow = np.sort_complex(plant_zeros[np.abs(plant_zeros) < 0.05])
    held = np.sort_complex(np.linalg.eigvals(np.asarray(des.matrices["Z_r"])))
    # Then the command lag: one 1/(τ s + 1) per demand, the last m states.
    assert im.A_m.shape[0] == n + held.size + triple.m
    tau = des.gains["command_lag_s"]
    assert np.allclose(np.diag(im.A_m[-triple.m:, -triple.m:]), -1.0 / tau)
    assert held.size == slow.size == 2
    assert np.allclose(held, slow, rtol=1e-6, atol=1e-9)


@pytest.mark.jsbsim
def test_hover_reaching_condition_has_no_N_and_no_F(hover):
    # §7.5 reports λmax(L(N)) = 3e-19. On the shaped error triple, the W1 states lie in ker C_s
    # and drive the outputs (C_s B_s has rank 4), so C_s A_s has rank 4 > p - m = 2 on ker C_s:
    # no surface F (m = 4 rows) can annihilate it, hence no N gives L(N) ≤ 0 (see
    # static.reaching_obstruction). The design reports λmax > 0 with the obstruction.
    import scipy.linalg as sla

    from flightsmc.smc.static import reachability_matrix

    _, des, _ = hover
    M = des.matrices
    F, C, A = (np.asarray(M[k]) for k in ("F", "C_s", "A_s"))
    V = sla.null_space(C)
    assert np.linalg.matrix_rank(C @ A @ V, tol=1e-9 * np.linalg.norm(C @ A)) == 4 > C.shape[0] - F.shape[0]
    assert des.info["L_obstruction"] > 1e-3  # relative to ‖F C_s A_s‖; round-off is 1e-15
    assert des.info["lambda_max_L"] > 0
    rng = np.random.default_rng(1)
    for _ in range(50):
        N = 10.0 ** rng.uniform(-2, 2) * rng.standard_normal(np.asarray(M["N"]).shape)
        L = reachability_matrix(F, C, A, N, des.gains["alpha"])
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] > 0


@pytest.mark.jsbsim
def test_design_json_round_trip(hover):
    _, des, _ = hover
    back = SMCDesign.from_dict(json.loads(json.dumps(des.to_dict())))
    assert back.method == "model_following"
    law0, law1 = des.law(), back.law()
    assert law1.n_xc == 4
    rng = np.random.default_rng(0)
    y, xc = 0.01 * rng.standard_normal(6), 0.01 * rng.standard_normal(4)
    assert np.allclose(law0.u(y, xc), law1.u(y, xc))
    assert np.allclose(ideal_model_of(back).L_r, ideal_model_of(des).L_r)
    assert np.allclose(ideal_model_of(back).A_m, ideal_model_of(des).A_m)
    assert np.allclose(ideal_model_of(back).reference_input, ideal_model_of(des).reference_input)


@pytest.mark.jsbsim
def test_bad_weights_are_refused(hover):
    triple, _, _ = hover
    with pytest.raises(DesignError, match=r"W2: expected 6 values"):
        design_model_following(triple, ModelFollowingOptions(w2=(1, 1, 1, 1)))
    with pytest.raises(DesignError, match=r"repeated"):
        design_model_following(triple, ModelFollowingOptions(a=(5.0, 5.0, 4.88, 4.98)))


@pytest.mark.jsbsim
@pytest.mark.parametrize("demand", ["hdot", "theta", "phi", "psidot"])
def test_hover_step_tracked_and_decoupled(hover, demand):
    # Issue acceptance at hover over the scenario's 30 s: steady-state error < 5 % of the step,
    # cross-coupling < 20 %, no actuator position limit.
    _, des, tp = hover
    sc = _scenario()
    run = sc.fly_demand(des, tp, demand, duration_s=30.0)
    row = sc.run_row(run, demand, Path("unused.rrd"))
    assert row["stable"], row["end_reason"]
    assert row["steady_state_error_fraction"] < 0.05
    assert row["model_steady_state_error_fraction"] < 0.01
    assert row["cross_coupling_fraction"] < 0.20
    assert not row["position_limit_hit"]
    assert row["saturation_fraction"] == 0.0  # neither position nor rate limits


@pytest.mark.jsbsim
def test_hover_pitch_hold_accelerates_the_aircraft_as_physics_requires(hover):
    # A pitch attitude held at hover tilts the thrust: the aircraft accelerates backwards at about
    # g sin(theta) less drag (the drift the holding prefilter lets the u-zero dynamics make).
    _, des, tp = hover
    sc = _scenario()
    run = sc.fly_demand(des, tp, "theta", duration_s=30.0)
    x = run.position_ft[:, 0]
    k, k1 = np.searchsorted(run.t, 29.0), np.searchsorted(run.t, 30.0) - 1
    speed = (x[k1] - x[k]) / (run.t[k1] - run.t[k])
    expected = -32.174 * np.sin(sc.STEPS["theta"]) * (0.5 * (run.t[k1] + run.t[k]) - sc.STEP_AT_S)
    assert 0.6 < speed / expected < 1.05


@pytest.mark.jsbsim
def test_without_the_holding_prefilter_the_u_zero_defeats_a_pitch_hold(hover):
    # The constant (quasi-steady) prefilter: the ideal model itself lets the pitch step decay, the
    # interpolation limit of a stable LTI loop with the +0.008 rad/s zero (see test_ideal_model).
    from dataclasses import replace

    from flightsmc.flight.closed_loop import Command, ideal_trajectory

    triple, _, _ = hover
    sc = _scenario()
    des = design_model_following(triple, replace(sc.OPTIONS, hold_slow_zeros=False))
    model = ideal_model_of(des)
    assert model.A_m.shape[0] == des.triple.n + triple.m  # no prefilter states; the command lag's
    dt, n = 1.0 / 60.0, 1800
    _, Y, _ = ideal_trajectory(model, [Command("theta", "step", 1.0, start_s=0.0)], dt, n, triple.p, triple.m)
    i = triple.outputs.index("theta")
    assert abs(Y[-1, i] - 1.0) > 0.2


@pytest.mark.jsbsim
def test_clipped_moves_the_law_output_toward_the_applied_input(hover):
    # Back-calculation: after clipped(excess), the law's output g(a e_w + u_e) grows by a·dt·excess
    # (so the demand u0 + U_ff - u falls toward what the clipped actuator applied).
    _, des, _ = hover
    law = des.law()
    rng = np.random.default_rng(2)
    y, xc = 0.01 * rng.standard_normal(6), 0.01 * rng.standard_normal(4)
    excess, dt = np.array([0.02, 0.0, -0.01, 0.0]), 1.0 / 120.0
    du = law.u(y, law.clipped(xc, excess, dt)) - law.u(y, xc)
    a = np.asarray(des.matrices["a"]).ravel()
    np.testing.assert_allclose(du, a * dt * excess, atol=1e-12)


@pytest.mark.jsbsim
def test_60kt_heading_rate_step_holds_with_anti_windup_and_departs_without(hover):
    # The hover design at 60 kt: a 5 deg/s wings-level heading-rate step saturates the pedal for
    # seconds. Without anti-windup the W1 integrator winds up and, once the yaw rate overshoots,
    # holds full pedal: the yaw rate runs away (to about 4x the demand by 30 s). With it the yaw
    # rate comes back to the demand.
    from flightsmc.flight.closed_loop import Command, FlightConfig, fly
    from flightsmc.flight.trim import trim

    _, des, _ = hover
    sc = _scenario()
    tp = trim("ah1s", "vc_kts=60,alt_ft=500")
    model = ideal_model_of(des)
    rows = {}
    for anti_windup in (True, False):
        cfg = FlightConfig(duration_s=30.0, controller_hz=120.0, tracked=model.tracked, anti_windup=anti_windup,
                           commands=(Command("psidot", "step", sc.STEPS["psidot"], start_s=sc.STEP_AT_S),),
                           alpha_limits_deg=(-181.0, 181.0))
        rows[anti_windup] = sc.run_row(fly(des, tp, cfg, ideal_model=model), "psidot", Path("unused.rrd"))
    assert rows[True]["stable"]
    assert rows[True]["steady_state_error_fraction"] < 0.10
    assert rows[False]["steady_state_error_fraction"] > 1.0
