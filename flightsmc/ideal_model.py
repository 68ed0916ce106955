"""Ideal (reference) models for model following of the output error (thesis §7.3.1).

The ideal model is the plant under a state feedback L_x with a reference input L_r r:

.. math::  \\dot x_m = A_m x_m + B L_r r, \\quad A_m = A + B L_x, \\quad y_m = C x_m   (7.2)

and the plant input is u = L_x x_m + L_r r - u_e (eq. 7.4), where u_e is the sliding-mode law on
the output error e_y = y_m - y. The error e = x_m - x then obeys ė = A e + B u_e (eq. 7.3), so any
regulating law designed for (A, B, C) makes the plant follow the model. L_r gives unit D.C. gain
from r to the tracked outputs, L_r = [C_m (-A_m)⁻¹ B]⁻¹ (a pseudo-inverse when a tracked output has
no steady state of its own, as a pitch rate under a pitch-attitude state has not: such outputs are
for doublets, not holds).

A constant L_r cannot hold a controlled output whose channel has a slow invariant zero z (|z| far
below the loop's bandwidth, e.g. the hovering helicopter's "u-zero": attitude held, speed
integrates): the loop's steady state lies behind closed-loop poles next to z, minutes away, and for
Re z > 0 every stable LTI model must undershoot (∫ e^{-zt} y dt = 0 in the zero's direction).
:func:`holding_prefilter` adds the zero's own mode to the reference path instead, so the outputs
hold their demand while the zero dynamics drift as the plant's physics requires (see there).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg as sla

from .discretise import zoh
from .errors import DesignError
from .formatting import format_complex
from .triple import DesignTriple

__all__ = ["IdealModel", "HoldingPrefilter", "holding_prefilter", "lqr_ideal_model", "require_stable_model",
           "unit_gain_prefilter", "unit_scale"]


def unit_scale(unit: str) -> float:
    """A typical command amplitude for a unit, used to weight outputs (rad 0.05, deg 3, ft/s 10)."""
    u = unit.lower()
    if "rad" in u:
        return 0.05
    if "deg" in u:
        return 3.0
    if "ft" in u:
        return 10.0
    if u.startswith("m"):
        return 3.0
    return 1.0


@dataclass(frozen=True)
class IdealModel:
    """The ideal model of eq. 7.2 with its feedback L_x and reference gain L_r.

    Attributes
    ----------
    A_m : (n, n) ndarray
        A + B L_x, Hurwitz, or with prefilter states (:meth:`with_prefilter`) the block-triangular
        [[A + B L_x, B C_z], [0, Z]] whose Z may hold a slowly unstable zero.
    B : (n, m) ndarray
        Plant input matrix (the model input is B L_r r, or ``B_r`` r when given).
    C : (p, n) ndarray
        Plant output matrix (y_m = C x_m).
    L_x : (m, n) ndarray
    L_r : (m, q) ndarray
        Reference gain for the q tracked outputs.
    tracked : tuple of str
        Names of the outputs the reference r commands (in order).
    outputs : tuple of str
        Names of all plant outputs.
    B_r : (n, q) ndarray, optional
        Where r enters the model state; B L_r when ``None``. A model with prefilter states needs it
        (r also drives them).
    """

    A_m: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L_x: np.ndarray
    L_r: np.ndarray
    tracked: tuple[str, ...]
    outputs: tuple[str, ...]
    B_r: np.ndarray | None = None

    @property
    def reference_input(self) -> np.ndarray:
        """B_r, the map from r to ẋ_m (B L_r without prefilter states)."""
        return self.B @ self.L_r if self.B_r is None else self.B_r

    def discretise(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation (Φ, Γ) of ẋ_m = A_m x_m + B_r r over ``dt``."""
        return zoh(self.A_m, self.reference_input, dt)

    def trajectory(self, R: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(Y_m, U_ff) at every step of the reference ``R`` (steps, tracked): the model's outputs and its feedforward
        U_ff = L_x x_m + L_r r, stepped exactly (ZOH) from rest; the model does not see the plant, so a whole
        trajectory is computed up front."""
        Phi, Gamma = self.discretise(dt)
        X_m = np.zeros((R.shape[0], self.A_m.shape[0]))
        GR = R @ Gamma.T
        for k in range(R.shape[0] - 1):
            X_m[k + 1] = Phi @ X_m[k] + GR[k]
        return X_m @ self.C.T, X_m @ self.L_x.T + R @ self.L_r.T

    def with_command_lag(self, tau_s: float) -> IdealModel:
        """This model seeing the demand through 1/(τ s + 1): r_f' = (r - r_f)/τ, state [x_m; r_f].

        A step then makes the feedforward U_ff = L_x x_m + L_r r_f ramp instead of jump, so a
        demand does not by itself run the actuators into their rate limits.
        """
        if not tau_s > 0:
            raise DesignError(f"command lag: expected a time constant > 0 s, got {tau_s!r}")
        n, q = self.A_m.shape[0], self.L_r.shape[1]
        return self._with_states(
            A=np.block([[self.A_m, self.reference_input], [np.zeros((q, n)), -np.eye(q) / tau_s]]),
            B_r=np.vstack([np.zeros((n, q)), np.eye(q) / tau_s]),
            L_x=np.hstack([self.L_x, self.L_r]), L_r=np.zeros_like(self.L_r))

    def with_prefilter(self, pf: HoldingPrefilter, *, input_map: np.ndarray | None = None) -> IdealModel:
        """This model with the prefilter v = D r + C_z ζ, ζ' = Z ζ + B_z r in place of L_r r.

        ``input_map`` takes the prefilter's output v into plant inputs (u_m = L_x x_m + input_map v;
        identity by default); ``self.B`` is then the state's input matrix in plant inputs. The model
        state becomes [x_m; ζ] (eq. 7.2 with the prefilter's states appended).
        """
        if self.B_r is not None:
            raise DesignError("the ideal model already has prefilter states")
        n, k = self.A_m.shape[0], pf.Z.shape[0]
        G = np.eye(self.B.shape[1]) if input_map is None else np.asarray(input_map, float)
        return self._with_states(A=np.block([[self.A_m, self.B @ G @ pf.C_z], [np.zeros((k, n)), pf.Z]]),
                                 B_r=np.vstack([self.B @ G @ pf.D, pf.B_z]),
                                 L_x=np.hstack([self.L_x, G @ pf.C_z]), L_r=G @ pf.D)

    def _with_states(self, *, A: np.ndarray, B_r: np.ndarray, L_x: np.ndarray, L_r: np.ndarray) -> IdealModel:
        """This model with reference states appended after x_m: B and C padded with zeros to A's size."""
        k = A.shape[0] - self.A_m.shape[0]
        return IdealModel(A_m=A, B=np.vstack([self.B, np.zeros((k, self.B.shape[1]))]),
                          C=np.hstack([self.C, np.zeros((self.C.shape[0], k))]), L_x=L_x, L_r=L_r,
                          tracked=self.tracked, outputs=self.outputs, B_r=B_r)

    def reference_vector(self, demands: Mapping[str, float]) -> np.ndarray:
        """r in tracked-output order from ``{output name: demand}`` (missing names are 0)."""
        return np.array([float(demands.get(name, 0.0)) for name in self.tracked])


@dataclass(frozen=True)
class HoldingPrefilter:
    """A reference prefilter v = D r + C_z ζ, ζ' = Z ζ + B_z r (k = 0 states: the constant D).

    Attributes
    ----------
    D : (m, q) ndarray
    Z : (k, k) ndarray
        Real block-diagonal form of the held zeros.
    B_z : (k, q) ndarray
    C_z : (m, k) ndarray
    zeros : (k,) ndarray of complex
        The slow invariant zeros whose modes the prefilter carries.
    slow_poles : (j,) ndarray of complex
        The model's slow poles kept out of a step response.
    """

    D: np.ndarray
    Z: np.ndarray
    B_z: np.ndarray
    C_z: np.ndarray
    zeros: np.ndarray
    slow_poles: np.ndarray

    @property
    def k(self) -> int:
        return self.Z.shape[0]

    def growth(self, t: float) -> float:
        """max |e^{z t}| over the held zeros: how much the zero dynamics grow in ``t`` seconds."""
        return float(np.exp(max((z.real for z in self.zeros), default=0.0) * t))


def require_stable_model(A_m: np.ndarray) -> np.ndarray:
    """The eigenvalues of A_m, after checking they are all in the open left half plane."""
    poles = np.linalg.eigvals(A_m)
    if not np.all(poles.real < 0):
        raise DesignError(f"the ideal model is not stable (max Re pole {poles.real.max():.3g}): no steady state")
    return poles


def unit_gain_prefilter(dc: np.ndarray) -> np.ndarray:
    """L_r = dc⁻¹ for unit steady-state gain (§7.3.1), dc square and well conditioned.

    Raises
    ------
    DesignError
        If dc is not square, or singular (a controlled output that cannot be held).
    """
    if dc.shape[0] != dc.shape[1]:
        raise DesignError(f"prefilter: need as many references as controlled outputs, got D.C. gain {dc.shape}")
    cond = np.linalg.cond(dc)
    if not cond < 1e10:
        raise DesignError(f"the ideal model's steady-state gain to the controlled outputs is singular (cond "
                          f"{cond:.3g}): some controlled output cannot be held at a constant demand")
    return np.linalg.inv(dc)


def _slow_zero_basis(A: np.ndarray, B: np.ndarray, C: np.ndarray, slow: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Zeros |z| < slow of the square (A, B, C) and a real basis: A X + B U = X Z, C X = 0."""
    n, m = B.shape
    M = np.block([[A, B], [C, np.zeros((m, m))]])
    E = np.zeros_like(M)
    E[:n, :n] = np.eye(n)
    w, V = sla.eig(M, E)
    keep = np.isfinite(w) & (np.abs(w) < slow)
    cols: list[np.ndarray] = []
    blocks: list[np.ndarray] = []
    zeros: list[complex] = []
    for z, v in zip(w[keep], V[:, keep].T, strict=True):
        if z.imag < -1e-12 * max(1.0, abs(z)):
            continue  # its conjugate carries the pair
        v = v / v[np.argmax(np.abs(v))]
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            cols.append(v.real[:, None])
            blocks.append(np.array([[z.real]]))
            zeros.append(complex(z.real, 0.0))
        else:  # A(x_r + i x_i) + B(u_r + i u_i) = (σ + iω)(x_r + i x_i) in real form
            cols.append(np.column_stack([v.real, v.imag]))
            blocks.append(np.array([[z.real, z.imag], [-z.imag, z.real]]))
            zeros += [complex(z), complex(z).conjugate()]
    if not cols:
        return np.zeros((n, 0)), np.zeros((m, 0)), np.zeros((0, 0)), np.zeros(0, dtype=complex)
    XU = np.hstack(cols)
    return XU[:n], XU[n:], sla.block_diag(*blocks), np.array(zeros)


#: Horizon [s] over which the least-input choice of :func:`holding_prefilter` weighs its input.
INPUT_HORIZON_S = 10.0


def holding_prefilter(A_m: np.ndarray, B: np.ndarray, C_c: np.ndarray, *, slow: float,
                      slow_poles: float | None = None, horizon_s: float = INPUT_HORIZON_S) -> HoldingPrefilter:
    """Prefilter that holds the controlled outputs at a step demand despite slow invariant zeros.

    The model is ẋ = A_m x + B v, y_c = C_c x (square: q = m), A_m Hurwitz. Let z_j be its zeros
    with |z_j| < ``slow`` [rad/s], with real bases A_m X_z + B U_z = X_z Z, C_c X_z = 0: the input
    v = U_z ζ with ζ along the zero's own motion gives y_c ≡ 0. The prefilter is

    .. math::  v = D r + U_z ζ, \\qquad \\dot ζ = Z ζ + B_z r, \\quad ζ(0) = 0

    For a step r the state x(t) = x_p + X_z ζ(t) with x_p = A_m⁻¹(X_z B_z - B D) r solves the model
    (using A_m X_z + B U_z = X_z Z), and y_c = C_c x_p. (D, B_z) solve

    - unit gain: C_c A_m⁻¹ (X_z B_z - B D) = I;
    - no slow mode excited: W_sᵀ A_m⁻¹ (X_z B_z - B D) = 0, W_s a basis of the left invariant
      subspace of A_m's modes slower than ``slow_poles`` (``slow`` unless given);

    so y_c(t) = r minus a transient of the fast modes only, while the zero dynamics X_z ζ(t) drift
    as the plant's physics requires (the helicopter's speed under a held attitude; the roll angle
    under a held roll rate, whose zero sits near +0.014 rad/s on the F-16's (p, β) channel; the pitch
    attitude under a held pitch rate, a zero at the origin on (q, V), where ζ ramps). With as many
    zero modes as slow poles the solution is unique (the helicopter at hover); with more zero modes
    (the LQR model of a fixed-wing channel has no slow pole) the least mean-square input
    (1/H) ∫₀ᴴ ‖D + U_z Φ(t) B_z‖² dt over ``horizon_s`` = H is taken, Φ(t) = ∫₀ᵗ e^{Zτ} dτ: the
    demand is held with the smallest feedforward, instead of the huge constant input a nearly
    singular D.C. gain (C_c A_m⁻¹ B) asks for. Without slow zeros it is the constant D.C. prefilter
    D = (C_c Π)⁻¹, Π = (-A_m)⁻¹ B (§7.3.1).

    Raises
    ------
    DesignError
        If the model is not square or not stable, or the conditions have no solution (a slow pole
        with no slow zero to pair: the demand cannot be held by this model within a run).
    """
    A_m, B, C_c = (np.asarray(M_, float) for M_ in (A_m, B, C_c))
    n, m = B.shape
    q = C_c.shape[0]
    if q != m:
        raise DesignError(f"holding_prefilter needs as many controlled outputs as model inputs, got {q} and {m}")
    poles = require_stable_model(A_m)
    X_z, U_z, Z, zeros = _slow_zero_basis(A_m, B, C_c, slow)
    k = Z.shape[0]
    Pi = np.linalg.solve(-A_m, B)
    pole_slow = slow if slow_poles is None else slow_poles
    held_poles = np.sort_complex(poles[np.abs(poles) < pole_slow])
    if k == 0:
        return HoldingPrefilter(D=unit_gain_prefilter(C_c @ Pi), Z=np.zeros((0, 0)), B_z=np.zeros((0, q)),
                                C_z=np.zeros((m, 0)), zeros=zeros, slow_poles=held_poles)
    _, Q, j = sla.schur(A_m.T, output="real", sort=lambda re, im: np.hypot(re, im) < pole_slow)
    W = Q[:, :j]
    Xi = np.linalg.solve(A_m, X_z)  # A_m⁻¹ X_z
    lhs = np.block([[C_c @ Pi, C_c @ Xi], [W.T @ Pi, W.T @ Xi]])
    rhs = np.vstack([np.eye(q), np.zeros((j, q))])
    sol, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    resid = np.linalg.norm(lhs @ sol - rhs) / np.sqrt(q)
    if not resid < 1e-6:
        raise DesignError(
            f"no prefilter holds the controlled outputs: the model has {j} mode(s) slower than {pole_slow:g} rad/s "
            f"({format_complex(held_poles, 3)}) but {k} slow zero mode(s) to pair them with (residual "
            f"{resid:.2g}); lower ``slow`` or make the ideal model faster")
    null = sla.null_space(lhs)
    if null.size:  # more zero modes than slow poles: the least mean-square input over the horizon
        G = _input_gram(U_z, Z, horizon_s)
        sol = sol - null @ np.linalg.solve(null.T @ G @ null, null.T @ G @ sol)
    D, B_z = sol[:m], sol[m:]
    return HoldingPrefilter(D=D, Z=Z, B_z=B_z, C_z=U_z, zeros=zeros, slow_poles=held_poles)


def _input_gram(U_z: np.ndarray, Z: np.ndarray, horizon_s: float, samples: int = 201) -> np.ndarray:
    """(1/H) ∫₀ᴴ M(t)ᵀ M(t) dt with M(t) = [I, U_z Φ(t)], Φ(t) = ∫₀ᵗ e^{Zτ} dτ (trapezoid rule):
    the mean square of the prefilter's step input D + U_z Φ(t) B_z is tr(Xᵀ G X), X = [D; B_z]."""
    m, k = U_z.shape
    t = np.linspace(0.0, horizon_s, samples)
    E = np.zeros((2 * k, 2 * k))
    E[:k, :k], E[:k, k:] = Z, np.eye(k)
    Ms = [np.hstack([np.eye(m), U_z @ sla.expm(E * ti)[:k, k:]]) for ti in t]
    grams = np.array([M.T @ M for M in Ms])
    w = np.full(samples, 1.0)
    w[[0, -1]] = 0.5
    return np.tensordot(w, grams, axes=1) / w.sum()


def _paired_pole_threshold(poles: np.ndarray, k: int, limit: float) -> float:
    """A speed [rad/s] below which lie the slowest poles that ``k`` slow zeros can pair, and no other.

    Poles are taken in order of speed |λ| below ``limit``, a complex pair as one unit of two, while
    their count stays within k; the threshold is the geometric mean of the last taken speed and the
    next one (half the slowest speed when none is taken, ``limit`` when all are).
    """
    speeds = np.sort(np.abs(poles))
    j, i = 0, 0
    while i < speeds.size and speeds[i] < limit:
        unit = 2 if i + 1 < speeds.size and abs(speeds[i + 1] - speeds[i]) <= 1e-9 * max(speeds[i], 1.0) else 1
        if j + unit > k:
            break
        j, i = j + unit, i + unit
    if j == 0:
        return 0.5 * speeds[0] if speeds.size else limit
    return float(np.sqrt(speeds[j - 1] * speeds[j])) if j < speeds.size else limit


def riccati(solver: Any, *args: Any) -> Any:
    """``solver(*args)`` (python-control's ``lqr``, ``dlqr`` or ``dlqe``) by slycot, then by scipy.

    slycot's SB02OD refuses some well-posed but badly scaled problems ("roundoff changed values of some
    complex eigenvalues"): the f16 ``longitudinal_att`` triple at M0.30/5000 ft read back from its JSON
    file, 6e-11 away from the one in memory, was refused by ``dlqr`` with Bryson weights spanning
    1e-3 to 4e2. scipy's solver, which balances the pencil, solves it to 2e-15 of the same gain.

    Raises
    ------
    Exception
        The scipy solver's exception when both fail.
    """
    try:
        return solver(*args, method="slycot")
    except Exception:  # python-control raises ValueError / LinAlgError / ControlArgument / ControlSlycot
        return solver(*args, method="scipy")


def lqr_ideal_model(triple: DesignTriple, tracked: Sequence[str], *,
                    output_scale: Mapping[str, float] | None = None,
                    input_scale: Mapping[str, float] | None = None,
                    state_weight: float = 1e-3, slow_modes: float = 0.05,
                    slow_poles_max: float = 0.5) -> IdealModel:
    """An ideal model whose L_x is an LQR gain (Bryson-weighted), for model following (§7.3.1).

    Q = Cᵀ diag(1/ȳ²) C + ``state_weight`` I and R = diag(1/ū²), with ȳ a typical amplitude per
    output (from its unit, :func:`unit_scale`, unless given) and ū a typical input (1 unless given).

    The reference enters through :func:`holding_prefilter` on the tracked outputs when there are as
    many as inputs: a demand is held even where the channel has a slow or non-minimum-phase zero
    (the F-16's (p, β) near +0.014 rad/s, (q, V) at the origin), whose D.C. gain is nearly singular
    and whose constant prefilter would invert or ignore the command (a +0.1 rad/s roll-rate demand
    asked p_m = -0.45 rad/s with it); the zero's own motion (the roll or pitch attitude integrating a
    held rate) is carried by the prefilter's states instead. Zeros slower than ``slow_modes`` count;
    the model's modes slower than ``slow_poles_max`` (its phugoid- or spiral-like modes, seconds to
    minutes) are kept out of a step response, as many as there are slow zeros to pair them with,
    slowest first: a held roll rate then neither excites the model's slow roll-spiral mode nor
    waits for it. With fewer tracked outputs than inputs the prefilter is the least-squares D.C.
    one, L_r = [C_m (-A_m)⁻¹ B]⁺.

    Raises
    ------
    DesignError
        If ``tracked`` names unknown outputs or has more entries than inputs, or (A, B) is not
        stabilisable.
    """
    import control

    idx = triple.index("outputs", list(tracked))
    if len(idx) > triple.m:
        raise DesignError(f"{len(idx)} tracked outputs {list(tracked)} but only {triple.m} inputs: "
                          "track at most as many outputs as there are inputs")
    ys = np.array([(output_scale or {}).get(n, unit_scale(triple.units.get(n, ""))) for n in triple.outputs])
    us = np.array([(input_scale or {}).get(n, 1.0) for n in triple.inputs])
    Q = triple.C.T @ np.diag(1.0 / ys**2) @ triple.C + state_weight * np.eye(triple.n)
    R = np.diag(1.0 / us**2)
    try:
        K, _, _ = riccati(control.lqr, triple.A, triple.B, Q, R)
    except Exception as exc:  # python-control raises ValueError/LinAlgError variants
        raise DesignError(f"no LQR ideal model: (A, B) not stabilisable with these weights ({exc})") from None
    L_x = -np.asarray(K)
    A_m = triple.A + triple.B @ L_x
    C_m = triple.C[idx]
    if len(idx) == triple.m:
        model = IdealModel(A_m=A_m, B=triple.B, C=triple.C, L_x=L_x, L_r=np.zeros((triple.m, len(idx))),
                           tracked=tuple(tracked), outputs=triple.outputs)
        k = _slow_zero_basis(A_m, triple.B, C_m, slow_modes)[2].shape[0]
        pf = holding_prefilter(A_m, triple.B, C_m, slow=slow_modes,
                               slow_poles=_paired_pole_threshold(np.linalg.eigvals(A_m), k, slow_poles_max))
        return model.with_prefilter(pf) if pf.k else replace(model, L_r=pf.D)
    dc = C_m @ np.linalg.solve(-A_m, triple.B)
    return IdealModel(A_m=A_m, B=triple.B, C=triple.C, L_x=L_x, L_r=np.linalg.pinv(dc), tracked=tuple(tracked),
                      outputs=triple.outputs)
