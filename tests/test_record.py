"""The recording schema (flightsmc.record) read back from .rrd files: names, units, errors, masks,
events, layouts, the atomic write; and the viewer entry points (flightsmc.viewer) without a display."""

import math
import re
import shutil
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rrd_reader import entity_paths, read_properties, read_series, series_names

from flightsmc import record as rec_mod
from flightsmc.cli import main
from flightsmc.record import (
    AIRSPEED_MIN_KTS,
    Layout,
    RunRecord,
    boundary_layer_events,
    display_unit,
    key_metrics,
    layout_blueprint,
    layout_of,
    merge_layouts,
    write_recording,
)
from flightsmc.viewer import BIND, read_layout, spawn_viewer, view_recordings, viewer_command

DEG = 180.0 / math.pi


@pytest.fixture(autouse=True)
def strict_rerun():
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def synthetic(n: int = 501, *, with_ideal: bool = True, title: str = "test · f16 · static · mach=0.3") -> RunRecord:
    """A record like a flight's: rad, rad/s, ft/s outputs, norm inputs with limits and flags, an
    airspeed ramp through the α/β threshold, a pose."""
    t = np.linspace(0.0, 10.0, n)
    y = {"theta": 0.05 * np.sin(t), "q": 0.05 * np.cos(t), "V": 3.0 * np.sin(0.5 * t)}
    ideal = {k: 0.9 * v for k, v in y.items()} if with_ideal else {}
    u = {"elevator": 0.3 * np.sin(2 * t), "throttle": 0.1 * np.cos(t)}
    flags = {"elevator": np.abs(u["elevator"]) > 0.29, "throttle": np.zeros(n, bool)}
    s = np.stack([0.5 * np.exp(-t) * np.cos(3 * t), 0.3 * np.sin(t)], axis=1)
    flight = {"alpha_deg": 5.0 + np.sin(t), "beta_deg": np.cos(t), "nz_g": 1.0 + 0.1 * np.sin(t),
              "airspeed_kts": 4.0 * t, "groundspeed_kts": 4.0 * t}
    pos = np.stack([300.0 * t, 10.0 * t, -np.ones(n)], axis=1)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return RunRecord(t=t, outputs=y, inputs=u, s=s, delta=0.25, ideal=ideal,
                     demands={k: 1.1 * v for k, v in u.items()},
                     limits={"elevator": (-0.29, 0.29), "throttle": (-0.2, 0.8)}, flight=flight,
                     position_ft=pos, quaternion_xyzw=quat, events=[(0.0, "INFO", "start")], title=title,
                     units={"theta": "rad", "q": "rad/s", "V": "ft/s", "elevator": "norm", "throttle": "norm"},
                     position_limited=flags,
                     rate_limited={"elevator": flags["elevator"] & (t > 5), "throttle": flags["throttle"]},
                     properties={"aircraft": "f16", "channel": "longitudinal_att", "design_point": "mach=0.30",
                                 "flight_point": "mach=0.3", "method": "static", "seed": 3, "unused": None},
                     metrics={"stable": True, "end_reason": "completed", "boundary_layer_fraction": 0.9,
                              "tracking": {"theta": {"rms": 0.01, "peak": 0.02}, "V": {"rms": 2.0, "peak": 3.0}},
                              "steady_state_error": {"theta": -0.001},
                              "inputs": {"elevator": {"position_limited_fraction": 0.1, "rate_limited_fraction": 0.05,
                                                      "activity": 0.3}}},
                     commands={"theta": np.where(t >= 1.0, 0.05, 0.0)}, rate_limits={"elevator": 1.5, "throttle": 0.5})


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    rr.set_strict_mode(True)
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    record = synthetic()
    write_recording(path, record, recording_id="test-run")
    rr.set_strict_mode(False)
    return path, record


def test_recording_is_named_and_carries_run_properties_and_key_metrics(written):
    path, record = written
    props = read_properties(path)
    assert props["name"] == record.title
    assert props["run"] == {"aircraft": "f16", "channel": "longitudinal_att", "design_point": "mach=0.30",
                            "flight_point": "mach=0.3", "method": "static", "seed": 3}
    m = props["metrics"]
    assert m["stable"] is True and m["end_reason"] == "completed"
    assert m["tracking rms theta [deg]"] == pytest.approx(0.01 * DEG, rel=1e-12)
    assert m["tracking rms V [ft/s]"] == pytest.approx(2.0, rel=1e-12)
    assert m["steady-state error theta [deg]"] == pytest.approx(-0.001 * DEG, rel=1e-12)
    assert m["elevator position limited fraction"] == pytest.approx(0.1)


