"""Structural analysis against the thesis examples (shared/reference/thesis_examples.json)."""

import numpy as np
import pytest
from reference_systems import thesis_examples, thesis_triple

from flightsmc.analysis import analyze, invariant_zeros
from flightsmc.triple import DesignTriple

EXAMPLES = sorted(thesis_examples())


def _expected_zeros(values):
    out = []
    for v in values:
        out.append(complex(v[0], v[1]) if isinstance(v, list) else complex(v))
    return np.sort_complex(np.array(out))


@pytest.mark.parametrize("example_id", EXAMPLES)
def test_reproduces_every_expect_field(example_id):
    """Every `expect` field of the thesis examples (§4.9.2, §5.5.1, §6.7.1, §6.7.2)."""
    expect = thesis_examples()[example_id]["expect"]
    an = analyze(thesis_triple(example_id))
    for key in ("n", "m", "p", "controllable", "observable", "rank_CB", "minimum_phase", "method"):
        assert getattr(an, key) == expect[key], key
    if "kimura_davison" in expect:
        assert an.kimura_davison is expect["kimura_davison"]
    np.testing.assert_allclose(np.sort_complex(an.invariant_zeros), _expected_zeros(expect["invariant_zeros"]),
                               atol=1e-6)
    if "open_loop_poles" in expect:
        np.testing.assert_allclose(np.sort(an.open_loop_poles.real), np.sort(expect["open_loop_poles"]),
                                   atol=1e-9)


def test_reason_names_the_failing_condition():
    assert "Kimura-Davison fails" in analyze(thesis_triple("thesis-5.5.1")).reason
    assert "1.2" in analyze(thesis_triple("thesis-6.7.2")).reason


def test_zeros_of_a_known_square_system():
    # G(s) = (s + 2) / ((s + 1)(s + 3)) in controllable canonical form: one zero at -2.
    A = np.array([[0.0, 1.0], [-3.0, -4.0]])
    z = invariant_zeros(A, np.array([[0.0], [1.0]]), np.array([[2.0, 1.0]]))
    np.testing.assert_allclose(z, [-2.0], atol=1e-10)


def test_uncontrollable_and_cb_rank_deficient():
    unc = DesignTriple([[-1.0, 0.0], [0.0, -2.0]], [[1.0], [0.0]], [[1.0, 1.0]])
    an = analyze(unc)
    assert not an.controllable and an.method == "none" and "not controllable" in an.reason
    # Double integrator measured in position only: CB = 0.
    di = DesignTriple([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]])
    an = analyze(di)
    assert an.rank_CB == 0 and an.method == "none" and "CB = 0" in an.reason


def test_reference_data_is_the_shared_copy():
    # tests/data/thesis_examples.json is the project's one copy of the verified thesis triples; where the workplace's
    # shared reference is present next to the checkout, the two must be identical (no drift).
    import json
    from pathlib import Path

    shared = Path(__file__).resolve().parents[2] / "shared" / "reference" / "thesis_examples.json"
    if not shared.is_file():
        pytest.skip("no shared reference next to this checkout")
    ours = Path(__file__).resolve().parent / "data" / "thesis_examples.json"
    assert json.loads(ours.read_text()) == json.loads(shared.read_text())
