"""What a closed-loop flight does: pilot commands, turbulence, gusts and the :class:`FlightConfig` of a run,
and the :class:`FlightSetup` both runners derive from it before the first frame.

Read by both runners (:func:`~flightsmc.flight.closed_loop.fly` and
:func:`~flightsmc.flight.jsbsim_runner.fly_jsbsim_xml`) and by the scenarios and campaigns that set them up;
:mod:`flightsmc.flight.closed_loop` re-exports every name.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..defaults import COMMAND_LAG_S
from ..errors import SimulationError
from ..safe_io import expect, integer, number, strict_float
from .envelope import ENVELOPE_KEYS, Envelope, check_envelope_values

if TYPE_CHECKING:  # pragma: no cover
    from ..ideal_model import IdealModel

__all__ = ["TURBULENCE_PRESETS", "Command", "Turbulence", "Gust", "FlightConfig", "FlightSetup"]

_TURB_TYPES = {"culp": 2, "dryden": 3, "tustin": 4}

#: Named turbulence levels: (MIL-F-8785C severity index, wind at 20 ft [ft/s]).
TURBULENCE_PRESETS = {"light": (3, 15.0), "moderate": (4, 30.0), "severe": (6, 45.0)}
#: Largest turbulence wind at 20 ft [ft/s] a flight accepts (about 120 kt, past MIL-F-8785C's tables).
MAX_WIND_FPS = 200.0
#: Largest turbulence seed (JSBSim reads ``atmosphere/randomseed`` as a signed 32-bit integer).
MAX_SEED = 2**31 - 1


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
        if not isinstance(self.output, str) or not self.output:
            raise SimulationError(f"command output: expected an output's name such as 'theta', got {self.output!r}")
        if self.kind not in ("step", "doublet"):
            raise SimulationError(f"command kind must be 'step' or 'doublet', got {self.kind!r}")
        number(self.amplitude, f"command on {self.output!r}: amplitude", SimulationError)
        number(self.start_s, f"command on {self.output!r}: start_s", SimulationError, lo=0.0)
        number(self.width_s, f"command on {self.output!r}: width_s", SimulationError, lo=0.0, lo_open=True)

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
        expect(text, str, "--command", SimulationError, hint=form)
        out, eq, rest = text.partition("=")
        kind, colon, spec = rest.partition(":")
        if not (eq and colon and out.strip() and kind.strip()):
            raise SimulationError(f"--command {text!r}: expected {form}")
        amp, at, timing = spec.partition("@")
        start, slash, width = timing.partition("/")
        if width and kind.strip() != "doublet":
            raise SimulationError(f"--command {text!r}: only a doublet has a /WIDTH ({form})")
        if (at and not start) or (slash and not width):
            raise SimulationError(f"--command {text!r}: a number must follow '@' and '/' ({form})")
        try:
            values = [strict_float(amp), strict_float(start) if start else 1.0, strict_float(width) if width else 2.0]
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

    JSBSim takes a seed of 0 as 1: seeds 0 and 1 give the same turbulence (measured with jsbsim 1.3.3:
    the c172x's wind at 100 KCAS/3000 ft over 5 s is the same to the last digit; seed 2's differs).
    Flights meant to differ need seeds other than that pair: a run of points seeded 0, 1, 2
    (``--seed 0``) flies its first two in the same gust sequence, each scaled to its own altitude and
    airspeed.
    """

    kind: str = "dryden"
    severity: int = 3
    windspeed_20ft_fps: float = 25.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in _TURB_TYPES:
            raise SimulationError(f"turbulence kind must be one of {sorted(_TURB_TYPES)}, got {self.kind!r}")
        if isinstance(self.severity, bool) or not isinstance(self.severity, int) or not 0 <= self.severity <= 7:
            raise SimulationError(f"turbulence severity must be an integer 0..7, got {self.severity!r}")
        number(self.windspeed_20ft_fps, "turbulence windspeed_20ft_fps", SimulationError, lo=0, hi=MAX_WIND_FPS)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise SimulationError(f"turbulence seed must be an integer 0..{MAX_SEED}, got {self.seed!r}")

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

    def __post_init__(self) -> None:
        for name in ("north_fps", "east_fps", "down_fps"):
            number(getattr(self, name), f"gust {name}", SimulationError, lo=-MAX_WIND_FPS, hi=MAX_WIND_FPS)
        number(self.start_s, "gust start_s", SimulationError, lo=0.0)


