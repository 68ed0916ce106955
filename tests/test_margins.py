"""Margins at the plant input of the sampled loop (flightsmc.margins): disk margins and effectiveness ranges.

Closed forms: the integrator ẋ = u under u = -k y sampled at T with a = kT has the loop L(z) = a/(z - 1),
S - 1/2 = (z - 1 - a) / (2 (z - 1 + a)), largest on the unit circle at z = -1, so the balanced disk is
α = 2(2 - a)/(2 + a), γ_max = (1 + α/2)/(1 - α/2) = 2/a: gain margin 20 log10(2/a) dB, and the disk's phase
margin acos((1 + γ_min γ_max)/(γ_min + γ_max)) = acos(4a/(a² + 4)). Its pole 1 - κa meets ρ ≤ b = exp(-σ_min T)
for (1 - b)/a ≤ κ ≤ (1 + b)/a: the effectiveness range. LQR state feedback with R = rI has ‖S‖ ≤ 1 (Kalman's
return-difference inequality), so its balanced disk is at least α = 2/3: 6.02 dB and 36.87° (Seiler, Packard
& Gahinet 2020), at each input and at all at once, and it tolerates any common gain in [1/2, ∞).
"""

from __future__ import annotations

import json
import math
import re
import warnings
from dataclasses import dataclass, replace

import control
import numpy as np
import pytest
from independent_loops import law_by_hand, plant_by_hand
from reference_systems import thesis_examples, thesis_triple

from flightsmc.cli import main
from flightsmc.errors import DesignError
from flightsmc.margins import EFFECTIVENESS_CAP, loop_margins, requirement_table, unmet
from flightsmc.methods import design
from flightsmc.sampled import DEFAULT_MIN_DECAY, design_loop
from flightsmc.smcdesign import SMCDesign, load_design
from flightsmc.triple import DesignTriple

EXAMPLES = sorted(thesis_examples())


@dataclass(frozen=True)
class StateFeedback:
    """u = -K y: a static linear law (ControlLaw protocol)."""

    K: np.ndarray
    n_xc: int = 0

    @property
    def m(self) -> int:
        return self.K.shape[0]

    @property
    def p(self) -> int:
        return self.K.shape[1]

    def u(self, y, xc=None):
        return -self.K @ y

    def s(self, y, xc=None):
        return np.zeros(self.m)

    def xc_dot(self, y, xc=None):
        return np.zeros(0)


def integrator_margins(k: float, hz: float) -> tuple[float, float, float, float]:
    """(gain margin dB, phase margin deg, lo, hi) of the sampled integrator loop in closed form."""
    a, b = k / hz, math.exp(-DEFAULT_MIN_DECAY / hz)
    return 20 * math.log10(2 / a), math.degrees(math.acos(4 * a / (a * a + 4))), (1 - b) / a, (1 + b) / a


def test_integrator_loop_in_closed_form():
    k, hz = 30.0, 60.0
    mg = loop_margins(DesignTriple(A=[[0.0]], B=[[1.0]], C=[[1.0]]), StateFeedback(np.array([[k]])), hz)
    gm, pm, lo, hi = integrator_margins(k, hz)
    for disk in (mg.loop_at_a_time["u1"], mg.simultaneous):
        assert disk.gain_db == pytest.approx(gm, abs=1e-6) and disk.phase_deg == pytest.approx(pm, abs=1e-6)
        assert disk.frequency_rad_s == pytest.approx(math.pi * hz, rel=1e-6)  # z = -1
    assert mg.common == pytest.approx((lo, hi), rel=1e-5)
    assert mg.per_input["u1"] == pytest.approx((lo, hi), rel=1e-5)
    # Conservative side: each bound is one the loop meets.
    assert lo <= mg.common[0] and mg.common[1] <= hi


def test_decoupled_integrators_per_input_common_and_simultaneous():
    k, hz = np.array([30.0, 15.0]), 60.0  # upper bounds 4 and 8, inside the cap
    plant = DesignTriple(A=np.zeros((2, 2)), B=np.eye(2), C=np.eye(2), inputs=("fast", "slow"))
    mg = loop_margins(plant, StateFeedback(np.diag(k)), hz)
    ref = {name: integrator_margins(ki, hz) for name, ki in zip(plant.inputs, k, strict=True)}
    for name, (gm, pm, lo, hi) in ref.items():
        assert mg.loop_at_a_time[name].gain_db == pytest.approx(gm, abs=1e-6)
        assert mg.loop_at_a_time[name].phase_deg == pytest.approx(pm, abs=1e-6)
        assert mg.per_input[name] == pytest.approx((lo, hi), rel=1e-5)
    # All at once: the smaller disk; a common factor must suit both loops.
    assert mg.simultaneous.gain_db == pytest.approx(min(r[0] for r in ref.values()), abs=1e-3)
    assert mg.common == pytest.approx((max(r[2] for r in ref.values()), min(r[3] for r in ref.values())), rel=1e-5)


