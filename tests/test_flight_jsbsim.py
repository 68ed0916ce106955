"""JSBSim integration: trim, linearisation, doublet replay, errors, CLI (marked ``jsbsim``)."""

from __future__ import annotations

import json

import jsbsim
import numpy as np
import pytest
import scipy.linalg as sla

from flightsmc.cli import main as cli_main
from flightsmc.errors import AircraftError, TrimError
from flightsmc.flight.aircraft import load_aircraft
from flightsmc.flight.fdm import captured_output, new_session, trimmed_session
from flightsmc.flight.linearise import linearise, reduce_triple
from flightsmc.flight.trim import trim_in_session
from flightsmc.triple import load_triple

pytestmark = pytest.mark.jsbsim

F16_POINTS = ["mach=0.3,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.5,alt_ft=15000"]
AH1S_POINTS = ["vt_fps=0,alt_ft=500", "vc_kts=60,alt_ft=500", "vc_kts=100,alt_ft=500",
               "vc_kts=120,alt_ft=500"]


@pytest.fixture(scope="module")
def f16():
    session = new_session("f16")
    trims = {p: trim_in_session(session, p) for p in F16_POINTS}
    triples = {(p, ch): linearise(trims[p], ch, session=session)
               for p in F16_POINTS for ch in ("longitudinal", "lateral")}
    return session, trims, triples


@pytest.fixture(scope="module")
def ah1s():
    session = new_session("ah1s")
    trims = {p: trim_in_session(session, p) for p in AH1S_POINTS}
    hover = linearise(trims[AH1S_POINTS[0]], "full", session=session)
    return session, trims, hover


# -- an independent linearisation: raw property strings, body-axis states, 5-point stencil ----
_IC = {"u": "ic/u-fps", "v": "ic/v-fps", "w": "ic/w-fps", "p": "ic/p-rad_sec",
       "q": "ic/q-rad_sec", "r": "ic/r-rad_sec", "phi": "ic/phi-rad", "theta": "ic/theta-rad",
       "psi": "ic/psi-true-rad", "h": "ic/h-sl-ft"}
_DOT = {"u": "accelerations/udot-ft_sec2", "v": "accelerations/vdot-ft_sec2",
        "w": "accelerations/wdot-ft_sec2", "p": "accelerations/pdot-rad_sec2",
        "q": "accelerations/qdot-rad_sec2", "r": "accelerations/rdot-rad_sec2",
        "phi": "velocities/phidot-rad_sec", "theta": "velocities/thetadot-rad_sec"}


