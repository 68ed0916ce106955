"""Campaigns on Dask (flightsmc.campaign) and gain scheduling (flightsmc.schedule).

Invariants: campaign files are checked key by key; a run's seed depends only on the master seed
and the run index; results do not depend on the number of workers nor on an interruption and
resume; failing runs (raise, killed worker, unknown JSBSim property) are rows marked failed while
every other row is present; the summary agrees with results.jsonl; the plots are valid PNGs.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from flightsmc import campaign as cp
from flightsmc.errors import CampaignError
from flightsmc.flight.closed_loop import FlightConfig

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
POINTS = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]

_SMALL = """
[campaign]
name = "small"
scenario = "f16_longitudinal"
master_seed = 11
runs = 8

[flight]
points = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]
duration_s = 5.0
commands = [{{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 1.0, width_s = 1.0 }}]

[controllers.pinned]
design_file = "{design}"

[uncertainty]
mass_delta_lbs = {{ uniform = [-800.0, 800.0] }}
cg_shift_in = {{ uniform = [-2.0, 2.0] }}
scale = {{ "metrics/Sw-sqft" = {{ uniform = [0.95, 1.05] }} }}
actuator_tau_s = {{ elevator = {{ uniform = [0.02, 0.05] }} }}
sensor_noise = {{ q = 0.001, theta = 0.0005 }}
sensor_bias = {{ V = {{ normal = [0.0, 0.5] }} }}
"""


def _write(tmp_path: Path, text: str, name: str = "c_campaign.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _minimal(extra: str = "") -> str:
    return ('[campaign]\nname = "t"\naircraft = "f16"\nchannel = "longitudinal_att"\nmaster_seed = 1\nruns = 4\n'
            '[flight]\npoints = ["mach=0.3,alt_ft=5000"]\n[design]\npoint = "mach=0.3,alt_ft=5000"\n' + extra)


# -- the campaign file ------------------------------------------------------------------------

def test_campaign_files_in_scenarios_load():
    for path in sorted(SCENARIOS.glob("*campaign*.toml")):
        c = cp.load_campaign(path)
        assert c.runs >= 1 and c.flight_points and c.controllers, path
    c = cp.load_campaign(SCENARIOS / "f16_campaign.toml")
    assert c.aircraft == "f16" and c.channel == "longitudinal_att" and c.runs == 200
    assert len(c.flight_points) == 3 and c.duration_s == 60.0 and c.controller_hz == 60.0
    assert {cmd.output for cmd in c.commands} == {"theta", "V"}


@pytest.mark.parametrize("extra, match", [
    ("[flight.extra]\n", r"unknown key 'flight\.extra'"),
    ("[uncertainty]\nmass = 1.0\n", r"unknown key 'uncertainty\.mass'"),
    ("[uncertainty]\ncg_shift_in = { uniform = [2.0, 1.0] }\n", r"uncertainty\.cg_shift_in.*lo <= hi"),
    ("[uncertainty]\nsensor_noise = { q = { normal = [0.0, 1.0] } }\n", r"uncertainty\.sensor_noise\.q.*>= 0"),
    ("[uncertainty]\nscale = { \"metrics/Sw-sqft\" = { beta = [1, 2] } }\n", r"scale\.metrics/Sw-sqft.*uniform"),
    ("[faults]\nexplode = [1]\n", r"unknown key 'faults\.explode'"),
    ("[faults]\nraise = [\"a\"]\n", r"faults\.raise must be a list of run ids"),
    ("[metrics]\ntracking_scale = { theta = -1.0 }\n", r"tracking_scale\.theta must be > 0"),
])
def test_campaign_file_errors_name_file_and_key(tmp_path, extra, match):
    path = _write(tmp_path, _minimal(extra))
    with pytest.raises(CampaignError, match=match) as info:
        cp.load_campaign(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("old, new, match", [
    ("runs = 4", 'runs = "many"', r"campaign\.runs must be int"),
    ("runs = 4", "runs = 0", r"campaign\.runs must be >= 1"),
    ("master_seed = 1\n", "", r"missing key 'campaign\.master_seed'"),
    ('points = ["mach=0.3,alt_ft=5000"]', 'points = ["mach=9,alt_ft=5000"]', r"flight:.*mach"),
    ('point = "mach=0.3,alt_ft=5000"', 'point = "speed=3"', r"design\.point"),
])
def test_campaign_file_bad_values(tmp_path, old, new, match):
    path = _write(tmp_path, _minimal().replace(old, new))
    with pytest.raises(CampaignError, match=match):
        cp.load_campaign(path)


_POINTS = 'points = ["mach=0.3,alt_ft=5000"]'


@pytest.mark.parametrize("old, new, message", [
    ("runs = 4", "runs = true", "campaign.runs must be int, got True"),
    (_POINTS, _POINTS + '\nduration_s = "long"', "flight.duration_s must be float, got 'long'"),
    (_POINTS, _POINTS + "\nduration_s = inf", "flight.duration_s must be a finite number, got inf"),
    (_POINTS, _POINTS + "\nlength = 3", "unknown key 'flight.length' (expected one of "
     "['commands', 'controller', 'controller_hz', 'duration_s', 'free_axes', 'grid', 'points', 'properties', "
     "'tracked', 'turbulence'])"),
    ("runs = 4\n", "runs = 4\n[metrics]\ntracking_scale = 3\n", "[metrics.tracking_scale] must be a table, got int"),
    ("master_seed = 1\n", "", "missing key 'campaign.master_seed'"),
])
def test_campaign_messages_are_the_campaign_readers(tmp_path, old, new, message):
    """The exact messages of the campaign reader before it shared flightsmc.tables (pinned: unchanged)."""
    assert old in _minimal()
    path = _write(tmp_path, _minimal().replace(old, new))
    with pytest.raises(CampaignError) as info:
        cp.load_campaign(path)
    assert str(info.value) == f"{path}: {message}"


def test_bad_toml_and_missing_scenario(tmp_path):
    with pytest.raises(CampaignError, match="not valid TOML"):
        cp.load_campaign(_write(tmp_path, "[campaign\n"))
    with pytest.raises(CampaignError, match="no such scenario"):
        cp.load_campaign(_write(tmp_path, '[campaign]\nscenario = "nope"\nmaster_seed = 1\nruns = 1\n'))


def test_cli_reports_campaign_errors_without_traceback(tmp_path, capsys):
    from flightsmc.cli import main

    path = _write(tmp_path, _minimal("[nonsense]\n"))
    assert main(["campaign", "run", str(path), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'nonsense'" in err and "Traceback" not in err


# -- seeds and draws --------------------------------------------------------------------------

def test_seed_depends_only_on_master_seed_and_run():
    assert cp.derive_seed(5, 3) == cp.derive_seed(5, 3)
    assert len({cp.derive_seed(5, j) for j in range(100)}) == 100
    assert cp.derive_seed(5, 3) != cp.derive_seed(6, 3)
    assert all(0 <= cp.derive_seed(2**40, j) < 2**31 for j in range(10))


def test_run_specs_are_reproducible_and_draws_independent(tmp_path):
    base = _minimal('[uncertainty]\nmass_delta_lbs = { uniform = [-100.0, 100.0] }\n')
    more = base + 'cg_shift_in = { normal = [0.0, 1.0] }\n'
    a = cp.load_campaign(_write(tmp_path, base, "a.toml"))
    b = cp.load_campaign(_write(tmp_path, more, "b.toml"))
    for i in range(4):
        sa, sb = a.run_spec(i), b.run_spec(i)
        assert sa == a.run_spec(i)
        assert sa["seed"] == sb["seed"] == cp.derive_seed(1, i)  # one controller, one point: draw = i
        # Adding a quantity leaves the other draws (and the turbulence and noise seeds) alone.
        assert sa["inputs"]["mass_delta_lbs"] == sb["inputs"]["mass_delta_lbs"]
        assert sa["inputs"]["turbulence_seed"] == sb["inputs"]["turbulence_seed"]
        assert -100 <= sa["inputs"]["mass_delta_lbs"] <= 100
    assert a.fingerprint() != b.fingerprint()
    assert a.fingerprint() == cp.load_campaign(_write(tmp_path, base.replace("runs = 4", "runs = 9"), "c.toml")
                                               ).fingerprint()


def test_run_layout_shares_draws_across_controllers_and_points():
    c = cp.load_campaign(SCENARIOS / "f16_schedule_campaign.toml")
    nc, npt = len(c.controllers), len(c.flight_points)
    assert (nc, npt) == (2, 6)
    specs = [c.run_spec(i) for i in range(2 * nc * npt)]
    assert [s["controller"] for s in specs[:4]] == ["single", "scheduled", "single", "scheduled"]
    assert {s["seed"] for s in specs[:nc * npt]} == {cp.derive_seed(c.master_seed, 0)}
    assert specs[0]["inputs"] == specs[nc * npt - 1]["inputs"]
    assert specs[nc * npt]["draw"] == 1 and specs[nc * npt]["inputs"] != specs[0]["inputs"]


# -- PNG and summary --------------------------------------------------------------------------

def _png_header(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    length, kind = struct.unpack(">I4s", data[8:16])
    assert kind == b"IHDR" and length == 13
    w, h, depth, colour = struct.unpack(">IIBB", data[16:26])
    assert (depth, colour) == (8, 2)
    assert struct.unpack(">I", data[29:33])[0] == zlib.crc32(data[12:29]) & 0xFFFFFFFF
    assert data[-12:] == b"\x00\x00\x00\x00IEND\xaeB`\x82"
    return w, h


def test_summary_matches_rows(tmp_path):
    def row(i, ctrl, point, err, stable=True, status="ok"):
        r = {"run_id": i, "controller": ctrl, "flight_point": point, "status": status}
        if status == "ok":
            r.update(stable=stable, metrics={"tracking_error": err, "saturation_fraction": err / 10,
                                             "tracking_rms.theta": err / 20})
        return r

    rows = [row(0, "a", POINTS[0], 0.5), row(1, "a", POINTS[0], 0.7), row(2, "a", POINTS[0], 0.2, stable=False),
            row(3, "a", POINTS[1], 0.1), row(4, "a", POINTS[1], 0.0, status="failed"), row(5, "b", POINTS[0], 0.3)]
    s = cp.write_summary(tmp_path, rows)
    t = {(e["controller"], e["flight_point"]): e for e in s["table"]}
    e = t[("a", POINTS[0])]
    assert (e["runs"], e["ok"], e["failed"], e["stable"]) == (3, 3, 0, 2)
    assert e["success_rate"] == pytest.approx(2 / 3)
    assert e["worst_tracking_error"] == "inf" and e["median_tracking_error"] == 0.7  # diverged counts as inf
    assert e["worst_saturation"] == pytest.approx(0.07) and e["worst_tracking_rms"]["theta"] == pytest.approx(0.035)
    assert t[("a", POINTS[1])]["failed"] == 1 and t[("a", POINTS[1])]["success_rate"] == 0.5
    for name in s["plots"]:
        _png_header(tmp_path / name)
    assert "worst-case tracking error by controller" in (tmp_path / "summary.txt").read_text()


# -- JSBSim: campaigns on a LocalCluster ------------------------------------------------------

@pytest.fixture(scope="module")
def pinned_design(tmp_path_factory):
    """One design for the small campaigns, so that every execution flies the same controller."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for

    tp = trim("f16", POINTS[0])
    design = design_for(linearise(tp, "longitudinal_att"), method="auto", options={"region": "re_max=-1,abs_max=10"})
    return design.save(tmp_path_factory.mktemp("design") / "design.json")


