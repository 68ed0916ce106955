"""Linear simulation of a sliding-mode law on nominal and perturbed plants (scipy).

The boundary-layer law of eq. 2.33 has a gain of order ρ/δ near s = 0, which makes the closed
loop stiff; ``LSODA`` switches between non-stiff and stiff (BDF) integration automatically.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from .errors import SimulationError
from .triple import DesignTriple

__all__ = ["LinearRun", "SampledRun", "simulate_linear", "simulate_sampled", "sampled_linear_run", "perturbed_plant",
           "run_metrics"]

#: A state norm this many times the initial one (or 1e6 absolute) counts as divergence.
DIVERGENCE_FACTOR = 1e6


@dataclass(frozen=True)
class LinearRun:
    """Time series of one linear closed-loop run and its metrics.

    Attributes
    ----------
    t : (N,) ndarray
        Time [s].
    x, y, u, s : (N, ·) ndarray
        State, output, input and switching function.
    outputs, inputs : tuple of str
        Signal names.
    delta : float
        Boundary-layer constant of the law.
    metrics : dict
        See :func:`run_metrics`.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    s: np.ndarray
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    delta: float
    metrics: dict[str, Any]


def perturbed_plant(triple: DesignTriple, *, fraction: float, seed: int,
                    matched_only: bool = False) -> DesignTriple:
    """A copy of ``triple`` with every entry of A and B scaled by an independent factor in
    [1 - fraction, 1 + fraction] (uniform, seeded).

    With ``matched_only`` the perturbation of A is projected onto range(B) (matched
    uncertainty); otherwise it is general (matched and unmatched).
    """
    rng = np.random.default_rng(seed)
    dA = triple.A * rng.uniform(-fraction, fraction, triple.A.shape)
    dB = triple.B * rng.uniform(-fraction, fraction, triple.B.shape)
    if matched_only:
        P = triple.B @ np.linalg.pinv(triple.B)
        dA = P @ dA
    return triple.with_matrices(A=triple.A + dA, B=triple.B + dB)


def run_metrics(t: np.ndarray, y: np.ndarray, u: np.ndarray, s: np.ndarray, *, delta: float,
                diverged: bool, settle_band: float = 0.02) -> dict[str, Any]:
    """Metrics of a regulation run.

    Returns
    -------
    dict
        ``diverged``; ``y0_norm`` and ``y_final_norm`` (‖y‖ at start and end);
        ``reach_time_s``: first time ‖s‖ ≤ δ (None if never); ``settling_time_s``: time after
        which ‖y‖ stays within ``settle_band`` × max ‖y‖ (None if it never does);
        ``u_peak``: max |u_i|; ``s_final_norm``.
    """
    y_norm = np.linalg.norm(y, axis=1)
    s_norm = np.linalg.norm(s, axis=1)
    inside = np.nonzero(s_norm <= delta)[0]
    reach = float(t[inside[0]]) if inside.size else None
    band = settle_band * max(float(np.max(y_norm)), 1e-300)
    outside = np.nonzero(y_norm > band)[0]
    if diverged:
        settle = None
    elif outside.size == 0:
        settle = float(t[0])
    elif outside[-1] + 1 < t.size:
        settle = float(t[outside[-1] + 1])
    else:
        settle = None
    return {
        "diverged": bool(diverged),
        "y0_norm": float(y_norm[0]),
        "y_final_norm": float(y_norm[-1]),
        "reach_time_s": reach,
        "settling_time_s": settle,
        "u_peak": float(np.max(np.abs(u))) if u.size else 0.0,
        "s_final_norm": float(s_norm[-1]),
        "boundary_layer": float(delta),
        "duration_s": float(t[-1] - t[0]),
    }


#: Evaluations of the closed-loop right-hand side after which a simulation is abandoned (a few
#: seconds of work; a nominal run needs a few thousand, delta = 1e-9 about 10^4).
MAX_EVALUATIONS = 200_000


