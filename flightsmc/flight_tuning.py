"""Tuning a design's free parameters for flight: turbulence response, actuator use, margins, the sampled loop.

The thesis's designs leave freedom (the uncertainty distribution K, the sliding gain K_s, A22s, the
injection gain of the observer scheme; the reaching gains of the static one). A design that meets
every equation can still chase gusts into its actuators' rate limits or sit on a knife edge of its
injection gain. :class:`FlightObjective` scores a linear(ised) sampled loop the way a flight-control
engineer would judge it, Bryson-style:

    J = Σ_outputs (σ_y / ȳ)² + Σ_inputs [a² + b² + 100 (max(a - 1, 0)² + max(b - 1, 0)²)] + penalties,
    a = k σ_u / h, b = 2 σ_u̇ / ṙ

with σ the RMS in the design turbulence (:mod:`flightsmc.gusts`, light by default) plus the sensors' white
noise when the objective states it (``sensor_noise``), ȳ the acceptable
RMS of each output, h the input's headroom from trim to its nearer limit, k = ``limit_sigmas`` (3 by
default) and ṙ its rate limit (so a kσ excursion stays inside the position limits and a 2σ rate inside
the rate limit), and penalties
when the simultaneous disk phase margin at the plant input falls below the target, when the
controller's own dynamics are unstable, or when the sampled loop is not stable with the required
decay. Everything is evaluated on the loop at the controller rate (plant by ZOH), so a fast design
is judged as it will fly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from .errors import DesignError
from .gusts import DiscreteLoop, GustModel, flight_condition, gust_inputs, gust_model_for
from .ideal_model import unit_scale
from .manoeuvre import (
    MANOEUVRE_POSITION_SHARE,
    MANOEUVRE_RATE_SHARE,
    Manoeuvre,
    checked_manoeuvre,
    default_manoeuvres,
    manoeuvre_for,
)
from .search import INFEASIBLE
from .triple import DesignTriple

__all__ = ["FlightObjective", "FlightTuningOptions", "speed_penalty",
           "TuningProblem", "TURBULENCE_LEVELS", "INFEASIBLE", "disk_margin_fast", "staged_search",
           "has_flight_condition", "input_limits_known", "input_headroom", "tuning_problems", "check_tuning_extras",
           "plant_labels",
           "tuning_decay_rate", "default_sensor_noise", "DEFAULT_NOISE_FRACTION"]


#: Weight of a kσ input excursion beyond its headroom, or a 2σ rate beyond its limit (a steep wall on
#: top of the quadratic cost of actuator use).
LIMIT_WEIGHT = 100.0
#: The share of each manoeuvre bound a tuning aims for (:meth:`TuningProblem.manoeuvre_cost`): the loop it scores
#: is the law inside its boundary layer, and the switching term the flown law adds there takes some of the rest.
MANOEUVRE_MARGIN = 0.8
#: The manoeuvre cost above which a tuning's optimum is repaired (:func:`staged_search`): some input's soft share past
#: its allowed share (soft counts are at least the hard ones, so every optimum the table would fault is repaired).
MANOEUVRE_TRIGGER = LIMIT_WEIGHT * (1.0 / MANOEUVRE_MARGIN - 1.0) ** 2
#: Weight of a tuning's speed bound overrun (:func:`speed_penalty`).
SPEED_WEIGHT = 1e4


def speed_penalty(speed: float, bound: float) -> float:
    """SPEED_WEIGHT (e + 100 e²), e = speed/bound - 0.999 > 0: a steep wall at a tuning's bound on its fastest pole
    (a compensator integrated by Heun steps must stay slow against the controller rate), a thousandth inside it so
    that the optimum is inside, and a wall the cost is continuous across, so that a search from a first design
    past it walks back inside by comparisons a rounding does not flip (an infinite wall ties every point beyond
    it)."""
    e = max(0.0, float(speed) / float(bound) - 0.999)
    return SPEED_WEIGHT * e * (1.0 + 100.0 * e)

#: Turbulence levels a design can be tuned for: (MIL-F-8785C severity index, wind at 20 ft [ft/s]),
#: the presets of :mod:`flightsmc.flight.closed_loop`.
TURBULENCE_LEVELS = {"light": (3, 15.0), "moderate": (4, 30.0), "severe": (6, 45.0)}


@dataclass(frozen=True)
class FlightObjective:
    """What a design is tuned for.

    Attributes
    ----------
    turbulence : {"light", "moderate", "severe"}
        The design turbulence (:data:`TURBULENCE_LEVELS`).
    output_scale : mapping of output name to float, optional
        Acceptable RMS of each output in that turbulence, in its unit (default: a quarter of the
        typical command of its unit, :func:`~flightsmc.ideal_model.unit_scale`: 0.0125 rad or rad/s,
        2.5 ft/s).
    phase_margin_deg : float
        Target simultaneous disk phase margin at the plant input (MIL-F-9490D asks 45°; the
        corresponding disk gain margin is 7.7 dB).
    decay_rate : float
        Least decay rate [1/s] of the sampled loop: spectral radius ≤ exp(-decay_rate T).
    effectiveness : tuple of float
        Input effectiveness factors (the applied input scaled, unknown to the law) at which the loop is
        scored, the costs added: the nominal plant and a degraded one, so that the tuned design keeps
        its performance when its actuators lose authority — the matched uncertainty a sliding-mode
        design is for — rather than being tuned to the nominal plant alone. Each must keep the loop stable.
    complementary : mapping of output name to float, optional
        Air-data outputs the law reads through a complementary filter with this crossover [rad/s]
        (:class:`~flightsmc.flight.closed_loop.FlightConfig` ``complementary``): the gust in them
        reaches the law only below the crossover. They are still scored as measured (air data).
    sensor_noise : mapping of output name to float, optional
        RMS of the white noise on each measured plant output at the controller rate, in its unit (as
        the campaigns' ``sensor_noise``). It reaches the inputs through the law, so a law with a large
        direct gain on an output is charged the actuator position and rate it would spend on noise;
        without it a feedthrough gain costs nothing at high frequency and a converged search drives it
        up (F-16 ``longitudinal_att``: 86 elevator per rad of theta error, the elevator rate-limited
        into a departure with the campaign's noise). The outputs are scored without the noise.
        The integrators of integral action are taken to integrate the noise-free output (they
        low-pass it).
    limit_sigmas : float
        k of the module notes: the tuning keeps k times each input's predicted RMS inside its headroom.
        3 by default; a larger k is a margin for a flight that uses more of an input than the linear
        model predicts (the c172x's throttle 4 kt below its full-power level speed: 1.3 times the
        prediction, measured in flight; its scenario asks 4).
    """

    turbulence: str = "light"
    output_scale: Mapping[str, float] | None = None
    phase_margin_deg: float = 45.0
    decay_rate: float = 0.01
    effectiveness: tuple[float, ...] = (1.0, 0.6)
    complementary: Mapping[str, float] | None = None
    sensor_noise: Mapping[str, float] | None = None
    limit_sigmas: float = 3.0

    def __post_init__(self) -> None:
        if self.turbulence not in TURBULENCE_LEVELS:
            raise DesignError(f"turbulence must be one of {sorted(TURBULENCE_LEVELS)}, got {self.turbulence!r}")
        if not (0 < self.phase_margin_deg < 90):
            raise DesignError(f"phase_margin_deg must be in (0, 90), got {self.phase_margin_deg!r}")
        if not self.effectiveness or not all(math.isfinite(g) and g > 0 for g in self.effectiveness):
            raise DesignError(f"effectiveness must be finite factors > 0, got {self.effectiveness!r}")
        check_limit_sigmas(self.limit_sigmas)
        for name, sd in (self.sensor_noise or {}).items():
            if not (isinstance(sd, (int, float)) and math.isfinite(sd) and sd >= 0):
                raise DesignError(f"sensor_noise of {name!r} must be a finite RMS >= 0, got {sd!r}")
        for name, rms in (self.output_scale or {}).items():
            if not (isinstance(rms, (int, float)) and math.isfinite(rms) and rms > 0):
                raise DesignError(f"output_scale of {name!r} must be a finite acceptable RMS > 0, got {rms!r} "
                                  "(an output that may wander freely is left out)")


def disk_margin_fast(G: np.ndarray) -> tuple[float, float]:
    """Balanced (skew 0) disk margin α of a loop sampled at frequencies, G (k, m, m) = -K P at each.

    α = 1 / max_ω σ̄(S - I/2), S = (I + G)⁻¹ (unstructured: a lower bound of the simultaneous
    margin python-control's ``disk_margins`` computes with μ); returns (α, phase margin [deg] = 2 atan(α/2)).
    """
    alpha, pm = disk_margin_stack(G[None])
    return float(alpha[0]), float(pm[0])


@np.errstate(over="ignore", invalid="ignore")  # a diverging series is reported as None
def discrete_lyapunov_stack(A: np.ndarray, Q: np.ndarray, *, max_doublings: int = 64) -> np.ndarray | None:
    """P = Σ_k A^k Q (A^k)ᵀ, the solution of P = A P Aᵀ + Q, for a stack (k, N, N) of stable A.

    By doubling (Smith's iteration): P ← P + A P Aᵀ, A ← A², each step summing twice as many terms, until
    A's powers have decayed (max |A^{2^j}| < 1e-12); batched over the stack with no factorisation, so that a
    search scores all its effectiveness factors in one pass. None when the powers have not decayed after
    ``max_doublings`` steps (spectral radius within about 1e-17 of 1) or turned non-finite.
    """
    P, Ak = Q.copy(), A.copy()
    for _ in range(max_doublings):
        P = P + Ak @ P @ np.swapaxes(Ak, 1, 2)
        Ak = Ak @ Ak
        size = float(np.max(np.abs(Ak)))
        if not math.isfinite(size):
            return None
        if size < 1e-12:
            return 0.5 * (P + np.swapaxes(P, 1, 2))
    return None


def largest_singular_value(M: np.ndarray) -> np.ndarray:
    """σ̄ of each of a stack (..., m, m) of complex matrices.

    For m ≤ 2 in closed form: with MᴴM = [[a, b], [b̄, c]], σ̄² = (a + c)/2 + √(((a - c)/2)² + |b|²), its larger
    eigenvalue, written without differences of squares so that it is exact to rounding even where the two
    singular values meet. A search scoring thousands of two-input loops needs it far more often than an SVD
    (one LAPACK call per matrix) can afford; an SVD for larger m.
    """
    m = M.shape[-1]
    if m == 1:
        return np.abs(M[..., 0, 0])
    if m == 2:
        c0, c1 = M[..., :, 0], M[..., :, 1]
        a = np.sum(np.abs(c0) ** 2, axis=-1)
        c = np.sum(np.abs(c1) ** 2, axis=-1)
        b = np.abs(np.sum(np.conj(c0) * c1, axis=-1))
        return np.sqrt(0.5 * (a + c) + np.hypot(0.5 * (a - c), b))
    return np.linalg.svd(M, compute_uv=False)[..., 0]


def disk_margin_stack(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(α, phase margin [deg]) of :func:`disk_margin_fast` for each of a stack of loops, G (L, k, m, m)."""
    m = G.shape[-1]
    S = np.linalg.inv(np.eye(m) + G)
    alpha = 1.0 / np.max(largest_singular_value(S - 0.5 * np.eye(m)), axis=1)
    return alpha, np.degrees(2.0 * np.arctan(alpha / 2.0))


@dataclass
class TuningProblem:
    """The fixed part of a tuning: the plant discretised with its turbulence at one controller rate.

    Attributes
    ----------
    triple : DesignTriple
    hz : float
    objective : FlightObjective
    manoeuvre : Manoeuvre, optional
        The doublets the loop must fly inside its inputs' limits (:meth:`manoeuvre_cost`).
    """

    triple: DesignTriple
    hz: float
    objective: FlightObjective = field(default_factory=FlightObjective)
    manoeuvre: Manoeuvre | None = None

    def __post_init__(self) -> None:
        t = self.triple
        self.T = 1.0 / self.hz
        severity, wind = TURBULENCE_LEVELS[self.objective.turbulence]
        self.gust: GustModel = gust_model_for(t, severity=severity, windspeed_20ft_fps=wind)
        op = t.operating_point
        if not input_limits_known(t):
            raise DesignError("flight tuning needs each input's limits and rate limit in operating_point "
                              "(input_limits, input_rate_limits): linearise from a catalogue aircraft")
        self.headroom, self.rate = input_headroom(t)
        scale = dict(self.objective.output_scale or {})
        unknown_scale = sorted(set(scale) - set(t.outputs))
        if unknown_scale:
            raise DesignError(f"output_scale: {unknown_scale} are not outputs of the triple; its outputs are "
                              f"{list(t.outputs)}")
        plant_outputs = set(op.get("outputs", t.outputs))  # others (integrals) are scored only when given
        self.y_scale = np.array([float(scale[n]) if n in scale else
                                 0.25 * unit_scale(t.units.get(n, "")) if n in plant_outputs else math.inf
                                 for n in t.outputs])
        noise = dict(self.objective.sensor_noise or {})
        unknown_noise = sorted(set(noise) - plant_outputs)
        if unknown_noise:
            raise DesignError(f"sensor_noise: {unknown_noise} are not measured outputs of the plant "
                              f"({sorted(plant_outputs)})")
        self.noise_sd = np.array([float(noise.get(o, 0.0)) for o in t.outputs])
        n, m = t.n, t.m
        gi = gust_inputs(t, self.gust.airspeed_fps)
        # Disturbance states: the gust filter, then one low-pass state per complementary-filtered output
        # (the law reads C x + d with ḋ = ω_c (E_y g - d): the gust in its air data below ω_c only).
        cf = dict(self.objective.complementary or {})
        unknown = sorted(set(cf) - set(t.outputs))
        if unknown:
            raise DesignError(f"complementary: {unknown} are not outputs of the triple ({list(t.outputs)})")
        rows = [t.outputs.index(o) for o in cf]
        if any(not np.any(gi.E_y[i]) for i in rows):
            raise DesignError(f"complementary: {sorted(cf)} must be air-data outputs (their gust is what it filters)")
        ng0, nd = self.gust.A_g.shape[0], len(rows)
        ng = ng0 + nd
        A_d = np.zeros((ng, ng))
        A_d[:ng0, :ng0] = self.gust.A_g
        Ey_g = gi.E_y @ self.gust.C_g
        Cy_law_d = np.zeros((t.p, ng))
        Cy_law_d[:, :ng0] = Ey_g
        for j, (i, o) in enumerate(zip(rows, cf, strict=True)):
            w = float(cf[o])
            if not (math.isfinite(w) and w > 0):
                raise DesignError(f"complementary: crossover of {o!r} must be > 0 rad/s, got {cf[o]!r}")
            A_d[ng0 + j, :ng0] = w * Ey_g[i]
            A_d[ng0 + j, ng0 + j] = -w
            Cy_law_d[i, :ng0] = 0.0
            Cy_law_d[i, ng0 + j] = 1.0
        F = np.block([[t.A, np.hstack([gi.E_x @ self.gust.C_g, np.zeros((n, nd))])], [np.zeros((ng, n)), A_d]])
        Wn = np.vstack([np.zeros((n, self.gust.B_g.shape[1])), self.gust.B_g,
                        np.zeros((nd, self.gust.B_g.shape[1]))])
        nf = n + ng
        M = np.block([[-F, Wn @ Wn.T], [np.zeros((nf, nf)), F.T]]) * self.T
        E = sla.expm(M)
        self.Phi_f = E[nf:, nf:].T
        self.Q_f = self.Phi_f @ E[:nf, nf:]
        Mz = np.zeros((nf + m, nf + m))
        Mz[:nf, :nf], Mz[:nf, nf:] = F, np.vstack([t.B, np.zeros((ng, m))])
        self.Gam_f = sla.expm(Mz * self.T)[:nf, nf:]
        self.Cy_f = np.hstack([t.C, Ey_g, np.zeros((t.p, nd))])  # the outputs as scored (air data with gusts)
        self.Cy_law = np.hstack([t.C, Cy_law_d])  # what the law reads
        self.Phi, self.Gam = self.Phi_f[:n, :n], self.Gam_f[:n]
        nyq = math.pi * self.hz
        self.omega = np.logspace(-2.0, math.log10(0.98 * nyq), 60)
        self.z = np.exp(1j * self.omega * self.T)
        #: The plant's frequency response C (zI - Φ)⁻¹ Γ on :attr:`z`, (k, p, m).
        self.P_z = t.C @ np.linalg.solve(self.z[:, None, None] * np.eye(n) - self.Phi,
                                         np.broadcast_to(self.Gam, (len(self.z), *self.Gam.shape)))

    # ---- measures -----------------------------------------------------------------------------

    def closed_loop(self, loop: DiscreteLoop, effectiveness: float = 1.0) -> np.ndarray:
        """The sampled closed loop of [x; x_c] (plant alone, no turbulence states), every input's
        effectiveness scaled by ``effectiveness`` (unknown to the law)."""
        C, Gam = self.triple.C, self.Gam * effectiveness
        return np.block([[self.Phi + Gam @ loop.D_u @ C, Gam @ loop.C_u],
                         [loop.H_y @ C, loop.H_x]])

    def spectral_radius(self, loop: DiscreteLoop, effectiveness: float = 1.0) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(loop, effectiveness)))))

    def required_radius(self) -> float:
        """The largest spectral radius allowed: exp(-decay_rate T)."""
        return math.exp(-self.objective.decay_rate * self.T)

    def _closed_loops(self, loops: Sequence[DiscreteLoop], factors: Sequence[float]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A_cl, Q_cl, N_v): the sampled loop of [x; x_g; x_c] of each of the L ``loops`` (one law's controller
        size) with every input's effectiveness scaled by each of the k ``factors``, the covariance of its noise per
        step (turbulence and sensor noise), each (L, k, N, N), and the sensor noise's input matrix (L, k, N, p)."""
        g = np.asarray(factors, dtype=float)[None, :, None, None]
        Cl, nf, nc = self.Cy_law, self.Phi_f.shape[0], loops[0].H_x.shape[0]
        H_x = np.stack([lp.H_x for lp in loops])
        H_y = np.stack([lp.H_y for lp in loops])
        GD = self.Gam_f @ np.stack([lp.D_u for lp in loops])
        GC = self.Gam_f @ np.stack([lp.C_u for lp in loops])
        L, N = len(loops), nf + nc
        base = np.zeros((L, N, N))
        base[:, :nf, :nf] = self.Phi_f
        base[:, nf:, :nf] = H_y @ Cl
        base[:, nf:, nf:] = H_x
        push = np.zeros((L, N, N))
        push[:, :nf, :nf] = GD @ Cl
        push[:, :nf, nf:] = GC
        A_cl = base[:, None] + g * push[:, None]
        # Sensor noise v enters u through D_u and the next state through Γ D_u (scaled with Γ) and H_y.
        Nv = np.concatenate([g[..., :1] * (GD * self.noise_sd)[:, None],
                             np.broadcast_to((H_y * self.noise_sd)[:, None], (L, len(factors), nc, self.triple.p))],
                            axis=2)
        Q = Nv @ np.swapaxes(Nv, -1, -2)
        Q[:, :, :nf, :nf] += self.Q_f
        return A_cl, Q, Nv

    def _plant_rows(self, nc: int) -> np.ndarray:
        """Indices of [x; x_c] in [x; x_g; x_c]: the loop without the (stable, unforced by it) turbulence states."""
        n, nf = self.triple.n, self.Phi_f.shape[0]
        return np.r_[0:n, nf:nf + nc]

    def _rms(self, loops: Sequence[DiscreteLoop], A_cl: np.ndarray, Q: np.ndarray, Nv: np.ndarray,
             P: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(σ_y, σ_u, σ_u̇, P), each with leading axes (L, k) over ``loops`` and effectiveness factors, of the stable
        loops of :meth:`_closed_loops` (``P`` their state covariance when already solved); None when a Lyapunov
        series does not converge (a loop on the edge of stability)."""
        L, k, N = A_cl.shape[0], A_cl.shape[1], A_cl.shape[2]
        if P is None:
            P = discrete_lyapunov_stack(A_cl.reshape(L * k, N, N), Q.reshape(L * k, N, N))
            if P is None:
                return None
        P = P.reshape(L, k, N, N)
        Cl = self.Cy_law
        D_u = np.stack([lp.D_u for lp in loops])
        U = np.concatenate([D_u @ Cl, np.stack([lp.C_u for lp in loops])], axis=2)[:, None]  # (L, 1, m, N)
        U = np.broadcast_to(U, (L, k, *U.shape[2:]))
        Y = np.hstack([self.Cy_f, np.zeros((self.Cy_f.shape[0], N - Cl.shape[1]))])
        dU = U @ (A_cl - np.eye(N))
        Du_v = (D_u * self.noise_sd)[:, None]  # (L, 1, m, p)
        cross = -np.sum((U @ Nv) * Du_v, axis=3)  # v_k is in x_{k+1} and, with a minus, in Δu_k
        dv2 = np.sum(Du_v**2, axis=3)
        quad = lambda M, X: np.einsum("...ij,...jl,...il->...i", M, X, M)  # noqa: E731
        sy = np.sqrt(np.maximum(np.einsum("ij,...jl,il->...i", Y, P, Y), 0.0))
        su = np.sqrt(np.maximum(quad(U, P) + dv2, 0.0))
        sdu = np.sqrt(np.maximum(quad(dU, P) + quad(U, Q) + 2 * dv2 + 2 * cross, 0.0)) / self.T
        return sy, su, sdu, P

    def turbulence_rms(self, loop: DiscreteLoop, effectiveness: float = 1.0
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(σ_y, σ_u, σ_u̇ of the commanded inputs, covariance of [x; x_g; x_c]) in the design turbulence
        and sensor noise (as :func:`~flightsmc.gusts.closed_loop_rms`: the noise v_k enters u_k through
        D_u and the next state through Γ D_u and H_y), or None if unstable."""
        if self.spectral_radius(loop, effectiveness) >= 1.0:
            return None
        r = self._rms([loop], *self._closed_loops([loop], (effectiveness,)))
        return None if r is None else (r[0][0, 0], r[1][0, 0], r[2][0, 0], r[3][0, 0])

    def signal_rms(self, loop: DiscreteLoop, M_y: np.ndarray, M_c: np.ndarray) -> float:
        """RMS norm of the vector M_y y + M_c x_c (y the law's measured input) in the design turbulence."""
        r = self.turbulence_rms(loop)
        if r is None:
            raise DesignError("the sampled loop is not stable: no turbulence response")
        P = r[3]
        M = np.hstack([M_y @ self.Cy_law, M_c])
        return float(math.sqrt(max(float(np.trace(M @ P @ M.T)) + float(np.sum((M_y * self.noise_sd) ** 2)), 0.0)))

    def boundary_layer(self, loop: DiscreteLoop, M_y: np.ndarray, M_c: np.ndarray, sigmas: float
                       ) -> tuple[float, float]:
        """(δ, RMS of ‖s‖): the boundary layer of eq. 2.33 at ``sigmas`` (a design's ``boundary_sigmas``) times
        the predicted RMS of the switching function s = M_y y + M_c x_c in the design turbulence (δ at least
        1e-9), the rule every tuned design uses: turbulence then stays in the layer, where the tuned loop is
        the one that flies."""
        s_rms = self.signal_rms(loop, M_y, M_c)
        return max(sigmas * s_rms, 1e-9), s_rms

    def loop_frequency_response(self, loop: DiscreteLoop) -> np.ndarray:
        """G(e^{jωT}) = -K P at the plant input, (k, m, m), on :attr:`omega`."""
        return self._loop_frequency_responses([loop])[0]

    def controller_responses(self, loops: Sequence[DiscreteLoop]) -> np.ndarray:
        """K(e^{jωT}) = C_u (zI - H_x)⁻¹ H_y + D_u of each of ``loops`` (one controller size) on :attr:`z`,
        (L, k, m, p): the same for every plant of a plant set at this rate (:func:`plant_set_cost`)."""
        nc, k = loops[0].H_x.shape[0], len(self.z)
        D_u = np.stack([lp.D_u for lp in loops])[:, None]
        if not nc:
            return np.broadcast_to(D_u, (len(loops), k, *D_u.shape[2:]))
        zI = self.z[None, :, None, None] * np.eye(nc)
        H_y = np.stack([lp.H_y for lp in loops])[:, None]
        X = np.linalg.solve(zI - np.stack([lp.H_x for lp in loops])[:, None],
                            np.broadcast_to(H_y, (len(loops), k, *H_y.shape[2:])))
        return np.stack([lp.C_u for lp in loops])[:, None] @ X + D_u

    def _loop_frequency_responses(self, loops: Sequence[DiscreteLoop], K_z: np.ndarray | None = None) -> np.ndarray:
        """G(e^{jωT}) = -K P of each of ``loops`` (one controller size), (L, k, m, m); ``K_z`` their
        :meth:`controller_responses` when already computed."""
        return -(self.controller_responses(loops) if K_z is None else K_z) @ self.P_z

    def stable_loops(self, loops: Sequence[DiscreteLoop], factors: Sequence[float] | None = None
                     ) -> float | tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The first step of :meth:`cost`: :meth:`_closed_loops` of ``loops`` at the effectiveness ``factors``
        (the objective's by default) when every one decays as required (the nominal at the decay rate, a degraded
        plant at all), else the search's penalty, INFEASIBLE (1 + the worst excess of spectral radius)."""
        factors = tuple(self.objective.effectiveness if factors is None else factors)
        bound = np.array([self.required_radius() if g == 1.0 else 1.0 for g in factors])
        A_cl, Q, Nv = self._closed_loops(loops, factors)
        rows = self._plant_rows(loops[0].H_x.shape[0])
        rho = np.max(np.abs(np.linalg.eigvals(A_cl[:, :, rows[:, None], rows[None, :]])), axis=2)
        for rho_l in rho:  # the first loop that fails decides, as a search's penalty must be well defined
            if np.any(rho_l >= bound):
                i = int(np.argmax(rho_l - bound))
                return INFEASIBLE * (1.0 + float(rho_l[i] - bound[i]))
        return A_cl, Q, Nv

    def cost(self, loops: Sequence[DiscreteLoop], *, controller_unstable: float = 0.0,
             factors: Sequence[float] | None = None, K_z: np.ndarray | None = None,
             stable: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None, P: np.ndarray | None = None,
             margin_wall: bool = False) -> float:
        """J of the module notes, worst over ``loops`` (the same law at several injection levels of its
        boundary layer: the design must be good over the whole sector, not at one gain), summed over the
        effectiveness ``factors`` (the objective's by default). ``K_z`` (:meth:`controller_responses`),
        ``stable`` (:meth:`stable_loops`) and ``P`` (their covariance) when already computed. ``margin_wall``
        puts a steep wall (:func:`speed_penalty`) at the target phase margin in place of its gentle penalty: where
        a steep term (the manoeuvre's) would otherwise buy its way past the margin."""
        if stable is None:
            first = self.stable_loops(loops, factors)
            if isinstance(first, float):
                return first
            stable = first
        r = self._rms(loops, *stable, P)
        if r is None:
            return INFEASIBLE
        sy, su, sdu, _ = r
        pos, rate = self.objective.limit_sigmas * su / self.headroom, 2 * sdu / self.rate
        over = (np.sum(np.maximum(pos - 1.0, 0.0) ** 2, axis=(1, 2))
                + np.sum(np.maximum(rate - 1.0, 0.0) ** 2, axis=(1, 2)))
        J = (np.sum((sy / self.y_scale) ** 2, axis=(1, 2)) + np.sum(pos**2, axis=(1, 2))
             + np.sum(rate**2, axis=(1, 2)) + LIMIT_WEIGHT * over)
        _, pm = disk_margin_stack(self._loop_frequency_responses(loops, K_z))
        target = self.objective.phase_margin_deg
        J = J + 0.05 * np.maximum(0.0, target - pm) ** 2 / target
        wall = speed_penalty(target, max(float(np.min(pm)), 1e-3)) if margin_wall else 0.0
        return float(np.max(J)) + 10.0 * max(0.0, controller_unstable) + wall

    def manoeuvre_cost(self, loops: Sequence[DiscreteLoop]) -> float:
        """LIMIT_WEIGHT Σ max(σ / σ̄ - 1, 0)² over the doublets of :attr:`manoeuvre` and the inputs: σ each input's
        soft position- and rate-limited share of the steps (:meth:`~flightsmc.manoeuvre.Manoeuvre.shares`) flown by
        the first of ``loops`` on the nominal plant, σ̄ :data:`MANOEUVRE_MARGIN` of the allowed share
        (:data:`~flightsmc.manoeuvre.MANOEUVRE_POSITION_SHARE`, :data:`~flightsmc.manoeuvre.MANOEUVRE_RATE_SHARE`);
        the doublets beyond the inputs are not flown, and without doublets it is 0. Zero where the manoeuvre flies
        inside its limits, so it changes no tuning that already does."""
        if self.manoeuvre is None:
            return 0.0
        lp, m = loops[0], self.manoeuvre
        shares = m.shares(self.Phi, self.Gam, self.triple.C, [(lp.H_x, lp.H_y, lp.C_u, lp.D_u)], soft=True,
                          only=m.flyable)
        bound = MANOEUVRE_MARGIN * np.array([MANOEUVRE_POSITION_SHARE, MANOEUVRE_RATE_SHARE])
        return float(LIMIT_WEIGHT * np.sum(np.maximum(shares / bound - 1.0, 0.0) ** 2))

    def report(self, loop: DiscreteLoop) -> dict[str, Any]:
        """The predicted turbulence response and margins of one loop (for ``info``)."""
        r = self.turbulence_rms(loop)
        alpha, pm = disk_margin_fast(self.loop_frequency_response(loop))
        t = self.triple
        out: dict[str, Any] = {"turbulence": self.objective.turbulence, "hz": self.hz,
                               "spectral_radius": self.spectral_radius(loop),
                               "disk_margin_unstructured": {"alpha": alpha, "phase_deg": pm,
                                                            "gain_db": _gain_db(alpha)}}
        if r is not None:
            sy, su, sdu, _ = r
            out["rms"] = {"outputs": dict(zip(t.outputs, sy.tolist(), strict=True)),
                          "inputs": dict(zip(t.inputs, su.tolist(), strict=True)),
                          "input_rates": dict(zip(t.inputs, sdu.tolist(), strict=True))}
            out["scales"] = {"outputs": dict(zip(t.outputs, self.y_scale.tolist(), strict=True)),
                             "headroom": dict(zip(t.inputs, self.headroom.tolist(), strict=True)),
                             "limit_sigmas": self.objective.limit_sigmas,
                             "rate_limit": dict(zip(t.inputs, self.rate.tolist(), strict=True))}
        return out


def plant_set_cost(problems: Sequence[TuningProblem], loops: Sequence[DiscreteLoop], *,
                   controller_unstable: float = 0.0, factors: Sequence[float] | None = None,
                   manoeuvre: bool = False) -> float:
    """The cost of one law on a plant set: :meth:`TuningProblem.cost` of ``loops`` on each of ``problems``
    (the design plant first), added, and with ``manoeuvre`` the design plant's
    :meth:`~TuningProblem.manoeuvre_cost` (a stable loop's) with its margin held by a wall (``margin_wall``): the
    margins at the design point are hard requirements, the manoeuvre is not.

    The parts that do not depend on the plant are shared: the controller's frequency response is computed
    once, and the stable loops' covariances are solved in one batch (each padded with zero rows to the
    largest state, which leaves its own block exact).
    """
    K_z = problems[0].controller_responses(loops)
    stable = [p.stable_loops(loops, factors) for p in problems]
    solved = [s for s in stable if not isinstance(s, float)]
    Ps: list[np.ndarray | None] = [None] * len(stable)
    if len(solved) > 1:
        N = max(A_cl.shape[-1] for A_cl, _, _ in solved)
        pad = [(N - A_cl.shape[-1], A_cl.shape[0] * A_cl.shape[1]) for A_cl, _, _ in solved]
        A = np.concatenate([np.pad(A_cl.reshape(b, *A_cl.shape[2:]), ((0, 0), (0, d), (0, d)))
                            for (A_cl, _, _), (d, b) in zip(solved, pad, strict=True)])
        Q = np.concatenate([np.pad(Q_cl.reshape(b, *Q_cl.shape[2:]), ((0, 0), (0, d), (0, d)))
                            for (_, Q_cl, _), (d, b) in zip(solved, pad, strict=True)])
        P = discrete_lyapunov_stack(A, Q)
        if P is not None:  # else each plant is solved alone, and only one on the edge of stability is infeasible
            parts = iter(np.split(P, np.cumsum([b for _, b in pad])[:-1]))
            for i, s in enumerate(stable):
                if not isinstance(s, float):
                    n_i = s[0].shape[-1]
                    Ps[i] = next(parts)[:, :n_i, :n_i]
    total = 0.0
    for i, (p, s, P_i) in enumerate(zip(problems, stable, Ps, strict=True)):
        total += s if isinstance(s, float) else p.cost(loops, controller_unstable=controller_unstable, factors=factors,
                                                         K_z=K_z if p.hz == problems[0].hz else None, stable=s, P=P_i,
                                                         margin_wall=manoeuvre and i == 0)
    if manoeuvre and not isinstance(stable[0], float):
        total += problems[0].manoeuvre_cost(loops)
    return total


def staged_search(cost: Any, starts: Sequence[np.ndarray], evals: int, *, restarts: int = 0,
                  scale: np.ndarray | None = None, manoeuvre: bool = False) -> tuple[np.ndarray, dict[str, Any]]:
    """Minimise ``cost(x, factors)`` in two stages (:func:`~flightsmc.search.simplex_search`, Nelder–Mead comparing
    costs with a tolerance, from the best of ``starts`` snapped to a grid): on the nominal plant alone
    (``factors=(1.0,)``) with 60 % of ``evals``, then on every effectiveness factor of the objective from that
    optimum with the rest. A first design whose loop does not survive the degraded plant would otherwise leave
    the whole search in the infeasible region; when the second stage finds no feasible point the nominal optimum
    is kept and the report says so. Each of ``restarts`` runs the second stage again from the optimum so far with
    a fresh simplex (``evals // 2`` evaluations): the simplex collapses in the 19 dimensions of the F-16's
    observer tuning, and a restart opens it again.

    ``scale`` is each parameter's scale (default :func:`~flightsmc.search.search_scale` of the start): the
    simplex's first edges, its stopping size and the start's grid (:func:`~flightsmc.search.snapped`).

    With ``manoeuvre``, ``cost(x, None, True)`` adds the manoeuvre's limits (:meth:`TuningProblem.manoeuvre_cost`,
    a doublet stepped through the limits: costly); when the optimum breaks them (:data:`MANOEUVRE_TRIGGER`), a last
    stage runs on that cost from the best of the optimum and the starts, twice (``evals // 6`` evaluations each).

    Returns
    -------
    x : ndarray
    report : dict
        ``cost_initial``, ``cost_nominal``, ``cost`` (the full objective, or None), ``evaluations``,
        ``robust_to_effectiveness`` (whether the second stage found a feasible point).
    """
    from .search import SearchResult, best_start, search_scale, simplex_search, snapped

    nominal = lambda x: cost(x, (1.0,))  # noqa: E731
    fixed = None if scale is None else np.asarray(scale, float)
    scale_at = lambda x: search_scale(x) if fixed is None else fixed  # noqa: E731
    first = best_start(nominal, [snapped(x, scale_at(x)) for x in starts])
    s1 = simplex_search(nominal, first, scale_at(first.x), max(int(0.6 * evals), 50))
    full = SearchResult(s1.x, float(cost(s1.x)), 1)
    best = simplex_search(cost, full, scale_at(first.x), max(evals - int(0.6 * evals), 50))
    nfev = first.evaluations + s1.evaluations + 1 + best.evaluations
    for _ in range(restarts if best.cost < INFEASIBLE else 0):
        again = simplex_search(cost, best, scale_at(best.x), max(evals // 2, 50))
        nfev += again.evaluations
        best = again
    report: dict[str, Any] = {}
    if manoeuvre and best.cost < INFEASIBLE:
        with_limits = lambda x: cost(x, None, True)  # noqa: E731
        flown = SearchResult(best.x, float(with_limits(best.x)), 1)
        report["manoeuvre_cost_initial"] = flown.cost - best.cost
        if flown.cost - best.cost > MANOEUVRE_TRIGGER:
            # From the best of the optimum and the starts (a slower start may be nearer a loop that flies it), then
            # once more with a fresh simplex.
            repaired = best_start(with_limits, [best.x, *(snapped(x, scale_at(x)) for x in starts)])
            for _ in range(2):
                repaired = simplex_search(with_limits, repaired, scale_at(repaired.x), max(evals // 6, 50))
                nfev += repaired.evaluations
            nfev += len(starts) + 2
            best = SearchResult(repaired.x, float(cost(repaired.x)), 1)
            report["manoeuvre_cost"] = repaired.cost - best.cost
    robust = best.cost < INFEASIBLE
    return (best.x if robust else s1.x), {"cost_initial": first.cost, "cost_nominal": s1.cost,
                                          "cost": best.cost if robust else None, "evaluations": nfev,
                                          "robust_to_effectiveness": bool(robust), **report}


#: Least decay rate [1/s] of a tuned loop with integral action (e⁻¹ in 50 s). The tuning may drive the slowest mode
#: onto this bound (an airspeed channel kept slow so that gusts are not chased through the compensator's states), so
#: the bound is what the integral action delivers; a design asks for more with ``decay_rate``.
INTEGRAL_DECAY_RATE = 0.02
#: Least decay rate [1/s] without integral action: slow but stable modes are the aircraft's own.
PLAIN_DECAY_RATE = 0.01


@dataclass(frozen=True)
class FlightTuningOptions:
    """The flight-tuning options every tuned sliding-mode design takes (static, compensator, observer).

    Attributes
    ----------
    flight_tuning : bool
        Tune the design's free parameters for flight when the triple has a flight condition
        (:func:`has_flight_condition`); a thesis example keeps its region-based gains.
    turbulence : {"light", "moderate", "severe"}
        The turbulence the tuning designs for (:data:`TURBULENCE_LEVELS`).
    output_scale : mapping, optional
        Acceptable RMS of each output in that turbulence (:class:`FlightObjective`).
    tuning_evals : int
        Cost evaluations of the tuning.
    tuning_restarts : int
        Restarts of the tuning's last stage from its optimum (:func:`staged_search`).
    decay_rate : float, optional
        Least decay rate [1/s] of the tuned sampled loop (default :func:`tuning_decay_rate`).
    effectiveness : tuple of float
        The input effectiveness factors the tuning scores (:class:`FlightObjective`).
    tuning_plants : tuple of DesignTriple
        Linearisations of the same channel at other flight points that the tuning also scores.
    boundary_sigmas : float
        δ = ``boundary_sigmas`` times the predicted RMS of ‖s‖ after tuning, when the design's δ is None.
    complementary : mapping, optional
        Air-data outputs (``{"V": 0.1}``) the law reads through a complementary filter of that crossover
        [rad/s] (gusts are not chased); the design records it in ``info["complementary"]`` and the flight
        runners apply it.
    sensor_noise : mapping, optional
        RMS of the white noise on each measured output (``{"theta": 0.0005}``) the tuning charges the law for.
    limit_sigmas : float
        How many predicted RMS of each input the tuning keeps inside its headroom (:class:`FlightObjective`).
    manoeuvre : mapping, optional
        The doublet amplitude of each output (``{"phi": 0.15}``) the tuned loop must fly inside its inputs' limits
        (:meth:`TuningProblem.manoeuvre_cost`); None: :func:`~flightsmc.manoeuvre.default_manoeuvres`, ``{}``: none.
    """

    flight_tuning: bool = True
    turbulence: str = "light"
    output_scale: Any = field(default=None, compare=False)
    tuning_evals: int = 1500
    tuning_restarts: int = 0
    decay_rate: float | None = None
    effectiveness: tuple[float, ...] = (1.0, 0.6)
    tuning_plants: tuple[DesignTriple, ...] = field(default=(), compare=False)
    boundary_sigmas: float = 3.0
    complementary: Any = field(default=None, compare=False)
    sensor_noise: Any = field(default=None, compare=False)
    limit_sigmas: float = 3.0
    manoeuvre: Any = field(default=None, compare=False)


def check_limit_sigmas(k: Any) -> None:
    """Raise DesignError unless ``k`` (``limit_sigmas``) is a finite number >= 1."""
    if isinstance(k, bool) or not (isinstance(k, (int, float)) and math.isfinite(k) and k >= 1):
        raise DesignError(f"limit_sigmas must be a finite number >= 1 (how many RMS of each input the tuning keeps "
                          f"inside its headroom; 3 by default), got {k!r}")


def input_limits_known(triple: DesignTriple) -> bool:
    """Whether the triple's operating point gives every input its limits and rate limit."""
    op = triple.operating_point if isinstance(triple.operating_point, Mapping) else {}
    inputs = set(triple.inputs)
    return inputs <= set(op.get("input_limits", {})) and inputs <= set(op.get("input_rate_limits", {}))


def input_headroom(triple: DesignTriple) -> tuple[np.ndarray, np.ndarray]:
    """(h, ṙ): each input's headroom from trim to its nearer limit (at least 1e-6) and its rate limit, from a
    triple whose operating point gives them (:func:`input_limits_known`)."""
    op = triple.operating_point
    limits, rates = op["input_limits"], op["input_rate_limits"]
    u0 = dict(zip(triple.inputs, op.get("u0", [0.0] * triple.m), strict=True))
    return (np.array([max(min(u0[n] - limits[n][0], limits[n][1] - u0[n]), 1e-6) for n in triple.inputs]),
            np.array([float(rates[n]) for n in triple.inputs]))


def has_flight_condition(triple: DesignTriple) -> bool:
    """Whether ``triple`` carries what a flight tuning needs (a JSBSim linearisation's operating point: the
    :func:`~flightsmc.gusts.flight_condition` and each input's limits and rate limit). A design without it
    (a thesis example) keeps its region-based gains; any other problem with a tuning's options is an
    error, not a reason to skip the tuning."""
    return flight_condition(triple) is not None and input_limits_known(triple)


def tuning_decay_rate(triple: DesignTriple, given: float | None = None) -> float:
    """The least decay rate [1/s] a tuned loop must have: ``given`` (a design's ``decay_rate``) when set, else
    :data:`INTEGRAL_DECAY_RATE` with integral action (a constant disturbance's error decays within a run) and
    :data:`PLAIN_DECAY_RATE` otherwise."""
    from .integral import INTEGRAL_PREFIX

    if given is not None:
        return float(given)
    return INTEGRAL_DECAY_RATE if any(o.startswith(INTEGRAL_PREFIX) for o in triple.outputs) else PLAIN_DECAY_RATE


def _gain_db(alpha: float) -> float:
    return 20.0 * math.log10((1 + alpha / 2) / (1 - alpha / 2)) if alpha < 2 else math.inf


def check_tuning_extras(opts: Any) -> None:
    """Validate (and freeze) a design's ``tuning_restarts``, ``decay_rate``, ``effectiveness``, ``limit_sigmas``,
    ``boundary_sigmas``, ``manoeuvre`` and ``tuning_plants`` options."""
    if not (isinstance(opts.tuning_restarts, int) and 0 <= opts.tuning_restarts <= 20):
        raise DesignError(f"tuning_restarts must be an integer in [0, 20], got {opts.tuning_restarts!r}")
    rate = opts.decay_rate
    if rate is not None and not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise DesignError(f"decay_rate must be > 0 1/s or None, got {rate!r}")
    check_limit_sigmas(opts.limit_sigmas)
    k = getattr(opts, "boundary_sigmas", 3.0)  # the baselines have no boundary layer
    if isinstance(k, bool) or not (isinstance(k, (int, float)) and math.isfinite(k) and k > 0):
        raise DesignError(f"boundary_sigmas must be a finite number > 0 (δ is that many predicted RMS of the "
                          f"switching function), got {k!r}")
    given = getattr(opts, "manoeuvre", None)
    if given is not None:
        object.__setattr__(opts, "manoeuvre", checked_manoeuvre(given, "manoeuvre"))
    object.__setattr__(opts, "effectiveness", tuple(opts.effectiveness))
    object.__setattr__(opts, "tuning_plants", tuple(opts.tuning_plants))
    if not all(isinstance(t, DesignTriple) for t in opts.tuning_plants):
        raise DesignError("tuning_plants must be DesignTriple linearisations of the design's channel, got "
                          f"{[type(t).__name__ for t in opts.tuning_plants]}")


#: The sensor noise the compensator's flight tuning charges its law for when the design names none, as a
#: fraction of each measured output's typical command (:func:`~flightsmc.ideal_model.unit_scale`): 0.001 rad or
#: rad/s, 0.2 ft/s (the campaigns draw 0.0005-0.001 rad and 0.3 ft/s).
DEFAULT_NOISE_FRACTION = 0.02


def default_sensor_noise(triple: DesignTriple) -> dict[str, float]:
    """RMS sensor noise on each measured output (not the integrals of integral action) for a flight tuning.

    A compensator's or an observer's state gives the search directions that no turbulence response charges: the
    feedthrough gain on an output the gusts barely move. Tuned without noise, the B737 lateral compensator had 53
    aileron per rad of bank-angle error (the static design 5.5) and sat at the aileron's stops on 91 % of the
    steps after the bank doublet, and the c172x's longitudinal observer design held the throttle at a stop on
    half the steps and departed at 100 and 120 KCAS; with this noise both flew inside their limits. Only the
    compensator's tuning takes it by default; an observer design names it (``sensor_noise``, ``--sensor-noise``).
    """
    op = triple.operating_point if isinstance(triple.operating_point, Mapping) else {}
    measured = set(op.get("outputs", triple.outputs))
    return {o: DEFAULT_NOISE_FRACTION * unit_scale(triple.units.get(o, "")) for o in triple.outputs if o in measured}


def tuning_problems(triple: DesignTriple, opts: Any, *,
                    noise_default: bool = False) -> tuple[TuningProblem, list[TuningProblem]]:
    """The tuning problem of the design triple and one per ``opts.tuning_plants`` (the same channel: the same
    inputs and outputs; states may add actuator lags; each with its flight condition), at
    ``opts.controller_hz`` with the objective a tuned design's options give (``turbulence``,
    ``output_scale``, ``complementary``, ``decay_rate`` through :func:`tuning_decay_rate`, ``sensor_noise``,
    ``effectiveness``, ``limit_sigmas``). ``noise_default``: ``sensor_noise`` None stands for
    :func:`default_sensor_noise`.

    Raises
    ------
    DesignError
        If a plant's inputs or outputs are not the triple's, or it has no flight condition.
    """
    objective = FlightObjective(turbulence=opts.turbulence, output_scale=opts.output_scale,
                                complementary=getattr(opts, "complementary", None),
                                decay_rate=tuning_decay_rate(triple, opts.decay_rate),
                                sensor_noise=default_sensor_noise(triple) if noise_default and opts.sensor_noise is None
                                else opts.sensor_noise, effectiveness=opts.effectiveness,
                                limit_sigmas=float(opts.limit_sigmas))
    hz = opts.controller_hz
    others = []
    for other in opts.tuning_plants:
        for what in ("inputs", "outputs"):
            if getattr(other, what) != getattr(triple, what):
                raise DesignError(f"tuning_plants: a plant's {what} {list(getattr(other, what))} are not the design "
                                  f"triple's {list(getattr(triple, what))}; linearise the same channel at each point")
        if not has_flight_condition(other):
            raise DesignError("tuning_plants: a plant has no flight condition in its operating_point; "
                              "linearise it from a catalogue aircraft (flightsmc linearize)")
        others.append(TuningProblem(other, hz, objective))
    given = getattr(opts, "manoeuvre", None)
    flown = manoeuvre_for(triple, 1.0 / hz, default_manoeuvres(triple) if given is None else dict(given))
    if flown is not None and not flown.flyable:
        flown = None
    return TuningProblem(triple, hz, objective, manoeuvre=flown), others


def plant_labels(plants: Sequence[DesignTriple]) -> list[dict[str, Any]]:
    """Where each tuning plant was linearised and the actuator lags put on it (``operating_point``
    ``flight_point`` and ``actuator_lags_s``), for a design's ``info["flight_tuning"]["plants"]``."""
    out = []
    for t in plants:
        op = t.operating_point if isinstance(t.operating_point, Mapping) else {}
        out.append({"flight_point": op.get("flight_point"), "actuator_lags_s": dict(op.get("actuator_lags_s", {}))})
    return out