def test_bounds_at_the_cap_are_the_cap():
    # ẋ = -x + u, u = -0.1 y: stable open loop (κ = 0 meets the requirement) and instability only for
    # κ above about 2/(0.1 T) = 1200.
    mg = loop_margins(DesignTriple(A=[[-1.0]], B=[[1.0]], C=[[1.0]]), StateFeedback(np.array([[0.1]])), 60.0)
    assert mg.common == EFFECTIVENESS_CAP and mg.per_input["u1"] == EFFECTIVENESS_CAP
    assert mg.robustness()["effectiveness_range"]["cap"] == list(EFFECTIVENESS_CAP)


def test_a_loop_that_fails_has_no_margin():
    mg = loop_margins(DesignTriple(A=[[0.0]], B=[[1.0]], C=[[1.0]]), StateFeedback(np.array([[150.0]])), 60.0)
    assert not mg.meets_requirement and mg.spectral_radius == pytest.approx(1.5)  # pole 1 - 2.5
    assert (mg.loop_at_a_time["u1"].gain_db, mg.simultaneous.phase_deg) == (0.0, 0.0)
    assert all(math.isnan(v) for v in mg.common)


def python_control_margins(d_or_parts, hz: float):
    """(per input (gm, pm), simultaneous (gm, pm)) of the sampled loop built with python-control:
    plant (A, B, C) held by control.c2d, the law as a discrete state-space K(z) (y to u), L = -K P at the
    input, each loop broken with the others closed by control.feedback, on a dense grid to Nyquist."""
    A, B, C, law = d_or_parts
    T = 1.0 / hz
    A_c, B_c, C_c, D_c = law
    P = control.c2d(control.ss(A, B, C, np.zeros((C.shape[0], B.shape[1]))), T, method="zoh")
    K = control.ss(A_c, B_c, C_c, D_c, dt=T) if A_c.size else control.ss([], [], [], D_c, dt=T)
    L = -K * P
    m = B.shape[1]
    omega = np.geomspace(1e-3, math.pi * hz * (1 - 1e-9), 6000)
    per = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(m):
            others = np.diag([0.0 if j == i else 1.0 for j in range(m)])
            Li = control.feedback(L, control.ss([], [], [], others, dt=T))[i, i]
            per.append(control.disk_margins(Li, omega)[1:])
        both = control.disk_margins(L, omega)[1:]
    return per, both


def test_lqr_state_feedback_has_the_guaranteed_disk_and_matches_python_control():
    tr = thesis_triple("thesis-4.9.2")
    K, _, _ = control.lqr(tr.A, tr.B, np.diag([10.0, 1.0, 1.0, 0.1]), np.eye(2), method="scipy")
    plant = DesignTriple(A=tr.A, B=tr.B, C=np.eye(4))
    hz = 2000.0  # near the continuous loop the guarantee is about
    mg = loop_margins(plant, StateFeedback(K), hz)
    for disk in (*mg.loop_at_a_time.values(), mg.simultaneous):
        assert disk.gain_db >= 20 * math.log10(2.0) - 0.05 and disk.phase_deg >= 36.87 - 0.5
    assert mg.common[0] <= 0.5 and mg.common[1] == EFFECTIVENESS_CAP[1]  # any common gain in [1/2, inf)
    per, both = python_control_margins((tr.A, tr.B, np.eye(4), (np.zeros((0, 0)), np.zeros((0, 4)),
                                                                 np.zeros((2, 0)), -K)), hz)
    for (gm, pm), disk in zip(per, mg.loop_at_a_time.values(), strict=True):
        assert disk.gain_db == pytest.approx(gm, abs=0.02) and disk.phase_deg == pytest.approx(pm, abs=0.1)
    assert mg.simultaneous.gain_db == pytest.approx(both[0], abs=0.02)
    assert mg.simultaneous.phase_deg == pytest.approx(both[1], abs=0.1)