def _metrics_by_run(out: Path) -> dict[int, tuple]:
    rows = cp.read_results(out / cp.RESULTS)
    return {i: (r["status"], r["seed"], r.get("stable"), r.get("metrics")) for i, r in rows.items()}


@pytest.mark.slow
@pytest.mark.jsbsim
def test_results_independent_of_workers_and_resume(tmp_path, pinned_design):
    c = cp.load_campaign(_write(tmp_path, _SMALL.format(design=pinned_design)))
    a, b = tmp_path / "one_worker", tmp_path / "two_workers"
    ra = cp.run_campaign(c, a, workers=1, quiet=True)
    assert ra.ran == 8 and ra.skipped == 0
    # Interrupted: the first 3 runs, then a row torn mid-write, then resumed on 2 workers.
    rb = cp.run_campaign(c, b, workers=2, runs=3, quiet=True)
    assert rb.ran == 3 and sorted(cp.read_results(b / cp.RESULTS)) == [0, 1, 2]
    with (b / cp.RESULTS).open("a") as fh:
        fh.write('{"run_id": 5, "seed": 1, "sta')
    rb = cp.run_campaign(c, b, workers=2, quiet=True)
    assert rb.ran == 5 and rb.skipped == 3
    lines = (b / cp.RESULTS).read_text().splitlines()
    assert len(lines) == 8 and sorted(json.loads(ln)["run_id"] for ln in lines) == list(range(8))
    ma, mb = _metrics_by_run(a), _metrics_by_run(b)
    assert sorted(ma) == sorted(mb) == list(range(8))
    for i in range(8):
        assert ma[i][:3] == mb[i][:3] and ma[i][0] == "ok", i
        assert ma[i][3].keys() == mb[i][3].keys()
        for k, v in ma[i][3].items():
            assert abs(v - mb[i][3][k]) <= 1e-9 * max(1.0, abs(v)), (i, k)
    # Uncertainty reached the flight: the draws differ between runs, so do the results.
    assert len({m[3]["tracking_error"] for m in ma.values()}) == 8
    # Nothing left to do: a third execution starts no cluster and changes nothing.
    rc = cp.run_campaign(c, b, workers=2, quiet=True)
    assert rc.ran == 0 and _metrics_by_run(b) == mb
    # Summary beside the results, recomputed from results.jsonl.
    summary = json.loads((b / "summary.json").read_text())
    rows = list(cp.read_results(b / cp.RESULTS).values())
    for e in summary["table"]:
        errs = [r["metrics"]["tracking_error"] for r in rows if r["flight_point"] == e["flight_point"]]
        assert e["runs"] == len(errs) == 4
        assert e["worst_tracking_error"] == max(errs) and e["median_tracking_error"] == pytest.approx(np.median(errs))
    for name in summary["plots"]:  # envelope maps 640 x 420, Monte Carlo spreads 900 x 480 (figures.py)
        assert _png_header(b / name) == ((640, 420) if name.startswith("envelope_") else (900, 480))


