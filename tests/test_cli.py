"""The `flightsmc` CLI: analyze, design, simulate; user errors exit 2 with one message, no traceback."""

import json

import numpy as np
import pytest
from reference_systems import thesis_triple

from flightsmc.cli import main

FMT = {"format": "flightsmc.triple/1"}  # required by the reader (issue 14); the cases test what follows it


@pytest.fixture()
def triple_492(tmp_path):
    return thesis_triple("thesis-4.9.2").save(tmp_path / "t492.json")


def test_analyze_prints_the_method(triple_492, capsys):
    assert main(["analyze", str(triple_492)]) == 0
    out = capsys.readouterr().out
    assert "recommended method: static" in out and "invariant zeros: -1" in out
    assert main(["analyze", str(triple_492), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["kimura_davison"] is True and data["invariant_zeros"] == [[-1.0, 0.0]]


def test_design_then_simulate_writes_json_metrics_and_rrd(triple_492, tmp_path, capsys):
    design = tmp_path / "d.json"
    assert main(["design", str(triple_492), "--method", "auto", "--region", "re_max=-2,abs_max=4",
                 "-o", str(design)]) == 0
    d = json.loads(design.read_text())
    assert d["format"] == "flightsmc.design/1" and d["method"] == "static"
    for key in ("F", "G_l", "N"):
        assert key in d["matrices"]
    for key in ("alpha", "delta", "K_f", "K_g", "K_a"):
        assert key in d["gains"]
    # The six measures of §4.6.2 and the sampled loop's margins at the plant input (flightsmc.margins).
    assert set(d["robustness"]) == {"Delta2", "DeltaF", "K_W", "MS", "delta", "nu", "disk_margin",
                                    "effectiveness_range"}
    assert any(abs(p[0] + 1.0) < 1e-8 for p in d["sliding_poles"])
    metrics, rrd = tmp_path / "m.json", tmp_path / "run.rrd"
    assert main(["simulate", str(design), "--plant", str(triple_492), "--x0", "1,0.05,0.01,0.2",
                 "--duration", "15", "--metrics", str(metrics), "--rrd", str(rrd)]) == 0
    m = json.loads(metrics.read_text())
    assert m["diverged"] is False and m["reach_time_s"] is not None
    assert m["y_final_norm"] < 1e-3 * m["y0_norm"]
    for key in ("y0_norm", "settling_time_s", "u_peak"):
        assert key in m
    from rerun.chunk import RrdReader

    paths = {chunk.entity_path for chunk in RrdReader(str(rrd)).stream()}
    assert {"/outputs/y1/measured", "/switching/norm", "/inputs/u1/applied", "/events"} <= paths


@pytest.mark.parametrize(
    "setup, args, message",
    [
        ("nan", ["design"], "A: expected finite numbers"),
        ("492", ["design", "--region", "re_max=-2,re_min=-1"], "re_min"),
        ("492", ["design", "--region", "bogus=1"], "bogus"),
        ("672", ["design", "--method", "static"], "method='observer'"),
        ("missing", ["analyze"], "cannot read the triple file"),
        ("492", ["simulate-x0"], "--x0: expected"),
        ("uncontrollable", ["design"], "not controllable"),
        ("rank_cb", ["design", "--method", "static"], "rank(CB)=1 < m=2"),
        ("shapes", ["analyze"], "B: expected shape 2x?, got 1x1"),
    ],
)
def test_user_errors_exit_2_without_traceback(tmp_path, capsys, setup, args, message):
    """In-process through ``main()``; tests/test_bad_inputs.py keeps a few real subprocess runs."""
    if setup == "nan":
        path = tmp_path / "nan.json"
        path.write_text(json.dumps({**FMT, "A": [[float("nan"), 0], [0, 1]], "B": [[1], [0]], "C": [[1, 0]]}))
    elif setup == "672":
        path = thesis_triple("thesis-6.7.2").save(tmp_path / "t672.json")
    elif setup == "missing":
        path = tmp_path / "absent.json"
    elif setup == "uncontrollable":
        path = tmp_path / "unc.json"
        path.write_text(json.dumps({**FMT, "A": [[-1, 0, 0], [0, -2, 0], [0, 0, 1]], "B": [[1, 0], [0, 1], [0, 0]],
                                    "C": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}))
    elif setup == "rank_cb":
        path = tmp_path / "cb.json"
        path.write_text(json.dumps({**FMT, "A": [[0, 1, 0], [0, 0, 1], [-1, -2, -3]], "B": [[0, 0], [1, 0], [0, 1]],
                                    "C": [[1, 0, 0], [0, 1, 0]]}))
    elif setup == "shapes":
        path = tmp_path / "shapes.json"
        path.write_text(json.dumps({**FMT, "A": [[0, 1], [0, 0]], "B": [[1]], "C": [[1, 0]]}))
    else:
        path = thesis_triple("thesis-4.9.2").save(tmp_path / "t492.json")
    if args[0] == "simulate-x0":
        design = tmp_path / "d.json"
        assert main(["design", str(path), "-o", str(design)]) == 0
        capsys.readouterr()
        status = main(["simulate", str(design), "--x0", "1,a"])
    else:
        out = ["-o", str(tmp_path / "o.json")] if args[0] == "design" else []
        status = main([args[0], str(path), *args[1:], *out])
    err = capsys.readouterr().err
    assert status == 2, err
    assert message in err
    assert "Traceback" not in err and err.count("\n") == 1


@pytest.mark.jsbsim
def test_design_sensor_noise_reaches_the_flight_tuning(tmp_path, capsys):
    # --sensor-noise is the flight tuning's sensor_noise: an output the plant does not measure is refused by the
    # tuning (not skipped), and a malformed assignment by the parser; both exit 2 without a traceback.
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim

    t = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att").save(tmp_path / "t.json")
    for noise, message in (("Vt=0.3", "sensor_noise: ['Vt'] are not measured outputs"), ("q", "--sensor-noise")):
        status = main(["design", str(t), "--method", "observer", "--sensor-noise", noise,
                       "-o", str(tmp_path / "d.json")])
        err = capsys.readouterr().err
        assert status == 2 and message in err and "Traceback" not in err, err
    # --limit-sigmas is the tuning's k (flight_tuning's notes): below 1 the parser refuses it; given, the design
    # records the k its prediction was scored with.
    status = main(["design", str(t), "--method", "static", "--limit-sigmas", "0.5", "-o", str(tmp_path / "d.json")])
    err = capsys.readouterr().err
    assert status == 2 and "--limit-sigmas: expected a finite number" in err and "Traceback" not in err, err
    assert main(["design", str(t), "--method", "static", "--limit-sigmas", "4", "-o", str(tmp_path / "d.json")]) == 0
    saved = json.loads((tmp_path / "d.json").read_text())
    assert saved["info"]["flight_tuning"]["predicted"]["scales"]["limit_sigmas"] == 4.0


@pytest.mark.jsbsim
def test_design_model_following_prints_its_reachability_and_exits_0(tmp_path, capsys):
    # The summary line of L(N) (eq. 4.81) needs ||N||: the model-following design did not record it, and the CLI
    # ended in a KeyError traceback after writing the design.
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim

    t = linearise(trim("f16", "mach=0.30,alt_ft=5000"), "longitudinal_att").save(tmp_path / "t.json")
    assert main(["design", str(t), "--method", "model_following", "-o", str(tmp_path / "d.json")]) == 0
    out = capsys.readouterr().out
    saved = json.loads((tmp_path / "d.json").read_text())
    assert f"||N|| = {saved['info']['N_norm']:.4g}" in out
    assert saved["info"]["N_norm"] == pytest.approx(np.linalg.norm(np.array(saved["matrices"]["N"]), 2), rel=1e-12)


def test_design_takes_the_observers_switching_gain(tmp_path, capsys):
    # --K-gamma (rho's constant of eq. 6.6) with --delta fixes the observer's injection gain K_gamma/delta, as the
    # main job's method_options do; a method without K_gamma refuses it with a message, exit 2, no traceback.
    path = thesis_triple("thesis-6.7.2").save(tmp_path / "t672.json")
    out = tmp_path / "d.json"
    # The §6.7.2 design misses the MIL margins; --accept-unmet writes it (the refusal is tested in test_margins).
    assert main(["design", str(path), "--method", "observer", "--delta", "30", "--K-gamma", "0.3", "--accept-unmet",
                 "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["gains"]["K_gamma"] == 0.3 and d["gains"]["delta"] == 30.0
    assert d["info"]["injection_gain"] == pytest.approx(0.01, rel=1e-12)
    capsys.readouterr()
    assert main(["design", str(thesis_triple("thesis-4.9.2").save(tmp_path / "t.json")), "--method", "static",
                 "--K-gamma", "0.3", "-o", str(tmp_path / "s.json")]) == 2
    err = capsys.readouterr().err
    assert "K_gamma" in err and "Traceback" not in err
