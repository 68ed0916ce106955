"""Runtime sliding-mode control laws shared by the designs.

A law is a pure function of the measured output y (deviation from trim) and, for dynamic laws,
of its own state x_c: ``u(y, x_c)``, ``xc_dot(y, x_c)``, ``s(y, x_c)``. A :class:`Controller`
wraps a law for sampled use (zero-order hold) and owns its state.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

__all__ = ["ControlLaw", "StaticSMCLaw", "Controller", "boundary_layer_unit"]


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

    @property
    def m(self) -> int:
        return self.F.shape[0]

    @property
    def p(self) -> int:
        return self.F.shape[1]

    def rho(self, y: np.ndarray) -> float:
        """ρ(t, u, y) of eq. 4.80."""
        num = (self.k * self.K_g * np.linalg.norm(self.G_l @ y)
               + self.K_f * self.FC_norm * np.linalg.norm(y) + self.K_a * self.FC_norm)
        return float(num / (1.0 - self.k * self.K_g))

    def s(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """Switching function s = F y."""
        return self.F @ y

    def u(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """Control u = -(FCB)⁻¹ [G_l y + ρ(y) s/(||s||+δ)]."""
        s = self.F @ y
        nu = self.rho(y) * boundary_layer_unit(s, self.delta)
        return -self.FCB_inv @ (self.G_l @ y + nu)

    def xc_dot(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        """A static law has no state."""
        return np.zeros(0)


class Controller:
    """A law in sampled use: zero-order hold at a fixed period, owning the law's state.

    Parameters
    ----------
    law : ControlLaw
    dt : float
        Controller period [s]; the state is integrated over it with the measurement held.
    """

    def __init__(self, law: ControlLaw, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"controller period dt must be > 0 s, got {dt}")
        self.law = law
        self.dt = float(dt)
        self.xc = np.zeros(law.n_xc)

    def reset(self) -> None:
        """Zero the law's state."""
        self.xc = np.zeros(self.law.n_xc)

    def step(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Compute (u, s) from the sampled y, then advance the state by one period."""
        u = self.law.u(y, self.xc)
        s = self.law.s(y, self.xc)
        if self.law.n_xc:
            # Two-stage Heun step of x_c with y held (ZOH).
            k1 = self.law.xc_dot(y, self.xc)
            k2 = self.law.xc_dot(y, self.xc + self.dt * k1)
            self.xc = self.xc + 0.5 * self.dt * (k1 + k2)
        return u, s