#: Most controller periods a sampled simulation steps through (a few minutes of work at most).
MAX_SAMPLED_STEPS = 2_000_000


class _BudgetExceededError(Exception):
    def __init__(self, t: float) -> None:
        self.t = t


def simulate_linear(law: Any, plant: DesignTriple, x0: Any, *, duration: float = 10.0,
                    n_samples: int = 2001, rtol: float = 1e-7, atol: float = 1e-10,
                    max_evaluations: int = MAX_EVALUATIONS) -> LinearRun:
    """Simulate ẋ = A x + B u, y = C x under ``law`` (a :class:`~flightsmc.smc.laws.ControlLaw`).

    Parameters
    ----------
    law : ControlLaw
        E.g. ``design.law()``.
    plant : DesignTriple
        Nominal or perturbed plant with the design's number of inputs and outputs.
    x0 : array_like, shape (n,)
        Initial plant state (deviation from trim).
    duration : float
        Simulated time [s].
    n_samples : int
        Samples of the returned time series.
    max_evaluations : int
        Bound on the work: the integration stops with an error after this many evaluations of
        the closed loop (a discontinuous or nearly discontinuous law, delta -> 0, is otherwise
        stepped through indefinitely).

    A discrete-time law (``discrete_step``, e.g. the LQG baselines) is run sampled at its own period
    (:func:`simulate_sampled`) and reported on the same sample grid.

    Raises
    ------
    SimulationError
        If the plant does not match the law or x0 has the wrong size or is not finite, or the
        integration exceeds ``max_evaluations``.
    """
    if getattr(law, "discrete_step", None) is not None:
        return _sampled_as_linear_run(law, plant, x0, duration=duration)
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.size != plant.n or not np.all(np.isfinite(x0)):
        raise SimulationError(f"x0: expected {plant.n} finite numbers (one per state "
                              f"{list(plant.states)}), got {x0.tolist()}")
    if (law.m, law.p) != (plant.m, plant.p):
        raise SimulationError(f"the law has {law.m} inputs and {law.p} outputs but the plant has "
                              f"{plant.m} and {plant.p}: simulate with the triple it was designed for")
    if not (np.isfinite(duration) and duration > 0):
        raise SimulationError(f"duration must be > 0 s, got {duration}")
    A, B, C = plant.A, plant.B, plant.C
    n, nc = plant.n, law.n_xc
    limit = DIVERGENCE_FACTOR * max(float(np.linalg.norm(x0)), 1.0)

    evaluations = [0]

    def rhs(_t: float, z: np.ndarray) -> np.ndarray:
        evaluations[0] += 1
        if evaluations[0] > max_evaluations:
            raise _BudgetExceededError(_t)
        x, xc = z[:n], z[n:]
        y = C @ x
        u = law.u(y, xc)
        return np.concatenate([A @ x + B @ u, law.xc_dot(y, xc)])

    def blow_up(_t: float, z: np.ndarray) -> float:
        return limit - float(np.linalg.norm(z[:n]))

    blow_up.terminal = True  # type: ignore[attr-defined]
    z0 = np.concatenate([x0, np.zeros(nc)])
    t_eval = np.linspace(0.0, duration, n_samples)
    try:
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging run is reported as diverged
            sol = solve_ivp(rhs, (0.0, duration), z0, method="LSODA", t_eval=t_eval, rtol=rtol, atol=atol,
                            events=blow_up)
    except _BudgetExceededError as exc:
        raise SimulationError(
            f"the simulation needed more than {max_evaluations} evaluations of the closed loop by t = {exc.t:.4g} s "
            f"of {duration:g} s: the law is too stiff to integrate (boundary layer delta = "
            f"{getattr(law, 'delta', '?')}); raise gains.delta or shorten the duration") from None
    diverged = sol.status != 0 or (sol.t_events[0].size > 0) or not np.all(np.isfinite(sol.y))
    t = sol.t
    X = sol.y[:n].T
    XC = sol.y[n:].T
    Y = X @ C.T
    U = np.array([law.u(Y[i], XC[i]) for i in range(t.size)]).reshape(t.size, plant.m)
    S = np.array([law.s(Y[i], XC[i]) for i in range(t.size)]).reshape(t.size, -1)  # σ of an observer law: p wide
    delta = float(getattr(law, "delta", 0.0))
    metrics = run_metrics(t, Y, U, S, delta=delta, diverged=bool(diverged))
    return LinearRun(t=t, x=X, y=Y, u=U, s=S, outputs=plant.outputs, inputs=plant.inputs,
                     delta=delta, metrics=metrics)


