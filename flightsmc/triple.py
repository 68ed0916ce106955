"""Design triples (A, B, C): the linear plant every design step starts from.

A :class:`DesignTriple` holds

.. math::  \\dot x = A x + B u, \\qquad y = C x + D u

with the names of its states, inputs and outputs, their units, and the operating point it was
linearised about. It reads and writes the ``flightsmc.triple/1`` JSON format and converts to and
from python-control's :class:`control.StateSpace`, keeping the signal names.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FlightSmcError, TripleError
from .safe_io import check_keys, number, read_json, to_jsonable, write_json

__all__ = ["TRIPLE_FORMAT", "TRIPLE_KEYS", "MAX_ENTRY", "DesignTriple", "as_matrix", "check_entries", "load_triple"]

TRIPLE_FORMAT = "flightsmc.triple/1"

#: The keys of a ``flightsmc.triple/1`` object (any other is refused, the nearest suggested); ``about``
#: is an optional free-text note (where the numbers come from), ignored by the reader.
TRIPLE_KEYS = ("format", "A", "B", "C", "D", "states", "inputs", "outputs", "units", "operating_point", "about")

#: Largest |entry| of a matrix read from a file: beyond it products of a few entries overflow the
#: designs' float arithmetic (a 1e308 in B hung the simulation); rescale the units instead.
MAX_ENTRY = 1e10


def check_entries(value: Any, name: str, error: type[Exception] = TripleError, *, limit: float = MAX_ENTRY) -> None:
    """Refuse a matrix read from a file whose entries are not all numbers (JSON ``true`` is not 1)
    with |entry| <= ``limit``; ``value`` is the list of rows as read. Shapes are checked by
    :func:`as_matrix`.

    Raises
    ------
    error
        Naming the matrix, the row and column, and the value.
    """
    if not isinstance(value, list):
        raise error(f"{name}: expected a matrix as a list of rows of numbers, got {type(value).__name__}")
    for i, row in enumerate(value):
        if not isinstance(row, list):
            raise error(f"{name}: row {i} must be a list of numbers, got {row!r}"[:300])
        for j, x in enumerate(row):
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                raise error(f"{name}: expected numbers, got {x!r} at row {i}, column {j}"[:300])
            try:
                finite = math.isfinite(x)
            except OverflowError:  # an int beyond float range
                finite = False
            if not finite:
                raise error(f"{name}: expected finite numbers, got {x!r} at row {i}, column {j}"[:300])
            if abs(x) > limit:
                raise error(f"{name}: entries must lie within +-{limit:g} (rescale the units), got {x!r} at row {i}, "
                            f"column {j}")


def as_matrix(value: Any, name: str, *, shape: tuple[int | None, int | None] = (None, None), square: bool = False,
              complex_ok: bool = False, error: type[FlightSmcError] = TripleError) -> np.ndarray:
    """Convert ``value`` to a finite 2-D float array, or raise ``error``: the one matrix validator.

    Parameters
    ----------
    value : array_like
        A list of rows, a nested sequence or an array; an empty 1-D value is the 0x0 matrix.
    name : str
        Field name used in the error message (``"A"``, ``"matrices.F"`` ...).
    shape : tuple of (int or None)
        Expected shape; ``None`` leaves that dimension free.
    square : bool
        Require a square matrix.
    complex_ok : bool
        Keep a complex value complex (a real one still becomes float).
    error : type
        The exception raised (:class:`TripleError` for files, :class:`DesignError` for the designs).

    Returns
    -------
    numpy.ndarray
        A read-only float64 (or complex) copy of ``value``.
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise error(f"{name}: expected a matrix as a list of rows of numbers, got {value!r}")
    try:
        M = np.array(value) if complex_ok else np.array(value, dtype=float)
        if complex_ok and not np.iscomplexobj(M):
            M = M.astype(float)
    except (TypeError, ValueError) as exc:
        raise error(
            f"{name}: expected a matrix as a list of rows of numbers, but it holds a non-number "
            f"or ragged rows ({exc})"
        ) from None
    if M.ndim == 1 and M.size == 0:
        M = M.reshape(0, 0)
    if M.ndim != 2:
        raise error(f"{name}: expected a 2-D matrix (list of rows), got an array of {M.ndim} dimension(s)")
    if square and M.shape[0] != M.shape[1]:
        raise error(f"{name}: expected a square matrix, got {M.shape[0]}x{M.shape[1]}")
    for axis, want in enumerate(shape):
        if want is not None and M.shape[axis] != want:
            raise error(
                f"{name}: expected shape {_shape_text(shape)}, got {M.shape[0]}x{M.shape[1]}"
            )
    if not np.all(np.isfinite(M)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(M))[0])
        raise error(f"{name}: expected finite numbers, got {M[bad]} at row {bad[0]}, column {bad[1]}")
    M.setflags(write=False)
    return M


