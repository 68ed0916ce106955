"""Observer-based dynamic output-feedback sliding-mode design for non-minimum-phase plants
(thesis Chapter 6).

Design procedure (§6.3–6.5, Appendix C.3):

1. the uncertainty distribution matrix K (n x p) with (A, K, C) minimum phase and CK = I_p
   (assumption A4, eq. 6.2): in the observer canonical form of Proposition 6.1 the zeros of
   (A, K, C) are the eigenvalues of 𝒜11 = Ã11 - Λ Ã21 with Λ = K̃1 K̃2⁻¹, so Λ is a robust
   "observer gain" of the pair (Ã11, Ã21) that puts those zeros in a region, keeps 𝒜11 as
   normal as possible and ‖ℬ1‖ = ‖B̃1 - Λ B̃2‖ small (K close to B, §6.6, eq. C.14–C.16):
   :func:`flightsmc.robust.design_uncertainty_distribution`;
2. the stable A22s, P̃2 of the Lyapunov equation 6.11 and the observer gain L of eq. 6.15,
   so that eig(A - LC) = eig(𝒜11) ∪ eig(A22s);
3. K_s for the pair (A11, A12) of the regular form (eq. 3.7) by robust state feedback
   (:func:`flightsmc.robust.refined_state_feedback`, App. C.3), S = S2 [K_s I] T_r (eq. 6.28, S2 = I);
4. the control law u of eq. 6.22 with G_l = SA + (α/2)S, the injection ν(e_y) of eq. 6.10 with the
   boundary layer of eq. 2.33, δ chosen (unless given) so that no linearised closed-loop pole is
   faster than ``max_pole``;
5. Lemma 6.2 on the augmented reduced-order closed loop A_c of eq. 6.34 as a self-check;
6. when no regions are given, a few sliding/observer regions are designed and the combination
   whose linearised loop is most robust to ±10 % entry perturbations of A and B
   (:func:`flightsmc.margins.worst_direction_abscissa`) is kept, preferring a compensator no faster
   than max_pole (so that a 100 Hz sampled controller can integrate it).

This module is the procedure; its pieces live beside their concepts: the coordinate forms in
:mod:`flightsmc.canonical`, the closed-form equations (L, P̃2, A_c, Lemma 6.2) in
:mod:`~flightsmc.smc.observer_equations`, the gain placements in :mod:`flightsmc.robust`, the
perturbation analysis in :mod:`flightsmc.margins` and the runtime law in :mod:`~flightsmc.smc.observer_law`.

Sign convention. The thesis defines e_1 = x_1 - x̃_1, e_y = y - ỹ (after eq. 6.11) and states the
error dynamics 6.12; the compensator that produces exactly those error dynamics is

.. math::  \\dot{\\tilde x} = A\\tilde x + Bu + L e_y - K\\nu(e_y),\\qquad e_y = y - C\\tilde x

(eq. 6.14a with its "-LCe" read for e = x̃ - x, as in Edwards & Spurgeon), with
ν = -ρ K̃2ᵀP̃2 e_y / (‖K̃2ᵀP̃2 e_y‖ + δ) (eq. 6.10, 2.33) and the control of eq. 6.22 written
for the same convention, u = -(SB)⁻¹ [G_l x̃ + S L e_y - S K ν], so that ṡ = -(α/2) s with
s = S x̃ (Lemma 6.1). ρ solves ρ = K_f‖y‖ + K_g‖u‖ + K_γ exactly for the u it produces
(eq. 6.6 and the bound below eq. 6.10, K_γ = K_a + γ_o/‖K̃2‖).
"""


from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis import analyze, complex_pairs, invariant_zeros
from ..canonical import (
    ObserverCanonicalForm,
    RegularForm,
    observer_canonical_form,
    observer_coordinates,
    rank_tol,
    regular_form,
)
from ..defaults import DEFAULT_MAX_POLE, ZERO_TOL
from ..errors import DesignError, FlightSmcError, RegionError, StructureError
from ..flight_tuning import FlightTuningOptions, check_tuning_extras
from ..formatting import format_complex
from ..margins import elementwise_margin, elementwise_sensitivity, worst_direction_abscissa
from ..robust import (
    DEFAULT_REGION,
    PoleRegion,
    design_uncertainty_distribution,
    refined_state_feedback,
    robustness_measures,
)
from ..smcdesign import SMCDesign
from ..triple import DesignTriple
from .observer_equations import (
    augmented_closed_loop,
    lemma_6_2,
    linearised_loop,
    lyapunov_P2,
    observer_gain,
    sliding_motion_poles,
)
from .observer_law import ObserverSMCLaw, runtime_law

