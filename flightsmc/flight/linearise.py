"""Linearisation about a trim point by our own central differences, and model reduction.

For a channel (states, inputs, outputs named in the catalogue) we evaluate the nonlinear JSBSim
model quasi-statically: write the perturbed state through ``ic/*`` and ``run_ic``, the perturbed
inputs to their properties, settle with integration suspended (FCS filters, actuators and rotor
inflow reach their steady values; see :meth:`~flightsmc.flight.fdm.Session.settle`), then read the
state derivatives and the outputs. States not in the channel stay at trim. Central differences
give

.. math::  \\delta\\dot x = A\\,\\delta x + B\\,\\delta u, \\qquad \\delta y = C\\,\\delta x + D\\,\\delta u

in deviation coordinates about the trim. Outputs need not be states (V, beta, heave rate are
read from their properties). States may be body (u, v, w) or wind-axis (vt, alpha, beta)
velocities; wind-axis derivatives follow from the body accelerations by the chain rule.

Step sizes are per variable (:data:`DEFAULT_STATE_STEPS`, the catalogue's input ``step``) and
checked: every column of ``[A; C]`` and ``[B; D]`` is recomputed with half the step and must
change by less than ``step_rtol`` (relative to the column's largest entry). A failing column
is retried with smaller steps; if no pair of successive halvings agrees, the model is not
smooth there (a flap switch, a saturating surface) and :class:`LinearisationError` names the
variable.

The model's own FCS is part of the plant unless the trim point was made with
``fcs="bypass"`` (catalogue ``[fcs]``); its static feedback appears in A, its filter and actuator
states do not (quasi-steady).

The engines are taken at steady state, unless the channel says ``engine_lag = true``: then an
engine state, identified at the trim point from JSBSim throttle steps, is appended and the
throttle acts through it (:mod:`flightsmc.flight.engine`; the D.C. gain is unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import LinearisationError
from ..safe_io import expect
from ..triple import DesignTriple
from .aircraft import STATE_UNITS, Aircraft, Channel, load_aircraft
from .engine import augment_engine_lag, identify_engine_lag
from .fdm import Session, trimmed_session
from .trim import TrimPoint

__all__ = [
    "DEFAULT_STATE_STEPS",
    "linearise",
    "jacobians",
    "reduce_triple",
    "operating_point",
]

DEFAULT_STATE_STEPS: dict[str, float] = {
    "u": 0.05, "v": 0.05, "w": 0.05, "vt": 0.05,  # ft/s
    "alpha": 1e-4, "beta": 1e-4,  # rad
    "p": 1e-4, "q": 1e-4, "r": 1e-4,  # rad/s
    "phi": 1e-4, "theta": 1e-4, "psi": 1e-4,  # rad
    "h": 1.0,  # ft
}
"""Central-difference step of each state, in the state's unit."""


# --------------------------------------------------------------------------------------------
# Coordinates
# --------------------------------------------------------------------------------------------
def _wind(body: Mapping[str, float]) -> tuple[float, float, float]:
    u, v, w = body["u"], body["v"], body["w"]
    vt = math.sqrt(u * u + v * v + w * w)
    alpha = math.atan2(w, u)
    beta = math.asin(v / vt) if vt > 0 else 0.0
    return vt, alpha, beta


def _coordinates(body: Mapping[str, float]) -> dict[str, float]:
    """All channel coordinates of a body state."""
    vt, alpha, beta = _wind(body)
    out = dict(body)
    out.update(vt=vt, alpha=alpha, beta=beta)
    return out


def _to_body(base: Mapping[str, float], coords: Mapping[str, float]) -> dict[str, float]:
    """Body state from the trim body state with some channel coordinates replaced."""
    body = dict(base)
    for key in ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "h"):
        if key in coords:
            body[key] = coords[key]
    if {"vt", "alpha", "beta"} & set(coords):
        vt0, a0, b0 = _wind(base)
        vt, a, b = coords.get("vt", vt0), coords.get("alpha", a0), coords.get("beta", b0)
        body["u"] = vt * math.cos(a) * math.cos(b)
        body["v"] = vt * math.sin(b)
        body["w"] = vt * math.sin(a) * math.cos(b)
    return body


