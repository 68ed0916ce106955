"""Closed-loop flight: a sliding-mode controller flies the nonlinear JSBSim model from a trim point.

The controller runs at its own rate with zero-order hold (JSBSim keeps its own dt) in deviation
coordinates about the trim the aircraft is flown from: it reads y - y0 and writes u0 + u, with u
clipped to each input's limits and rate limits (and, where the catalogue gives an input a backlash, written
through its inverse, :mod:`flightsmc.flight.backlash`). Pilot commands are followed through an ideal model
(model following of the output error, thesis §7.3.1, :mod:`flightsmc.ideal_model`):
u = L_x x_m + L_r r - u_e, with u_e the design's law on e_y = y_m - (y - y0).

A run ends early, with the reason in :attr:`FlightRun.end_reason`, on NaN, α or load factor out of
range, or ground contact; it never raises from inside the loop.

The settings of a flight are :mod:`flightsmc.flight.config`'s; what the run keeps while it flies and the
:class:`FlightRun` it ends in are :mod:`flightsmc.flight.bookkeeping`'s, shared with the runner of an
exported JSBSim system (:mod:`flightsmc.flight.jsbsim_runner`). This module re-exports their names.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from operator import add, mul, sub
from typing import Any

import numpy as np

from ..defaults import MODEL_INPUT_SHARE
from ..errors import DesignError, SimulationError
from ..ideal_model import IdealModel, lqr_ideal_model
from ..safe_io import controller_frames, expect
from ..sampled import check_design
from ..smc.laws import Controller
from ..smcdesign import SMCDesign
from .aircraft import Aircraft, load_aircraft
from .axes import SideLaw, other_axes
from .backlash import BacklashInverse
from .bookkeeping import FLIGHT_PROPERTIES, RECORDED_FLIGHT_DATA, FlightRun, RunBook, euler_to_quaternion
from .config import TURBULENCE_PRESETS, Command, FlightConfig, FlightSetup, Gust, Turbulence, check_runs_once
from .envelope import ENVELOPE_KEYS, Envelope
from .fdm import Session, trimmed_session
from .limits import limited_command
from .mass import apply_mass_change
from .trim import TrimPoint

# The run's types and the flight settings live in .bookkeeping and .config; they are re-exported here,
# where the scenarios, campaigns and the public API have always found them.
__all__ = ["Command", "Turbulence", "Gust", "FlightConfig", "FlightRun", "FlightSetup", "fly", "prepare_flight",
           "apply_flight_settings", "ideal_trajectory", "euler_to_quaternion", "ComplementaryAirspeed",
           "default_ideal_model", "tracked_outputs", "TURBULENCE_PRESETS", "FLIGHT_PROPERTIES",
           "RECORDED_FLIGHT_DATA", "RunBook", "flown_plant", "check_signal_maps", "departure_reason",
           "switch_gust_on"]



def flown_plant(design: Any) -> Any:
    """The triple of the aircraft's own signals a design is flown on: ``design.plant`` (without
    integral-action states and outputs); a design without one (a bare ``.triple`` holder) its triple."""
    plant = getattr(design, "plant", None)
    return design.triple if plant is None else plant


def tracked_outputs(triple: Any, config: FlightConfig) -> tuple[str, ...]:
    """The outputs the ideal model tracks on ``triple``: ``config.tracked``, or the commanded outputs
    padded with the triple's other outputs up to m.

    The padding is the first set of other outputs, in the triple's order, that the ideal model can hold
    at a constant demand (:func:`~flightsmc.ideal_model.lqr_ideal_model` builds): a pitch-attitude
    command alone on (q, V, θ) is padded with V, not with q, whose steady state θ fixes at 0. Without
    commands (no ideal model) it is the first outputs.

    Raises
    ------
    SimulationError
        If a command is on an output the triple does not have.
    """
    if config.tracked is not None:
        return tuple(config.tracked)
    commanded: list[str] = []
    for c in config.commands:
        if c.output not in triple.outputs:
            raise SimulationError(f"command on {c.output!r}: the design's outputs are {list(triple.outputs)}")
        if c.output not in commanded:
            commanded.append(c.output)
    others = [name for name in triple.outputs if name not in commanded]
    need = min(max(triple.m - len(commanded), 0), len(others))
    first = tuple(commanded) + tuple(others[:need])
    if not config.commands or need == 0:
        return first
    for pad in itertools.combinations(others, need):
        try:
            lqr_ideal_model(triple, (*commanded, *pad))
        except DesignError:
            continue
        return (*commanded, *pad)
    return first  # none holds: the ideal model's own error says why


def ideal_trajectory(model: IdealModel | None, commands: Sequence[Command], T: float, n_steps: int, p: int,
                     m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(R, Y_m, U_ff) at every controller step: the ideal model (eq. 7.2) does not see the plant, so
    its whole trajectory under the commands is computed up front (exact ZOH steps)."""
    if model is None:
        return np.zeros((n_steps + 1, 0)), np.zeros((n_steps + 1, p)), np.zeros((n_steps + 1, m))
    times = np.arange(n_steps + 1) * T
    R = np.zeros((n_steps + 1, len(model.tracked)))
    for c in commands:
        R[:, model.tracked.index(c.output)] += c.values(times)
    return (R, *model.trajectory(R, T))


