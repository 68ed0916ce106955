"""The envelope a flight must stay inside: where a run ends as diverged or departed.

Checked every controller step by both runners (:func:`flightsmc.flight.closed_loop.departure_reason`). An
aircraft's catalogue file may state its own (``[envelope_limits]``, :func:`parse_envelope`); a
:class:`~flightsmc.flight.config.FlightConfig` field that is set overrides the aircraft's
(:meth:`Envelope.with_overrides`). "Diverged" is the model's or the law's breakdown (NaN, α or load factor out of
range, the ground); "departed" is the aircraft leaving the flight it was asked to fly (bank, pitch, body rates,
airspeed, altitude).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from ..errors import FlightSmcError, SimulationError
from ..safe_io import number

__all__ = ["Envelope", "ENVELOPE_KEYS", "parse_envelope"]

Pair = tuple[float, float]


@dataclass(frozen=True)
class Envelope:
    """Limits of a flight (degrees, g, deg/s, ft/s, ft). The defaults are wide enough for any catalogue aircraft
    in normal flight: a run that crosses one has left the flight it was flying.

    Attributes
    ----------
    alpha_limits_deg, nz_limits : (lo, hi)
        Angle of attack and load factor (diverged outside).
    min_agl_ft : float
        Height above ground below which the run is ground contact (diverged).
    bank_limit_deg : float
        |φ| beyond it is departed.
    pitch_limits_deg : (lo, hi)
        θ outside is departed.
    body_rate_limit_dps : float
        Any of |p|, |q|, |r| beyond it is departed (a spin or a tumble).
    speed_limits_fps : (lo, hi)
        True airspeed outside is departed (default: above 0, no upper bound).
    altitude_limits_ft : (lo, hi)
        Altitude above sea level outside is departed (default: none).
    """

    alpha_limits_deg: Pair = (-20.0, 40.0)
    nz_limits: Pair = (-4.0, 9.5)
    min_agl_ft: float = 20.0
    bank_limit_deg: float = 90.0
    pitch_limits_deg: Pair = (-60.0, 60.0)
    body_rate_limit_dps: float = 300.0
    speed_limits_fps: Pair = (0.0, math.inf)
    altitude_limits_ft: Pair = (-math.inf, math.inf)

    def __post_init__(self) -> None:
        check_envelope_values({f.name: getattr(self, f.name) for f in fields(self)}, "envelope", SimulationError)

    def with_overrides(self, values: Mapping[str, Any]) -> Envelope:
        """This envelope with each limit of ``values`` that is not None in its place (``FlightConfig``'s)."""
        given = {k: values[k] for k in ENVELOPE_KEYS if values.get(k) is not None}
        return replace(self, **given) if given else self


ENVELOPE_KEYS = tuple(f.name for f in fields(Envelope))
_PAIRS = {"alpha_limits_deg", "nz_limits", "pitch_limits_deg", "speed_limits_fps", "altitude_limits_ft"}
_OPEN = {"speed_limits_fps", "altitude_limits_ft"}  # may be unbounded


def check_envelope_values(values: Mapping[str, Any], where: str, error: type[FlightSmcError]) -> None:
    """Check limits given by name (pairs lo < hi, positive bounds), for the dataclasses and the catalogue."""
    for name, value in values.items():
        if value is None:
            continue
        if name in _PAIRS:
            if not (isinstance(value, (tuple, list)) and len(value) == 2):
                raise error(f"{where}.{name}: expected a pair (lo, hi), got {value!r}")
            lo, hi = (_limit(v, f"{where}.{name}", error, unbounded_ok=name in _OPEN) for v in value)
            if not hi > lo:
                raise error(f"{where}.{name}: expected (lo, hi) with lo < hi, got {tuple(value)}")
        elif name == "min_agl_ft":
            number(value, f"{where}.{name}", error)
        elif name == "bank_limit_deg":
            number(value, f"{where}.{name}", error, lo=0.0, lo_open=True, hi=180.0)
        else:
            number(value, f"{where}.{name}", error, lo=0.0, lo_open=True, hi=3600.0)


def _limit(value: Any, name: str, error: type[FlightSmcError], *, unbounded_ok: bool) -> float:
    if unbounded_ok and isinstance(value, float) and math.isinf(value):
        return value
    return number(value, name, error)


def parse_envelope(table: Mapping[str, Any], where: str, error: type[FlightSmcError]) -> Envelope:
    """An aircraft's ``[envelope_limits]`` table (keys as :class:`Envelope`'s fields; pairs as two-element
    arrays), over the defaults.

    Raises
    ------
    error
        On an unknown key (naming the known ones) or a value out of range.
    """
    unknown = sorted(set(table) - set(ENVELOPE_KEYS))
    if unknown:
        raise error(f"{where}: unknown key(s) {unknown}; the known ones are {list(ENVELOPE_KEYS)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in table.items()}
    check_envelope_values(values, where, error)
    return Envelope().with_overrides(values)
