"""Flight points: where an aircraft is trimmed, written as ``key=value`` strings.

A flight point fixes exactly one airspeed and one altitude, and optionally the flight-path
angle, the bank angle and the heading::

    mach=0.45,alt_ft=10000
    vc_kts=60,alt_ft=500,gamma_deg=0
    vt_fps=0,alt_ft=500                  (hover)

Keys (units in the name):

===============  ======================================================  ===========
key              meaning                                                 default
===============  ======================================================  ===========
``mach``         Mach number (exactly one of mach / vc_kts / vt_fps)     --
``vc_kts``       calibrated airspeed, knots                              --
``vt_fps``       true airspeed, ft/s                                     --
``alt_ft``       altitude above mean sea level, ft (required)            --
``gamma_deg``    flight-path angle, deg (positive climbing)              0
``phi_deg``      bank angle for a steady coordinated turn, deg           0
``psi_deg``      heading (and ground track), deg                         0
===============  ======================================================  ===========

A *grid* (for envelopes) gives each key either one value, a ``|``-separated list, or a linear
range ``start:stop:count`` (both ends included)::

    mach=0.3:0.6:4,alt_ft=5000:15000:3        -> 4 x 3 = 12 points
    mach=0.3|0.45|0.5,alt_ft=5000|10000,gamma_deg=0

Points of a grid are ordered with the first key varying slowest.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass

from ..errors import FlightPointError
from ..safe_io import expect

__all__ = ["SPEED_KEYS", "FLIGHT_POINT_KEYS", "MAX_GRID_POINTS", "FlightPoint", "parse_flight_point", "parse_grid"]

MAX_GRID_POINTS = 10_000
"""Most points a grid may have (each is a trim and a linearisation: 10 000 take hours); refused
before any work."""

SPEED_KEYS = ("mach", "vc_kts", "vt_fps")
"""Airspeed keys; a flight point has exactly one of them."""

FLIGHT_POINT_KEYS = SPEED_KEYS + ("alt_ft", "gamma_deg", "phi_deg", "psi_deg")
"""Every key a flight point accepts."""

_LIMITS = {
    "mach": (0.0, 5.0),
    "vc_kts": (0.0, 2000.0),
    "vt_fps": (0.0, 5000.0),
    "alt_ft": (-1500.0, 150000.0),
    "gamma_deg": (-90.0, 90.0),
    "phi_deg": (-85.0, 85.0),
    "psi_deg": (-360.0, 360.0),
}


@dataclass(frozen=True)
class FlightPoint:
    """One flight condition to trim at.

    Parameters
    ----------
    speed_key : {"mach", "vc_kts", "vt_fps"}
        Which airspeed is given.
    speed : float
        The airspeed in the unit of ``speed_key`` (Mach number, knots CAS or ft/s TAS).
    alt_ft : float
        Altitude above mean sea level, ft.
    gamma_deg : float
        Flight-path angle, deg, positive climbing.
    phi_deg : float
        Bank angle of a steady coordinated turn, deg (0: straight flight).
    psi_deg : float
        Heading, deg.
    """

    speed_key: str
    speed: float
    alt_ft: float
    gamma_deg: float = 0.0
    phi_deg: float = 0.0
    psi_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.speed_key not in SPEED_KEYS:
            raise FlightPointError(
                f"speed key {self.speed_key!r} is not one of {list(SPEED_KEYS)}"
            )
        for key, value in self.as_dict().items():
            lo, hi = _LIMITS[key]
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise FlightPointError(
                    f"{key}={value!r} is outside the accepted range [{lo:g}, {hi:g}]"
                )

    def as_dict(self) -> dict[str, float]:
        """The point as ``{key: value}``, with only the keys that differ from their default."""
        out = {self.speed_key: float(self.speed), "alt_ft": float(self.alt_ft)}
        for key in ("gamma_deg", "phi_deg", "psi_deg"):
            value = float(getattr(self, key))
            if value != 0.0:
                out[key] = value
        return out

    @property
    def label(self) -> str:
        """Canonical text form, parseable by :func:`parse_flight_point` (``mach=0.45,alt_ft=10000``)."""
        return ",".join(f"{k}={_fmt(v)}" for k, v in self.as_dict().items())

    def __str__(self) -> str:
        return self.label


def _fmt(value: float) -> str:
    return f"{value:.10g}"


def _split_pairs(text: str, what: str) -> list[tuple[str, str]]:
    if not isinstance(text, str) or not text.strip():
        raise FlightPointError(
            f"empty {what}; expected e.g. 'mach=0.45,alt_ft=10000' or 'vc_kts=60,alt_ft=500'"
        )
    pairs = []
    seen: set[str] = set()
    for item in text.split(","):
        item = item.strip()
        if not item:
            raise FlightPointError(f"{what} {text!r}: empty item between commas")
        if "=" not in item:
            raise FlightPointError(
                f"{what} {text!r}: item {item!r} is not key=value; expected e.g. 'mach=0.45'"
            )
        key, _, value = item.partition("=")
        key = key.strip().lower()
        if key not in FLIGHT_POINT_KEYS:
            raise FlightPointError(
                f"{what} {text!r}: unknown key {key!r}; known keys are {list(FLIGHT_POINT_KEYS)}"
            )
        if key in seen:
            raise FlightPointError(f"{what} {text!r}: key {key!r} given twice")
        seen.add(key)
        pairs.append((key, value.strip()))
    return pairs


def _number(key: str, text: str, source: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FlightPointError(f"{source}: {key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise FlightPointError(f"{source}: {key}={text!r} is not a finite number")
    return value


def _build(values: dict[str, float], source: str) -> FlightPoint:
    speeds = [k for k in SPEED_KEYS if k in values]
    if len(speeds) != 1:
        raise FlightPointError(
            f"{source}: expected exactly one airspeed key of {list(SPEED_KEYS)}, got "
            f"{speeds or 'none'}"
        )
    if "alt_ft" not in values:
        raise FlightPointError(f"{source}: missing alt_ft (altitude above sea level, ft)")
    try:
        return FlightPoint(
            speed_key=speeds[0],
            speed=values[speeds[0]],
            alt_ft=values["alt_ft"],
            gamma_deg=values.get("gamma_deg", 0.0),
            phi_deg=values.get("phi_deg", 0.0),
            psi_deg=values.get("psi_deg", 0.0),
        )
    except FlightPointError as exc:
        raise FlightPointError(f"{source}: {exc}") from None


def parse_flight_point(text: str | FlightPoint) -> FlightPoint:
    """Parse ``"mach=0.45,alt_ft=10000"`` into a :class:`FlightPoint`.

    Raises
    ------
    FlightPointError
        On an unknown or repeated key, a non-number, a missing altitude, zero or two airspeeds,
        or a value out of range. The message quotes the text.
    """
    if isinstance(text, FlightPoint):
        return text
    expect(text, str, "flight point", FlightPointError, hint="e.g. 'mach=0.45,alt_ft=10000' or a FlightPoint")
    source = f"flight point {text!r}"
    values = {k: _number(k, v, source) for k, v in _split_pairs(text, "flight point")}
    return _build(values, source)


def _grid_values(key: str, text: str, source: str) -> list[float]:
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise FlightPointError(
                f"{source}: {key}={text!r}: a range is start:stop:count, e.g. 0.3:0.6:4"
            )
        start, stop = _number(key, parts[0], source), _number(key, parts[1], source)
        try:
            count = int(parts[2])
        except ValueError:
            raise FlightPointError(
                f"{source}: {key}={text!r}: the count {parts[2]!r} must be a whole number"
            ) from None
        if count < 1:
            raise FlightPointError(f"{source}: {key}={text!r}: the count must be at least 1")
        if count > MAX_GRID_POINTS:
            raise FlightPointError(f"{source}: {key}={text!r}: the count {count} exceeds the limit of "
                                   f"{MAX_GRID_POINTS} points of a grid")
        if count == 1:
            return [start]
        return [start + (stop - start) * i / (count - 1) for i in range(count)]
    return [_number(key, item.strip(), source) for item in text.split("|")]


def parse_grid(text: str | Iterable[str]) -> list[FlightPoint]:
    """Parse a grid (``mach=0.3:0.6:4,alt_ft=5000:15000:3``) into its flight points.

    ``text`` may also be a sequence of single flight-point strings.

    Returns
    -------
    list of FlightPoint
        The Cartesian product of the key values, first key varying slowest.

    Raises
    ------
    FlightPointError
        As :func:`parse_flight_point`, and on malformed ranges or lists.
    """
    if not isinstance(text, str):
        return [parse_flight_point(item) for item in text]
    source = f"grid {text!r}"
    pairs = _split_pairs(text, "grid")
    keys = [k for k, _ in pairs]
    axes = [_grid_values(k, v, source) for k, v in pairs]
    size = math.prod(len(a) for a in axes)
    if size > MAX_GRID_POINTS:
        raise FlightPointError(f"{source}: {' x '.join(str(len(a)) for a in axes)} = {size} points exceeds the limit "
                               f"of {MAX_GRID_POINTS} points of a grid; split it into several")
    points = []
    for combo in itertools.product(*axes):
        points.append(_build(dict(zip(keys, combo, strict=True)), source))
    return points