def _derivatives(session: Session, states: Sequence[str]) -> np.ndarray:
    d = session.body_derivatives()
    x = session.body_state()
    u, v, w = x["u"], x["v"], x["w"]
    out = []
    for name in states:
        if name in d:
            out.append(d[name])
            continue
        vt = math.sqrt(u * u + v * v + w * w)
        vtdot = (u * d["u"] + v * d["v"] + w * d["w"]) / vt
        if name == "vt":
            out.append(vtdot)
        elif name == "alpha":
            out.append((u * d["w"] - w * d["u"]) / (u * u + w * w))
        elif name == "beta":
            out.append((d["v"] * vt - v * vtdot) / (vt * math.sqrt(u * u + w * w)))
        else:  # pragma: no cover - names are validated by the catalogue
            raise LinearisationError(f"unknown state {name!r}")
    return np.array(out)


# --------------------------------------------------------------------------------------------
# Jacobians
# --------------------------------------------------------------------------------------------
def jacobians(
    session: Session,
    trim_point: TrimPoint,
    states: Sequence[str],
    inputs: Sequence[str],
    outputs: Sequence[str],
    *,
    state_steps: Mapping[str, float] | None = None,
    input_steps: Mapping[str, float] | None = None,
    step_rtol: float = 1e-2,
    max_halvings: int = 4,
    nonsmooth: str = "raise",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """Central-difference ``A, B, C, D`` about a trim point, with the step-halving check.

    Parameters
    ----------
    session : Session
        An open session with the trim point's settings (it is left at the trim point).
    trim_point : TrimPoint
    states, inputs, outputs : sequence of str
        Channel state names (:data:`~flightsmc.flight.aircraft.STATE_UNITS`), catalogue input
        and output names.
    state_steps, input_steps : mapping, optional
        Step overrides, in each variable's unit.
    step_rtol : float
        Largest accepted relative change of a column when its step is halved.
    max_halvings : int
        Further halvings tried on a column that fails the check.
    nonsmooth : {"raise", "secant"}
        What to do when no halving agrees: raise, or also try up to 16 times the step and use
        the most consistent pair (a secant across the kink), with a warning in the report.

    Returns
    -------
    A, B, C, D : ndarray
    report : dict
        ``steps`` (the step used per variable), ``step_change`` (relative change on halving),
        ``warnings`` (secants used).

    Raises
    ------
    LinearisationError
        If a column does not settle under step halving (non-smooth model), naming the variable.
    """
    if nonsmooth not in ("raise", "secant"):
        raise LinearisationError(f"nonsmooth={nonsmooth!r}: expected 'raise' or 'secant'")
    ac = session.aircraft
    base = dict(trim_point.state)
    coords0 = _coordinates(base)
    u0 = {name: trim_point.inputs[name] for name in inputs}
    for prop, value in trim_point.controls.items():
        session.set(prop, value)

    def evaluate(coords: Mapping[str, float], inp: Mapping[str, float]) -> np.ndarray:
        for name, value in inp.items():
            session.set_input(name, value)
        session.write_state(_to_body(base, coords))
        xdot = _derivatives(session, states)
        y = np.array([session.get_output(name) for name in outputs])
        return np.concatenate([xdot, y])

    def column(kind: str, name: str, h: float) -> np.ndarray:
        if kind == "state":
            plus = {name: coords0[name] + h}
            minus = {name: coords0[name] - h}
            col = (evaluate(plus, u0) - evaluate(minus, u0)) / (2 * h)
        else:
            up, um = dict(u0), dict(u0)
            up[name] += h
            um[name] -= h
            col = (evaluate({}, up) - evaluate({}, um)) / (2 * h)
        return col

    steps: dict[str, float] = {}
    change: dict[str, float] = {}
    cols: list[np.ndarray] = []
    variables = [("state", n, (state_steps or {}).get(n, DEFAULT_STATE_STEPS[n])) for n in states]
    variables += [("input", n, (input_steps or {}).get(n, ac.inputs[n].step)) for n in inputs]
    warnings: list[str] = []
    try:
        for kind, name, h0 in variables:
            tried: list[tuple[float, float, np.ndarray]] = []
            h = h0
            coarse = column(kind, name, h)
            for _ in range(max_halvings + 1):
                fine = column(kind, name, h / 2)
                rel = _relative_change(coarse, fine)
                tried.append((h, rel, coarse))
                if rel <= step_rtol:
                    break
                coarse, h = fine, h / 2
            else:
                text = ", ".join(f"h={hh:.3g}: {rr:.1%}" for hh, rr, _ in tried)
                if nonsmooth != "secant":
                    raise LinearisationError(
                        f"{ac.name} at {trim_point.flight_point.label}: the derivative with "
                        f"respect to {kind} {name!r} changes by more than {step_rtol:.0%} each "
                        f"time the step is halved ({text}); the model is not smooth here (a "
                        "switch or saturation, e.g. a flap schedule); try a nearby flight point, "
                        "or nonsmooth='secant'"
                    )
                # Secant: also try larger steps, keep the most consistent pair.
                h = h0
                big = column(kind, name, h0)
                for _ in range(4):
                    bigger = column(kind, name, 2 * h)
                    tried.append((2 * h, _relative_change(bigger, big), bigger))
                    big, h = bigger, 2 * h
                h, rel, coarse = min(tried, key=lambda t: t[1])
                warnings.append(
                    f"{kind} {name!r}: not smooth at the trim point ({text}); used a secant "
                    f"with step {h:.3g} (change on halving {rel:.1%})"
                )
            steps[name] = h
            change[name] = rel
            cols.append(coarse)
    finally:
        session.write_state(base)
    n = len(states)
    J = np.column_stack(cols)
    A, C = J[:n, :n], J[n:, :n]
    B, D = J[:n, n:], J[n:, n:]
    D = np.where(np.abs(D) < 1e-9 * max(1.0, np.max(np.abs(D), initial=0.0)), 0.0, D)
    return A, B, C, D, {"steps": steps, "step_change": change, "warnings": warnings}


def _relative_change(a: np.ndarray, b: np.ndarray) -> float:
    scale = max(float(np.max(np.abs(a))), float(np.max(np.abs(b))), 1e-9)
    return float(np.max(np.abs(a - b)) / scale)


def operating_point(trim_point: TrimPoint, aircraft: Aircraft, channel: Channel) -> dict[str, Any]:
    """The ``operating_point`` mapping of a channel triple (see :func:`linearise`)."""
    coords = _coordinates(trim_point.state)
    return {
        "aircraft": aircraft.name,
        "aircraft_file": aircraft.record(),  # the entry itself: the design flies anywhere (aircraft_of)
        "model": aircraft.model,
        "channel": channel.name,
        "flight_point": trim_point.flight_point.label,
        "fcs": trim_point.fcs,
        "dt_s": trim_point.dt_s,
        "inputs": list(channel.inputs),
        "outputs": list(channel.outputs),
        "states": list(channel.states),
        "u0": [trim_point.inputs[n] for n in channel.inputs],
        "y0": [trim_point.outputs[n] for n in channel.outputs],
        "x0": [coords[n] for n in channel.states],
        "input_properties": [aircraft.inputs[n].property for n in channel.inputs],
        "input_mirrors": {n: list(aircraft.inputs[n].mirror) for n in channel.inputs
                          if aircraft.inputs[n].mirror},
        "input_limits": {n: [aircraft.inputs[n].min, aircraft.inputs[n].max] for n in channel.inputs},
        "input_rate_limits": {n: aircraft.inputs[n].rate_limit for n in channel.inputs},
        "output_properties": [aircraft.outputs[n].property for n in channel.outputs],
        "output_scales": [aircraft.outputs[n].scale for n in channel.outputs],
        "properties": dict(trim_point.properties),
        "trim_controls": dict(trim_point.controls),
        "body_state": dict(trim_point.state),
        "trim_method": trim_point.method,
        "residuals": dict(trim_point.residuals),
        "conditions": dict(trim_point.conditions),
    }


def linearise(
    trim_point: TrimPoint,
    channel: str | Channel,
    *,
    aircraft: str | Aircraft | None = None,
    session: Session | None = None,
    reduce_order: int | None = None,
    reduce_method: str | None = None,
    state_steps: Mapping[str, float] | None = None,
    input_steps: Mapping[str, float] | None = None,
    step_rtol: float = 1e-2,
    nonsmooth: str | None = None,
    engine_lag: bool | None = None,
) -> DesignTriple:
    """Linearise a channel about a trim point into a :class:`~flightsmc.triple.DesignTriple`.

    Parameters
    ----------
    trim_point : TrimPoint
    channel : str or Channel
        Channel name of the catalogue (``"longitudinal"``).
    aircraft : str or Aircraft, optional
        Catalogue entry; loaded by ``trim_point.aircraft`` when ``None``.
    session : Session, optional
        An open session with the trim point's settings (reused to save the set-up and, for
        rotorcraft, the spin-up); a fresh :func:`~flightsmc.flight.fdm.trimmed_session` if ``None``.
    reduce_order : int, optional
        Reduce to this many states (:func:`reduce_triple`); the channel's ``reduce_order`` when
        ``None``; ``0`` forces no reduction.
    reduce_method : {"balanced", "residualise"}, optional
        The channel's ``reduce_method`` when ``None``.
    state_steps, input_steps, step_rtol
        See :func:`jacobians`; the channel's ``steps`` apply where ``state_steps`` is silent.
    nonsmooth : {"raise", "secant"}, optional
        See :func:`jacobians`; the channel's ``nonsmooth`` when ``None``.
    engine_lag : bool, optional
        Append the identified engine state (:mod:`flightsmc.flight.engine`); the channel's
        ``engine_lag`` when ``None``. ``False`` gives the steady-state triple of the same signals.

    Returns
    -------
    DesignTriple
        In deviation coordinates about the trim; states, inputs and outputs named as in the
        channel, units from the catalogue. ``operating_point`` holds ``aircraft``, ``model``,
        ``channel``, ``flight_point``, ``fcs``, ``dt_s``; ``u0``, ``y0``, ``x0`` as lists aligned
        with ``inputs``, ``outputs``, ``states`` (their names repeated there);
        ``input_properties`` and ``output_properties`` as lists aligned the same way (the
        property a controller writes / an output reads; ``output_scales`` gives
        ``y = scale * property``, ``input_mirrors`` the extra properties an input drives);
        ``properties`` (every setting applied before trim); ``trim_controls`` (every control
        property at trim, e.g. ``fcs/pitch-trim-cmd-norm``); ``body_state``; ``residuals``;
        ``linearisation`` (steps, step-halving changes, settle frames, reduction); with the
        engine lag, ``engine_lag`` (:meth:`~flightsmc.flight.engine.EngineLag.to_dict`: tau, the
        identification step, per-direction fits) and the ``engine`` state last in ``states``.

    Raises
    ------
    AircraftError
        Unknown channel.
    LinearisationError
        Non-smooth model at the point, or a session whose FCS choice differs from the trim's.
    """
    expect(trim_point, TrimPoint, "trim_point", LinearisationError, hint="trim one with flightsmc.trim")
    ac = load_aircraft(aircraft) if aircraft is not None else trim_point.aircraft_entry()
    ch = ac.channel(channel)
    if ch.fcs is not None and ch.fcs != trim_point.fcs:
        raise LinearisationError(
            f"channel {ch.name!r} of {ac.name} is defined with fcs={ch.fcs!r} but the trim point "
            f"was made with fcs={trim_point.fcs!r}; trim with fcs={ch.fcs!r}"
        )
    if session is None:
        session = trimmed_session(trim_point, aircraft=ac)
    elif session.fcs != trim_point.fcs:
        raise LinearisationError(
            f"session fcs={session.fcs!r} differs from the trim point's fcs={trim_point.fcs!r}"
        )
    steps_used = dict(ch.steps)
    steps_used.update(state_steps or {})
    A, B, C, D, report = jacobians(session, trim_point, ch.states, ch.inputs, ch.outputs,
                                   state_steps=steps_used, input_steps=input_steps,
                                   step_rtol=step_rtol, nonsmooth=nonsmooth or ch.nonsmooth)
    units = {n: STATE_UNITS[n] for n in ch.states}
    units.update({n: ac.inputs[n].unit for n in ch.inputs})
    units.update({n: ac.outputs[n].unit for n in ch.outputs})
    op = operating_point(trim_point, ac, ch)
    op["linearisation"] = {"method": "central differences, quasi-steady FCS",
                           "settle_frames": ac.settle_frames, "step_rtol": step_rtol,
                           "steps": report["steps"], "step_change": report["step_change"],
                           "warnings": report["warnings"], "reduction": None}
    triple = DesignTriple(A=A, B=B, C=C, D=D, states=tuple(ch.states), inputs=tuple(ch.inputs),
                          outputs=tuple(ch.outputs), units=units, operating_point=op)
    if ch.engine_lag if engine_lag is None else engine_lag:
        if ch.engine_input not in ch.inputs or ch.engine_output not in ch.outputs:
            raise LinearisationError(
                f"channel {ch.name!r} of {ac.name}: the engine lag needs input {ch.engine_input!r} and output "
                f"{ch.engine_output!r} among its inputs {list(ch.inputs)} and outputs {list(ch.outputs)}"
            )
        lag = identify_engine_lag(session, trim_point, input=ch.engine_input, output=ch.engine_output,
                                  step=ch.engine_lag_step)
        triple = augment_engine_lag(triple, lag.tau_s, input=ch.engine_input, record=lag.to_dict())
    order = ch.reduce_order if reduce_order is None else (reduce_order or None)
    if order is not None:
        triple = reduce_triple(triple, order, method=reduce_method or ch.reduce_method)
    return triple


# --------------------------------------------------------------------------------------------
# Reduction
# --------------------------------------------------------------------------------------------
def reduce_triple(triple: DesignTriple, order: int, *, method: str = "balanced") -> DesignTriple:
    """Reduce a triple to ``order`` states by balanced truncation or residualisation.

    Unstable (and marginal) modes are kept exactly and the stable part is balanced (Hsu & Hou
    1991, through SLICOT ``AB09MD``/``AB09ND`` in python-control's ``balred``); thesis §8.2
    removes an engine state this way so that rank(CB) = m.

    Parameters
    ----------
    triple : DesignTriple
    order : int
        States kept, ``1 <= order < n``.
    method : {"balanced", "residualise"}
        ``"balanced"``: balanced truncation (D unchanged); ``"residualise"``: singular
        perturbation of the balanced realisation (matches the DC gain; D may become non-zero).

    Returns
    -------
    DesignTriple
        States named ``xb1 .. xb<order>`` (balanced coordinates, no physical unit); inputs,
        outputs and the operating point kept, with ``linearisation.reduction`` recording the
        method, the order and the states removed.

    Raises
    ------
    LinearisationError
        On a bad order or method, or when the unstable part alone exceeds ``order``.
    """
    import control

    if method not in ("balanced", "residualise"):
        raise LinearisationError(f"reduce method {method!r}: expected 'balanced' or 'residualise'")
    if not 1 <= order < triple.n:
        raise LinearisationError(
            f"reduce order {order}: expected 1 <= order < n = {triple.n} (states {list(triple.states)})"
        )
    sys = control.ss(triple.A, triple.B, triple.C, triple.D)
    # Marginal modes (integrators) count as unstable, so they are kept exactly.
    try:
        red = control.balred(sys, order, method="truncate" if method == "balanced" else "matchdc",
                             alpha=-1e-8)
    except ValueError as exc:
        raise LinearisationError(f"cannot reduce {list(triple.states)} to {order} states: {exc}") from None
    states = tuple(f"xb{i + 1}" for i in range(red.nstates))
    units = {k: v for k, v in triple.units.items() if k in triple.inputs or k in triple.outputs}
    op = dict(triple.operating_point)
    lin = dict(op.get("linearisation") or {})
    lin["reduction"] = {"method": method, "order": order, "original_states": list(triple.states)}
    op["linearisation"] = lin
    op["x0"] = [0.0] * red.nstates
    op["states"] = list(states)
    return DesignTriple(A=red.A, B=red.B, C=red.C, D=red.D, states=states, inputs=triple.inputs,
                        outputs=triple.outputs, units=units, operating_point=op)
