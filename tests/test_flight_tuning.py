"""The turbulence model, the flight tuning, and the flight-worthiness acceptance of issue 12 on shorter flights.

Tolerances are stated per test. JSBSim flights are marked ``jsbsim``; the long ones also ``slow``.
"""

import math

import numpy as np
import pytest

from flightsmc.errors import DesignError
from flightsmc.flight.closed_loop import Command, FlightConfig, Turbulence, fly
from flightsmc.flight_tuning import FlightObjective, TuningProblem, staged_search
from flightsmc.gusts import DiscreteLoop, closed_loop_rms, gust_model, gust_model_for, poe_sigma
from flightsmc.sampled import linearise_law, zoh

POINTS = ("mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.50,alt_ft=15000")


def test_poe_table_is_mil_f_8785c_fig_7():
    # MIL-F-8785C Fig. 7 (as JSBSim's FGWinds tabulates it): severity 3 is 7.4 ft/s at 3750 ft and 6.7 at 7500 ft,
    # severity 4 is 10.1 ft/s at 7500 ft and 8.0 at 15 000 ft; linear in altitude between the rows.
    assert poe_sigma(3, 3750) == pytest.approx(7.4)
    assert poe_sigma(3, 5000) == pytest.approx(7.4 + (6.7 - 7.4) * 1250 / 3750)
    assert poe_sigma(4, 10000) == pytest.approx(10.1 + (8.0 - 10.1) * 2500 / 7500)
    with pytest.raises(DesignError, match="severity must be 1..7"):
        poe_sigma(9, 5000)


def test_gust_model_rms_and_time_constants():
    g = gust_model(severity=3, windspeed_20ft_fps=15.0, altitude_ft=5000.0, airspeed_fps=330.0, wingspan_ft=30.0)
    rms = g.rms()
    s = poe_sigma(3, 5000)
    np.testing.assert_allclose(rms[:3], [s, s, s], rtol=1e-9)  # u, v, w: σ_u = σ_w above 2000 ft
    assert rms[3] == pytest.approx(1.9 * s / math.sqrt(1750 * 30), rel=1e-9)  # p_g (Yeager 1998 eq. 8)
    # Time constants: u L/V, v and w L/(2V).
    np.testing.assert_allclose(-1 / np.diag(g.A_g)[:3], [1750 / 330, 1750 / 660, 1750 / 660], rtol=1e-12)


@pytest.mark.jsbsim
def test_jsbsim_turbulence_has_the_models_rms():
    # JSBSim 1.3.3 "milspec" (turb-type 3) at M0.30/5000 ft, airframe frozen so the aircraft state is fixed:
    # 150 s of the translational and roll gusts against the linear model's RMS, within 25 % (sampling spread of a
    # first-order process with a 5 s time constant over 150 s is about 15 %).
    from flightsmc.flight.fdm import trimmed_session
    from flightsmc.flight.trim import trim

    tp = trim("f16", POINTS[0])
    s = trimmed_session(tp)
    for k, v in Turbulence.preset("light", seed=3).properties().items():
        s.fdm[k] = v
    for p in ("rate/rotational", "rate/translational", "position/rotational", "position/translational"):
        s.fdm[f"simulation/integrator/{p}"] = 0
    props = ("atmosphere/turb-north-fps", "atmosphere/turb-east-fps", "atmosphere/turb-down-fps",
             "atmosphere/p-turb-rad_sec")
    X = []
    for k in range(150 * 120):
        s.fdm.run()
        if k % 4 == 0:
            X.append([s.fdm[p] for p in props])
    measured = np.std(np.array(X), axis=0)
    model = gust_model(severity=3, windspeed_20ft_fps=15.0, altitude_ft=5000.0, airspeed_fps=tp.conditions["vt_fps"],
                       wingspan_ft=tp.conditions["wingspan_ft"]).rms()[:4]
    np.testing.assert_allclose(measured, model, rtol=0.25)


@pytest.fixture(scope="module")
def thesis_designs():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tps = {p: trim("f16", p) for p in POINTS}
    out = {}
    for channel in ("longitudinal", "lateral"):
        triple = linearise(tps[POINTS[0]], channel)
        out[channel] = (triple, design(triple, "auto"))
    return tps, out


