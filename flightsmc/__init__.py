"""flightsmc: robust output-feedback sliding-mode flight control.

The data flow: :class:`DesignTriple` → :func:`analyze` → canonical form → robust placement →
sliding-mode design → :class:`Controller` → simulation or JSBSim flight.
"""

from .errors import (
    AircraftError,
    DesignError,
    FlightPointError,
    FlightSmcError,
    LinearisationError,
    RegionError,
    SimulationError,
    StructureError,
    TrimError,
    TripleError,
)
from .triple import DesignTriple, load_triple

__version__ = "0.1.0"

__all__ = [
    "AircraftError",
    "DesignError",
    "DesignTriple",
    "FlightPointError",
    "FlightSmcError",
    "LinearisationError",
    "RegionError",
    "SimulationError",
    "StructureError",
    "TrimError",
    "TripleError",
    "load_triple",
]
