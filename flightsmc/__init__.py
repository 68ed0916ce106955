"""flightsmc: robust output-feedback sliding-mode flight control.

The data flow: aircraft + flight point → :func:`trim` → :func:`linearize` (a :class:`DesignTriple`) →
:func:`analyze` → :func:`design` (any method by name: an :class:`SMCDesign`) → :func:`fly` (JSBSim, a
:class:`FlightRun`) or :func:`simulate` (linear). For example::

    import flightsmc as fs

    tp = fs.trim("f16", "mach=0.30,alt_ft=5000")
    triple = fs.linearize(tp, "longitudinal")
    print(fs.analyze(triple).method)                      # observer: the (q, V) channel is not minimum phase
    d = fs.design(triple, "auto")                         # tuned for light turbulence at 60 Hz
    cfg = fs.FlightConfig(duration_s=20, commands=(fs.Command.parse("q=doublet:0.05@2/2"),),
                          turbulence=fs.Turbulence.preset("light"))
    run = fs.fly(d, tp, cfg)
    print(run.end_reason, run.metrics["tracking"]["q"]["rms"])

The names below are imported on first use, so ``import flightsmc`` stays light.
"""

import os as _os

# flightsmc's matrices have a few dozen rows at most: a threaded BLAS only spins its worker threads
# after every call, taking the second core from JSBSim (and, in a Dask campaign, from the other
# worker). One BLAS thread, unless the user has chosen otherwise; this takes effect when flightsmc
# is imported before numpy.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

from . import methods as _methods  # noqa: E402,F401  (registers every method's runtime law)
from .errors import (  # noqa: E402
    AircraftError,
    CampaignError,
    DesignError,
    FlightPointError,
    FlightSmcError,
    LinearisationError,
    OutputError,
    RegionError,
    SimulationError,
    StructureError,
    TrimError,
    TripleError,
)
from .triple import DesignTriple, load_triple  # noqa: E402

__version__ = "0.1.0"

#: Public name -> (module, attribute), imported on first access (PEP 562).
_LAZY = {
    "trim": ("flightsmc.flight.trim", "trim"),
    "TrimPoint": ("flightsmc.flight.trim", "TrimPoint"),
    "linearize": ("flightsmc.flight.linearise", "linearise"),
    "linearise": ("flightsmc.flight.linearise", "linearise"),
    "analyze": ("flightsmc.analysis", "analyze"),
    "Analysis": ("flightsmc.analysis", "Analysis"),
    "design": ("flightsmc.methods", "design"),
    "METHODS": ("flightsmc.methods", "METHODS"),
    "SMCDesign": ("flightsmc.smcdesign", "SMCDesign"),
    "load_design": ("flightsmc.smcdesign", "load_design"),
    "fly": ("flightsmc.flight.closed_loop", "fly"),
    "FlightConfig": ("flightsmc.flight.closed_loop", "FlightConfig"),
    "FlightRun": ("flightsmc.flight.closed_loop", "FlightRun"),
    "Command": ("flightsmc.flight.closed_loop", "Command"),
    "Turbulence": ("flightsmc.flight.closed_loop", "Turbulence"),
    "simulate": ("flightsmc.linear_sim", "simulate_linear"),
    "load_aircraft": ("flightsmc.flight.aircraft", "load_aircraft"),
    "PoleRegion": ("flightsmc.robust", "PoleRegion"),
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'flightsmc' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "AircraftError", "CampaignError", "DesignError", "FlightPointError", "FlightSmcError", "LinearisationError",
    "OutputError", "RegionError", "SimulationError", "StructureError", "TrimError", "TripleError",
    "DesignTriple", "load_triple", *_LAZY,
]
