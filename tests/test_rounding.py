"""A design is the same design on any machine: the linearisation moved by a relative 1e-9 (what another processor's
rounding or BLAS kernel does to it) moves its flown figures by no more than the tolerances below.

Two sets. The region-based designs of the thesis examples whose searches converge (§4.9.2 static, §6.7.1
observer) and the untuned static design of the c172x's lateral channel are held to tight tolerances. Every shipped
scenario's design, made as the scenario makes it (trimmed and linearised at its design point and at its tuning
points, every linearisation perturbed), is held to tolerances stated against its requirements: the predicted RMS of
each output against its acceptable RMS, each input's kσ excursion and 2σ rate against its headroom and rate limit,
the disk phase margin in degrees and the slowest decay rate of the loop (the flight tunings' search compares costs
with a tolerance from a start on a grid, :mod:`flightsmc.search`). Not covered: the §5.5.1 compensator
(Nelder–Mead on K(W)) and the §6.7.2 observer (Levenberg–Marquardt stopped on its budget along a family of equally
normal closed loops).
"""

import dataclasses
import math

import numpy as np
import pytest
from reference_systems import thesis_triple

import flightsmc.flight.linearise
from flightsmc.catalogue import load_scenario, scenario_names
from flightsmc.methods import design

#: Relative move of each sliding pole and of each predicted RMS; absolute move of the sampled spectral radius and
#: of the simultaneous disk phase margin [deg].
POLE_RTOL, RMS_RTOL, RHO_ATOL, PM_ATOL = 1e-5, 1e-4, 1e-8, 0.01

#: Scenario designs: move of each predicted output RMS as a fraction of its acceptable RMS, of each input's kσ/headroom
#: and 2σ-rate/limit (fractions of the limit), of the disk phase margin [deg], and relative move of the slowest decay
#: rate of the sampled loop.
REQUIREMENT_FRACTION, LIMIT_FRACTION, SCENARIO_PM_DEG, DECAY_RTOL = 0.05, 0.05, 2.0, 0.1
#: [1/s]: the decay rate's tolerance is DECAY_RTOL of the larger of its magnitude and this.
MIN_DECAY = 0.01


def _perturbed(triple, seed: int, eps: float = 1e-9):
    rng = np.random.default_rng(seed)
    scale = lambda M: M * (1.0 + eps * rng.standard_normal(M.shape))  # noqa: E731
    return dataclasses.replace(triple, A=scale(triple.A), B=scale(triple.B), C=scale(triple.C))


def _figures(d):
    """Sliding poles, the tuning's predicted RMS (none for a design without flight tuning), the sampled spectral
    radius and the simultaneous disk phase margin at the plant input (every verified design has the last two)."""
    poles = np.sort_complex(np.asarray(d.sliding_poles))
    pred = d.info.get("flight_tuning", {}).get("predicted") or {}
    rms = {f"{kind}:{signal}": v for kind in ("outputs", "inputs", "input_rates")
           for signal, v in pred.get("rms", {}).get(kind, {}).items()}
    pm = d.robustness["disk_margin"]["simultaneous"]["phase_deg"]
    return poles, rms, d.info["sampled"]["spectral_radius"], pm


def _c172x_lateral():
    from flightsmc.flight.trim import trim

    return flightsmc.flight.linearise.linearise(trim("c172x", "vc_kts=100,alt_ft=3000"), "lateral_full")


CASES = {
    "thesis 4.9.2 static": (lambda: thesis_triple("thesis-4.9.2"), "auto", {}),
    "thesis 6.7.1 observer": (lambda: thesis_triple("thesis-6.7.1"), "auto", {}),
    # Every output measured (rank C̃1 = n - m): the working triple is placed exactly normal with a double pole, which
    # the first design keeps (a polish that walks a repeated pole onto the region's boundary splits it by the square
    # root of the rounding: 1e-2 here).
    "c172x lateral static, untuned": (_c172x_lateral, "auto", {"region": "re_max=-0.6,abs_max=6",
                                                               "flight_tuning": False}),
}


@pytest.mark.parametrize("case", CASES)
def test_a_design_does_not_hinge_on_rounding(case):
    make, method, options = CASES[case]
    nominal = _figures(design(make(), method, **options))
    for seed in (1, 2):
        poles, rms, rho, pm = _figures(design(_perturbed(make(), seed), method, **options))
        np.testing.assert_allclose(poles, nominal[0], rtol=POLE_RTOL, err_msg=f"{case}: sliding poles moved")
        assert rms.keys() == nominal[1].keys()
        for k, v in rms.items():
            assert v == pytest.approx(nominal[1][k], rel=RMS_RTOL), f"{case}: predicted RMS of {k} moved"
        assert abs(rho - nominal[2]) <= RHO_ATOL, f"{case}: sampled spectral radius moved"
        assert abs(pm - nominal[3]) <= PM_ATOL, f"{case}: disk phase margin moved"


def _scenario_design(name: str):
    """The scenario's design as its script makes it (every scenario has a ``SPEC`` or a ``design()``)."""
    from flightsmc.scenario import design_scenario

    module = load_scenario(name)
    return design_scenario(module.SPEC)[3] if hasattr(module, "SPEC") else module.design()[0]


def _requirement_figures(d) -> dict[str, tuple[float, float]]:
    """The figures of the module notes, each with its tolerance (the loop-shaping design of Chapter 7 has no sampled
    check or disk margin yet: its continuous closed-loop poles and its H∞ γ stand in)."""
    out = {}
    if "disk_margin" in d.robustness:
        out["phase margin"] = d.robustness["disk_margin"]["simultaneous"]["phase_deg"], SCENARIO_PM_DEG
    if "sampled" in d.info:
        decay = -math.log(d.info["sampled"]["spectral_radius"]) * d.info["sampled"]["hz"]
    else:
        decay = -max(complex(*p).real for p in d.info["closed_loop_poles"])
    out["slowest decay"] = decay, DECAY_RTOL * max(abs(decay), MIN_DECAY)
    if "gamma" in d.info:
        out["H-infinity gamma"] = d.info["gamma"], DECAY_RTOL * d.info["gamma"]
    pred = d.info.get("flight_tuning", {}).get("predicted") or {}
    if "rms" in pred:
        rms, scales = pred["rms"], pred["scales"]
        for y, v in rms["outputs"].items():
            out[f"RMS of {y}"] = v, REQUIREMENT_FRACTION * scales["outputs"][y]
        for u, v in rms["inputs"].items():
            out[f"{u} kσ/headroom"] = scales["limit_sigmas"] * v / scales["headroom"][u], LIMIT_FRACTION
        for u, v in rms["input_rates"].items():
            out[f"{u} 2σ rate/limit"] = 2 * v / scales["rate_limit"][u], LIMIT_FRACTION
    return out


SCENARIOS = [n for n in scenario_names() if n != "thesis_static_linear"]  # that one is thesis 4.9.2, above


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_a_shipped_scenario_does_not_hinge_on_rounding(name, monkeypatch):
    nominal = _requirement_figures(_scenario_design(name))
    linearise = flightsmc.flight.linearise.linearise
    monkeypatch.setattr(flightsmc.flight.linearise, "linearise",
                        lambda *a, **k: _perturbed(linearise(*a, **k), seed=1))
    moved = _requirement_figures(_scenario_design(name))
    assert moved.keys() == nominal.keys()
    far = {k: (nominal[k][0], moved[k][0]) for k in nominal if not abs(moved[k][0] - nominal[k][0]) <= nominal[k][1]}
    assert not far, (f"{name}: figures moved by more than their tolerance under a 1e-9 linearisation "
                     f"(nominal, moved): {far}")