def independent_A(fdm, state, states, steps, settle=6):
    """5-point central differences on body-axis states through raw ``fdm[...]`` strings."""

    def f(x):
        for k in ("h", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"):
            fdm[_IC[k]] = x[k]
        fdm.run_ic()
        fdm.get_propulsion().get_steady_state()
        fdm.suspend_integration()
        fdm.set_trim_status(True)
        for _ in range(settle):
            fdm.run()
        fdm.set_trim_status(False)
        fdm.resume_integration()
        return np.array([fdm[_DOT[s]] for s in states])

    cols = []
    for s in states:
        h = steps[s]
        fx = {}
        for k in (-2, -1, 1, 2):
            x = dict(state)
            x[s] += k * h
            fx[k] = f(x)
        cols.append((fx[-2] - 8 * fx[-1] + 8 * fx[1] - fx[2]) / (12 * h))
    return np.column_stack(cols)


def _match_eigs(a, b):
    """Largest relative distance from each eigenvalue of ``a`` to its nearest in ``b``."""
    return max(np.min(np.abs(b - z)) / abs(z) for z in a)


# -- F-16 --------------------------------------------------------------------------------------
def test_f16_trims_at_the_three_points(f16):
    _, trims, _ = f16
    for p, tp in trims.items():
        assert tp.method == "fgtrim", p
        assert tp.max_residual < 1e-3, (p, tp.residuals)
        assert tp.properties["fcs/fbw-override"] == 1.0  # FBW bypass is the documented default
        assert tp.properties["gear/gear-pos-norm"] == 0.0
        assert abs(tp.conditions["mach"] - float(p.split(",")[0].split("=")[1])) < 1e-6
        assert abs(tp.state["h"] - float(p.split("alt_ft=")[1])) < 1e-6
        assert 0.0 < tp.inputs["throttle"] < 1.0


def test_f16_eigenvalues_match_an_independent_linearisation(f16):
    session, trims, triples = f16
    steps = {"u": 0.2, "v": 0.2, "w": 0.2, "p": 4e-4, "q": 4e-4, "r": 4e-4, "phi": 4e-4,
             "theta": 4e-4}
    for p in F16_POINTS:
        tp = trims[p]
        for prop, value in tp.controls.items():
            session.fdm[prop] = value
        for ch, states in (("longitudinal", ["u", "w", "q", "theta"]),
                           ("lateral", ["v", "p", "r", "phi"])):
            A_ind = independent_A(session.fdm, tp.state, states, steps)
            ours = np.linalg.eigvals(triples[(p, ch)].A)
            theirs = np.linalg.eigvals(A_ind)
            assert _match_eigs(ours, theirs) < 0.02, (p, ch, ours, theirs)
            assert _match_eigs(theirs, ours) < 0.02, (p, ch, ours, theirs)


def test_f16_longitudinal_matches_fglinearization(f16):
    """FGLinearization (C = I, fixed states) on the overlapping states Vt, alpha, theta, q.

    It does not settle the FCS; with the pitch FBW bypassed that costs little. It leaves dt at 0,
    which must be restored.
    """
    session, trims, triples = f16
    tp = trims["mach=0.45,alt_ft=10000"]
    session.write_state(tp.state)
    with captured_output():
        lin = jsbsim.FGLinearization(session.fdm)
    assert session.fdm.get_delta_t() == 0.0  # the documented JSBSim behaviour
    session.restore_dt()
    assert session.fdm.get_delta_t() == pytest.approx(tp.dt_s)
    names = list(lin.x_names)
    idx = [names.index(n) for n in ("Vt", "Alpha", "Theta", "Q")]
    A_fg = np.array(lin.system_matrix)[np.ix_(idx, idx)]
    tr = triples[("mach=0.45,alt_ft=10000", "longitudinal")]
    order = [tr.states.index(s) for s in ("vt", "alpha", "theta", "q")]
    A = tr.A[np.ix_(order, order)]
    assert _match_eigs(np.linalg.eigvals(A), np.linalg.eigvals(A_fg)) < 0.02
    # entry by entry on the dominant terms (Z_alpha, M_alpha, M_q, X_theta)
    for i, j in [(1, 1), (3, 1), (3, 3), (0, 2)]:
        assert A[i, j] == pytest.approx(A_fg[i, j], rel=0.02), (i, j)


def test_f16_triples_and_rank_cb(f16):
    _, _, triples = f16
    for (p, ch), tr in triples.items():
        assert tr.m == tr.p == 2
        assert np.linalg.matrix_rank(tr.C @ tr.B) == 2, (p, ch)
        assert np.allclose(tr.D, 0.0)
        lin = tr.operating_point["linearisation"]
        assert max(lin["step_change"].values()) < 1e-2 and not lin["warnings"]
    lon = triples[("mach=0.45,alt_ft=10000", "longitudinal")]
    assert lon.states == ("vt", "alpha", "q", "theta") and lon.outputs == ("q", "V")
    assert np.all(np.linalg.eigvals(lon.A).real < 0)  # stable airframe at this point
    op = lon.operating_point
    assert op["input_properties"] == ["fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm"]
    assert op["output_properties"] == ["velocities/q-rad_sec", "velocities/vt-fps"]
    assert op["properties"]["fcs/fbw-override"] == 1.0
    assert "fcs/pitch-trim-cmd-norm" in op["trim_controls"]


def _doublet_response(tp, amp, dt, duration=3.0):
    u0 = tp.inputs["elevator"]

    def du(k):
        t = k * dt
        return amp if t < 0.5 - 1e-9 else (-amp if t < 1.0 - 1e-9 else 0.0)

    def fly(forced):
        s = trimmed_session(tp)
        elev, q, vt = (s.node(n) for n in ("fcs/elevator-cmd-norm", "velocities/q-rad_sec",
                                           "velocities/vt-fps"))
        out = []
        for k in range(int(round(duration / dt))):
            elev.set_double_value(u0 + (du(k) if forced else 0.0))
            s.fdm.run()
            out.append([q.get_double_value(), vt.get_double_value()])
        return np.array(out)

    return fly(True) - fly(False), du


def test_f16_elevator_doublet_linear_matches_nonlinear(f16):
    """Elevator doublet +-0.02 (0.5 s each) from trim, 3 s: linear within 5 % of the peak.

    The nonlinear response is taken relative to JSBSim's unforced run from the same trim.
    """
    _, trims, triples = f16
    for p in F16_POINTS:
        tp, tr = trims[p], triples[(p, "longitudinal")]
        dt = tp.dt_s
        y_nl, du = _doublet_response(tp, 0.02, dt)
        n, m = tr.n, tr.m
        M = sla.expm(np.block([[tr.A, tr.B], [np.zeros((m, n + m))]]) * dt)
        Ad, Bd = M[:n, :n], M[:n, n:]
        x, y_lin = np.zeros(n), []
        ie = tr.inputs.index("elevator")
        for k in range(len(y_nl)):
            u = np.zeros(m)
            u[ie] = du(k)
            x = Ad @ x + Bd @ u
            y_lin.append(tr.C @ x)
        y_lin = np.array(y_lin)
        for i, name in enumerate(["q", "V"]):
            col = tr.outputs.index(name)
            err = np.max(np.abs(y_nl[:, i] - y_lin[:, col])) / np.max(np.abs(y_nl[:, i]))
            assert err < 0.05, (p, name, err)
        assert np.max(np.abs(y_nl[:, 0])) > 5e-3  # the doublet really excites q (rad/s)


def test_trimmed_session_reproduces_the_trim(f16):
    _, trims, _ = f16
    tp = trims["mach=0.45,alt_ft=10000"]
    s = trimmed_session(tp)
    assert s.fdm.get_delta_t() == pytest.approx(tp.dt_s)
    for name, value in tp.outputs.items():
        assert s.get_output(name) == pytest.approx(value, abs=1e-9)
    for _ in range(120):  # 1 s of flight stays at trim
        s.fdm.run()
    assert s.get("velocities/vt-fps") == pytest.approx(tp.outputs["V"], abs=0.05)
    assert abs(s.get("velocities/q-rad_sec")) < 1e-3


def test_untrimmable_points_raise_trim_error(f16, capfd):
    session, _, _ = f16
    capfd.readouterr()
    for point in ("mach=0.15,alt_ft=2000", "mach=0.5,alt_ft=60000"):
        with pytest.raises(TrimError) as info:
            trim_in_session(session, point)
        msg = str(info.value)
        assert f"f16 cannot be trimmed at {point}" in msg
        assert ("largest residual" in msg and "ft/s^2" in msg) or "alpha_limit_deg" in msg
    out = capfd.readouterr()
    assert out.out == "" and out.err == ""  # JSBSim's console chatter was captured


def test_reduction_balanced_and_residualised(f16):
    session, trims, _ = f16
    tp = trims["mach=0.45,alt_ft=10000"]
    full = linearise(tp, "longitudinal_h", session=session)
    assert full.n == 5
    red = linearise(tp, "longitudinal_h", session=session, reduce_order=4)
    assert red.n == 4 and red.states == ("xb1", "xb2", "xb3", "xb4")
    assert red.operating_point["linearisation"]["reduction"]["original_states"] == list(full.states)
    assert np.linalg.matrix_rank(red.C @ red.B) == 2
    res = reduce_triple(full, 4, method="residualise")

    def dc(t):
        return -t.C @ np.linalg.solve(t.A, t.B) + t.D

    assert np.allclose(dc(res), dc(full), rtol=1e-6, atol=1e-9)  # residualisation keeps DC gain
    # balanced truncation: ||G - Gr||_inf <= 2 * (sum of the discarded Hankel singular values)
    import control

    assert np.all(np.linalg.eigvals(full.A).real < 0)
    hsv = control.hsvd(control.ss(full.A, full.B, full.C, full.D))
    bound = 2.0 * np.sum(np.sort(hsv)[: full.n - 4])
    for w in np.logspace(-3, 2, 40):
        G = full.C @ np.linalg.solve(1j * w * np.eye(5) - full.A, full.B) + full.D
        Gr = red.C @ np.linalg.solve(1j * w * np.eye(4) - red.A, red.B) + red.D
        assert np.linalg.norm(G - Gr, 2) <= bound * (1 + 1e-6) + 1e-9, w


def test_unknown_property_is_a_clear_error(tmp_path):
    text = (load_aircraft("f16").path.read_text()
            .replace('property = "velocities/q-rad_sec"', 'property = "velocities/q-rad_secs"'))
    path = tmp_path / "f16bad.toml"
    path.write_text(text)
    with pytest.raises(AircraftError, match=r"\[outputs\.q\]: JSBSim model 'f16' has no property "
                                            r"'velocities/q-rad_secs'"):
        new_session(path)


def test_unknown_model_is_a_clear_error(tmp_path):
    text = load_aircraft("f16").path.read_text().replace('model = "f16"', 'model = "f17"')
    path = tmp_path / "f17.toml"
    path.write_text(text)
    with pytest.raises(AircraftError, match="JSBSim cannot load model 'f17'"):
        new_session(path)


# -- AH-1S -------------------------------------------------------------------------------------
def test_ah1s_trims_at_hover_60_100_120_kts(ah1s):
    _, trims, _ = ah1s
    for p, tp in trims.items():
        assert tp.method == "least_squares"
        assert tp.max_residual < 1e-3, (p, tp.residuals)
        expected = 0.0 if p.startswith("vt_fps") else float(p.split(",")[0].split("=")[1])
        assert tp.conditions["vc_kts"] == pytest.approx(expected, abs=0.5)
        assert tp.state["h"] == pytest.approx(500.0, abs=1e-6)
    assert trims[AH1S_POINTS[0]].inputs["collective"] > trims[AH1S_POINTS[1]].inputs["collective"]


def test_ah1s_hover_triple_is_4x6_with_full_rank_cb(ah1s):
    _, _, tr = ah1s
    assert (tr.n, tr.m, tr.p) == (8, 4, 6)
    assert tr.outputs == ("hdot", "theta", "phi", "psidot", "p", "q")
    assert tr.operating_point["output_properties"][0] == "velocities/h-dot-fps"
    assert tr.operating_point["output_properties"][3] == "velocities/psidot-rad_sec"
    assert np.linalg.matrix_rank(tr.C @ tr.B) == 4
    assert np.any(np.linalg.eigvals(tr.A).real > 0)  # hover is open-loop unstable (thesis §7.2)
    warnings = tr.operating_point["linearisation"]["warnings"]
    assert len(warnings) == 1 and "'v'" in warnings[0]  # hover is not smooth in v: a secant
    analysis = pytest.importorskip("flightsmc.analysis")
    a = analysis.analyze(tr)
    assert a.rank_CB == 4
    assert np.all(np.isfinite(np.asarray(a.invariant_zeros)))


# -- CLI ---------------------------------------------------------------------------------------
def test_cli_trim_and_linearize(tmp_path, capsys):
    out = tmp_path / "triple.json"
    assert cli_main(["trim", str(load_aircraft("f16").path),
                     "--point", "mach=0.45,alt_ft=10000"]) == 0
    assert "trimmed at mach=0.45,alt_ft=10000 by fgtrim" in capsys.readouterr().out
    assert cli_main(["linearize", "f16", "--point", "mach=0.45,alt_ft=10000", "--channel",
                     "longitudinal", "-o", str(out)]) == 0
    tr = load_triple(out)
    op = json.loads(out.read_text())["operating_point"]
    for key in ("aircraft", "model", "flight_point", "u0", "y0", "input_properties",
                "output_properties", "properties"):
        assert key in op
    assert op["model"] == "f16" and op["flight_point"] == "mach=0.45,alt_ft=10000"
    assert len(op["u0"]) == tr.m and len(op["y0"]) == tr.p
    assert op["y0"][tr.outputs.index("V")] == pytest.approx(484.83, abs=0.05)


@pytest.mark.parametrize("argv, message", [
    (["trim", "concorde", "--point", "mach=0.4,alt_ft=1000"], "unknown aircraft 'concorde'"),
    (["linearize", "f16", "--channel", "vertical"], "no channel 'vertical'"),
    (["trim", "f16", "--point", "mach=0.4"], "missing alt_ft"),
    (["trim", "f16", "--point", "mach=0.15,alt_ft=2000"], "cannot be trimmed at mach=0.15"),
])
def test_cli_errors_are_clear(argv, message, capsys):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_cli_envelope_4x3(tmp_path, capsys):
    # Its speed (under 20 s asked; ~1 s measured) is reported in the note, not asserted: shared machines.
    assert cli_main(["envelope", "f16", "--grid", "mach=0.15:0.6:4,alt_ft=5000:45000:3",
                     "--channel", "longitudinal", "--out-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith("mach=")]
    assert len(rows) == 12
    failed = [r for r in rows if "trim failed" in r]
    assert failed and all("cannot be trimmed" in r for r in failed)
    assert len(list(tmp_path.glob("*.json"))) == 12 - len(failed)


def _gusts(trim_point, seed: int, steps: int = 600) -> np.ndarray:
    """The north wind of 5 s from ``trim_point`` in light turbulence seeded ``seed``."""
    from flightsmc.flight.config import Turbulence

    s = trimmed_session(trim_point)
    for name, value in Turbulence.preset("light", seed=seed).properties().items():
        s.fdm[name] = value
    out = []
    for _ in range(steps):
        s.fdm.run()
        out.append(s.get("atmosphere/total-wind-north-fps"))
    return np.array(out)


def test_turbulence_seeds_0_and_1_are_the_same_in_jsbsim():
    """What the Turbulence docstring says: JSBSim takes a seed of 0 as 1, so flights meant to differ
    need seeds other than that pair; 2 gives another gust sequence."""
    from flightsmc.flight.trim import trim

    tp = trim("c172x", "vc_kts=100,alt_ft=3000")
    g0, g1, g2 = (_gusts(tp, seed) for seed in (0, 1, 2))
    assert np.std(g0) > 0.1  # there is turbulence to compare (ft/s)
    np.testing.assert_array_equal(g0, g1)
    assert np.max(np.abs(g2 - g0)) > 1.0
