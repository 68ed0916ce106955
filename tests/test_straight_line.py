"""The straight-line form of the runtime laws (flightsmc.straight_line): the sampled loop's fast path
(Controller.list_stepper) is the numpy law (Controller.step, two-stage Heun with y held, the clipped hook)
to round-off, for every law that has one and for integral action around each."""

import dataclasses

import numpy as np
import pytest
from reference_systems import f16_longitudinal_att, thesis_triple

from flightsmc.methods import design
from flightsmc.smc.laws import Controller
from flightsmc.smc.observer import ObserverSMCLaw
from flightsmc.straight_line import Lin, Prod, Program, period_program, python_function

T = 1.0 / 60.0
STATIC = {"region": "re_max=-0.5,abs_max=10", "delta": 0.3, "flight_tuning": False}
#: Round-off bound: the two paths sum the same terms in different orders (and the fast path drops matrix
#: entries below 1e-13 of their matrix's largest); measured about 3e-13 of each signal's peak.
RTOL = 1e-10

CASES = {
    "static": ("static", STATIC),
    "compensator": ("compensator", {"compensator_order": 1, "flight_tuning": False}),
    "observer": ("observer", {"flight_tuning": False}),
    "static+integral": ("static", STATIC | {"integral": "theta,V"}),
    "compensator+integral": ("compensator", {"compensator_order": 1, "flight_tuning": False, "integral": "theta"}),
    "observer+integral": ("observer", {"flight_tuning": False, "integral": "theta,V"}),
}


@pytest.fixture(scope="module")
def laws():
    f16 = f16_longitudinal_att()
    return {name: design(f16, method, **options).law() for name, (method, options) in CASES.items()}


def _side_by_side(law, *, steps=400, seed=0, clip_every=5):
    """Both paths fed the same y (and the same clipped excess every few steps): peak |difference| of u, s
    and the state over the peak of each."""
    rng = np.random.default_rng(seed)
    slow, fast = Controller(law, T), Controller(law, T)
    stepper = fast.list_stepper()
    scale = np.array([0.05, 5.0, 0.05][: law.p] + [0.05] * max(0, law.p - 3))
    out = {k: [[], []] for k in ("u", "s", "xc")}
    feed = 0.0  # the largest value s is a combination of (s = S x_c or F y): its round-off scale
    for k in range(steps):
        y = rng.normal(size=law.p) * scale
        feed = max(feed, float(np.max(np.abs(y))), float(np.max(np.abs(slow.xc), initial=0.0)))
        u1, s1 = slow.step(y)
        u2, s2 = stepper(y.tolist())
        if k % clip_every == 0:
            excess = rng.normal(size=law.m) * 0.02
            slow.clipped(excess)
            fast.clipped(excess.tolist())
        for key, a, b in (("u", u1, u2), ("s", s1, s2), ("xc", slow.xc, fast.xc)):
            out[key][0].append(np.asarray(a, float))
            out[key][1].append(np.asarray(b, float))
    errs = {}
    for key, (a, b) in out.items():
        a, b = np.array(a), np.array(b)
        peak = float(np.max(np.abs(a), initial=0.0))
        errs[key] = float(np.max(np.abs(a - b), initial=0.0)) / max(peak, feed if key == "s" else 0.0, 1e-300)
    return errs, fast


@pytest.mark.parametrize("name", list(CASES))
def test_fast_path_is_the_numpy_law_to_round_off(laws, name):
    law = laws[name]
    errs, fast = _side_by_side(law)
    assert all(e <= RTOL for e in errs.values()), errs
    if law.n_xc:  # the dynamic laws really took the straight-line path (their state is a list)
        assert isinstance(fast.xc, list) and len(fast.xc) == law.n_xc


@pytest.mark.parametrize("example", ["thesis-6.7.1", "thesis-6.7.2"])
def test_fast_path_on_the_thesis_observer_examples(example):
    law = design(thesis_triple(example), "observer").law()
    assert isinstance(law, ObserverSMCLaw)
    errs, _ = _side_by_side(law, clip_every=10**9)
    assert all(e <= RTOL for e in errs.values()), errs


