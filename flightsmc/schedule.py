"""Gain scheduling: designs at several flight points combined into one scheduled controller.

Choice: **interpolation of the design matrices, frozen at the flown point** (not switching).

A :class:`GainSchedule` holds static designs made at a few *nodes* (flight points), sorted by a
scalar scheduling variable σ taken from the trim's ``conditions`` (``mach`` by default, or
``qbar_psf``, ``vt_fps``, ...). :meth:`GainSchedule.at` returns, for the trim point a run is flown
from, an ordinary :class:`~flightsmc.smcdesign.SMCDesign` whose

- law matrices ``F``, ``G_l`` (eq. 4.76) and gains are interpolated linearly in σ between the two
  bracketing nodes (held at the end nodes outside their range — no extrapolation), and
- plant triple (A, B, C) is interpolated the same way; the runtime law uses it (the (FCB)⁻¹ of
  the interpolated surface, below).

The reference is not part of the schedule. A campaign (:mod:`flightsmc.campaign`) flies every
controller at a point against one ideal model, that of the flown point's own linearisation
(what the pilot should get there, with the best linear feedforward for that plant), so that a
scheduled and a single-point controller are scored against the same y_m and differ only in their
feedback law. :func:`~flightsmc.flight.closed_loop.fly` called without ``ideal_model`` would
instead build the ideal model, and the feedforward L_x x_m + L_r r, from the interpolated triple:
a reference that moves with the controller, unfit for comparing controllers.

Interpolating F is meaningful here because every static design is normalised the same way: with
``F2 = B2⁻¹`` (the default of :class:`~flightsmc.smc.static.StaticOptions`) FCB = I at its node,
which fixes the representative of the sliding surface (any M F describes the same surface); the
runtime law recomputes (FCB)⁻¹ for the interpolated triple. At a node the weights are exactly
(1, 0), so the scheduled controller *is* that node's design, bit for bit.

Why frozen-point and not run-time scheduling: :func:`~flightsmc.flight.closed_loop.fly` calls
``design.law()`` once and the law sees only the output deviation y, so σ cannot be read
during the flight without changing the runner. A campaign run is a manoeuvre about one trim (a
10 ft/s airspeed step moves q̄ by ~6 %, Mach by ~3 %), so the schedule frozen at the start of the
run is the one a run-time schedule would give to within that. Why interpolation and not
switching with hysteresis: for frozen points, hysteresis has nothing to act on (σ does not move),
switching reduces to nearest-node selection (``mode="nearest"``, kept for comparison, any design
method), and interpolation gives a controller that varies continuously over the envelope instead
of a jump half-way between nodes. A run-time schedule would need a hook in ``fly``: a law factory
``law_at(sigma) -> law`` called every controller step with σ read from a JSBSim property
(``aero/qbar-psf`` or ``velocities/mach``), with hysteresis for the switching variant.

Only ``static`` designs can be interpolated (the dynamic laws' state matrices would need a
consistent state basis across nodes); ``nearest`` works for any method.
"""

from __future__ import annotations

import bisect
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DesignError
from .flight.trim import TrimPoint
from .smcdesign import SMCDesign
from .triple import DesignTriple

__all__ = ["GainSchedule", "SCHEDULE_MODES", "build_schedule"]

SCHEDULE_MODES = ("interpolate", "nearest")