def _shape_text(shape: tuple[int | None, int | None]) -> str:
    return "x".join("?" if s is None else str(s) for s in shape)


def _names(value: Any, field_name: str, count: int, default_prefix: str) -> tuple[str, ...]:
    if value is None:
        return tuple(f"{default_prefix}{i + 1}" for i in range(count))
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise TripleError(f"{field_name}: expected a list of {count} names, got {value!r}")
    names = tuple(value)
    if not all(isinstance(n, str) and n for n in names):
        raise TripleError(f"{field_name}: expected non-empty strings, got {list(names)!r}")
    if len(names) != count:
        raise TripleError(f"{field_name}: expected {count} names to match the matrices, got {len(names)}")
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise TripleError(f"{field_name}: duplicate name {n!r}; every name must be unique")
        seen.add(n)
    return names


@dataclass(frozen=True)
class DesignTriple:
    """A linear plant (A, B, C, D) with named signals.

    Parameters
    ----------
    A : (n, n) array_like
        State matrix.
    B : (n, m) array_like
        Input matrix.
    C : (p, n) array_like
        Output matrix.
    D : (p, m) array_like, optional
        Feed-through; zeros when omitted.
    states, inputs, outputs : sequence of str, optional
        Unique signal names; ``x1..``, ``u1..``, ``y1..`` when omitted.
    units : mapping of str to str, optional
        Unit of any named signal, e.g. ``{"q": "rad/s"}``.
    operating_point : mapping, optional
        Where the triple was linearised (for JSBSim triples: aircraft, model, flight point,
        u0, y0, input and output properties, settings applied before trim).

    Raises
    ------
    TripleError
        On wrong shapes, non-finite or non-numeric entries, or bad names.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray | None = None
    states: tuple[str, ...] = ()
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    units: Mapping[str, str] = field(default_factory=dict)
    operating_point: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        A = as_matrix(self.A, "A", square=True)
        n = A.shape[0]
        if n == 0:
            raise TripleError("A: expected at least one state, got an empty matrix")
        B = as_matrix(self.B, "B", shape=(n, None))
        C = as_matrix(self.C, "C", shape=(None, n))
        m, p = B.shape[1], C.shape[0]
        if m == 0 or p == 0:
            raise TripleError(f"B and C: expected at least one input and one output, got m={m}, p={p}")
        D = np.zeros((p, m)) if self.D is None else as_matrix(self.D, "D", shape=(p, m))
        D.setflags(write=False)
        set_ = object.__setattr__
        set_(self, "A", A)
        set_(self, "B", B)
        set_(self, "C", C)
        set_(self, "D", D)
        set_(self, "states", _names(self.states or None, "states", n, "x"))
        set_(self, "inputs", _names(self.inputs or None, "inputs", m, "u"))
        set_(self, "outputs", _names(self.outputs or None, "outputs", p, "y"))
        if not isinstance(self.units, Mapping) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in self.units.items()
        ):
            raise TripleError(f"units: expected a mapping of signal name to unit string, got {self.units!r}")
        known = set(self.states) | set(self.inputs) | set(self.outputs)
        unknown = sorted(set(self.units) - known)
        if unknown:
            raise TripleError(f"units: names {unknown} are not states, inputs or outputs of the triple")
        if not isinstance(self.operating_point, Mapping):
            raise TripleError(f"operating_point: expected a mapping, got {type(self.operating_point).__name__}")
        set_(self, "units", dict(self.units))
        set_(self, "operating_point", dict(self.operating_point))

    # -- sizes ------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def m(self) -> int:
        """Number of inputs."""
        return self.B.shape[1]

    @property
    def p(self) -> int:
        """Number of outputs."""
        return self.C.shape[0]

    # -- selection by name --------------------------------------------------------------------
    def index(self, kind: str, names: str | Sequence[str]) -> list[int]:
        """Positions of named ``"states"``, ``"inputs"`` or ``"outputs"``.

        Raises
        ------
        TripleError
            If a name is unknown; the message lists the names that exist.
        """
        pool: tuple[str, ...] = getattr(self, kind)
        wanted = [names] if isinstance(names, str) else list(names)
        out = []
        for name in wanted:
            if name not in pool:
                raise TripleError(f"{kind}: no signal named {name!r}; the triple has {list(pool)}")
            out.append(pool.index(name))
        return out

    def select(
        self,
        *,
        states: Sequence[str] | None = None,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
    ) -> DesignTriple:
        """Sub-triple keeping the named states, inputs and outputs (all when ``None``).

        Dropping states truncates the model (the dropped states are taken as zero); use it to
        pick a decoupled channel, not to reduce a coupled model.
        """
        si = self.index("states", states) if states is not None else list(range(self.n))
        ii = self.index("inputs", inputs) if inputs is not None else list(range(self.m))
        oi = self.index("outputs", outputs) if outputs is not None else list(range(self.p))
        names = {self.states[i] for i in si} | {self.inputs[i] for i in ii} | {self.outputs[i] for i in oi}
        return DesignTriple(
            A=self.A[np.ix_(si, si)],
            B=self.B[np.ix_(si, ii)],
            C=self.C[np.ix_(oi, si)],
            D=self.D[np.ix_(oi, ii)],
            states=tuple(self.states[i] for i in si),
            inputs=tuple(self.inputs[i] for i in ii),
            outputs=tuple(self.outputs[i] for i in oi),
            units={k: v for k, v in self.units.items() if k in names},
            operating_point=self.operating_point,
        )

    def with_matrices(self, *, A: Any = None, B: Any = None, C: Any = None) -> DesignTriple:
        """Copy with some matrices replaced (same names), e.g. for a perturbed plant."""
        return DesignTriple(
            A=self.A if A is None else A,
            B=self.B if B is None else B,
            C=self.C if C is None else C,
            D=self.D,
            states=self.states,
            inputs=self.inputs,
            outputs=self.outputs,
            units=self.units,
            operating_point=self.operating_point,
        )

    # -- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``flightsmc.triple/1`` representation (plain lists, JSON-ready)."""
        return {
            "format": TRIPLE_FORMAT,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "C": self.C.tolist(),
            "D": self.D.tolist(),
            "states": list(self.states),
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "units": dict(self.units),
            "operating_point": to_jsonable(self.operating_point),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "triple") -> DesignTriple:
        """Build from a ``flightsmc.triple/1`` mapping.

        Raises
        ------
        TripleError
            On a missing key, an unknown format or any invalid field.
        """
        if not isinstance(data, Mapping):
            raise TripleError(f"{source}: expected a JSON object with keys A, B, C, got {type(data).__name__}")
        missing = [k for k in ("A", "B", "C") if k not in data]
        if missing:
            raise TripleError(
                f"{source}: missing key(s) {missing}; a {TRIPLE_FORMAT} file needs A, B and C as lists of rows"
            )
        if "format" not in data:
            raise TripleError(f"{source}: missing key 'format'; a triple file starts with "
                              f'"format": "{TRIPLE_FORMAT}"')
        if data["format"] != TRIPLE_FORMAT:
            raise TripleError(f"{source}: expected format {TRIPLE_FORMAT!r}, got {data['format']!r}")
        check_keys(data, TRIPLE_KEYS, source, TripleError)
        for key in ("A", "B", "C", "D"):
            if data.get(key) is not None:
                check_entries(data[key], f"{source}: {key}")
        for key in ("states", "inputs", "outputs"):
            value = data.get(key)
            if value is not None and not (isinstance(value, list) and all(_is_name(n) for n in value)):
                raise TripleError(f"{source}: {key}: expected a list of names (1-128 printable characters), "
                                  f"got {value!r}"[:400])
        if not isinstance(data.get("about", ""), str):
            raise TripleError(f"{source}: about: expected a text note, got {type(data['about']).__name__}")
        for key in ("units", "operating_point"):
            if data.get(key) is not None and not isinstance(data[key], Mapping):
                raise TripleError(f"{source}: {key}: expected an object, got {type(data[key]).__name__}")
        op = data.get("operating_point") or {}
        check_operating_point(op, f"{source}: operating_point")
        try:
            return cls(
                A=data["A"],
                B=data["B"],
                C=data["C"],
                D=data.get("D"),
                states=tuple(data.get("states") or ()),
                inputs=tuple(data.get("inputs") or ()),
                outputs=tuple(data.get("outputs") or ()),
                units=data.get("units") or {},
                operating_point=op,
            )
        except TripleError as exc:
            raise TripleError(f"{source}: {exc}") from None

    def save(self, path: str | Path) -> Path:
        """Write ``flightsmc.triple/1`` JSON to ``path`` (atomically: a temporary file, then a rename)."""
        return write_json(path, self.to_dict(), "triple file")

    # -- python-control -----------------------------------------------------------------------
    def to_statespace(self) -> Any:
        """A :class:`control.StateSpace` with the triple's signal names."""
        import control

        return control.ss(
            self.A, self.B, self.C, self.D,
            states=list(self.states), inputs=list(self.inputs), outputs=list(self.outputs),
        )

    @classmethod
    def from_statespace(cls, sys: Any, *, units: Mapping[str, str] | None = None,
                        operating_point: Mapping[str, Any] | None = None) -> DesignTriple:
        """Build from a continuous-time :class:`control.StateSpace`, keeping its signal names."""
        import control

        if not isinstance(sys, control.StateSpace):
            raise TripleError(f"expected a control.StateSpace, got {type(sys).__name__}; "
                              "convert transfer functions with control.ss(sys) first")
        if not sys.isctime():
            raise TripleError(f"expected a continuous-time system, got one with dt={sys.dt}")
        return cls(
            A=sys.A, B=sys.B, C=sys.C, D=sys.D,
            states=tuple(sys.state_labels), inputs=tuple(sys.input_labels),
            outputs=tuple(sys.output_labels), units=units or {}, operating_point=operating_point or {},
        )


