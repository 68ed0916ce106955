"""LQG and LQI baselines: what a flight-control engineer already has (python-control), flown the same way.

Every sliding-mode claim is measured against these. Both are designed in discrete time at the
controller rate on the zero-order-hold plant and flown through the same runner, ideal model and
feedforward as every other method (:func:`~flightsmc.flight.closed_loop.fly`), so that comparisons
are of the feedback alone: the law regulates the error system ė = A e + B u_e it reads as
e_y = y_m - y.

Discrete plant (ZOH over the controller period T, :func:`zoh`): x_{k+1} = Φ x_k + Γ u_k, y_k = C x_k.

Regulator (``dlqr``): u_k = -K x̂_k minimising Σ x_kᵀ Q x_k + u_kᵀ R u_k with Bryson weights
(:func:`bryson_weights`)

.. math::  Q = C^T \\mathrm{diag}(1/\\bar y^2) C + q_x I, \\qquad R = \\mathrm{diag}(1/\\bar u^2)

ȳ from each output's unit (:func:`~flightsmc.ideal_model.unit_scale`: 0.05 rad, 10 ft/s ...), ū a
quarter of each input's range (``operating_point["input_limits"]``; 1 without limits), q_x = 1e-3:
the weights :func:`~flightsmc.ideal_model.lqr_ideal_model` gives the ideal model in the flight
runner, so that the baseline's error loop is as fast as the model it follows. Both are overridable
per signal (``output_scale``, ``input_scale``).

Estimator (``dlqe``, a stationary Kalman filter in current-estimator form; Franklin, Powell &
Workman, *Digital Control of Dynamic Systems*, 3rd ed., §8.2.2):

.. math::  \\hat x_k = \\bar x_k + L_c (y_k - C \\bar x_k), \\qquad
           \\bar x_{k+1} = \\Phi \\hat x_k + \\Gamma u_k^{applied}

with python-control's predictor gain L = Φ L_c. Process noise w enters at the inputs (G = Γ),
σ_w = ū: what the filter must explain is an input-sized disturbance moment or force (a gust, a
trim change, a CG shift all act on the airframe like a control deflection); measurement noise
σ_v = 0.3 ȳ (15 mrad, 3 ft/s; :data:`MEASUREMENT_NOISE_FRACTION`): the outputs are trusted to a third
of a typical command, so the filter follows the measured outputs closely and reconstructs the unmeasured
states (α for the F-16's ``longitudinal_att`` channel) from them. Overridable per signal (``process_noise``,
``measurement_noise``, standard deviations). The estimator is fed the input actually applied:
when a limit clips, :meth:`LQGLaw.clipped` adds Γ·excess to x̄ (excess = demanded - applied plant
input, which the error system received on top of u_e), so a saturated actuator does not corrupt
the estimate.

LQI adds z_{k+1} = z_k + T y_z,k, the integrals of chosen outputs (:mod:`flightsmc.integral`), to
the discrete plant, designs [K K_i] by ``dlqr`` on it with the integrals weighted by
1/(ȳ τ_i)² (τ_i = ``integral_time_s``), and keeps the Kalman filter on the plant states (z is the
controller's own state, known exactly). The integrators are back-calculated through ``clipped``
(anti-windup, :class:`~flightsmc.integral.IntegralLaw`).

Neither law has a switching function: ``s`` is an empty vector, and the flight runner reports no
boundary layer for them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from .analysis import analyze, complex_pairs
from .defaults import DEFAULT_CONTROLLER_HZ
from .discretise import zoh
from .errors import DesignError, SimulationError
from .ideal_model import riccati, unit_scale
from .integral import DEFAULT_TRACKING_TIME_S, augment, check_integral_outputs, default_integral_outputs, parse_outputs
from .smcdesign import SMCDesign
from .triple import DesignTriple

__all__ = ["LQGOptions", "LQIOptions", "LQGLaw", "input_scales", "output_scales", "bryson_weights",
           "noise_covariances", "design_lqg", "design_lqi", "lqg_law", "lqi_law", "DEFAULT_CONTROLLER_HZ"]

#: The F-16's digital flight control computer runs at 64 Hz; 60 Hz divides JSBSim's 120 Hz.
#: The state weight q_x of Q (as the flight runner's LQR ideal model).
STATE_WEIGHT = 1e-3
#: σ_v = ȳ × this by default.
MEASUREMENT_NOISE_FRACTION = 0.3


def _check_map(value: Mapping[str, float] | None, pool: Sequence[str], what: str, *, kind: str) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise DesignError(f"{what}: expected a mapping of {kind} name to a number, got {value!r}")
    unknown = sorted(set(value) - set(pool))
    if unknown:
        raise DesignError(f"{what}: {unknown} are not {kind}s of the triple; its {kind}s are {list(pool)}")
    out = {}
    for name, v in value.items():
        try:
            number = float(v)
        except (TypeError, ValueError):
            number = math.nan
        if not (math.isfinite(number) and number > 0):
            raise DesignError(f"{what}: {name}={v!r}; expected a finite number > 0")
        out[name] = number
    return out


@dataclass(frozen=True)
class LQGOptions:
    """Options of the LQG baseline (module docstring for the weights).

    Attributes
    ----------
    controller_hz : float
        Rate the design is discretised at (and must be flown at).
    output_scale : mapping of output name to float, optional
        ȳ per output (default from its unit).
    input_scale : mapping of input name to float, optional
        ū per input (default a quarter of its range).
    state_weight : float
        q_x, the small weight on every state in Q.
    process_noise : mapping of input name to float, optional
        σ_w per input (default ū).
    measurement_noise : mapping of output name to float, optional
        σ_v per output (default 0.3 ȳ, :data:`MEASUREMENT_NOISE_FRACTION`).
    flight_tuning : bool
        Choose ȳ and ū by the sliding-mode designs' flight tuning (:mod:`flightsmc.baseline_tuning`): the same
        cost against the same requirements, the same search. Off by default: the baseline is then Bryson's rule
        with the scales above.
    turbulence, limit_sigmas, decay_rate, effectiveness, tuning_plants, tuning_evals, tuning_restarts, sensor_noise, \