def _loop(design, T=1 / 60):
    L = linearise_law(design.law(), T)
    return DiscreteLoop(H_x=L.A_c, H_y=L.B_c, C_u=L.C_c, D_u=L.D_c, T=T)


@pytest.mark.slow
@pytest.mark.jsbsim
def test_flight_tuning_improves_its_cost_and_gives_a_stable_compensator(thesis_designs):
    _, designs = thesis_designs
    for channel, (_, d) in designs.items():
        assert d.method == "observer"
        ft = d.info["flight_tuning"]
        assert ft["cost_nominal"] < 0.1 * ft["cost_initial"], (channel, ft)
        assert ft["robust_to_effectiveness"], channel
        comp = np.array([complex(*z) for z in d.info["compensator_poles"]])
        assert np.all(comp.real < 0), (channel, comp)  # issue 12: a stable compensator exists here and is chosen
        assert d.info["sampled"]["spectral_radius"] < 1


@pytest.mark.jsbsim
@pytest.mark.slow
def test_linear_turbulence_prediction_matches_jsbsim(thesis_designs):
    # The design model (MIL-F-8785C gusts through the triple, sampled loop) against JSBSim's own turbulence on the
    # tuned lateral observer design at its design point: RMS of p and beta over 2 x 90 s within 30 %.
    tps, designs = thesis_designs
    triple, d = designs["lateral"]
    pred = closed_loop_rms(triple, _loop(d), gust_model_for(triple, severity=3, windspeed_20ft_fps=15.0))["outputs"]
    flown = []
    for seed in (2, 5):
        run = fly(d, tps[POINTS[0]], FlightConfig(duration_s=90.0, controller_hz=60.0,
                                                  turbulence=Turbulence.preset("light", seed=seed)))
        flown.append([run.metrics["tracking"][o]["rms"] for o in ("p", "beta")])
    np.testing.assert_allclose(np.mean(flown, axis=0), [pred["p"], pred["beta"]], rtol=0.3)


# Issue 12 acceptance, on 30 s flights (the note gives the 60 s figures): every run completes, no input is
# position-limited on more than 5 % of the steps or rate-limited on more than 20 %, |phi| < 30 deg on the lateral
# runs, and tracking RMS against the ideal model: q <= 0.25 x 0.05 rad/s, V <= 5 ft/s, p <= 0.5 x 0.1 rad/s,
# beta <= 0.02 rad; nominal and with every actuator at 0.8 effectiveness.
ACCEPT = {"longitudinal": ((Command("q", "doublet", 0.05, start_s=2.0, width_s=2.0),
                            Command("V", "step", 10.0, start_s=15.0)), {"q": 0.25 * 0.05, "V": 5.0}),
          "lateral": ((Command("p", "doublet", 0.1, start_s=2.0, width_s=2.0),), {"p": 0.5 * 0.1, "beta": 0.02})}


@pytest.mark.jsbsim
@pytest.mark.slow
@pytest.mark.parametrize("channel", ["longitudinal", "lateral"])
def test_thesis_channels_fly_in_light_turbulence(thesis_designs, channel):
    tps, designs = thesis_designs
    triple, d = designs[channel]
    commands, limits = ACCEPT[channel]
    for gain in (1.0, 0.8):
        for i, point in enumerate(POINTS):
            cfg = FlightConfig(duration_s=30.0, controller_hz=60.0, commands=commands, tracked=tuple(limits),
                               turbulence=Turbulence.preset("light", seed=i),
                               actuator_gain={n: gain for n in triple.inputs} if gain != 1.0 else {})
            run = fly(d, tps[point], cfg)
            m = run.metrics
            where = (channel, point, gain)
            assert run.end_reason == "completed", where
            for name, v in m["inputs"].items():
                assert v["position_limited_fraction"] <= 0.05 and v["rate_limited_fraction"] <= 0.20, (where, name, v)
            for name, lim in limits.items():
                assert m["tracking"][name]["rms"] <= lim, (where, name, m["tracking"][name]["rms"])
            if channel == "lateral":
                assert m["flight_peaks"]["phi_deg"] < 30.0, where


