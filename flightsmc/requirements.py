"""What a design must meet, and the table that says whether it does: margins, effectiveness, RMS and limits.

:class:`Requirements` states them once; every design (sliding-mode or baseline) is checked against the same
ones by :func:`requirement_table`, on the loop it flies: its runtime law linearised over one controller
period inside its boundary layer (:func:`~flightsmc.sampled.linearise_law`) on the plant held by ZOH.

*Hard* requirements refuse a design (``flightsmc design`` exits 2 and writes nothing unless told to accept it):
the sampled loop's decay at the controller rate, the balanced disk margins at the plant input (each input's
loop and all at once; MIL-F-9490D asks 6 dB / 45°) and each input's effectiveness range (the matched
uncertainty sliding modes are for). *Predicted* requirements are reported, not refused (the flight is the
verdict): each output's RMS in the stated turbulence against its acceptable RMS, and in each turbulence level
of ``limit_turbulence`` every input's kσ excursion inside its headroom from trim to the nearer stop and its 2σ
rate inside its rate limit (:func:`~flightsmc.gusts.closed_loop_rms`, the MIL-F-8785C Dryden model at the
triple's flight condition), and a stable controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DesignError
from .flight_tuning import TURBULENCE_LEVELS, has_flight_condition, input_headroom, input_limits_known
from .gusts import DiscreteLoop, closed_loop_rms, flight_condition, gust_model_for
from .ideal_model import unit_scale
from .manoeuvre import (
    MANOEUVRE_POSITION_SHARE,
    MANOEUVRE_RATE_SHARE,
    checked_manoeuvre,
    default_manoeuvres,
    manoeuvre_for,
)
from .margins import EFFECTIVENESS_REQUIRED, MIL_GAIN_DB, MIL_PHASE_DEG
from .margins import requirement_table as margin_rows
from .margins import unmet as margin_unmet
from .safe_io import expect
from .sampled import SampledLoop
from .triple import DesignTriple

__all__ = ["Requirements", "requirement_table", "hard_unmet", "design_unmet", "predicted_unmet", "plant_set_unmet",
           "DEFAULT_LIMIT_TURBULENCE"]

#: The turbulence levels in which every input must stay inside its limits, by default.
DEFAULT_LIMIT_TURBULENCE = ("light", "moderate")


def _positive(value: Any, what: str, *, least: float = 0.0, closed: bool = False) -> float:
    bad = isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
    if bad or value < least or (value == least and not closed):
        raise DesignError(f"requirements: {what} must be a finite number {'>=' if closed else '>'} {least:g}, "
                          f"got {value!r}")
    return float(value)


def _level(value: Any, what: str) -> str:
    if value not in TURBULENCE_LEVELS:
        raise DesignError(f"requirements: {what} must be one of {sorted(TURBULENCE_LEVELS)}, got {value!r}")
    return str(value)


@dataclass(frozen=True)
class Requirements:
    """The requirements a design is held to (module notes); the defaults are what a user can rely on.

    Attributes
    ----------
    acceptable_rms : mapping of output name to float, optional
        Acceptable RMS of each output in ``turbulence``, in its unit (rad, rad/s, ft/s). An output not named
        gets a quarter of its unit's typical command (:func:`~flightsmc.ideal_model.unit_scale`: 0.0125 rad or
        rad/s, 2.5 ft/s); the integrals of integral action get none.
    turbulence : {"light", "moderate", "severe"}
        The turbulence of ``acceptable_rms`` (:data:`~flightsmc.flight_tuning.TURBULENCE_LEVELS`).
    limit_turbulence : tuple of str
        The levels in which each input must stay inside its position headroom at ``limit_sigmas`` σ and its
        2σ rate inside its rate limit.
    limit_sigmas : float
        k of the kσ excursion [-], at least 1.
    gain_margin_db, phase_margin_deg : float
        Least balanced disk margins at the plant input [dB], [deg], each input's loop and all at once.
    effectiveness : (float, float)
        The range of each input's effectiveness (a factor on the applied input, unknown to the law) over
        which the sampled loop must stay stable with its required decay [-].
    decay_rate : float, optional
        Least decay rate of a tuned loop [1/s] (default: the tuning's, 0.02 1/s with integral action and
        0.01 1/s without, :func:`~flightsmc.flight_tuning.tuning_decay_rate`).
    flight_points : tuple of str
        Other flight points (``mach=0.45,alt_ft=10000``) the design must hold on: the triple's channel trimmed
        and linearised there, scored by the tuning beside the design point.
    actuator_tau_s : mapping of input name to float, optional
        First-order lags [s] on those inputs of the plants of ``flight_points`` (actuators slower than the
        linearisation's).
    manoeuvre : mapping of output name to float, optional
        The doublet (2 s each way) of each named output, in its unit, the loop must fly inside its input limits:
        position-limited on at most :data:`~flightsmc.manoeuvre.MANOEUVRE_POSITION_SHARE` and rate-limited on at
        most :data:`~flightsmc.manoeuvre.MANOEUVRE_RATE_SHARE` of the steps, on the sampled linear loop with the
        inputs' limits and the ideal model's feedforward (:mod:`flightsmc.manoeuvre`; large commands are what the
        turbulence rows cannot see); the tunings score it too. Default
        :func:`~flightsmc.manoeuvre.default_manoeuvres`: each angle or angular rate integral action would hold at
        twice its unit's typical command (0.1 rad, 0.1 rad/s); ``{}`` asks none.
    """

    acceptable_rms: Mapping[str, float] | None = field(default=None, compare=False)
    turbulence: str = "light"
    limit_turbulence: tuple[str, ...] = DEFAULT_LIMIT_TURBULENCE
    limit_sigmas: float = 3.0
    gain_margin_db: float = MIL_GAIN_DB
    phase_margin_deg: float = MIL_PHASE_DEG
    effectiveness: tuple[float, float] = EFFECTIVENESS_REQUIRED
    decay_rate: float | None = None
    flight_points: tuple[str, ...] = ()
    actuator_tau_s: Mapping[str, float] | None = field(default=None, compare=False)
    manoeuvre: Mapping[str, float] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        rms = self.acceptable_rms
        if rms is not None:
            expect(rms, Mapping, "requirements: acceptable_rms", DesignError, hint="a mapping like {'theta': 0.005}")
            object.__setattr__(self, "acceptable_rms",
                               {str(k): _positive(v, f"acceptable RMS of {k!r}") for k, v in rms.items()})
        _level(self.turbulence, "turbulence")
        levels = tuple(self.limit_turbulence)
        for level in levels:
            _level(level, "each of limit_turbulence")
        object.__setattr__(self, "limit_turbulence", levels)
        object.__setattr__(self, "limit_sigmas", _positive(self.limit_sigmas, "limit_sigmas", least=1.0, closed=True))
        object.__setattr__(self, "gain_margin_db", _positive(self.gain_margin_db, "gain_margin_db"))
        object.__setattr__(self, "phase_margin_deg", _positive(self.phase_margin_deg, "phase_margin_deg"))
        lo, hi = (float(v) for v in self.effectiveness)
        if not (0.0 <= lo <= 1.0 <= hi and math.isfinite(hi)):
            raise DesignError(f"requirements: effectiveness must be a range [lo, hi] with 0 <= lo <= 1 <= hi, "
                              f"got {self.effectiveness!r}")
        object.__setattr__(self, "effectiveness", (lo, hi))
        if self.decay_rate is not None:
            object.__setattr__(self, "decay_rate", _positive(self.decay_rate, "decay_rate"))
        points = (self.flight_points,) if isinstance(self.flight_points, str) else tuple(self.flight_points)
        if not all(isinstance(p, str) and p for p in points):
            raise DesignError(f"requirements: flight_points must be flight-point texts like 'mach=0.45,alt_ft=10000', "
                              f"got {self.flight_points!r}")
        object.__setattr__(self, "flight_points", points)
        lags = self.actuator_tau_s
        if lags is not None:
            expect(lags, Mapping, "requirements: actuator_tau_s", DesignError, hint="a mapping like {'throttle': 0.5}")
            if not points:
                raise DesignError("requirements: actuator_tau_s puts lags on the plants of flight_points; name the "
                                  "points too")
            object.__setattr__(self, "actuator_tau_s", {str(k): _positive(v, f"lag of {k!r}") for k, v in lags.items()})
        if self.manoeuvre is not None:
            object.__setattr__(self, "manoeuvre", checked_manoeuvre(self.manoeuvre, "requirements: manoeuvre"))

    def tuning_options(self) -> dict[str, Any]:
        """The flight tunings' options that state these requirements (``output_scale``, ``turbulence``,
        ``limit_sigmas``, ``decay_rate``, ``tuning_points``, ``tuning_actuator_tau_s``, ``manoeuvre``), the unset
        ones left out."""
        given = {"output_scale": self.acceptable_rms or None, "turbulence": self.turbulence,
                 "limit_sigmas": self.limit_sigmas, "decay_rate": self.decay_rate,
                 "tuning_points": self.flight_points or None, "tuning_actuator_tau_s": self.actuator_tau_s or None,
                 "manoeuvre": self.manoeuvre}
        return {k: v for k, v in given.items() if v is not None}

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> Requirements:
        """The requirements a design's keyword options state: ``output_scale`` (acceptable RMS),
        ``turbulence``, ``limit_sigmas``, ``decay_rate`` and ``manoeuvre`` (None or absent: the default). The plant
        set of ``tuning_plants`` is not stated by name here (it is already linearised)."""
        given = {"acceptable_rms": options.get("output_scale"), "turbulence": options.get("turbulence"),
                 "limit_sigmas": options.get("limit_sigmas"), "decay_rate": options.get("decay_rate"),
                 "manoeuvre": options.get("manoeuvre")}
        return cls(**{k: v for k, v in given.items() if v is not None})

    def acceptable(self, triple: DesignTriple) -> dict[str, float]:
        """The acceptable RMS of each measured output of ``triple`` (stated, or its default)."""
        stated = dict(self.acceptable_rms or {})
        unknown = sorted(set(stated) - set(triple.outputs))
        if unknown:
            raise DesignError(f"requirements: acceptable RMS of {unknown}, which are not outputs of the triple "
                              f"{list(triple.outputs)}")
        return {o: stated.get(o, 0.25 * unit_scale(triple.units.get(o, ""))) for o in triple.outputs}

    def manoeuvres(self, triple: DesignTriple) -> dict[str, float]:
        """The doublet amplitude of each output :attr:`manoeuvre` names (its default when None)."""
        if self.manoeuvre is None:
            return default_manoeuvres(triple)
        unknown = sorted(set(self.manoeuvre) - set(triple.outputs))
        if unknown:
            raise DesignError(f"requirements: a manoeuvre of {unknown}, which are not outputs of the triple "
                              f"{list(triple.outputs)}")
        return dict(self.manoeuvre)

    def to_dict(self) -> dict[str, Any]:
        return {"acceptable_rms": dict(self.acceptable_rms or {}), "turbulence": self.turbulence,
                "limit_turbulence": list(self.limit_turbulence), "limit_sigmas": self.limit_sigmas,
                "gain_margin_db": self.gain_margin_db, "phase_margin_deg": self.phase_margin_deg,
                "effectiveness": list(self.effectiveness), "decay_rate": self.decay_rate,
                "flight_points": list(self.flight_points), "actuator_tau_s": dict(self.actuator_tau_s or {}),
                "manoeuvre": None if self.manoeuvre is None else dict(self.manoeuvre)}


def _row(requirement: str, value: Any, bound: Any, unit: str, met: bool, text: str, *, hard: bool) -> dict[str, Any]:
    return {"requirement": requirement, "value": value, "bound": bound, "unit": unit, "met": bool(met),
            "hard": hard, "text": text}


def _predicted_rows(plant: DesignTriple, loop: SampledLoop, req: Requirements) -> list[dict[str, Any]]:
    """RMS and limit rows of the module notes (none without a flight condition or the inputs' limits)."""
    if not has_flight_condition(plant) or flight_condition(plant)[1] <= 0.0:  # no Dryden model in a hover
        return []
    law = loop.law
    dloop = DiscreteLoop(H_x=law.A_c, H_y=law.B_c, C_u=law.C_c, D_u=law.D_c, T=loop.period)
    headroom, rate_limit = input_headroom(plant)
    rows = []
    levels = dict.fromkeys((req.turbulence, *req.limit_turbulence))
    for level in levels:
        severity, wind = TURBULENCE_LEVELS[level]
        rms = closed_loop_rms(plant, dloop, gust_model_for(plant, severity=severity, windspeed_20ft_fps=wind))
        if level == req.turbulence:
            for o, bound in req.acceptable(plant).items():
                v, unit = rms["outputs"][o], plant.units.get(o, "")
                rows.append(_row(f"{o}: RMS, {level} turbulence", v, bound, unit, v <= bound,
                                 f"{o}: predicted RMS {v:.3g} {unit} in {level} turbulence > acceptable {bound:.3g}",
                                 hard=False))
        if level not in req.limit_turbulence:
            continue
        k = req.limit_sigmas
        for u, head, limit in zip(plant.inputs, headroom, rate_limit, strict=True):
            pos, rate = k * rms["inputs"][u] / head, 2.0 * rms["input_rates"][u] / limit
            rows.append(_row(f"{u}: {k:g} sigma / headroom, {level}", pos, 1.0, "",
                             pos <= 1.0, f"{u}: {k:g} sigma excursion is {pos:.3g} of its headroom in {level} "
                             "turbulence", hard=False))
            rows.append(_row(f"{u}: 2 sigma rate / limit, {level}", rate, 1.0, "",
                             rate <= 1.0, f"{u}: 2 sigma rate is {rate:.3g} of its rate limit in {level} turbulence",
                             hard=False))
    return rows


def _manoeuvre_rows(plant: DesignTriple, loop: SampledLoop, req: Requirements) -> list[dict[str, Any]]:
    """The position- and rate-limited shares of each manoeuvre of ``req``, its worst input (module notes); a doublet
    the ideal model's feedforward alone cannot fly inside the limits says so."""
    flown = manoeuvre_for(plant, loop.period, req.manoeuvres(plant))
    if flown is None:
        return []
    law = loop.law
    shares = flown.shares(loop.Phi, loop.Gamma, loop.C, [(law.A_c, law.B_c, law.C_c, law.D_c)])[0]
    rows: list[dict[str, Any]] = []
    for i, (o, amplitude) in enumerate(zip(flown.outputs, flown.amplitudes, strict=True)):
        unit = plant.units.get(o, "")
        what = f"{o}: doublet of {amplitude:g} {unit}".rstrip()
        why = (" (the ideal model's feedforward alone is at the limits: the doublet asks more than the inputs have)"
               if o in flown.beyond else "")
        for j, (kind, bound) in enumerate((("position", MANOEUVRE_POSITION_SHARE), ("rate", MANOEUVRE_RATE_SHARE))):
            worst = int(np.argmax(shares[i, :, j]))
            v = float(shares[i, worst, j])
            rows.append(_row(f"{what}, {kind}-limited share", v, bound, "", v <= bound,
                             f"{what}: {plant.inputs[worst]} at its {kind} limit on {100 * v:.0f} % of the steps (at "
                             f"most {100 * bound:.0f} %){why}", hard=False))
    return rows


def requirement_table(plant: DesignTriple, loop: SampledLoop, sampled: Mapping[str, Any],
                      robustness: Mapping[str, Any], req: Requirements | None = None) -> list[dict[str, Any]]:
    """Each requirement of ``req`` (default :class:`Requirements`) on a design's loop, its figure and whether it
    is met: one row each with ``requirement``, ``value``, ``bound``, ``unit``, ``met``, ``hard`` and ``text`` (the
    shortfall in words).

    Parameters
    ----------
    plant : DesignTriple
        The plant the design flies (``design.plant``).
    loop : SampledLoop
        Its sampled loop at the controller rate (:func:`~flightsmc.sampled.design_loop`).
    sampled : mapping
        The loop's check (:func:`~flightsmc.sampled.check_design`).
    robustness : mapping
        The design's robustness with ``disk_margin`` and ``effectiveness_range`` (:mod:`flightsmc.margins`).
    """
    req = req or Requirements()
    rate = float(sampled["decay_rate"])
    rows = [_row(f"sampled loop decay at {sampled['hz']:g} Hz", rate, float(sampled["min_decay"]), "1/s",
                 bool(sampled["ok"]), f"sampled loop decays at {rate:.4g} 1/s < {sampled['min_decay']:g} 1/s",
                 hard=True)]
    if req.decay_rate is not None:
        rows.append(_row("slowest decay (stated)", rate, req.decay_rate, "1/s", rate >= req.decay_rate * (1 - 1e-6),
                         f"the slowest mode decays at {rate:.4g} 1/s < the stated {req.decay_rate:g} 1/s", hard=False))
    rows += [{**r, "hard": True} for r in margin_rows(robustness, gain_db=req.gain_margin_db,
                                                      phase_deg=req.phase_margin_deg,
                                                      effectiveness=req.effectiveness)]
    if loop.law.q:
        rho_c = float(np.max(np.abs(np.linalg.eigvals(loop.law.A_c))))
        # Integrators (integral action) sit at 1: a controller is unstable when a mode grows.
        rows.append(_row("controller's own spectral radius", rho_c, 1.0, "", rho_c <= 1.0 + 1e-9,
                         f"the controller's own dynamics are unstable (spectral radius {rho_c:.6g})", hard=False))
    rows += _predicted_rows(plant, loop, req)
    if input_limits_known(plant) and has_flight_condition(plant):
        rows += _manoeuvre_rows(plant, loop, req)
    return rows


def hard_unmet(rows: list[Mapping[str, Any]]) -> list[str]:
    """The shortfall of each hard requirement not met, in the order of the table."""
    return [r["text"] for r in rows if r.get("hard") and not r["met"]]


def predicted_unmet(design: Any) -> list[str]:
    """The predicted requirements a design does not meet (``info["requirements"]`` rows that are not hard)."""
    return [r["text"] for r in design.info.get("requirements") or [] if r.get("hard") is False and not r["met"]]


def plant_set_unmet(design: Any) -> list[str]:
    """Those of :func:`predicted_unmet` at the other plants of the design's plant set (rows with a ``plant``)."""
    return [r["text"] for r in design.info.get("requirements") or []
            if r.get("hard") is False and not r["met"] and "plant" in r]


def acceptable_rms_of(design: Any) -> dict[str, float]:
    """The acceptable RMS of each output of ``design``'s triple in its design units, as the requirements the design
    was held to state it (their defaults for the outputs they do not name); empty for a design held to none (one
    written before designs recorded their requirements)."""
    stated = design.info.get("requirements_stated")
    if not isinstance(stated, Mapping):
        return {}
    given = {o: float(v) for o, v in (stated.get("acceptable_rms") or {}).items() if o in design.triple.outputs}
    return Requirements(acceptable_rms=given or None).acceptable(design.triple)


def design_unmet(design: Any) -> list[str]:
    """The hard requirements a design does not meet: from its table (``info["requirements"]``), or for a design
    file written before its table had a ``hard`` column, its margins against MIL-F-9490D and the effectiveness
    range (:func:`~flightsmc.margins.unmet`)."""
    rows = design.info.get("requirements") or []
    if rows and all("hard" in r for r in rows):
        return hard_unmet(rows)
    return margin_unmet(design.robustness)
