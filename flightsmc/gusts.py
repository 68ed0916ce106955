"""Turbulence as a linear disturbance of a design triple, and the closed loop's response to it.

Designs must know the disturbance they fly in: a gain that chases every gust saturates the
actuators. This module writes JSBSim's own MIL-F-8785C turbulence (``atmosphere/turb-type`` 3,
"milspec", the MIL-STD-1797A first-order forms of Yeager 1998 as coded in JSBSim's FGWinds) as a
linear shaping filter, says how its gusts enter a triple's states and outputs, and computes the RMS
of every output error, input and input rate of a sampled closed loop under it (exact for the
linear model: discrete Lyapunov equations).

Gust model (above 2000 ft; L = 1750 ft, σ_u = σ_w from the probability-of-exceedance table of
MIL-F-8785C Fig. 7 by severity index and altitude; V the airspeed, b the wingspan)::

    u_g:  first order, time constant τ_u = L/V,         RMS σ_u
    v_g:  first order, time constant τ_u/2,             RMS σ_u
    w_g:  first order, time constant τ_w/2 = L/(2V),    RMS σ_w
    p_g:  first order, τ_p = √(L b)/(2.6 V),            RMS 1.9 σ_w/√(L b)
    q_g = -(π/4b) τ_q s/(τ_q s + 1) w_g,  τ_q = 4b/(πV)
    r_g = -(π/3b) τ_r s/(τ_r s + 1) v_g,  τ_r = 3b/(πV)

(the minus signs are measured: JSBSim's ``atmosphere/q-turb-rad_sec`` is negatively correlated with
the time derivative of ``atmosphere/turb-down-fps``, and ``r-turb`` with that of ``turb-east-fps``,
while the aerodynamics use v - turb-east and r - r-turb; with them the linear model's open-loop
lateral RMS matches JSBSim's, β to 1 %, without them β is twice too large)
(below 1000 ft the low-altitude forms with σ_w = 0.1 W₂₀ apply, and JSBSim interpolates between
1000 and 2000 ft; measured here: σ_u = 7.2, 6.0, 4.6 ft/s at 5000, 10 000, 15 000 ft for severity 3,
as the table gives).

How the gusts enter (level flight, heading along the gust's u axis, so u_g is a tail gust): the
triple's states are ground-relative (the linearisation perturbs JSBSim's body velocities), while
the aerodynamics see air-relative ones: vt_air = vt - u_g, α_air = α - w_g/V, β_air = β - v_g/V and
the aerodynamic rates p - p_g, q - q_g, r - r_g, i.e. x_air = x + E g. So ẋ = A x + B u + A_a E g, where
E maps the gust vector g = (u_g, v_g, w_g, p_g, q_g, r_g) onto the air-relative states and A_a keeps the columns of
A of the air-relative states vt, α, β (whose effect is aerodynamic) and, for the rates, only the
moment-equation rows (ṗ, q̇, ṙ: the aerodynamic damping; the rates' kinematic effect on α, β, θ, φ
is not a gust effect). Outputs that are air data (``velocities/vt-fps``, ``aero/alpha-rad``,
``aero/beta-rad``) read y = C x + E_y g (E_y: those rows of E); inertial outputs (rates, attitudes) see no
gust directly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla

from .errors import DesignError

__all__ = ["GustModel", "gust_model", "gust_model_for", "flight_condition", "GustInputs", "gust_inputs", "poe_sigma",
           "DiscreteLoop", "closed_loop_rms"]

#: MIL-F-8785C Fig. 7: RMS gust intensity [ft/s] by probability-of-exceedance index (rows 1..7) and
#: altitude [ft] (the table JSBSim's FGWinds uses; severity "light" 3, "moderate" 4, "severe" 6).
_POE_ALT = np.array([500.0, 1750.0, 3750.0, 7500.0, 15000.0, 25000.0, 35000.0, 45000.0, 55000.0, 65000.0,
                     75000.0, 80000.0])
_POE = np.array([
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],
    [11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1],
    [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1],
    [18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2],
])

#: Gust components, in the order of :attr:`GustModel.C_g`'s rows.
COMPONENTS = ("u_g", "v_g", "w_g", "p_g", "q_g", "r_g")

#: Outputs read from air data (their JSBSim properties), which see the gust directly.
_AIR_OUTPUTS = {"velocities/vt-fps": "vt", "aero/alpha-rad": "alpha", "aero/beta-rad": "beta"}


def poe_sigma(severity: int, altitude_ft: float) -> float:
    """σ [ft/s] of MIL-F-8785C Fig. 7 at a severity index 1..7 and altitude (linear in altitude, as JSBSim).

    Raises
    ------
    DesignError
        On a severity outside 1..7.
    """
    if not 1 <= int(severity) <= 7:
        raise DesignError(f"turbulence severity must be 1..7 for a gust model, got {severity!r}")
    return float(np.interp(altitude_ft, _POE_ALT, _POE[int(severity) - 1]))


@dataclass(frozen=True)
class GustModel:
    """Gusts g = C_g x_g with ẋ_g = A_g x_g + B_g ξ, ξ unit white noise (6 components).

    Attributes
    ----------
    A_g, B_g, C_g : ndarray
    sigma_u, sigma_w : float
        RMS of the translational gusts [ft/s].
    airspeed_fps : float
    """

    A_g: np.ndarray
    B_g: np.ndarray
    C_g: np.ndarray
    sigma_u: float
    sigma_w: float
    airspeed_fps: float

    def rms(self) -> np.ndarray:
        """RMS of each component (steady state of the shaping filter)."""
        P = sla.solve_continuous_lyapunov(self.A_g, -self.B_g @ self.B_g.T)
        return np.sqrt(np.maximum(np.diag(self.C_g @ P @ self.C_g.T), 0.0))


def gust_model(*, severity: int, windspeed_20ft_fps: float, altitude_ft: float, airspeed_fps: float,
               wingspan_ft: float) -> GustModel:
    """The MIL-F-8785C turbulence of JSBSim's "milspec" model at one flight condition (module notes).

    Raises
    ------
    DesignError
        On a non-positive airspeed or wingspan, or an unknown severity.
    """
    if not (airspeed_fps > 0 and wingspan_ft > 0):
        raise DesignError(f"a gust model needs airspeed > 0 and wingspan > 0, got {airspeed_fps!r} ft/s and "
                          f"{wingspan_ft!r} ft")
    h, V, b = max(float(altitude_ft), 10.0), float(airspeed_fps), float(wingspan_ft)
    if h <= 1000.0:
        L_u, L_w = h / (0.177 + 0.000823 * h) ** 1.2, h
        s_w = 0.1 * windspeed_20ft_fps
        s_u = s_w / (0.177 + 0.000823 * h) ** 0.4
    elif h <= 2000.0:
        L_u = L_w = 1000.0 + (h - 1000.0) / 1000.0 * 750.0
        s_u = s_w = 0.1 * windspeed_20ft_fps + (h - 1000.0) / 1000.0 * (poe_sigma(severity, h)
                                                                            - 0.1 * windspeed_20ft_fps)
    else:
        L_u = L_w = 1750.0
        s_u = s_w = poe_sigma(severity, h)
    s_p = 1.9 / np.sqrt(L_w * b) * s_w
    tau_u, tau_v, tau_w = L_u / V, L_u / (2 * V), L_w / (2 * V)
    tau_p, tau_q, tau_r = np.sqrt(L_w * b) / 2.6 / V, 4 * b / np.pi / V, 3 * b / np.pi / V
    # States: u, v, w, p (first-order Markov) and the filter states of q and r.
    A = np.diag([-1 / tau_u, -1 / tau_v, -1 / tau_w, -1 / tau_p, -1 / tau_q, -1 / tau_r])
    Bn = np.zeros((6, 4))
    for i, (sig, tau) in enumerate(((s_u, tau_u), (s_u, tau_v), (s_w, tau_w), (s_p, tau_p))):
        Bn[i, i] = sig * np.sqrt(2.0 / tau)
    # q_g = k_q τ_q s/(τ_q s + 1) w_g = k_q (w_g - z_q) with ż_q = (w_g - z_q)/τ_q; likewise r_g from v_g.
    k_q, k_r = -np.pi / (4 * b), -np.pi / (3 * b)
    A[4, 2], A[5, 1] = 1 / tau_q, 1 / tau_r
    C = np.zeros((6, 6))
    C[0, 0] = C[1, 1] = C[2, 2] = C[3, 3] = 1.0
    C[4, 2], C[4, 4] = k_q, -k_q
    C[5, 1], C[5, 5] = k_r, -k_r
    return GustModel(A_g=A, B_g=Bn, C_g=C, sigma_u=float(s_u), sigma_w=float(s_w), airspeed_fps=V)


def gust_model_for(triple: Any, *, severity: int, windspeed_20ft_fps: float) -> GustModel:
    """:func:`gust_model` at the triple's operating point (altitude, airspeed and wingspan recorded by the
    linearisation; a triple without a wingspan gets JSBSim's own default of 30 ft).

    Raises
    ------
    DesignError
        If the triple has no flight condition (it did not come from a JSBSim linearisation).
    """
    condition = flight_condition(triple)
    if condition is None:
        raise DesignError("a gust model needs the triple's flight condition (operating_point.conditions with "
                          "vt_fps and an altitude): linearise it from a catalogue aircraft")
    h, V = condition
    b = float(triple.operating_point["conditions"].get("wingspan_ft") or 30.0)
    return gust_model(severity=severity, windspeed_20ft_fps=windspeed_20ft_fps, altitude_ft=h,
                      airspeed_fps=V, wingspan_ft=b)


def flight_condition(triple: Any) -> tuple[float, float] | None:
    """(altitude [ft], true airspeed [ft/s]) of the triple's operating point, or None when it has none (it
    did not come from a JSBSim linearisation)."""
    op = triple.operating_point if isinstance(triple.operating_point, Mapping) else {}
    cond = op.get("conditions", {})
    h = cond.get("altitude_ft", op.get("body_state", {}).get("h"))
    V = cond.get("vt_fps")
    return None if h is None or V is None else (float(h), float(V))


@dataclass(frozen=True)
class GustInputs:
    """ẋ = A x + B u + E_x g and y = C x + E_y g for the gust vector g of :data:`COMPONENTS`."""

    E_x: np.ndarray
    E_y: np.ndarray


def gust_inputs(triple: Any, airspeed_fps: float) -> GustInputs:
    """How the gusts enter ``triple`` (module notes): E_x = A_a E, E_y = the air-data rows of E.

    States are matched by name (``vt``, ``alpha``, ``beta``, ``p``, ``q``, ``r``); outputs by their
    JSBSim property (``operating_point.output_properties``) or, failing that, by the names ``V``,
    ``alpha``, ``beta``.
    """
    n, V = triple.n, float(airspeed_fps)
    states = list(triple.states)
    E = np.zeros((n, 6))  # air-relative state minus ground-relative state, per gust component
    per = {"vt": (0, 1.0), "beta": (1, 1.0 / V), "alpha": (2, 1.0 / V), "p": (3, 1.0), "q": (4, 1.0), "r": (5, 1.0)}
    for name, (j, k) in per.items():
        if name in states:
            E[states.index(name), j] = -k
    A_a = np.zeros_like(triple.A)
    moment_rows = [states.index(r) for r in ("p", "q", "r") if r in states]
    for name in ("vt", "alpha", "beta"):
        if name in states:
            A_a[:, states.index(name)] = triple.A[:, states.index(name)]
    for name in ("p", "q", "r"):
        if name in states:
            col = states.index(name)
            A_a[moment_rows, col] = triple.A[moment_rows, col]
    E_x = A_a @ E
    props = list(triple.operating_point.get("output_properties", [])) if isinstance(
        triple.operating_point, Mapping) else []
    E_y = np.zeros((triple.p, 6))
    by_name = {"V": "vt", "alpha": "alpha", "beta": "beta"}
    for i, out in enumerate(triple.outputs):
        kind = _AIR_OUTPUTS.get(props[i]) if i < len(props) else by_name.get(out)
        if kind is not None:
            j, k = per[kind]
            E_y[i, j] = -k
    return GustInputs(E_x=E_x, E_y=E_y)


@dataclass(frozen=True)
class DiscreteLoop:
    """A sampled closed loop of a plant and a linear(ised) controller at period T.

    The plant x' = A x + B u (+ disturbances) is held by ZOH; the controller is
    x_c+ = H_x x_c + H_y y, u = C_u x_c + D_u y, with y = C x (the controller's inputs).
    """

    H_x: np.ndarray
    H_y: np.ndarray
    C_u: np.ndarray
    D_u: np.ndarray
    T: float


def _van_loan(A: np.ndarray, W: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{AT}, ∫₀ᵀ e^{Aτ} W e^{Aᵀτ} dτ) by Van Loan's method."""
    n = A.shape[0]
    M = np.block([[-A, W], [np.zeros((n, n)), A.T]]) * T
    E = sla.expm(M)
    Phi = E[n:, n:].T
    return Phi, Phi @ E[:n, n:]


def closed_loop_rms(triple: Any, loop: DiscreteLoop, gust: GustModel, *,
                    noise: Mapping[str, float] | None = None,
                    signals: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[str, Any]:
    """RMS at the samples of every output (as measured: y = C x + E_y g), input and input rate (Δu/T)
    of the sampled loop in turbulence, plus white sensor noise of the given RMS per output.

    The law reads the measured outputs (gusts in the air data included), so a law that chases gusts
    shows it here. ``signals`` adds, by name, the RMS norm of vectors M_y y + M_c x_c of the law's input
    and state (e.g. a sliding variable, to size a boundary layer). Exact for the linear model: the augmented
    state [x; x_g; x_c] obeys
    z+ = Φ z + w, w with the Van Loan covariance of the continuous white noise over T, and the
    steady covariance solves a discrete Lyapunov equation.

    Raises
    ------
    DesignError
        If the loop is not Schur stable (no steady state).
    """
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    gi = gust_inputs(triple, gust.airspeed_fps)
    ng = gust.A_g.shape[0]
    T = loop.T
    # Continuous plant + gust filter with u held: [x; x_g]' = F [x; x_g] + G u + W ξ.
    F = np.block([[A, gi.E_x @ gust.C_g], [np.zeros((ng, n)), gust.A_g]])
    Wn = np.vstack([np.zeros((n, gust.B_g.shape[1])), gust.B_g])
    Phi, Q = _van_loan(F, Wn @ Wn.T, T)
    G = np.vstack([B, np.zeros((ng, m))])
    nf = n + ng
    Mz = np.zeros((nf + m, nf + m))
    Mz[:nf, :nf], Mz[:nf, nf:] = F, G
    Gam = sla.expm(Mz * T)[:nf, nf:]
    Cy = np.hstack([C, gi.E_y @ gust.C_g])  # measured outputs of [x; x_g]
    sd = np.array([float((noise or {}).get(o, 0.0)) for o in triple.outputs])
    nc = loop.H_x.shape[0]
    # z = [x; x_g; x_c], y = Cy z_f + v, u = C_u x_c + D_u y.
    Uz = np.hstack([loop.D_u @ Cy, loop.C_u])
    Acl = np.block([[Phi + Gam @ loop.D_u @ Cy, Gam @ loop.C_u], [loop.H_y @ Cy, loop.H_x]])
    rho = float(np.max(np.abs(np.linalg.eigvals(Acl)))) if Acl.size else 0.0
    if not rho < 1.0:
        raise DesignError(f"the sampled loop is not stable (spectral radius {rho:.6g}): no turbulence response")
    Nv = np.vstack([Gam @ loop.D_u, loop.H_y]) * sd  # sensor noise enters through y
    Qcl = sla.block_diag(Q, np.zeros((nc, nc))) + Nv @ Nv.T
    P = sla.solve_discrete_lyapunov(Acl, Qcl)
    Y = np.hstack([Cy, np.zeros((p, nc))])
    var_y = np.diag(Y @ P @ Y.T) + sd**2
    Du_v = loop.D_u * sd
    var_u = np.diag(Uz @ P @ Uz.T + Du_v @ Du_v.T)
    # Δu_k = u_{k+1} - u_k = Uz (Acl - I) z + Uz w + noise terms.
    Dz = Uz @ (Acl - np.eye(Acl.shape[0]))
    cross = -Uz @ Nv @ Du_v.T  # the noise of step k enters both z_{k+1} and, with a minus, Δu_k
    var_du = np.diag(Dz @ P @ Dz.T + Uz @ Qcl @ Uz.T + 2 * Du_v @ Du_v.T + cross + cross.T)
    extra = {}
    for name, (M_y, M_c) in (signals or {}).items():
        Msig = np.hstack([M_y @ Cy, M_c])
        extra[name] = float(np.sqrt(max(np.trace(Msig @ P @ Msig.T) + np.sum((M_y * sd) ** 2), 0.0)))
    return {"signals": extra,
            "outputs": {o: float(np.sqrt(max(v, 0.0))) for o, v in zip(triple.outputs, var_y, strict=True)},
            "inputs": {u: float(np.sqrt(max(v, 0.0))) for u, v in zip(triple.inputs, var_u, strict=True)},
            "input_rates": {u: float(np.sqrt(max(v, 0.0))) / T for u, v in zip(triple.inputs, var_du, strict=True)},
            "spectral_radius": rho}
