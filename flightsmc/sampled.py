"""The sampled-data loop a design flies: the plant held over each controller period, the law as the runners step it.

The runners (:func:`flightsmc.flight.closed_loop.fly`, :func:`flightsmc.linear_sim.simulate_sampled`) call
:meth:`~flightsmc.smc.laws.Controller.step` once a period T = 1/hz: u_k from the sampled y_k and the law's
state x_c,k, then x_c advanced over T with y_k held (two-stage Heun, or the law's own ``discrete_step``);
the plant sees u_k through a zero-order hold. Near the origin, inside the boundary layer of eq. 2.33, every
law is linear (ν = ρ(y) s/(‖s‖ + δ) = (ρ(0)/δ) s + O(‖y‖²): the ρ(y) terms such as K_f‖y‖ are second order):

.. code-block:: text

    u_k       = C_c x_c,k + D_c y_k                                   (the law, linearised)
    x_c,k+1   = A_c x_c,k + B_c y_k
    x_k+1     = Φ x_k + Γ u_k,   y_k = C x_k,   [Φ Γ; 0 I] = exp([A B; 0 0] T)   (exact ZOH)

    [x; x_c]_k+1 = [Φ + Γ D_c C   Γ C_c] [x; x_c]_k                       (S)
                   [B_c C         A_c  ]

:func:`linearise_law` finds (A_c, B_c, C_c, D_c) of any law by central differences of ``Controller.step``
itself, so a static law, a compensator (Heun of ẋ_c = H x_c + D y), the observer (Heun of eq. 6.14), model
following (the W1 integrators) and a law with its own ``discrete_step`` are all checked the same way.
:class:`SurfaceSampling` is the analytic counterpart for the design searches, which vary only G_l of the
eq. 4.76 law.

In the searches a candidate must also keep at least :data:`SEARCH_KEEP` (half) of its continuous closed loop's
slowest decay rate (:meth:`SurfaceCheck.bound`): the searches minimise a cost that rewards fast reaching, and
with the requirement alone they would settle on the gain whose sampled reaching mode is just inside
exp(-σ_min T), a loop that flies but barely decays.

Requirement (:class:`SampledRequirement`): ρ(S) ≤ exp(-σ_min T), i.e. every mode of the sampled loop decays at
least at σ_min [1/s], which means the same at any controller rate. The default σ_min =
:data:`DEFAULT_MIN_DECAY` = 1e-3 1/s (a time constant of at most 1000 s, longer than any flight) separates a
loop that decays from one on or outside the unit circle, while accepting the slow but stable modes these
aircraft have (invariant zeros near 0 are sliding poles, eq. 4.58). A design that accepts slowly growing
zeros on purpose (model following's σ shift, ``gains["sigma"]`` > 0, whose continuous closed loop has every
pole left of Re s = σ) is held to that continuous bound: ρ ≤ exp(σ T) (:func:`requirement_for`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .defaults import DEFAULT_CONTROLLER_HZ
from .discretise import zoh
from .errors import DesignError
from .smc.laws import Controller
from .triple import DesignTriple

__all__ = [
    "DEFAULT_CONTROLLER_HZ",
    "DEFAULT_MIN_DECAY",
    "SEARCH_KEEP",
    "zoh",
    "LinearisedLaw",
    "linearise_law",
    "SampledRequirement",
    "requirement_for",
    "requirement_with_sigma",
    "check_rate",
    "SampledLoop",
    "sampled_loop",
    "design_loop",
    "check_design",
    "SurfaceLawTemplate",
    "SurfaceSampling",
    "SurfaceCheck",
]

#: Least decay rate σ_min [1/s] of every mode of the sampled loop: ρ ≤ exp(-σ_min T).
DEFAULT_MIN_DECAY = 1e-3
#: Share of a candidate's continuous slowest decay rate its sampled loop must keep in the design searches.
SEARCH_KEEP = 0.5
#: Central-difference step of :func:`linearise_law` relative to the law's boundary layer δ.
_STEP_OVER_DELTA = 1e-8


@dataclass(frozen=True)
class LinearisedLaw:
    """A law over one controller period near the origin: u_k = C_c x_c,k + D_c y_k, x_c,k+1 = A_c x_c,k + B_c y_k.

    Attributes
    ----------
    A_c : (q, q) ndarray
    B_c : (q, p) ndarray
    C_c : (m, q) ndarray
    D_c : (m, p) ndarray
    """

    A_c: np.ndarray
    B_c: np.ndarray
    C_c: np.ndarray
    D_c: np.ndarray

    @property
    def m(self) -> int:
        return self.D_c.shape[0]

    @property
    def p(self) -> int:
        return self.D_c.shape[1]

    @property
    def q(self) -> int:
        return self.A_c.shape[0]


def linearise_law(law: Any, T: float, *, step: float | None = None) -> LinearisedLaw:
    """The law as :meth:`Controller.step` applies it over a period T, linearised at the origin.

    Central differences of the map (y_k, x_c,k) ↦ (u_k, x_c,k+1) of ``Controller(law, T).step``, with a step
    h = 1e-8 δ (δ the law's boundary layer, 1 when it has none), small against δ so that ν = ρ s/(‖s‖+δ) is in
    its linear range, and Richardson extrapolation 2J(h/2) - J(h) to cancel the O(h) error of the terms
    ‖s‖/δ and K_f‖y‖ (odd functions of the step times its size).

    Parameters
    ----------
    law : ControlLaw
        Any runtime law (``design.law()``): ``m``, ``p``, ``n_xc`` and what ``Controller.step`` calls.
    T : float
        Controller period [s].
    step : float, optional
        The central-difference step h.
    """
    ctrl = Controller(law, T)
    m, p, q = int(law.m), int(law.p), int(law.n_xc)
    if step is None:
        delta = float(getattr(law, "delta", 1.0) or 1.0)
        step = _STEP_OVER_DELTA * delta

    def f(z: np.ndarray) -> np.ndarray:
        ctrl.xc = z[p:].copy()
        u, _ = ctrl.step(z[:p].copy())
        return np.concatenate([np.asarray(u, dtype=float).ravel(), np.asarray(ctrl.xc, dtype=float).ravel()])

    def jacobian(h: float) -> np.ndarray:
        J = np.zeros((m + q, p + q))
        for j in range(p + q):
            e = np.zeros(p + q)
            e[j] = h
            J[:, j] = (f(e) - f(-e)) / (2.0 * h)
        return J

    J = 2.0 * jacobian(0.5 * step) - jacobian(step)
    return LinearisedLaw(A_c=J[m:, p:], B_c=J[m:, :p], C_c=J[:m, p:], D_c=J[:m, :p])


@dataclass(frozen=True)
class SampledRequirement:
    """ρ ≤ exp(-σ_min T) at ``hz``: every mode of the sampled loop decays at least at ``min_decay`` [1/s].

    ``min_decay`` < 0 allows a growth rate (see :func:`requirement_for`).
    """

    hz: float = DEFAULT_CONTROLLER_HZ
    min_decay: float = DEFAULT_MIN_DECAY

    def __post_init__(self) -> None:
        if isinstance(self.hz, bool) or not (isinstance(self.hz, (int, float)) and math.isfinite(self.hz)
                                             and self.hz > 0):
            raise DesignError(f"controller_hz must be a finite rate > 0 Hz, got {self.hz!r}")
        if not math.isfinite(self.min_decay):
            raise DesignError(f"min_decay must be a finite rate [1/s], got {self.min_decay!r}")

    @property
    def period(self) -> float:
        """T = 1/hz [s]."""
        return 1.0 / float(self.hz)

    @property
    def bound(self) -> float:
        """The largest spectral radius allowed, exp(-σ_min T)."""
        return math.exp(-self.min_decay * self.period)

    def meets(self, radius: float) -> bool:
        """Whether a spectral radius meets the requirement."""
        return bool(radius <= self.bound)

    def text(self) -> str:
        return f"rho <= exp(-{self.min_decay:g} T) = {self.bound:.6g} at {self.hz:g} Hz"


def requirement_for(design: Any, hz: float) -> SampledRequirement:
    """The requirement a design is held to at ``hz``: :func:`requirement_with_sigma` of its ``gains["sigma"]``."""
    return requirement_with_sigma(hz, float(getattr(design, "gains", {}).get("sigma", 0.0) or 0.0))


def requirement_with_sigma(hz: float, sigma: float = 0.0) -> SampledRequirement:
    """σ_min = :data:`DEFAULT_MIN_DECAY`, or -σ for a design that accepts slowly growing zeros (σ > 0: model
    following designs on A_s - σI, so its continuous closed loop has every pole left of Re s = σ, and the sampled
    loop may grow at most at σ)."""
    return SampledRequirement(hz=float(hz), min_decay=-sigma if sigma > 0 else DEFAULT_MIN_DECAY)


def check_rate(hz: Any) -> None:
    """Refuse a controller rate that is not a finite number > 0 Hz (DesignError)."""
    SampledRequirement(hz=hz)


@dataclass(frozen=True)
class SampledLoop:
    """The sampled closed loop (S) of a plant and a linearised law at ``hz``.

    Attributes
    ----------
    hz : float
    Phi, Gamma, C : ndarray
        The plant held over T = 1/hz (:func:`zoh`) and its output matrix.
    law : LinearisedLaw
    inputs : tuple of str
        Plant input names (for the margins).
    """

    hz: float
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    law: LinearisedLaw
    inputs: tuple[str, ...] = ()

    @property
    def period(self) -> float:
        return 1.0 / self.hz

    @cached_property
    def _parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(S) = open + [Γ; 0] diag(κ) [D_c C, C_c]: the loop is affine in the input factors κ."""
        L, n, q = self.law, self.Phi.shape[0], self.law.q
        open_ = np.block([[self.Phi, np.zeros((n, q))], [L.B_c @ self.C, L.A_c]])
        return open_, np.vstack([self.Gamma, np.zeros((q, self.Gamma.shape[1]))]), np.hstack([L.D_c @ self.C, L.C_c])

    def matrix(self, effectiveness: np.ndarray | float | None = None) -> np.ndarray:
        """The loop matrix (S); with ``effectiveness`` κ the applied input is diag(κ) u (Γ → Γ diag(κ))."""
        open_, G, H = self._parts
        return open_ + (G if effectiveness is None else G * effectiveness) @ H

    def spectral_radius(self, effectiveness: np.ndarray | float | None = None) -> float:
        """max |λ| of the loop matrix (S)."""
        M = self.matrix(effectiveness)
        return float(np.max(np.abs(np.linalg.eigvals(M)))) if M.size else 0.0

    def decay_rate(self) -> float:
        """-ln(ρ)/T [1/s]: the slowest mode's decay rate (negative: it grows)."""
        r = self.spectral_radius()
        return -math.log(r) * self.hz if r > 0 else math.inf

    def broken_at_input(self, channel: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State-space (A_L, B_L, C_L) of the loop transfer L at the plant input (negative-feedback sign, D_L = 0).

        ``channel=None``: every input broken, L = -K(z)P(z) (m x m). ``channel=i``: only input i broken with
        the others closed (loop-at-a-time, SISO). Injecting v at the broken input(s), the plant input is
        u = E v + (I - E) u_law, the law's output u_law = C_c x_c + D_c C x, and L returns -E^T u_law.
        """
        m = self.Gamma.shape[1]
        E = np.eye(m) if channel is None else np.eye(m)[:, [channel]]
        closed = np.eye(m) - E @ E.T
        L = self.law
        A_L = np.block([[self.Phi + self.Gamma @ closed @ L.D_c @ self.C, self.Gamma @ closed @ L.C_c],
                        [L.B_c @ self.C, L.A_c]])
        B_L = np.vstack([self.Gamma @ E, np.zeros((L.q, E.shape[1]))])
        C_L = -E.T @ np.hstack([L.D_c @ self.C, L.C_c])
        return A_L, B_L, C_L


def sampled_loop(plant: DesignTriple, law: Any, hz: float) -> SampledLoop:
    """The sampled loop of ``law`` (any runtime law) on ``plant`` at ``hz`` (:func:`linearise_law`, :func:`zoh`).

    Raises
    ------
    DesignError
        If the law does not fit the plant, or the rate is not a positive number.
    """
    check_rate(hz)
    if (int(law.m), int(law.p)) != (plant.m, plant.p):
        raise DesignError(f"the law has {law.m} inputs and {law.p} outputs but the plant has {plant.m} and "
                          f"{plant.p}: check the loop with the triple the law was designed for")
    T = 1.0 / float(hz)
    Phi, Gamma = zoh(plant.A, plant.B, T)
    return SampledLoop(hz=float(hz), Phi=Phi, Gamma=Gamma, C=np.asarray(plant.C, dtype=float),
                       law=linearise_law(law, T), inputs=tuple(plant.inputs))


def design_loop(design: Any, hz: float) -> SampledLoop:
    """The sampled loop of a design's runtime law on the plant it flies (``design.plant``: its triple, without
    the integral-action states of a design with integral action) at ``hz``."""
    return sampled_loop(getattr(design, "plant", design.triple), design.law(), hz)


def check_design(design: Any, hz: float, *, loop: SampledLoop | None = None) -> dict[str, Any]:
    """``info["sampled"]`` of a design: ``hz``, ``spectral_radius`` ρ, ``margin`` = 1 - ρ (the distance inside
    the unit circle, as the baselines report it), ``min_decay`` (σ_min [1/s] required, :func:`requirement_for`),
    ``bound`` (exp(-σ_min T)), ``decay_rate`` (-ln ρ / T [1/s]: the slowest mode's rate, the same at any rate)
    and ``ok`` (ρ ≤ bound)."""
    loop = design_loop(design, hz) if loop is None else loop
    req = requirement_for(design, hz)
    rho = loop.spectral_radius()
    return {"hz": float(hz), "spectral_radius": rho, "margin": 1.0 - rho, "min_decay": req.min_decay,
            "bound": req.bound, "decay_rate": loop.decay_rate(), "ok": req.meets(rho)}


# --------------------------------------------------------------------------------------------
# Analytic sampled loops for the design searches (which vary G_l of the eq. 4.76 law)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SurfaceLawTemplate:
    """A law that is linear in the VSC gain K_v near the origin, as the runner steps it over one period.

    With ỹ = S_x x_c + S_y y the surface law's output is u_vsc = K_v ỹ, K_v = -(FCB)⁻¹ (G_l + (ρ(0)/δ) F)
    (eq. 4.76 inside the boundary layer), and

    .. code-block:: text

        u_k     = E_x x_c + E_y y + E_v u_vsc
        x_c,k+1 = A_c x_c + B_y y + B_v u_vsc

    Attributes
    ----------
    S_x, S_y, E_x, E_y, E_v, A_c, B_y, B_v : ndarray
    """

    S_x: np.ndarray
    S_y: np.ndarray
    E_x: np.ndarray
    E_y: np.ndarray
    E_v: np.ndarray
    A_c: np.ndarray
    B_y: np.ndarray
    B_v: np.ndarray

    @classmethod
    def static(cls, m: int, p: int) -> SurfaceLawTemplate:
        """u = u_vsc, ỹ = y: the static law of eq. 4.76."""
        z = np.zeros
        return cls(S_x=z((p, 0)), S_y=np.eye(p), E_x=z((m, 0)), E_y=z((m, p)), E_v=np.eye(m), A_c=z((0, 0)),
                   B_y=z((0, p)), B_v=z((0, m)))

    @classmethod
    def compensator(cls, H: np.ndarray, D: np.ndarray, m: int, T: float) -> SurfaceLawTemplate:
        """ỹ = [x_c; y] and x_c advanced by one Heun step of ẋ_c = H x_c + D y with y held (eq. 5.2, 5.20):
        x_c,k+1 = (I + TH + (TH)²/2) x_c + T (I + TH/2) D y."""
        q, p = D.shape
        TH = T * H
        return cls(S_x=np.vstack([np.eye(q), np.zeros((p, q))]), S_y=np.vstack([np.zeros((q, p)), np.eye(p)]),
                   E_x=np.zeros((m, q)), E_y=np.zeros((m, p)), E_v=np.eye(m),
                   A_c=np.eye(q) + TH + 0.5 * TH @ TH, B_y=T * (np.eye(q) + 0.5 * TH) @ D, B_v=np.zeros((q, m)))

    @classmethod
    def model_following(cls, w2: np.ndarray, g: np.ndarray, a: np.ndarray, M: np.ndarray,
                        T: float) -> SurfaceLawTemplate:
        """ỹ = W2 e_y, u_e = M u_vsc, u = g (a e_w + u_e), e_w,k+1 = e_w + T u_e (the W1 error integrators of
        :class:`~flightsmc.smc.model_following.ModelFollowingLaw`, exact for u_e held)."""
        m, p = M.shape[0], w2.size
        return cls(S_x=np.zeros((p, m)), S_y=np.diag(w2), E_x=np.diag(g * a), E_y=np.zeros((m, p)),
                   E_v=np.diag(g) @ M, A_c=np.eye(m), B_y=np.zeros((m, p)), B_v=T * M)

    def realise(self, K_v: np.ndarray) -> LinearisedLaw:
        """The linearised law for a VSC gain K_v (u_vsc = K_v ỹ)."""
        return LinearisedLaw(A_c=self.A_c + self.B_v @ K_v @ self.S_x, B_c=self.B_y + self.B_v @ K_v @ self.S_y,
                             C_c=self.E_x + self.E_v @ K_v @ self.S_x, D_c=self.E_y + self.E_v @ K_v @ self.S_y)


@dataclass(frozen=True)
class SurfaceSampling:
    """What a design search needs to hold the sampled loop of its eq. 4.76 law to a requirement.

    Attributes
    ----------
    Phi, Gamma, C : ndarray
        The plant the law flies on, held over T (:func:`zoh`).
    template : SurfaceLawTemplate
    requirement : SampledRequirement
    boundary_gain : float, optional
        ρ(0)/δ of the law that will fly, when the design fixes it otherwise than by its own δ (model
        following's ``boundary_gain``); ``None``: from the surface design's K_a, K_g and δ.
    shift : float
        σ of a search run on A - σI (model following): the continuous poles it sees are σ left of the true ones.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    template: SurfaceLawTemplate
    requirement: SampledRequirement
    boundary_gain: float | None = None
    shift: float = 0.0

    @classmethod
    def on(cls, A: np.ndarray, B: np.ndarray, C: np.ndarray, template: SurfaceLawTemplate,
           requirement: SampledRequirement, boundary_gain: float | None = None,
           shift: float = 0.0) -> SurfaceSampling:
        """For the plant (A, B, C) held at the requirement's rate."""
        Phi, Gamma = zoh(A, B, requirement.period)
        return cls(Phi=Phi, Gamma=Gamma, C=np.asarray(C, dtype=float), template=template, requirement=requirement,
                   boundary_gain=boundary_gain, shift=float(shift))

    def for_surface(self, F: np.ndarray, FCB: np.ndarray, gains: Mapping[str, float], *, FC_norm: float,
                    k: float) -> SurfaceCheck:
        """The check of candidate G_l for the surface F (on ỹ): ρ(0)/δ = K_a ‖FC‖ / ((1 - k K_g) δ) (eq. 4.80)."""
        if self.boundary_gain is not None:
            c = float(self.boundary_gain)
        else:
            c = float(gains.get("K_a", 0.0)) * FC_norm / ((1.0 - k * float(gains.get("K_g", 0.0)))
                                                           * float(gains["delta"]))
        return SurfaceCheck(sampling=self, F=np.asarray(F, dtype=float), FCB_inv=np.linalg.inv(FCB), c=c)


@dataclass(frozen=True)
class SurfaceCheck:
    """Spectral radius of the sampled loop for a candidate G_l of one surface (:meth:`SurfaceSampling.for_surface`)."""

    sampling: SurfaceSampling
    F: np.ndarray
    FCB_inv: np.ndarray
    c: float

    @property
    def requirement(self) -> SampledRequirement:
        return self.sampling.requirement

    def loop(self, G_l: np.ndarray) -> SampledLoop:
        s = self.sampling
        law = s.template.realise(-self.FCB_inv @ (G_l + self.c * self.F))
        return SampledLoop(hz=s.requirement.hz, Phi=s.Phi, Gamma=s.Gamma, C=s.C, law=law)

    def radius(self, G_l: np.ndarray) -> float:
        """ρ of the sampled loop with this G_l."""
        return self.loop(G_l).spectral_radius()

    def bound(self, continuous_poles: np.ndarray) -> float:
        """The largest ρ a search accepts for a candidate whose continuous closed loop (as the search sees it)
        has these poles: the requirement's, and at most exp(-SEARCH_KEEP σ_c T) when that loop decays at
        σ_c = -max Re λ - shift > 0."""
        req = self.requirement
        sigma_c = -float(np.max(np.real(continuous_poles))) - self.sampling.shift if np.size(continuous_poles) else 0.0
        return min(req.bound, math.exp(-SEARCH_KEEP * sigma_c * req.period)) if sigma_c > 0 else req.bound
