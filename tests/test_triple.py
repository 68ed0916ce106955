"""DesignTriple: validation, JSON round trip, python-control conversion, selection by name."""

import json

import control
import numpy as np
import pytest

from flightsmc import DesignTriple, FlightSmcError, TripleError, load_triple

A = [[0.0, 1.0], [-2.0, -3.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]


def test_defaults_and_sizes():
    t = DesignTriple(A, B, C)
    assert (t.n, t.m, t.p) == (2, 1, 1)
    assert t.states == ("x1", "x2") and t.inputs == ("u1",) and t.outputs == ("y1",)
    np.testing.assert_array_equal(t.D, np.zeros((1, 1)))
    with pytest.raises(ValueError):
        t.A[0, 0] = 5.0  # matrices are read-only


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"A": [[1.0, 2.0]]}, r"A: expected a square matrix, got 1x2"),
        ({"B": [[1.0]]}, r"B: expected shape 2x\?, got 1x1"),
        ({"C": [[1.0, 0.0, 0.0]]}, r"C: expected shape \?x2, got 1x3"),
        ({"A": [[np.nan, 1.0], [0.0, 1.0]]}, r"A: expected finite numbers, got nan at row 0, column 0"),
        ({"B": [[0.0], [np.inf]]}, r"B: expected finite numbers, got inf at row 1"),
        ({"A": [["a", 1.0], [0.0, 1.0]]}, r"A: expected a matrix as a list of rows of numbers"),
        ({"A": [[1.0, 2.0], [3.0]]}, r"A: expected a matrix .* ragged"),
        ({"states": ("x", "x")}, r"states: duplicate name 'x'"),
        ({"inputs": ("a", "b")}, r"inputs: expected 1 names to match the matrices, got 2"),
        ({"units": {"nope": "m"}}, r"units: names \['nope'\] are not states"),
    ],
)
def test_validation_errors_name_the_field(kwargs, match):
    args = {"A": A, "B": B, "C": C} | kwargs
    with pytest.raises(TripleError, match=match) as info:
        DesignTriple(**args)
    assert isinstance(info.value, FlightSmcError)


def test_json_round_trip(tmp_path):
    t = DesignTriple(A, B, C, states=("theta", "q"), inputs=("de",), outputs=("theta_m",),
                     units={"q": "rad/s"}, operating_point={"flight_point": "mach=0.3"})
    path = t.save(tmp_path / "t.json")
    data = json.loads(path.read_text())
    assert data["format"] == "flightsmc.triple/1"
    back = load_triple(path)
    np.testing.assert_array_equal(back.A, t.A)
    assert back.states == t.states and back.units == {"q": "rad/s"}
    assert back.operating_point["flight_point"] == "mach=0.3"


def test_missing_key_and_bad_json(tmp_path):
    with pytest.raises(TripleError, match=r"missing key\(s\) \['C'\]"):
        DesignTriple.from_dict({"A": A, "B": B})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(TripleError, match="not valid JSON"):
        load_triple(bad)
    with pytest.raises(TripleError, match="cannot read"):
        load_triple(tmp_path / "absent.json")
    with pytest.raises(TripleError, match="expected format"):
        DesignTriple.from_dict({"format": "other/9", "A": A, "B": B, "C": C})


def test_statespace_round_trip_keeps_names():
    sys = control.ss(A, B, C, 0, states=["th", "q"], inputs=["de"], outputs=["thm"])
    t = DesignTriple.from_statespace(sys)
    assert t.states == ("th", "q") and t.inputs == ("de",) and t.outputs == ("thm",)
    back = t.to_statespace()
    assert list(back.state_labels) == ["th", "q"] and list(back.output_labels) == ["thm"]
    np.testing.assert_array_equal(back.A, np.array(A))
    with pytest.raises(TripleError, match="continuous-time"):
        DesignTriple.from_statespace(control.ss(A, B, C, 0, dt=0.1))
    with pytest.raises(TripleError, match="control.StateSpace"):
        DesignTriple.from_statespace(control.tf([1], [1, 1]))


def test_select_by_name():
    t = DesignTriple([[1, 2, 3], [4, 5, 6], [7, 8, 9]], [[1, 0], [0, 1], [1, 1]],
                     [[1, 0, 0], [0, 0, 1]], states=("u", "w", "q"), inputs=("de", "dt"),
                     outputs=("V", "q_m"), units={"q": "rad/s", "u": "ft/s"})
    s = t.select(states=["q", "u"], inputs=["dt"], outputs=["q_m"])
    np.testing.assert_array_equal(s.A, [[9, 7], [3, 1]])
    np.testing.assert_array_equal(s.B, [[1], [0]])
    np.testing.assert_array_equal(s.C, [[1, 0]])
    assert s.units == {"q": "rad/s", "u": "ft/s"}
    with pytest.raises(TripleError, match=r"no signal named 'r'; the triple has \['u', 'w', 'q'\]"):
        t.select(states=["r"])


def test_as_matrix_is_the_one_validator_for_the_designs_too():
    from flightsmc.errors import DesignError
    from flightsmc.triple import as_matrix

    with pytest.raises(DesignError, match=r"Ac: expected a square matrix, got 1x2"):
        as_matrix([[1.0, 2.0]], "Ac", square=True, error=DesignError)
    with pytest.raises(DesignError, match=r"K: expected finite numbers, got nan at row 0, column 1"):
        as_matrix([[1.0, float("nan")]], "K", error=DesignError)
    Z = as_matrix([[1j, 2.0]], "Z", complex_ok=True)
    assert Z.dtype == complex and Z[0, 0] == 1j and not Z.flags.writeable
    assert as_matrix([[1, 2]], "R", complex_ok=True).dtype == float