# The coordinate forms, the law, the gain placement and the sensitivity analysis live beside their concepts
# (canonical, observer_law, robust, margins, observer_equations) and are re-exported for this module's importers.
__all__ = [
    "DEFAULT_OBSERVER_REGION", "DEFAULT_A22S_POLE", "ObserverOptions", "design_observer",
    "ObserverCanonicalForm", "RegularForm", "ObserverSMCLaw", "augmented_closed_loop",
    "design_uncertainty_distribution", "elementwise_margin", "elementwise_sensitivity", "lemma_6_2", "lyapunov_P2",
    "observer_canonical_form", "observer_coordinates", "observer_gain", "regular_form", "runtime_law",
    "sliding_motion_poles", "worst_direction_abscissa",
]


#: Where the zeros of (A, K, C) (= eig 𝒜11, the reduced-order observer error poles of eq. 6.12a)
#: go by default: at least 4 times faster than the slowest sliding pole allowed by
#: :data:`~flightsmc.robust.DEFAULT_REGION` (re_max = -0.5), and below 20 rad/s like it.
DEFAULT_OBSERVER_REGION = PoleRegion(re_max=-2.0, abs_max=20.0)

#: Default eigenvalue of A22s = a I (thesis §6.7.2 uses A22s = -5 I).
DEFAULT_A22S_POLE = -5.0



