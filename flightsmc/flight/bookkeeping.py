"""The bookkeeping of a closed-loop run, one for both runners, and the :class:`FlightRun` it ends in.

The Python runner (:func:`~flightsmc.flight.closed_loop.fly`) and the runner of an exported JSBSim
system (:func:`~flightsmc.flight.jsbsim_runner.fly_jsbsim_xml`) keep a :class:`RunBook`: every controller
step flown, the inputs a limit clipped at that step (:mod:`flightsmc.flight.limits`: fractions over the
steps flown), the first step with ‖s‖ ≤ δ, the recorded samples (every ``sample_every``-th step) and the
events; :meth:`RunBook.flight_run` turns them into the run's time series and metrics
(:func:`flight_metrics`). What a runner reads from JSBSim for the record is named here too
(:data:`FLIGHT_PROPERTIES`, :data:`RECORDED_FLIGHT_DATA`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..defaults import FPS_PER_KT
from ..ideal_model import unit_scale
from ..linear_sim import run_metrics
from ..record import RunRecord
from .config import FlightSetup
from .limits import LimitLog, classify_limits

__all__ = ["FLIGHT_PROPERTIES", "RECORDED_FLIGHT_DATA", "STEADY_WINDOW_S", "FlightRun", "RunBook",
           "euler_to_quaternion", "flight_metrics"]

#: The steady-state error is the mean tracking error over this last part of a run [s].
STEADY_WINDOW_S = 10.0
#: Flight data recorded at every sample (the last three integrate the position).
RECORDED_FLIGHT_DATA = ("alpha_deg", "beta_deg", "nz_g", "vt_fps", "phi", "theta", "psi", "vn", "ve", "vd")

FLIGHT_PROPERTIES = {
    "alpha_deg": "aero/alpha-deg",
    "beta_deg": "aero/beta-deg",
    "nz_g": "accelerations/Nz",
    "vt_fps": "velocities/vt-fps",
    "agl_ft": "position/h-agl-ft",
    "phi": "attitude/phi-rad",
    "theta": "attitude/theta-rad",
    "psi": "attitude/psi-rad",
    "vn": "velocities/v-north-fps",
    "ve": "velocities/v-east-fps",
    "vd": "velocities/v-down-fps",
    "p": "velocities/p-rad_sec",
    "q": "velocities/q-rad_sec",
    "r": "velocities/r-rad_sec",
    "h_ft": "position/h-sl-ft",
}


@dataclass(frozen=True)
class FlightRun:
    """A closed-loop JSBSim run: time series (deviation coordinates), events and metrics."""

    t: np.ndarray
    y: np.ndarray
    y_ideal: np.ndarray
    u: np.ndarray
    u_demand: np.ndarray
    s: np.ndarray
    flight: Mapping[str, np.ndarray]
    position_ft: np.ndarray
    quaternion_xyzw: np.ndarray
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]
    limits: Mapping[str, tuple[float, float]]
    delta: float
    events: tuple[tuple[float, str, str], ...]
    end_reason: str
    metrics: Mapping[str, Any]
    flight_point: str
    saturation_intervals: tuple[tuple[str, float, float], ...] = ()
    position_limited: np.ndarray | None = None
    rate_limited: np.ndarray | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    #: The pilot's command per tracked output at the recorded samples (the reference the ideal model is driven with,
    #: deviation from trim, design units); empty without an ideal model.
    commands: Mapping[str, np.ndarray] = field(default_factory=dict)
    #: Rate limit of each input [1/s] (inputs without a finite one are left out).
    rate_limits: Mapping[str, float] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """True when the run completed its duration without diverging."""
        return self.end_reason == "completed"

    def record(self, title: str, properties: Mapping[str, Any] | None = None, *,
               acceptable_rms: Mapping[str, float] | None = None, loop_page: np.ndarray | None = None) -> RunRecord:
        """The Rerun record of this run (see :mod:`flightsmc.record`), named ``title``; ``properties``
        (aircraft, channel, design point, method, seed ...) are recorded with the flight point,
        ``acceptable_rms`` (per output, design units) is drawn as a band on the error plots and ``loop_page``
        (:func:`flightsmc.loop_page.loop_page`) is shown on a tab of its own."""
        flags = {"position_limited": self.position_limited, "rate_limited": self.rate_limited}
        return RunRecord(
            t=self.t,
            outputs={n: self.y[:, i] for i, n in enumerate(self.outputs)},
            ideal={n: self.y_ideal[:, i] for i, n in enumerate(self.outputs)},
            inputs={n: self.u[:, i] for i, n in enumerate(self.inputs)},
            demands={n: self.u_demand[:, i] for i, n in enumerate(self.inputs)},
            limits=self.limits, s=self.s, delta=self.delta, flight=self.flight,
            position_ft=self.position_ft, quaternion_xyzw=self.quaternion_xyzw, events=self.events, title=title,
            units=self.units, metrics=self.metrics, commands=self.commands, rate_limits=self.rate_limits,
            properties={"flight_point": self.flight_point, **(properties or {})},
            acceptable_rms={o: float(v) for o, v in (acceptable_rms or {}).items() if o in self.outputs},
            loop_page=loop_page,
            **{key: {} if f is None else {n: f[:, i] for i, n in enumerate(self.inputs)} for key, f in flags.items()},
        )


def euler_to_quaternion(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of the 3-2-1 Euler angles [rad] (body attitude in NED)."""
    cr, sr = np.cos(phi / 2), np.sin(phi / 2)
    cp, sp = np.cos(theta / 2), np.sin(theta / 2)
    cy, sy = np.cos(psi / 2), np.sin(psi / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.stack([x, y, z, w], axis=-1)

class RunBook:
    """What one run keeps while it flies (both runners), and its :class:`FlightRun` at the end.

    Per controller step ``k`` (time ``k T``) the runner sets :attr:`steps_flown` once the step passed the
    divergence checks, calls :meth:`clipped` when a limit changed the demand, :meth:`check_layer` with the
    switching function, and :meth:`sample` on the recorded steps (``k % every == 0``). A runner that
    reads the limits after the flight gives them to :meth:`limits_from` instead.

    Parameters
    ----------
    setup : FlightSetup
        The flight as :func:`~flightsmc.flight.closed_loop.prepare_flight` set it up (trim inputs, limits,
        controller period, the ideal model's output at every step, the tracked outputs).
    triple : DesignTriple
        The flown plant (signal names, units, m and p).
    label : str
        The flight point the run starts at (first event).
    law : ControlLaw
        The law flown; its ``delta`` is the boundary layer's width δ (``gains["delta"]`` for a law
        without one, 0 without either).
    gains : mapping
        The design's gains.
    every : int
        Record every ``every``-th step.
    """

    def __init__(self, setup: FlightSetup, triple: Any, label: str, *, law: Any, gains: Mapping[str, float],
                 every: int) -> None:
        self.triple, self.label, self.T, self.Y_m, self.tracked = triple, label, setup.T, setup.Y_m, setup.tracked
        self.u0, self.lo, self.hi, self.rate = setup.u0, setup.lo, setup.hi, setup.rate
        #: The pilot's command per tracked output at every step (setup.R's columns follow the ideal model's outputs).
        self._reference = {} if setup.model is None else dict(zip(setup.model.tracked, np.asarray(setup.R).T,
                                                                  strict=True))
        self.delta, self.every = float(getattr(law, "delta", gains.get("delta", 0.0))), every
        self.events: list[tuple[float, str, str]] = [(0.0, "INFO", f"start at {label}")]
        self.end_reason = "completed"
        #: The :data:`RECORDED_FLIGHT_DATA` of the frame that ended a departed or diverged run (not a recorded step,
        #: but part of its peaks).
        self.ending_frame: list[float] | None = None
        self.other_axes: Mapping[str, Any] | None = None  # what flew the inputs no design flies (flight.axes)
        self.steps_flown = 0
        self.reached = False
        self._u0, self._lo, self._hi = self.u0.tolist(), self.lo.tolist(), self.hi.tolist()
        self._clipped: list[tuple[int, int, bool, bool, float]] = []
        self._limits: LimitLog | None = None
        self._rows: list[tuple] = []

    def clipped(self, k: int, demand: Sequence[float], cmd: Sequence[float]) -> None:
        """Step ``k``'s command ``cmd`` is not its ``demand``: note which limit held each input
        (:mod:`flightsmc.flight.limits`: position-limited when clip(d, lo, hi) != d, rate-limited when
        the command is not clip(d, lo, hi))."""
        for i, (d, c) in enumerate(zip(demand, cmd, strict=True)):
            if c != d:
                within = min(max(d, self._lo[i]), self._hi[i])
                self._clipped.append((k, i, within != d, c != within, d - self._u0[i]))

    def limits_from(self, demand: np.ndarray, cmd: np.ndarray) -> None:
        """The limits of every step flown at once from its demands and commands (steps × inputs,
        absolute), for a runner that reads them after the flight."""
        position, rate_limited = classify_limits(demand, cmd, self.lo, self.hi)
        self._limits = LimitLog(t=np.arange(len(demand)) * self.T, position=position, rate=rate_limited,
                                demand=demand - self.u0, inputs=self.triple.inputs, lo=self.lo - self.u0,
                                hi=self.hi - self.u0, rate_per_s=self.rate)

    def check_layer(self, t: float, s: Sequence[float]) -> None:
        """The event of the first time ‖s‖ ≤ δ (a law without s, the LQG baselines, has none)."""
        if not self.reached and len(s) and math.sqrt(math.fsum(v * v for v in s)) <= self.delta:
            self.reached = True
            self.events.append((t, "INFO", f"||s|| entered the boundary layer (delta={self.delta:g})"))

    def sample(self, t: float, k: int, dy: Sequence[float], cmd: Sequence[float], demand: Sequence[float],
               s: Sequence[float], flight: Sequence[float]) -> None:
        """Record step ``k`` at time ``t``: outputs (deviation), command and demand (absolute), s and
        the :data:`RECORDED_FLIGHT_DATA`."""
        self._rows.append((t, dy, k, cmd, demand, s, flight))

    def limit_log(self) -> LimitLog:
        """The limits of the steps flown."""
        if self._limits is not None:
            return self._limits
        return LimitLog.from_sparse(self.steps_flown, self.T, self._clipped, self.triple.inputs,
                                    self.lo - self.u0, self.hi - self.u0, self.rate)

    def flight_run(self) -> FlightRun:
        """The :class:`FlightRun` of the steps recorded, with its metrics."""
        triple, rows, u0 = self.triple, self._rows, self.u0
        n_rec = len(rows)
        fl = np.array([r[6] for r in rows]).reshape(n_rec, len(RECORDED_FLIGHT_DATA))
        # Position: rectangle rule on the NED velocities over each recorded interval.
        vel = fl[:, -3:]
        pos = (np.vstack([np.zeros((1, 3)), np.cumsum(vel[:-1] * (self.every * self.T), axis=0)]) if n_rec
               else np.zeros((0, 3)))
        ks = np.array([r[2] for r in rows], int)
        t = np.array([r[0] for r in rows])
        y = np.array([r[1] for r in rows]).reshape(n_rec, triple.p)
        y_m = self.Y_m[ks].reshape(n_rec, triple.p)
        u = np.array([r[3] for r in rows]).reshape(n_rec, triple.m) - u0
        demand = np.array([r[4] for r in rows]).reshape(n_rec, triple.m) - u0
        S = np.array([r[5] for r in rows]).reshape(n_rec, -1) if n_rec else np.zeros((0, triple.m))
        limits = self.limit_log()
        end_reason, delta = self.end_reason, self.delta
        t_end = float(t[-1]) if t.size else 0.0
        events = sorted([*self.events, *limits.events(),
                         (t_end, "INFO" if end_reason == "completed" else "ERROR", f"end of run: {end_reason}")],
                        key=lambda e: e[0])
        data = {key: fl[:, i] for i, key in enumerate(RECORDED_FLIGHT_DATA)}
        flight = flight_data(data, pos, outputs=triple.outputs)
        quat = euler_to_quaternion(data["phi"], data["theta"], data["psi"])
        lims = {n: (float(limits.lo[i]), float(limits.hi[i])) for i, n in enumerate(triple.inputs)}
        metrics = flight_metrics(t, y, y_m, u, S, triple=triple, delta=delta, end_reason=end_reason,
                                 sat_fraction=limits.saturation_fraction(), limits=lims)
        activity = {n: v["chattering_per_s"] for n, v in metrics["control"].items()}
        metrics["inputs"] = {n: v | {"activity": activity[n]} for n, v in limits.fractions().items()}
        if self.ending_frame is not None:
            fl = np.vstack([fl, np.asarray(self.ending_frame, float).reshape(1, -1)])
        peak = {key: fl[:, i] for i, key in enumerate(RECORDED_FLIGHT_DATA)}
        metrics["flight_peaks"] = {
            "phi_deg": _peak(np.degrees(peak["phi"])), "theta_deg": _peak(np.degrees(peak["theta"])),
            "alpha_deg": _peak(peak["alpha_deg"]), "nz_g": _peak(peak["nz_g"])}
        metrics["tracked"] = list(self.tracked)
        metrics["controller_hz"] = 1.0 / self.T
        if self.other_axes is not None:
            metrics["other_axes"] = dict(self.other_axes)
        return FlightRun(t=t, y=y, y_ideal=y_m, u=u, u_demand=demand, s=S, flight=flight, position_ft=pos,
                         quaternion_xyzw=quat, outputs=triple.outputs, inputs=triple.inputs, limits=lims,
                         delta=delta, events=tuple(events), end_reason=end_reason, metrics=metrics,
                         flight_point=self.label, saturation_intervals=limits.intervals(t_end),
                         position_limited=limits.position[ks] if ks.size else np.zeros((0, triple.m), bool),
                         rate_limited=limits.rate[ks] if ks.size else np.zeros((0, triple.m), bool),
                         units=dict(triple.units), commands={n: r[ks] for n, r in self._reference.items()},
                         rate_limits={n: float(r) for n, r in zip(triple.inputs, self.rate, strict=True)
                                      if np.isfinite(r)})


def flight_data(data: Mapping[str, np.ndarray], position_ft: np.ndarray, *, outputs: Sequence[str]
                ) -> dict[str, np.ndarray]:
    """The recorded flight data of a run from its :data:`RECORDED_FLIGHT_DATA` samples and integrated NED position:
    alpha, beta, n_z, true airspeed and ground speed, bank angle, pitch attitude, the heading's change since the
    start (unwrapped: no jump at north), the flight-path angle γ = asin(-v_down / |v|) and the altitude change; an
    angle the channel measures (``beta``, ``phi``, ``theta``)
    is left to its output plot rather than drawn twice."""
    speed = np.sqrt(data["vn"] ** 2 + data["ve"] ** 2 + data["vd"] ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        gamma = np.degrees(np.arcsin(np.clip(-data["vd"] / speed, -1.0, 1.0)))
    flight = {"alpha_deg": data["alpha_deg"], "beta_deg": data["beta_deg"], "nz_g": data["nz_g"],
              "airspeed_kts": data["vt_fps"] / FPS_PER_KT,
              "groundspeed_kts": np.hypot(data["vn"], data["ve"]) / FPS_PER_KT,
              "phi_deg": np.degrees(data["phi"]), "theta_deg": np.degrees(data["theta"]),
              "heading_change_deg": np.degrees(np.unwrap(data["psi"] - data["psi"][0])) if len(data["psi"])
              else np.zeros(0), "gamma_deg": gamma,
              "altitude_change_ft": -np.asarray(position_ft, dtype=float)[:, 2] if len(position_ft) else np.zeros(0)}
    for angle in ("beta", "phi", "theta"):
        if angle in outputs:
            del flight[f"{angle}_deg"]
    return flight


def _peak(x: np.ndarray) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def flight_metrics(t: np.ndarray, Y: np.ndarray, YM: np.ndarray, U: np.ndarray, S: np.ndarray, *, triple: Any,
                   delta: float, end_reason: str, sat_fraction: float,
                   limits: Mapping[str, tuple[float, float]]) -> dict[str, Any]:
    """Metrics of a flight: per-output tracking RMS and peak, time into the boundary layer,
    settling time, control usage, saturation fraction and a chattering measure.

    The chattering measure of an input is its total variation per second divided by its range
    (1/s): a smooth manoeuvre scores well under 1, a bang-bang limit cycle many times more.
    ``boundary_layer_fraction`` is the fraction of samples after ‖s‖ first reached δ during
    which it stayed at or below δ. ``steady_state_error`` is the mean of y - y_m over the last
    :data:`STEADY_WINDOW_S` seconds, per output.
    """
    E = Y - YM
    duration = float(t[-1] - t[0]) if t.size > 1 else 0.0
    scales = np.array([unit_scale(triple.units.get(n, "")) for n in triple.outputs])
    base = run_metrics(t, E / scales, U, S, delta=delta, diverged=end_reason != "completed") if t.size else {}
    per_output = {}
    for i, name in enumerate(triple.outputs):
        per_output[name] = {"rms": float(np.sqrt(np.mean(E[:, i] ** 2))) if t.size else None,
                            "peak": float(np.max(np.abs(E[:, i]))) if t.size else None}
    per_input = {}
    for i, name in enumerate(triple.inputs):
        span = limits[name][1] - limits[name][0]
        tv = float(np.sum(np.abs(np.diff(U[:, i])))) if t.size > 1 else 0.0
        per_input[name] = {"rms": float(np.sqrt(np.mean(U[:, i] ** 2))) if t.size else None,
                           "peak": float(np.max(np.abs(U[:, i]))) if t.size else None,
                           "chattering_per_s": tv / span / duration if duration > 0 and span > 0 else 0.0}
    last = t >= (t[-1] - STEADY_WINDOW_S) if t.size else np.zeros(0, bool)
    steady = {name: float(np.mean(-E[last, i])) if t.size else None for i, name in enumerate(triple.outputs)}
    s_norm = np.linalg.norm(S, axis=1) if t.size else np.zeros(0)
    inside = np.nonzero(s_norm <= delta)[0] if S.size else np.zeros(0, int)  # a law without s has no layer
    bl_fraction = float(np.mean(s_norm[inside[0]:] <= delta)) if inside.size else 0.0
    return {
        "end_reason": end_reason,
        "stable": end_reason == "completed",
        "boundary_layer_fraction": bl_fraction,
        "s_rms": float(np.sqrt(np.mean(s_norm**2))) if t.size else None,
        "duration_s": duration,
        "tracking": per_output,
        "steady_state_error": steady,
        "control": per_input,
        "reach_time_s": base.get("reach_time_s") if S.size else None,
        "settling_time_s": base.get("settling_time_s"),
        "saturation_fraction": float(sat_fraction),
        "chattering_per_s": max((v["chattering_per_s"] for v in per_input.values()), default=0.0),
    }
