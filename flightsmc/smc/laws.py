"""Runtime control laws shared by the designs.

A law is a pure function of the measured output y (deviation from trim) and, for dynamic laws,
of its own state x_c: ``u(y, x_c)``, ``xc_dot(y, x_c)``, ``s(y, x_c)``. A :class:`Controller`
wraps a law for sampled use (zero-order hold) and owns its state. Two optional methods:

- ``discrete_step(y, x_c, dt) -> (u, s, x_c_next)``: a law designed in discrete time (the LQG
  baselines) steps itself; the controller then does not integrate ``xc_dot``;
- ``clipped(x_c, excess, dt) -> x_c``: the law's state after a period in which ``excess`` (its
  demanded minus the applied plant input, after position and rate limits) was not applied:
  back-calculation anti-windup of integrators, or an estimator fed the input actually applied.

A law may also describe itself as a straight-line program (``stage``, and ``clipped_stage`` for its
hook; :mod:`flightsmc.straight_line`): :meth:`Controller.list_stepper` then runs it as generated
Python on floats, and :mod:`flightsmc.flight.jsbsim_export` writes the same program as JSBSim functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import DesignError, SimulationError
from ..straight_line import Expr, Prod, Program, clipped_program, has_stage, period_program, python_function

__all__ = ["ControlLaw", "StaticSMCLaw", "Controller", "boundary_layer_unit", "reaching_k",
           "check_matched_bound"]


def reaching_k(FC: np.ndarray, FCB: np.ndarray) -> float:
    """k = ‖FC‖ ‖(FCB)⁻¹‖ (below thesis eq. 4.80); ρ needs K_g < 1/k."""
    return float(np.linalg.norm(FC, 2)) * float(np.linalg.norm(np.linalg.inv(FCB), 2))


def check_matched_bound(K_g: float, k: float, *, equation: str, k_text: str = "||FC|| ||(FCB)^-1||") -> None:
    """Refuse a matched-uncertainty bound K_g ≥ 1/k, for which ρ of ``equation`` has no positive value.

    Raises
    ------
    DesignError
        Naming the limit and k.
    """
    if K_g * k >= 1.0:
        raise DesignError(f"K_g={K_g:g} violates the limit K_g < 1/k = {1.0 / k:.4g} of eq. {equation} "
                          f"(k = {k_text} = {k:.4g}); lower K_g")


def boundary_layer_unit(s: np.ndarray, delta: float) -> np.ndarray:
    """s / (||s|| + δ): the continuous approximation of s/||s|| of thesis eq. 2.33."""
    return s / (np.linalg.norm(s) + delta)


class ControlLaw(Protocol):
    """What every sliding-mode law offers to a simulator."""

    n_xc: int
    m: int
    p: int

    def u(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray: ...

    def s(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray: ...

    def xc_dot(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class StaticSMCLaw:
    """u = -(FCB)⁻¹ [G_l y + ν(y)] of thesis eq. 4.76 with ν of eq. 2.33 and ρ of eq. 4.80.

    Parameters
    ----------
    F : (m, p) ndarray
        Switching surface s = F y (eq. 4.14, 4.31).
    G_l : (m, p) ndarray
        Linear gain FCAN + (α/2) F (eq. 4.76).
    FCB_inv : (m, m) ndarray
        (FCB)⁻¹.
    FC_norm : float
        ||FC||₂, used in ρ.
    k : float
        ||FC|| ||(FCB)⁻¹|| (below eq. 4.80).
    K_f, K_g, K_a : float
        Uncertainty bounds of eq. 4.5 (K_a = K_d + K_α).
    delta : float
        Boundary-layer constant δ of eq. 2.33.
    """

    F: np.ndarray
    G_l: np.ndarray
    FCB_inv: np.ndarray
    FC_norm: float
    k: float
    K_f: float
    K_g: float
    K_a: float
    delta: float
    n_xc: int = field(default=0, init=False)
    _FG: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_FG", np.vstack([self.F, self.G_l]))

    @classmethod
    def from_surface(cls, F: np.ndarray, G_l: np.ndarray, FC: np.ndarray, FCB: np.ndarray,
                     gains: Mapping[str, float], *, default_delta: float) -> StaticSMCLaw:
        """The law for a surface s = F y with ‖FC‖ and FCB of the (possibly augmented) plant and a
        design's ``gains`` (``K_f, K_g, K_a`` default 0, ``delta`` to ``default_delta``).

        Raises
        ------
        DesignError
            If FCB is singular: the matrices do not belong to this plant.
        """
        FCB = np.atleast_2d(np.asarray(FCB, dtype=float))
        if np.linalg.matrix_rank(FCB) < FCB.shape[0]:
            raise DesignError("FCB is singular for this plant: the design does not match the triple")
        FCB_inv = np.linalg.inv(FCB)
        FC_norm = float(np.linalg.norm(FC, 2))
        return cls(F=F, G_l=G_l, FCB_inv=FCB_inv, FC_norm=FC_norm, k=reaching_k(FC, FCB),
                   K_f=float(gains.get("K_f", 0.0)), K_g=float(gains.get("K_g", 0.0)),
                   K_a=float(gains.get("K_a", 0.0)), delta=float(gains.get("delta", default_delta)))

    @property
    def m(self) -> int:
        return self.F.shape[0]

    @property
    def p(self) -> int:
        return self.F.shape[1]

    @property
    def rho_coefficients(self) -> tuple[float, float, float, float]:
        """(k K_g, K_f ‖FC‖, K_a ‖FC‖, 1 - k K_g): ρ = (k K_g ‖G_l y‖ + K_f ‖FC‖ ‖y‖ + K_a ‖FC‖) / (1 - k K_g)
        of eq. 4.80, the one place its constants are formed (the numpy and straight-line forms both use them)."""
        kKg = self.k * self.K_g
        return kKg, self.K_f * self.FC_norm, self.K_a * self.FC_norm, 1.0 - kKg

    def _rho(self, g_norm: float, y_norm: float) -> float:
        kKg, KfFC, KaFC, den = self.rho_coefficients
        return (kKg * g_norm + KfFC * y_norm + KaFC) / den

    def rho(self, y: np.ndarray) -> float:
        """ρ(t, u, y) of eq. 4.80."""
        return float(self._rho(np.linalg.norm(self.G_l @ y), np.linalg.norm(y)))

    def s(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """Switching function s = F y."""
        return self.F @ y

    def u(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """Control u = -(FCB)⁻¹ [G_l y + ρ(y) s/(||s||+δ)], ν = ρ times the unit vector of eq. 2.33.

        :meth:`u_and_s` is the same law with ν rounded as (ρ/(‖s‖+δ)) s, as :meth:`stage` does; the two
        orders differ in the last bit, and the continuous simulations (:func:`~flightsmc.linear_sim.simulate_linear`)
        have always used this one, so both stay.
        """
        g = self.G_l @ y
        nu = self._rho(np.linalg.norm(g), np.linalg.norm(y)) * boundary_layer_unit(self.F @ y, self.delta)
        return -self.FCB_inv @ (g + nu)

    def xc_dot(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """A static law has no state."""
        return np.zeros(0)

    def stage(self, prog: Program, y: Sequence[Expr], x: Sequence[Expr], tag: str, *,
              control: bool = True) -> tuple[list[Expr], list[Expr], list[Expr]]:
        """The law as a straight-line program (:mod:`flightsmc.straight_line`): (u, s, ẋ = []) at y.

        s = F y, g = G_l y, ρ of eq. 4.80, c = ρ/(‖s‖ + δ), u = -(FCB)⁻¹ (g + c s).
        """
        s = prog.affine(f"{tag}s", [(self.F, y)])
        g = prog.affine(f"{tag}g", [(self.G_l, y)])
        kKg, KfFC, KaFC, den = self.rho_coefficients
        num = prog.lin([(kKg, prog.norm(f"{tag}ng", g) if kKg else 0.0),
                        (KfFC, prog.norm(f"{tag}ny", y) if KfFC else 0.0)], KaFC)
        rho = prog.let(f"{tag}rho", prog.quot(num, den))
        c = prog.let(f"{tag}c", prog.quot(rho, prog.lin([(1.0, prog.norm(f"{tag}ns", s))], float(self.delta))))
        w = [prog.let(f"{tag}w{i}", prog.lin([(1.0, gi), (1.0, Prod((c, si)))]))
             for i, (gi, si) in enumerate(zip(g, s, strict=True))]
        return prog.affine(f"{tag}u", [(-self.FCB_inv, w)]), s, []

    def list_law(self) -> Callable[[Sequence[float]], tuple[list[float], list[float]]]:
        """The law as straight-line Python on floats: ``law(y) -> (u, s)`` as lists.

        For the sampled loop of the JSBSim runner, where m and p are a handful and numpy's
        per-call overhead (≈1 µs a call) costs more than the arithmetic: :meth:`stage` printed as
        Python with the matrices as constants (:func:`~flightsmc.straight_line.python_function`),
        the same law as :meth:`u` to round-off.
        """
        prog = Program()
        ys = [f"y{j}" for j in range(self.p)]
        u, s, _ = self.stage(prog, ys, [], "")
        return python_function(prog, [ys], [u, s])

    def u_and_s(self, y: np.ndarray, xc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(u, s) in one pass: the law of :meth:`u` with the small-vector work fused for the sampled
        loop (one matrix product for s and G_l y, norms as square roots of dots), ν = (ρ/(‖s‖+δ)) s in the
        order of :meth:`stage`."""
        s_and_g = self._FG @ y
        s, g = s_and_g[:self.m], s_and_g[self.m:]
        rho = self._rho(math.sqrt(g @ g), math.sqrt(y @ y))
        u = -self.FCB_inv @ (g + (rho / (math.sqrt(s @ s) + self.delta)) * s)
        return u, s


