"""Integral action on chosen outputs: the augmented triple, its plant, and the runtime law wrapper.

The thesis proposes integral action against the steady-state error that the boundary layer of
eq. 2.33 and constant disturbances leave (§2.3.5 below eq. 2.33; §7.6, the yaw channel) and lists
anti-windup among the implementation issues left open (§9.2). Here
the plant (A, B, C) is augmented with the integrals z of k of its outputs' tracking errors,

.. math::  \\dot x = A x + B u, \\quad \\dot z = C_z x, \\quad
           y_a = \\begin{bmatrix} y \\\\ z \\end{bmatrix}
               = \\begin{bmatrix} C & 0 \\\\ 0 & I_k \\end{bmatrix}
                 \\begin{bmatrix} x \\\\ z \\end{bmatrix}

(C_z the rows of C of the integrated outputs). z is the controller's own state, so it is measured:
any method designs on the augmented triple as on a plant (an integral sliding surface s = F y_a for
the static design), and at run time :class:`IntegralLaw` integrates z itself (z_{k+1} = z_k + T y_z,k
with the measurement held over the period T) and feeds the inner law [y; z]. At an equilibrium of
the closed loop ż = 0, so every integrated output is exactly zero whatever constant disturbance
acts, matched or not.

Conventions (:func:`augment`): the integral of output ``theta`` is the state and output
``int_theta`` (unit: the output's times s), appended after the plant's states and outputs; a design
with integral action names the integrated outputs in ``info["integral"]`` and carries the augmented
triple; :func:`plant_of` recovers the plant the runners fly.

Anti-windup (:meth:`IntegralLaw.clipped`): when a limit keeps ``excess`` (demanded minus applied
plant input) from the plant, z is back-calculated by Δz = (T/T_t) G_z⁺ excess, G_z = ∂u/∂z the inner
law's integral gain at the origin, so that the law's output moves toward the input actually applied
with the tracking time T_t (:data:`DEFAULT_TRACKING_TIME_S`), instead of the integrators winding up an
error the actuator cannot act on. T_t is not one period: in the flight runner the demand includes
the ideal model's feedforward, whose steps the rate limits clip although the integrators did not
ask for them, and back-calculating all of that into z each period (T_t = T) wrecked the tracking of
an ideal model without command lag (F-16 ``longitudinal_att``, LQI, light turbulence: θ RMS 9.9 mrad
against 1.8 mrad with T_t = 1 s, and 1.8 mrad without anti-windup but 2.5 times the clipped steps);
behind the ideal model's 0.1 s command lag the feedforward hardly clips and T_t matters less.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import DesignError
from .straight_line import Expr, Program, has_stage
from .triple import DesignTriple

if TYPE_CHECKING:
    from .smcdesign import SMCDesign

__all__ = ["INTEGRAL_PREFIX", "DEFAULT_TRACKING_TIME_S", "integral_name", "parse_outputs", "check_integral_outputs",
           "augment", "plant_of", "default_integral_outputs", "integral_gain", "IntegralLaw", "DiscreteIntegralLaw",
           "integral_law", "with_integral_action"]

#: The integral of output ``y`` is the augmented state and output ``INTEGRAL_PREFIX + y``.
INTEGRAL_PREFIX = "int_"
#: Back-calculation tracking time T_t [s] (module docstring).
DEFAULT_TRACKING_TIME_S = 1.0


def integral_name(output: str) -> str:
    """The augmented state and output name of the integral of ``output`` (``theta`` -> ``int_theta``)."""
    return INTEGRAL_PREFIX + output


def parse_outputs(value: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"theta,V"`` or ``("theta", "V")`` as a tuple of names (empty for ``None`` or ``""``).

    Raises
    ------
    DesignError
        On an empty name among others (``","`` or ``"theta,,V"``): a slip, not a request for none.
    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return ()
    parts = value.split(",") if isinstance(value, str) else list(value)
    names = tuple(str(p).strip() for p in parts)
    if not all(names):
        raise DesignError(f"integral: an empty output name in {value!r}; name outputs as theta,V")
    return names


def check_integral_outputs(triple: DesignTriple, outputs: Sequence[str]) -> tuple[str, ...]:
    """The integrated outputs, checked against ``triple``.

    Raises
    ------
    DesignError
        On none, a name that is not an output (naming those that exist), a repeat, more than m of
        them, an output already an integral, or outputs whose integrals the inputs cannot all hold
        at zero (rank [[A, B], [C_z, 0]] < n + k: a zero at s = 0, e.g. q integrated beside theta).
    """
    outs = tuple(outputs)
    if not outs:
        raise DesignError(f"integral action: name the outputs to integrate, e.g. {','.join(triple.outputs[-2:])} "
                          f"(the triple's outputs are {list(triple.outputs)})")
    unknown = [o for o in outs if o not in triple.outputs]
    if unknown:
        what = "states, not outputs" if all(o in triple.states for o in unknown) else "not outputs"
        raise DesignError(f"integral action on {unknown}: {what} of the triple; its outputs are "
                          f"{list(triple.outputs)}")
    if len(set(outs)) != len(outs):
        raise DesignError(f"integral action: output(s) named twice in {list(outs)}")
    nested = [o for o in outs if o.startswith(INTEGRAL_PREFIX) or integral_name(o) in triple.states]
    if nested:
        raise DesignError(f"integral action on {nested}: the triple already carries these integrals")
    if len(outs) > triple.m:
        raise DesignError(f"integral action on {len(outs)} outputs {list(outs)} but only {triple.m} inputs "
                          f"{list(triple.inputs)}: at most m outputs can be held at zero error")
    idx = triple.index("outputs", list(outs))
    n, k = triple.n, len(outs)
    pencil = np.block([[triple.A, triple.B], [triple.C[idx], np.zeros((k, triple.m))]])
    if np.linalg.matrix_rank(pencil) < n + k:
        raise DesignError(f"integral action on {list(outs)}: the inputs cannot hold these outputs' integrals "
                          f"together (rank [[A, B], [C_z, 0]] < n + k: a transmission zero at s = 0, e.g. a rate "
                          f"beside its own angle); drop one of them")
    return outs


def default_integral_outputs(triple: DesignTriple) -> tuple[str, ...]:
    """The outputs integrated when none are named: the triple's ``operating_point["tracked"]`` if it
    says, else the outputs whose integrals the inputs can hold together (each kept when it raises
    rank [[A, B], [C_z, 0]]), at most m, angular rates after the other outputs: for the f16
    ``longitudinal_att`` channel (q, V, theta) that is (V, theta), q being the rate of theta, and for a
    ``lateral_full`` channel (p, beta, r, phi) it is (beta, phi), not p, whose integral is nearly the bank
    angle itself (phi' = p + r tan(theta): the rank test alone accepts it, and the integrator mode beside phi
    barely moves)."""
    said = triple.operating_point.get("tracked")
    if said:
        return check_integral_outputs(triple, parse_outputs(said))
    chosen: list[int] = []
    n, m = triple.n, triple.m
    rates = {i for i, o in enumerate(triple.outputs) if triple.units.get(o, "") in ("rad/s", "deg/s")}
    for i in sorted(range(triple.p), key=lambda i: i in rates):
        if len(chosen) == m:
            break
        rows = [*chosen, i]
        pencil = np.block([[triple.A, triple.B], [triple.C[rows], np.zeros((len(rows), m))]])
        if np.linalg.matrix_rank(pencil) == n + len(rows):
            chosen.append(i)
    if not chosen:
        raise DesignError(f"no output of {list(triple.outputs)} can be held by integral action (each has a "
                          "transmission zero at s = 0)")
    return tuple(triple.outputs[i] for i in chosen)


def augment(triple: DesignTriple, outputs: Sequence[str]) -> DesignTriple:
    """The triple with the integrals of ``outputs`` appended as states and measured outputs.

    A_a = [[A, 0], [C_z, 0]], B_a = [[B], [0]], C_a = [[C, 0], [0, I]] (module docstring); names
    ``int_<output>``, units ``<unit>*s``; the operating point is the plant's.

    Raises
    ------
    DesignError
        See :func:`check_integral_outputs`.
    """
    outs = check_integral_outputs(triple, outputs)
    n, k, p = triple.n, len(outs), triple.p
    C_z = triple.C[triple.index("outputs", list(outs))]
    A = np.block([[triple.A, np.zeros((n, k))], [C_z, np.zeros((k, k))]])
    B = np.vstack([triple.B, np.zeros((k, triple.m))])
    C = np.block([[triple.C, np.zeros((p, k))], [np.zeros((k, n)), np.eye(k)]])
    D = np.vstack([triple.D, np.zeros((k, triple.m))])
    names = tuple(integral_name(o) for o in outs)
    units = dict(triple.units) | {z: f"{triple.units.get(o, '1')}*s" for z, o in zip(names, outs, strict=True)}
    return DesignTriple(A=A, B=B, C=C, D=D, states=triple.states + names, inputs=triple.inputs,
                        outputs=triple.outputs + names, units=units, operating_point=triple.operating_point)


def plant_of(triple: DesignTriple, outputs: Sequence[str]) -> DesignTriple:
    """The plant of a triple augmented by :func:`augment` with the integrals of ``outputs``.

    Raises
    ------
    DesignError
        If the triple does not carry those integrals as states and outputs.
    """
    names = {integral_name(o) for o in outputs}
    missing = sorted(names - (set(triple.states) & set(triple.outputs)))
    if missing:
        raise DesignError(f"info.integral names {list(outputs)} but the triple has no state and output {missing}")
    return triple.select(states=[s for s in triple.states if s not in names],
                         outputs=[o for o in triple.outputs if o not in names])


def _law_output(inner: Any, y: np.ndarray, xc: np.ndarray, dt: float | None) -> np.ndarray:
    if dt is not None:
        return np.asarray(inner.discrete_step(y, xc, dt)[0], dtype=float)
    return np.asarray(inner.u(y, xc), dtype=float)


def integral_gain(inner: Any, p: int, k: int, *, dt: float | None = None, eps: float = 1e-6) -> np.ndarray:
    """G_z = ∂u/∂z (m, k) of an inner law on [y; z] at the origin (central differences; exact for a
    linear law, the boundary layer's linear region for a sliding-mode one)."""
    y0 = np.zeros(p + k)
    xc0 = np.zeros(inner.n_xc)
    cols = []
    for j in range(k):
        dy = np.zeros(p + k)
        dy[p + j] = eps
        cols.append((_law_output(inner, y0 + dy, xc0, dt) - _law_output(inner, y0 - dy, xc0, dt)) / (2 * eps))
    return np.column_stack(cols) if cols else np.zeros((inner.m, 0))


@dataclass(frozen=True)
class IntegralLaw:
    """A law on the augmented outputs [y; z] run on the plant's y, integrating z itself.

    x_c = [z; x_c,inner]; ż = y_z (the integrated outputs' errors, ``selected`` positions of y);
    u = u_inner([y; z], x_c,inner). The inner law may be any continuous one (static, compensator,
    observer); :class:`DiscreteIntegralLaw` wraps discrete-time ones.

    Parameters
    ----------
    inner : ControlLaw
        Designed on the augmented triple (p + k outputs).
    selected : (k,) ndarray of int
        Positions in y of the integrated outputs.
    G_z : (m, k) ndarray
        ∂u/∂z of the inner law (:func:`integral_gain`), for back-calculation.
    tracking_time_s : float
        Back-calculation tracking time T_t [s]; at most one controller period: full back-calculation.
    """

    inner: Any
    selected: np.ndarray
    G_z: np.ndarray
    tracking_time_s: float = DEFAULT_TRACKING_TIME_S
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", len(self.selected) + self.inner.n_xc)

    @property
    def k(self) -> int:
        return len(self.selected)

    @property
    def m(self) -> int:
        return self.inner.m

    @property
    def p(self) -> int:
        return self.inner.p - self.k

    @property
    def delta(self) -> float:
        """The inner law's boundary layer (AttributeError when it has none)."""
        return self.inner.delta

    def _augmented(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(y, dtype=float), xc[: self.k]])

    def u(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        return self.inner.u(self._augmented(y, xc), xc[self.k:])

    def s(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        return self.inner.s(self._augmented(y, xc), xc[self.k:])

    def u_and_s(self, y: np.ndarray, xc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ya, xi = self._augmented(y, xc), xc[self.k:]
        fused = getattr(self.inner, "u_and_s", None)
        return fused(ya, xi) if fused is not None else (self.inner.u(ya, xi), self.inner.s(ya, xi))

    def xc_dot(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        y = np.asarray(y, dtype=float)
        return np.concatenate([y[self.selected], self.inner.xc_dot(self._augmented(y, xc), xc[self.k:])])

    def clipped(self, xc: np.ndarray, excess: np.ndarray, dt: float) -> np.ndarray:
        """Back-calculate z by (T/T_t) G_z⁺ excess (module docstring); then the inner law's own hook."""
        excess = np.asarray(excess, dtype=float)
        share = 1.0 if self.tracking_time_s <= dt else dt / self.tracking_time_s
        dz = share * np.linalg.lstsq(self.G_z, excess, rcond=1e-6)[0]
        inner = xc[self.k:]
        hook = getattr(self.inner, "clipped", None)
        if hook is not None:
            inner = hook(inner, excess, dt)
        return np.concatenate([xc[: self.k] + dz, inner])

    def has_stage(self) -> bool:
        """True when the inner law has a straight-line form (:mod:`flightsmc.straight_line`), and
        one of its ``clipped`` hook if it has a hook."""
        inner_hook = getattr(self.inner, "clipped", None) is None or hasattr(self.inner, "clipped_stage")
        return has_stage(self.inner) and inner_hook

    def stage(self, prog: Program, y: Sequence[Expr], x: Sequence[Expr], tag: str, *,
              control: bool = True) -> tuple[list[Expr], list[Expr], list[Expr]]:
        """(u, s, ẋ_c) as a straight-line program: the inner law's on [y; z], ż = y_z."""
        z, xi = list(x[: self.k]), list(x[self.k:])
        u, s, xdot = self.inner.stage(prog, list(y) + z, xi, tag, control=control)
        return u, s, [y[j] for j in self.selected] + list(xdot)

    def clipped_stage(self, prog: Program, x: Sequence[Expr], excess: Sequence[Expr], dt: float) -> list[Expr]:
        """:meth:`clipped` as a straight-line program: z + (T/T_t) G_z⁺ excess (G_z⁺ the pseudo-inverse
        with the cut-off of :meth:`clipped`'s least squares), then the inner law's hook."""
        share = 1.0 if self.tracking_time_s <= dt else dt / self.tracking_time_s
        dz = prog.affine("clip_dz", [(np.linalg.pinv(self.G_z, rcond=1e-6), excess)])
        z = [prog.let(f"clip_z{j}", prog.lin([(1.0, zj), (share, dzj)])) for j, (zj, dzj) in
             enumerate(zip(x[: self.k], dz, strict=True))]
        inner = list(x[self.k:])
        if getattr(self.inner, "clipped", None) is not None:
            inner = list(self.inner.clipped_stage(prog, inner, excess, dt))
        return z + inner


@dataclass(frozen=True)
class DiscreteIntegralLaw(IntegralLaw):
    """:class:`IntegralLaw` around a discrete-time inner law (``discrete_step``): z_{k+1} = z_k + T y_z,k."""

    @property
    def period_s(self) -> float:
        return self.inner.period_s

    def discrete_step(self, y: np.ndarray, xc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        y = np.asarray(y, dtype=float)
        u, s, inner_next = self.inner.discrete_step(self._augmented(y, xc), xc[self.k:], dt)
        return u, s, np.concatenate([xc[: self.k] + dt * y[self.selected], inner_next])


def integral_law(inner: Any, plant: DesignTriple, outputs: Sequence[str], *,
                 tracking_time_s: float = DEFAULT_TRACKING_TIME_S) -> IntegralLaw:
    """The runtime law of a design with integral action on ``outputs`` of ``plant``.

    Raises
    ------
    DesignError
        If the inner law does not take the augmented outputs.
    """
    k = len(outputs)
    if inner.p != plant.p + k:
        raise DesignError(f"the design's law takes {inner.p} outputs but the plant has {plant.p} plus {k} "
                          f"integral(s) of {list(outputs)}")
    selected = np.array(plant.index("outputs", list(outputs)), dtype=int)
    discrete = getattr(inner, "discrete_step", None) is not None
    dt = float(inner.period_s) if discrete else None
    G_z = integral_gain(inner, plant.p, k, dt=dt)
    cls = DiscreteIntegralLaw if discrete else IntegralLaw
    return cls(inner=inner, selected=selected, G_z=G_z, tracking_time_s=float(tracking_time_s))


def with_integral_action(designer: Any, triple: DesignTriple, outputs: Sequence[str], options: Any, *,
                         tracking_time_s: float = DEFAULT_TRACKING_TIME_S) -> SMCDesign:
    """``designer`` (a method's ``designer(triple, options)``) run on the triple augmented with the
    integrals of ``outputs``; the design carries the augmented triple, ``info["integral"]`` and
    ``gains["tracking_time_s"]`` (the anti-windup's T_t).

    Raises
    ------
    DesignError, StructureError
        On bad outputs (:func:`check_integral_outputs`) or a negative tracking time, or from the
        design on the augmented triple.
    """
    if not (np.isfinite(tracking_time_s) and tracking_time_s >= 0):
        raise DesignError(f"tracking_time_s must be a finite number >= 0 s, got {tracking_time_s!r}")
    outs = check_integral_outputs(triple, outputs)
    if getattr(options, "tuning_plants", ()):  # the other flight points' plants, augmented alike
        options = dataclasses.replace(options, tuning_plants=tuple(augment(t, outs) for t in options.tuning_plants))
    design = designer(augment(triple, outs), options)
    return dataclasses.replace(design, info=dict(design.info) | {"integral": list(outs)},
                               gains=dict(design.gains) | {"tracking_time_s": float(tracking_time_s)})

