"""The runtime law of the observer-based design (thesis Chapter 6): the compensator of eq. 6.14 with the
control of eq. 6.22 and the injection of eq. 6.10.

The design that produces its matrices is :func:`flightsmc.smc.observer.design_observer`; the sign
convention (e = x̃ - x, as in Edwards & Spurgeon) is stated there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..canonical import rank_tol
from ..errors import DesignError
from ..straight_line import Expr, IfLe, Max, Prod, Program, Quot, Sqrt
from ..triple import DesignTriple, as_matrix

__all__ = ["ObserverSMCLaw", "runtime_law"]


@dataclass(frozen=True)
class ObserverSMCLaw:
    """The nonlinear compensator of eq. 6.14 with the control law of eq. 6.22.

    State x_c = x̃ (n_xc = n), e_y = y - C x̃ and

    .. code-block:: text

        σ   = K̃2ᵀ P̃2 e_y                             (switching function of the observer, eq. 6.10)
        ν   = -ρ σ / (‖σ‖ + δ)                         (eq. 6.10 with the boundary layer of eq. 2.33)
        u   = -(SB)⁻¹ [G_l x̃ + S L e_y - S K ν]        (eq. 6.22, G_l = SA + (α/2) S)
        x̃'  = A x̃ + B u + L e_y - K ν                 (eq. 6.14a)
        ρ   = K_f ‖y‖ + K_g ‖u‖ + K_γ                 (eq. 6.6, solved exactly for this u)

    ``s`` (what the runners record and test against the boundary layer) is σ, the switching function
    whose boundary layer δ is. The sliding surface of eq. 6.19, S x̃ (:meth:`surface`), obeys
    ṡ = -(α/2) s and stays 0 from x̃(0) = 0: it says nothing of how the law flies.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    K: np.ndarray
    L: np.ndarray
    S: np.ndarray
    G_l: np.ndarray
    SB_inv: np.ndarray
    K2T_P2: np.ndarray
    M: np.ndarray
    K_f: float
    K_g: float
    K_gamma: float
    delta: float
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", self.A.shape[0])

    @property
    def m(self) -> int:
        return self.B.shape[1]

    @property
    def p(self) -> int:
        return self.C.shape[0]

    def e_y(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Output estimation error e_y = y - C x̃."""
        return np.asarray(y, float) - self.C @ xc

    def sigma(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """σ = K̃2ᵀ P̃2 e_y: zero on the observer's sliding surface S_e of eq. 6.13."""
        return self.K2T_P2 @ self.e_y(y, xc)

    def _evaluate(self, y: np.ndarray, xc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        y = np.asarray(y, float)
        ey = y - self.C @ xc
        sig = self.K2T_P2 @ ey
        v = sig / (np.linalg.norm(sig) + self.delta)
        u_lin = -self.SB_inv @ (self.G_l @ xc + self.S @ (self.L @ ey))
        b = self.M @ v  # u = u_lin - ρ b
        c = self.K_f * float(np.linalg.norm(y)) + self.K_gamma
        rho = _rho_fixed_point(c, self.K_g, u_lin, b)
        return u_lin - rho * b, -rho * v, ey, rho

    def rho(self, y: np.ndarray, xc: np.ndarray) -> float:
        """ρ(t, u, y) of eq. 6.6/6.10 at this (y, x̃)."""
        return self._evaluate(y, xc)[3]

    def nu(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """The injection ν(e_y) of eq. 6.10 (boundary layer δ)."""
        return self._evaluate(y, xc)[1]

    def u(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Control of eq. 6.22."""
        return self._evaluate(y, xc)[0]

    def s(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """The switching function the boundary layer bounds: σ of eq. 6.10 (:meth:`sigma`)."""
        return self.sigma(y, xc)

    def surface(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """The sliding surface s = S x̃ of eq. 6.19 (identically 0 from x̃(0) = 0)."""
        return self.S @ xc

    def xc_dot(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        """Compensator dynamics of eq. 6.14a."""
        u, nu, ey, _ = self._evaluate(y, xc)
        return self.A @ xc + self.B @ u + self.L @ ey - self.K @ nu

    def clipped(self, xc: np.ndarray, excess: np.ndarray, dt: float) -> np.ndarray:
        """x̃ as if eq. 6.14a had integrated the applied input over the period: x̃ + T B·excess.

        The compensator models the plant with the u it computed; when a limit keeps ``excess``
        (demanded minus applied) from the aircraft, the error system received u + excess (the law's
        u enters the plant with a minus, eq. 7.4), and an estimate fed the unapplied part drifts from the
        plant for as long as the input stays clipped (the LQG's estimator is fed the applied input for
        the same reason, :meth:`flightsmc.baseline.LQGLaw.clipped`). S x̃ then leaves 0 by T SB·excess
        and the control of eq. 6.22 returns it at the reaching rate α/2. First order in T (Euler), as the
        integrators' back-calculation of :class:`~flightsmc.integral.IntegralLaw`.
        """
        return np.asarray(xc, dtype=float) + dt * (self.B @ np.asarray(excess, dtype=float))

    def clipped_stage(self, prog: Program, x: Sequence[Expr], excess: Sequence[Expr], dt: float) -> list[Expr]:
        """:meth:`clipped` as a straight-line program."""
        return prog.affine("clip_x", [(np.eye(self.n_xc), x), (dt * self.B, excess)])

    def stage(self, prog: Program, y: Sequence[Expr], x: Sequence[Expr], tag: str, *,
              control: bool = True) -> tuple[list[Expr], list[Expr], list[Expr]]:
        """The law as a straight-line program (:mod:`flightsmc.straight_line`): (u, s, x̃') at (y, x̃).

        With r = ρ σ/(‖σ‖ + δ) = -ν (eq. 6.10): u = -(SB)⁻¹(G_l x̃ + S L e_y) - (SB)⁻¹ S K r (eq. 6.22) and
        x̃' = A x̃ + B u + L e_y + K r (eq. 6.14a); ρ = K_f ‖y‖ + K_γ, or with K_g > 0 the fixed point of
        eq. 6.6 as :meth:`_evaluate` solves it. Without ``control`` (only x̃' is wanted: Heun's second
        stage) and with K_g = 0, u is folded into x̃' = (A + B G_x) x̃ + (L + B G_e) e_y + (K - B M) r,
        fewer terms where B has few nonzero rows.
        """
        ey = prog.affine(f"{tag}ey", [(np.eye(self.p), y), (-self.C, x)])
        sig = prog.affine(f"{tag}sig", [(self.K2T_P2, ey)])
        den = prog.let(f"{tag}den", prog.lin([(1.0, prog.norm(f"{tag}nsig", sig))], self.delta))
        Gx, Ge = -self.SB_inv @ self.G_l, -self.SB_inv @ self.S @ self.L
        if not control and self.K_g == 0.0:
            w = prog.let(f"{tag}w", prog.quot(prog.lin([(self.K_f, prog.norm(f"{tag}ny", y) if self.K_f else 0.0)],
                                                       self.K_gamma), den))
            r = [prog.let(f"{tag}r{i}", Prod((w, si))) for i, si in enumerate(sig)]
            B = self.B
            folded = [(self.A + B @ Gx, x), (self.L + B @ Ge, ey), (self.K - B @ self.M, r)]
            return [], [], prog.affine(f"{tag}xd", folded)
        ul = prog.affine(f"{tag}ul", [(Gx, x), (Ge, ey)])
        c = prog.lin([(self.K_f, prog.norm(f"{tag}ny", y) if self.K_f else 0.0)], self.K_gamma)
        if self.K_g == 0.0:
            w = prog.let(f"{tag}w", prog.quot(c, den))  # ρ / (‖σ‖ + δ)
            r = [prog.let(f"{tag}r{i}", Prod((w, si))) for i, si in enumerate(sig)]
        else:
            v = [prog.let(f"{tag}v{i}", Quot(si, den)) for i, si in enumerate(sig)]
            b = prog.affine(f"{tag}b", [(self.M, v)])
            rho = prog.let(f"{tag}rho", _rho_fixed_point_expr(prog, tag, prog.let(f"{tag}c", c), self.K_g, ul, b))
            r = [prog.let(f"{tag}r{i}", Prod((rho, vi))) for i, vi in enumerate(v)]
        mr = prog.affine(f"{tag}mr", [(self.M, r)])
        u = [prog.let(f"{tag}u{i}", prog.lin([(1.0, a), (-1.0, b)]))
             for i, (a, b) in enumerate(zip(ul, mr, strict=True))]
        s = sig  # σ (eq. 6.10), as :meth:`s`
        xdot = prog.affine(f"{tag}xd", [(self.A, x), (self.B, u), (self.L, ey), (self.K, r)])
        return u, s, xdot


def _rho_fixed_point(c: float, g: float, a: np.ndarray, b: np.ndarray) -> float:
    """The ρ >= c with ρ = c + g‖a - ρ b‖ (unique when g‖b‖ < 1).

    (ρ - c)² = g²‖a - ρb‖² is a quadratic whose larger root is the fixed point; its value at
    ρ = c is <= 0, so that root exists and is >= c.
    """
    if g == 0.0:
        return c
    bb = float(b @ b)
    ab = float(a @ b)
    aa = float(a @ a)
    g2 = g * g
    qa = 1.0 - g2 * bb
    if qa <= 1e-12:  # outside the design's guarantee g‖M‖ < 1: use the bound of ‖u‖ instead
        return (c + g * math.sqrt(aa)) / max(1.0 - g * math.sqrt(bb), 1e-3)
    qb = c - g2 * ab
    disc = max(qb * qb - qa * (c * c - g2 * aa), 0.0)
    return (qb + math.sqrt(disc)) / qa


def _rho_fixed_point_expr(prog: Program, tag: str, c: Expr, g: float, a: Sequence[Expr], b: Sequence[Expr]) -> Expr:
    """:func:`_rho_fixed_point` as a straight-line expression (both branches, the one taken evaluated)."""
    dot = lambda name, p, q: prog.let(name, prog.lin([(1.0, Prod((pi, qi))) for pi, qi in zip(p, q, strict=True)]))  # noqa: E731
    bb, ab, aa = dot(f"{tag}bb", b, b), dot(f"{tag}ab", a, b), dot(f"{tag}aa", a, a)
    g2 = g * g
    qa = prog.let(f"{tag}qa", prog.lin([(-g2, bb)], 1.0))
    qb = prog.let(f"{tag}qb", prog.lin([(1.0, c), (-g2, ab)]))
    disc = Max((prog.lin([(1.0, Prod((qb, qb))), (-1.0, Prod((qa, prog.lin([(1.0, Prod((c, c))), (-g2, aa)]))))]), 0.0))
    outside = Quot(prog.lin([(1.0, c), (g, Sqrt(aa))]), Max((prog.lin([(-g, Sqrt(bb))], 1.0), 1e-3)))
    return IfLe(qa, 1e-12, outside, Quot(prog.lin([(1.0, qb), (1.0, Sqrt(disc))]), qa))


def _mat(matrices: Mapping[str, Any], name: str, shape: tuple[int, int]) -> np.ndarray:
    if name not in matrices:
        raise DesignError(f"matrices.{name} is missing: an observer design needs K, L, S and P2")
    M = as_matrix(matrices[name], f"matrices.{name}", error=DesignError)
    if M.shape != shape:
        raise DesignError(f"matrices.{name} must be {shape[0]}x{shape[1]} for this plant, "
                          f"got {M.shape[0]}x{M.shape[1]}")
    return M


def runtime_law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float]) -> ObserverSMCLaw:
    """The runtime law (eq. 6.10, 6.14, 6.22) from a design's matrices and gains.

    Raises
    ------
    DesignError
        On a missing matrix, a wrong shape (naming the matrix and the expected shape), or SB
        singular for this plant.
    """
    n, m, p = triple.n, triple.m, triple.p
    K = _mat(matrices, "K", (n, p))
    L = _mat(matrices, "L", (n, p))
    S = _mat(matrices, "S", (m, n))
    P2 = _mat(matrices, "P2", (p, p))
    if "A22s" in matrices:
        _mat(matrices, "A22s", (p, p))
    if "K_s" in matrices:
        _mat(matrices, "K_s", (m, n - m))
    A, B, C = triple.A, triple.B, triple.C
    SB = S @ B
    if rank_tol(SB) < m:
        raise DesignError("SB is singular for this plant: the design does not match the triple")
    alpha = float(gains.get("alpha", 0.0))
    SB_inv = np.linalg.inv(SB)
    G_l = S @ A + 0.5 * alpha * S
    K2 = C @ K
    return ObserverSMCLaw(
        A=A, B=B, C=C, K=K, L=L, S=S, G_l=G_l, SB_inv=SB_inv, K2T_P2=K2.T @ P2,
        M=SB_inv @ S @ K, K_f=float(gains.get("K_f", 0.0)), K_g=float(gains.get("K_g", 0.0)),
        K_gamma=float(gains.get("K_gamma", 0.0)), delta=float(gains.get("delta", 1e-3)),
    )