manoeuvre
        The flight tuning's requirements and budget, as :class:`~flightsmc.flight_tuning.FlightTuningOptions`
        (``output_scale`` is then each output's acceptable RMS and Bryson's first ȳ).
    """

    controller_hz: float = DEFAULT_CONTROLLER_HZ
    output_scale: Mapping[str, float] | None = None
    input_scale: Mapping[str, float] | None = None
    state_weight: float = STATE_WEIGHT
    process_noise: Mapping[str, float] | None = None
    measurement_noise: Mapping[str, float] | None = None
    flight_tuning: bool = False
    turbulence: str = "light"
    limit_sigmas: float = 3.0
    decay_rate: float | None = None
    effectiveness: tuple[float, ...] = (1.0, 0.6)
    tuning_plants: tuple[DesignTriple, ...] = field(default=(), compare=False)
    tuning_evals: int = 400
    tuning_restarts: int = 0
    sensor_noise: Mapping[str, float] | None = None
    manoeuvre: Mapping[str, float] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        from .flight_tuning import TURBULENCE_LEVELS, check_tuning_extras

        if not (isinstance(self.controller_hz, (int, float)) and math.isfinite(self.controller_hz)
                and self.controller_hz > 0):
            raise DesignError(f"controller_hz must be a finite number > 0 Hz, got {self.controller_hz!r}")
        if not (math.isfinite(self.state_weight) and self.state_weight >= 0):
            raise DesignError(f"state_weight must be a finite number >= 0, got {self.state_weight!r}")
        if self.turbulence not in TURBULENCE_LEVELS:
            raise DesignError(f"turbulence must be one of {sorted(TURBULENCE_LEVELS)}, got {self.turbulence!r}")
        if isinstance(self.tuning_evals, bool) or not (isinstance(self.tuning_evals, int) and self.tuning_evals >= 0):
            raise DesignError(f"tuning_evals must be an integer >= 0, got {self.tuning_evals!r}")
        check_tuning_extras(self)


@dataclass(frozen=True)
class LQIOptions(LQGOptions):
    """Options of the LQI baseline: :class:`LQGOptions` plus the integrators.

    Attributes
    ----------
    integral : sequence of str, optional
        Outputs integrated (default :func:`~flightsmc.integral.default_integral_outputs`).
    integral_time_s : float
        τ_i: the integral of output i is weighted by 1/(ȳ_i τ_i)² (an error of ȳ held for τ_i costs
        as much as ȳ itself).
    tracking_time_s : float
        Back-calculation tracking time T_t of the integrators [s] (:mod:`flightsmc.integral`).
    """

    integral: Sequence[str] | str | None = None
    integral_time_s: float = 2.0
    tracking_time_s: float = DEFAULT_TRACKING_TIME_S

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.integral_time_s) and self.integral_time_s > 0):
            raise DesignError(f"integral_time_s must be a finite number > 0 s, got {self.integral_time_s!r}")
        if not (math.isfinite(self.tracking_time_s) and self.tracking_time_s >= 0):
            raise DesignError(f"tracking_time_s must be a finite number >= 0 s, got {self.tracking_time_s!r}")


def input_scales(triple: DesignTriple, given: Mapping[str, float] | None = None) -> np.ndarray:
    """ū per input: ``given``, else a quarter of its range from ``operating_point["input_limits"]``
    (as the flight runner scales its ideal model), else 1."""
    given = _check_map(given, triple.inputs, "input_scale", kind="input")
    limits = triple.operating_point.get("input_limits") or {}
    out = []
    for name in triple.inputs:
        if name in given:
            out.append(given[name])
        elif name in limits:
            lo, hi = (float(v) for v in limits[name])
            out.append(0.25 * (hi - lo) if hi > lo else 1.0)
        else:
            out.append(1.0)
    return np.array(out)


def output_scales(triple: DesignTriple, given: Mapping[str, float] | None = None) -> np.ndarray:
    """ȳ per output: ``given``, else :func:`~flightsmc.ideal_model.unit_scale` of its unit."""
    given = _check_map(given, triple.outputs, "output_scale", kind="output")
    return np.array([given.get(n, unit_scale(triple.units.get(n, ""))) for n in triple.outputs])


def bryson_weights(triple: DesignTriple, options: LQGOptions) -> dict[str, Any]:
    """Q = Cᵀ diag(1/ȳ²) C + q_x I and R = diag(1/ū²) (module docstring), with the scales used."""
    ys = output_scales(triple, options.output_scale)
    us = input_scales(triple, options.input_scale)
    Q = triple.C.T @ np.diag(1.0 / ys**2) @ triple.C + options.state_weight * np.eye(triple.n)
    R = np.diag(1.0 / us**2)
    return {"Q": Q, "R": R, "output_scale": dict(zip(triple.outputs, ys.tolist(), strict=True)),
            "input_scale": dict(zip(triple.inputs, us.tolist(), strict=True)), "state_weight": options.state_weight}


def noise_covariances(triple: DesignTriple, options: LQGOptions, *, us: np.ndarray, ys: np.ndarray
                      ) -> dict[str, Any]:
    """QN = diag(σ_w²) on the inputs (σ_w = ū) and RN = diag(σ_v²) (σ_v = 0.3 ȳ), overridable per signal."""
    w = _check_map(options.process_noise, triple.inputs, "process_noise", kind="input")
    v = _check_map(options.measurement_noise, triple.outputs, "measurement_noise", kind="output")
    sw = np.array([w.get(n, u) for n, u in zip(triple.inputs, us, strict=True)])
    sv = np.array([v.get(n, MEASUREMENT_NOISE_FRACTION * y) for n, y in zip(triple.outputs, ys, strict=True)])
    return {"QN": np.diag(sw**2), "RN": np.diag(sv**2),
            "process_noise": dict(zip(triple.inputs, sw.tolist(), strict=True)),
            "measurement_noise": dict(zip(triple.outputs, sv.tolist(), strict=True))}


def _dlqr(Phi: np.ndarray, Gamma: np.ndarray, Q: np.ndarray, R: np.ndarray, what: str) -> np.ndarray:
    import control

    try:
        K, _, _ = riccati(control.dlqr, Phi, Gamma, Q, R)
    except Exception as exc:  # python-control raises ValueError / LinAlgError / ControlArgument variants
        raise DesignError(f"{what}: no stabilising LQR gain (is (A, B) stabilisable? {exc})") from None
    return np.asarray(K, float)


def _dlqe(Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray, QN: np.ndarray, RN: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """(L, L_c): python-control's predictor gain and the current-estimator gain P Cᵀ(C P Cᵀ + RN)⁻¹."""
    import control

    try:
        L, P, _ = riccati(control.dlqe, Phi, Gamma, C, QN, RN)
    except Exception as exc:
        raise DesignError(f"no Kalman filter: is (A, C) detectable with these outputs? ({exc})") from None
    P = np.asarray(P, float)
    L_c = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    return np.asarray(L, float), L_c