def default_ideal_model(triple: Any, cfg: FlightConfig, ac: Aircraft,
                        tracked: Sequence[str] | None = None) -> IdealModel | None:
    """The ideal model :func:`fly` follows when given none (``None`` without commands).

    :func:`~flightsmc.ideal_model.lqr_ideal_model` of ``triple`` tracking ``tracked`` (default
    :func:`tracked_outputs`, which may build trial ideal models to choose them), its
    inputs scaled by a quarter of their range on ``ac``, the demand seen through the command lag
    ``cfg.command_lag_s``. A campaign builds it from the flown point's own triple, so that every
    controller flown there follows one reference.

    Raises
    ------
    SimulationError
        If a command is on an output the triple does not have or does not track.
    """
    if not cfg.commands:
        return None
    model = lqr_ideal_model(triple, tuple(tracked) if tracked is not None else tracked_outputs(triple, cfg),
                            input_scale={n: MODEL_INPUT_SHARE * (ac.inputs[n].max - ac.inputs[n].min)
                                         for n in triple.inputs})
    if cfg.command_lag_s > 0:
        model = model.with_command_lag(cfg.command_lag_s)
    _check_commands_tracked(model, cfg)
    return model


def _check_commands_tracked(model: IdealModel, cfg: FlightConfig) -> None:
    missing = sorted({c.output for c in cfg.commands} - set(model.tracked))
    if missing:
        raise SimulationError(f"commands on {missing} but the ideal model tracks {list(model.tracked)}: "
                              "add them to `tracked`")


def check_flight_arguments(design: Any, trim_point: Any, config: Any) -> None:
    """Refuse arguments of a flight that are not a design, a trim point and a configuration (or None), naming
    the argument."""
    expect(design, SMCDesign, "design", SimulationError, hint="make one with flightsmc.design or load_design")
    expect(trim_point, TrimPoint, "trim_point", SimulationError, hint="trim one with flightsmc.trim")
    expect(config, (FlightConfig, type(None)), "config", SimulationError)


def check_flown_rate(design: SMCDesign, hz: float, *, mismatch_ok: bool = False) -> None:
    """Refuse to fly ``design`` at ``hz`` [Hz] (the frame-rounded rate) when that is not the rate it was
    verified at (``info["sampled"]["hz"]``) and its sampled loop does not meet its requirement there
    (:func:`~flightsmc.sampled.check_design`): a law verified at 1 kHz may be unstable held over a 60 Hz period.
    ``mismatch_ok`` (``FlightConfig.plant_mismatch``) flies it anyway, for a study."""
    verified_hz = (design.info.get("sampled") or {}).get("hz")
    if verified_hz is None or mismatch_ok or math.isclose(hz, float(verified_hz), rel_tol=1e-6):
        return  # a design made outside methods.design has no rate of its own to hold
    sampled = check_design(design, hz)
    if not sampled["ok"]:
        raise SimulationError(
            f"the design was verified at {float(verified_hz):g} Hz; flown at {hz:g} Hz its sampled loop has spectral "
            f"radius {sampled['spectral_radius']:.6g} > {sampled['bound']:.6g} (its slowest mode decays at "
            f"{sampled['decay_rate']:.4g} 1/s, {sampled['min_decay']:g} required): fly it at its own rate "
            f"(controller_hz={float(verified_hz):g}), design it at this one, or ask for the mismatch "
            "(plant_mismatch) for a study")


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
    made_for = (design.plant.operating_point or {}).get("aircraft")
    if made_for is not None and made_for != ac.name and not cfg.plant_mismatch:
        raise SimulationError(f"the design was made for aircraft {made_for!r}, not {ac.name!r}: fly it on its own "
                              "aircraft, or ask for the mismatch (FlightConfig(plant_mismatch=True)) for a "
                              "robustness study")
    for what, pool, have in (("input", triple.inputs, ac.inputs), ("output", triple.outputs, ac.outputs)):
        for name in pool:
            if name not in have:
                raise SimulationError(f"design {what} {name!r} is not an {what} of aircraft {ac.name!r} "
                                      f"(it has {sorted(have)})")
    hz = design.controller_hz if cfg.controller_hz is None else cfg.controller_hz
    check_runs_once(cfg.duration_s, hz)
    frames = controller_frames(hz, trim_point.dt_s, SimulationError)
    T = frames * trim_point.dt_s
    check_flown_rate(design, 1.0 / T, mismatch_ok=cfg.plant_mismatch)
    tracked = tracked_outputs(triple, cfg)
    model = ideal_model if ideal_model is not None else default_ideal_model(triple, cfg, ac, tracked)
    if model is not None:
        _check_commands_tracked(model, cfg)
    n_steps = int(round(cfg.duration_s / T))
    R, Y_m, U_ff = ideal_trajectory(model, cfg.commands, T, n_steps, triple.p, triple.m)
    return FlightSetup(
        u0=np.array([trim_point.inputs[n] for n in triple.inputs]),
        y0=np.array([trim_point.outputs[n] for n in triple.outputs]),
        lo=np.array([ac.inputs[n].min for n in triple.inputs]),
        hi=np.array([ac.inputs[n].max for n in triple.inputs]),
        rate=np.array([ac.inputs[n].rate_limit for n in triple.inputs]),
        tracked=tracked, model=model, frames=frames, T=T, n_steps=n_steps, R=R, Y_m=Y_m, U_ff=U_ff,
        envelope=ac.envelope_limits.with_overrides({k: getattr(cfg, k) for k in ENVELOPE_KEYS}),
    )