@pytest.mark.slow
@pytest.mark.jsbsim
def test_observer_designs_survive_effectiveness_and_mode_perturbations_in_the_sampled_loop(thesis_designs):
    # Issue 12: 20 seeded per-actuator effectiveness draws in [0.8, 1.2] and 20 draws of +-10 % on each open-loop
    # eigenvalue (A rebuilt from its eigenvectors): the linear sampled loop stays Schur stable.
    _, designs = thesis_designs
    rng = np.random.default_rng(12)
    for channel, (triple, d) in designs.items():
        prob = TuningProblem(triple, 60.0, FlightObjective())
        loop = _loop(d)
        for _ in range(20):
            g = rng.uniform(0.8, 1.2, size=triple.m)
            Gam = prob.Gam * g
            M = np.block([[prob.Phi + Gam @ loop.D_u @ triple.C, Gam @ loop.C_u], [loop.H_y @ triple.C, loop.H_x]])
            assert np.max(np.abs(np.linalg.eigvals(M))) < 1, (channel, g)
        lam, X = np.linalg.eig(triple.A)
        X_inv = np.linalg.inv(X)
        partner = [int(np.argmin(np.abs(lam - z.conjugate()))) for z in lam]  # a conjugate pair moves together
        for _ in range(20):
            f = rng.uniform(0.9, 1.1, size=lam.size)
            f = np.array([f[min(k, partner[k])] for k in range(lam.size)])
            Phi, Gam = zoh(np.real(X @ np.diag(lam * f) @ X_inv), triple.B, 1 / 60)
            M = np.block([[Phi + Gam @ loop.D_u @ triple.C, Gam @ loop.C_u], [loop.H_y @ triple.C, loop.H_x]])
            assert np.max(np.abs(np.linalg.eigvals(M))) < 1, (channel, f)


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.parametrize("method", ["static", "compensator", "observer", "model_following", "lqg", "lqi"])
def test_every_method_holds_trim_in_calm_air(method):
    # Issue 12: 10 s from trim, calm air, no command: the attitude stays within 0.5 deg of trim.
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("f16", POINTS[0])
    channel = "longitudinal" if method == "observer" else "longitudinal_att"
    opts = {"compensator_order": 1} if method == "compensator" else {}
    d = design(linearise(tp, channel), method, **opts)
    run = fly(d, tp, FlightConfig(duration_s=10.0, controller_hz=60.0))
    assert run.stable
    x, y, z, w = run.quaternion_xyzw.T
    theta = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
    phi = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    assert np.max(np.abs(theta - theta[0])) < 0.5 and np.max(np.abs(phi - phi[0])) < 0.5, method