def _poles_info(Phi_cl: np.ndarray, T: float) -> dict[str, Any]:
    z = np.linalg.eigvals(Phi_cl)
    rho = float(np.max(np.abs(z)))
    s = np.log(z.astype(complex)) / T
    return {"closed_loop_poles_z": complex_pairs(np.sort_complex(z)),
            "closed_loop_poles": complex_pairs(np.sort_complex(s)),
            "sampled": {"hz": 1.0 / T, "spectral_radius": rho, "margin": 1.0 - rho}}


def sampled_closed_loop(Phi: np.ndarray, Gamma: np.ndarray, C: np.ndarray, K: np.ndarray, L_c: np.ndarray
                        ) -> np.ndarray:
    """The sampled closed loop of plant and LQG in (x, x̄) (module docstring):

    x⁺ = Φ x - Γ K x̂,  x̄⁺ = (Φ - Γ K) x̂,  x̂ = x̄ + L_c C (x - x̄)."""
    n = Phi.shape[0]
    I = np.eye(n)
    H = np.hstack([L_c @ C, I - L_c @ C])  # x̂ = H [x; x̄]
    return np.vstack([np.hstack([Phi, np.zeros((n, n))]) - Gamma @ K @ H, (Phi - Gamma @ K) @ H])


def _estimator(triple: DesignTriple, opts: LQGOptions, T: float) -> dict[str, Any]:
    Phi, Gamma = zoh(triple.A, triple.B, T)
    weights = bryson_weights(triple, opts)
    noise = noise_covariances(triple, opts, us=np.array(list(weights["input_scale"].values())),
                              ys=np.array(list(weights["output_scale"].values())))
    L, L_c = _dlqe(Phi, Gamma, triple.C, noise["QN"], noise["RN"])
    return {"Phi": Phi, "Gamma": Gamma, "L": L, "L_c": L_c, "weights": weights | noise}


