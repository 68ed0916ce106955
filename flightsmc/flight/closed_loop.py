"""Closed-loop flight: a sliding-mode controller flies the nonlinear JSBSim model from a trim point.

The controller runs at its own rate with zero-order hold (JSBSim keeps its own dt) in deviation
coordinates about the trim the aircraft is flown from: it reads y - y0 and writes u0 + u, with u
clipped to each input's limits and rate limits. Pilot commands are followed through an ideal model
(model following of the output error, thesis §7.3.1, :mod:`flightsmc.ideal_model`):
u = L_x x_m + L_r r - u_e, with u_e the design's law on e_y = y_m - (y - y0).

A run ends early, with the reason in :attr:`FlightRun.end_reason`, on NaN, α or load factor out of
range, or ground contact; it never raises from inside the loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from operator import add, mul, sub
from typing import Any

import numpy as np

from ..defaults import FPS_PER_KT
from ..errors import SimulationError
from ..ideal_model import IdealModel, lqr_ideal_model, unit_scale
from ..linear_sim import run_metrics
from ..record import RunRecord
from ..safe_io import controller_frames
from ..smc.laws import Controller
from ..smcdesign import SMCDesign
from .aircraft import Aircraft, load_aircraft
from .fdm import Session, trimmed_session
from .limits import LimitLog
from .mass import apply_mass_change
from .trim import TrimPoint

__all__ = ["Command", "Turbulence", "Gust", "FlightConfig", "FlightRun", "FlightSetup", "fly", "prepare_flight",
           "apply_flight_settings", "ideal_trajectory", "euler_to_quaternion", "ComplementaryAirspeed"]

_TURB_TYPES = {"culp": 2, "dryden": 3, "tustin": 4}

#: Named turbulence levels: (MIL-F-8785C severity index, wind at 20 ft [ft/s]).
TURBULENCE_PRESETS = {"light": (3, 15.0), "moderate": (4, 30.0), "severe": (6, 45.0)}


@dataclass(frozen=True)
class Command:
    """A pilot-style demand on one output (deviation from trim, in that output's unit).

    ``kind="step"``: ``amplitude`` from ``start_s`` on. ``kind="doublet"``: +amplitude for
    ``width_s``, then -amplitude for ``width_s``, then 0.
    """

    output: str
    kind: str = "step"
    amplitude: float = 0.0
    start_s: float = 1.0
    width_s: float = 2.0

    def __post_init__(self) -> None:
        if self.kind not in ("step", "doublet"):
            raise SimulationError(f"command kind must be 'step' or 'doublet', got {self.kind!r}")
        if not (math.isfinite(self.amplitude) and self.width_s > 0 and self.start_s >= 0):
            raise SimulationError(f"command on {self.output!r}: need a finite amplitude, width_s > 0, start_s >= 0")

    @classmethod
    def parse(cls, text: str) -> Command:
        """``OUT=step:AMP[@START]`` or ``OUT=doublet:AMP[@START[/WIDTH]]`` (START default 1 s, WIDTH 2 s).

        ``q=doublet:0.05@2/3`` is +0.05 for 3 s then -0.05 for 3 s from t = 2 s; ``V=step:10@15`` a
        10-unit step at 15 s.

        Raises
        ------
        SimulationError
            Naming the part that does not parse.
        """
        form = "OUT=step:AMP[@START] or OUT=doublet:AMP[@START[/WIDTH]], e.g. q=doublet:0.05@2/3 or V=step:10@15"
        out, eq, rest = text.partition("=")
        kind, colon, spec = rest.partition(":")
        if not (eq and colon and out.strip() and kind.strip()):
            raise SimulationError(f"--command {text!r}: expected {form}")
        amp, _, timing = spec.partition("@")
        start, _, width = timing.partition("/")
        if width and kind.strip() != "doublet":
            raise SimulationError(f"--command {text!r}: only a doublet has a /WIDTH ({form})")
        try:
            values = [float(amp), float(start) if start else 1.0, float(width) if width else 2.0]
        except ValueError:
            raise SimulationError(f"--command {text!r}: amplitude, start and width must be numbers ({form})") from None
        if not all(math.isfinite(v) for v in values):
            raise SimulationError(f"--command {text!r}: amplitude, start and width must be finite numbers")
        return cls(out.strip(), kind.strip(), values[0], start_s=values[1], width_s=values[2])

    def value(self, t: float) -> float:
        """The demand at time ``t`` [s]."""
        if t < self.start_s:
            return 0.0
        if self.kind == "step":
            return self.amplitude
        if t < self.start_s + self.width_s:
            return self.amplitude
        if t < self.start_s + 2 * self.width_s:
            return -self.amplitude
        return 0.0

    def values(self, t: np.ndarray) -> np.ndarray:
        """:meth:`value` at every time of ``t`` [s] (one array operation)."""
        t = np.asarray(t, dtype=float)
        on = t >= self.start_s
        if self.kind == "step":
            return np.where(on, self.amplitude, 0.0)
        first = on & (t < self.start_s + self.width_s)
        second = (t >= self.start_s + self.width_s) & (t < self.start_s + 2 * self.width_s)
        return np.where(first, self.amplitude, 0.0) - np.where(second, self.amplitude, 0.0)


@dataclass(frozen=True)
class Turbulence:
    """JSBSim MIL-F-8785C style turbulence (``atmosphere/turb-type`` etc.).

    ``severity`` is the probability-of-exceedance index 0–7 (3: light, 4: moderate, 6: severe);
    ``windspeed_20ft_fps`` the wind at 20 ft; ``seed`` goes to ``atmosphere/randomseed``.
    """

    kind: str = "dryden"
    severity: int = 3
    windspeed_20ft_fps: float = 25.0
    seed: int = 0

    @classmethod
    def preset(cls, name: str, *, seed: int = 0) -> Turbulence | None:
        """``none`` (None), ``light`` (severity 3, 15 ft/s at 20 ft: the main job's), ``moderate`` (4, 30 ft/s)
        or ``severe`` (6, 45 ft/s), Dryden.

        Raises
        ------
        SimulationError
            On another name.
        """
        if name == "none":
            return None
        if name not in TURBULENCE_PRESETS:
            raise SimulationError(f"turbulence must be one of none, {', '.join(TURBULENCE_PRESETS)}; got {name!r}")
        severity, wind = TURBULENCE_PRESETS[name]
        return cls(kind="dryden", severity=severity, windspeed_20ft_fps=wind, seed=seed)

    def properties(self) -> dict[str, float]:
        if self.kind not in _TURB_TYPES:
            raise SimulationError(f"turbulence kind must be one of {sorted(_TURB_TYPES)}, got {self.kind!r}")
        if not 0 <= self.severity <= 7:
            raise SimulationError(f"turbulence severity must be 0..7, got {self.severity}")
        return {
            "atmosphere/randomseed": float(self.seed),
            "atmosphere/turb-type": float(_TURB_TYPES[self.kind]),
            "atmosphere/turbulence/milspec/severity": float(self.severity),
            "atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps": float(self.windspeed_20ft_fps),
        }


@dataclass(frozen=True)
class Gust:
    """A steady wind step (NED, ft/s) switched on at ``start_s`` (``atmosphere/wind-*-fps``)."""

    north_fps: float = 0.0
    east_fps: float = 0.0
    down_fps: float = 0.0
    start_s: float = 5.0


@dataclass(frozen=True)
class FlightConfig:
    """What a closed-loop flight does.

    Attributes
    ----------
    duration_s : float
    controller_hz : float
        Controller rate (zero-order hold); JSBSim runs at the trim's dt.
    commands : tuple of Command
    tracked : tuple of str, optional
        Outputs the ideal model's reference commands (default: the commanded outputs, padded
        with the channel's other outputs up to m).
    initial_offset : mapping
        Body-state offsets for regulation runs (``u, v, w`` ft/s; ``p, q, r`` rad/s; ``phi,
        theta, psi`` rad; ``h`` ft), applied at t = 0.
    turbulence : Turbulence, optional
    gust : Gust, optional
    alpha_limits_deg, nz_limits : (lo, hi)
        Range outside which the run ends as diverged.
    min_agl_ft : float
        Ground contact below this height.
    sample_every : int
        Record every k-th controller step.
    properties : mapping of str to float
        JSBSim properties written after the trim is placed and before the flight (uncertainty:
        mass, CG, aerodynamic scaling ...); each must exist in the model.
    sensor_noise : mapping of output name to float
        Standard deviation of white noise added to that measured output (its unit), per sample.
    sensor_bias : mapping of output name to float
        Constant bias added to that measured output.
    actuator_tau_s : mapping of input name to float
        Time constant of a first-order lag between the clipped command and the JSBSim input
        (actuator bandwidth uncertainty); absent inputs have none.
    noise_seed : int
        Seed of the sensor noise.
    anti_windup : bool
        Tell a law with state when a limit clips its command (``clipped``: back-calculation of the
        model-following W1 and integral states, the LQG estimator fed the applied input); ``False``
        flies it without.
    actuator_gain : mapping of input name to float
        Effectiveness of that input, unknown to the controller: JSBSim receives u0 + g (u - u0), the
        applied deviation from trim scaled by g (each column of B scaled by g in linear terms).
    mass_delta_lbs, cg_shift_in : float
        Weight change through the fuel and CG shift aft [in] (:func:`~flightsmc.flight.mass.apply_mass_change`),
        applied after the trim is placed: the aircraft starts off trim.
    command_lag_s : float
        The default ideal model sees the demand through 1/(τ s + 1) with this τ [s] (0: not at all), so a
        step makes its feedforward ramp instead of jump into the actuators' rate limits.
    complementary : mapping of output name to float, optional
        Airspeed outputs the law reads through a complementary filter with this crossover ω_c [rad/s]
        (:class:`ComplementaryAirspeed`): the air data below ω_c, the inertial speed above, so gusts
        are not chased. ``None``: the design's own choice (``info["complementary"]``); ``{}``: none.
        The recorded and scored outputs stay the air data.
    """

    duration_s: float = 30.0
    controller_hz: float = 100.0
    commands: tuple[Command, ...] = ()
    tracked: tuple[str, ...] | None = None
    initial_offset: Mapping[str, float] = field(default_factory=dict)
    turbulence: Turbulence | None = None
    gust: Gust | None = None
    alpha_limits_deg: tuple[float, float] = (-20.0, 40.0)
    nz_limits: tuple[float, float] = (-4.0, 9.5)
    min_agl_ft: float = 20.0
    sample_every: int = 1
    properties: Mapping[str, float] = field(default_factory=dict)
    sensor_noise: Mapping[str, float] = field(default_factory=dict)
    sensor_bias: Mapping[str, float] = field(default_factory=dict)
    actuator_tau_s: Mapping[str, float] = field(default_factory=dict)
    noise_seed: int = 0
    anti_windup: bool = True
    actuator_gain: Mapping[str, float] = field(default_factory=dict)
    mass_delta_lbs: float = 0.0
    cg_shift_in: float = 0.0
    command_lag_s: float = 0.1
    complementary: Mapping[str, float] | None = None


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

    @property
    def stable(self) -> bool:
        """True when the run completed its duration without diverging."""
        return self.end_reason == "completed"

    def record(self, title: str, properties: Mapping[str, Any] | None = None) -> RunRecord:
        """The Rerun record of this run (see :mod:`flightsmc.record`), named ``title``; ``properties``
        (aircraft, channel, design point, method, seed ...) are recorded with the flight point."""
        flags = {"position_limited": self.position_limited, "rate_limited": self.rate_limited}
        return RunRecord(
            t=self.t,
            outputs={n: self.y[:, i] for i, n in enumerate(self.outputs)},
            ideal={n: self.y_ideal[:, i] for i, n in enumerate(self.outputs)},
            inputs={n: self.u[:, i] for i, n in enumerate(self.inputs)},
            demands={n: self.u_demand[:, i] for i, n in enumerate(self.inputs)},
            limits=self.limits, s=self.s, delta=self.delta, flight=self.flight,
            position_ft=self.position_ft, quaternion_xyzw=self.quaternion_xyzw, events=self.events, title=title,
            units=self.units, metrics=self.metrics,
            properties={"flight_point": self.flight_point, **(properties or {})},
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
}


def flown_plant(design: Any) -> Any:
    """The triple of the aircraft's own signals a design is flown on: ``design.plant`` (without
    integral-action states and outputs); a bare ``.triple`` holder (the campaign's reference model) as is."""
    plant = getattr(design, "plant", None)
    return design.triple if plant is None else plant


def _tracked(design: SMCDesign, config: FlightConfig) -> tuple[str, ...]:
    triple = flown_plant(design)
    if config.tracked is not None:
        return tuple(config.tracked)
    commanded = []
    for c in config.commands:
        if c.output not in triple.outputs:
            raise SimulationError(f"command on {c.output!r}: the design's outputs are {list(triple.outputs)}")
        if c.output not in commanded:
            commanded.append(c.output)
    for name in triple.outputs:
        if len(commanded) >= triple.m:
            break
        if name not in commanded:
            commanded.append(name)
    return tuple(commanded)


@dataclass(frozen=True)
class FlightSetup:
    """What a flight needs before its first frame (shared by the Python and JSBSim-XML runners).

    Attributes
    ----------
    u0, y0 : ndarray
        Inputs and outputs at the flown trim, in the design's signal order.
    lo, hi, rate : ndarray
        Input limits and rate limits (per second).
    tracked : tuple of str
        Outputs the reference commands.
    model : IdealModel or None
    frames : int
        JSBSim frames per controller period T [s].
    T : float
    n_steps : int
        Controller periods flown.
    R, Y_m, U_ff : ndarray
        Reference, ideal-model output and feedforward at every controller step.
    """

    u0: np.ndarray
    y0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    rate: np.ndarray
    tracked: tuple[str, ...]
    model: IdealModel | None
    frames: int
    T: float
    n_steps: int
    R: np.ndarray
    Y_m: np.ndarray
    U_ff: np.ndarray


def ideal_trajectory(model: IdealModel | None, commands: Sequence[Command], T: float, n_steps: int, p: int,
                     m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, Y_m, U_ff) at every controller step: the ideal model (eq. 7.2) does not see the plant, so
    its whole trajectory under the commands is computed up front (exact ZOH steps)."""
    if model is None:
        return np.zeros((n_steps + 1, 0)), np.zeros((n_steps + 1, p)), np.zeros((n_steps + 1, m))
    times = np.arange(n_steps + 1) * T
    Phi, Gamma = model.discretise(T)
    R = np.zeros((n_steps + 1, len(model.tracked)))
    for c in commands:
        R[:, model.tracked.index(c.output)] += c.values(times)
    X_m = np.zeros((n_steps + 1, model.A_m.shape[0]))  # the model may have more states than the plant
    GR = R @ Gamma.T
    for k in range(n_steps):
        X_m[k + 1] = Phi @ X_m[k] + GR[k]
    return R, X_m @ model.C.T, X_m @ model.L_x.T + R @ model.L_r.T


def prepare_flight(design: SMCDesign, trim_point: TrimPoint, cfg: FlightConfig, ac: Aircraft,
                   ideal_model: IdealModel | None) -> FlightSetup:
    """Check a design against the aircraft and the configuration, and set up the flight.

    Raises
    ------
    SimulationError
        If the design's signals are not the aircraft's, the configuration is invalid, or a
        command's output is not tracked by the ideal model.
    """
    triple = flown_plant(design)
    for what, pool, have in (("input", triple.inputs, ac.inputs), ("output", triple.outputs, ac.outputs)):
        for name in pool:
            if name not in have:
                raise SimulationError(f"design {what} {name!r} is not an {what} of aircraft {ac.name!r} "
                                      f"(it has {sorted(have)})")
    if not (cfg.duration_s > 0 and cfg.controller_hz > 0):
        raise SimulationError("duration_s and controller_hz must be > 0")
    frames = controller_frames(cfg.controller_hz, trim_point.dt_s, SimulationError)
    T = frames * trim_point.dt_s
    tracked = _tracked(design, cfg)
    model = ideal_model
    if model is None and cfg.commands:
        model = lqr_ideal_model(triple, tracked, input_scale={n: 0.25 * (ac.inputs[n].max - ac.inputs[n].min)
                                                              for n in triple.inputs})
        if cfg.command_lag_s > 0:
            model = model.with_command_lag(cfg.command_lag_s)
    if model is not None:
        missing = sorted({c.output for c in cfg.commands} - set(model.tracked))
        if missing:
            raise SimulationError(f"commands on {missing} but the ideal model tracks {list(model.tracked)}: "
                                  "add them to `tracked`")
    n_steps = int(round(cfg.duration_s / T))
    R, Y_m, U_ff = ideal_trajectory(model, cfg.commands, T, n_steps, triple.p, triple.m)
    return FlightSetup(
        u0=np.array([trim_point.inputs[n] for n in triple.inputs]),
        y0=np.array([trim_point.outputs[n] for n in triple.outputs]),
        lo=np.array([ac.inputs[n].min for n in triple.inputs]),
        hi=np.array([ac.inputs[n].max for n in triple.inputs]),
        rate=np.array([ac.inputs[n].rate_limit for n in triple.inputs]),
        tracked=tracked, model=model, frames=frames, T=T, n_steps=n_steps, R=R, Y_m=Y_m, U_ff=U_ff,
    )


def divergence_reason(cfg: FlightConfig, *, nan: bool, alpha: float, nz: float, agl: float) -> str:
    """Why a run ends early: NaN outputs, α or load factor out of range, or ground contact."""
    if nan:
        return "diverged: NaN in the outputs"
    if not cfg.alpha_limits_deg[0] <= alpha <= cfg.alpha_limits_deg[1]:
        return f"diverged: alpha {alpha:.1f} deg outside {cfg.alpha_limits_deg}"
    if not cfg.nz_limits[0] <= nz <= cfg.nz_limits[1]:
        return f"diverged: load factor {nz:.2f} g outside {cfg.nz_limits}"
    return f"diverged: ground contact (h_agl {agl:.0f} ft)"


def switch_gust_on(session: Session, gust: Gust, t: float) -> tuple[float, str, str]:
    """Write the wind step of ``gust`` and return its event."""
    session.fdm["atmosphere/wind-north-fps"] = gust.north_fps
    session.fdm["atmosphere/wind-east-fps"] = gust.east_fps
    session.fdm["atmosphere/wind-down-fps"] = gust.down_fps
    return (t, "INFO", "wind gust on")


def apply_flight_settings(session: Session, trim_point: TrimPoint, cfg: FlightConfig) -> None:
    """The initial offset, turbulence and property overrides of ``cfg``, written into a session at
    ``trim_point`` before the first frame.

    Raises
    ------
    SimulationError
        On an offset that is not a body state.
    AircraftError
        On a property the model does not have.
    """
    if cfg.initial_offset:
        state = dict(trim_point.state)
        for key, value in cfg.initial_offset.items():
            if key not in state:
                raise SimulationError(f"initial_offset: {key!r} is not a body state {sorted(state)}")
            state[key] += float(value)
        session.write_state(state)
    if cfg.turbulence is not None:
        for prop, value in cfg.turbulence.properties().items():
            session.fdm[prop] = value
    for prop, value in cfg.properties.items():
        session.set(prop, value)
    if cfg.mass_delta_lbs or cfg.cg_shift_in:
        apply_mass_change(session, cfg.mass_delta_lbs, cfg.cg_shift_in)


def fly(design: SMCDesign, trim_point: TrimPoint, config: FlightConfig | None = None, *,
        aircraft: str | Aircraft | None = None, ideal_model: IdealModel | None = None,
        session: Session | None = None) -> FlightRun:
    """Fly ``design`` on the nonlinear JSBSim model from ``trim_point``.

    Parameters
    ----------
    design : SMCDesign
        Any design whose triple came from :func:`~flightsmc.flight.linearise.linearise` (its
        ``operating_point`` names the input and output properties); it may have been designed
        at another flight point than ``trim_point``.
    trim_point : TrimPoint
        Where the flight starts; u0 and y0 are taken from it.
    config : FlightConfig, optional
    ideal_model : IdealModel, optional
        Model for commands (default: :func:`~flightsmc.ideal_model.lqr_ideal_model` of the
        design's triple, Bryson-weighted by the inputs' ranges).
    session : Session, optional
        A session already at ``trim_point`` (a fresh :func:`trimmed_session` by default).

    Raises
    ------
    SimulationError
        If the design's signals are not the aircraft's, or the configuration is invalid.
    """
    cfg = config or FlightConfig()
    ac = load_aircraft(aircraft if aircraft is not None else trim_point.aircraft)
    triple = flown_plant(design)
    setup = prepare_flight(design, trim_point, cfg, ac, ideal_model)
    frames, T, n_steps = setup.frames, setup.T, setup.n_steps
    u0, y0, lo, hi, rate, tracked = setup.u0, setup.y0, setup.lo, setup.hi, setup.rate, setup.tracked
    Y_m, U_ff = setup.Y_m, setup.U_ff
    law = design.law()
    ctrl = Controller(law, T)

    check_signal_maps(cfg, triple)
    cf_spec = dict(design.info.get("complementary") or {}) if cfg.complementary is None else dict(cfg.complementary)
    filters = [ComplementaryAirspeed.for_output(triple, ac, name, w, T) for name, w in cf_spec.items()]
    s = session if session is not None else trimmed_session(trim_point, aircraft=ac)
    apply_flight_settings(s, trim_point, cfg)
    noise_sd = [float(cfg.sensor_noise.get(n, 0.0)) for n in triple.outputs]
    bias = [float(cfg.sensor_bias.get(n, 0.0)) for n in triple.outputs]
    noisy = any(noise_sd) or any(bias)
    rng = np.random.default_rng(cfg.noise_seed)
    noise = (rng.standard_normal((n_steps + 1, triple.p)) * noise_sd + bias).tolist() if noisy else None
    # First-order actuator lag, exact over one controller period: a <- a + (1 - e^{-T/tau}) (cmd - a).
    lag = [1.0 - math.exp(-T / cfg.actuator_tau_s[n]) if cfg.actuator_tau_s.get(n, 0.0) > 0 else 1.0
           for n in triple.inputs]
    lagged = any(g < 1.0 for g in lag)
    # Effectiveness: JSBSim receives u0 + g (a - u0), unknown to the law.
    eff = [float(cfg.actuator_gain.get(n, 1.0)) for n in triple.inputs]
    weakened = any(g != 1.0 for g in eff)
    act = u0.tolist()
    out_nodes = [s.node(ac.outputs[n].property) for n in triple.outputs]
    out_scale = np.array([ac.outputs[n].scale for n in triple.outputs])
    in_nodes = [[s.node(p) for p in ac.inputs[n].properties] for n in triple.inputs]
    alpha_node, nz_node, agl_node = (s.node(FLIGHT_PROPERTIES[k]) for k in ("alpha_deg", "nz_g", "agl_ft"))
    rec_nodes = [s.node(FLIGHT_PROPERTIES[k]) for k in RECORDED_FLIGHT_DATA]
    run_fdm = s.fdm.run

    every = max(1, cfg.sample_every)
    events: list[tuple[float, str, str]] = [(0.0, "INFO", f"start at {trim_point.flight_point.label}")]
    # The loop works on plain Python floats: with a handful of signals, numpy's per-call overhead
    # would cost more than the arithmetic, and map() with operator functions beats comprehensions
    # over zip() by about 2x (see `flightsmc bench`).
    step = ctrl.list_stepper()
    tell_clipped = cfg.anti_windup and getattr(law, "clipped", None) is not None
    y0_list, out_scales, u0_list = y0.tolist(), out_scale.tolist(), u0.tolist()
    lo_list, hi_list, max_move = lo.tolist(), hi.tolist(), (rate * T).tolist()
    y_model, u_feedforward = Y_m.tolist(), U_ff.tolist()
    u_prev = list(u0_list)
    a_lo, a_hi = cfg.alpha_limits_deg
    nz_lo, nz_hi = cfg.nz_limits
    m_in = triple.m
    clipped_steps: list[tuple[int, int, bool, bool, float]] = []
    end_reason = "completed"
    reached = False
    delta = float(getattr(law, "delta", design.gains.get("delta", 0.0)))
    gust_at = math.inf if cfg.gust is None else cfg.gust.start_s
    rec: list[tuple] = []
    get_alpha, get_nz, get_agl = alpha_node.get_double_value, nz_node.get_double_value, agl_node.get_double_value
    out_get = [nd.get_double_value for nd in out_nodes]
    v_ned_get = [s.node(FLIGHT_PROPERTIES[k]).get_double_value for k in ("vn", "ve", "vd")] if filters else []
    rec_get = [nd.get_double_value for nd in rec_nodes]
    i_alpha, i_nz = RECORDED_FLIGHT_DATA.index("alpha_deg"), RECORDED_FLIGHT_DATA.index("nz_g")
    in_set = [[nd.set_double_value for nd in nodes] for nodes in in_nodes]
    k_flown = 0
    for k in range(n_steps + 1):
        t = k * T
        dy = list(map(sub, map(mul, out_scales, [g() for g in out_get]), y0_list))
        if noisy:
            dy = list(map(add, dy, noise[k]))
        sampled = k % every == 0
        if sampled:  # the recorded flight data include α and n_z: read them once
            flight_now = [g() for g in rec_get]
            alpha, nz, agl = flight_now[i_alpha], flight_now[i_nz], get_agl()
        else:
            alpha, nz, agl = get_alpha(), get_nz(), get_agl()
        total = sum(dy)
        nan = total != total  # NaN (or inf - inf) in any output
        if nan or not a_lo <= alpha <= a_hi or not nz_lo <= nz <= nz_hi or agl < cfg.min_agl_ft:
            end_reason = divergence_reason(cfg, nan=nan, alpha=alpha, nz=nz, agl=agl)
            break
        k_flown = k + 1
        # Model following of the output error (eq. 7.4): u = L_x x_m + L_r r - u_e(e_y).
        if filters:  # the law reads the complementary-filtered airspeed; dy stays the air data
            speed = math.sqrt(sum(g() ** 2 for g in v_ned_get))
            law_dy = list(dy)
            for f in filters:
                law_dy[f.index] = f.update(dy[f.index] + y0_list[f.index], speed) - y0_list[f.index]
            u_e, sw = step(list(map(sub, y_model[k], law_dy)))
        else:
            u_e, sw = step(list(map(sub, y_model[k], dy)))
        demand = list(map(sub, map(add, u0_list, u_feedforward[k]), u_e))
        # Rate limit about the previous command, then the position limits: min(max(d, p - s, lo), p + s, hi).
        cmd = list(map(min, map(max, demand, map(sub, u_prev, max_move), lo_list), map(add, u_prev, max_move),
                       hi_list))
        if cmd != demand:
            if tell_clipped:  # anti-windup / the estimator fed the applied input
                ctrl.clipped(list(map(sub, demand, cmd)))
            for i in range(m_in):
                d, c = demand[i], cmd[i]
                if c != d:
                    within = min(max(d, lo_list[i]), hi_list[i])
                    clipped_steps.append((k, i, within != d, c != within, d - u0_list[i]))
        if not reached and sw and math.sqrt(math.fsum(v * v for v in sw)) <= delta:  # (LQG: no s)
            reached = True
            events.append((t, "INFO", f"||s|| entered the boundary layer (delta={delta:g})"))
        if sampled:
            rec.append((t, dy, k, cmd, demand, sw, flight_now))
        if k == n_steps:
            break
        applied = cmd
        if lagged:
            act = [a + g * (c - a) for a, g, c in zip(act, lag, cmd, strict=True)]
            applied = act
        if weakened:
            applied = [b + g * (a - b) for a, g, b in zip(applied, eff, u0_list, strict=True)]
        for setters, v in zip(in_set, applied, strict=True):
            for set_value in setters:
                set_value(v)
        u_prev = cmd
        if t >= gust_at:
            gust_at = math.inf
            events.append(switch_gust_on(s, cfg.gust, t))
        for _ in range(frames):
            run_fdm()
    limits = LimitLog.from_sparse(k_flown, T, clipped_steps, triple.inputs, lo - u0, hi - u0, rate)
    n_rec = len(rec)
    fl = np.array([r[6] for r in rec]).reshape(n_rec, len(RECORDED_FLIGHT_DATA))
    # Position: rectangle rule on the NED velocities over each recorded interval.
    vel = fl[:, -3:]
    pos = np.vstack([np.zeros((1, 3)), np.cumsum(vel[:-1] * (every * T), axis=0)]) if n_rec else np.zeros((0, 3))
    ks = [r[2] for r in rec]
    buf = {"t": np.array([r[0] for r in rec]), "y": np.array([r[1] for r in rec]).reshape(n_rec, triple.p),
           "y_m": Y_m[ks].reshape(n_rec, triple.p), "u": np.array([r[3] for r in rec]).reshape(n_rec, m_in) - u0,
           "demand": np.array([r[4] for r in rec]).reshape(n_rec, m_in) - u0,
           "s": np.array([r[5] for r in rec]).reshape(n_rec, -1), "flight": fl, "pos": pos, "k": np.array(ks, int)}
    return assemble_run(buf, trim_point, triple, limits, delta, events, end_reason, tracked, controller_hz=1.0 / T)


class ComplementaryAirspeed:
    """A complementary filter of the measured airspeed V_a and the inertial speed V_i = |v_NED|:

    V̂ = V_i + d,  ḋ = ω_c (V_a - V_i - d)

    so V̂ follows V_a below ω_c (the air-relative speed the design is about, steady winds included)
    and V_i above it (the aircraft's own motion, not the gusts), as an autothrottle blends air data
    with inertial acceleration. d is the low-passed difference, stepped exactly over each period
    (d <- d + (1 - e^{-ω_c T})(V_a - V_i - d)); it starts at the first sample's difference.
    """

    def __init__(self, index: int, crossover: float, T: float) -> None:
        self.index = index
        self.gain = 1.0 - math.exp(-crossover * T)
        self.d: float | None = None

    @classmethod
    def for_output(cls, triple: Any, ac: Aircraft, name: str, crossover: float, T: float) -> ComplementaryAirspeed:
        """The filter of output ``name``, which must read the true airspeed ``velocities/vt-fps``.

        Raises
        ------
        SimulationError
            On an unknown output, one that is not the airspeed, or a crossover that is not > 0.
        """
        if name not in triple.outputs:
            raise SimulationError(f"complementary: {name!r} is not an output of the design ({list(triple.outputs)})")
        if ac.outputs[name].property != "velocities/vt-fps":
            raise SimulationError(f"complementary: {name!r} reads {ac.outputs[name].property!r}; the filter blends "
                                  "the true airspeed velocities/vt-fps with the inertial speed")
        if not (math.isfinite(crossover) and crossover > 0):
            raise SimulationError(f"complementary: the crossover of {name!r} must be > 0 rad/s, got {crossover!r}")
        return cls(triple.outputs.index(name), float(crossover), T)

    def update(self, airspeed: float, inertial: float) -> float:
        """V̂ at this sample from the measured airspeed and inertial speed [ft/s]."""
        diff = airspeed - inertial
        self.d = diff if self.d is None else self.d + self.gain * (diff - self.d)
        return inertial + self.d


def check_signal_maps(cfg: FlightConfig, triple: Any) -> None:
    """Refuse sensor, actuator and effectiveness settings for signals the design does not have, and
    effectiveness factors that are not finite and positive.

    Raises
    ------
    SimulationError
        Naming the setting and the signals the design has.
    """
    for what, mapping, pool in (("sensor_noise", cfg.sensor_noise, triple.outputs),
                                ("sensor_bias", cfg.sensor_bias, triple.outputs),
                                ("actuator_tau_s", cfg.actuator_tau_s, triple.inputs),
                                ("actuator_gain", cfg.actuator_gain, triple.inputs)):
        unknown = sorted(set(mapping) - set(pool))
        if unknown:
            raise SimulationError(f"{what}: {unknown} are not signals of the design (it has {list(pool)})")
    for name, g in cfg.actuator_gain.items():
        if not (math.isfinite(g) and g > 0):
            raise SimulationError(f"actuator_gain: {name}={g!r}; an effectiveness must be a finite number > 0")


def assemble_run(buf: Mapping[str, np.ndarray], trim_point: TrimPoint, triple: Any, limits: LimitLog,
                 delta: float, events: list, end_reason: str, tracked: tuple[str, ...], *,
                 controller_hz: float) -> FlightRun:
    """The :class:`FlightRun` of either runner from its recorded buffers (``t, y, y_m, u, demand, s,
    flight, pos`` and ``k``, the controller step of each sample) and its limit log."""
    t = buf["t"]
    t_end = float(t[-1]) if t.size else 0.0
    events = sorted([*events, *limits.events(),
                     (t_end, "INFO" if end_reason == "completed" else "ERROR", f"end of run: {end_reason}")],
                    key=lambda e: e[0])
    fl = {key: buf["flight"][:, i] for i, key in enumerate(RECORDED_FLIGHT_DATA)}
    flight = {"alpha_deg": fl["alpha_deg"], "beta_deg": fl["beta_deg"], "nz_g": fl["nz_g"],
              "airspeed_kts": fl["vt_fps"] / FPS_PER_KT,
              "groundspeed_kts": np.hypot(fl["vn"], fl["ve"]) / FPS_PER_KT}
    quat = euler_to_quaternion(fl["phi"], fl["theta"], fl["psi"])
    lims = {n: (float(limits.lo[i]), float(limits.hi[i])) for i, n in enumerate(triple.inputs)}
    metrics = flight_metrics(t, buf["y"], buf["y_m"], buf["u"], buf["s"], triple=triple, delta=delta,
                             end_reason=end_reason, sat_fraction=limits.saturation_fraction(), limits=lims)
    activity = {n: v["chattering_per_s"] for n, v in metrics["control"].items()}
    metrics["inputs"] = {n: v | {"activity": activity[n]} for n, v in limits.fractions().items()}
    metrics["flight_peaks"] = {
        "phi_deg": _peak(np.degrees(fl["phi"])), "theta_deg": _peak(np.degrees(fl["theta"])),
        "alpha_deg": _peak(fl["alpha_deg"]), "nz_g": _peak(fl["nz_g"])}
    metrics["tracked"] = list(tracked)
    metrics["controller_hz"] = controller_hz
    ks = np.asarray(buf["k"], int)
    return FlightRun(t=t, y=buf["y"], y_ideal=buf["y_m"], u=buf["u"], u_demand=buf["demand"], s=buf["s"],
                     flight=flight, position_ft=buf["pos"], quaternion_xyzw=quat, outputs=triple.outputs,
                     inputs=triple.inputs, limits=lims, delta=delta, events=tuple(events), end_reason=end_reason,
                     metrics=metrics, flight_point=trim_point.flight_point.label,
                     saturation_intervals=limits.intervals(t_end),
                     position_limited=limits.position[ks] if ks.size else np.zeros((0, triple.m), bool),
                     rate_limited=limits.rate[ks] if ks.size else np.zeros((0, triple.m), bool),
                     units=dict(triple.units))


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