@pytest.mark.jsbsim
@pytest.mark.parametrize("method", ["static", "observer"])
def test_a_misnamed_tuning_output_is_refused_not_a_skipped_tuning(method):
    """A tuning option naming an output the plant lacks is a DesignError naming it; before, the design caught
    it as 'no flight condition' and silently kept its untuned gains."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.flight_tuning import has_flight_condition
    from flightsmc.methods import design

    triple = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att")
    assert has_flight_condition(triple)
    with pytest.raises(DesignError, match=r"sensor_noise: \['Vt'\] are not measured outputs"):
        design(triple, method, sensor_noise={"Vt": 0.3})


def test_staged_search_restarts_never_raise_the_cost_and_count_their_evaluations():
    # A narrow valley (Rosenbrock) in which the simplex stalls: each restart starts a fresh simplex at the optimum
    # so far and is kept only if it is lower; the report counts every evaluation.
    import scipy.optimize as so

    calls = []

    def cost(x, factors=None):
        calls.append(1)
        return float(so.rosen(x))

    starts = [np.full(6, -1.2)]
    reports = []
    for restarts in (0, 2):
        calls.clear()
        x, rep = staged_search(cost, starts, 600, restarts=restarts)
        assert rep["evaluations"] == len(calls) and rep["cost"] == pytest.approx(float(so.rosen(x)), rel=1e-12)
        reports.append(rep)
    assert reports[1]["cost"] <= reports[0]["cost"] < reports[0]["cost_initial"]
    assert reports[1]["evaluations"] > reports[0]["evaluations"]


def test_tuning_plants_must_be_the_same_channel_and_points_need_an_aircraft():
    from reference_systems import f16_longitudinal_att

    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design
    from flightsmc.scenario import design_for

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    triple = linearise(tp, "longitudinal_att")
    lateral = linearise(tp, "lateral")
    with pytest.raises(DesignError, match=r"tuning_plants: a plant's inputs \['aileron', 'rudder'\] are not"):
        design(triple, "observer", tuning_plants=(lateral,))
    with pytest.raises(DesignError, match="decay_rate must be > 0 1/s or None"):
        design(triple, "observer", decay_rate=-0.03)
    with pytest.raises(DesignError, match="decay_rate must be > 0 1/s or None"):
        design(triple, "static", decay_rate=0.0)
    with pytest.raises(DesignError, match=r"tuning_restarts must be an integer in \[0, 20\]"):
        design(triple, "static", tuning_restarts=50)
    for k in (0.5, math.inf, True):
        with pytest.raises(DesignError, match=r"limit_sigmas must be a finite number >= 1 .* got"):
            design(triple, "static", limit_sigmas=k)
    # boundary_sigmas is checked by every tuned design, not only the observer's: before, the static design took 0,
    # set δ = 1e-9 and then failed its sampled-loop check with advice about the controller rate.
    for method in ("static", "compensator", "observer"):
        with pytest.raises(DesignError, match=r"boundary_sigmas must be a finite number > 0 .* got 0"):
            design(triple, method, boundary_sigmas=0)
    with pytest.raises(DesignError, match="tuning_plants must be DesignTriple"):
        design(triple, "observer", tuning_plants=("mach=0.45,alt_ft=10000",))
    with pytest.raises(DesignError, match="tuning_actuator_tau_s applies to the plants of tuning_points"):
        design_for(triple, method="observer", options={"tuning_actuator_tau_s": {"elevator": 0.05}})
    with pytest.raises(DesignError, match="tuning_points must be a list of flight points"):
        design_for(triple, method="observer", options={"tuning_points": "mach=0.45,alt_ft=10000"})
    bare = f16_longitudinal_att()
    bare = type(bare)(A=bare.A, B=bare.B, C=bare.C, states=bare.states, inputs=bare.inputs, outputs=bare.outputs)
    with pytest.raises(DesignError, match="tuning_points needs a triple linearised from a catalogue aircraft"):
        design_for(bare, method="observer", options={"tuning_points": ["mach=0.45,alt_ft=10000"]})


def test_tuning_points_are_linearised_with_their_lags_and_recorded_in_the_design():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for, linearisations_at

    triple = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att")
    lags = {"elevator": 0.05, "throttle": 0.5}
    (plant,) = linearisations_at(triple, ["mach=0.45,alt_ft=10000"], lags=lags)
    assert plant.states == triple.states + ("lag_elevator", "lag_throttle")
    assert plant.inputs == triple.inputs and plant.outputs == triple.outputs
    # The lags are recorded as actuator lags, not as the channel's (absent) engine lag.
    assert plant.operating_point["actuator_lags_s"] == lags and "engine_lag" not in plant.operating_point
    bare = linearise(trim("f16", "mach=0.45,alt_ft=10000"), "longitudinal_att")
    # A first-order lag keeps the D.C. gain: C (-A)^-1 B of the lagged plant is the bare one's.
    dc = lambda t: t.C @ np.linalg.solve(-t.A, t.B)  # noqa: E731
    np.testing.assert_allclose(dc(plant), dc(bare), rtol=1e-8, atol=1e-10)
    # The lag's pole is -1/tau on each input.
    poles = np.sort(np.linalg.eigvals(plant.A).real)
    for tau in lags.values():
        assert np.min(np.abs(poles + 1.0 / tau)) < 1e-9
    d = design_for(triple, method="static", options={"tuning_points": ["mach=0.45,alt_ft=10000"],
                                                    "tuning_actuator_tau_s": lags, "tuning_evals": 200})
    assert d.info["flight_tuning"]["plants"] == [{"flight_point": "mach=0.45,alt_ft=10000", "actuator_lags_s": lags}]


@pytest.mark.jsbsim
def test_limit_sigmas_is_the_k_of_the_position_term():
    """J = ... + Σ_inputs a², a = k σ_u / h (flight_tuning's notes): away from the wall (every a < 1) raising k from 3
    to 4 adds (16 - 9) Σ (σ_u / h)² per effectiveness factor scored, and nothing else (rtol 1e-9)."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    triple = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att")
    loop = _loop(design(triple, "static", tuning_evals=100, limit_sigmas=4.0))  # tuned to keep 4σ inside
    p3, p4 = (TuningProblem(triple, 60.0, FlightObjective(limit_sigmas=k)) for k in (3.0, 4.0))
    used = [p3.turbulence_rms(loop, g)[1] / p3.headroom for g in p3.objective.effectiveness]
    assert max(4.0 * float(np.max(u)) for u in used) < 1.0
    extra = sum((16.0 - 9.0) * float(np.sum(u**2)) for u in used)
    assert p4.cost([loop]) - p3.cost([loop]) == pytest.approx(extra, rel=1e-9)
    assert p4.report(loop)["scales"]["limit_sigmas"] == 4.0