# --------------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObserverOptions(FlightTuningOptions):
    """Options of the observer-based design (defaults suit a 100 Hz flight controller).

    Attributes
    ----------
    region : PoleRegion, optional
        Where the compensator's sliding poles eig(A11 - A12 K_s) go (eq. 6.32). When None, the
        regions re_max ∈ {-0.5, -1, -2} with the abs_max of :data:`~flightsmc.robust.DEFAULT_REGION`
        are tried and the most robust design kept (see :func:`design_observer`).
    observer_region : PoleRegion, optional
        Where the zeros of (A, K, C), i.e. eig(𝒜11) (eq. 6.12a), go. When None, re_max ∈ {-2, -4}
        with the abs_max of :data:`DEFAULT_OBSERVER_REGION` are tried.
    A22s_poles : tuple of float, optional
        Real, negative eigenvalues of the diagonal A22s of eq. 6.9b (p of them, or one value
        used p times); all :data:`DEFAULT_A22S_POLE` when None.
    B1_weight : float
        β of eq. C.16: weight of ‖ℬ1‖²/‖B‖² (K close to B) against the non-normality of 𝒜11.
    alpha : float
        α > 0 of G_l = SA + (α/2)S (eq. 6.22): s decays like exp(-α t / 2) (Lemma 6.1).
    delta : float, optional
        Boundary layer δ of eq. 2.33 in ν(e_y); when None the smallest δ keeping every
        linearised closed-loop pole within ``max_pole`` is used (with flight tuning: ``boundary_sigmas``).
        Given with flight tuning, the law flies the injection gain K_γ/δ in the boundary layer and
        ``info["flight_tuning"]["predicted"]`` is of that loop; the g the tuning reached from the start
        K_γ/δ is ``info["flight_tuning"]["tuned_injection_gain"]``.
    K_f, K_g, K_gamma : float
        Bounds of eq. 6.6 used by ρ = K_f‖y‖ + K_g‖u‖ + K_γ, K_γ = K_a + γ_o/‖K̃2‖ (§6.7).
    max_pole : float
        Bound on |λ| of the linearised closed loop (plant + compensator, boundary layer) [rad/s].
    seed : int
        Seed of the robust placements' multi-start.
    K : (n, p) array_like, optional
        A known uncertainty distribution matrix (§6.6); designed when None.
    K_s : (m, n-m) array_like, optional
        A given sliding gain (in the regular-form coordinates); designed when None.
    uncertainty : float
        Relative size f of the entry perturbations of A and B (±10 % by default) at which the
        candidate designs are compared (:func:`worst_direction_abscissa`).
    controller_hz : float
        Rate the law runs at [Hz] (zero-order hold): the flight tuning and the sampled-loop checks
        are made at it.
    flight_tuning : bool
        Refine K, K_s, A22s and the injection gain for flight (:mod:`flightsmc.smc.observer_tuning`)
        when the triple has a flight condition (a JSBSim linearisation); the thesis examples have none.
    turbulence : {"light", "moderate", "severe"}
        The turbulence the flight tuning designs for.
    output_scale : mapping, optional
        Acceptable RMS of each output in that turbulence (see
        :class:`~flightsmc.flight_tuning.FlightObjective`).
    tuning_evals : int
        Cost evaluations of the flight tuning's two stages (each restart adds half as many).
    tuning_restarts : int
        Times the tuning's last stage is restarted from its optimum with a fresh simplex
        (:func:`~flightsmc.flight_tuning.staged_search`).
    decay_rate : float, optional
        Least decay rate [1/s] of the tuned sampled loop (default
        :func:`~flightsmc.flight_tuning.tuning_decay_rate`: 0.02 with integral action, 0.01 without).
    effectiveness : tuple of float
        Input effectiveness factors the tuning scores the loop at (see
        :class:`~flightsmc.flight_tuning.FlightObjective`).
    tuning_plants : tuple of DesignTriple
        Linearisations of the same channel at the other flight points the design will fly (the same
        inputs and outputs, states that may add actuator lags, each with its flight condition): the
        tuning scores the one law on each of them as on the design triple, the costs added, so that
        gains good at the design point do not depart at another
        (:func:`~flightsmc.scenario.design_for` makes them from ``tuning_points``).
    complementary : mapping, optional
        Air-data outputs (``{"V": 0.1}``) the law reads through a complementary filter of that crossover
        [rad/s] (air data below it, inertial speed above: gusts are not chased); the design records it
        in ``info["complementary"]`` and the flight runners apply it.
    sensor_noise : mapping, optional
        RMS of the white noise on each measured output (``{"theta": 0.0005}``) that the flight tuning
        charges the law for (:class:`~flightsmc.flight_tuning.FlightObjective`). None: no noise (unlike the
        compensator, whose tuning charges :func:`~flightsmc.flight_tuning.default_sensor_noise`): a design that
        departs tuned noise-free can name that noise (the c172x's longitudinal channel, see the README).
    boundary_sigmas : float
        With flight tuning and ``delta`` unset, δ is this many times the predicted RMS of ‖σ‖ in the
        design turbulence (and K_γ = g δ keeps the tuned injection gain g): turbulence then stays in the
        boundary layer, where the tuned loop is the one that flies.
    """

    region: PoleRegion | None = None
    observer_region: PoleRegion | None = None
    A22s_poles: tuple[float, ...] | None = None
    B1_weight: float = 1.0
    alpha: float = 2.5
    delta: float | None = None
    K_f: float = 0.0
    K_g: float = 0.0
    K_gamma: float = 1.0
    max_pole: float = DEFAULT_MAX_POLE
    seed: int = 0
    K: Any = field(default=None, compare=False)
    K_s: Any = field(default=None, compare=False)
    uncertainty: float = 0.1
    controller_hz: float = 60.0

    def __post_init__(self) -> None:
        for name in ("B1_weight", "K_f", "K_g", "K_gamma", "uncertainty"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise DesignError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.alpha, (int, float)) and math.isfinite(self.alpha) and self.alpha > 0):
            raise DesignError(f"alpha must be > 0 (Lemma 6.1 needs a positive α), got {self.alpha!r}")
        if self.delta is not None and not (math.isfinite(self.delta) and self.delta > 0):
            raise DesignError(f"delta (boundary layer of eq. 2.33) must be > 0 or None, got {self.delta!r}")
        if not (math.isfinite(self.max_pole) or self.max_pole == math.inf) or not self.max_pole > 0:
            raise DesignError(f"max_pole must be > 0 rad/s, got {self.max_pole!r}")
        if not (isinstance(self.controller_hz, (int, float)) and math.isfinite(self.controller_hz)
                and 0 < self.controller_hz <= 10000):
            raise DesignError(f"controller_hz must be a rate in (0, 10000] Hz, got {self.controller_hz!r}")
        if not (isinstance(self.tuning_evals, int) and 0 <= self.tuning_evals <= 100000):
            raise DesignError(f"tuning_evals must be an integer in [0, 100000], got {self.tuning_evals!r}")
        check_tuning_extras(self)
        if self.A22s_poles is not None:
            poles = tuple(float(v) for v in np.atleast_1d(self.A22s_poles))
            if not poles or not all(math.isfinite(v) and v < 0 for v in poles):
                raise DesignError(f"A22s_poles must be negative real numbers, got {self.A22s_poles!r}")
            object.__setattr__(self, "A22s_poles", poles)






