"""Model-following output-feedback sliding-mode control with an H∞ loop-shaping ideal model (thesis Ch. 7).

Design (:func:`design_model_following`):

1. **Ideal model** (§7.3.2, :mod:`flightsmc.smc.loopshaping`): the plant is scaled (outputs by
   :func:`~flightsmc.ideal_model.unit_scale` of their unit, inputs by half their range) and shaped,
   G_s = W2 G W1, W1 = diag(g_i (s + a_i)/s) with alignment gains g_i putting each pilot loop's
   crossover at ``crossover[i]``; the normalised-coprime-factor robust stabilisation gives
   γ_o (eq. 7.16) and, for γ = 1.1 γ_o, the observer-form controller u_s = K_s x̂ (eq. 7.18). With
   a perfect model the observer state is the model state, so the ideal model is
   x_m' = (A_s + B_s K_s) x_m + B_s L_r r, L_r the prefilter for unit gain on the m controlled outputs.
   When the controlled channels have zeros slower than ``slow_modes`` (the hovering ah1s: +0.008 and
   -2.3e-4 rad/s), a constant L_r cannot hold a step within a run: the loop's steady state hides
   behind closed-loop poles paired with those zeros (-0.0085, -1.9e-4) and, for the right-half-plane
   one, any stable LTI model must undershoot. The prefilter then carries the zeros' own modes
   (:func:`~flightsmc.ideal_model.holding_prefilter`): the controlled outputs hold the demand
   while the zero dynamics drift as the aircraft does (a held pitch attitude at hover accelerates
   it: about 50 ft/s backwards after 30 s of a 3 deg step).
2. **Error system** (§7.3.1, eq. 7.3 on the shaped plant): e = x_m - x_s, ė = A_s e + B_s u_e,
   e_y = C_s e, u_e = u_s,m - u_s.
3. **Input transformation** (eq. 7.19–7.21): the SVD C_s B_s = U Σ Vᵀ gives T_s = V (T_s = I when
   rank(C_s B_s) = m) with C_s B_s T_s = [C_s B_st, 0]; u_e = T_s [u_vsc; 0] and the error triple
   is (A_s, B_st, C_s) (eq. 7.22).
4. **Switching surface and N** (§7.4–7.5): :func:`~flightsmc.smc.static.design_static` on the
   error triple — canonical form with invariant-zero elimination, robust output feedback on the
   working triple, F = F2 [K I] T_oᵀ, N with λmax(L(N)) traded against ‖N‖ (eq. C.8). L(N) ≤ 0
   (§7.5, eq. 4.81 on the shaped plant) is out of reach for every N and F here: the W1 states
   lie in ker C_s and drive the outputs, so F C_s A_s cannot vanish on ker C_s (``info["L_obstruction"]``, see
   :func:`~flightsmc.smc.static.reaching_obstruction`); the thesis's 3e-19 is not reproducible.
   The N search keeps only gains whose sampled loop at ``controller_hz`` meets its requirement: the plant
   with its W1 states held over T, the law below with the W1 error integrators stepped as the runner does
   (:meth:`~flightsmc.sampled.SurfaceLawTemplate.model_following`), growth allowed up to σ (see below).
5. **Control law** (eq. 7.24–7.27): u_vsc = -(F C_s B_st)⁻¹ [G_l e_y + ρ s/(‖s‖ + δ)],
   ρ = (k K_g ‖G_l e_y‖ + K_a ‖F C_s‖)/(1 - k K_g). The W1 error states are integrators: when a
   limit clips the plant input they are back-calculated (:meth:`ModelFollowingLaw.clipped`), or a
   saturated pedal winds them up and the yaw runs away (the hover design at 60 kt).

Slowly unstable invariant zeros. A zero of the error triple at 0 ≤ Re z < ``zero_margin`` (the
ah1s at hover has one at +0.008 rad/s: holding attitude with cyclic against the speed-stability
moment accelerates the aircraft, the "u-zero" of hovering rotorcraft) is a sliding pole no
output-feedback surface can move (eq. 4.58). Such a zero is accepted, not hidden: the static
design is carried out on A_s - σI with σ = Re z + ``zero_shift`` (every assignable pole and the
linear closed loop are placed σ further left than they end up), and the design reports the zero
among its sliding poles, in ``info["slow_unstable_zeros"]`` and in ``info["warnings"]``. Over a
run of T seconds the mode grows by at most e^{Re z T} (1.27 over 30 s at hover).

Fitting :func:`~flightsmc.flight.closed_loop.fly`. ``fly`` applies u = u0 + U_ff - u_e(e_y) with
e_y = y_m - (y - y0) and the ideal model precomputed. With W1 realised as x_w' = u_s,
u = g(a x_w + u_s), the plant input is u = g(a x_w,m + u_s,m) - g(a e_w + u_e): the first term is the
ideal model's plant input (U_ff, in plant-input terms), the second the law's output, with the law's
own state e_w (the W1 error states, ė_w = u_e). The design's triple is the plant augmented with the
W1 states in plant-input coordinates (x_w = u/(g(s + a)), a lag of the input), whose n equals the
ideal model's, so ``fly(design, tp, cfg, ideal_model=ideal_model_of(design))`` runs as it is.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..analysis import analyze, complex_pairs, invariant_zeros
from ..defaults import ZERO_TOL
from ..errors import DesignError, StructureError
from ..formatting import format_complex
from ..ideal_model import HoldingPrefilter, IdealModel, holding_prefilter, unit_gain_prefilter, unit_scale
from ..robust import PoleRegion, robustness_measures
from ..sampled import DEFAULT_CONTROLLER_HZ, SurfaceLawTemplate, SurfaceSampling, check_rate, requirement_with_sigma
from ..smcdesign import SMCDesign
from ..triple import DesignTriple
from .laws import StaticSMCLaw
from .loopshaping import (
    DEFAULT_A,
    DEFAULT_W2_RATE,
    ShapingWeights,
    alignment_gains,
    ncfsyn,
    shape_plant,
)
from .static import StaticOptions, closed_loop_matrix, design_static, reachability_lambda_max

__all__ = [
    "ModelFollowingOptions",
    "ModelFollowingLaw",
    "design_model_following",
    "input_transformation",
    "quasi_steady_gain",
    "ideal_model_of",
    "runtime_law",
    "DEFAULT_CROSSOVER",
    "DEFAULT_REGION_MF",
    "with_static",
    "decoupling_figures",
]

#: Crossover [rad/s] of each pilot loop (heave, pitch, roll, yaw) set by the alignment gains. The
#: attitude loops are slower: at hover the pitch loop's shaped plant has the u-zero near the origin
#: and a faster loop drives γ_o above 4 (3.65 at 0.6, 12.7 at 1 rad/s on the ah1s); the roll loop
#: is given the same crossover because the rotor couples the two attitudes and equal bandwidths
#: keep the ideal model's pitch-to-roll coupling down (0.13 at 0.5/0.5 rad/s, 0.35 at 0.5/1).
DEFAULT_CROSSOVER = (1.0, 0.5, 0.5, 1.0)
#: Region of the assignable sliding poles (the thesis places them at -3, -3.5).
DEFAULT_REGION_MF = PoleRegion(re_max=-2.0, abs_max=8.0)


@dataclass(frozen=True)
class ModelFollowingOptions:
    """Options of :func:`design_model_following`.

    Attributes
    ----------
    a : sequence of float
        W1 corners a_i [rad/s], distinct (default the thesis's 5, 4.95, 4.88, 4.98).
    w2 : sequence of float, optional
        W2 on the scaled outputs (default 1 on the m controlled outputs, 0.2 on the others).
    gains : sequence of float, optional
        Alignment gains on the scaled inputs; default from ``crossover``.
    crossover : float or sequence of float
        Crossover of each pilot loop used for the alignment gains [rad/s].
    tracked : sequence of str, optional
        The m controlled outputs, paired in order with the inputs (default the first m outputs).
    output_scale, input_scale : mapping, optional
        Scaling of the plant before shaping (default: unit_scale of each output's unit, half
        each input's range from the operating point's ``input_limits`` or 0.5).
    gamma_factor : float
        γ / γ_o of the loop-shaping controller.
    slow_modes : float
        Ideal-model modes and zeros slower than this [rad/s] are slow: with ``hold_slow_zeros`` and
        slow zeros in the controlled channels, the prefilter carries their modes
        (:func:`~flightsmc.ideal_model.holding_prefilter`) so a step is held and no slow mode is
        excited; otherwise the slow modes are frozen when the prefilter's gain is taken
        (:func:`quasi_steady_gain`). 0 gives the D.C. prefilter of §7.3.1.
    hold_slow_zeros : bool
        Use the holding prefilter when the controlled channels have slow zeros (default).
    command_lag_s : float
        The ideal model sees the demand through 1/(τ s + 1) with this τ [s] (0: not at all): the
        model's feedforward then ramps at a step instead of jumping (by up to 0.04 of the collective's
        range on the ah1s, more than its rate limit allows in one 1/120 s step).
    zero_margin, zero_shift : float
        Error-triple zeros with 0 ≤ Re z < zero_margin are accepted (see the module notes); the
        static design then runs on A_s - σI, σ = max Re z + zero_shift.
    boundary_gain : float, optional
        If set, δ is chosen so that inside the boundary layer ν ≈ (ρ(0)/δ) s adds this rate
        [1/s] to the reaching dynamics: δ = K_a ‖F C_s‖ / ((1 - k K_g) boundary_gain) (s is in
        shaped-input units with F C_s B_s = I, so a fixed δ means nothing across plants); ``None``
        keeps ``static.delta``.
    controller_hz : float or None
        Rate [Hz] the law runs at: the N search holds the sampled loop at it (the nested
        ``static.controller_hz`` is replaced by this one); ``None``: continuous time, no sampled constraint.
    static : StaticOptions
        Options of the switching surface and N (region, α, δ, K_g, K_a ...).
    """

    a: Sequence[float] = DEFAULT_A
    w2: Sequence[float] | None = None
    gains: Sequence[float] | None = None
    crossover: float | Sequence[float] = DEFAULT_CROSSOVER
    tracked: Sequence[str] | None = None
    output_scale: Mapping[str, float] | None = None
    input_scale: Mapping[str, float] | None = None
    gamma_factor: float = 1.1
    slow_modes: float = 0.05
    hold_slow_zeros: bool = True
    command_lag_s: float = 0.1
    zero_margin: float = 0.02
    zero_shift: float = 0.01
    boundary_gain: float | None = 4.0
    controller_hz: float | None = DEFAULT_CONTROLLER_HZ
    static: StaticOptions = field(default_factory=lambda: StaticOptions(
        region=DEFAULT_REGION_MF, alpha=1.0, delta=0.05, K_f=0.0, K_g=1e-4, K_a=0.01, max_pole=15.0, reach_rate=4.0))


def input_transformation(C_s: np.ndarray, B_s: np.ndarray, *, rtol: float = 1e-9) -> tuple[np.ndarray, int]:
    """T_s of eq. 7.19 and r = rank(C_s B_s): C_s B_s T_s = [C_s B_st, 0] with rank(C_s B_st) = r.

    T_s = I when rank(C_s B_s) = m (nothing to compress); otherwise T_s = V of the SVD
    C_s B_s = U Σ Vᵀ, orthogonal, whose first r columns carry the VSC input u_vsc (eq. 7.20–7.21).
    """
    CB = C_s @ B_s
    m = CB.shape[1]
    U, sv, Vt = np.linalg.svd(CB)
    r = int(np.sum(sv > max(rtol * (sv[0] if sv.size else 0.0), 1e-12)))
    if r == m:
        return np.eye(m), r
    return Vt.T.copy(), r


def quasi_steady_gain(A_m: np.ndarray, B_m: np.ndarray, C_c: np.ndarray, *, slow: float) -> np.ndarray:
    """Gain C_c (-A_f)⁻¹ B_f of the modes faster than ``slow`` [rad/s], the slower ones frozen.

    The modes are split by an ordered real Schur form and a Sylvester decoupling. With
    ``slow = 0`` it is the D.C. gain C_c (-A_m)⁻¹ B_m. A mode far slower than a run (the ah1s at
    hover has closed-loop poles at -2e-4 and -0.01 rad/s next to its zeros) would otherwise set the
    prefilter by a steady state reached only after minutes or hours.
    """
    if slow <= 0:
        return C_c @ np.linalg.solve(-A_m, B_m)
    T, Q, k = sla.schur(A_m, output="real", sort=lambda re, im: math.hypot(re, im) >= slow)
    if k == A_m.shape[0]:
        return C_c @ np.linalg.solve(-A_m, B_m)
    A11, A12, A22 = T[:k, :k], T[:k, k:], T[k:, k:]
    X = sla.solve_sylvester(A11, -A22, -A12)
    M = np.eye(A_m.shape[0])
    M[:k, k:] = X
    V = Q @ M
    Bf = np.linalg.solve(V, B_m)[:k]
    Cf = (C_c @ V)[:, :k]
    return Cf @ np.linalg.solve(-A11, Bf)


def _scales(triple: DesignTriple, opts: ModelFollowingOptions) -> tuple[np.ndarray, np.ndarray]:
    ys = np.array([float((opts.output_scale or {}).get(n, unit_scale(triple.units.get(n, ""))))
                   for n in triple.outputs])
    limits = triple.operating_point.get("input_limits", {}) if isinstance(triple.operating_point, Mapping) else {}
    us = []
    for n in triple.inputs:
        if opts.input_scale and n in opts.input_scale:
            us.append(float(opts.input_scale[n]))
        elif n in limits:
            lo, hi = limits[n]
            us.append(0.5 * (float(hi) - float(lo)))
        else:
            us.append(0.5)
    us = np.array(us)
    if not (np.all(ys > 0) and np.all(us > 0)):
        raise DesignError(f"output and input scales must be > 0, got {ys.tolist()} and {us.tolist()}")
    return ys, us


def design_model_following(triple: DesignTriple, options: ModelFollowingOptions | None = None) -> SMCDesign:
    """Model-following SMC of thesis Chapter 7 for a plant (A, B, C) with m ≤ p.

    Parameters
    ----------
    triple : DesignTriple
        The plant (deviation coordinates), e.g. the ah1s ``full`` channel at hover.
    options : ModelFollowingOptions, optional

    Returns
    -------
    SMCDesign
        ``method="model_following"``; its triple is the plant augmented with the W1 states (plant-
        input coordinates). ``matrices``: the ideal model ``A_m, B_m, C_m, L_x, L_r``
        (:func:`ideal_model_of`); the shaped plant ``A_s, B_s, C_s``; ``K_s, H_s, X, Z``;
        ``T_s, B_st``; the surface ``F, G_l, N, K`` (on the shaped outputs C_s e); ``a, g, w2``
        (1-row matrices, effective weights in plant units). ``gains``: ``alpha, delta, K_f, K_g,
        K_a, gamma_min, gamma, sigma``.

    Raises
    ------
    DesignError
        Bad weights (wrong size, repeated corners, non-positive), or a failing design step.
    StructureError
        If the error triple has a zero with Re z ≥ zero_margin, or fails the static design's
        other assumptions.
    """
    opts = options or ModelFollowingOptions()
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    if p < m:
        raise StructureError(f"model following needs at least as many outputs as inputs, got p={p} < m={m}")
    if np.any(triple.D):
        raise DesignError("the plant has a direct feed-through D != 0; the error SMC assumes y = Cx")
    tracked = tuple(opts.tracked) if opts.tracked is not None else tuple(triple.outputs[:m])
    if len(tracked) != m:
        raise DesignError(f"tracked: expected {m} controlled outputs (one per input), "
                          f"got {len(tracked)} {list(tracked)}")
    idx = triple.index("outputs", list(tracked))
    ys, us = _scales(triple, opts)
    w2 = tuple(opts.w2) if opts.w2 is not None else tuple(1.0 if i in idx else DEFAULT_W2_RATE for i in range(p))
    a = tuple(float(v) for v in opts.a)
    if opts.a is DEFAULT_A and len(a) != m:  # the thesis's four corners; other channels take theirs in turn
        a = a[:m] if m <= len(a) else tuple(5.0 - 0.05 * i for i in range(m))
    if len(w2) != p:
        raise DesignError(f"W2: expected {p} values (one per plant output {list(triple.outputs)}), "
                          f"got {len(w2)}")
    if len(a) != m:
        raise DesignError(f"W1 corners a: expected {m} values (one per plant input {list(triple.inputs)}), "
                          f"got {len(a)}")
    # Scaled plant: inputs in half-ranges, outputs in typical amplitudes.
    Bsc, Csc = B * us, C / ys[:, None]
    if opts.gains is not None:
        g_sc = tuple(float(v) for v in opts.gains)
    else:
        wc = opts.crossover
        wcs = (float(wc),) * m if np.isscalar(wc) else tuple(float(v) for v in wc)
        if wc is DEFAULT_CROSSOVER and len(wcs) != m:  # the helicopter's crossovers; 1 rad/s on another channel
            wcs = (1.0,) * m
        if len(wcs) != m:
            raise DesignError(f"crossover: expected {m} values (one per input), got {len(wcs)}")
        ShapingWeights(a=a, w2=w2, gains=(1.0,) * m).validate(m, p)
        g_sc = tuple(alignment_gains(A, Bsc, Csc, a, crossover=wcs[i], pairs=idx, w2=w2)[i] for i in range(m))
    ShapingWeights(a=a, w2=w2, gains=g_sc).validate(m, p)
    # Effective weights in plant units: W1 = diag(us g (s + a)/s), W2 = diag(w2 / ys).
    g = np.asarray(g_sc) * us
    w2e = np.asarray(w2) / ys
    weights = ShapingWeights(a=a, w2=tuple(w2e), gains=tuple(g))
    sp = shape_plant(A, B, C, weights=weights)
    A_s, B_s, C_s = sp.A, sp.B, sp.C
    ns = A_s.shape[0]
    ncf = ncfsyn(A_s, B_s, C_s, factor=opts.gamma_factor)
    K_s, H_s = ncf.K_s, ncf.H_s
    A_m = A_s + B_s @ K_s
    poles_m = np.linalg.eigvals(A_m)
    if not np.all(poles_m.real < 0):
        raise DesignError(f"internal check failed: the loop-shaping ideal model is not stable (poles {poles_m})")
    C_m = np.hstack([C, np.zeros((p, m))])
    hold = None
    warnings: list[str] = []
    if opts.hold_slow_zeros and opts.slow_modes > 0:
        try:
            hold = holding_prefilter(A_m, B_s, C_m[idx], slow=opts.slow_modes)
        except DesignError as exc:  # more slow poles than slow zeros: keep the quasi-steady prefilter
            warnings.append(f"holding prefilter not used ({exc}); the slow modes are frozen instead")
        if hold is not None and hold.k == 0:
            hold = None
    if hold is None:
        L_r_s = unit_gain_prefilter(quasi_steady_gain(A_m, B_s, C_m[idx], slow=opts.slow_modes))
    else:
        L_r_s = hold.D
    # Ideal model in plant-input coordinates (see the module notes).
    A_aug = np.block([[A, np.zeros((n, m))], [np.zeros((m, n)), -np.diag(a)]])
    B_aug = np.vstack([B, np.diag(1.0 / g)])
    L_x = np.diag(g) @ (K_s + np.hstack([np.zeros((m, n)), np.diag(a)]))
    L_r = np.diag(g) @ L_r_s
    # Error system and T_s (eq. 7.19-7.22).
    T_s, r = input_transformation(C_s, B_s)
    B_st = (B_s @ T_s)[:, :r]
    w1_names = tuple(f"w1_{name}" for name in triple.inputs)
    err = DesignTriple(A=A_s, B=B_st, C=C_s, states=tuple(triple.states) + w1_names,
                       inputs=tuple(f"u_vsc{i}" for i in range(r)), outputs=tuple(triple.outputs))
    zeros = invariant_zeros(A_s, B_st, C_s)
    slow_unstable = [complex(z) for z in zeros if z.real >= -ZERO_TOL]
    sigma = 0.0
    if slow_unstable:
        worst = max(z.real for z in slow_unstable)
        if worst >= opts.zero_margin:
            raise StructureError(
                f"the error triple (A_s, B_st, C_s) has invariant zero(s) {format_complex(slow_unstable)} with Re z >= "
                f"zero_margin={opts.zero_margin:g} rad/s; they are sliding poles (eq. 4.58), so the static "
                "surface cannot make the error stable: design at another flight point or use method='observer'"
            )
        sigma = worst + opts.zero_shift
        warnings.append(
            f"invariant zero(s) {format_complex(slow_unstable)} of the error triple are in the closed right half "
            "plane; they "
            f"stay sliding poles (growth e^(Re z t): x{math.exp(worst * 30.0):.2f} over 30 s); the static design "
            f"ran on A_s - {sigma:.4g} I"
        )
    shifted = DesignTriple(A=A_s - sigma * np.eye(ns), B=B_st, C=C_s, states=err.states, inputs=err.inputs,
                           outputs=err.outputs)
    sampling = None
    if opts.controller_hz is not None:
        check_rate(opts.controller_hz)
        req = requirement_with_sigma(opts.controller_hz, sigma)
        boundary = opts.boundary_gain if opts.boundary_gain is not None and opts.static.K_a > 0 else None
        sampling = SurfaceSampling.on(A_aug, B_aug, C_m, SurfaceLawTemplate.model_following(
            w2e, g, np.asarray(a), T_s[:, :r], req.period), req, boundary_gain=boundary, shift=sigma)
    sd = design_static(shifted, replace(opts.static, controller_hz=opts.controller_hz), sampling=sampling)
    A11s = _true_sliding_matrix(sd, sigma)
    an = analyze(err)
    F, G_l, N = sd.matrices["F"], sd.matrices["G_l"], sd.matrices["N"]
    sliding = np.sort_complex(np.asarray(sd.sliding_poles) + sigma)
    cl = np.linalg.eigvals(closed_loop_matrix(A_s, B_st, C_s, F, G_l))
    lam_L = reachability_lambda_max(F, C_s, A_s - sigma * np.eye(ns), N, opts.static.alpha)
    K_cf = sd.matrices["K"]
    measures = robustness_measures(A11s).to_dict() if A11s is not None else dict(sd.robustness)
    aug = DesignTriple(
        A=A_aug, B=B_aug, C=C_m, states=tuple(triple.states) + w1_names, inputs=tuple(triple.inputs),
        outputs=tuple(triple.outputs),
        units={**dict(triple.units), **{w: "1" for w in w1_names}},
        operating_point={**dict(triple.operating_point), "augmented": (
            "plant with the W1 states of the model-following controller in plant-input coordinates: "
            "x_w' = u/g - a x_w")},
    )
    info = {
        "tracked": list(tracked),
        "reference": "thesis Chapter 7 (§7.3.2 ideal model, §7.4 surface, §7.5 law)",
        "gamma_min": ncf.gamma_min,
        "gamma": ncf.gamma,
        "epsilon_max": ncf.epsilon_max,
        "alignment_gains_scaled": list(g_sc),
        "crossover": opts.crossover if np.isscalar(opts.crossover) else list(opts.crossover),
        "output_scale": ys.tolist(),
        "input_scale": us.tolist(),
        "w2_thesis": list(w2),
        "ideal_model_poles": complex_pairs(np.sort_complex(poles_m)),
        "slow_modes": opts.slow_modes,
        "rank_CsBs": r,
        "error_zeros": complex_pairs(zeros),
        "slow_unstable_zeros": complex_pairs(np.array(slow_unstable, dtype=complex)),
        "sigma": sigma,
        "warnings": warnings,
        "closed_loop_poles": complex_pairs(np.sort_complex(cl)),
        "lambda_max_L": lam_L,
        "N_norm": float(np.linalg.norm(N, 2)) if N.size else 0.0,
        "L_obstruction": sd.info["L_obstruction"],
        "static": dict(sd.info),
        "plant_analysis": _analysis_dict(triple),
        "K_surface": K_cf,
    }
    gains = {k: float(v) for k, v in sd.gains.items()}
    if opts.boundary_gain is not None:
        k_, fc_ = float(sd.info["k"]), float(sd.info["FC_norm"])
        rho0 = gains["K_a"] * fc_ / (1.0 - k_ * gains["K_g"])
        if rho0 > 0:
            gains["delta"] = rho0 / opts.boundary_gain
    if opts.command_lag_s < 0:
        raise DesignError(f"command_lag_s: expected a time constant >= 0 s, got {opts.command_lag_s!r}")
    gains = {**gains, "gamma_min": ncf.gamma_min, "gamma": ncf.gamma,
             "sigma": sigma, "command_lag_s": float(opts.command_lag_s)}
    matrices = {
        "A_m": A_m, "B_m": B_aug, "C_m": C_m, "L_x": L_x, "L_r": L_r,
        "A_s": A_s, "B_s": B_s, "C_s": C_s, "K_s": K_s, "H_s": H_s, "X": ncf.X, "Z": ncf.Z,
        "T_s": T_s, "B_st": B_st, "F": F, "G_l": G_l, "N": N, "K": K_cf,
        "a": np.atleast_2d(a), "g": np.atleast_2d(g), "w2": np.atleast_2d(w2e),
    }
    if hold is not None:
        matrices.update({"Z_r": hold.Z, "B_zr": hold.B_z, "C_zr": hold.C_z})
        info["holding_prefilter"] = {
            "zeros": complex_pairs(hold.zeros), "slow_poles": complex_pairs(hold.slow_poles),
            "growth_30s": hold.growth(30.0)}
        warnings.append(
            f"the controlled channels have slow zero(s) {format_complex(hold.zeros)}: the prefilter carries their "
            "modes "
            f"so steps are held (zero dynamics grow x{hold.growth(30.0):.2f} over 30 s, the plant's own drift)")
    return SMCDesign(method="model_following", triple=aug, analysis=an.to_dict(), matrices=matrices,
                     gains=gains, sliding_poles=sliding, robustness=measures, info=info)


def _true_sliding_matrix(sd: SMCDesign, sigma: float) -> np.ndarray | None:
    """A11ˢ of the unshifted error triple: the shifted design's plus σI (the canonical T ignores the shift)."""
    from ..canonical import canonical_form

    A = np.asarray(sd.triple.A) + sigma * np.eye(sd.triple.n)
    cf = canonical_form(A, sd.triple.B, sd.triple.C)
    K = np.asarray(sd.matrices["K"])
    M = cf.sliding_matrix(K)
    return M if M.size else None


