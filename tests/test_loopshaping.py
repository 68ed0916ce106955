"""Glover–McFarlane loop shaping (thesis §7.3.2, flightsmc.smc.loopshaping)."""

import control
import numpy as np
import pytest

from flightsmc.errors import DesignError
from flightsmc.smc.loopshaping import (
    ShapingWeights,
    ncfsyn,
    prefilter,
    robust_stability_gain,
    shape_plant,
)


def _sp_example_9_3():
    """Skogestad & Postlethwaite, Multivariable Feedback Control (2nd ed.), Example 9.3: the
    disturbance process G = 200/((10s+1)(0.05s+1)^2) shaped by W1 = (s+2)/s; published γ_min = 2.34."""
    G = control.tf(200, [10, 1]) * control.tf(1, [0.05, 1]) ** 2
    W1 = control.tf([1, 2], [1, 0])
    return control.ss(G * W1)


def test_published_gamma_skogestad_postlethwaite_example_9_3():
    Gs = _sp_example_9_3()
    res = ncfsyn(Gs.A, Gs.B, Gs.C, Gs.D)
    assert res.gamma_min == pytest.approx(2.34, rel=0.01)


def test_integrator_gamma_is_sqrt2():
    # G = 1/s: X = Z = 1, so gamma_o = sqrt(1 + 1) (eq. 7.16), b_opt = 1/sqrt(2).
    res = ncfsyn(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)))
    assert res.gamma_min == pytest.approx(np.sqrt(2.0), rel=1e-9)


@pytest.mark.parametrize("form", ["central", "observer"])
def test_controller_achieves_gamma_and_stabilises(form):
    Gs = _sp_example_9_3()
    A, B, C = Gs.A, Gs.B, Gs.C
    res = ncfsyn(A, B, C, factor=1.1)
    assert res.gamma_min >= 1.0
    assert res.gamma == pytest.approx(1.1 * res.gamma_min)
    if form == "central":
        AK, BK, CK, DK = res.A_K, res.B_K, res.C_K, res.D_K
    else:  # eq. 7.18: x' = A x + H_s (C x - y) + B u, u = K_s x
        AK, BK, CK, DK = A + B @ res.K_s + res.H_s @ C, -res.H_s, res.K_s, None
    cl = control.ss(*robust_stability_gain(A, B, C, AK, BK, CK, DK))
    assert np.all(np.linalg.eigvals(cl.A).real < 0)
    assert control.norm(cl, p="inf") <= res.gamma * (1 + 1e-3)
    # Observer form: both closed-loop matrices of eq. 7.18 are stable.
    assert np.all(np.linalg.eigvals(A + B @ res.K_s).real < 0)
    assert np.all(np.linalg.eigvals(A + res.H_s @ C).real < 0)


def test_riccati_equations_hold():
    Gs = _sp_example_9_3()
    A, B, C = Gs.A, Gs.B, Gs.C
    res = ncfsyn(A, B, C)
    X, Z = res.X, res.Z
    assert np.allclose(A.T @ X + X @ A - X @ B @ B.T @ X + C.T @ C, 0, atol=1e-8 * np.abs(X).max())
    assert np.allclose(A @ Z + Z @ A.T - Z @ C.T @ C @ Z + B @ B.T, 0, atol=1e-8 * np.abs(Z).max())


def _plant():
    rng = np.random.default_rng(3)
    A = -np.eye(4) + 0.3 * rng.standard_normal((4, 4))
    B = rng.standard_normal((4, 2))
    C = rng.standard_normal((3, 4))
    return A, B, C


def test_shaped_plant_structure_and_prefilter():
    A, B, C = _plant()
    w = ShapingWeights(a=(2.0, 2.5), w2=(1.0, 1.0, 0.2), gains=(0.5, 2.0))
    sp = shape_plant(A, B, C, weights=w)
    assert sp.A.shape == (6, 6) and sp.B.shape == (6, 2) and sp.C.shape == (3, 6)
    # W1 = diag(g (s + a)/s): the shaped plant's transfer equals W2 G(s) W1(s) at a test frequency.
    s = 0.7j
    G = C @ np.linalg.solve(s * np.eye(4) - A, B)
    W1 = np.diag([g * (s + a) / s for g, a in zip(w.gains, w.a, strict=True)])
    Gs = sp.C @ np.linalg.solve(s * np.eye(6) - sp.A, sp.B)
    assert np.allclose(Gs, np.diag(w.w2) @ G @ W1)
    res = ncfsyn(sp.A, sp.B, sp.C)
    A_m = sp.A + sp.B @ res.K_s
    L_r = prefilter(A_m, sp.B, sp.C[:2])
    assert np.allclose(sp.C[:2] @ np.linalg.solve(-A_m, sp.B @ L_r), np.eye(2))


def test_weights_of_the_wrong_size_are_refused():
    A, B, C = _plant()
    with pytest.raises(DesignError, match=r"W1 corners a: expected 2 values"):
        shape_plant(A, B, C, weights=ShapingWeights(a=(2.0, 2.5, 3.0), w2=(1, 1, 1), gains=(1, 1)))
    with pytest.raises(DesignError, match=r"W2: expected 3 values"):
        shape_plant(A, B, C, weights=ShapingWeights(a=(2.0, 2.5), w2=(1, 1), gains=(1, 1)))


def test_repeated_corners_are_refused_with_the_reason():
    A, B, C = _plant()
    with pytest.raises(DesignError, match=r"repeated.*ill-conditioned"):
        shape_plant(A, B, C, weights=ShapingWeights(a=(5.0, 5.0), w2=(1, 1, 1), gains=(1, 1)))


def test_gamma_factor_must_exceed_one():
    with pytest.raises(DesignError, match=r"factor .* must be > 1"):
        ncfsyn(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), factor=1.0)


@pytest.mark.parametrize("seed", range(3))
def test_gamma_min_is_the_hankel_norm_bound_on_mimo_plants(seed):
    # Glover & McFarlane: b_opt = 1/γ_min = sqrt(1 - ‖[Ñ M̃]‖_H²) for the normalised left coprime
    # factors (Skogestad & Postlethwaite, eq. 9.67). Checked here with Hankel singular values from
    # Lyapunov gramians (python-control), independent of the X Riccati and λmax(ZX) of eq. 7.16.
    rng = np.random.default_rng(seed)
    n, m, p = 5, 2, 3
    A, B, C = rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((p, n))
    res = ncfsyn(A, B, C)
    H = -res.Z @ C.T  # Ñ = (A + HC, B, C, 0), M̃ = (A + HC, H, C, I)
    nlcf = control.ss(A + H @ C, np.hstack([B, H]), C, np.hstack([np.zeros((p, m)), np.eye(p)]))
    hankel = float(np.max(control.hankel_singular_values(nlcf)))
    assert res.gamma_min == pytest.approx(1.0 / np.sqrt(1.0 - hankel**2), rel=1e-8)