# --------------------------------------------------------------------------------------------
# Design
# --------------------------------------------------------------------------------------------


#: Range searched for the boundary layer δ when it is chosen automatically.
_DELTA_RANGE = (1e-6, 1e6)


def _pick_delta(excess: Any) -> float:
    """Smallest δ in :data:`_DELTA_RANGE` with excess(δ) <= 1 (bisection on log δ)."""
    d_min, d_max = _DELTA_RANGE
    hi = 1.0
    while excess(hi) > 1.0:
        hi *= 10.0
        if hi > d_max:
            raise DesignError(
                f"no boundary layer δ <= {d_max:g} keeps the linearised closed-loop poles within max_pole; "
                "lower K_gamma or raise max_pole"
            )
    lo = hi / 10.0
    while excess(lo) <= 1.0:
        if lo <= d_min:
            return d_min
        hi, lo = lo, lo / 10.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        if excess(mid) <= 1.0:
            hi = mid
        else:
            lo = mid
        if hi / lo < 1.001:
            break
    return hi


#: re_max of the sliding regions tried when ``options.region`` is None (abs_max of DEFAULT_REGION).
_SLIDING_RE_MAX = (-0.5, -1.0, -2.0)
#: re_max of the observer regions tried when ``options.observer_region`` is None.
_OBSERVER_RE_MAX = (-2.0, -4.0)





