"""Flight tuning of the LQG and LQI baselines: Bryson's scales from the requirements, then the same tuner.

A baseline given each output's acceptable RMS as Bryson's ȳ tracks tightly but rides its actuators' limits
(the main job's LQI on the throttle's, 50-75 % of the steps); given the default scales it meets no stated
requirement in particular. Here the baseline is held to what the sliding-mode designs are held to: ȳ_i and ū_j
start from the requirements (ȳ = each output's acceptable RMS, ū = each input's headroom over k, the σ its kσ
excursion may use) and are refined by the flight tunings' search (:func:`~flightsmc.flight_tuning.staged_search`)
on the flight cost of :class:`~flightsmc.flight_tuning.TuningProblem` — turbulence response against the
acceptable RMS, kσ excursion and 2σ rate against headroom and rate limit, disk margin, decay, the degraded
plants and the other flight points — so that every comparison is of two laws tuned to the same score. The
parameters are log(ȳ/ȳ₀) and log(ū/ū₀); the default Bryson scales are a start and are kept when the search
ends above them, so the tuned baseline scores no worse than the untuned one.

The law as the tuning scores it (error coordinates, x_c = x̄ the a-priori estimate, y = [y_plant; z] with the
integrals z of an LQI appended):

    x̂ = (I - L_c C) x̄ + L_c y_plant,   u = -K x̂ - K_i z,   x̄⁺ = (Φ - Γ K) x̂ - Γ K_i z.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .baseline import LQGOptions, input_scales, lqi_gains, output_scales
from .errors import DesignError
from .flight_tuning import INFEASIBLE, plant_labels, plant_set_cost, staged_search, tuning_problems
from .gusts import DiscreteLoop
from .integral import augment
from .triple import DesignTriple

__all__ = ["baseline_loop", "tune_baseline"]

#: Largest |log| of a scale's ratio to its start the search explores (a factor of e^8 ≈ 3000).
MAX_LOG_RATIO = 8.0


def baseline_loop(gains: dict[str, Any], C: np.ndarray, T: float) -> DiscreteLoop:
    """The baseline law of the module notes as a sampled controller (``gains`` from
    :func:`~flightsmc.baseline.lqi_gains`; ``C`` the plant's output matrix)."""
    K, K_i, L_c, Phi, Gamma = (gains[k] for k in ("K", "K_i", "L_c", "Phi", "Gamma"))
    n = Phi.shape[0]
    M = Phi - Gamma @ K
    E = np.eye(n) - L_c @ C
    return DiscreteLoop(H_x=M @ E, H_y=np.hstack([M @ L_c, -Gamma @ K_i]), C_u=-K @ E,
                        D_u=np.hstack([-K @ L_c, -K_i]), T=T)


def tune_baseline(triple: DesignTriple, opts: LQGOptions, outs: Sequence[str]) -> tuple[LQGOptions, dict[str, Any]]:
    """The baseline's options with ``output_scale`` and ``input_scale`` tuned for flight (module notes), and the
    tuning's report (``cost_initial``, ``cost``, ``evaluations``, the scales, the predicted response).

    Raises
    ------
    DesignError
        If no scales give a stabilising design.
    """
    outs = tuple(outs)
    scored = augment(triple, outs) if outs else triple
    plants = tuple(augment(t, outs) for t in opts.tuning_plants) if outs else tuple(opts.tuning_plants)
    problem, others = tuning_problems(scored, dataclasses.replace(opts, tuning_plants=plants))
    y0 = problem.y_scale[: triple.p]  # the acceptable RMS (stated, or a quarter of the unit's typical command)
    u0 = problem.headroom / opts.limit_sigmas
    T = 1.0 / opts.controller_hz

    def scaled(x: np.ndarray) -> LQGOptions:
        ys, us = y0 * np.exp(x[: triple.p]), u0 * np.exp(x[triple.p:])
        return dataclasses.replace(opts, flight_tuning=False,
                                   output_scale=dict(zip(triple.outputs, ys.tolist(), strict=True)),
                                   input_scale=dict(zip(triple.inputs, us.tolist(), strict=True)))

    def cost(x: np.ndarray, factors: tuple[float, ...] | None = None, manoeuvre: bool = False) -> float:
        if not np.all(np.isfinite(x)) or np.any(np.abs(x) > MAX_LOG_RATIO):
            return INFEASIBLE
        try:
            loop = baseline_loop(lqi_gains(triple, scaled(x), outs), triple.C, T)
        except (DesignError, np.linalg.LinAlgError):
            return INFEASIBLE
        return plant_set_cost((problem, *others), [loop], factors=factors, manoeuvre=manoeuvre)

    bryson = np.concatenate([np.log(output_scales(triple) / y0), np.log(input_scales(triple) / u0)])
    starts = [bryson, np.zeros(triple.p + triple.m)]
    starts += [np.concatenate([np.full(triple.p, a), np.zeros(triple.m)]) for a in (math.log(4.0), math.log(16.0))]
    flown = problem.manoeuvre is not None
    x, report = staged_search(cost, starts, opts.tuning_evals, restarts=opts.tuning_restarts,
                              scale=np.ones(triple.p + triple.m), manoeuvre=flown)
    J_bryson = cost(bryson, None, flown)
    if J_bryson < INFEASIBLE and (report["cost"] is None or J_bryson < cost(x, None, flown)):
        x, report = bryson, report | {"cost": J_bryson, "kept": "the default Bryson scales scored lower"}
    if report["cost"] is None and report["cost_nominal"] >= INFEASIBLE:
        raise DesignError(f"the {'lqi' if outs else 'lqg'} flight tuning found no scales whose sampled loop decays at "
                          f"{problem.objective.decay_rate:g} 1/s or faster at {opts.controller_hz:g} Hz")
    tuned = scaled(x)
    loop = baseline_loop(lqi_gains(triple, tuned, outs), triple.C, T)
    report = report | {"output_scale": dict(tuned.output_scale), "input_scale": dict(tuned.input_scale),
                       "predicted": problem.report(loop)}
    if opts.tuning_plants:
        report["plants"] = plant_labels(opts.tuning_plants)
    return tuned, report