@pytest.mark.jsbsim
def test_directory_of_another_campaign_is_refused(tmp_path, pinned_design):
    c = cp.load_campaign(_write(tmp_path, _SMALL.format(design=pinned_design)))
    other = cp.load_campaign(_write(tmp_path, _SMALL.format(design=pinned_design).replace("master_seed = 11",
                                                                                         "master_seed = 12"), "o.toml"))
    cp.prepare_campaign(c, tmp_path / "out")
    with pytest.raises(CampaignError, match="another campaign definition"):
        cp.run_campaign(other, tmp_path / "out", workers=1, quiet=True)


@pytest.mark.slow
@pytest.mark.jsbsim
def test_failing_runs_become_failed_rows(tmp_path):
    c = cp.load_campaign(SCENARIOS / "f16_fail_campaign.toml")
    assert c.faults == {"raise": (1,), "exit": (2,), "bad_property": (4,)}
    out = tmp_path / "fail"
    res = cp.run_campaign(c, out, workers=2, quiet=True)
    rows = cp.read_results(out / cp.RESULTS)
    assert sorted(rows) == list(range(c.runs)) and res.ran == c.runs
    assert {i for i, r in rows.items() if r["status"] == "failed"} == {1, 2, 4}
    assert rows[1]["error"].startswith("RuntimeError: fault injection")
    assert rows[2]["error"].startswith("KilledWorker")
    assert rows[4]["error"].startswith("AircraftError") and "fault/no-such-property" in rows[4]["error"]
    for i in (0, 3, 5):
        assert rows[i]["status"] == "ok" and rows[i]["stable"] and "error" not in rows[i]
        assert all(isinstance(v, float) and math.isfinite(v) for v in rows[i]["metrics"].values())
    for r in rows.values():  # the inputs of failed rows are there too, for a re-run
        assert r["inputs"] == c.run_spec(r["run_id"])["inputs"] and r["seed"] == c.run_spec(r["run_id"])["seed"]
    # Resume keeping failed rows: nothing to run.
    assert cp.run_campaign(c, out, workers=1, retry_failed=False, quiet=True).ran == 0
    # A re-run of one row alone (no Dask) gives the same metrics.
    task = cp.task_for(c, cp.prepare_campaign(c, out), 3, out, record=False)
    assert cp.execute_run(task)["metrics"] == rows[3]["metrics"]