def test_spinning_body_multiloop_disk_of_the_published_example():
    # MathWorks' diskmargin example (also python-control's docstring): P = ss([0 10; -10 0], I, [1 10; -10 1], 0)
    # under C = [1 -2; 0 1]; at the plant output L = P C, loop-at-a-time disks 2 (GM inf, PM 90 deg) and the
    # multiloop disk between 0.3754 and 0.3762 (GM [0.6839, 1.4621], PM 21.26 deg). Here that loop is the
    # plant-input loop of the plant (A, B C, C) under u = -y, sampled fast enough to be nearly continuous.
    a, c = np.array([[0.0, 10.0], [-10.0, 0.0]]), np.array([[1.0, 10.0], [-10.0, 1.0]])
    plant = DesignTriple(A=a, B=np.array([[1.0, -2.0], [0.0, 1.0]]), C=c)
    mg = loop_margins(plant, StateFeedback(np.eye(2)), 20000.0)
    assert 0.3754 - 1e-4 <= mg.simultaneous.alpha <= 0.3762 + 1e-4
    assert 20 * math.log10(1.4621) - 0.01 <= mg.simultaneous.gain_db <= 20 * math.log10(1.4634) + 0.01
    assert mg.simultaneous.phase_deg == pytest.approx(21.26, abs=0.1)
    for disk in mg.loop_at_a_time.values():
        assert disk.alpha >= 1.99 and disk.phase_deg >= 89.0 and disk.gain_db >= 40.0


@pytest.mark.parametrize("eid", EXAMPLES)
def test_design_margins_match_an_independently_built_loop(eid, thesis_designs):
    d = thesis_designs[eid]
    tr = d.triple
    per, both = python_control_margins((tr.A, tr.B, tr.C, law_by_hand(d, 1 / 60.0)), 60.0)
    dm = d.robustness["disk_margin"]
    for (gm, pm), name in zip(per, tr.inputs, strict=True):
        assert dm["loop_at_a_time"][name]["gain_db"] == pytest.approx(gm, abs=0.02)
        assert dm["loop_at_a_time"][name]["phase_deg"] == pytest.approx(pm, abs=0.1)
    assert dm["simultaneous"]["gain_db"] == pytest.approx(both[0], abs=0.02)
    assert dm["simultaneous"]["phase_deg"] == pytest.approx(both[1], abs=0.1)
    # The plant ZOH of flightsmc.sampled is scipy's.
    Phi, Gam = plant_by_hand(d, 60.0)
    loop = design_loop(d, 60.0)
    np.testing.assert_allclose(loop.Phi, Phi, atol=1e-12)
    np.testing.assert_allclose(loop.Gamma, Gam, atol=1e-12)


@pytest.mark.parametrize("eid", EXAMPLES)
def test_real_gain_ranges_hold_the_disk_gain_ranges(eid, thesis_designs):
    # A disk margin covers complex perturbations, so it is never wider than the real factors tolerated:
    # [10^(-GM/20), 10^(GM/20)] inside the effectiveness range, per input and all at once.
    rob = thesis_designs[eid].robustness
    dm, er = rob["disk_margin"], rob["effectiveness_range"]
    pairs = [(dm["loop_at_a_time"][k], er["per_input"][k]) for k in er["per_input"]]
    for disk, (lo, hi) in [*pairs, (dm["simultaneous"], er["common"])]:
        g = 10 ** (disk["gain_db"] / 20)
        assert lo <= (1 / g) * (1 + 1e-3) and hi >= g * (1 - 1e-3), (disk, lo, hi)


def test_robustness_round_trips_through_strict_json(thesis_designs, tmp_path):
    d = thesis_designs["thesis-6.7.2"]
    path = d.save(tmp_path / "d.json")
    text = path.read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    back = load_design(path)
    assert back.robustness == d.robustness
    assert set(back.robustness["disk_margin"]["loop_at_a_time"]) == set(d.triple.inputs)
    assert back.info["sampled"]["spectral_radius"] == d.info["sampled"]["spectral_radius"]
    # Non-finite numbers: an infinite gain margin, the NaN range of a loop that fails.
    rob = dict(d.robustness)
    rob["disk_margin"] = {**rob["disk_margin"], "simultaneous": {"gain_db": math.inf, "phase_deg": 90.0}}
    rob["effectiveness_range"] = {**rob["effectiveness_range"], "common": [math.nan, -math.inf]}
    data = replace(d, robustness=rob).to_dict()
    text = json.dumps(data, allow_nan=False)
    again = SMCDesign.from_dict(json.loads(text))
    assert again.robustness["disk_margin"]["simultaneous"]["gain_db"] == math.inf
    lo, hi = again.robustness["effectiveness_range"]["common"]
    assert math.isnan(lo) and hi == -math.inf
    assert again.to_dict()["robustness"] == data["robustness"]
    data["robustness"]["K_W"] = "big"
    with pytest.raises(DesignError, match=r"robustness.K_W: expected a number"):
        SMCDesign.from_dict(data)