@dataclass(frozen=True)
class SampledRun:
    """Time series of a sampled-data linear run (one row per controller period).

    Attributes
    ----------
    t : (N,) ndarray
    x, y : (N, n), (N, p) ndarray
        Plant state and measured output at the sampling instants.
    u_demand, u : (N, m) ndarray
        The law's demand and the input applied over the following period (after the limits).
    xc : (N, n_xc) ndarray
        The law's state at the sampling instants.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    u_demand: np.ndarray
    u: np.ndarray
    xc: np.ndarray


def simulate_sampled(law: Any, plant: DesignTriple, x0: Any, *, dt: float, duration: float,
                     u_min: Any = None, u_max: Any = None, input_disturbance: Any = None,
                     output_disturbance: Any = None, state_disturbance: Any = None,
                     feed_applied: bool = True, xc0: Any = None) -> SampledRun:
    """Sampled-data run of ``law`` on ẋ = A x + B (u + d_u) + d_x, y = C x + d_y (exact ZOH).

    The law runs in a :class:`~flightsmc.smc.laws.Controller` at period ``dt`` (a discrete law
    steps itself; a continuous one is held and its state integrated), as in the flight runner: the
    demand is clipped to [``u_min``, ``u_max``] and, with ``feed_applied``, the law hears of the
    clipped part (``Controller.clipped``: anti-windup, the estimator fed the applied input). Here
    the law's output is the plant input (+ sign), so it hears ``applied - demand``: what the plant
    received beyond its output, as the flight runner's ``demand - command`` is for a law whose
    output enters with a minus sign (u = u0 + U_ff - u_e).

    Parameters
    ----------
    law : ControlLaw
    plant : DesignTriple
    x0 : (n,) array_like
    dt, duration : float
        Controller period and simulated time [s].
    u_min, u_max : (m,) array_like, optional
        Position limits on the applied input (deviations).
    input_disturbance, state_disturbance, output_disturbance : array_like, optional
        Constant d_u (m,), d_x (n,) and d_y (p,).
    xc0 : (n_xc,) array_like, optional
        The law's initial state (zeros by default).

    Raises
    ------
    SimulationError
        If the plant does not match the law, or x0 or dt are invalid.
    """
    from scipy.linalg import expm

    from .smc.laws import Controller

    x = np.asarray(x0, dtype=float).ravel()
    if x.size != plant.n or not np.all(np.isfinite(x)):
        raise SimulationError(f"x0: expected {plant.n} finite numbers (one per state {list(plant.states)})")
    if (law.m, law.p) != (plant.m, plant.p):
        raise SimulationError(f"the law has {law.m} inputs and {law.p} outputs but the plant has "
                              f"{plant.m} and {plant.p}")
    if not (np.isfinite(dt) and dt > 0 and np.isfinite(duration) and duration > 0):
        raise SimulationError(f"dt and duration must be > 0 s, got {dt} and {duration}")
    n, m = plant.n, plant.m
    d_u = np.zeros(m) if input_disturbance is None else np.asarray(input_disturbance, float)
    d_x = np.zeros(n) if state_disturbance is None else np.asarray(state_disturbance, float)
    d_y = np.zeros(plant.p) if output_disturbance is None else np.asarray(output_disturbance, float)
    lo = np.full(m, -np.inf) if u_min is None else np.asarray(u_min, float)
    hi = np.full(m, np.inf) if u_max is None else np.asarray(u_max, float)
    M = np.zeros((n + m + 1, n + m + 1))
    M[:n, :n], M[:n, n:n + m], M[:n, -1] = plant.A, plant.B, d_x
    E = expm(M * dt)
    Phi, Gamma, w = E[:n, :n], E[:n, n:n + m], E[:n, -1]
    ctrl = Controller(law, dt)
    if xc0 is not None:
        ctrl.xc = np.asarray(xc0, dtype=float).reshape(law.n_xc).copy()
    steps = int(round(duration / dt))
    rows: list[tuple[np.ndarray, ...]] = []
    for _ in range(steps + 1):
        y = plant.C @ x + d_y
        xc = ctrl.xc.copy()
        demand, _s = ctrl.step(y)
        applied = np.clip(demand, lo, hi)
        if feed_applied and np.any(applied != demand):
            ctrl.clipped(applied - demand)
        rows.append((x, y, demand, applied, xc))
        x = Phi @ x + Gamma @ (applied + d_u) + w
    cols = [np.array([r[i] for r in rows]) for i in range(5)]
    return SampledRun(t=np.arange(steps + 1) * dt, x=cols[0], y=cols[1], u_demand=cols[2], u=cols[3],
                      xc=cols[4].reshape(steps + 1, law.n_xc))


def sampled_linear_run(law: Any, plant: DesignTriple, x0: Any, *, hz: float, duration: float = 10.0) -> LinearRun:
    """:func:`simulate_sampled` at ``hz`` (no limits, no disturbances) as a :class:`LinearRun`: the law as the
    runners fly it, for comparison with :func:`simulate_linear`'s continuous run.

    The series are at the sampling instants, s from (y_k, x_c,k); the metrics are :func:`run_metrics`'s
    plus ``controller_hz`` (``reach_time_s`` None for a law without a switching function).

    Raises
    ------
    SimulationError
        As :func:`simulate_sampled`, and on a rate that is not a number > 0 Hz.
    """
    if not (np.isfinite(hz) and hz > 0):
        raise SimulationError(f"controller rate must be a number > 0 Hz, got {hz}")
    if hz * duration > MAX_SAMPLED_STEPS:  # bounded work, refused before it starts
        raise SimulationError(f"{hz:g} Hz for {duration:g} s is {hz * duration:.3g} steps, above the limit of "
                              f"{MAX_SAMPLED_STEPS:g}; lower the rate or the duration")
    run = simulate_sampled(law, plant, x0, dt=1.0 / float(hz), duration=duration)
    scale = max(float(np.linalg.norm(run.x[0])), 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        peak = float(np.max(np.linalg.norm(run.x, axis=1)))
    diverged = not (np.isfinite(peak) and peak <= DIVERGENCE_FACTOR * scale)
    s_of = getattr(law, "s", None)  # a discrete-time baseline has no switching function
    S = np.zeros((run.t.size, 0)) if s_of is None else np.array(
        [np.asarray(s_of(y, xc), dtype=float).ravel() for y, xc in zip(run.y, run.xc, strict=True)]
    ).reshape(run.t.size, -1)
    delta = float(getattr(law, "delta", 0.0))
    metrics = run_metrics(run.t, run.y, run.u, S, delta=delta, diverged=diverged)
    if S.shape[1] == 0:
        metrics["reach_time_s"] = None  # no switching function
    metrics["controller_hz"] = float(hz)
    return LinearRun(t=run.t, x=run.x, y=run.y, u=run.u, s=S, outputs=plant.outputs, inputs=plant.inputs,
                     delta=delta, metrics=metrics)


def _sampled_as_linear_run(law: Any, plant: DesignTriple, x0: Any, *, duration: float) -> LinearRun:
    """:func:`sampled_linear_run` of a discrete-time law at its own period."""
    return sampled_linear_run(law, plant, x0, hz=1.0 / float(law.period_s), duration=duration)
