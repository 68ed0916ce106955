"""The other axes of a flight: every control input of the aircraft is under a law.

A design controls its channel's inputs (a longitudinal one: elevator and throttle). A real flight-control
system does not leave the rest to the airframe (the F-16's spiral mode rolls it past 90° in a minute of light
turbulence at M0.75/20000 ft with a longitudinal law alone), so a flight also flies, on the inputs the design
does not use:

- the designs given for them (:func:`flightsmc.flight.closed_loop.fly`'s ``others``: e.g. the lateral SMC of
  the same aircraft beside its longitudinal one), each on its own channel's inputs and outputs; then
- a **hold** on the inputs still free: the product's LQG regulator (:func:`flightsmc.baseline.design_lqg`,
  Bryson weights from the channel's signal ranges) on the channel that covers the most of them
  (:func:`hold_channel`), linearised at the flight's own trim point and sampled at the design's rate. It
  regulates that channel's outputs to trim: wings level with the lateral channel, pitch attitude and airspeed
  with the longitudinal one.

``FlightConfig(free_axes=True)`` (``fly --free-axes``) leaves the free inputs at trim, as a bare-airframe study
does. :class:`SideLaw` steps one such law as the runner steps the design: the same period, the outputs read
at the same frame, the command rate- and position-limited, the estimator told what was not applied.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from operator import mul, sub
from typing import Any

from ..errors import FlightSmcError, SimulationError
from ..smc.laws import Controller
from ..smcdesign import SMCDesign
from .aircraft import Aircraft, Channel
from .limits import limited_command

__all__ = ["AxisLaw", "SideLaw", "hold_channel", "other_axes"]


@dataclass(frozen=True)
class AxisLaw:
    """A law flown beside the design on other inputs: ``role`` ``"design"`` (given) or ``"hold"`` (the default
    regulator of :func:`other_axes`) on ``channel``."""

    design: SMCDesign
    channel: str
    role: str


def hold_channel(ac: Aircraft, free: Sequence[str]) -> Channel | None:
    """The aircraft's channel a hold flies on the ``free`` inputs: one whose inputs are all free, covering the
    most of them, then measuring the most outputs (the full lateral channel over the (p, β) one), then by name;
    None when no channel has only free inputs."""
    candidates = [c for c in ac.channels.values() if c.inputs and set(c.inputs) <= set(free)]
    if not candidates:
        return None
    return min(candidates, key=lambda c: (-len(c.inputs), -len(c.outputs), c.name))


def _channel_of(design: SMCDesign, ac: Aircraft) -> str:
    name = (design.plant.operating_point or {}).get("channel")
    if not isinstance(name, str) or name not in ac.channels:
        raise SimulationError(f"a design flown beside another names no channel of {ac.name!r} "
                              f"(operating_point.channel {name!r}; the channels are {sorted(ac.channels)})")
    return name


def other_axes(design: SMCDesign, trim_point: Any, ac: Aircraft, hz: float, *, others: Sequence[SMCDesign] = (),
               free_axes: bool = False) -> tuple[list[AxisLaw], str]:
    """The laws flown beside ``design`` from ``trim_point`` at ``hz``, and a line that says what holds the rest.

    Raises
    ------
    SimulationError
        If a given design shares an input with the design or with another, or was made for another aircraft.
    """
    from ..baseline import LQGOptions, design_lqg
    from .linearise import linearise

    used = list(design.plant.inputs)
    laws: list[AxisLaw] = []
    for other in others:
        if not isinstance(other, SMCDesign):
            raise SimulationError(f"others: expected SMCDesign, got {type(other).__name__}")
        made_for = (other.plant.operating_point or {}).get("aircraft")
        if made_for is not None and made_for != ac.name:
            raise SimulationError(f"a design flown beside another was made for {made_for!r}, not {ac.name!r}")
        shared = sorted(set(other.plant.inputs) & set(used))
        if shared:
            raise SimulationError(f"two designs flown at once both command {shared}: give one design per channel, "
                                  "on inputs of its own")
        used += list(other.plant.inputs)
        laws.append(AxisLaw(other, _channel_of(other, ac), "design"))
    notes = [f"{', '.join(a.design.plant.inputs)} flown by the {a.design.method} design of channel {a.channel!r}"
             for a in laws]
    free = [n for n in ac.inputs if n not in used and any(n in c.inputs for c in ac.channels.values())]
    channel = None if free_axes or not free else hold_channel(ac, free)
    if channel is not None:
        try:
            hold = design_lqg(linearise(trim_point, channel, aircraft=ac), LQGOptions(controller_hz=hz))
        except FlightSmcError as exc:
            notes.append(f"no LQG hold on channel {channel.name!r} ({exc})")
        else:
            laws.append(AxisLaw(hold, channel.name, "hold"))
            notes.append(f"{', '.join(channel.inputs)} held by the LQG regulator of channel {channel.name!r} "
                         f"(outputs {', '.join(channel.outputs)} to trim)")
            free = [n for n in free if n not in channel.inputs]
    if free:
        why = " (free axes asked)" if free_axes else ""
        notes.append(f"{', '.join(free)} left at trim{why}")
    return laws, "; ".join(notes) or "no other axes"


class SideLaw:
    """One :class:`AxisLaw` stepped in the runner's loop: reads its outputs (deviation from trim), steps its law
    on the regulation error, limits the command like the design's (rate about the previous command, then
    position) and writes it; the peak |deviation| of each output is kept for the metrics."""

    def __init__(self, axis: AxisLaw, trim_point: Any, ac: Aircraft, T: float, session: Any) -> None:
        plant = axis.design.plant
        self.axis = axis
        self.controller = Controller(axis.design.law(), T)
        self.stepper = self.controller.list_stepper()
        self.tell_clipped = getattr(self.controller.law, "clipped", None) is not None
        self.outputs, self.inputs = tuple(plant.outputs), tuple(plant.inputs)
        node = session.node
        self.getters = [node(ac.outputs[n].property).get_double_value for n in self.outputs]
        self.scales = [float(ac.outputs[n].scale) for n in self.outputs]
        self.y0 = [float(trim_point.outputs[n]) for n in self.outputs]
        self.u0 = [float(trim_point.inputs[n]) for n in self.inputs]
        self.lo = [ac.inputs[n].min for n in self.inputs]
        self.hi = [ac.inputs[n].max for n in self.inputs]
        self.move = [ac.inputs[n].rate_limit * T for n in self.inputs]
        self.setters = [[node(p).set_double_value for p in ac.inputs[n].properties] for n in self.inputs]
        self.previous = list(self.u0)
        self.peak = [0.0] * len(self.outputs)
        self.steps = 0
        self.limited = 0

    def step(self) -> None:
        """One controller period: measure, compute, limit, write."""
        y_dev = list(map(sub, map(mul, self.scales, [g() for g in self.getters]), self.y0))
        self.peak = [max(p, abs(y)) if y == y else math.inf for p, y in zip(self.peak, y_dev, strict=True)]
        u_e, _ = self.stepper([-y for y in y_dev])
        demand = list(map(sub, self.u0, u_e))
        command = limited_command(demand, self.previous, self.move, self.lo, self.hi)
        self.steps += 1
        if command != demand:
            self.limited += 1
            if self.tell_clipped:
                self.controller.clipped(list(map(sub, demand, command)))
        for setters, value in zip(self.setters, command, strict=True):
            for set_value in setters:
                set_value(value)
        self.previous = command

    def report(self) -> dict[str, Any]:
        """What the metrics say of this law: its channel, role, method, the peak |deviation| of each output from
        trim and the fraction of periods its command was limited."""
        return {"channel": self.axis.channel, "role": self.axis.role, "method": self.axis.design.method,
                "inputs": list(self.inputs),
                "peak_deviation": dict(zip(self.outputs, self.peak, strict=True)),
                "limited_fraction": self.limited / self.steps if self.steps else 0.0}