@dataclass(frozen=True)
class GainSchedule:
    """Designs at nodes σ_1 < σ_2 < ... of a scheduling variable, and how to combine them.

    Attributes
    ----------
    variable : str
        Key of :attr:`TrimPoint.conditions` used as σ (``mach``, ``qbar_psf`` ...).
    values : tuple of float
        σ at each node, strictly increasing.
    designs : tuple of SMCDesign
        The node designs, in the order of ``values``.
    labels : tuple of str
        Flight-point label of each node.
    mode : {"interpolate", "nearest"}
    """

    variable: str
    values: tuple[float, ...]
    designs: tuple[SMCDesign, ...]
    labels: tuple[str, ...] = ()
    mode: str = "interpolate"
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mode not in SCHEDULE_MODES:
            raise DesignError(f"schedule mode must be one of {list(SCHEDULE_MODES)}, got {self.mode!r}")
        if not self.designs or len(self.designs) != len(self.values):
            raise DesignError(f"a schedule needs one design per node value, got {len(self.designs)} designs "
                              f"and {len(self.values)} values")
        if any(b <= a for a, b in zip(self.values, self.values[1:], strict=False)):
            raise DesignError(f"schedule nodes must have distinct {self.variable} values, got {list(self.values)}: "
                              "drop a node or schedule on another variable")
        first = self.designs[0].triple
        for d in self.designs[1:]:
            t = d.triple
            if (t.inputs, t.outputs, t.states) != (first.inputs, first.outputs, first.states):
                raise DesignError("schedule nodes must share the channel's states, inputs and outputs")
        if self.mode == "interpolate":
            bad = sorted({d.method for d in self.designs} - {"static"})
            if bad:
                raise DesignError(f"mode='interpolate' needs static designs at every node, got {bad}; "
                                  "use mode='nearest' for other methods")

    def weights(self, sigma: float) -> list[tuple[int, float]]:
        """Node indices and weights at ``sigma`` (clamped to the node range)."""
        v = self.values
        if self.mode == "nearest":
            i = min(range(len(v)), key=lambda j: (abs(v[j] - sigma), j))
            return [(i, 1.0)]
        if sigma <= v[0]:
            return [(0, 1.0)]
        if sigma >= v[-1]:
            return [(len(v) - 1, 1.0)]
        j = bisect.bisect_right(v, sigma)
        lam = (sigma - v[j - 1]) / (v[j] - v[j - 1])
        return [(j - 1, 1.0 - lam), (j, lam)]

    def sigma_of(self, trim_point: TrimPoint) -> float:
        """σ of a trim point."""
        if self.variable not in trim_point.conditions:
            raise DesignError(f"scheduling variable {self.variable!r} is not among the trim's conditions "
                              f"{sorted(trim_point.conditions)}")
        return float(trim_point.conditions[self.variable])

    def at(self, trim_point: TrimPoint) -> SMCDesign:
        """The design the schedule gives for a run flown from ``trim_point`` (frozen point)."""
        sigma = self.sigma_of(trim_point)
        w = self.weights(sigma)
        where = {"variable": self.variable, "value": sigma, "mode": self.mode,
                 "nodes": [{"flight_point": self.labels[i] if self.labels else str(i),
                            "value": self.values[i], "weight": lam} for i, lam in w]}
        if len(w) == 1:
            base = self.designs[w[0][0]]
            return SMCDesign(method=base.method, triple=base.triple, analysis=base.analysis,
                             matrices=base.matrices, gains=base.gains, sliding_poles=base.sliding_poles,
                             robustness=base.robustness, info={"schedule": where})
        (i, a), (j, b) = w
        di, dj = self.designs[i], self.designs[j]

        def mix(x: Any, y: Any) -> np.ndarray:
            return a * np.asarray(x, dtype=float) + b * np.asarray(y, dtype=float)

        ti, tj = di.triple, dj.triple
        triple = DesignTriple(A=mix(ti.A, tj.A), B=mix(ti.B, tj.B), C=mix(ti.C, tj.C), D=mix(ti.D, tj.D),
                              states=ti.states, inputs=ti.inputs, outputs=ti.outputs, units=dict(ti.units),
                              operating_point={"aircraft": ti.operating_point.get("aircraft"),
                                               "flight_point": trim_point.flight_point.label,
                                               "schedule": where})
        matrices = {k: mix(di.matrices[k], dj.matrices[k]) for k in ("F", "G_l")}
        gains = {k: float(a * di.gains[k] + b * dj.gains[k]) for k in di.gains if k in dj.gains}
        near = di if a >= b else dj
        return SMCDesign(method="static", triple=triple, analysis=near.analysis, matrices=matrices, gains=gains,
                         sliding_poles=np.zeros(0, complex), robustness={}, info={"schedule": where})

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (node designs included)."""
        return {"variable": self.variable, "mode": self.mode, "values": list(self.values),
                "labels": list(self.labels), "designs": [d.to_dict() for d in self.designs]}


def build_schedule(nodes: Sequence[tuple[TrimPoint, SMCDesign]], *, variable: str = "mach",
                   mode: str = "interpolate") -> GainSchedule:
    """A :class:`GainSchedule` from (trim point, design) pairs, sorted by ``variable``.

    Raises
    ------
    DesignError
        If the variable is unknown, two nodes share a value, or the designs do not fit the mode.
    """
    if not nodes:
        raise DesignError("a gain schedule needs at least one node")
    rows = []
    for tp, design in nodes:
        if variable not in tp.conditions:
            raise DesignError(f"scheduling variable {variable!r} is not among the trim's conditions "
                              f"{sorted(tp.conditions)}")
        rows.append((float(tp.conditions[variable]), tp.flight_point.label, design))
    rows.sort(key=lambda r: r[0])
    return GainSchedule(variable=variable, values=tuple(r[0] for r in rows), designs=tuple(r[2] for r in rows),
                        labels=tuple(r[1] for r in rows), mode=mode)
