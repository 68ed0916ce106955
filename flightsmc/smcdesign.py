"""SMCDesign: the result of any sliding-mode design, and the ``flightsmc.design/1`` JSON format."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .analysis import complex_pairs
from .defaults import DEFAULT_CONTROLLER_HZ
from .errors import DesignError, FlightSmcError, TripleError
from .integral import DEFAULT_TRACKING_TIME_S, integral_law, plant_of
from .safe_io import NON_FINITE_JSON, check_keys, json_number, number, read_json, to_jsonable, write_json
from .triple import MAX_ENTRY, DesignTriple, as_matrix, check_entries

__all__ = ["DESIGN_FORMAT", "DESIGN_KEYS", "GAIN_RANGES", "SMCDesign", "load_design", "register_law"]

DESIGN_FORMAT = "flightsmc.design/1"

#: The keys of a ``flightsmc.design/1`` object (any other is refused, the nearest suggested).
DESIGN_KEYS = ("format", "method", "analysis", "matrices", "gains", "sliding_poles", "robustness", "requirements",
               "info", "triple")

#: Accepted range (lo, hi, lo excluded) of the gains read from a design file; any other gain must be a
#: finite number with |value| <= MAX_ENTRY. delta > 0: the boundary layer of eq. 2.33 (delta = 0 is the
#: discontinuous law, which no integrator can step through); the bounds K_* of eq. 4.80 / 6.6 are >= 0.
GAIN_RANGES: dict[str, tuple[float, float, bool]] = {
    "delta": (0.0, 1e6, True),
    "alpha": (0.0, 1e6, False),
    "K_f": (0.0, 1e6, False),
    "K_g": (0.0, 1e6, False),
    "K_a": (0.0, 1e6, False),
    "K_gamma": (0.0, 1e6, False),
    "command_lag_s": (0.0, 1e3, False),
}

#: Runtime-law factories by method name, filled by :mod:`flightsmc.methods` (the registry), so that
#: this module needs nothing from the design methods above it.
_LAWS: dict[str, Callable[..., Any]] = {}


def register_law(method: str, factory: Callable[..., Any]) -> None:
    """Make ``factory(triple, matrices, gains)`` the runtime law of designs with this ``method``."""
    _LAWS[method] = factory


def numbers_to_json(value: Any) -> Any:
    """A tree of mappings, lists and numbers with every number a float and non-finite ones as
    ``"inf"``, ``"-inf"``, ``"nan"``."""
    if isinstance(value, Mapping):
        return {str(k): numbers_to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [numbers_to_json(v) for v in value]
    return json_number(float(value))


def numbers_from_json(value: Any, name: str) -> Any:
    """The inverse of :func:`numbers_to_json` (DesignError naming ``name`` on anything else)."""
    if isinstance(value, Mapping):
        return {str(k): numbers_from_json(v, f"{name}.{k}" if str(k).isidentifier() else f"{name}[{str(k)!r}]")
                for k, v in value.items()}
    if isinstance(value, list):
        return [numbers_from_json(v, f"{name}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, str) and value in NON_FINITE_JSON:
        return NON_FINITE_JSON[value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise DesignError(f"{name}: expected a number (or \"inf\", \"-inf\", \"nan\"), got {value!r}")


def _pairs_to_complex(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1, 2)
    except (TypeError, ValueError):
        raise DesignError(f"{name}: expected a list of [re, im] pairs, got {value!r}") from None
    return arr[:, 0] + 1j * arr[:, 1]


@dataclass(frozen=True)
class SMCDesign:
    """A sliding-mode design with named matrices (thesis symbols) and its figures of merit.

    Attributes
    ----------
    method : str
        A name of :data:`flightsmc.methods.METHODS` (``static``, ``compensator``, ``observer`` ...).
    triple : DesignTriple
        The triple it was designed for (names, operating point): the plant, or with integral action
        the plant augmented with the integrals of ``info["integral"]`` (:mod:`flightsmc.integral`);
        :attr:`plant` is the plant alone.
    analysis : dict
        The structural analysis (``Analysis.to_dict()``).
    matrices : dict of str to ndarray
        Static: ``F``, ``G_l``, ``N``, ``K`` (and ``T``, the canonical transformation).
    gains : dict of str to float
        ``alpha``, ``delta``, ``K_f``, ``K_g``, ``K_a`` as used.
    sliding_poles : ndarray of complex
        Poles of the reduced-order sliding motion.
    robustness : dict
        The six measures of §4.6.2 of the sliding matrix (floats) and, for a design from
        :func:`flightsmc.methods.design`, the margins of its sampled loop at the plant input:
        ``disk_margin`` = {``loop_at_a_time``: {input: {``gain_db``, ``phase_deg``}}, ``simultaneous``:
        {``gain_db``, ``phase_deg``}} and ``effectiveness_range`` = {``common``: [lo, hi], ``per_input``:
        {input: [lo, hi]}, ``cap``: [lo, hi] searched} (:mod:`flightsmc.margins`).
    info : dict
        Everything else reported (region, closed-loop poles, λmax(L(N)), ‖N‖, reason ...).
    """

    method: str
    triple: DesignTriple
    analysis: Mapping[str, Any]
    matrices: Mapping[str, np.ndarray]
    gains: Mapping[str, float]
    sliding_poles: np.ndarray
    robustness: Mapping[str, Any]
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def plant(self) -> DesignTriple:
        """The plant the runners fly (signals, trims, ideal model): :attr:`triple` without the
        integral-action states and outputs of ``info["integral"]``, or :attr:`triple` itself."""
        outputs = self.info.get("integral")
        return plant_of(self.triple, outputs) if outputs else self.triple

    @property
    def controller_hz(self) -> float:
        """The rate [Hz] the design was verified at (``info["sampled"]["hz"]``, :func:`flightsmc.methods.verified`),
        at which every runner and the export fly it by default; :data:`~flightsmc.defaults.DEFAULT_CONTROLLER_HZ`
        for a design made outside :func:`~flightsmc.methods.design`."""
        return float((self.info.get("sampled") or {}).get("hz", DEFAULT_CONTROLLER_HZ))

    def law(self) -> Any:
        """The runtime control law of this design (see :mod:`flightsmc.smc.laws`).

        With integral action (``info["integral"]``) the method's law on the augmented outputs is
        wrapped in :class:`~flightsmc.integral.IntegralLaw`, which integrates z itself: the law
        reads the plant's outputs.

        Raises
        ------
        DesignError
            If no registered method has this design's name, or the matrices do not fit its triple.
        """
        try:
            factory = _LAWS[self.method]
        except KeyError:
            raise DesignError(f"no runtime law for method {self.method!r}; known: {sorted(_LAWS)}") from None
        try:
            law = factory(self.triple, self.matrices, self.gains)
        except KeyError as exc:  # a design file without a matrix or gain its method's law needs
            raise DesignError(f"the {self.method} design lacks {exc.args[0]!r}, which its runtime law needs; "
                              "remake the design") from None
        except (IndexError, TypeError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            if isinstance(exc, FlightSmcError):
                raise
            raise DesignError(f"the {self.method} design's matrices do not make a runtime law "
                              f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})") from None
        outputs = self.info.get("integral")
        if outputs:
            T_t = float(self.gains.get("tracking_time_s", DEFAULT_TRACKING_TIME_S))
            law = integral_law(law, self.plant, outputs, tracking_time_s=T_t)
        return law

    def to_dict(self) -> dict[str, Any]:
        """``flightsmc.design/1`` JSON-ready mapping."""
        return {
            "format": DESIGN_FORMAT,
            "method": self.method,
            "analysis": dict(self.analysis),
            "matrices": {k: np.asarray(v).tolist() for k, v in self.matrices.items()},
            "gains": {k: float(v) for k, v in self.gains.items()},
            "sliding_poles": complex_pairs(self.sliding_poles),
            "robustness": numbers_to_json(self.robustness),
            # Each requirement with its figure and met (flightsmc.requirements), at the top where users look.
            "requirements": to_jsonable(self.info.get("requirements", [])),
            "info": to_jsonable({k: v for k, v in self.info.items() if k != "requirements"}),
            "triple": self.triple.to_dict(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the design JSON (atomically: a temporary file, then a rename)."""
        return write_json(path, self.to_dict(), "design file")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "design") -> SMCDesign:
        """Read a ``flightsmc.design/1`` mapping.

        Raises
        ------
        DesignError
            On a wrong format, a missing key or malformed matrices.
        """
        if not isinstance(data, Mapping):
            raise DesignError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != DESIGN_FORMAT:
            raise DesignError(f"{source}: expected format {DESIGN_FORMAT!r}, got {data.get('format')!r}")
        missing = [k for k in ("method", "matrices", "gains", "triple") if k not in data]
        if missing:
            raise DesignError(f"{source}: missing key(s) {missing} of a {DESIGN_FORMAT} file")
        check_keys(data, DESIGN_KEYS, source, DesignError)
        if not isinstance(data["method"], str) or data["method"] not in _LAWS:
            raise DesignError(f"{source}: method must be one of {list(_LAWS)}, got {data['method']!r}")
        for key in ("matrices", "gains", "analysis", "robustness", "info"):
            if not isinstance(data.get(key, {}), Mapping):
                raise DesignError(f"{source}: {key} must be an object, got {type(data[key]).__name__}")
        for name, value in data["matrices"].items():
            check_entries(value, f"{source}: matrices.{_key(name)}", DesignError)
        gains = {}
        for name, value in data["gains"].items():
            lo, hi, lo_open = GAIN_RANGES.get(name, (-MAX_ENTRY, MAX_ENTRY, False))
            gains[name] = number(value, f"{source}: gains.{_key(name)}", DesignError, lo=lo, hi=hi, lo_open=lo_open)
        poles = data.get("sliding_poles", [])
        if not isinstance(poles, list) or not all(isinstance(p, list) and len(p) == 2 for p in poles):
            raise DesignError(f"{source}: sliding_poles: expected a list of [re, im] pairs, got {poles!r}"[:300])
        for i, p in enumerate(poles):
            for x in p:
                number(x, f"{source}: sliding_poles[{i}]", DesignError, lo=-MAX_ENTRY, hi=MAX_ENTRY)
        try:
            triple = DesignTriple.from_dict(data["triple"], source=f"{source}: triple")
            matrices = {k: as_matrix(v, f"matrices.{_key(k)}") for k, v in data["matrices"].items()}
        except TripleError as exc:
            raise DesignError(str(exc)) from None
        return cls(
            method=data["method"],
            triple=triple,
            analysis=dict(data.get("analysis", {})),
            matrices=matrices,
            gains=gains,
            sliding_poles=_pairs_to_complex(poles, "sliding_poles"),
            robustness=numbers_from_json(data.get("robustness", {}), "robustness"),
            info=dict(data.get("info", {})) | ({"requirements": _requirement_rows(data["requirements"], source)}
                                               if data.get("requirements") else {}),
        )


def _requirement_rows(rows: Any, source: str) -> list[dict[str, Any]]:
    """A design file's ``requirements``: a list of objects each with ``requirement`` (text) and ``met`` (bool)."""
    ok = isinstance(rows, list) and all(isinstance(r, Mapping) and isinstance(r.get("requirement"), str)
                                        and isinstance(r.get("met"), bool) for r in rows)
    if not ok:
        raise DesignError(f"{source}: requirements must be a list of objects with 'requirement' (text) and 'met' "
                          f"(true/false), got {str(rows)[:200]}")
    return [dict(r) for r in rows]


def _key(name: str) -> str:
    """A file's key as a message names it: as written when it is a plain name, else quoted with its escapes (a key
    holding a newline must not break the one-line error)."""
    return name if name.isidentifier() else repr(name)


def load_design(path: str | Path) -> SMCDesign:
    """Read a ``flightsmc.design/1`` JSON file (size and nesting bounded, every field checked).

    Raises
    ------
    DesignError
        On a missing or unreadable file, invalid JSON, or any field out of :meth:`SMCDesign.from_dict`'s rules.
    """
    return SMCDesign.from_dict(read_json(path, "the design file", DesignError), source=str(path))
