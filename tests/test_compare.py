"""``flightsmc compare`` (flightsmc.compare) read back from the .rrd it writes: both runs under /runs/<name>/,
B - A on a common time base, the summary table; and ``flightsmc view`` feeding the viewer only recordings."""

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rrd_reader import read_properties, read_series, series_names

from flightsmc.cli import main
from flightsmc.compare import CompareError, read_run, recordings_of, run_name, summary_table, write_comparison
from flightsmc.flight.bookkeeping import FlightRun
from flightsmc.record import write_recording

DEG = 180.0 / math.pi
T = 0.02


@pytest.fixture(autouse=True)
def strict_rerun():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def flight_run(*, gain: float, n: int = 251, t0: float = 0.0, sliding: bool = True) -> FlightRun:
    """A FlightRun as the runners build it: theta (rad) and V (ft/s) following a step command on theta,
    elevator and throttle with limits and rate-limited samples; ``gain`` sets how hard the law works."""
    t = t0 + np.arange(n) * T
    command = np.where(t >= 0.5, 0.05, 0.0)
    ideal = 0.05 * np.clip(t - 0.5, 0, None) / (0.3 + np.clip(t - 0.5, 0, None))
    y = np.stack([ideal * (1 - 0.1 / gain) + 0.001 * np.sin(gain * t), 0.5 * np.sin(t)], axis=1)
    u = np.stack([0.2 * np.tanh(gain * (command - y[:, 0])) , 0.05 * np.sin(gain * t)], axis=1)
    rate_limited = np.zeros((n, 2), bool)
    rate_limited[1:, 1] = np.abs(np.diff(u[:, 1])) / T > 0.9 * 0.05 * gain
    s = np.stack([command - y[:, 0], 0.1 * np.cos(t)], axis=1) if sliding else np.zeros((n, 0))
    return FlightRun(
        t=t, y=y, y_ideal=np.stack([ideal, np.zeros(n)], axis=1), u=u, u_demand=1.2 * u, s=s,
        flight={"alpha_deg": 3.0 + y[:, 0] * DEG, "airspeed_kts": np.full(n, 300.0)},
        position_ft=np.stack([500.0 * t, 0 * t, 0 * t], axis=1), quaternion_xyzw=np.tile([0.0, 0, 0, 1], (n, 1)),
        outputs=("theta", "V"), inputs=("elevator", "throttle"),
        limits={"elevator": (-0.3, 0.3), "throttle": (-0.2, 0.6)}, delta=0.02 if sliding else 0.0,
        events=((0.0, "INFO", "start at mach=0.5"),), end_reason="completed",
        metrics={"end_reason": "completed", "tracking": {"theta": {"rms": 0.002 * gain}},
                 "inputs": {"elevator": {"position_limited_fraction": 0.0, "rate_limited_fraction": 0.0},
                            "throttle": {"position_limited_fraction": 0.0,
                                         "rate_limited_fraction": float(rate_limited[:, 1].mean())}}},
        flight_point="mach=0.5", position_limited=np.zeros((n, 2), bool), rate_limited=rate_limited,
        units={"theta": "rad", "V": "ft/s", "elevator": "norm", "throttle": "norm"},
        commands={"theta": command}, rate_limits={"elevator": 2.0, "throttle": 0.5})


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A scenario's folder: an SMC and an LQG run of one flight point, and the JSON files a scenario writes."""
    rr.set_strict_mode(True)
    out = tmp_path_factory.mktemp("runs")
    smc = flight_run(gain=8.0)
    lqg = flight_run(gain=2.0, n=241, t0=0.1, sliding=False)  # shorter and later: a common time base is needed
    write_recording(out / "smc.rrd", smc.record("f16 · static · mach=0.5",
                                                {"method": "static", "scenario": "s", "aircraft": "f16"}),
                    recording_id="smc")
    write_recording(out / "lqg.rrd", lqg.record("f16 · lqg · mach=0.5",
                                                {"method": "lqg", "scenario": "s", "aircraft": "f16",
                                                 "unmet_requirements": "disk margin 0.4 < 0.5"}),
                    recording_id="lqg")
    (out / "smc.metrics.json").write_text("{}")
    (out / "summary.json").write_text("{}")
    rr.set_strict_mode(False)
    return out, smc, lqg