def design_observer(triple: DesignTriple, options: ObserverOptions | None = None) -> SMCDesign:
    """Observer-based dynamic output-feedback sliding-mode design of thesis Chapter 6.

    Parameters
    ----------
    triple : DesignTriple
        Plant (A, B, C) with m <= p < n (eq. 6.1), controllable and observable (A3), rank(CB) > 0
        (§6.6); D is ignored.
    options : ObserverOptions, optional

    When ``options.region`` (``observer_region``) is None, the sliding (observer) regions with
    re_max in :data:`_SLIDING_RE_MAX` (:data:`_OBSERVER_RE_MAX`) and the default abs_max are all
    designed and the combination with the smallest :func:`worst_direction_abscissa` of the
    linearised closed loop at ``options.uncertainty`` is kept, preferring those whose compensator
    is no faster than ``max_pole`` (``info["sampled_ok"]``) (``info["candidates"]`` lists
    them); a given region is used as is.

    Returns
    -------
    SMCDesign
        ``method="observer"`` with matrices ``K``, ``L``, ``A22s``, ``P2``, ``S``, ``K_s``, ``G_l``,
        ``T`` (T̃ of Prop. 6.1), ``T_r`` (regular form); gains ``alpha``, ``delta``, ``K_f``,
        ``K_g``, ``K_gamma``; ``sliding_poles`` = eig(A_c) of eq. 6.34; ``robustness`` = §4.6.2
        measures of A_c.

    Raises
    ------
    StructureError
        (A, B) uncontrollable, (A, C) unobservable, rank(CB) = 0, p < m or p = n, B or C rank
        deficient; a given K with rank(CK) < p or (A, K, C) not minimum phase.
    RegionError
        A region is invalid or cannot be reached.
    DesignError
        Lemma 6.2 fails on the design, no δ satisfies max_pole, K_g >= 1/‖(SB)⁻¹SK‖, or bad options.
    """
    t_start = time.perf_counter()
    opts = options or ObserverOptions()
    an = analyze(triple)
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    if not an.controllable:
        raise StructureError("(A, B) is not controllable (assumption A3 of §6.2): the sliding gain K_s needs "
                             "(A11, A12) controllable; remove uncontrollable states or add inputs")
    if not an.observable:
        raise StructureError("(A, C) is not observable (assumption A3 of §6.2): the compensator of eq. 6.14 "
                             "cannot reconstruct unobservable modes; use a minimal realisation or add outputs")
    if an.rank_CB == 0:
        raise StructureError("rank(CB)=0: the observer-based design needs rank(CB) > 0 (§6.6: the case "
                             "rank(CB)=0 may not be solved by this method); measure an output with relative "
                             "degree one, e.g. a rate")
    if p < m:
        raise StructureError(f"p={p} outputs < m={m} inputs: eq. 6.1 needs m <= p; drop inputs or add outputs")
    if p >= n:
        raise StructureError(f"p={p} outputs = n={n} states: eq. 6.1 needs p < n; with the whole state measured "
                             "use state feedback (or method='static' if the zeros allow)")
    if rank_tol(C) < p:
        raise StructureError(f"C has rank {rank_tol(C)} < p={p}: remove redundant outputs")
    rf = regular_form(A, B)
    if opts.K is not None:
        K_given = np.asarray(opts.K, float)
        if K_given.shape != (n, p):
            raise DesignError(f"options.K: expected shape {n}x{p} (n x p), got {'x'.join(map(str, K_given.shape))}")
    if opts.K_s is not None:
        K_s_given = np.asarray(opts.K_s, float)
        if K_s_given.shape != (m, n - m):
            raise DesignError(f"options.K_s: expected shape {m}x{n - m} (m x (n-m)), got "
                              f"{'x'.join(map(str, K_s_given.shape))}")
    slide_regions = [opts.region] if opts.region is not None else [
        PoleRegion(re_max=r, abs_max=DEFAULT_REGION.abs_max) for r in _SLIDING_RE_MAX]
    obs_regions = [opts.observer_region] if opts.observer_region is not None else [
        PoleRegion(re_max=r, abs_max=DEFAULT_OBSERVER_REGION.abs_max) for r in _OBSERVER_RE_MAX]
    if opts.K is not None:
        obs_regions = obs_regions[:1]
    if opts.K_s is not None:
        slide_regions = slide_regions[:1]
    for reg in slide_regions + obs_regions:
        reg.validate()

    # Step 1: K (assumption A4) and step 3: K_s (App. C.3) for each candidate region ----------
    K_cands: list[tuple[PoleRegion, np.ndarray, dict[str, Any]]] = []
    first_error: FlightSmcError | None = None
    for reg in obs_regions:
        if opts.K is not None:
            K_cands.append((reg, K_given, {"method": "given (§6.6)"}))
            continue
        try:
            K, k_info = design_uncertainty_distribution(A, B, C, reg, B1_weight=opts.B1_weight, seed=opts.seed)
            K_cands.append((reg, K, k_info))
        except RegionError as exc:
            first_error = first_error or exc
    Ks_cands: list[tuple[PoleRegion, np.ndarray, dict[str, Any]]] = []
    for reg in slide_regions:
        if opts.K_s is not None:
            Ks_cands.append((reg, K_s_given, {"method": "given"}))
            continue
        try:
            K_s, ks_info = refined_state_feedback(rf.A11, rf.A12, reg, seed=opts.seed, label="K_s")
            Ks_cands.append((reg, K_s, ks_info))
        except RegionError as exc:
            first_error = first_error or exc
    results = []
    for obs_region, K, k_info in K_cands:
        for region, K_s, ks_info in Ks_cands:
            try:
                results.append(_assemble(triple, an, rf, opts, region, obs_region, K, k_info, K_s, ks_info))
            except FlightSmcError as exc:
                first_error = first_error or exc
    if not results:
        assert first_error is not None
        raise first_error
    best = min(results, key=lambda d: (not d.info["sampled_ok"], d.info["worst_direction_abscissa"]))
    tuned = _flight_tuned(triple, an, rf, opts, best)
    if tuned is not None:
        results.append(tuned)
        best = tuned
    info = dict(best.info)
    if opts.complementary:
        info["complementary"] = {str(k): float(v) for k, v in opts.complementary.items()}
    if not info["compensator_stable"]:
        unstable = [complex(*z) for z in info["compensator_poles"] if z[0] >= 0]
        info.setdefault("warnings", []).append(
            f"the compensator's own dynamics are unstable (poles {format_complex(unstable, 3)}"
            "): no stable one was found for these regions and this rate; it flies only while the loop is closed")
    info["candidates"] = [
        {"region": d.info["region"], "observer_region": d.info["observer_region"],
         "elementwise_margin": d.info["elementwise_margin"],
         "worst_direction_abscissa": d.info["worst_direction_abscissa"]}
        for d in results]
    info["design_time_s"] = time.perf_counter() - t_start
    return SMCDesign(method=best.method, triple=best.triple, analysis=best.analysis, matrices=best.matrices,
                     gains=best.gains, sliding_poles=best.sliding_poles, robustness=best.robustness, info=info)