def load_triple(path: str | Path) -> DesignTriple:
    """Read a ``flightsmc.triple/1`` JSON file.

    Raises
    ------
    TripleError
        If the file is missing, is not JSON, or holds an invalid triple.
    """
    return DesignTriple.from_dict(read_json(path, "the triple file", TripleError), source=str(path))


def _is_name(value: Any) -> bool:
    return isinstance(value, str) and 0 < len(value) <= 128 and value.isprintable()


#: Numeric lists of an operating point, one entry per input (u0) or output (y0).
_OP_VECTORS = ("u0", "y0")
#: Text fields of an operating point.
_OP_TEXT = ("aircraft", "model", "channel", "flight_point", "fcs")


def check_operating_point(op: Mapping[str, Any], source: str) -> None:
    """Check the fields of an operating point that the flight tools consume (others pass): ``u0``,
    ``y0`` lists of finite numbers, ``dt_s`` in (0, 1] s, text fields strings of printable
    characters (they reach file headers and property names).

    Raises
    ------
    TripleError
    """
    for key in _OP_VECTORS:
        if op.get(key) is not None:
            v = op[key]
            if not isinstance(v, list):
                raise TripleError(f"{source}.{key}: expected a list of numbers, got {v!r}"[:300])
            for i, x in enumerate(v):
                number(x, f"{source}.{key}[{i}]", TripleError, lo=-MAX_ENTRY, hi=MAX_ENTRY)
    if op.get("dt_s") is not None:
        number(op["dt_s"], f"{source}.dt_s", TripleError, lo=0.0, hi=1.0, lo_open=True)
    for key in _OP_TEXT:
        if op.get(key) is not None and not (isinstance(op[key], str) and len(op[key]) <= 1000
                                            and op[key].isprintable()):
            raise TripleError(f"{source}.{key}: expected printable text, got {op[key]!r}"[:300])
    if op.get("aircraft_file") is not None:
        _check_aircraft_file(op["aircraft_file"], f"{source}.aircraft_file")