def lqi_gains(triple: DesignTriple, opts: LQGOptions, outs: Sequence[str]) -> dict[str, Any]:
    """The gains of the baseline with Bryson weights from ``opts`` and integrators on ``outs`` (none: LQG).

    Returns ``K`` (m, n), ``K_i`` (m, k), ``L``, ``L_c``, ``Phi``, ``Gamma`` and ``weights`` (with ``Q_a``
    and the integral scales when ``outs`` is not empty).

    Raises
    ------
    DesignError
        On bad scales, or (A, B) not stabilisable / (A, C) not detectable.
    """
    T = 1.0 / opts.controller_hz
    est = _estimator(triple, opts, T)
    Phi, Gamma = est["Phi"], est["Gamma"]
    if not outs:
        K = _dlqr(Phi, Gamma, est["weights"]["Q"], est["weights"]["R"], "lqg")
        return {"K": K, "K_i": np.zeros((triple.m, 0)), "L": est["L"], "L_c": est["L_c"], "Phi": Phi, "Gamma": Gamma,
                "weights": est["weights"]}
    n = triple.n
    idx = triple.index("outputs", list(outs))
    Phi_a, Gamma_a = augmented_discrete_plant(Phi, Gamma, triple.C[idx], T)
    zs = output_scales(triple, opts.output_scale)[idx] * opts.integral_time_s
    Q_a = sla.block_diag(est["weights"]["Q"], np.diag(1.0 / zs**2))
    K_a = _dlqr(Phi_a, Gamma_a, Q_a, est["weights"]["R"], "lqi")
    return {"K": K_a[:, :n], "K_i": K_a[:, n:], "L": est["L"], "L_c": est["L_c"], "Phi": Phi, "Gamma": Gamma,
            "Phi_a": Phi_a, "Gamma_a": Gamma_a,
            "weights": est["weights"] | {"Q_a": Q_a, "integral_scale": dict(zip(outs, zs.tolist(), strict=True)),
                                         "integral_time_s": opts.integral_time_s}}


