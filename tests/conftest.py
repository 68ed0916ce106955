import hashlib
import pickle

import pytest

import flightsmc.methods

_design = flightsmc.methods.design
_designs: dict[str, object] = {}


def _design_once(triple, method_name="auto", **options):
    """``flightsmc.methods.design``, made once per test run for each set of inputs.

    The main job's tuned design takes a minute or more and a dozen tests fly it: the first call designs, the
    others get the same (frozen) design. The key is a hash of the pickled inputs (the triple's matrices and
    names, the method, every option); inputs that do not pickle are designed every time, and a design that
    raises is never kept, so every error test still runs the design.
    """
    try:
        key = hashlib.sha256(pickle.dumps((triple, method_name, sorted(options.items())), protocol=5)).hexdigest()
    except (pickle.PicklingError, TypeError, AttributeError):
        return _design(triple, method_name, **options)
    if key not in _designs:
        _designs[key] = _design(triple, method_name, **options)
    return _designs[key]


flightsmc.methods.design = _design_once


@pytest.fixture(scope="session")
def thesis_designs():
    """The registry's design (method auto, defaults, 60 Hz) of every thesis example, keyed by id."""
    from reference_systems import thesis_examples, thesis_triple

    from flightsmc.methods import design

    return {eid: design(thesis_triple(eid)) for eid in thesis_examples()}
