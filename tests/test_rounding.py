"""A design is the same design on any machine: the linearisation moved by a relative 1e-9 (what another processor's
rounding or BLAS kernel does to it) moves its flown figures by no more than the tolerances below.

Covered: the region-based designs of the thesis examples whose searches converge (§4.9.2 static, §6.7.1 observer).
Not yet covered, because they still move: the flight-tuned designs (Nelder–Mead and Powell searches that stop on
their evaluation budget), the §5.5.1 compensator (Nelder–Mead on K(W)) and the §6.7.2 observer (Levenberg–Marquardt
stopped on its budget along a family of equally normal closed loops).
"""

import dataclasses

import numpy as np
import pytest
from reference_systems import thesis_triple

from flightsmc.methods import design

#: Relative move of each sliding pole and of each predicted RMS; absolute move of the sampled spectral radius and
#: of the simultaneous disk phase margin [deg].
POLE_RTOL, RMS_RTOL, RHO_ATOL, PM_ATOL = 1e-5, 1e-4, 1e-8, 0.01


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


CASES = {
    "thesis 4.9.2 static": (lambda: thesis_triple("thesis-4.9.2"), "auto", {}),
    "thesis 6.7.1 observer": (lambda: thesis_triple("thesis-6.7.1"), "auto", {}),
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