#: Largest aircraft file a triple carries (the shipped ones are about 10 kB).
MAX_AIRCRAFT_FILE_CHARS = 1_000_000


def _check_aircraft_file(copy: Any, source: str) -> None:
    """The copy of the aircraft file a triple carries: ``name`` (a file name), ``toml`` (its text) and
    ``sha256`` (its hash, which must match: an edited copy is refused rather than flown)."""
    import hashlib

    if not isinstance(copy, Mapping):
        raise TripleError(f"{source}: expected a mapping with name, sha256 and toml, got {copy!r}"[:300])
    check_keys(copy, ("name", "sha256", "toml"), source, TripleError)
    name, text, sha = copy.get("name"), copy.get("toml"), copy.get("sha256")
    if not (isinstance(name, str) and name.isprintable() and 0 < len(name) <= 255 and "/" not in name):
        raise TripleError(f"{source}.name: expected a file name, got {name!r}"[:300])
    if not (isinstance(text, str) and len(text) <= MAX_AIRCRAFT_FILE_CHARS):
        raise TripleError(f"{source}.toml: expected the aircraft file's text (at most {MAX_AIRCRAFT_FILE_CHARS} "
                          "characters)")
    if sha != hashlib.sha256(text.encode("utf-8")).hexdigest():
        raise TripleError(f"{source}: its sha256 does not match its text: the copy was edited; linearise again "
                          "from the aircraft file")