def backlash_inverses(triple: Any, ac: Aircraft, cfg: FlightConfig, u0: np.ndarray
                      ) -> list[tuple[int, BacklashInverse]]:
    """(index, inverse) of each flown input whose catalogue entry has a ``backlash``, starting at trim
    (none when ``cfg.backlash_compensation`` is off)."""
    if not cfg.backlash_compensation:
        return []
    return [(j, BacklashInverse(ac.inputs[n].backlash, float(u0[j])))
            for j, n in enumerate(triple.inputs) if ac.inputs[n].backlash > 0]


def departure_reason(envelope: Envelope, *, nan: bool, alpha: float, nz: float, agl: float, phi: float,
                     theta: float, p: float = 0.0, q: float = 0.0, r: float = 0.0, vt: float | None = None,
                     h: float | None = None) -> str | None:
    """Why a run ends at this frame, or None while it is inside ``envelope``: NaN outputs, α or load factor out
    of range, ground contact ("diverged: ..."), bank or pitch attitude, a body rate, the airspeed or the altitude
    beyond its limits ("departed: ..."; ``phi``, ``theta`` in rad, ``p``, ``q``, ``r`` in rad/s, ``vt`` ft/s,
    ``h`` ft above sea level)."""
    e = envelope
    if nan:
        return "diverged: NaN in the outputs"
    if not e.alpha_limits_deg[0] <= alpha <= e.alpha_limits_deg[1]:
        return f"diverged: alpha {alpha:.1f} deg outside {tuple(e.alpha_limits_deg)}"
    if not e.nz_limits[0] <= nz <= e.nz_limits[1]:
        return f"diverged: load factor {nz:.2f} g outside {tuple(e.nz_limits)}"
    if agl < e.min_agl_ft:
        return f"diverged: ground contact (h_agl {agl:.0f} ft)"
    if abs(math.degrees(phi)) > e.bank_limit_deg:
        return f"departed: bank {math.degrees(phi):.1f} deg beyond +-{e.bank_limit_deg:g}"
    if not e.pitch_limits_deg[0] <= math.degrees(theta) <= e.pitch_limits_deg[1]:
        return f"departed: pitch {math.degrees(theta):.1f} deg outside {tuple(e.pitch_limits_deg)}"
    for name, rate in (("roll", p), ("pitch", q), ("yaw", r)):
        if abs(math.degrees(rate)) > e.body_rate_limit_dps:
            return f"departed: {name} rate {math.degrees(rate):.0f} deg/s beyond +-{e.body_rate_limit_dps:g}"
    if vt is not None and not e.speed_limits_fps[0] <= vt <= e.speed_limits_fps[1]:
        return f"departed: airspeed {vt:.0f} ft/s outside {tuple(e.speed_limits_fps)}"
    if h is not None and not e.altitude_limits_ft[0] <= h <= e.altitude_limits_ft[1]:
        return f"departed: altitude {h:.0f} ft outside {tuple(e.altitude_limits_ft)}"
    return None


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
        session: Session | None = None, others: Sequence[SMCDesign] = ()) -> FlightRun:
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
    others : sequence of SMCDesign
        Designs of the aircraft's other channels flown at once, each on its own inputs; the inputs no design
        flies are held by the default regulator unless ``config.free_axes`` (:mod:`flightsmc.flight.axes`;
        ``metrics["other_axes"]`` says what flew them).

    Raises
    ------
    SimulationError
        If the design's signals are not the aircraft's, or the configuration is invalid.
    """
    check_flight_arguments(design, trim_point, config)
    cfg = config or FlightConfig()
    ac = load_aircraft(aircraft) if aircraft is not None else trim_point.aircraft_entry()
    triple = flown_plant(design)
    setup = prepare_flight(design, trim_point, cfg, ac, ideal_model)
    frames, T, n_steps = setup.frames, setup.T, setup.n_steps
    u0, y0, lo, hi, rate = setup.u0, setup.y0, setup.lo, setup.hi, setup.rate
    Y_m, U_ff = setup.Y_m, setup.U_ff
    law = design.law()
    ctrl = Controller(law, T)

    check_signal_maps(cfg, triple)
    cf_spec = dict(design.info.get("complementary") or {}) if cfg.complementary is None else dict(cfg.complementary)
    filters = [ComplementaryAirspeed.for_output(triple, ac, name, w, T) for name, w in cf_spec.items()]
    axes, axes_note = other_axes(design, trim_point, ac, 1.0 / T, others=others, free_axes=cfg.free_axes)
    s = session if session is not None else trimmed_session(trim_point, aircraft=ac)
    apply_flight_settings(s, trim_point, cfg)
    side = [SideLaw(a, trim_point, ac, T, s) for a in axes]
    noise_sd = [float(cfg.sensor_noise.get(n, 0.0)) for n in triple.outputs]
    bias = [float(cfg.sensor_bias.get(n, 0.0)) for n in triple.outputs]
    noisy = any(noise_sd) or any(bias)
    rng = np.random.default_rng(cfg.noise_seed)
    noise = (rng.standard_normal((n_steps + 1, triple.p)) * noise_sd + bias).tolist() if noisy else None
    # First-order actuator lag, exact over one controller period: a <- a + (1 - e^{-T/tau}) (cmd - a).
    lag_gain = [1.0 - math.exp(-T / cfg.actuator_tau_s[n]) if cfg.actuator_tau_s.get(n, 0.0) > 0 else 1.0
                for n in triple.inputs]
    lagged = any(g < 1.0 for g in lag_gain)
    # Effectiveness: JSBSim receives u0 + g (a - u0), unknown to the law.
    effectiveness = [float(cfg.actuator_gain.get(n, 1.0)) for n in triple.inputs]
    weakened = any(g != 1.0 for g in effectiveness)
    actuator = u0.tolist()
    inverses = backlash_inverses(triple, ac, cfg, u0)
    node = s.node
    output_getters = [node(ac.outputs[n].property).get_double_value for n in triple.outputs]
    input_setters = [[node(p).set_double_value for p in ac.inputs[n].properties] for n in triple.inputs]
    get_alpha, get_nz, get_agl, get_phi, get_theta = (node(FLIGHT_PROPERTIES[k]).get_double_value
                                                      for k in ("alpha_deg", "nz_g", "agl_ft", "phi", "theta"))
    get_p, get_q, get_r, get_vt, get_h = (node(FLIGHT_PROPERTIES[k]).get_double_value
                                          for k in ("p", "q", "r", "vt_fps", "h_ft"))
    recorded_getters = [node(FLIGHT_PROPERTIES[k]).get_double_value for k in RECORDED_FLIGHT_DATA]
    ned_velocity_getters = [node(FLIGHT_PROPERTIES[k]).get_double_value for k in ("vn", "ve", "vd")] if filters else []
    i_envelope = [RECORDED_FLIGHT_DATA.index(k) for k in ("alpha_deg", "nz_g", "phi", "theta", "vt_fps")]
    run_fdm = s.fdm.run

    every = max(1, cfg.sample_every)
    book = RunBook(setup, triple, trim_point.flight_point.label, law=law, gains=design.gains, every=every)
    # The loop works on plain Python floats: with a handful of signals, numpy's per-call overhead
    # would cost more than the arithmetic, and map() with operator functions beats comprehensions
    # over zip() by about 2x (see `flightsmc bench`).
    law_step = ctrl.list_stepper()
    tell_clipped = cfg.anti_windup and getattr(law, "clipped", None) is not None
    y0_list, u0_list = y0.tolist(), u0.tolist()
    output_scales = [float(ac.outputs[n].scale) for n in triple.outputs]
    lo_list, hi_list, max_move = lo.tolist(), hi.tolist(), (rate * T).tolist()
    y_model, u_feedforward = Y_m.tolist(), U_ff.tolist()
    previous_command = list(u0_list)
    env = setup.envelope
    alpha_lo, alpha_hi = env.alpha_limits_deg
    nz_lo, nz_hi = env.nz_limits
    bank_max, (pitch_lo, pitch_hi) = math.radians(env.bank_limit_deg), map(math.radians, env.pitch_limits_deg)
    rate_max = math.radians(env.body_rate_limit_dps)
    (vt_lo, vt_hi), (h_lo, h_hi) = env.speed_limits_fps, env.altitude_limits_ft
    gust_at = math.inf if cfg.gust is None else cfg.gust.start_s
    for k in range(n_steps + 1):
        t = k * T
        y_dev = list(map(sub, map(mul, output_scales, [g() for g in output_getters]), y0_list))
        if noisy:
            y_dev = list(map(add, y_dev, noise[k]))
        sampled = k % every == 0
        if sampled:  # the recorded flight data include α, n_z, φ, θ and V_t: read them once
            flight_now = [g() for g in recorded_getters]
            alpha, nz, phi, theta, vt = (flight_now[i] for i in i_envelope)
        else:
            alpha, nz, phi, theta, vt = get_alpha(), get_nz(), get_phi(), get_theta(), get_vt()
        agl = get_agl()
        total = sum(y_dev)
        nan = total != total  # NaN (or inf - inf) in any output
        p_rate, q_rate, r_rate, h = get_p(), get_q(), get_r(), get_h()
        if (nan or not alpha_lo <= alpha <= alpha_hi or not nz_lo <= nz <= nz_hi or agl < env.min_agl_ft
                or not -bank_max <= phi <= bank_max or not pitch_lo <= theta <= pitch_hi
                or max(abs(p_rate), abs(q_rate), abs(r_rate)) > rate_max or not vt_lo <= vt <= vt_hi
                or not h_lo <= h <= h_hi):
            book.end_reason = departure_reason(env, nan=nan, alpha=alpha, nz=nz, agl=agl, phi=phi, theta=theta,
                                               p=p_rate, q=q_rate, r=r_rate, vt=vt, h=h)
            book.ending_frame = [g() for g in recorded_getters]
            break
        book.steps_flown = k + 1
        # Model following of the output error (eq. 7.4): u = L_x x_m + L_r r - u_e(e_y).
        if filters:  # the law reads the complementary-filtered airspeed; y_dev stays the air data
            speed = math.sqrt(sum(g() ** 2 for g in ned_velocity_getters))
            law_y_dev = list(y_dev)
            for f in filters:
                law_y_dev[f.index] = f.update(y_dev[f.index] + y0_list[f.index], speed) - y0_list[f.index]
            u_e, s_now = law_step(list(map(sub, y_model[k], law_y_dev)))
        else:
            u_e, s_now = law_step(list(map(sub, y_model[k], y_dev)))
        demand = list(map(sub, map(add, u0_list, u_feedforward[k]), u_e))
        command = limited_command(demand, previous_command, max_move, lo_list, hi_list)
        if command != demand:
            if tell_clipped:  # anti-windup / the estimator fed the applied input
                ctrl.clipped(list(map(sub, demand, command)))
            book.clipped(k, demand, command)
        book.check_layer(t, s_now)
        if sampled:
            book.sample(t, k, y_dev, command, demand, s_now, flight_now)
        if k == n_steps:
            break
        applied = command
        if lagged:
            actuator = [a + g * (c - a) for a, g, c in zip(actuator, lag_gain, command, strict=True)]
            applied = actuator
        if weakened:
            applied = [b + g * (a - b) for a, g, b in zip(applied, effectiveness, u0_list, strict=True)]
        if inverses:
            applied = list(applied)
            for j, inverse in inverses:
                applied[j] = inverse.command(applied[j])
        for setters, value in zip(input_setters, applied, strict=True):
            for set_value in setters:
                set_value(value)
        for law in side:
            law.step()
        previous_command = command
        if t >= gust_at:
            gust_at = math.inf
            book.events.append(switch_gust_on(s, cfg.gust, t))
        for _ in range(frames):
            run_fdm()
    book.other_axes = {"note": axes_note, "laws": [law.report() for law in side]}
    return book.flight_run()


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