def test_every_output_has_an_error_series_equal_to_ideal_minus_measured(written):
    path, record = written
    series = read_series(path)
    for name in record.outputs:
        t, err = series[f"/outputs/{name}/error"]
        _, measured = series[f"/outputs/{name}/measured"]
        _, ideal = series[f"/outputs/{name}/ideal"]
        np.testing.assert_allclose(err, ideal - measured, rtol=0, atol=1e-12)
        np.testing.assert_allclose(t, record.t, atol=1e-9)


def test_without_an_ideal_model_the_error_is_minus_the_output(tmp_path):
    record = synthetic(with_ideal=False)
    path = write_recording(tmp_path / "lin.rrd", record)
    series = read_series(path)
    for name in record.outputs:
        _, err = series[f"/outputs/{name}/error"]
        _, measured = series[f"/outputs/{name}/measured"]
        np.testing.assert_array_equal(err, -measured)
        assert f"/outputs/{name}/ideal" not in series


def test_every_series_and_plot_name_carries_a_unit(written):
    path, _ = written
    names = series_names(path)
    assert len(names) >= 20
    for entity, name in names.items():
        assert re.search(r" \[[^\]]+\]$", name), (entity, name)
    views = []

    def walk(part):
        if isinstance(part, rrb.TimeSeriesView):
            views.append(str(part.name))
        for sub in getattr(part, "contents", None) or ():
            walk(sub)

    for part in layout_blueprint(layout_of(synthetic())).root_container.contents:
        walk(part)
    assert len(views) == 3 * 2 + 2 * 2 + 2 + 5  # outputs and errors, inputs and their rates, sliding, flight
    for name in views:
        assert re.search(r"\[[^\]]+\]", name), name


def test_angles_and_rates_are_recorded_in_degrees_inputs_as_deviations(written):
    path, record = written
    series = read_series(path)
    np.testing.assert_allclose(series["/outputs/theta/measured"][1], record.outputs["theta"] * DEG, rtol=1e-12)
    np.testing.assert_allclose(series["/outputs/q/ideal"][1], record.ideal["q"] * DEG, rtol=1e-12)
    np.testing.assert_allclose(series["/outputs/V/measured"][1], record.outputs["V"], rtol=1e-12)
    np.testing.assert_allclose(series["/inputs/elevator/applied"][1], record.inputs["elevator"], rtol=1e-12)
    names = series_names(path)
    assert names["/outputs/theta/measured"] == "theta measured [deg]"
    assert names["/outputs/q/measured"] == "q measured [deg/s]"
    assert names["/inputs/throttle/applied"] == "throttle applied [-]"


def test_alpha_and_beta_are_nan_below_the_airspeed_threshold(written):
    path, record = written
    series = read_series(path)
    slow = record.flight["airspeed_kts"] < AIRSPEED_MIN_KTS
    assert 0 < slow.sum() < slow.size
    for key in ("alpha_deg", "beta_deg"):
        _, v = series[f"/flight/{key}"]
        assert np.all(np.isnan(v[slow]))
        np.testing.assert_allclose(v[~slow], record.flight[key][~slow], rtol=1e-12)
    _, nz = series["/flight/nz_g"]
    assert np.all(np.isfinite(nz))


def test_limit_markers_sit_on_the_clipped_samples_at_the_applied_value(written):
    path, record = written
    series = read_series(path)
    flags = record.position_limited["elevator"]
    t, v = series["/inputs/elevator/position_limited"]
    np.testing.assert_allclose(t, record.t[flags], atol=1e-9)
    np.testing.assert_allclose(v, record.inputs["elevator"][flags], rtol=1e-12)
    assert "/inputs/throttle/position_limited" not in series  # never clipped: nothing to mark


