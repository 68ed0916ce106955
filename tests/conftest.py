import fcntl
import hashlib
import os
import pickle
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

import flightsmc.methods

# The property tests draw the same examples on every machine and run (a fresh CI machine must not be the one that
# happens on a new failing example): a failure found here is kept as a regression test of its own.
settings.register_profile("flightsmc", derandomize=True)
settings.load_profile("flightsmc")

_design = flightsmc.methods.design
_designs: dict[str, object] = {}
#: The folder the test processes (pytest-xdist's workers) share their designs through, made by the controller.
_CACHE_VARIABLE = "FLIGHTSMC_TEST_DESIGN_CACHE"


def _design_once(triple, method_name="auto", **options):
    """``flightsmc.methods.design``, made once per test run for each set of inputs.

    The main job's tuned design takes a minute or more and a dozen tests fly it: the first call designs, the
    others get the same design (from memory, or pickled by the worker that made it, which holds a lock on it
    meanwhile). The key is a hash of the pickled inputs (the triple's matrices and names, the method, every
    option); inputs that do not pickle are designed every time, and a design that raises is never kept, so
    every error test still runs the design.
    """
    try:
        key = hashlib.sha256(pickle.dumps((triple, method_name, sorted(options.items())), protocol=5)).hexdigest()
    except (pickle.PicklingError, TypeError, AttributeError):
        return _design(triple, method_name, **options)
    if key in _designs:
        return _designs[key]
    folder = os.environ.get(_CACHE_VARIABLE)
    if not folder or not Path(folder).is_dir():
        _designs[key] = _design(triple, method_name, **options)
        return _designs[key]
    path = Path(folder) / f"{key}.pickle"
    with open(Path(folder) / f"{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            _designs[key] = pickle.loads(path.read_bytes())
        else:
            _designs[key] = _design(triple, method_name, **options)
            path.write_bytes(pickle.dumps(_designs[key], protocol=5))
    return _designs[key]


flightsmc.methods.design = _design_once


@pytest.fixture
def uncached_design():
    """``flightsmc.methods.design`` itself, not the test run's cache of it (a test that designs twice on purpose)."""
    return _design


def pytest_configure(config):
    if not hasattr(config, "workerinput") and _CACHE_VARIABLE not in os.environ:  # the controller, or no xdist
        os.environ[_CACHE_VARIABLE] = tempfile.mkdtemp(prefix="flightsmc-test-designs-")
        config._flightsmc_design_cache = os.environ[_CACHE_VARIABLE]


def pytest_unconfigure(config):
    folder = getattr(config, "_flightsmc_design_cache", None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)
        os.environ.pop(_CACHE_VARIABLE, None)


@pytest.fixture(scope="session")
def thesis_designs():
    """The registry's design (method auto, defaults, 60 Hz) of every thesis example, keyed by id."""
    from reference_systems import thesis_examples, thesis_triple

    from flightsmc.methods import design

    return {eid: design(thesis_triple(eid)) for eid in thesis_examples()}
