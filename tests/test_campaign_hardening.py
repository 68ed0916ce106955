"""Issue 14: campaigns are locked, tell infrastructure faults from flight failures, submit in a bounded
window, stop runs at a time limit, fly the exported law, and bring recordings home without a shared
file system.

The cluster tests start a real ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1,
each worker in its own temporary working directory (and TMPDIR), and stop them at the end.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flightsmc import campaign as cp
from flightsmc.cli import main
from flightsmc.errors import CampaignError

pytestmark = pytest.mark.jsbsim

POINT = "mach=0.30,alt_ft=5000"
_BASE = """
[campaign]
name = "{name}"
aircraft = "f16"
channel = "longitudinal_att"
master_seed = 7
runs = {runs}
{campaign_extra}
[flight]
points = ["mach=0.30,alt_ft=5000", "mach=0.40,alt_ft=8000"]
duration_s = {duration}
controller_hz = 60.0
tracked = ["theta", "V"]
commands = [{{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 1.0, width_s = 1.0 }}]
{flight_extra}
[design]
method = "static"
options = {{ region = "re_max=-1,abs_max=10" }}
point = "mach=0.30,alt_ft=5000"

[uncertainty]
mass_delta_lbs = {{ uniform = [-800.0, 800.0] }}
cg_shift_in = {{ uniform = [-2.0, 2.0] }}
scale = {{ "metrics/Sw-sqft" = {{ uniform = [0.95, 1.05] }} }}
{extra}
"""


def _campaign_file(tmp_path: Path, *, name: str = "h", runs: int = 6, duration: float = 5.0, extra: str = "",
                   flight_extra: str = "", campaign_extra: str = "", file: str = "c.toml") -> Path:
    path = tmp_path / file
    path.write_text(_BASE.format(name=name, runs=runs, duration=duration, extra=extra, flight_extra=flight_extra,
                                 campaign_extra=campaign_extra))
    return path


def _cli(*args: str, cwd: Path | None = None, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.Popen([sys.executable, "-m", "flightsmc.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=cwd, **kw)


def _lines(path: Path) -> list[dict]:
    return [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()] if path.exists() else []


class _Cluster:
    """A ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, each worker in its own folder."""

    def __init__(self, root: Path, n_workers: int = 2) -> None:
        self.scheduler, self.workers = None, []
        try:
            self._start(root, n_workers)
        except BaseException:
            self.stop()  # never leave a process behind
            raise

    def _start(self, root: Path, n_workers: int) -> None:
        root.mkdir(parents=True)
        self.dirs = [root / f"worker{i}" for i in range(n_workers)]
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        info = root / "scheduler.json"
        self.scheduler = subprocess.Popen(["dask", "scheduler", "--host", "127.0.0.1", "--port", "0",
                                           "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info)],
                                          stdout=subprocess.DEVNULL, stderr=(root / "scheduler.log").open("w"),
                                          env=env, cwd=root)
        deadline = time.monotonic() + 60
        while not (info.exists() and info.read_text().strip()):
            assert self.scheduler.poll() is None, (root / "scheduler.log").read_text()
            assert time.monotonic() < deadline, (root / "scheduler.log").read_text()
            time.sleep(0.05)
        self.address = json.loads(info.read_text())["address"]
        assert self.address.startswith("tcp://127.0.0.1:")
        for d in self.dirs:
            (d / "tmp").mkdir(parents=True)
            self.workers.append(subprocess.Popen(
                ["dask", "worker", self.address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                 "--local-directory", str(d / "tmp")], cwd=d, stdout=subprocess.DEVNULL,
                stderr=(d / "worker.log").open("w"), env=dict(env, TMPDIR=str(d / "tmp"))))
        from distributed import Client

        with Client(self.address, timeout=30) as c:
            c.wait_for_workers(n_workers, timeout=120)

    def kill_scheduler(self) -> None:
        self.scheduler.send_signal(signal.SIGKILL)
        self.scheduler.wait(10)

    def stop(self) -> None:
        for p in [self.scheduler, *self.workers]:
            if p is None:
                continue
            if p.poll() is None:
                p.kill()
            p.wait(30)


@pytest.fixture()
def cluster(tmp_path):
    c = _Cluster(tmp_path / "cluster")
    yield c
    c.stop()


def _comparable(rows: dict[int, dict]) -> dict[int, tuple]:
    return {i: (r["status"], r["seed"], r.get("stable"), r.get("metrics")) for i, r in rows.items()}


def _assert_same_results(a: dict[int, dict], b: dict[int, dict]) -> None:
    ma, mb = _comparable(a), _comparable(b)
    assert sorted(ma) == sorted(mb)
    for i in ma:
        assert ma[i][:3] == mb[i][:3], i
        assert ma[i][3].keys() == mb[i][3].keys()
        for k, v in ma[i][3].items():
            assert abs(v - mb[i][3][k]) <= 1e-9 * max(1.0, abs(v)), (i, k)


# -- defect 2: one campaign per folder ---------------------------------------------------------

@pytest.mark.slow
def test_a_second_run_into_the_same_folder_is_refused_at_once(tmp_path, capsys):
    path = _campaign_file(tmp_path, runs=6)
    out = tmp_path / "out"
    first = _cli("campaign", "run", str(path), "-o", str(out), "--workers", "1", "--quiet")
    try:
        deadline = time.monotonic() + 120
        while not ((out / ".lock").exists() and (out / ".lock").read_text().strip()):
            assert first.poll() is None, first.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.02)
        holder = (out / ".lock").read_text().split()[0]
        assert holder == f"{socket.gethostname()}:{first.pid}"
        t0 = time.perf_counter()
        assert main(["campaign", "run", str(path), "-o", str(out), "--workers", "1", "--quiet"]) == 2
        refused_after = time.perf_counter() - t0
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"in use by {holder}" in err, err
        assert first.poll() is None  # refused while the first was still running, not after it
        stdout, stderr = first.communicate(timeout=600)
    finally:
        if first.poll() is None:
            first.kill()
    assert first.returncode == 0, stderr
    rows = _lines(out / cp.RESULTS)
    assert sorted(r["run_id"] for r in rows) == list(range(6))  # one row per run, no duplicates
    assert refused_after < 30  # "at once": before any preparation (a trim alone takes longer on this machine)


# -- defect 3: infrastructure faults are not flight failures -----------------------------------

@pytest.mark.slow
def test_killed_scheduler_leaves_no_failed_rows_and_a_resume_completes(tmp_path, cluster):
    path = _campaign_file(tmp_path, runs=40, duration=10.0)
    out, reference = tmp_path / "out", tmp_path / "reference"
    proc = _cli("campaign", "run", str(path), "-o", str(out), "--scheduler", cluster.address, "--quiet")
    try:
        deadline = time.monotonic() + 300
        while len(_lines(out / cp.RESULTS)) < 3:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.01)
        cluster.kill_scheduler()
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == cp.EXIT_UNFINISHED, stderr
    assert "did not finish" in stderr and "Traceback" not in stderr, stderr
    rows = cp.read_results(out / cp.RESULTS)
    assert 3 <= len(rows) < 40
    assert all(r["status"] == "ok" for r in rows.values())  # the unfinished runs are not "failed" rows
    # Resume (here on a LocalCluster) and compare with an uninterrupted execution.
    c = cp.load_campaign(path)
    res = cp.run_campaign(c, out, workers=2, quiet=True)
    assert res.finished and res.skipped == len(rows) and res.ran == 40 - len(rows)
    full = cp.run_campaign(c, reference, workers=2, quiet=True)
    assert full.finished and full.ran == 40
    _assert_same_results(cp.read_results(out / cp.RESULTS), cp.read_results(reference / cp.RESULTS))
    assert len(_lines(out / cp.RESULTS)) == 40


@pytest.mark.slow
def test_failed_rows_exit_1_and_stay_rows(tmp_path, capsys):
    """Flight failures are rows (exit 1, the campaign finished); the submission window is bounded."""
    n = 24
    path = _campaign_file(tmp_path, runs=n, extra=f"[faults]\nraise = {list(range(0, n, 2))}\n")
    c = cp.load_campaign(path)
    res = cp.run_campaign(c, tmp_path / "w", workers=2, window=4, quiet=True)
    assert res.finished and res.ran == n and res.failed == n // 2
    assert 1 <= res.max_in_flight <= 4  # never more tasks submitted than the window
    rows = cp.read_results(tmp_path / "w" / cp.RESULTS)
    assert {i for i, r in rows.items() if r["status"] == "failed"} == set(range(0, n, 2))
    more = cp.run_campaign(c, tmp_path / "w", workers=2, runs=n + 2, window=4, quiet=True, retry_failed=False)
    assert (more.skipped, more.ran, more.failed) == (n, 2, 0)  # extended past campaign.runs (not in its definition)
    assert main(["campaign", "run", str(path), "-o", str(tmp_path / "cli"), "--workers", "2", "--quiet"]) == 1
    capsys.readouterr()


def test_a_run_over_its_time_limit_is_a_row_saying_so(tmp_path):
    path = _campaign_file(tmp_path, campaign_extra="time_limit_s = 1.0", extra="[faults]\nhang = [0]\n")
    c = cp.load_campaign(path)
    context = {"designs": {"design": {p: {} for p in c.flight_points}}, "trims": {p: {} for p in c.flight_points}}
    t0 = time.perf_counter()
    row = cp.execute_run(cp.task_for(c, context, 0, None, record=False))
    assert row["status"] == "failed" and row["error"].startswith("RunTimeLimitError: the run took longer than "
                                                                 "campaign.time_limit_s = 1 s")
    assert row["wall_s"] >= 1.0 and time.perf_counter() - t0 < 60
    time.sleep(1.5)  # the timer of a finished run never fires into the caller later
    assert c.run_spec(0)["fault"] == "hang"


# -- defect 8: a refused campaign leaves nothing -----------------------------------------------

@pytest.mark.slow
def test_a_campaign_refused_in_preparation_leaves_nothing_and_the_fixed_file_runs(tmp_path, capsys):
    bad = _campaign_file(tmp_path, runs=2, extra='offset = { "aero/no-such-thing" = 1.0 }\n', file="bad.toml")
    out = tmp_path / "out"
    assert main(["campaign", "run", str(bad), "-o", str(out), "--workers", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "aero/no-such-thing" in err and err.count("\n") == 1
    assert not out.exists()
    good = _campaign_file(tmp_path, runs=2, file="good.toml")
    assert main(["campaign", "run", str(good), "-o", str(out), "--workers", "1", "--quiet"]) == 0
    assert len(_lines(out / cp.RESULTS)) == 2
    capsys.readouterr()
    # Corrupted files of the folder: one line each, saying how to remake them.
    for name, text in (("trims.json", "{ torn"), ("designs/design/mach0p3_alt_ft5000.json", "[" * 100 + "]" * 100)):
        target = out / name
        kept = target.read_text()
        target.write_text(text)
        assert main(["campaign", "run", str(good), "-o", str(out), "--runs", "3", "--workers", "1", "--quiet"]) == 2
        err = capsys.readouterr().err
        assert str(target) in err and "delete that file to have it remade" in err and err.count("\n") == 1, err
        target.write_text(kept)


# -- defect 10: recordings travel with the results ---------------------------------------------

@pytest.mark.slow
def test_recordings_come_home_from_workers_in_other_folders(tmp_path, cluster):
    from rerun.chunk import RrdReader

    path = _campaign_file(tmp_path, runs=10)
    out = tmp_path / "client" / "out"
    proc = _cli("campaign", "run", str(path), "-o", str(out), "--scheduler", cluster.address, "--record",
                "--quiet", cwd=tmp_path)
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    files = sorted((out / "rrd").glob("*.rrd"))
    assert [f.name for f in files] == [f"run-{i:05d}.rrd" for i in range(10)]
    rows = cp.read_results(out / cp.RESULTS)
    assert {r["rrd"] for r in rows.values()} == {str(f) for f in files}
    assert len({r["worker"] for r in rows.values()}) == 2  # both workers flew runs
    for d in cluster.dirs:  # nothing of the recordings stayed where the workers ran
        assert not list(d.rglob("*.rrd")), list(d.rglob("*.rrd"))
    paths = {chunk.entity_path for chunk in RrdReader(str(files[3])).stream()}
    assert {"/outputs/theta/measured", "/switching/norm"} <= paths


@pytest.mark.slow
def test_recordings_through_an_fsspec_url(tmp_path):
    path = _campaign_file(tmp_path, runs=2)
    c = cp.load_campaign(path)
    remote = tmp_path / "remote_store"
    res = cp.run_campaign(c, tmp_path / "out", workers=1, record=True, rrd_url=remote.as_uri(), quiet=True)
    assert res.finished and res.ran == 2
    rows = cp.read_results(tmp_path / "out" / cp.RESULTS)
    assert sorted(p.name for p in remote.glob("*.rrd")) == ["run-00000.rrd", "run-00001.rrd"]
    assert rows[1]["rrd"] == f"{remote.as_uri()}/run-00001.rrd" and not (tmp_path / "out" / "rrd").exists()


@pytest.mark.parametrize("url, message", [("memory://rec", "each process's own"),
                                          ("bogus://rec", "cannot write there"),
                                          ("file:///proc/flightsmc-cannot-write-here", "cannot write there")])
def test_an_rrd_url_that_cannot_hold_the_recordings_is_refused_before_any_run(tmp_path, url, message):
    """``memory://`` lost every recording with exit 0; an unknown scheme or an unwritable place flew the whole
    campaign and then marked every row failed. Now one error before anything is flown or written."""
    c = cp.load_campaign(_campaign_file(tmp_path, runs=2))
    with pytest.raises(CampaignError, match=message):
        cp.run_campaign(c, tmp_path / "out", workers=1, record=True, rrd_url=url, quiet=True)
    assert not (tmp_path / "out").exists()


def test_a_relative_rrd_url_is_a_folder_under_the_output(tmp_path):
    from flightsmc.campaign.runner import recordings_url

    assert recordings_url("rec", "/data/out") == "file:///data/out/rec"  # written with out, not probed
    elsewhere = tmp_path / "elsewhere"
    assert recordings_url(str(elsewhere), "/data/out") == elsewhere.as_uri()  # probed: written and removed
    assert elsewhere.is_dir() and not list(elsewhere.iterdir())


# -- the exported law in campaigns -------------------------------------------------------------

def test_campaign_flies_the_exported_law_with_the_python_runners_rows(tmp_path):
    """Rows of ``flight.controller = "jsbsim-xml"`` equal the Python runner's within 1e-6 of each signal's range."""
    py = cp.load_campaign(_campaign_file(tmp_path, runs=4, duration=10.0, file="py.toml"))
    xml = cp.load_campaign(_campaign_file(tmp_path, runs=4, duration=10.0, file="xml.toml",
                                          flight_extra='controller = "jsbsim-xml"'))
    assert xml.controller == "jsbsim-xml" and xml.fingerprint() != py.fingerprint()
    context = cp.prepare_campaign(py, tmp_path / "py")
    for i in range(4):
        run_py, applied_py = cp.fly_task(cp.task_for(py, context, i, None, record=False))
        run_x, applied_x = cp.fly_task(cp.task_for(xml, context, i, None, record=False))
        assert applied_x == applied_py and run_x.end_reason == run_py.end_reason == "completed"
        assert run_x.t.shape == run_py.t.shape
        for name, a, b in (("y", run_py.y, run_x.y), ("u", run_py.u, run_x.u), ("s", run_py.s, run_x.s)):
            span = np.ptp(a, axis=0)
            assert np.all(np.abs(a - b) <= 1e-6 * span + 1e-12), (i, name)
        row_py = cp.flat_metrics(run_py.metrics, py.tracking_scale)
        row_x = cp.flat_metrics(run_x.metrics, xml.tracking_scale)
        for k in row_py:
            if k.startswith(("tracking_rms.", "tracking_peak.")):
                span = np.ptp(run_py.y[:, run_py.outputs.index(k.split(".", 1)[1])])
                assert abs(row_py[k] - row_x[k]) <= 1e-6 * span, (i, k)
            if k.startswith(("control_rms.", "control_peak.")):
                span = np.ptp(run_py.u[:, run_py.inputs.index(k.split(".", 1)[1])])
                assert abs(row_py[k] - row_x[k]) <= 1e-6 * span, (i, k)


def test_exported_law_refuses_what_it_does_not_model(tmp_path):
    with pytest.raises(CampaignError, match="does not model sensor noise"):
        cp.load_campaign(_campaign_file(tmp_path, flight_extra='controller = "jsbsim-xml"',
                                        extra="sensor_noise = { q = 0.001 }\n"))
    with pytest.raises(CampaignError, match="flight.controller must be one of"):
        cp.load_campaign(_campaign_file(tmp_path, flight_extra='controller = "matlab"'))