@pytest.mark.jsbsim
def test_default_sensor_noise_is_two_percent_of_each_measured_outputs_typical_command():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.flight_tuning import default_sensor_noise
    from flightsmc.integral import augment

    triple = augment(linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att"), ("theta", "V"))
    noise = default_sensor_noise(triple)
    # 0.02 x unit_scale: 0.05 rad (or rad/s) -> 0.001, 10 ft/s -> 0.2 ft/s; the integrals are not measured.
    assert noise == pytest.approx({"q": 0.001, "V": 0.2, "theta": 0.001}, rel=1e-12)


#: Where a tuned dynamic design failed, flown again: (scenario, method, design options added, output, RMS bound).
#: The untuned compensator diverged on the c172x's lateral channel at 100 KCAS (roll rate 1.73 rad/s RMS); the
#: observer design tuned without sensor noise (and with the scenario's options before it took limit_sigmas 4 and
#: 4.5 ft/s) held the c172x's throttle at a stop on 54 % of the steps and departed at 100 KCAS (V error 58 ft/s
#: RMS), and tuned with the compensator's default noise (the README's workaround) it flies. Measured in the 60 s
#: scenario flights: roll rate 0.020 rad/s, aileron rate-limited 1 %; V 5.6 ft/s, theta 0.019 rad, no input limited.
FAILED_BEFORE = [("c172x_lateral", "compensator", {}, "p", 0.05),
                 ("c172x_longitudinal", "observer", {"sensor_noise": {"q": 0.001, "theta": 0.001, "V": 0.2}}, "V",
                  10.0)]


@pytest.mark.slow
@pytest.mark.jsbsim
@pytest.mark.parametrize(("scenario", "method", "options", "output", "bound"), FAILED_BEFORE)
def test_tuned_dynamic_designs_fly_the_c172x_point_where_they_failed(tmp_path, scenario, method, options, output,
                                                                      bound):
    # 100 KCAS/3000 ft with the scenario's options, light turbulence, its commands, 30 s, the seed that point flies
    # with in the scenario: stable, inside issue 13's limits (5 % / 10 %), and the output's RMS under its bound.
    from flight_checks import assert_stable_inside_limits, fly_scenario_point

    row = fly_scenario_point(scenario, "vc_kts=100,alt_ft=3000", tmp_path, method=method, seed=1, options=options)
    assert_stable_inside_limits(row)
    assert row["tracking_rms"][output] < bound


@pytest.mark.jsbsim
def test_a_given_boundary_layer_predicts_the_loop_that_flies():
    """With δ and K_γ given, the observer law flies the injection gain K_γ/δ in its boundary layer (eq. 6.10),
    whatever g the tuning reached from that start; the design's predicted turbulence response is of that loop
    (rebuilt here from the runtime law of the saved design, rtol 1e-9), and the tuning's g is reported beside it.
    Before, the prediction was of the tuning's g (1e-5 on the main job, against the 0.01 it flies)."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.flight_tuning import tuning_problems
    from flightsmc.methods import design
    from flightsmc.smc.observer import ObserverOptions
    from flightsmc.smc.observer_law import runtime_law
    from flightsmc.smc.observer_tuning import observer_loop

    triple = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal")
    d = design(triple, "observer", delta=50.0, K_gamma=0.5, tuning_evals=120)
    ft = d.info["flight_tuning"]
    assert d.gains["delta"] == 50.0 and d.gains["K_gamma"] == 0.5 and d.info["injection_gain"] == pytest.approx(0.01)
    assert ft["tuned_injection_gain"] > 0
    law = runtime_law(d.triple, d.matrices, d.gains)  # the law the runners fly, inside its boundary layer
    problem, _ = tuning_problems(triple, ObserverOptions())
    loop, _ = observer_loop(triple.A, triple.B, triple.C, law.K, law.L, law.S, law.G_l,
                            (law.K_gamma / law.delta) * law.K2T_P2, problem.T)
    want = problem.report(loop)["rms"]
    for group in ("outputs", "inputs", "input_rates"):
        for name, value in want[group].items():
            assert ft["predicted"]["rms"][group][name] == pytest.approx(value, rel=1e-9), (group, name)


def _rms_by_scipy(problem, loop, g):
    """(σ_y, σ_u, σ_u̇) of one loop at input effectiveness g, written out from the module's formulas with scipy's
    discrete Lyapunov solver, one plant and one factor at a time (the reference for the batched measures)."""
    import scipy.linalg as sla

    Cl, Phi, Gam, v = problem.Cy_law, problem.Phi_f, problem.Gam_f * g, problem.noise_sd
    nc = loop.H_x.shape[0]
    Acl = np.block([[Phi + Gam @ loop.D_u @ Cl, Gam @ loop.C_u], [loop.H_y @ Cl, loop.H_x]])
    Nv = np.vstack([Gam @ loop.D_u, loop.H_y]) * v
    Q = sla.block_diag(problem.Q_f, np.zeros((nc, nc))) + Nv @ Nv.T
    P = sla.solve_discrete_lyapunov(Acl, Q)
    Y = np.hstack([problem.Cy_f, np.zeros((problem.Cy_f.shape[0], nc))])
    U = np.hstack([loop.D_u @ Cl, loop.C_u])
    dU = U @ (Acl - np.eye(len(Acl)))
    Du_v = loop.D_u * v
    sy = np.sqrt(np.diag(Y @ P @ Y.T))
    su = np.sqrt(np.diag(U @ P @ U.T) + np.sum(Du_v**2, axis=1))
    sdu = np.sqrt(np.diag(dU @ P @ dU.T) + np.diag(U @ Q @ U.T) + 2 * np.sum(Du_v**2, axis=1)
                  - 2 * np.sum((U @ Nv) * Du_v, axis=1)) / problem.T
    return sy, su, sdu


@pytest.mark.jsbsim
def test_the_batched_turbulence_measures_are_scipys_lyapunov_solution_loop_by_loop(thesis_designs):
    """The tuning scores every loop and effectiveness factor in one batched pass (doubling, no factorisation); each
    figure agrees with scipy's solve_discrete_lyapunov on that loop and factor alone to 1e-9 relative, with sensor
    noise on, for the law of a real design and for that law with its gains scaled (the injection levels)."""
    _, designs = thesis_designs
    triple, d = designs["lateral"]
    noise = {o: 1e-3 for o in triple.outputs}
    problem = TuningProblem(triple, 60.0, FlightObjective(sensor_noise=noise, effectiveness=(1.0, 0.6)))
    base = _loop(d)
    loops = [base, DiscreteLoop(H_x=base.H_x, H_y=0.5 * base.H_y, C_u=base.C_u, D_u=0.8 * base.D_u, T=base.T)]
    sy, su, sdu, _ = problem._rms(loops, *problem._closed_loops(loops, (1.0, 0.6)))
    for i, loop in enumerate(loops):
        for j, g in enumerate((1.0, 0.6)):
            ref = _rms_by_scipy(problem, loop, g)
            for got, want in zip((sy[i, j], su[i, j], sdu[i, j]), ref, strict=True):
                np.testing.assert_allclose(got, want, rtol=1e-9)


def test_the_doubling_lyapunov_solution_satisfies_its_equation_and_refuses_an_unstable_stack():
    from flightsmc.flight_tuning import discrete_lyapunov_stack

    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 6, 6))
    A *= (np.array([0.5, 0.99, 0.9999]) / np.max(np.abs(np.linalg.eigvals(A)), axis=1))[:, None, None]
    W = rng.standard_normal((3, 6, 6))
    Q = W @ np.swapaxes(W, 1, 2)
    P = discrete_lyapunov_stack(A, Q)
    residual = P - A @ P @ np.swapaxes(A, 1, 2) - Q
    assert np.max(np.abs(residual)) <= 1e-9 * np.max(np.abs(P))
    A[1] *= 1.02  # spectral radius 1.0098: the series diverges
    assert discrete_lyapunov_stack(A, Q) is None


@pytest.mark.parametrize("m", [1, 2, 3])
def test_the_largest_singular_value_in_closed_form_is_the_svds(m):
    """σ̄ of the disk margins (closed form for one and two inputs) agrees with numpy's SVD to 1e-12 relative, on
    random complex stacks and on rank-one and scaled-identity matrices, where the discriminant is 0."""
    from flightsmc.flight_tuning import largest_singular_value

    rng = np.random.default_rng(m)
    M = rng.standard_normal((4, 50, m, m)) + 1j * rng.standard_normal((4, 50, m, m))
    v = rng.standard_normal((m, 1)) + 1j * rng.standard_normal((m, 1))
    M[0, 0] = v @ v.conj().T  # rank one
    M[0, 1] = (2.0 - 1.0j) * np.eye(m)  # equal singular values
    want = np.linalg.svd(M, compute_uv=False)[..., 0]
    np.testing.assert_allclose(largest_singular_value(M), want, rtol=1e-12)


@pytest.mark.jsbsim
def test_a_plant_sets_cost_is_the_sum_of_each_plants_cost(thesis_designs):
    """plant_set_cost shares the controller's response and solves every plant's covariance in one padded batch; the
    total equals the plants' own costs added, to 1e-9 relative, for plants of different state sizes (one with
    actuator lags) and with a plant that is infeasible at its factors."""
    from flightsmc.flight.engine import augment_engine_lag
    from flightsmc.flight_tuning import INFEASIBLE, plant_set_cost

    _, designs = thesis_designs
    triple, d = designs["lateral"]
    lagged = augment_engine_lag(triple, 0.05, input=triple.inputs[0], state="lag")
    obj = FlightObjective(effectiveness=(1.0, 0.6))
    problems = [TuningProblem(triple, 60.0, obj), TuningProblem(lagged, 60.0, obj)]
    assert problems[1].Phi_f.shape[0] > problems[0].Phi_f.shape[0]
    base = _loop(d)
    loops = [base, DiscreteLoop(H_x=base.H_x, H_y=0.5 * base.H_y, C_u=base.C_u, D_u=0.8 * base.D_u, T=base.T)]
    want = sum(p.cost(loops) for p in problems)
    assert want < INFEASIBLE
    assert plant_set_cost(problems, loops) == pytest.approx(want, rel=1e-9)
    wild = [DiscreteLoop(H_x=lp.H_x, H_y=lp.H_y, C_u=lp.C_u, D_u=-40.0 * lp.D_u, T=lp.T) for lp in loops]
    want_wild = sum(p.cost(wild) for p in problems)
    assert want_wild >= INFEASIBLE
    assert plant_set_cost(problems, wild) == pytest.approx(want_wild, rel=1e-9)