@pytest.mark.slow
@pytest.mark.jsbsim
def test_unknown_property_in_campaign_is_refused_before_running(tmp_path):
    text = (SCENARIOS / "f16_fail_campaign.toml").read_text().replace(
        "\n[faults]", '\n[uncertainty.offset]\n"aero/no-such-thing" = 1.0\n[faults]')
    c = cp.load_campaign(_write(tmp_path, text, "f16_bad_campaign.toml"))
    with pytest.raises(CampaignError, match=r"uncertainty\.offset.*aero/no-such-thing"):
        cp.prepare_campaign(c, tmp_path / "out")


@pytest.mark.jsbsim
def test_record_writes_rrd_per_run(tmp_path, pinned_design):
    c = cp.load_campaign(_write(tmp_path, _SMALL.format(design=pinned_design)))
    out = tmp_path / "rec"
    context = cp.prepare_campaign(c, out)
    row = cp.execute_run(cp.task_for(c, context, 1, out, record=True))
    assert row["status"] == "ok" and Path(row["rrd"]).is_file() and Path(row["rrd"]).name == "run-00001.rrd"


# -- gain scheduling --------------------------------------------------------------------------

@pytest.mark.jsbsim
def test_schedule_interpolates_between_nodes_and_holds_outside():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for
    from flightsmc.schedule import build_schedule

    nodes = []
    for p in ("mach=0.3,alt_ft=5000", "mach=0.5,alt_ft=15000"):
        tp = trim("f16", p)
        nodes.append((tp, design_for(linearise(tp, "longitudinal_att"), method="static",
                                     options={"region": "re_max=-1,abs_max=10"})))
    sched = build_schedule(nodes[::-1], variable="mach")
    assert sched.values == (pytest.approx(0.3), pytest.approx(0.5))
    (t0, d0), (t1, d1) = nodes
    at0 = sched.at(t0)
    assert np.array_equal(at0.matrices["F"], d0.matrices["F"]) and np.array_equal(at0.triple.A, d0.triple.A)
    mid = trim("f16", "mach=0.4,alt_ft=10000")
    lam = (mid.conditions["mach"] - 0.3) / 0.2
    dm = sched.at(mid)
    for k in ("F", "G_l"):
        np.testing.assert_allclose(dm.matrices[k], (1 - lam) * d0.matrices[k] + lam * d1.matrices[k], rtol=1e-12,
                                   atol=1e-14)
    np.testing.assert_allclose(dm.triple.B, (1 - lam) * d0.triple.B + lam * d1.triple.B, rtol=1e-12, atol=1e-14)
    dm.law()  # a valid runtime law for the interpolated plant
    far = trim("f16", "mach=0.7,alt_ft=25000")
    assert np.array_equal(sched.at(far).matrices["G_l"], d1.matrices["G_l"])
    near = build_schedule(nodes, variable="mach", mode="nearest")
    assert np.array_equal(near.at(mid).matrices["F"], (d0 if lam < 0.5 else d1).matrices["F"])
    assert dm.to_dict()["info"]["schedule"]["nodes"][0]["weight"] == pytest.approx(1 - lam)