def test_boundary_layer_events_on_leaving_and_reentering():
    t = np.arange(0.0, 10.0, 0.01)
    norm = np.full(t.size, 0.1)
    norm[t < 1.0] = 1.0  # reaching phase: not an exit
    norm[(t >= 3.0) & (t < 4.0)] = 0.5  # one excursion
    norm[(t >= 6.0) & (t < 6.2)] = 0.4  # two short excursions 0.1 s apart: one event pair
    norm[(t >= 6.3) & (t < 6.5)] = 0.6
    norm[t >= 9.0] = 0.3  # still out at the end
    ev = boundary_layer_events(t, norm, 0.2)
    kinds = [(round(w, 2), text.split(" (")[0].split(" after")[0]) for w, _, text in ev]
    assert kinds == [(3.0, "||s|| left the boundary layer"), (4.0, "||s|| re-entered the boundary layer"),
                     (6.0, "||s|| left the boundary layer"), (6.5, "||s|| re-entered the boundary layer"),
                     (9.0, "||s|| left the boundary layer")]
    assert "peak ||s|| 0.6 = 3 delta" in ev[2][2]
    assert "after 1.00 s" in ev[1][2]
    assert boundary_layer_events(t, np.ones(t.size), 0.2) == []


def test_recorded_events_include_the_boundary_layer_exits(written):
    path, record = written
    from rerun.chunk import RrdReader

    texts = []
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == "/events":
            texts += [row[0] for row in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert texts[0] == "start"
    expected = boundary_layer_events(record.t, np.linalg.norm(record.s, axis=1), record.delta)
    assert expected and all(text in texts for _, _, text in expected)


def test_display_units():
    assert display_unit("rad") == ("deg", pytest.approx(DEG))
    assert display_unit("rad/s") == ("deg/s", pytest.approx(DEG))
    assert display_unit("norm") == ("-", 1.0)
    assert display_unit(None) == ("-", 1.0)
    assert display_unit("ft/s") == ("ft/s", 1.0)


def test_key_metrics_of_a_linear_run():
    m = key_metrics({"diverged": False, "reach_time_s": 0.4, "settling_time_s": None, "y0_norm": 1.0}, {})
    assert m == {"diverged": False, "reach_time_s": 0.4}


def test_layout_is_recorded_and_layouts_merge_to_hold_every_run(written, tmp_path):
    path, record = written
    lay = read_layout(path)
    assert lay == layout_of(record)
    assert lay.outputs == (("theta", "deg"), ("q", "deg/s"), ("V", "ft/s")) and lay.n_s == 2 and lay.world
    lo, hi, n = lay.plots["outputs/theta"]
    assert (lo, hi, n) == (pytest.approx(-0.05 * DEG, rel=1e-3), pytest.approx(0.05 * DEG, rel=1e-3), 3)
    other = Layout(outputs=(("phi", "deg"), ("theta", "deg")), inputs=("aileron",), n_s=3,
                   plots={"outputs/theta": (-10.0, 1.0, 2)})
    merged = merge_layouts([lay, other])
    assert [n for n, _ in merged.outputs] == ["theta", "q", "V", "phi"]
    assert merged.inputs == ("elevator", "throttle", "aileron") and merged.n_s == 3 and merged.world
    assert merged.plots["outputs/theta"] == (-10.0, pytest.approx(0.05 * DEG, rel=1e-3), 3)
    assert Layout.from_json(merged.to_json()) == merged


def test_body_is_drawn_larger_on_a_long_path(written):
    _, record = written
    lay = layout_of(record)
    extent = float(np.ptp(record.position_ft[:, 0]))
    assert lay.body_scale == pytest.approx(extent / 25.0 / rec_mod.BODY_LENGTH_FT)
    vertices, colors = rec_mod.aircraft_mesh(50.0)
    assert vertices.shape == colors.shape and vertices.shape[0] % 3 == 0
    assert vertices[:, 0].max() == pytest.approx(0.55 * 50.0)  # the nose is +x (forward)
    assert vertices[:, 2].min() < 0  # the fin points up: -z in FRD


def test_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "run.rrd"
    write_recording(path, synthetic(), recording_id="first")
    before = path.read_bytes()

    def broken(rec, record, layout):
        rec.log("outputs/x/measured", rr.Scalars(1.0))
        raise RuntimeError("disk full")

    monkeypatch.setattr(rec_mod, "_log_record", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        write_recording(path, synthetic(), recording_id="second")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]
    with pytest.raises(RuntimeError):
        write_recording(tmp_path / "new.rrd", synthetic())
    assert not (tmp_path / "new.rrd").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_a_linear_record_is_well_formed(tmp_path):
    """No flight data, no limits, no pose (``flightsmc simulate``): the same units conventions."""
    t = np.linspace(0, 5, 101)
    record = RunRecord(t=t, outputs={"y1": np.exp(-t)}, inputs={"u1": -np.exp(-t)}, s=np.exp(-t)[:, None],
                       delta=0.1, title="simulate · static · linear plant")
    path = write_recording(tmp_path / "lin.rrd", record)
    assert read_properties(path)["name"] == "simulate · static · linear plant"
    names = series_names(path)
    assert names["/outputs/y1/measured"] == "y1 measured [-]" and names["/inputs/u1/applied"] == "u1 applied [-]"
    assert not any(p.startswith("/world") or p.startswith("/flight") for p in entity_paths(path))
    assert not read_layout(path).world


def test_a_law_without_a_sliding_variable_gets_no_sliding_panels(tmp_path):
    """An lqg or lqi run (s has no column): no switching series, tab, boundary-layer events or figures."""
    from dataclasses import replace

    base = synthetic()
    record = replace(base, s=np.zeros((base.t.size, 0)), delta=0.0,
                     events=[(0.0, "INFO", "start"), (0.0, "INFO", "||s|| entered the boundary layer (delta=0)")])
    path = write_recording(tmp_path / "lqg.rrd", record)
    assert not any(p.startswith("/switching") for p in entity_paths(path))
    assert "boundary_layer_fraction" not in read_properties(path)["metrics"]
    tabs = [str(part.name) for part in layout_blueprint(read_layout(path)).root_container.contents[0].contents]
    assert tabs == ["tracking", "actuators", "flight data"]
    from rerun.chunk import RrdReader

    texts = [row[0] for chunk in RrdReader(str(path)).stream() if chunk.entity_path == "/events"
             for row in chunk.to_record_batch().column("TextLog:text").to_pylist()]
    assert texts == ["start"]


def test_viewer_is_bound_to_localhost_on_a_port_of_its_own(monkeypatch, tmp_path, capsys):
    """Bound to 127.0.0.1 and started on a free port: Rerun's default port would hand the recording to whatever
    already listens on 9876."""
    # the blueprint first: rerun 0.41 does not apply a .rbl given after the recordings
    assert viewer_command(["a.rrd"], blueprint="b.rbl", exe="rerun") == ["rerun", "--bind", BIND, "b.rbl", "a.rrd"]
    assert BIND == "127.0.0.1"
    started = []
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr("flightsmc.viewer.shutil.which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr("flightsmc.viewer.subprocess.Popen", lambda cmd, **kw: started.append(cmd))
    with socket.socket() as held:  # someone else on a port: the viewer's is another, free one
        held.bind(("127.0.0.1", 0))
        held.listen()
        assert spawn_viewer(tmp_path / "run.rrd")
        cmd = started[0]
        assert cmd[:3] == ["/usr/bin/rerun", "--bind", "127.0.0.1"] and cmd[3] == "--port"
        port = int(cmd[4])
        assert port != held.getsockname()[1]
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", port))  # it was free
    assert f"127.0.0.1:{port}" in capsys.readouterr().out


def _viewer_argv(cmd):
    """The viewer's own command line inside the wrapper that removes its temporary folder afterwards."""
    i = cmd.index("--bind") - 1
    return cmd[i:], Path(cmd[i - 1])


def test_view_opens_every_recording_with_one_blueprint(monkeypatch, tmp_path, written):
    path, _ = written
    for name in ("a.rrd", "b.rrd"):
        (tmp_path / name).write_bytes(path.read_bytes())
    started = []
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr("flightsmc.viewer.shutil.which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr("flightsmc.viewer.subprocess.Popen", lambda cmd, **kw: started.append(cmd))
    assert view_recordings(tmp_path)
    cmd, folder = _viewer_argv(started[0])
    assert cmd[1:3] == ["--bind", "127.0.0.1"] and cmd[3] == "--port" and int(cmd[4]) > 0
    assert cmd[5].endswith(".rbl") and len(cmd) == 8  # the blueprint first, then blueprint-free copies
    assert Path(cmd[5]).parent == folder and Path(cmd[5]).stat().st_size > 0
    assert [Path(c).name for c in cmd[6:8]] == ["a.rrd", "b.rrd"] and Path(cmd[6]).parent == folder / "recordings"
    shutil.rmtree(folder)


def test_view_removes_its_temporary_folder_when_the_viewer_exits(monkeypatch, tmp_path, written):
    """Run for real with a viewer that exits at once (``true``): its blueprint folder is gone afterwards."""
    path, _ = written
    (tmp_path / "a.rrd").write_bytes(path.read_bytes())
    started = []
    real_popen = subprocess.Popen
    monkeypatch.setenv("DISPLAY", ":0")
    true = shutil.which("true")
    monkeypatch.setattr("flightsmc.viewer.shutil.which", lambda name: true)
    monkeypatch.setattr("flightsmc.viewer.subprocess.Popen",
                        lambda cmd, **kw: started.append(real_popen(cmd, **kw)) or started[-1])
    assert view_recordings(tmp_path)
    assert started[0].wait(timeout=30) == 0
    _, folder = _viewer_argv(started[0].args)
    assert folder.name.startswith("flightsmc-view-") and not folder.exists()


def test_a_corrupt_recording_is_one_line(tmp_path, capsys, monkeypatch):
    (tmp_path / "run.rrd").write_bytes(b"not a recording at all")
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr("flightsmc.viewer.shutil.which", lambda name: f"/usr/bin/{name}")
    monkeypatch.setattr("flightsmc.viewer.subprocess.Popen", lambda cmd, **kw: pytest.fail("started a viewer"))
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "not a readable Rerun recording" in err, err


def test_view_without_a_display_prints_one_line_and_exits_0(monkeypatch, tmp_path, written, capsys):
    path, _ = written
    (tmp_path / "run.rrd").write_bytes(path.read_bytes())
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1
    assert "no display" in out and f"rerun --bind 127.0.0.1 {tmp_path}/*.rrd" in out


def test_view_of_a_folder_without_recordings_exits_2(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "no .rrd recordings" in err and err.count("\n") == 1


def test_the_rate_of_each_input_is_its_backward_difference_with_the_rate_limit_beside_it(written):
    path, record = written
    series = read_series(path)
    for name, u in record.inputs.items():
        t, rate = series[f"/inputs/{name}/rate"]
        np.testing.assert_allclose(t, record.t[1:], atol=1e-9)
        np.testing.assert_allclose(rate, np.diff(u) / np.diff(record.t), rtol=1e-12, atol=1e-12)
        limit = record.rate_limits[name]
        assert set(series[f"/inputs/{name}/rate_max"][1]) == {limit}
        assert set(series[f"/inputs/{name}/rate_min"][1]) == {-limit}
    flags = record.rate_limited["elevator"][1:]
    t, v = series["/inputs/elevator/rate_at_limit"]
    np.testing.assert_allclose(t, record.t[1:][flags], atol=1e-9)
    np.testing.assert_allclose(v, (np.diff(record.inputs["elevator"]) / np.diff(record.t))[flags], rtol=1e-12)
    assert series_names(path)["/inputs/elevator/rate"] == "elevator rate [1/s]"


def test_the_rms_rate_of_each_input_is_a_recorded_metric_and_in_the_run_text(written):
    path, record = written
    m = read_properties(path)["metrics"]
    for name, u in record.inputs.items():
        expected = math.sqrt(np.mean((np.diff(u) / np.diff(record.t)) ** 2))
        assert m[f"{name} rms rate [1/s]"] == pytest.approx(expected, rel=1e-12)
    from rerun.chunk import RrdReader

    text = next(row[0] for chunk in RrdReader(str(path)).stream() if chunk.entity_path == "/run"
                for row in chunk.to_record_batch().column("TextDocument:text").to_pylist())
    assert "rms rate elevator " in text and "throttle " in text


def test_the_pilots_command_is_recorded_beside_the_ideal_model_and_the_measured_output(written):
    path, record = written
    series = read_series(path)
    _, command = series["/outputs/theta/command"]
    np.testing.assert_allclose(command, record.commands["theta"] * DEG, rtol=1e-12)
    assert "/outputs/q/command" not in series  # not a tracked output
    assert series_names(path)["/outputs/theta/command"] == "theta command [deg]"
    assert read_layout(path).plots["outputs/theta"][2] == 3  # measured, ideal, command


def test_limit_markers_are_not_drawn_in_the_limit_lines_colour(written):
    from rerun.chunk import RrdReader

    colours = {}
    for chunk in RrdReader(str(written[0])).stream():
        batch = chunk.to_record_batch()
        for column in ("SeriesLines:colors", "SeriesPoints:colors"):
            if column in batch.schema.names:
                colours[chunk.entity_path] = batch.column(column).to_pylist()[0][0]
    assert colours["/inputs/elevator/position_limited"] != colours["/inputs/elevator/max"]
    assert colours["/inputs/elevator/rate_limited"] != colours["/inputs/elevator/max"]
    assert colours["/inputs/elevator/demand"] != colours["/inputs/elevator/applied"]


def test_switching_functions_are_named_after_their_inputs_and_norm_over_delta_has_a_line_at_1(written):
    path, record = written
    names = series_names(path)
    assert names["/switching/s1"] == "s1 (elevator) [-]" and names["/switching/s2"] == "s2 (throttle) [-]"
    series = read_series(path)
    np.testing.assert_allclose(series["/switching/norm_over_delta"][1],
                               np.linalg.norm(record.s, axis=1) / record.delta, rtol=1e-12)
    assert set(series["/switching/one"][1]) == {1.0}
    assert rec_mod.switching_labels(3, ("a", "b"), ("x", "y", "z")) == ["s1 (x)", "s2 (y)", "s3 (z)"]
    assert rec_mod.switching_labels(1, ("a", "b"), ("x", "y")) == ["s1"]


def test_the_acceptable_rms_is_a_band_on_the_error_plot_with_a_range_shared_by_the_runs(tmp_path):
    """A record that carries its requirement's acceptable RMS draws ±RMS lines (recorded units: theta 5 mrad is
    0.2865 deg) under the error, and the error plot's y range holds the band and the error; two runs of a folder
    merge to one range that holds both, so that flicking between them does not rescale the plot."""
    from dataclasses import replace

    record = replace(synthetic(), acceptable_rms={"theta": 0.005, "V": 1.2})
    path = write_recording(tmp_path / "band.rrd", record)
    series = read_series(path)
    for name, want in (("theta", 0.005 * DEG), ("V", 1.2)):
        _, hi = series[f"/outputs/{name}/acceptable_hi"]
        _, lo = series[f"/outputs/{name}/acceptable_lo"]
        np.testing.assert_allclose(hi, want, rtol=1e-12)
        np.testing.assert_allclose(lo, -want, rtol=1e-12)
    assert "/outputs/q/acceptable_hi" not in series  # no requirement named, no band
    lay = read_layout(path)
    lo, hi, n = lay.plots["errors/theta"]
    err = series["/outputs/theta/error"][1]
    assert n == 3 and lo <= min(-0.005 * DEG, err.min()) and hi >= max(0.005 * DEG, err.max())
    assert "errors/q" not in lay.plots
    wide = replace(record, ideal={k: 3.0 * v for k, v in record.ideal.items()})
    merged = merge_layouts([lay, layout_of(wide)])
    lo_w, hi_w, _ = layout_of(wide).plots["errors/theta"]
    assert merged.plots["errors/theta"][:2] == (min(lo, lo_w), max(hi, hi_w)) and hi_w > hi


def test_a_designs_acceptable_rms_is_what_its_requirements_state():
    """The band comes from the requirements the design was held to: the stated RMS where named, the default
    (a quarter of the output's unit scale) elsewhere; none for a design file without requirements."""
    from types import SimpleNamespace

    from flightsmc.requirements import Requirements, acceptable_rms_of

    triple = SimpleNamespace(outputs=("q", "V", "theta"), units={"q": "rad/s", "V": "ft/s", "theta": "rad"})
    stated = Requirements(acceptable_rms={"theta": 0.005, "V": 1.2}).to_dict()
    got = acceptable_rms_of(SimpleNamespace(triple=triple, info={"requirements_stated": stated}))
    assert got == {"theta": 0.005, "V": 1.2, "q": Requirements().acceptable(triple)["q"]}
    assert acceptable_rms_of(SimpleNamespace(triple=triple, info={})) == {}


def test_a_loop_page_is_recorded_as_a_picture_on_a_tab_of_its_own(tmp_path):
    from dataclasses import replace

    page = np.zeros((40, 60, 3), np.uint8)
    page[:, :30] = 255
    path = write_recording(tmp_path / "loop.rrd", replace(synthetic(), loop_page=page))
    assert "/loop/page" in entity_paths(path)
    lay = read_layout(path)
    assert lay.loop and merge_layouts([lay, layout_of(synthetic())]).loop
    assert not layout_of(synthetic()).loop
