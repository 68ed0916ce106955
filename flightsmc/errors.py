"""One exception hierarchy for flightsmc, rooted at :class:`FlightSmcError`.

Every message says what was expected, what came, and what to try. The CLI prints the message
of any :class:`FlightSmcError` and exits with status 2, never with a traceback.
"""

from __future__ import annotations

__all__ = [
    "FlightSmcError",
    "TripleError",
    "DesignError",
    "StructureError",
    "RegionError",
    "SimulationError",
    "AircraftError",
    "FlightPointError",
    "TrimError",
    "LinearisationError",
    "CampaignError",
    "OutputError",
]


class FlightSmcError(Exception):
    """Base class of every error flightsmc raises on purpose."""


class TripleError(FlightSmcError, ValueError):
    """A design triple (A, B, C) or its JSON is malformed: shapes, numbers, names or keys."""


class DesignError(FlightSmcError):
    """A design step cannot be carried out with the given options."""


class StructureError(DesignError):
    """The triple lacks a structural property the chosen method needs.

    Examples: (A, B) uncontrollable, rank(CB) < m, unstable invariant zeros for the static
    design, Kimura–Davison failing on the working triple.
    """


class RegionError(DesignError, ValueError):
    """A pole region is empty, malformed or cannot be reached."""


class SimulationError(FlightSmcError):
    """A simulation could not be set up (the plant does not match the design, bad x0)."""


class AircraftError(FlightSmcError, ValueError):
    """An aircraft catalogue file is malformed or names an unknown model or property."""


class FlightPointError(FlightSmcError, ValueError):
    """A flight-point string or grid cannot be parsed."""


class TrimError(FlightSmcError):
    """An aircraft could not be trimmed at a flight point."""


class LinearisationError(FlightSmcError):
    """A linearisation about a trim point failed or is not consistent under step halving."""


class CampaignError(FlightSmcError, ValueError):
    """A campaign file is malformed, or its output directory holds another campaign's results."""


class OutputError(FlightSmcError, ValueError):
    """An output cannot be written where asked: the path is a directory, its folder is missing or
    unwritable, or it would land outside the folder the user named."""