@pytest.mark.parametrize("K_f, K_g_of_limit, steps", [(0.02, 0.0, 120), (0.0, 0.5, 120), (0.01, 3.0, 30)])
def test_observer_rho_of_eq_6_6_in_both_branches(laws, K_f, K_g_of_limit, steps):
    """ρ = K_f‖y‖ + K_g‖u‖ + K_γ solved exactly (K_g‖M‖ < 1), and the bound used beyond that limit (where the
    law fed random outputs grows without bound: fewer steps)."""
    base = laws["observer"]
    limit = 1.0 / float(np.linalg.norm(base.M, 2))
    law = dataclasses.replace(base, K_f=K_f, K_g=K_g_of_limit * limit)
    errs, _ = _side_by_side(law, steps=steps, clip_every=10**9)
    assert all(e <= RTOL for e in errs.values()), errs
    outside = K_g_of_limit * limit * float(np.linalg.norm(base.M, 2)) >= 1.0
    assert outside == (K_g_of_limit > 1.0)


def test_integral_wrapper_round_trip_keeps_its_state(laws):
    """reset() zeroes a list state; the clipped hook moves z, and the observer's x̃ by exactly T B·excess (the
    estimate fed the applied input, ObserverSMCLaw.clipped)."""
    law = laws["observer+integral"]
    ctrl = Controller(law, T)
    step = ctrl.list_stepper()
    step([0.01, 1.0, 0.02])
    before = np.array(ctrl.xc)
    excess = np.array([0.1, 0.0])
    ctrl.clipped(excess.tolist())
    after = np.array(ctrl.xc)
    assert np.any(after[:2] != before[:2])
    np.testing.assert_allclose(after[2:] - before[2:], T * law.inner.B @ excess, rtol=1e-12, atol=1e-15)
    ctrl.reset()
    assert ctrl.xc == [0.0] * law.n_xc


def test_program_folds_constants_and_drops_dead_code():
    prog = Program()
    a = prog.let("a", prog.lin([(2.0, "x"), (0.0, "y"), (3.0, 1.5)], 1.0))  # 2 x + 5.5
    prog.let("dead", Prod(("x", "x")))
    b = prog.let("b", prog.lin([(1.0, a)]))  # a copy is no assignment
    assert b == "a" and prog.lin([(0.0, "x")], 2.0) == 2.0
    assert prog.assignments[0] == ("a", Lin(((2.0, "x"),), 5.5))
    assert [n for n, _ in prog.live([b])] == ["a"]
    f = python_function(prog, [["x"]], [[b]])
    assert f([0.25]) == [6.0]


def test_period_program_of_a_linear_law_is_heun():
    """For x' = a x + y the program's period is x + T/2 (k1 + k2) with k2 = a (x + T k1) + y."""
    @dataclasses.dataclass(frozen=True)
    class Scalar:
        a: float
        m: int = 1
        p: int = 1
        n_xc: int = 1

        def stage(self, prog, y, x, tag, *, control=True):
            xd = prog.let(f"{tag}xd", prog.lin([(self.a, x[0]), (1.0, y[0])]))
            return [x[0]], [x[0]], [xd]

    prog, u, s, x_next = period_program(Scalar(-2.0), 0.1, ["y0"], ["x0"])
    f = python_function(prog, [["y0"], ["x0"]], [u, x_next])
    x, y = 0.3, 0.7
    k1 = -2.0 * x + y
    k2 = -2.0 * (x + 0.1 * k1) + y
    assert f([y], [x]) == ([x], [x + 0.05 * (k1 + k2)])


@pytest.mark.slow
@pytest.mark.jsbsim
def test_python_runner_flies_the_same_flight_on_either_path(monkeypatch):
    """The observer design of the f16 ``longitudinal`` channel flown 30 s in light turbulence by the Python runner,
    with the fast path and through numpy (as before it): the same flight to 1e-6 of each signal's range."""
    from flightsmc.flight.closed_loop import Command, FlightConfig, Turbulence, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.smc import laws as laws_module

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    d = design(linearise(tp, "longitudinal"), "observer")
    cfg = FlightConfig(duration_s=30.0, controller_hz=60.0, tracked=("q", "V"), turbulence=Turbulence.preset("light"),
                       commands=(Command("q", "doublet", 0.05, start_s=2.0), Command("V", "step", 10.0, start_s=15.0)))
    fast = fly(d, tp, cfg)
    monkeypatch.setattr(laws_module, "has_stage", lambda law: False)
    slow = fly(d, tp, cfg)
    assert fast.end_reason == slow.end_reason == "completed"
    for a, b in ((fast.y, slow.y), (fast.u, slow.u), (fast.u_demand, slow.u_demand)):
        assert np.all(np.max(np.abs(a - b), axis=0) <= 1e-6 * np.ptp(b, axis=0))
    assert not np.array_equal(fast.u, slow.u)  # two paths indeed (they differ in round-off)