@dataclass(frozen=True)
class FlightConfig:
    """What a closed-loop flight does.

    Attributes
    ----------
    duration_s : float
    controller_hz : float, optional
        Controller rate [Hz] (zero-order hold), a whole number of JSBSim frames (the trim's dt); ``None``:
        the rate the design was verified at (:attr:`~flightsmc.smcdesign.SMCDesign.controller_hz`).
    commands : tuple of Command
    tracked : tuple of str, optional
        Outputs the ideal model's reference commands (default: the commanded outputs, padded
        with the channel's other outputs up to m).
    initial_offset : mapping
        Body-state offsets for regulation runs (``u, v, w`` ft/s; ``p, q, r`` rad/s; ``phi,
        theta, psi`` rad; ``h`` ft), applied at t = 0.
    turbulence : Turbulence, optional
    gust : Gust, optional
    alpha_limits_deg, nz_limits, min_agl_ft, bank_limit_deg, pitch_limits_deg, body_rate_limit_dps,
    speed_limits_fps, altitude_limits_ft : optional
        The envelope the run must stay inside (:class:`~flightsmc.flight.envelope.Envelope`: where it ends as
        diverged or departed); each given here overrides the aircraft's (``[envelope_limits]``), None keeps it.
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
    plant_mismatch : bool
        Fly a design on another aircraft than the one its triple was linearised from (a robustness study); by
        default such a flight is refused.
    free_axes : bool
        Leave the inputs no design flies at trim (a bare-airframe study). By default they are held by the
        product's LQG regulator on their channel, linearised at the trim point (:mod:`flightsmc.flight.axes`).
    backlash_compensation : bool
        Command each input with a catalogue ``backlash`` through its inverse
        (:class:`~flightsmc.flight.backlash.BacklashInverse`), so that its surface goes where the law
        (after any simulated lag and effectiveness) puts it; ``False`` writes the command as it is. The
        recorded inputs are the surface positions asked for, before the inverse.
    """

    duration_s: float = 30.0
    controller_hz: float | None = None
    commands: tuple[Command, ...] = ()
    tracked: tuple[str, ...] | None = None
    initial_offset: Mapping[str, float] = field(default_factory=dict)
    turbulence: Turbulence | None = None
    gust: Gust | None = None
    alpha_limits_deg: tuple[float, float] | None = None
    nz_limits: tuple[float, float] | None = None
    bank_limit_deg: float | None = None
    pitch_limits_deg: tuple[float, float] | None = None
    min_agl_ft: float | None = None
    body_rate_limit_dps: float | None = None
    speed_limits_fps: tuple[float, float] | None = None
    altitude_limits_ft: tuple[float, float] | None = None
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
    command_lag_s: float = COMMAND_LAG_S
    complementary: Mapping[str, float] | None = None
    backlash_compensation: bool = True
    plant_mismatch: bool = False
    free_axes: bool = False

    def __post_init__(self) -> None:
        from ..defaults import MAX_DURATION_S

        expect(self.commands, (tuple, list), "commands", SimulationError, hint="a tuple of Command")
        for c in self.commands:
            expect(c, Command, "commands", SimulationError, hint="e.g. Command.parse('q=doublet:0.05@2/2')")
        expect(self.turbulence, (Turbulence, type(None)), "turbulence", SimulationError,
               hint="e.g. Turbulence.preset('light')")
        expect(self.gust, (Gust, type(None)), "gust", SimulationError)
        for name in ("initial_offset", "properties", "sensor_noise", "sensor_bias", "actuator_tau_s",
                     "actuator_gain"):
            expect(getattr(self, name), Mapping, name, SimulationError, hint="a mapping of name to number")
        expect(self.complementary, (Mapping, type(None)), "complementary", SimulationError)
        for name in ("anti_windup", "backlash_compensation", "plant_mismatch", "free_axes"):
            expect(getattr(self, name), bool, name, SimulationError)
        number(self.duration_s, "duration_s", SimulationError, lo=0.0, hi=MAX_DURATION_S, lo_open=True)
        if self.controller_hz is not None:
            number(self.controller_hz, "controller_hz", SimulationError, lo=0.0, hi=math.inf, lo_open=True)
            check_runs_once(self.duration_s, self.controller_hz)
        check_envelope_values({k: getattr(self, k) for k in ENVELOPE_KEYS}, "FlightConfig", SimulationError)
        if self.tracked is not None:
            expect(self.tracked, (tuple, list), "tracked", SimulationError, hint="output names, or None")
            for name in self.tracked:
                expect(name, str, "tracked", SimulationError, hint="output names")
        integer(self.sample_every, "sample_every", SimulationError, lo=1)
        integer(self.noise_seed, "noise_seed", SimulationError, lo=0, hi=2**32 - 1)
        for name, value in self.initial_offset.items():
            number(value, f"initial_offset[{name!r}]", SimulationError)
        for name, value in (self.complementary or {}).items():
            number(value, f"complementary[{name!r}]", SimulationError, lo=0.0, lo_open=True)
        for name, tau in self.actuator_tau_s.items():
            number(tau, f"actuator_tau_s[{name!r}]", SimulationError, lo=0.0, hi=MAX_ACTUATOR_TAU_S)
        for name, gain in self.actuator_gain.items():
            number(gain, f"actuator_gain[{name!r}]", SimulationError, lo=0.0, hi=MAX_EFFECTIVENESS)
        for name, sd in self.sensor_noise.items():
            number(sd, f"sensor_noise[{name!r}]", SimulationError, lo=0.0, hi=math.inf)
        for name, bias in self.sensor_bias.items():
            number(bias, f"sensor_bias[{name!r}]", SimulationError, lo=-math.inf, hi=math.inf)
        for name, value in self.properties.items():
            number(value, f"properties[{name!r}]", SimulationError, lo=-math.inf, hi=math.inf)
        number(self.mass_delta_lbs, "mass_delta_lbs", SimulationError, lo=-math.inf, hi=math.inf)
        number(self.cg_shift_in, "cg_shift_in", SimulationError, lo=-math.inf, hi=math.inf)
        number(self.command_lag_s, "command_lag_s", SimulationError, lo=0.0, hi=MAX_ACTUATOR_TAU_S)
        outputs = [c.output for c in self.commands]
        repeated = sorted({o for o in outputs if outputs.count(o) > 1})
        if repeated:
            raise SimulationError(f"commands: more than one command on {repeated}; give one per output")


def check_runs_once(duration_s: float, controller_hz: float) -> None:
    """Refuse a flight too short for its controller rate (the law would never run)."""
    if duration_s * controller_hz < 1.0:
        raise SimulationError(f"a flight of {duration_s:g} s at {controller_hz:g} Hz runs the law not once: fly "
                              "longer or at a higher controller rate (controller_hz)")


#: Largest actuator lag time constant [s] a flight accepts (a lag of minutes is a disconnected actuator).
MAX_ACTUATOR_TAU_S = 10.0
#: Largest input effectiveness factor a flight accepts (0 is a failed actuator).
MAX_EFFECTIVENESS = 10.0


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
    envelope : Envelope
        The aircraft's envelope with the configuration's overrides.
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
    envelope: Envelope = field(default_factory=Envelope)