def _tuned(triple: DesignTriple, opts: LQGOptions, outs: Sequence[str]) -> tuple[LQGOptions, dict[str, Any] | None]:
    """``opts`` with the flight-tuned scales when asked and the triple has a flight condition, and the report."""
    from .flight_tuning import has_flight_condition

    if not (opts.flight_tuning and opts.tuning_evals and has_flight_condition(triple)):
        return opts, None
    from .baseline_tuning import tune_baseline

    return tune_baseline(triple, opts, tuple(outs))


def design_lqg(triple: DesignTriple, options: LQGOptions | None = None) -> SMCDesign:
    """The LQG baseline: discrete LQR (Bryson weights) + current-estimator Kalman filter at ``controller_hz``.

    Returns
    -------
    SMCDesign
        ``method="lqg"`` with matrices ``K`` (m, n), ``L`` (n, p) python-control's ``dlqe`` gain,
        ``L_c`` (n, p) the current-estimator gain, ``Phi``, ``Gamma`` (the ZOH plant); ``gains``
        ``controller_hz``; ``info`` with the closed-loop poles (z-plane and ln z / T), the regulator
        and estimator poles, ``sampled`` = {hz, spectral_radius, margin = 1 - spectral_radius}
        and the weights (and ``flight_tuning`` when tuned).

    Raises
    ------
    DesignError
        On bad options, or (A, B) not stabilisable / (A, C) not detectable.
    """
    opts, tuning = _tuned(triple, options or LQGOptions(), ())
    T = 1.0 / opts.controller_hz
    g = lqi_gains(triple, opts, ())
    Phi, Gamma, K = g["Phi"], g["Gamma"], g["K"]
    info = {"reason": f"baseline: discrete LQR (Bryson weights{', flight-tuned' if tuning else ''}) + Kalman filter "
                      f"fed the applied input, {opts.controller_hz:g} Hz",
            **_poles_info(sampled_closed_loop(Phi, Gamma, triple.C, K, g["L_c"]), T),
            "regulator_poles_z": complex_pairs(np.sort_complex(np.linalg.eigvals(Phi - Gamma @ K))),
            "estimator_poles_z": complex_pairs(np.sort_complex(np.linalg.eigvals(Phi - g["L"] @ triple.C))),
            "weights": g["weights"]} | ({"flight_tuning": tuning} if tuning else {})
    return SMCDesign(method="lqg", triple=triple, analysis=analyze(triple).to_dict(),
                     matrices={"K": K, "L": g["L"], "L_c": g["L_c"], "Phi": Phi, "Gamma": Gamma},
                     gains={"controller_hz": float(opts.controller_hz)},
                     sliding_poles=np.zeros(0, dtype=complex), robustness={}, info=info)


