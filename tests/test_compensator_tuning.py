"""Flight tuning of the compensator design (thesis Chapter 5, :mod:`flightsmc.smc.compensator_tuning`).

Before it, ``--method compensator`` took the thesis's region-based gains with δ = 0.01 and one reaching rate
for both channels: in light turbulence it diverged on the F-16's lateral and longitudinal channels and on the
c172x's lateral one (roll rate 1.3-2.1 rad/s RMS) and rode the throttle's stops on 93-98 % of the steps on the
737 and c172x longitudinal scenarios. These tests pin the three things that make the tuned design fly: the
coordinates of x_c (which set ρ of eq. 4.80) and the static design as a first design the tuning starts from; the
flight in JSBSim at the c172x point that diverged is in ``test_flight_tuning.py``.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_systems import thesis_triple

from flightsmc.canonical import canonical_form
from flightsmc.smc.compensator import (
    CompensatorOptions,
    design_compensator,
    reduced_matrix,
    split_gain,
)
from flightsmc.smc.compensator_tuning import balanced, compensator_gains, compensator_loop


def _surface_response(g, C, w):
    """s(jω)/y(jω) = F_c (jωI - H)⁻¹ D + F: the surface the compensator makes of the output."""
    q = g.H.shape[0]
    return g.F_t[:, :q] @ np.linalg.solve(1j * w * np.eye(q) - g.H, g.D) + g.F


@settings(max_examples=25, deadline=None)
@given(log_scale=st.floats(-4.0, 4.0), seed=st.integers(0, 2**16))
def test_balanced_coordinates_move_no_pole_and_no_surface_but_scale_F_c_to_the_output_part(log_scale, seed):
    # Thesis §5.5.1's triple (q = 1) with its gain K̂1 perturbed and its compensator column put off scale by
    # 10^log_scale (an unconstrained search drifted to |K_c| ~ 1e3 on the F-16's lateral channel).
    triple, d, cf = _example_5_5_1()
    q, mp, pm = d.info["order"], cf.m_prime, cf.p - cf.m
    rng = np.random.default_rng(seed)
    K_hat = np.asarray(d.info["K_hat"], float) * (1.0 + 0.2 * rng.standard_normal((mp + q, pm + q)))
    K_hat[:mp, pm:] *= 10.0 ** log_scale
    K2, Kc2 = np.asarray(d.info["K2"], float), np.asarray(d.info["K_c2"], float).reshape(cf.m - mp, q)
    D2 = np.asarray(d.matrices["D_2"], float) + 0.1 * rng.standard_normal((q, cf.m))
    F2 = np.linalg.inv(cf.B2)
    K_hat_b, Kc2_b, D2_b = balanced(cf, triple.C, K_hat, K2, Kc2, D2, F2)
    before = compensator_gains(triple.A, triple.B, triple.C, cf, K_hat, K2, Kc2, D2, beta=0.3, gamma=np.ones(cf.m),
                               alpha=0.0, F2=F2)
    after = compensator_gains(triple.A, triple.B, triple.C, cf, K_hat_b, K2, Kc2_b, D2_b, beta=0.3,
                              gamma=np.ones(cf.m), alpha=0.0, F2=F2)
    # The compensator's poles, the augmented sliding motion (eq. 5.10-5.12) and the surface it makes of y.
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(after.H)),
                               np.sort_complex(np.linalg.eigvals(before.H)), rtol=1e-9, atol=1e-12)

    def sliding(K_hat_, g):
        _, _, D1t, H1t = split_gain(K_hat_, mp, pm)
        return np.sort_complex(np.linalg.eigvals(reduced_matrix(cf, g.K, g.K_c, D1t, H1t)))

    scale = max(1.0, float(np.max(np.abs(sliding(K_hat, before)))))
    np.testing.assert_allclose(sliding(K_hat_b, after), sliding(K_hat, before), rtol=1e-6, atol=1e-9 * scale)
    for w in (0.01, 0.3, 3.0, 30.0):
        ref = _surface_response(before, triple.C, w)
        np.testing.assert_allclose(_surface_response(after, triple.C, w), ref, rtol=1e-8,
                                   atol=1e-10 * float(np.max(np.abs(ref))))
    # The new scale: each column of F_c has the norm of FC.
    FC = np.linalg.norm(after.F @ triple.C, 2)
    np.testing.assert_allclose(np.linalg.norm(after.F_t[:, :q], axis=0), FC, rtol=1e-10)


@functools.cache
def _example_5_5_1():
    """(triple, thesis design, canonical form) of §5.5.1, made once."""
    triple = thesis_triple("thesis-5.5.1")
    d = design_compensator(triple, CompensatorOptions(controller_hz=None))
    return triple, d, canonical_form(triple.A, triple.B, triple.C)


@pytest.mark.jsbsim
def test_the_static_design_embedded_as_a_first_compensator_flies_the_static_loop():
    # x_c enters no surface (K_c = 0): the compensator's sampled loop is the static law's, whatever H and D are.
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.flight_tuning import tuning_problems
    from flightsmc.robust import DEFAULT_REGION
    from flightsmc.sampled import linearise_law
    from flightsmc.smc.compensator import tuned_static_start
    from flightsmc.smc.static import StaticOptions, design_static

    triple = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "lateral_full")
    cf = canonical_form(triple.A, triple.B, triple.C)
    opts = CompensatorOptions(order=1)
    start = tuned_static_start(triple, cf, 1, opts, DEFAULT_REGION)
    assert start is not None and start.label == "the flight-tuned static design"
    assert np.all(start.K_hat[: cf.m_prime, cf.p - cf.m:] == 0) and np.all(start.D2 == 0)  # K_c = 0, D2 = 0
    g = compensator_gains(triple.A, triple.B, triple.C, cf, start.K_hat, start.K2, start.K_c2, start.D2,
                          beta=start.beta, gamma=start.gamma, alpha=0.0, F2=np.linalg.inv(cf.B2))
    loop = compensator_loop(triple.B, triple.C, g, 1 / 60)
    from flightsmc.flight_tuning import default_sensor_noise

    static = design_static(triple, StaticOptions(sensor_noise=default_sensor_noise(triple),
                                                 tuning_evals=opts.tuning_evals))  # the start's own options
    L = linearise_law(static.law(), 1 / 60)  # u = D_c y inside the boundary layer, plus ρ(0)/δ F y
    kappa = static.law().rho(np.zeros(triple.p)) / static.gains["delta"]
    D_static = L.D_c + kappa * np.linalg.solve(static.matrices["F"] @ triple.C @ triple.B, static.matrices["F"])
    np.testing.assert_allclose(loop.D_u, D_static, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(loop.C_u, 0.0, atol=1e-12)
    problem, _ = tuning_problems(triple, opts)
    assert problem.spectral_radius(loop) < 1.0


@pytest.mark.jsbsim
def test_the_tuned_compensator_state_stays_in_the_surface_it_was_added_for():
    """Every compensator state is read by the surface: each column of F_c keeps at least 1e-3 of ‖FC‖ (the
    balancing sets it to ‖FC‖). A state cut off from s is cut off from the loop the tuning scores, and its input
    gain D can grow without bound there: an order-1 design of the F-16's (q, V, θ) channel once reached
    |D| = 8e11 with F_c = 0, stable on paper, and its pitch attitude oscillated 14 deg in calm air."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    d = design(linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att"), "compensator",
               compensator_order=1)
    F_c, FC = np.asarray(d.matrices["F_c"]), np.asarray(d.matrices["F"]) @ d.plant.C
    assert np.all(np.linalg.norm(F_c, axis=0) >= 1e-3 * np.linalg.norm(FC, 2)), F_c
    assert np.max(np.abs(np.asarray(d.matrices["D"]))) < 1e3, d.matrices["D"]