@pytest.fixture(scope="module")
def compared(folder, tmp_path_factory):
    out, smc, lqg = folder
    rr.set_strict_mode(True)
    # the SMC first: A of the differences
    path, runs = write_comparison([out / "smc.rrd", out / "lqg.rrd"], tmp_path_factory.mktemp("cmp") / "c.rrd")
    rr.set_strict_mode(False)
    return path, runs, smc, lqg


def test_a_run_is_named_after_its_method_and_flight_point():
    assert run_name({"method": "static", "flight_point": "mach=0.5", "controller": "python"}, "t") == \
        "static · mach=0.5"
    assert run_name({"method": "lqg", "flight_point": "mach=0.5", "controller": "jsbsim-xml"}, "t") == \
        "lqg · jsbsim-xml · mach=0.5"
    assert run_name({}, "my title") == "my title"


def test_both_runs_series_are_under_their_own_names(compared):
    path, runs, smc, lqg = compared
    assert [r.name for r in runs] == ["static · mach=0.5", "lqg · mach=0.5"]
    assert [r.part for r in runs] == ["static_mach_0.5", "lqg_mach_0.5"]
    series = read_series(path)
    for part, run in (("static_mach_0.5", smc), ("lqg_mach_0.5", lqg)):
        t, theta = series[f"/runs/{part}/outputs/theta/measured"]
        np.testing.assert_allclose(t, run.t, atol=1e-9)
        np.testing.assert_allclose(theta, run.y[:, 0] * DEG, rtol=1e-12)
        np.testing.assert_allclose(series[f"/runs/{part}/inputs/throttle/applied"][1], run.u[:, 1], rtol=1e-12)
        np.testing.assert_allclose(series[f"/runs/{part}/outputs/theta/command"][1], run.commands["theta"] * DEG,
                                   rtol=1e-12)
    assert "/runs/static_mach_0.5/switching/norm_over_delta" in series
    assert not any(k.startswith("/runs/lqg_mach_0.5/switching") for k in series)  # the LQG has no s
    names = series_names(path)
    assert names["/runs/lqg_mach_0.5/outputs/theta/measured"] == "lqg · mach=0.5: theta measured [deg]"
    assert read_properties(path)["name"] == "compare: static · mach=0.5 vs lqg · mach=0.5"


def test_the_rate_series_is_the_applied_inputs_difference_over_the_period(compared):
    path, _, smc, _ = compared
    series = read_series(path)
    t, rate = series["/runs/static_mach_0.5/inputs/throttle/rate"]
    np.testing.assert_allclose(t, smc.t[1:], atol=1e-9)
    np.testing.assert_allclose(rate, np.diff(smc.u[:, 1]) / T, rtol=1e-9, atol=1e-12)
    assert set(series["/runs/static_mach_0.5/inputs/throttle/rate_max"][1]) == {0.5}


def test_the_difference_is_b_minus_a_at_common_times(compared):
    path, _, smc, lqg = compared
    series = read_series(path)
    t, diff = series["/differences/theta/lqg_mach_0.5"]
    common = (smc.t >= lqg.t[0] - 1e-9) & (smc.t <= lqg.t[-1] + 1e-9)
    np.testing.assert_allclose(t, smc.t[common], atol=1e-9)
    b = {round(x, 9): v for x, v in zip(lqg.t, lqg.y[:, 0], strict=True)}
    expected = np.array([b[round(x, 9)] for x in smc.t[common]]) - smc.y[common, 0]  # same sample times here
    np.testing.assert_allclose(diff, expected * DEG, rtol=0, atol=1e-12)
    assert "/differences/V/lqg_mach_0.5" not in series  # V has no command: not a tracked output


def test_the_summary_names_both_runs_and_their_figures(compared):
    path, runs, smc, lqg = compared
    from rerun.chunk import RrdReader

    text = next(row[0] for chunk in RrdReader(str(path)).stream() if chunk.entity_path == "/summary"
                for row in chunk.to_record_batch().column("TextDocument:text").to_pylist())
    assert text == summary_table(runs)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ")[1:] for line in text.splitlines() if
            line.startswith("| ")}
    assert "**static · mach=0.5**" in text.splitlines()[0] and "**lqg · mach=0.5**" in text.splitlines()[0]
    rms = [float(c.strip(" |")) for c in rows["tracking rms theta [deg]"]]
    assert rms == pytest.approx([0.016 * DEG, 0.004 * DEG], rel=1e-2)
    rates = [float(c.strip(" |")) for c in rows["throttle rms rate [1/s]"]]
    for value, run in zip(rates, (smc, lqg), strict=True):
        assert value == pytest.approx(math.sqrt(np.mean((np.diff(run.u[:, 1]) / T) ** 2)), rel=1e-2)
    assert rows["requirements met"][0].strip(" |") == "yes"
    assert rows["requirements met"][1].strip(" |").startswith("no: disk margin")
    assert rows["throttle at its rate limit"][0].strip(" |").endswith("%")