class Controller:
    """A law in sampled use: zero-order hold at a fixed period, owning the law's state.

    Parameters
    ----------
    law : ControlLaw
    dt : float
        Controller period [s]; the state is integrated over it with the measurement held. A
        discrete-time law (``period_s``) must be stepped at its own period.

    Raises
    ------
    SimulationError
        If ``dt`` is not a discrete-time law's period.
    """

    def __init__(self, law: ControlLaw, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"controller period dt must be > 0 s, got {dt}")
        period = getattr(law, "period_s", None)
        if period is not None and abs(dt - period) > 1e-6 * period:
            raise SimulationError(f"the law is a discrete-time design at {1.0 / period:g} Hz (period {period:.6g} s) "
                                  f"but is stepped every {dt:.6g} s ({1.0 / dt:g} Hz); fly it at --controller-hz "
                                  f"{1.0 / period:g} or design it at controller_hz={1.0 / dt:g}")
        self.law = law
        self.dt = float(dt)
        self.xc: Any = np.zeros(law.n_xc)
        self._list_clipped: Callable[[Any, Sequence[float]], list[float]] | None = None

    def reset(self) -> None:
        """Zero the law's state."""
        self.xc = np.zeros(self.law.n_xc)
        if self._list_clipped is not None:
            self.xc = self.xc.tolist()

    def clipped(self, excess: Sequence[float]) -> None:
        """Tell the law that ``excess`` (demanded minus applied input) was not applied this period."""
        if self._list_clipped is not None:
            self.xc = self._list_clipped(self.xc, excess)
            return
        hook = getattr(self.law, "clipped", None)
        if hook is not None:
            self.xc = hook(np.asarray(self.xc, dtype=float), np.asarray(excess, dtype=float), self.dt)

    def list_stepper(self) -> Callable[[Sequence[float]], tuple[list[float], list[float]]]:
        """``step`` on lists of floats: the fast path of a law with a straight-line form
        (``list_law`` of a static law; ``stage`` of a dynamic one, :func:`~flightsmc.straight_line.period_program`,
        its ``clipped`` hook too); numpy otherwise.

        With a dynamic law's straight-line form the state :attr:`xc` is a list of floats from here on
        (and :meth:`clipped` runs the hook's straight-line form); the period is the same as :meth:`step`'s
        to round-off.
        """
        make = getattr(self.law, "list_law", None)
        if make is not None and self.law.n_xc == 0:
            return make()
        if has_stage(self.law):
            n, p = self.law.n_xc, self.law.p
            ys, xs, es = [f"y{j}" for j in range(p)], [f"x{i}" for i in range(n)], [f"e{i}" for i in range(self.law.m)]
            prog, u, s, x_next = period_program(self.law, self.dt, ys, xs)
            period = python_function(prog, [ys, xs], [u, s, x_next], name="period")
            hook = clipped_program(self.law, self.dt, xs, es)
            if hook is not None:
                self._list_clipped = python_function(hook[0], [xs, es], [hook[1]], name="clipped")
            self.xc = [float(v) for v in self.xc]

            def fast(y: Sequence[float]) -> tuple[list[float], list[float]]:
                u, s, self.xc = period(y, self.xc)
                return u, s

            return fast

        def step(y: list[float]) -> tuple[list[float], list[float]]:
            u, s = self.step(np.asarray(y, dtype=float))
            return u.tolist(), s.tolist()

        return step

    def step(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Compute (u, s) from the sampled y, then advance the state by one period."""
        self.xc = np.asarray(self.xc, dtype=float)
        discrete = getattr(self.law, "discrete_step", None)
        if discrete is not None:
            u, s, self.xc = discrete(y, self.xc, self.dt)
            return u, s
        fused = getattr(self.law, "u_and_s", None)
        if fused is not None:
            u, s = fused(y, self.xc)
        else:
            u = self.law.u(y, self.xc)
            s = self.law.s(y, self.xc)
        if self.law.n_xc:
            # Two-stage Heun step of x_c with y held (ZOH).
            k1 = self.law.xc_dot(y, self.xc)
            k2 = self.law.xc_dot(y, self.xc + self.dt * k1)
            self.xc = self.xc + 0.5 * self.dt * (k1 + k2)
        return u, s
