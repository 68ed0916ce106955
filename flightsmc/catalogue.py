"""Where the shipped data lives: the aircraft catalogue and the scenario scripts.

The repository keeps them at its top level (``aircraft/*.toml``, ``scenarios/*.py`` and ``*.toml``), where
they are written; the wheel carries copies inside the package (``flightsmc/_data/aircraft``,
``flightsmc/_data/scenarios``, see ``[tool.hatch.build.targets.wheel.force-include]`` in pyproject.toml),
found through :mod:`importlib.resources`. In a source checkout (an editable install) the package has no
``_data`` and the top-level folders are used. ``FLIGHTSMC_AIRCRAFT_DIR`` overrides the aircraft folder.
"""

from __future__ import annotations

import importlib.resources
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType

from .errors import FlightSmcError

__all__ = ["aircraft_dir", "scenario_dir", "scenario_names", "scenario_path", "load_scenario"]


def _data_dir(kind: str) -> Path:
    packaged = importlib.resources.files("flightsmc").joinpath("_data", kind)
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[1] / kind  # a source checkout


def aircraft_dir() -> Path:
    """The folder of the aircraft catalogue (``<name>.toml``)."""
    override = os.environ.get("FLIGHTSMC_AIRCRAFT_DIR")
    return Path(override) if override else _data_dir("aircraft")


def scenario_dir() -> Path:
    """The folder of the scenario scripts and campaign files."""
    return _data_dir("scenarios")


def scenario_names() -> list[str]:
    """The names of the runnable scenarios (scripts with a ``SPEC`` or a ``main``), sorted."""
    return sorted(p.stem for p in scenario_dir().glob("*.py") if not p.stem.startswith("_"))


def scenario_path(name: str) -> Path:
    """The script of scenario ``name`` (a plain name from :func:`scenario_names`, never a path).

    Raises
    ------
    FlightSmcError
        Naming the known scenarios.
    """
    from .safe_io import plain_name

    plain_name(str(name), "a scenario (a catalogue name, not a file)", FlightSmcError)
    path = scenario_dir() / f"{name}.py"
    if not path.is_file():
        raise FlightSmcError(f"no scenario {name!r} in {scenario_dir()}; known: {', '.join(scenario_names())}")
    return path


def load_scenario(name: str) -> ModuleType:
    """The module of scenario ``name``, imported from its script (its ``SPEC``, ``main``, ``__doc__``)."""
    path = scenario_path(name)
    spec = importlib.util.spec_from_file_location(f"flightsmc_scenario_{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