def test_every_overlay_has_a_fixed_y_range_shared_by_the_runs(compared):
    path, runs, *_ = compared
    from flightsmc.compare import comparison_blueprint

    views = []

    def walk(part):
        if isinstance(part, rrb.TimeSeriesView):
            views.append(part)
        for sub in getattr(part, "contents", None) or ():
            walk(sub)

    walk(comparison_blueprint(runs).root_container)
    theta = next(v for v in views if str(v.name).startswith("theta [deg]"))
    assert "ScalarAxis" in theta.properties  # a fixed range, not Rerun's automatic one
    assert len(views) >= 2 + 2 * 2 + 1 + 2  # theta and its error, two inputs and rates, ||s||/delta, flight


def test_compare_takes_folders_and_ignores_their_json(folder, tmp_path, capsys):
    out, *_ = folder
    assert recordings_of([out]) == [out / "lqg.rrd", out / "smc.rrd"]
    with pytest.raises(CompareError, match="not a .rrd recording"):
        recordings_of([out / "summary.json"])
    assert main(["compare", str(out), "-o", str(tmp_path / "c.rrd")]) == 0
    line = capsys.readouterr().out
    assert line.count("\n") == 1 and "2 run(s)" in line
    assert main(["compare", str(tmp_path / "missing")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert main(["compare", str(out / "smc.rrd"), "-o", str(out / "smc.rrd")]) == 2
    capsys.readouterr()
    again = tmp_path / "again"
    again.mkdir()
    for name in ("smc.rrd", "lqg.rrd"):
        shutil.copy(out / name, again / name)
    assert main(["compare", str(again), "-o", str(again / "compare.rrd")]) == 0
    assert main(["compare", str(again), "-o", str(again / "compare.rrd")]) == 0  # its own output is not a run
    assert "2 run(s)" in capsys.readouterr().out.splitlines()[-1]


def test_a_corrupt_recording_is_a_compare_error(tmp_path):
    (tmp_path / "bad.rrd").write_bytes(b"not a recording")
    with pytest.raises(CompareError, match="not a readable Rerun recording"):
        read_run(tmp_path / "bad.rrd")


def test_view_feeds_the_viewer_only_recordings_without_their_own_blueprint_and_the_layout_first(
        monkeypatch, folder):
    """Measured with rerun 0.41 under Xvfb: a default blueprint embedded in any of the files displaces the folder's,
    and a .rbl given after the recordings is not applied; given first to blueprint-free copies, it is."""
    from rerun.chunk import RrdReader

    from flightsmc.viewer import view_recordings

    out, *_ = folder
    started = []
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr("flightsmc.viewer.shutil.which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr("flightsmc.viewer.subprocess.Popen", lambda cmd, **kw: started.append(cmd))
    assert view_recordings(out)
    cmd = started[0]
    files = cmd[cmd.index("--port") + 2:]
    assert files[0].endswith(".rbl") and all(f.endswith(".rrd") for f in files[1:]) and len(files) == 3
    assert not any(f.endswith(".json") for f in cmd)
    for copy, original in zip(files[1:], ("lqg.rrd", "smc.rrd"), strict=True):
        assert Path(copy).name == original and Path(copy).parent != out
        assert RrdReader(copy).blueprints() == [] and RrdReader(str(out / original)).blueprints() != []
        assert read_series(copy).keys() == read_series(out / original).keys()
        assert read_properties(copy) == read_properties(out / original)
        (entry,) = RrdReader(copy).recordings()
        assert entry.recording_id == Path(original).stem
    shutil.rmtree(Path(files[0]).parent)


def test_the_difference_interpolates_between_samples_of_another_time_base(tmp_path):
    """B on a grid offset by half a period: B - A is B's linear interpolation minus A."""
    a_run, b_run = flight_run(gain=8.0, n=101), flight_run(gain=2.0, n=100, t0=T / 2)
    for name, run in (("a", a_run), ("b", b_run)):
        write_recording(tmp_path / f"{name}.rrd", run.record(name, {"method": name, "flight_point": "p"}))
    from flightsmc.compare import differences

    a, b = read_run(tmp_path / "a.rrd"), read_run(tmp_path / "b.rrd")
    t, d = differences(a, b)["theta"]
    inside = (a_run.t >= b_run.t[0]) & (a_run.t <= b_run.t[-1])
    np.testing.assert_allclose(t, a_run.t[inside], atol=1e-9)
    expected = np.interp(a_run.t[inside], b_run.t, b_run.y[:, 0]) - a_run.y[inside, 0]
    np.testing.assert_allclose(d, expected * DEG, rtol=0, atol=1e-9)  # times are whole nanoseconds in the file



@pytest.mark.viewer
@pytest.mark.slow
def test_the_comparison_shows_both_runs_traces_in_one_panel(compared, tmp_path):
    """The real viewer (Xvfb, software Vulkan) draws the tracking panel with both runs' colours."""
    from flightsmc.compare import RUN_COLOURS
    from flightsmc.viewer import screenshot, screenshot_prerequisites

    missing = screenshot_prerequisites()
    if missing:
        pytest.skip(f"no headless viewer here: {missing}")
    from PIL import Image

    path, *_ = compared
    png = screenshot([path], tmp_path / "compare.png", size=(1920, 1080), timeout_s=240.0)
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = rgb.shape
    panel = rgb[int(0.08 * h):int(0.38 * h), int(0.02 * w):int(0.7 * w)]  # the first tracking panel: theta
    area = panel.shape[0] * panel.shape[1] / 1e6
    for colour in RUN_COLOURS[:2]:
        near = np.abs(panel - np.array(colour)).sum(axis=-1) < 40
        assert np.count_nonzero(near) > 500 * area, colour


@pytest.mark.jsbsim
def test_two_seconds_of_the_f16_smc_and_lqg_compared(tmp_path):
    """Flown by the real runner: the command and the rate limits reach the recordings, and compare holds both."""
    from flightsmc.flight.closed_loop import Command, FlightConfig, fly
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    tp = trim("f16", "mach=0.30,alt_ft=5000")
    triple = linearise(tp, "longitudinal_att")
    cfg = FlightConfig(duration_s=2.0, commands=(Command("theta", "step", 0.02, start_s=0.5),), tracked=("theta", "V"))
    paths = []
    for method, options in (("static", {"region": "re_max=-1,abs_max=10", "delta": 0.3}), ("lqg", {})):
        run = fly(design(triple, method, **options), tp, cfg)
        assert set(run.commands) == {"theta", "V"} and run.commands["theta"][-1] == pytest.approx(0.02)
        assert set(run.rate_limits) == set(run.inputs) and all(r > 0 for r in run.rate_limits.values())
        paths.append(write_recording(tmp_path / f"{method}.rrd", run.record(method, {"method": method})))
    path, runs = write_comparison(paths, tmp_path / "compare.rrd")
    series = read_series(path)
    assert [r.name for r in runs] == ["static · mach=0.3,alt_ft=5000", "lqg · mach=0.3,alt_ft=5000"]
    for run in runs:
        assert f"/runs/{run.part}/outputs/theta/command" in series
        assert f"/runs/{run.part}/inputs/throttle/rate_max" in series
    assert f"/differences/theta/{runs[1].part}" in series


def test_the_comparison_carries_every_runs_events_under_its_name(compared):
    """Each run's events come back from its recording (the LQG's exactly the one its run had; the SMC's with the
    boundary-layer entries its recording adds) and are logged under its own path with its name in front."""
    from rerun.chunk import RrdReader

    path, runs, _, _ = compared
    smc, lqg = runs
    assert lqg.events == ((0.0, "INFO", "start at mach=0.5"),)
    assert smc.events[0] == (0.0, "INFO", "start at mach=0.5") and any("||s||" in e[2] for e in smc.events[1:])
    logged = {}
    for chunk in RrdReader(str(path)).stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("runs/") and entity.endswith("/events"):
            logged[entity] = [row[0] for row in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert logged == {f"runs/{r.part}/events": [f"{r.name}: {e[2]}" for e in r.events] for r in runs}
