import pytest


@pytest.fixture(scope="session")
def thesis_designs():
    """The registry's design (method auto, defaults, 60 Hz) of every thesis example, keyed by id."""
    from reference_systems import thesis_examples, thesis_triple

    from flightsmc.methods import design

    return {eid: design(thesis_triple(eid)) for eid in thesis_examples()}