def augmented_discrete_plant(Phi: np.ndarray, Gamma: np.ndarray, C_z: np.ndarray, T: float
                             ) -> tuple[np.ndarray, np.ndarray]:
    """[[Φ, 0], [T C_z, I]] and [[Γ], [0]]: the plant with z_{k+1} = z_k + T C_z x_k, the integrator the
    runtime law runs (:class:`~flightsmc.integral.DiscreteIntegralLaw`)."""
    n, k, m = Phi.shape[0], C_z.shape[0], Gamma.shape[1]
    return (np.block([[Phi, np.zeros((n, k))], [T * C_z, np.eye(k)]]), np.vstack([Gamma, np.zeros((k, m))]))


def design_lqi(triple: DesignTriple, options: LQIOptions | None = None) -> SMCDesign:
    """The LQI baseline: :func:`design_lqg` with integrators on ``options.integral`` (module docstring).

    Returns
    -------
    SMCDesign
        ``method="lqi"`` on the triple augmented with the integrals (:func:`~flightsmc.integral.augment`),
        ``info["integral"]`` the integrated outputs; matrices ``K`` (m, n) on the plant states,
        ``K_i`` (m, k) on the integrals, ``L``, ``L_c``, ``Phi``, ``Gamma`` of the plant; gains
        ``controller_hz`` and ``tracking_time_s``.

    Raises
    ------
    DesignError
        As :func:`design_lqg`; on integrated outputs that are not outputs or cannot be held together.
    """
    opts = options or LQIOptions()
    named = parse_outputs(opts.integral)
    outs = check_integral_outputs(triple, named) if named else default_integral_outputs(triple)
    opts, tuning = _tuned(triple, opts, outs)
    T = 1.0 / opts.controller_hz
    g = lqi_gains(triple, opts, outs)
    Phi, Gamma, K, K_i = g["Phi"], g["Gamma"], g["K"], g["K_i"]
    n, k = triple.n, len(outs)
    C_z = triple.C[triple.index("outputs", list(outs))]
    # Closed loop in (x, z, x̄): the plant part as LQG, the integrators from the measured y.
    L_c, C = g["L_c"], triple.C
    H = np.hstack([L_c @ C, np.zeros((n, k)), np.eye(n) - L_c @ C])  # x̂ = H [x; z; x̄]
    Z = np.hstack([np.zeros((k, n)), np.eye(k), np.zeros((k, n))])
    U = -(K @ H + K_i @ Z)  # u = U [x; z; x̄]
    Phi_cl = np.vstack([np.hstack([Phi, np.zeros((n, k + n))]) + Gamma @ U,
                        np.hstack([T * C_z, np.eye(k), np.zeros((k, n))]),
                        Phi @ H + Gamma @ U])
    K_a = np.hstack([K, K_i])
    info = {"reason": f"baseline: discrete LQR with integrators on {', '.join(outs)} (Bryson weights"
                      f"{', flight-tuned' if tuning else ''}) + Kalman filter fed the applied input, "
                      f"{opts.controller_hz:g} Hz",
            "integral": list(outs),
            **_poles_info(Phi_cl, T),
            "regulator_poles_z": complex_pairs(np.sort_complex(np.linalg.eigvals(g["Phi_a"] - g["Gamma_a"] @ K_a))),
            "estimator_poles_z": complex_pairs(np.sort_complex(np.linalg.eigvals(Phi - g["L"] @ C))),
            "weights": g["weights"]} | ({"flight_tuning": tuning} if tuning else {})
    aug = augment(triple, outs)
    return SMCDesign(method="lqi", triple=aug, analysis=analyze(aug).to_dict(),
                     matrices={"K": K, "K_i": K_i, "L": g["L"], "L_c": L_c, "Phi": Phi, "Gamma": Gamma},
                     gains={"controller_hz": float(opts.controller_hz), "tracking_time_s": float(opts.tracking_time_s)},
                     sliding_poles=np.zeros(0, dtype=complex), robustness={}, info=info)