def _flight_tuned(triple: DesignTriple, an: Any, rf: RegularForm, opts: ObserverOptions,
                  first: SMCDesign) -> SMCDesign | None:
    """The first design refined for flight (:mod:`flightsmc.smc.observer_tuning`), or None when the
    triple has no flight condition or the tuning is off."""
    from dataclasses import replace

    from ..flight_tuning import has_flight_condition, plant_labels, tuning_problems
    from .observer_tuning import observer_loop, tune_observer

    if not opts.flight_tuning or opts.tuning_evals == 0 or (opts.K is not None and opts.K_s is not None):
        return None
    if not has_flight_condition(triple):
        return None  # a thesis example: the region-based design stands
    problem, others = tuning_problems(triple, opts)
    M, g = first.matrices, first.gains
    region = PoleRegion(**first.info["region"])
    obs_region = PoleRegion(**first.info["observer_region"])
    par, report = tune_observer(
        problem, rf, M["K"], M["K_s"], np.diag(M["A22s"]), g["K_gamma"] / g["delta"], alpha=opts.alpha,
        zero_re_max=obs_region.re_max if opts.observer_region is not None else -0.1,
        sliding_re_max=region.re_max if opts.region is not None else -0.2, max_pole=opts.max_pole,
        evals=opts.tuning_evals, restarts=opts.tuning_restarts, others=others)
    delta, K_gamma = opts.delta, opts.K_gamma
    K2P2 = (triple.C @ par.K).T @ par.P2
    if opts.delta is None:
        loop, _ = observer_loop(triple.A, triple.B, triple.C, par.K, par.L, par.S, par.G_l, par.G_nu, problem.T)
        delta, _ = problem.boundary_layer(loop, K2P2, -K2P2 @ triple.C, opts.boundary_sigmas)
        K_gamma = par.g * delta
    else:
        # δ and K_γ given: the law flies the injection gain K_γ/δ, not the tuning's g; the prediction is of
        # the loop that flies (the tuning's g is kept in the report).
        loop, _ = observer_loop(triple.A, triple.B, triple.C, par.K, par.L, par.S, par.G_l,
                                (K_gamma / delta) * K2P2, problem.T)
        report = report | {"predicted": problem.report(loop), "tuned_injection_gain": par.g}
    tuned_opts = replace(opts, delta=delta, K_gamma=K_gamma, A22s_poles=tuple(par.a22.tolist()))
    design = _assemble(triple, an, rf, tuned_opts, region, obs_region, par.K,
                       {"method": "flight tuning (observer_tuning) from " + first.info["K_choice"].get("method", "")},
                       par.K_s, {"method": "flight tuning (observer_tuning)"})
    info = dict(design.info)
    info["flight_tuning"] = report | {"delta_rule": f"delta = {opts.boundary_sigmas:g} x predicted RMS of ||sigma||"
                                      if opts.delta is None else "given"}
    if opts.tuning_plants:
        info["flight_tuning"]["plants"] = plant_labels(opts.tuning_plants)
    return replace(design, info=info)