def test_unmet_names_each_shortfall():
    rob = {"disk_margin": {"loop_at_a_time": {"elevator": {"gain_db": 5.0, "phase_deg": 50.0},
                                              "throttle": {"gain_db": 9.0, "phase_deg": 60.0}},
                           "simultaneous": {"gain_db": 6.0, "phase_deg": 44.0}},
           "effectiveness_range": {"common": [0.4, 2.0], "per_input": {"elevator": [0.5, 1.5],
                                                                        "throttle": [0.6, 10.0]}}}
    assert unmet(rob) == ["elevator: gain margin 5 dB < 6 dB", "all inputs at once: phase margin 44 deg < 45 deg",
                          "throttle: effectiveness range [0.6, 10] does not hold [0.5, 1.5]"]


def test_requirement_table_gives_each_figure_and_whether_it_is_met():
    rob = {"disk_margin": {"loop_at_a_time": {"elevator": {"gain_db": 5.0, "phase_deg": 50.0}},
                           "simultaneous": {"gain_db": 6.0, "phase_deg": 44.0}},
           "effectiveness_range": {"common": [0.4, 2.0], "per_input": {"elevator": [0.5, 1.5]}}}
    rows = {r["requirement"]: r for r in requirement_table(rob)}
    assert {k: (r["value"], r["bound"], r["unit"], r["met"]) for k, r in rows.items()} == {
        "elevator: gain margin": (5.0, 6.0, "dB", False), "elevator: phase margin": (50.0, 45.0, "deg", True),
        "all inputs at once: gain margin": (6.0, 6.0, "dB", True),
        "all inputs at once: phase margin": (44.0, 45.0, "deg", False),
        "elevator: effectiveness range": ([0.5, 1.5], [0.5, 1.5], "", True)}
    assert requirement_table({}) == []


def _thesis_671_file(tmp_path):
    e = thesis_examples()["thesis-6.7.1"]
    path = tmp_path / "t.json"
    path.write_text(json.dumps({"format": "flightsmc.triple/1", "A": e["A"], "B": e["B"], "C": e["C"]}))
    return path


def test_design_below_its_requirements_is_refused_and_nothing_is_written(tmp_path, capsys):
    """The thesis §6.7.1 observer design with the defaults has about 2 dB of gain margin: exit 2, one line on stderr
    naming the first shortfall with its figure, no design file; the report is still printed."""
    rc = main(["design", str(_thesis_671_file(tmp_path)), "-o", str(tmp_path / "d.json")])
    captured = capsys.readouterr()
    assert rc == 2 and not (tmp_path / "d.json").exists()
    assert captured.err.count("\n") == 1
    assert re.search(r"below its requirements: u1: gain margin [0-9.]+ dB < 6 dB \(and \d+ more", captured.err)
    assert "--accept-unmet" in captured.err and "MIL-F-9490D 6 dB / 45 deg" in captured.out


def test_design_command_prints_the_margin_block(tmp_path, capsys):
    path = _thesis_671_file(tmp_path)
    assert main(["design", str(path), "--accept-unmet", "-o", str(tmp_path / "d.json")]) == 0
    out = capsys.readouterr().out
    d = load_design(tmp_path / "d.json")
    dm = d.robustness["disk_margin"]["loop_at_a_time"]["u1"]
    assert "margins at the plant input" in out and "all at once" in out
    assert f"GM {dm['gain_db']:6.3g} dB  PM {dm['phase_deg']:6.3g} deg" in out
    assert "MIL-F-9490D 6 dB / 45 deg and effectiveness 0.5-1.5: not met" in out  # the 6.7.1 observer: ~2 dB
    rows = d.info["requirements"]  # written with --accept-unmet: the file says what is not met
    assert [r["text"] for r in rows if r["hard"] and not r["met"]] == unmet(d.robustness)
    assert "below its requirements" in out


@pytest.mark.jsbsim
def test_f16_static_design_margins_are_in_its_design_json(tmp_path):
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    d = design(linearise(tp, "longitudinal_att"), "static", region="re_max=-1,abs_max=10", delta=0.3)
    back = load_design(d.save(tmp_path / "d.json"))
    assert set(back.robustness["disk_margin"]["loop_at_a_time"]) == {"elevator", "throttle"}
    tr = d.triple
    per, both = python_control_margins((tr.A, tr.B, tr.C, law_by_hand(d, 1 / 60.0)), 60.0)
    for (gm, _), name in zip(per, tr.inputs, strict=True):
        assert back.robustness["disk_margin"]["loop_at_a_time"][name]["gain_db"] == pytest.approx(gm, abs=0.02)
