"""The LQG and LQI baselines (flightsmc.baseline): gains against python-control, the sampled closed loop,
the estimator fed the applied input, JSON, CLI, and flights in JSBSim."""

import json
import re

import control
import numpy as np
import pytest
import scipy.linalg
from reference_systems import DATA, f16_longitudinal_att

from flightsmc.cli import main
from flightsmc.errors import DesignError, SimulationError
from flightsmc.linear_sim import simulate_linear, simulate_sampled
from flightsmc.methods import METHODS, design
from flightsmc.smc.laws import Controller
from flightsmc.smcdesign import SMCDesign, load_design
from flightsmc.triple import DesignTriple

HZ = 60.0
T = 1.0 / HZ


@pytest.fixture(scope="module")
def f16():
    return f16_longitudinal_att()


@pytest.fixture(scope="module")
def lqg(f16):
    return design(f16, "lqg")


@pytest.fixture(scope="module")
def lqi(f16):
    return design(f16, "lqi")


def _zoh(triple, dt):
    """The ZOH plant by python-control's c2d: computed apart from flightsmc.baseline.zoh."""
    sysd = control.c2d(control.ss(triple.A, triple.B, triple.C, 0), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def _bryson(f16):
    """Bryson weights by hand for the F-16 channel: q, theta [rad(/s)] 0.05, V [ft/s] 10; elevator range 2 and
    throttle range 1, a quarter each; 1e-3 on every state."""
    ybar = np.array([0.05, 10.0, 0.05])  # q, V, theta
    ubar = np.array([0.5, 0.25])  # elevator, throttle
    Q = f16.C.T @ np.diag(ybar**-2) @ f16.C + 1e-3 * np.eye(4)
    return Q, np.diag(ubar**-2), ybar, ubar


def test_lqg_gains_are_python_controls_dlqr_and_dlqe_on_the_zoh_plant(f16, lqg):
    Phi, Gamma = _zoh(f16, T)
    Q, R, ybar, ubar = _bryson(f16)
    # The references use python-control's scipy solvers: slycot's SB02OD refuses this problem on some
    # processors ("roundoff changed values..."), and its numerics are not what is tested here.
    K, _, _ = control.dlqr(Phi, Gamma, Q, R, method="scipy")
    RN = np.diag((0.3 * ybar) ** 2)  # measurement noise: 0.3 of each output's scale
    L, P, _ = control.dlqe(Phi, Gamma, f16.C, np.diag(ubar**2), RN, method="scipy")  # process noise: the input scales
    M = lqg.matrices
    np.testing.assert_allclose(M["Phi"], Phi, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(M["Gamma"], Gamma, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(M["K"], K, rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(M["L"], L, rtol=1e-8, atol=1e-11)
    # The current-estimator gain: L_c = P C' (C P C' + RN)^-1, and the predictor's L = Phi L_c.
    np.testing.assert_allclose(M["L_c"], P @ f16.C.T @ np.linalg.inv(f16.C @ P @ f16.C.T + RN), rtol=1e-8,
                               atol=1e-11)
    np.testing.assert_allclose(Phi @ M["L_c"], L, rtol=1e-8, atol=1e-11)
    w = lqg.info["weights"]
    np.testing.assert_allclose(w["Q"], Q, rtol=1e-12)
    np.testing.assert_allclose(w["R"], R, rtol=1e-12)
    assert w["output_scale"] == {"q": 0.05, "V": 10.0, "theta": 0.05}
    assert w["input_scale"] == {"elevator": 0.5, "throttle": 0.25}
    assert lqg.gains["controller_hz"] == HZ and lqg.sliding_poles.size == 0


def test_lqg_designs_a_triple_slycot_refuses(f16):
    """The same F-16 channel written by ``flightsmc linearize`` (``data/..._cli.json``, 6e-11 from the
    in-memory linearisation of ``data/f16_longitudinal_att_M030_5000.json``): slycot's SB02OD refuses
    its Riccati equation ("roundoff changed values of some complex eigenvalues") and the LQG design
    failed. The gain is now scipy's, and it must be the neighbouring triple's to 1e-6 and stabilise."""
    cli = DesignTriple.from_dict(json.loads((DATA / "f16_longitudinal_att_M030_5000_cli.json").read_text()))
    assert np.max(np.abs(cli.A - f16.A)) < 1e-9
    near, refused = design(f16, "lqg"), design(cli, "lqg")
    np.testing.assert_allclose(refused.matrices["K"], near.matrices["K"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(refused.matrices["L_c"], near.matrices["L_c"], rtol=1e-6, atol=1e-9)
    assert refused.info["sampled"]["spectral_radius"] < 1.0
    Phi, Gamma = refused.matrices["Phi"], refused.matrices["Gamma"]
    Q, R = refused.info["weights"]["Q"], refused.info["weights"]["R"]
    K = refused.matrices["K"]
    # The discrete Riccati equation holds for the gain's P: K = (R + Γ'PΓ)⁻¹Γ'PΦ with P the DARE solution.
    P = scipy.linalg.solve_discrete_are(Phi, Gamma, Q, R)
    np.testing.assert_allclose(K, np.linalg.solve(R + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi), rtol=1e-8, atol=1e-10)
    assert design(cli, "lqi").info["sampled"]["spectral_radius"] < 1.0


def test_lqi_gains_are_dlqr_on_the_plant_with_its_own_integrators(f16, lqi):
    Phi, Gamma = _zoh(f16, T)
    Q, R, ybar, _ = _bryson(f16)
    assert lqi.info["integral"] == ["V", "theta"]  # q is theta's rate: its integral is theta itself
    C_z = f16.C[[1, 2]]
    # z_{k+1} = z_k + T y_z,k: the integrator the runtime law runs; integrals weighted 1/(ybar * 2 s)^2.
    Phi_a = np.block([[Phi, np.zeros((4, 2))], [T * C_z, np.eye(2)]])
    Gamma_a = np.vstack([Gamma, np.zeros((2, 2))])
    Q_a = np.block([[Q, np.zeros((4, 2))], [np.zeros((2, 4)), np.diag((2.0 * ybar[[1, 2]]) ** -2)]])
    K_a, _, _ = control.dlqr(Phi_a, Gamma_a, Q_a, R, method="scipy")
    np.testing.assert_allclose(lqi.matrices["K"], K_a[:, :4], rtol=1e-8, atol=1e-11)
    np.testing.assert_allclose(lqi.matrices["K_i"], K_a[:, 4:], rtol=1e-8, atol=1e-11)
    assert lqi.triple.outputs == ("q", "V", "theta", "int_V", "int_theta")
    assert lqi.plant.outputs == f16.outputs and lqi.plant.n == 4


def test_weights_are_overridable_per_signal_and_checked(f16):
    d = design(f16, "lqg", output_scale={"V": 5.0}, input_scale={"throttle": 0.1})
    assert d.info["weights"]["output_scale"]["V"] == 5.0 and d.info["weights"]["R"][1][1] == pytest.approx(100.0)
    with pytest.raises(DesignError, match=r"output_scale: \['Vt'\] are not outputs of the triple; its outputs are "
                                          r"\['q', 'V', 'theta'\]"):
        design(f16, "lqg", output_scale={"Vt": 5.0})
    with pytest.raises(DesignError, match="measurement_noise: theta=-1; expected a finite number > 0"):
        design(f16, "lqg", measurement_noise={"theta": -1})
    with pytest.raises(DesignError, match="controller_hz must be a finite number > 0 Hz"):
        design(f16, "lqg", controller_hz=0.0)


def _sampled_loop_matrix(design_: SMCDesign, dt: float, eps: float = 1e-6) -> np.ndarray:
    """The closed loop of the ZOH plant and the law over one period, column by column from the law itself
    (a black box stepped by a Controller): (x, x_c) -> (x, x_c) after one period."""
    plant = design_.plant
    Phi, Gamma = _zoh(plant, dt)
    law = design_.law()
    n, nc = plant.n, law.n_xc

    def step(v):
        ctrl = Controller(law, dt)
        ctrl.xc = v[n:].copy()
        u, _ = ctrl.step(plant.C @ v[:n])
        return np.concatenate([Phi @ v[:n] + Gamma @ u, ctrl.xc])

    cols = []
    for j in range(n + nc):
        e = np.zeros(n + nc)
        e[j] = eps
        cols.append((step(e) - step(-e)) / (2 * eps))
    return np.column_stack(cols)


@pytest.mark.parametrize("name", ["lqg", "lqi"])
def test_sampled_closed_loop_is_schur_stable(name, lqg, lqi):
    d = {"lqg": lqg, "lqi": lqi}[name]
    rho = max(abs(np.linalg.eigvals(_sampled_loop_matrix(d, T))))
    assert rho < 1.0
    assert d.info["sampled"]["spectral_radius"] == pytest.approx(rho, abs=1e-7)
    assert d.info["sampled"]["hz"] == HZ and d.info["sampled"]["margin"] == pytest.approx(1.0 - rho, abs=1e-7)


def test_the_estimator_fed_the_applied_input_does_not_lose_the_state(f16, lqg):
    """Estimator started at the true state, elevator and throttle clipped to +-0.05: fed the applied input the
    estimation error stays at round-off (its dynamics do not see the input); fed the demand it does not."""
    x0 = np.array([5.0, 0.02, 0.05, 0.1])
    limits = {"u_min": [-0.05, -0.05], "u_max": [0.05, 0.05]}
    fed = simulate_sampled(lqg.law(), f16, x0, dt=T, duration=10.0, xc0=x0, **limits)
    demand = simulate_sampled(lqg.law(), f16, x0, dt=T, duration=10.0, xc0=x0, feed_applied=False, **limits)
    assert np.mean(np.any(fed.u != fed.u_demand, axis=1)) > 0.1  # the limits did clip
    peak = np.abs(fed.x).max(axis=0)
    assert np.all(np.abs(fed.x - fed.xc).max(axis=0) < 1e-12 * np.maximum(peak, 1.0))
    assert np.abs(demand.x - demand.xc).max(axis=0)[2] > 0.1 * peak[2]  # q estimate off by > 10 % of its peak


def test_the_law_refuses_another_period(lqg):
    with pytest.raises(SimulationError, match=r"discrete-time design at 60 Hz .* stepped every 0.00833333 s "
                                              r"\(120 Hz\); fly it at --controller-hz 60 or design it at "
                                              r"controller_hz=120"):
        Controller(lqg.law(), 1.0 / 120.0)


def test_lqg_regulates_in_simulate_linear(f16, lqg):
    run = simulate_linear(lqg.law(), f16, [1.0, 0.01, 0.0, 0.02], duration=30.0)
    assert not run.metrics["diverged"] and run.metrics["reach_time_s"] is None  # no switching function
    assert run.metrics["y_final_norm"] < 1e-3 * run.metrics["y0_norm"]
    assert run.s.shape == (run.t.size, 0)


@pytest.mark.parametrize("name", ["lqg", "lqi"])
def test_json_round_trip(name, lqg, lqi, tmp_path):
    d = {"lqg": lqg, "lqi": lqi}[name]
    back = load_design(d.save(tmp_path / "d.json"))
    assert back.method == name and back.info.get("integral") == d.info.get("integral")
    for key, M in d.matrices.items():
        np.testing.assert_array_equal(back.matrices[key], M)
    assert back.gains == d.gains and back.plant.outputs == d.plant.outputs
    rng = np.random.default_rng(0)
    a, b = Controller(d.law(), T), Controller(back.law(), T)
    for y in rng.normal(size=(20, 3)) * [0.05, 5.0, 0.05]:
        np.testing.assert_array_equal(a.step(y)[0], b.step(y)[0])


def test_registry_and_export_refusal(lqg):
    from flightsmc.flight.jsbsim_export import system_xml

    assert {"lqg", "lqi"} <= set(METHODS) and "never" in METHODS["lqg"].auto and "never" in METHODS["lqi"].auto
    with pytest.raises(DesignError, match="lqg designs are not exported in this version"):
        system_xml(lqg, "f16", "longitudinal_att")


@pytest.mark.parametrize("args, match", [
    (["--method", "lqg", "--alpha", "1"], "method 'lqg' takes no option"),
    (["--method", "lqg", "--integral", "theta"], "the LQG baseline with integral action is --method lqi"),
    (["--method", "lqi", "--integral", "Vt"], r"integral action on \['Vt'\]: not outputs of the triple; its "
                                             r"outputs are \['q', 'V', 'theta'\]"),
    (["--method", "lqi", "--integral", "alpha"], r"\['alpha'\]: states, not outputs"),
])
def test_design_cli_errors_exit_2_with_one_line(tmp_path, capsys, args, match):
    path = f16_longitudinal_att().save(tmp_path / "t.json")
    rc = main(["design", str(path), *args, "-o", str(tmp_path / "d.json")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert re.search(match, err), err


def test_design_cli_writes_lqi(tmp_path, capsys):
    path = f16_longitudinal_att().save(tmp_path / "t.json")
    rc = main(["design", str(path), "--method", "lqi", "--integral", "theta", "-o", str(tmp_path / "d.json")])
    out = capsys.readouterr().out
    assert rc == 0 and "integral action on theta" in out and "spectral radius" in out
    data = json.loads((tmp_path / "d.json").read_text())
    assert data["method"] == "lqi" and data["info"]["integral"] == ["theta"] and len(data["matrices"]["K_i"][0]) == 1


# -- JSBSim -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def f16_trim():
    from flightsmc.flight.trim import trim

    return trim("f16", "mach=0.30,alt_ft=5000")


def _cfg(**kw):
    from flightsmc.flight.closed_loop import Command, FlightConfig

    return FlightConfig(controller_hz=HZ, commands=(Command("theta", "doublet", 0.05, 2.0, 3.0),
                                                    Command("V", "step", 10.0, 15.0)), tracked=("theta", "V"), **kw)


@pytest.mark.jsbsim
def test_lqg_flies_the_f16_without_a_boundary_layer(f16_trim):
    from flightsmc.flight.closed_loop import Turbulence, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.scenario import run_summary_row

    d = design(linearise(f16_trim, "longitudinal_att"), "lqg")
    run = fly(d, f16_trim, _cfg(duration_s=30.0, turbulence=Turbulence.preset("light", seed=3)))
    row = run_summary_row(run, None)
    assert run.stable and run.s.shape[1] == 0
    assert row["boundary_layer_reached"] is False and row["boundary_layer_fraction"] is None
    assert not any("boundary layer" in e[2] for e in run.events)
    assert row["tracking_rms"]["theta"] < 5e-3 and row["tracking_rms"]["V"] < 6.0  # rad, ft/s: light turbulence


@pytest.mark.jsbsim
def test_lqi_holds_theta_and_V_under_a_cg_shift_and_lqg_does_not(f16_trim):
    """CG 3 in aft, no turbulence: a constant pitching moment the ideal model does not know. LQI's steady-state
    error (mean of the last 10 s of 60 s) is below 2e-5 rad on theta and 1e-3 ft/s on V; LQG's theta error is
    above 2 mrad."""
    from flightsmc.flight.closed_loop import fly
    from flightsmc.flight.linearise import linearise

    triple = linearise(f16_trim, "longitudinal_att")
    ss = {m: fly(design(triple, m), f16_trim, _cfg(duration_s=60.0, cg_shift_in=3.0)).metrics["steady_state_error"]
          for m in ("lqg", "lqi")}
    assert abs(ss["lqi"]["theta"]) < 2e-5 and abs(ss["lqi"]["V"]) < 1e-3  # rad, ft/s
    assert abs(ss["lqg"]["theta"]) > 2e-3