def _assemble(triple: DesignTriple, an: Any, rf: RegularForm, opts: ObserverOptions, region: PoleRegion,
              obs_region: PoleRegion, K: np.ndarray, k_info: dict[str, Any], K_s: np.ndarray,
              ks_info: dict[str, Any]) -> SMCDesign:
    """Steps 2, 4 and 5 of the design for a chosen K and K_s (see :func:`design_observer`)."""
    A, B, C = triple.A, triple.B, triple.C
    n, m, p = triple.n, triple.m, triple.p
    k_info = dict(k_info)
    ocf = observer_canonical_form(A, B, C, K)
    K_zeros = invariant_zeros(A, K, C)
    bad = [z for z in K_zeros if z.real >= -ZERO_TOL]
    if bad:
        raise StructureError(
            "(A, K, C) is not minimum phase (assumption A4 of §6.2): zeros "
            + format_complex(bad)
            + "; choose K so that 𝒜11 of Proposition 6.1 is stable (or leave options.K unset)"
        )

    # Step 2: A22s, P2, L (eq. 6.9b, 6.11, 6.15) ----------------------------------------------
    a22 = opts.A22s_poles if opts.A22s_poles is not None else (DEFAULT_A22S_POLE,)
    if len(a22) == 1:
        a22 = a22 * p
    if len(a22) != p:
        raise DesignError(f"A22s_poles: expected 1 or p={p} values, got {len(a22)}")
    A22s = np.diag(np.asarray(a22, float))
    P2 = lyapunov_P2(A22s)
    L = observer_gain(ocf, A22s)
    obs_poles = np.sort_complex(np.linalg.eigvals(A - L @ C))
    if np.any(obs_poles.real >= 0):  # pragma: no cover - guaranteed by the construction
        raise DesignError(f"internal check failed: A - LC is not Hurwitz (eigenvalues {obs_poles})")

    # Step 3: S (eq. 6.27, 6.28) ----------------------------------------------------------
    A11s = rf.A11 - rf.A12 @ K_s
    comp_poles = np.sort_complex(np.linalg.eigvals(A11s))
    S = np.hstack([K_s, np.eye(m)]) @ rf.T_r
    G_l = S @ A + 0.5 * opts.alpha * S

    # Step 4: Lemma 6.2 on A_c (eq. 6.34) -----------------------------------------------------
    A_c, Gamma = augmented_closed_loop(ocf, rf, K, K_s)
    T_s = rf.T_r.T @ np.vstack([np.eye(n - m), -K_s])
    Y_map = np.hstack([C @ ocf.T1, C @ T_s])
    lemma = lemma_6_2(A_c, Gamma, Y_map, K_f=opts.K_f)
    if not lemma["holds"]:
        raise DesignError(
            f"Lemma 6.2 is violated: {lemma['failed']}; eig(𝒜11) = {np.round(ocf.zeros, 4).tolist()}, "
            f"eig(A11 - A12 K_s) = {np.round(comp_poles, 4).tolist()}. Give a K with (A, K, C) minimum phase "
            "and a K_s that stabilises (A11, A12), or lower K_f"
        )
    sliding_poles = np.sort_complex(np.linalg.eigvals(A_c))

    # Step 5: gains, δ and the linearised closed loop -----------------------------------------
    SB_inv = np.linalg.inv(S @ B)
    M = SB_inv @ S @ K
    M_norm = float(np.linalg.norm(M, 2))
    if opts.K_g * M_norm >= 1.0:
        raise DesignError(
            f"K_g={opts.K_g:g} violates K_g < 1/‖(SB)⁻¹SK‖ = {1.0 / M_norm:.4g}: ρ = K_f‖y‖ + K_g‖u‖ + K_γ "
            "(eq. 6.6) then has no finite solution for the u it produces; lower K_g"
        )
    K2T_P2 = ocf.K2.T @ P2

    def loop(delta: float) -> tuple[np.ndarray, np.ndarray]:
        return linearised_loop(A, B, C, K, L, S, G_l, (opts.K_gamma / delta) * K2T_P2)

    def speeds(delta: float) -> tuple[float, float]:
        cl, comp = loop(delta)
        return float(np.max(np.abs(np.linalg.eigvals(cl)))), float(np.max(np.abs(np.linalg.eigvals(comp))))

    cl_base, comp_base = speeds(math.inf)
    # The injection must keep the closed loop within max_pole, and must not make the compensator (the
    # dynamics a sampled controller integrates with y held) faster than max_pole, or more than 25 % faster
    # than the linear design already makes it.
    comp_cap = max(opts.max_pole, 1.25 * comp_base)

    def excess(delta: float) -> float:
        cl, comp = speeds(delta)
        return max(cl / opts.max_pole, comp / comp_cap)

    if opts.delta is None and opts.K_gamma == 0:
        delta, delta_source = 1.0, "K_gamma = 0: no injection at the origin, δ = 1 only scales ν away from it"
    elif opts.delta is None:
        if cl_base > opts.max_pole:
            raise DesignError(
                f"the linear closed loop already has a pole of |λ| = {cl_base:.4g} > max_pole={opts.max_pole:g} rad/s "
                "without injection (ν = 0); slow the regions (abs_max), A22s_poles or alpha, or raise max_pole"
            )
        delta = _pick_delta(excess)
        delta_source = (f"smallest δ with every linearised closed-loop pole |λ| <= max_pole={opts.max_pole:g} and the "
                        f"compensator no faster than {comp_cap:.4g} rad/s")

        def comp_abscissa(d: float) -> float:
            return float(np.max(np.linalg.eigvals(loop(d)[1]).real))

        if comp_abscissa(delta) >= 0 and comp_abscissa(_DELTA_RANGE[1]) < 0:
            # A stronger injection made the compensator's own dynamics unstable: take the smallest δ above that
            # keeps them stable (a stable compensator is chosen whenever one exists, issue 12).
            lo_d, hi_d = delta, _DELTA_RANGE[1]
            for _ in range(60):
                mid = math.sqrt(lo_d * hi_d)
                lo_d, hi_d = (lo_d, mid) if comp_abscissa(mid) < 0 else (mid, hi_d)
                if hi_d / lo_d < 1.001:
                    break
            delta = hi_d
            delta_source += "; raised to the smallest δ whose compensator is stable"
    else:
        delta = float(opts.delta)
        delta_source = "given"
        cl_speed = speeds(delta)[0]
        if cl_speed > opts.max_pole:
            raise DesignError(
                f"delta={delta:g} gives a linearised closed-loop pole of |λ| = {cl_speed:.4g} rad/s > "
                f"max_pole={opts.max_pole:g} (injection gain K_γ/δ = {opts.K_gamma / delta:.4g}); raise delta, lower "
                "K_gamma, or raise max_pole"
            )
    Acl, Acomp = loop(delta)
    cl_poles = np.sort_complex(np.linalg.eigvals(Acl))
    comp_self_poles = np.sort_complex(np.linalg.eigvals(Acomp))
    if np.any(cl_poles.real >= 0):
        raise DesignError(f"internal check failed: linearised closed loop not Hurwitz (poles {cl_poles})")
    bl_poles = np.sort_complex(np.linalg.eigvals(A22s - (opts.K_gamma / delta) * ocf.K2 @ K2T_P2))

    margin = elementwise_margin(A, B, Acl, n)
    G_nu = (opts.K_gamma / delta) * K2T_P2
    worst = worst_direction_abscissa(
        A, B, lambda Ap, Bp: linearised_loop(A, B, C, K, L, S, G_l, G_nu, A_p=Ap, B_p=Bp)[0], n, opts.uncertainty)
    measures = robustness_measures(A_c)
    unstable = [z for z in an.invariant_zeros if z.real >= -ZERO_TOL]
    T_rK = rf.T_r @ K
    p_prime = rank_tol(T_rK[: n - m]) if n > m else 0
    info = {
        "reason": an.reason,
        "unstable_zeros": complex_pairs(np.array(unstable, dtype=complex)) if unstable else [],
        "region": region.to_dict(),
        "observer_region": obs_region.to_dict(),
        "K_choice": {k: v for k, v in k_info.items() if k != "Lambda"},
        "K_zeros": complex_pairs(K_zeros),
        "A11_observer_poles": complex_pairs(ocf.zeros),
        "B1_script_norm": float(np.linalg.norm(ocf.B1, 2)),
        "p_prime": int(p_prime),
        "A_minus_LC_poles": complex_pairs(obs_poles),
        "A22s_poles": list(a22),
        "compensator_sliding_poles": complex_pairs(comp_poles),
        "K_s_choice": ks_info,
        "robustness_A11_observer": robustness_measures(ocf.A11).to_dict(),
        "robustness_A11s": robustness_measures(A11s).to_dict(),
        "lemma_6_2": lemma,
        "delta_source": delta_source,
        "injection_gain": opts.K_gamma / delta,
        "boundary_layer_poles": complex_pairs(bl_poles),
        "M_norm": M_norm,
        "K_g_limit": 1.0 / M_norm if M_norm > 0 else math.inf,
        "max_pole": opts.max_pole,
        "closed_loop_poles": complex_pairs(cl_poles),
        "fastest_pole": float(np.max(np.abs(cl_poles))),
        "compensator_poles": complex_pairs(comp_self_poles),
        "compensator_stable": bool(np.all(comp_self_poles.real < 0)),
        "compensator_fastest": float(np.max(np.abs(comp_self_poles))),
        "compensator_fastest_without_injection": comp_base,
        "sampled_ok": bool(np.max(np.abs(comp_self_poles)) <= opts.max_pole),
        "elementwise_margin": margin,
        "worst_direction_abscissa": worst,
        "uncertainty": opts.uncertainty,
        "A_c": A_c,
        "Gamma": Gamma,
    }
    return SMCDesign(
        method="observer",
        triple=triple,
        analysis=an.to_dict(),
        matrices={"K": K, "L": L, "A22s": A22s, "P2": P2, "S": S, "K_s": K_s, "G_l": G_l, "T": ocf.T,
                  "T_r": rf.T_r},
        gains={"alpha": opts.alpha, "delta": delta, "K_f": opts.K_f, "K_g": opts.K_g, "K_gamma": opts.K_gamma},
        sliding_poles=sliding_poles,
        robustness=measures.to_dict(),
        info=info,
    )