def _analysis_dict(triple: DesignTriple) -> dict[str, Any]:
    return analyze(triple).to_dict()


def ideal_model_of(design: SMCDesign) -> IdealModel:
    """The design's ideal model for :func:`~flightsmc.flight.closed_loop.fly` (plant-input coordinates).

    x_m' = A_m x_m + B_m L_r r, y_m = C_m x_m, U_ff = L_x x_m + L_r r with A_m = A_s + B_s K_s
    (eq. 7.18 with x̂ = x_m); n_m = n + m, the size of the design's triple, plus the holding
    prefilter's states when the design has one (``Z_r``: :func:`~flightsmc.ideal_model.holding_prefilter`),
    plus the command lag's m states when ``gains["command_lag_s"]`` > 0.
    """
    if design.method != "model_following":
        raise DesignError(f"ideal_model_of needs a model_following design, got method {design.method!r}")
    M = design.matrices
    model = IdealModel(A_m=np.asarray(M["A_m"]), B=np.asarray(M["B_m"]), C=np.asarray(M["C_m"]),
                       L_x=np.asarray(M["L_x"]), L_r=np.asarray(M["L_r"]),
                       tracked=tuple(design.info["tracked"]), outputs=tuple(design.triple.outputs))
    if "Z_r" in M:
        g = np.asarray(M["g"]).ravel()
        Z = np.atleast_2d(np.asarray(M["Z_r"], float))
        pf = HoldingPrefilter(D=np.asarray(M["L_r"]) / g[:, None], Z=Z, B_z=np.asarray(M["B_zr"], float),
                              C_z=np.asarray(M["C_zr"], float), zeros=np.linalg.eigvals(Z),
                              slow_poles=np.zeros(0, dtype=complex))
        model = model.with_prefilter(pf, input_map=np.diag(g))
    tau = float(design.gains.get("command_lag_s", 0.0))
    return model.with_command_lag(tau) if tau > 0 else model