_FAIR = """
[campaign]
name = "fair"
scenario = "f16_longitudinal"
master_seed = 3
runs = 4

[flight]
points = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]
duration_s = 4.0
commands = [{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 0.5, width_s = 0.5 },
            { output = "V", kind = "step", amplitude = 10.0, start_s = 2.0 }]

[design]  # the scenario's former static design: the schedule below interpolates static designs
method = "static"
options = { region = "re_max=-1,abs_max=10", delta = 0.3 }

[controllers.single]
design_point = "mach=0.30,alt_ft=5000"

[controllers.scheduled]
schedule = ["mach=0.30,alt_ft=5000", "mach=0.70,alt_ft=10000"]
variable = "qbar_psf"

[uncertainty]
mass_delta_lbs = { uniform = [-800.0, 800.0] }
scale = { "metrics/Sw-sqft" = { uniform = [0.95, 1.05] } }
actuator_tau_s = { elevator = { uniform = [0.02, 0.05] } }
sensor_noise = { q = 0.001, theta = 0.0005 }
"""


@pytest.mark.slow
@pytest.mark.jsbsim
def test_controllers_at_a_point_follow_one_reference(tmp_path):
    """Fairness: every controller flown at a point follows the ideal model of that point's own
    linearisation (the same y_m for the same draw), and at a schedule node shared with the single
    design the two controllers are the same controller (identical rows)."""
    from flightsmc.flight.aircraft import load_aircraft
    from flightsmc.flight.closed_loop import prepare_flight
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import load_trim_point
    from flightsmc.ideal_model import lqr_ideal_model
    from flightsmc.smcdesign import SMCDesign

    c = cp.load_campaign(_write(tmp_path, _FAIR))
    assert [x.name for x in c.controllers] == ["single", "scheduled"] and c.reference == "flight_point"
    out = tmp_path / "fair"
    context = cp.prepare_campaign(c, out)
    assert sorted(context["references"]) == sorted(c.flight_points)
    assert json.loads((out / "references.json").read_text()) == context["references"]
    ac = load_aircraft("f16")
    runs = {i: cp.fly_task(cp.task_for(c, context, i, out, record=False))[0] for i in range(4)}
    for k, point in enumerate(c.flight_points):
        single, sched = runs[2 * k], runs[2 * k + 1]
        assert single.flight_point == sched.flight_point == point
        np.testing.assert_array_equal(single.y_ideal, sched.y_ideal)
        assert np.ptp(single.y_ideal[:, single.outputs.index("V")]) > 5.0  # the commands reached the model
        # It is the point's own LQR ideal model, with prepare_flight's input scaling and command lag.
        tp = load_trim_point(context["trims"][point])
        triple = linearise(tp, c.channel)
        ref = cp.load_reference(context["references"][point])
        own = lqr_ideal_model(triple, ("theta", "V"), input_scale={n: 0.25 * (ac.inputs[n].max - ac.inputs[n].min)
                                                                    for n in triple.inputs})
        own = own.with_command_lag(FlightConfig().command_lag_s)
        for name in ("A_m", "B", "C", "L_x", "L_r"):
            np.testing.assert_allclose(getattr(ref, name), getattr(own, name), rtol=1e-12, atol=1e-12)
    # Off the node the scheduled law differs, so the shared y_m is not a coincidence of equal laws.
    d_single, d_sched = (context["designs"][n][c.flight_points[1]] for n in ("single", "scheduled"))
    assert not np.array_equal(d_single["matrices"]["F"], d_sched["matrices"]["F"])
    assert not np.array_equal(runs[2].y, runs[3].y)
    # At the shared node: one design, and the same row for both controllers.
    d_single, d_sched = (context["designs"][n][c.flight_points[0]] for n in ("single", "scheduled"))
    assert d_single["matrices"] == d_sched["matrices"] and d_single["triple"] == d_sched["triple"]
    np.testing.assert_array_equal(runs[0].y, runs[1].y)
    rows = [cp.execute_run(cp.task_for(c, context, i, out, record=False)) for i in (0, 1)]
    assert [r["status"] for r in rows] == ["ok", "ok"]
    for key in ("draw", "flight_point", "inputs", "stable", "end_reason", "applied", "metrics"):
        assert rows[0][key] == rows[1][key], key
    # There the reference is also what fly builds by default for the single design (made at that point).
    tp0 = load_trim_point(context["trims"][c.flight_points[0]])
    cfg = FlightConfig(duration_s=c.duration_s, controller_hz=c.controller_hz, commands=c.commands,
                       tracked=c.tracked)
    default = prepare_flight(SMCDesign.from_dict(d_single), tp0, cfg, ac, None).model
    np.testing.assert_array_equal(default.L_x, cp.load_reference(context["references"][c.flight_points[0]]).L_x)
    # reference = "design" (the former behaviour): no shared model is shipped.
    legacy = cp.load_campaign(_write(tmp_path, _FAIR + '[metrics]\nreference = "design"\n', "l.toml"))
    assert legacy.fingerprint() != c.fingerprint()
    assert cp.prepare_campaign(legacy, tmp_path / "legacy")["references"] == {}


def test_a_campaign_holds_the_other_axes_unless_it_says_free_and_the_fingerprint_tells_them_apart(tmp_path):
    """Rows flown with the lateral axis free (before the default hold) and held are different campaigns: a folder of
    one is not resumed as the other."""
    held = cp.load_campaign(_write(tmp_path, _minimal()))
    text = _minimal().replace('[flight]\npoints = ["mach=0.3,alt_ft=5000"]\n',
                              '[flight]\npoints = ["mach=0.3,alt_ft=5000"]\nfree_axes = true\n')
    free = cp.load_campaign(_write(tmp_path, text, "free_campaign.toml"))
    assert not held.free_axes and free.free_axes
    assert held.definition()["other_axes"] == "held" and free.definition()["other_axes"] == "free"
    assert held.fingerprint() != free.fingerprint()
