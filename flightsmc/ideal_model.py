"""Ideal (reference) models for model following of the output error (thesis §7.3.1).

The ideal model is the plant under a state feedback L_x with a reference input L_r r:

.. math::  \\dot x_m = A_m x_m + B L_r r, \\quad A_m = A + B L_x, \\quad y_m = C x_m   (7.2)

and the plant input is u = L_x x_m + L_r r - u_e (eq. 7.4), where u_e is the sliding-mode law on
the output error e_y = y_m - y. The error e = x_m - x then obeys ė = A e + B u_e (eq. 7.3), so any
regulating law designed for (A, B, C) makes the plant follow the model. L_r gives unit D.C. gain
from r to the tracked outputs, L_r = [C_m (-A_m)⁻¹ B]⁻¹ (a pseudo-inverse when a tracked output has
no steady state of its own, as a pitch rate under a pitch-attitude state has not: such outputs are
for doublets, not holds).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import DesignError
from .triple import DesignTriple

__all__ = ["IdealModel", "lqr_ideal_model", "unit_scale"]


def unit_scale(unit: str) -> float:
    """A typical command amplitude for a unit, used to weight outputs (rad 0.05, deg 3, ft/s 10)."""
    u = unit.lower()
    if "rad" in u:
        return 0.05
    if "deg" in u:
        return 3.0
    if "ft" in u:
        return 10.0
    if u.startswith("m"):
        return 3.0
    return 1.0


@dataclass(frozen=True)
class IdealModel:
    """The ideal model of eq. 7.2 with its feedback L_x and reference gain L_r.

    Attributes
    ----------
    A_m : (n, n) ndarray
        A + B L_x, Hurwitz.
    B : (n, m) ndarray
        Plant input matrix (the model input is B L_r r).
    C : (p, n) ndarray
        Plant output matrix (y_m = C x_m).
    L_x : (m, n) ndarray
    L_r : (m, q) ndarray
        Reference gain for the q tracked outputs.
    tracked : tuple of str
        Names of the outputs the reference r commands (in order).
    outputs : tuple of str
        Names of all plant outputs.
    """

    A_m: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L_x: np.ndarray
    L_r: np.ndarray
    tracked: tuple[str, ...]
    outputs: tuple[str, ...]

    def discretise(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation (Φ, Γ) of ẋ_m = A_m x_m + B L_r r over ``dt``."""
        n, q = self.A_m.shape[0], self.L_r.shape[1]
        M = np.zeros((n + q, n + q))
        M[:n, :n] = self.A_m
        M[:n, n:] = self.B @ self.L_r
        E = sla.expm(M * dt)
        return E[:n, :n], E[:n, n:]

    def reference_vector(self, demands: Mapping[str, float]) -> np.ndarray:
        """r in tracked-output order from ``{output name: demand}`` (missing names are 0)."""
        return np.array([float(demands.get(name, 0.0)) for name in self.tracked])


def lqr_ideal_model(triple: DesignTriple, tracked: Sequence[str], *,
                    output_scale: Mapping[str, float] | None = None,
                    input_scale: Mapping[str, float] | None = None,
                    state_weight: float = 1e-3) -> IdealModel:
    """An ideal model whose L_x is an LQR gain (Bryson-weighted), for model following (§7.3.1).

    Q = Cᵀ diag(1/ȳ²) C + ``state_weight`` I and R = diag(1/ū²), with ȳ a typical amplitude per
    output (from its unit, :func:`unit_scale`, unless given) and ū a typical input (1 unless given).

    Raises
    ------
    DesignError
        If ``tracked`` names unknown outputs or has more entries than inputs, or (A, B) is not
        stabilisable.
    """
    import control

    idx = triple.index("outputs", list(tracked))
    if len(idx) > triple.m:
        raise DesignError(f"{len(idx)} tracked outputs {list(tracked)} but only {triple.m} inputs: "
                          "track at most as many outputs as there are inputs")
    ys = np.array([(output_scale or {}).get(n, unit_scale(triple.units.get(n, ""))) for n in triple.outputs])
    us = np.array([(input_scale or {}).get(n, 1.0) for n in triple.inputs])
    Q = triple.C.T @ np.diag(1.0 / ys**2) @ triple.C + state_weight * np.eye(triple.n)
    R = np.diag(1.0 / us**2)
    try:
        K, _, _ = control.lqr(triple.A, triple.B, Q, R)
    except Exception as exc:  # python-control raises ValueError/LinAlgError variants
        raise DesignError(f"no LQR ideal model: (A, B) not stabilisable with these weights ({exc})") from None
    L_x = -np.asarray(K)
    A_m = triple.A + triple.B @ L_x
    C_m = triple.C[idx]
    dc = C_m @ np.linalg.solve(-A_m, triple.B)
    L_r = np.linalg.pinv(dc)
    return IdealModel(A_m=A_m, B=triple.B, C=triple.C, L_x=L_x, L_r=L_r, tracked=tuple(tracked),
                      outputs=triple.outputs)