@dataclass(frozen=True)
class ModelFollowingLaw:
    """The error law of eq. 7.24–7.27 with the W1 error states, in plant-input terms.

    y is the output error e_y = y_m - y (plant units), x_c = e_w (W1 error states):

    .. code-block:: text

        s     = F W2 e_y                                   (eq. 7.5, on C_s e)
        u_vsc = -(F C_s B_st)⁻¹ [G_l W2 e_y + ρ s/(‖s‖ + δ)] (eq. 7.24, 7.26, 7.27)
        u_e   = T_s [u_vsc; 0]                              (eq. 7.20-7.21)
        ė_w   = u_e,   u = g (a e_w + u_e)                  (W1 on the error)

    ``fly`` applies u0 + U_ff - u.
    """

    vsc: StaticSMCLaw
    M: np.ndarray
    a: np.ndarray
    g: np.ndarray
    n_xc: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_xc", self.M.shape[0])

    @property
    def m(self) -> int:
        return self.M.shape[0]

    @property
    def p(self) -> int:
        return self.vsc.p

    @property
    def delta(self) -> float:
        return self.vsc.delta

    def u_e(self, y: np.ndarray) -> np.ndarray:
        """u_e = T_s [u_vsc; 0] (shaped-plant input of the error system)."""
        return self.M @ self.vsc.u(y)

    def u_and_s(self, y: np.ndarray, xc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u_vsc, s = self.vsc.u_and_s(y)
        return self.g * (self.a * xc + self.M @ u_vsc), s

    def u(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        return self.u_and_s(y, xc)[0]

    def s(self, y: np.ndarray, xc: np.ndarray | None = None) -> np.ndarray:
        return self.vsc.s(y)

    def xc_dot(self, y: np.ndarray, xc: np.ndarray) -> np.ndarray:
        return self.u_e(y)

    def clipped(self, xc: np.ndarray, excess: np.ndarray, dt: float) -> np.ndarray:
        """Back-calculation anti-windup of the W1 error integrators e_w over one period ``dt``.

        ``excess`` is the demanded minus the applied plant input (after position and rate limits).
        The law's output g(a e_w + u_e) enters the plant input with a minus sign, so e_w moves by
        dt excess/g: its contribution g a e_w closes the gap at the rate a_i (tracking time = the
        W1 integral time 1/a_i) instead of integrating an error the actuator cannot act on.
        """
        return xc + dt * np.asarray(excess, dtype=float) / self.g


def runtime_law(triple: DesignTriple, matrices: Mapping[str, Any], gains: Mapping[str, float]) -> ModelFollowingLaw:
    """The runtime law of a model-following design (see :class:`ModelFollowingLaw`)."""
    try:
        F, G_l = np.asarray(matrices["F"]), np.asarray(matrices["G_l"])
        C_s, B_st, T_s = np.asarray(matrices["C_s"]), np.asarray(matrices["B_st"]), np.asarray(matrices["T_s"])
        a, g, w2 = (np.asarray(matrices[k]).ravel() for k in ("a", "g", "w2"))
    except KeyError as exc:
        raise DesignError(f"model_following design: matrices.{exc.args[0]} is missing") from None
    r, p = F.shape
    m = T_s.shape[0]
    if G_l.shape != (r, p) or C_s.shape[0] != p or B_st.shape[1] != r or a.size != m or g.size != m or w2.size != p:
        raise DesignError(f"model_following design: inconsistent shapes F {F.shape}, G_l {G_l.shape}, C_s "
                          f"{C_s.shape}, B_st {B_st.shape}, T_s {T_s.shape}, a {a.size}, g {g.size}, w2 {w2.size}")
    if triple.m != m or triple.p != p:
        raise DesignError(f"the design is for m={m}, p={p} but its triple has m={triple.m}, p={triple.p}")
    vsc = StaticSMCLaw.from_surface(F * w2, G_l * w2, F @ C_s, F @ C_s @ B_st, gains, default_delta=0.05)
    return ModelFollowingLaw(vsc=vsc, M=T_s[:, :r], a=a, g=g)


def with_static(options: ModelFollowingOptions, **static: Any) -> ModelFollowingOptions:
    """``options`` with some :class:`StaticOptions` fields replaced."""
    return replace(options, static=replace(options.static, **static))


def decoupling_figures(t: np.ndarray, y: np.ndarray, y_ideal: np.ndarray, outputs: Sequence[str], demanded: str,
                       amplitudes: Mapping[str, float], *, tail_s: float = 2.0,
                       start_s: float = 0.0) -> dict[str, Any]:
    """Steady-state error and cross-coupling of one step-demand run.

    Parameters
    ----------
    t : (k,) array; y, y_ideal : (k, p) arrays
        Time, plant and ideal-model outputs (deviations from trim).
    outputs : sequence of str
    demanded : str
        The output given the step.
    amplitudes : mapping of str to float
        The step amplitude of each controlled output's own demand: a cross-coupled response is
        expressed as a fraction of it (so that ft/s and rad compare).
    tail_s : float
        The steady state is the mean over the last ``tail_s`` seconds.

    Returns
    -------
    dict
        ``steady_state_error_fraction`` (|ȳ - r|/|r| over the tail), ``model_steady_state_error_fraction``
        (the ideal model's own), ``following_error_fraction`` (|ȳ - ȳ_m|/|r|), ``cross_coupling``
        (per other controlled output: peak |y_j| after ``start_s`` / its amplitude),
        ``cross_coupling_fraction`` (their maximum).
    """
    i = list(outputs).index(demanded)
    r = float(amplitudes[demanded])
    tail = t >= t[-1] - tail_s
    after = t >= start_s
    y_ss, ym_ss = float(np.mean(y[tail, i])), float(np.mean(y_ideal[tail, i]))
    cross = {}
    for name, amp in amplitudes.items():
        if name != demanded:
            j = list(outputs).index(name)
            cross[name] = float(np.max(np.abs(y[after, j])) / abs(amp)) if np.any(after) else 0.0
    return {
        "steady_state_error_fraction": abs(y_ss - r) / abs(r),
        "model_steady_state_error_fraction": abs(ym_ss - r) / abs(r),
        "following_error_fraction": abs(y_ss - ym_ss) / abs(r),
        "cross_coupling": cross,
        "cross_coupling_fraction": max(cross.values(), default=0.0),
    }