@dataclass(frozen=True)
class LQGLaw:
    """The discrete LQG / LQI law (module docstring), stepped by its own ``discrete_step``.

    y = [y_plant; z] with k = K_i's columns integrals appended (k = 0 for LQG); x_c = x̄ (n), the
    a-priori estimate of the plant state:

    .. code-block:: text

        x̂  = x̄ + L_c (y_plant - C x̄)
        u  = -K x̂ - K_i z
        x̄⁺ = Φ x̂ + Γ u        (+ Γ excess when a limit clipped: clipped())

    ``s`` is empty: no switching function.
    """

    K: np.ndarray
    K_i: np.ndarray
    L_c: np.ndarray
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    period_s: float
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", self.Phi.shape[0])

    @property
    def m(self) -> int:
        return self.K.shape[0]

    @property
    def p(self) -> int:
        return self.C.shape[0] + self.K_i.shape[1]

    def discrete_step(self, y: np.ndarray, xc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u_k, s, x̄_{k+1}) from y_k and x̄_k.

        Raises
        ------
        SimulationError
            If stepped at another period than the design's.
        """
        if abs(dt - self.period_s) > 1e-6 * self.period_s:
            raise SimulationError(f"the {1.0 / self.period_s:g} Hz LQG law was stepped every {dt:.6g} s; step it "
                                  "through a Controller at its period_s")
        y = np.asarray(y, dtype=float)
        p = self.C.shape[0]
        xhat = xc + self.L_c @ (y[:p] - self.C @ xc)
        u = -self.K @ xhat - self.K_i @ y[p:]
        return u, np.zeros(0), self.Phi @ xhat + self.Gamma @ u

    def clipped(self, xc: np.ndarray, excess: np.ndarray, dt: float) -> np.ndarray:
        """x̄ as if predicted with the applied input u + excess (the estimator fed the applied input)."""
        return xc + self.Gamma @ np.asarray(excess, dtype=float)


def _law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float], method: str,
         k: int) -> LQGLaw:
    try:
        K, L_c, Phi, Gamma = (np.asarray(matrices[name], float) for name in ("K", "L_c", "Phi", "Gamma"))
        K_i = np.asarray(matrices["K_i"], float) if k else np.zeros((K.shape[0], 0))
        hz = float(gains["controller_hz"])
    except KeyError as exc:
        raise DesignError(f"{method} design: {exc.args[0]} is missing from its matrices or gains") from None
    n, m, p = triple.n - k, triple.m, triple.p - k
    shapes = {"K": (m, n), "K_i": (m, k), "L_c": (n, p), "Phi": (n, n), "Gamma": (n, m)}
    for name, M in zip(shapes, (K, K_i, L_c, Phi, Gamma), strict=True):
        if M.shape != shapes[name]:
            raise DesignError(f"{method} design: matrices.{name} is {M.shape[0]}x{M.shape[1]}, expected "
                              f"{shapes[name][0]}x{shapes[name][1]} for its triple (n={n}, m={m}, p={p})")
    if not (math.isfinite(hz) and hz > 0):
        raise DesignError(f"{method} design: gains.controller_hz must be > 0, got {hz}")
    return LQGLaw(K=K, K_i=K_i, L_c=L_c, Phi=Phi, Gamma=Gamma, C=triple.C[:p, :n], period_s=1.0 / hz)


def lqg_law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float]) -> LQGLaw:
    """The runtime law of an ``lqg`` design."""
    return _law(triple, matrices, gains, "lqg", 0)


def lqi_law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float]) -> LQGLaw:
    """The inner runtime law of an ``lqi`` design on its augmented triple [y; z] (the integrals appended
    last by :func:`~flightsmc.integral.augment`); :meth:`SMCDesign.law` wraps it in the integrators."""
    K_i = matrices.get("K_i")
    if K_i is None:
        raise DesignError("lqi design: K_i is missing from its matrices")
    return _law(triple, matrices, gains, "lqi", np.asarray(K_i).shape[1])
