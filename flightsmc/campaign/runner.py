"""The campaign runner (driver side): a Dask cluster flies the runs, this process writes the results.

Output directory: ``campaign.json`` (the resolved definition and its fingerprint), ``trims.json``,
``references.json`` and ``designs/`` (made once by :mod:`~flightsmc.campaign.preparation`, reused on
resume: the design's time-bounded polish need not repeat under load), ``results.jsonl`` (one JSON
object per run, appended and flushed as each run finishes; :mod:`~flightsmc.campaign.results`),
``rrd/`` (with ``record``), ``timing.jsonl``, and the summary and its pictures
(:mod:`~flightsmc.campaign.summary`).

A run that kills its worker is ``failed`` with ``KilledWorker`` once Dask has retried it
``allowed_failures`` times (1 on a LocalCluster, which also runs with ``worker-saturation = 1.0`` so
that a dying worker holds only the run that killed it; on an existing cluster the scheduler's own
settings apply).

Resume: rerunning into a directory with results skips every run with an ``ok`` row; failed rows
are retried by default (a killed worker may have been transient; ``--no-retry-failed`` keeps
them). The file is first rewritten (atomically) without the rows to be retried and without a
torn last line, so it always holds one row per run. A directory holding another campaign's
results (different fingerprint) is refused; ``runs`` is not part of the fingerprint, so a
campaign can be extended.

The output folder is locked while a campaign runs in it (``DIR/.lock``, an ``fcntl.flock`` the
kernel releases when the process ends, holding ``host:pid``): a second ``campaign run`` (or
``rerun``) into it is refused at once, naming the holder. The preparation (trims, designs,
references, the property checks) is made in memory and written only when all of it succeeded,
``campaign.json`` last: a campaign refused then leaves nothing behind. A corrupted file of the
folder is refused in one line that names it (delete it to have it remade).

Runs are submitted in a bounded window (4 per worker, at least 8: a new run as each finishes),
so neither memory nor the scheduler's queue grows with ``runs``; the results are streamed. A flight
failure is a row. An infrastructure fault (a cancelled future, a lost scheduler or connection, a
result lost with its worker) is never a row: the run is resubmitted (up to 3 times) while the
client is connected, otherwise left unwritten, and ``campaign run`` exits 3 ("did not finish":
rerun the same command to resume). Exit status: 0 all runs ok, 1 all runs flown and some failed,
2 bad input, 3 unfinished.
"""

from __future__ import annotations

import itertools
import logging
import os
import re
import sys
import time
import uuid
from collections.abc import Mapping
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ..errors import CampaignError
from ..safe_io import FolderLock, atomic_write, check_output_dir, confined, json_text
from .definition import MAX_RUNS, Campaign
from .preparation import prepare_campaign
from .results import RESULTS, iter_results, read_results, rewrite_results
from .summary import write_summary
from .worker import rrd_name, run_remote, task_for

__all__ = ["run_campaign", "CampaignResult", "check_scheduler_address", "INFRA_RETRIES", "EXIT_UNFINISHED"]

#: Times a run is resubmitted after an infrastructure fault (never written as a failed row).
INFRA_RETRIES = 3
#: Exit status of ``campaign run`` when the campaign did not finish (resume with the same command).
EXIT_UNFINISHED = 3


class _Progress:
    """A one-line progress bar on stderr (redrawn in place on a terminal, every 5 % otherwise)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.new, self.failed = total, done, 0, 0
        self.enabled, self.tty = enabled, sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.step = max(1, (total - done) // 20)

    def update(self, row: Mapping[str, Any]) -> None:
        self.done += 1
        self.new += 1
        self.failed += row.get("status") != "ok"
        if not self.enabled or not (self.tty or self.new % self.step == 0 or self.done == self.total):
            return
        el = time.perf_counter() - self.t0
        rate = self.new / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * self.done / max(1, self.total))
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{rate:.2f} runs/s, ETA {eta:.0f} s")
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.done == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


_ADDRESS = re.compile(r"((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


def check_scheduler_address(address: str) -> str:
    """``address`` if it reads as a Dask scheduler address, ``[tcp://]host:port``.

    Raises
    ------
    CampaignError
    """
    m = _ADDRESS.fullmatch(address or "")
    if m is None or not 0 < int(m.group(4)) < 65536:
        raise CampaignError(f"--scheduler {address!r}: expected a Dask scheduler address such as "
                            "tcp://127.0.0.1:8786")
    return address


def _connect(scheduler: str, timeout_s: float) -> Any:
    """A :class:`distributed.Client` of the scheduler at ``scheduler``, within ``timeout_s``."""
    from distributed import Client

    check_scheduler_address(scheduler)
    try:
        return Client(scheduler, timeout=timeout_s)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"--scheduler {scheduler}: no Dask scheduler answered within {timeout_s:g} s "
                            f"({type(exc).__name__}); start one (dask scheduler) or check the address") from None


def _start_cluster(workers: int, allowed_failures: int) -> tuple[Any, Any]:
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL)
        return Client(cluster), cluster


@contextmanager
def _quiet_client_logs() -> Any:
    """The Dask client logs a lost scheduler as tracebacks; the campaign reports it in one line."""
    names = ["distributed"] + [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def _unfinished_row(fut: Any) -> tuple[dict[str, Any] | None, Exception | None]:
    """(row, None) for a run's outcome, or (None, the infrastructure fault) when there is no row to write.

    A finished task is the run's row (:func:`execute_run` turns every error of the run into a row);
    ``KilledWorker`` means the run's worker died every time it ran (``allowed-failures`` + 1 times):
    that is the run's doing and a failed row. Anything else (a cancelled future, a lost scheduler or
    connection, a result lost with its worker) is the cluster's and is never written as a row.
    """
    from distributed import KilledWorker

    try:
        return fut.result(), None
    except KilledWorker as exc:
        return {"status": "failed",
                "error": f"KilledWorker: its worker process died every time it ran this run ({exc})"}, None
    except Exception as exc:  # noqa: BLE001 - the cluster's fault, not the run's
        return None, exc


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` did.

    ``finished`` is false when the campaign stopped on an infrastructure fault (``interruption``
    says which); the runs it could not fly have no row and a rerun of the same command flies them.
    """

    out: Path
    ran: int
    skipped: int
    wall_s: float
    run_phase_s: float
    workers: int
    total: int = 0
    failed: int = 0
    finished: bool = True
    interruption: str | None = None
    infra_retries: int = 0
    max_in_flight: int = 0

    @property
    def runs_per_s(self) -> float:
        """Runs finished per second from the first submission to the last completion."""
        return self.ran / self.run_phase_s if self.run_phase_s > 0 else float("nan")

    @property
    def rows(self) -> dict[int, dict[str, Any]]:
        """Every row of the results file (read on demand)."""
        return read_results(self.out / RESULTS)


def recordings_url(url: str, out: str | Path) -> str:
    """The URL the workers write the recordings under, checked by writing and removing a probe file there.

    A URL without a scheme is a folder, relative to ``out`` unless absolute (``file://`` + its absolute path; a
    folder under ``out`` is written as ``out`` is and not probed); ``memory://`` is refused (each worker's memory
    is its own: every recording would be lost).

    Raises
    ------
    CampaignError
        Naming the URL and what failed, before any run is flown.
    """
    import uuid

    import fsspec

    if not isinstance(url, str) or not url.strip():
        raise CampaignError(f"--rrd-url: expected a URL or a folder, got {url!r}")
    if "://" not in url:
        if not Path(url).is_absolute():  # a folder under out: written as out is (checked with it), nothing probed
            return (Path(out) / url).resolve().as_uri()
        url = Path(url).resolve().as_uri()
    if url.startswith("memory://"):
        raise CampaignError(f"--rrd-url {url}: the memory file system is each process's own, so every recording "
                            "would be lost; give a folder, file:// or an object store (s3://...)")
    probe = f"{url.rstrip('/')}/.flightsmc-probe-{uuid.uuid4().hex[:12]}"
    try:
        with fsspec.open(probe, "wb", auto_mkdir=True) as fh:
            fh.write(b"probe")
        fs, path = fsspec.core.url_to_fs(probe)
        fs.rm(path)
    except Exception as exc:  # noqa: BLE001 - any failure of the file system is the same refusal
        detail = str(exc).splitlines()[0] if str(exc) else "no detail"
        raise CampaignError(f"--rrd-url {url}: cannot write there ({type(exc).__name__}: {detail}); give a "
                            "writable folder or URL") from None
    return url


def run_campaign(campaign: Campaign, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                 runs: int | None = None, record: bool | None = None, retry_failed: bool = True,
                 progress: bool = True, allowed_failures: int = 1, quiet: bool = False,
                 rrd_url: str | None = None, window: int | None = None,
                 connect_timeout_s: float = 10.0) -> CampaignResult:
    """Run (or resume) a campaign into ``out`` on a Dask cluster; write the summary beside it.

    Parameters
    ----------
    campaign : Campaign
    out : path
        Output directory (created). It is locked while the campaign runs (a second run into it is
        refused at once, naming the holder).
    workers : int, optional
        Worker processes of the LocalCluster (default: the CPU count); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``), connected to before anything
        is written.
    runs : int, optional
        Run only the first ``runs`` runs (default: the campaign's ``runs``).
    record : bool, optional
        Per-run ``.rrd`` files (default: the campaign's ``record``): made by the workers and returned
        with the row, written by this process into ``out/rrd/`` (or by the workers to ``rrd_url``).
    retry_failed : bool
        Re-run rows marked failed by an earlier execution (default) or keep them.
    allowed_failures : int
        Worker deaths a run may cause before it is a ``KilledWorker`` row (LocalCluster only).
    window : int, optional
        Runs in flight at once (default 4 per worker, at least 8): tasks are submitted as others
        finish, so memory does not grow with the number of runs.

    Raises
    ------
    CampaignError
        If ``out`` is in use or holds another campaign's results, the campaign is inconsistent with
        the model, or the scheduler does not answer.
    """
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    out = Path(out)
    total = campaign.runs if runs is None else runs
    if isinstance(total, bool) or not isinstance(total, int) or not 1 <= total <= MAX_RUNS:
        raise CampaignError(f"--runs must be an integer in 1 .. {MAX_RUNS}, got {total!r}")
    if total > campaign.runs:  # extending a campaign (``runs`` is not part of its definition)
        campaign = replace(campaign, runs=total)
    rec = campaign.record if record is None else record
    if rrd_url is not None:
        rrd_url = recordings_url(rrd_url, out)
    client = _connect(scheduler, connect_timeout_s) if scheduler else None  # before any file is written
    created = not out.exists()
    try:
        out = check_output_dir(out, "campaign output folder")
        lock = FolderLock(out, f"campaign {campaign.name}", CampaignError,
                          command=f"campaign run {campaign.source}").acquire()
    except BaseException:
        if client is not None:
            client.close()
        raise
    try:
        try:
            context = prepare_campaign(campaign, out, say=say)
            path = out / RESULTS
            keep = rewrite_results(path, retry_failed)
        except BaseException:
            lock.release()
            if created and {p.name for p in out.iterdir()} <= {FolderLock.NAME}:
                (out / FolderLock.NAME).unlink(missing_ok=True)
                out.rmdir()  # a refused campaign leaves no folder behind
            raise
        result = _run_todo(campaign, context, out, path, keep, total, client=client, scheduler=scheduler,
                           workers=workers, rec=rec, rrd_url=rrd_url, window=window, progress=progress,
                           quiet=quiet, say=say, allowed_failures=allowed_failures, t_start=t_start)
        client = None  # closed by _run_todo
        if result.ran:
            with (out / "timing.jsonl").open("a") as fh:
                fh.write(json_text({"runs": result.ran, "workers": result.workers, "run_phase_s": result.run_phase_s,
                                    "wall_s": result.wall_s, "runs_per_s": result.runs_per_s,
                                    "controller": campaign.controller, "finished": result.finished,
                                    "scheduler": scheduler or "LocalCluster"}, indent=None))
        write_summary(out, iter_results(path), campaign=campaign)
        return result
    finally:
        if client is not None:
            client.close()
        lock.release()


def _run_todo(campaign: Campaign, context: Mapping[str, Any], out: Path, path: Path, keep: set[int], total: int, *,
              client: Any, scheduler: str | None, workers: int | None, rec: bool, rrd_url: str | None,
              window: int | None, progress: bool, quiet: bool, say: Any, allowed_failures: int,
              t_start: float) -> CampaignResult:
    """Fly the runs of ``range(total)`` not in ``keep`` through a bounded window of futures."""
    todo = (i for i in range(total) if i not in keep)
    n_todo = total - sum(1 for i in keep if i < total)
    skipped = total - n_todo
    n_workers = workers or os.cpu_count() or 1
    if skipped:
        say(f"[{campaign.name}] resuming in {out}: {skipped} of {total} runs already done")
    if not n_todo:
        if client is not None:
            client.close()
        return CampaignResult(out=out, ran=0, skipped=skipped, wall_s=time.perf_counter() - t_start,
                              run_phase_s=0.0, workers=n_workers, total=total)
    from distributed import as_completed

    cluster = None
    if client is None:
        client, cluster = _start_cluster(n_workers, allowed_failures)
    ran = failed = retries = 0
    interruption = None
    pending: dict[Any, tuple[int, int]] = {}
    peak = [0]
    t_submit = time.perf_counter()
    with _quiet_client_logs():
        try:
            if scheduler:
                n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            size = window or max(8, 4 * n_workers)
            say(f"[{campaign.name}] {n_todo} runs on {n_workers} worker(s) "
                f"({'scheduler ' + scheduler if scheduler else 'LocalCluster'}, {size} in flight) -> {path}")
            token = uuid.uuid4().hex[:8]
            bar = _Progress(total, skipped, progress and not quiet)
            queue = as_completed()

            def submit(i: int, attempt: int) -> None:
                fut = client.submit(run_remote, task_for(campaign, context, i, None, rec, rrd_url=rrd_url), pure=False,
                                    key=f"flightsmc-{campaign.name}-run{i:07d}-{token}-{attempt}")
                pending[fut] = (i, attempt)
                queue.add(fut)
                peak[0] = max(peak[0], len(pending))

            for i in itertools.islice(todo, size):
                submit(i, 0)
            t_submit = time.perf_counter()
            with path.open("a") as fh:
                for fut in queue:
                    i, attempt = pending.pop(fut)
                    outcome, fault = _unfinished_row(fut)
                    fut.release()
                    if fault is not None:
                        if client.status == "running" and attempt < INFRA_RETRIES:
                            retries += 1
                            submit(i, attempt + 1)
                            continue
                        text = " ".join(str(fault).split())[:200]
                        interruption = f"{type(fault).__name__}: {text}" if text else type(fault).__name__
                        break
                    row = outcome.get("row") if "row" in outcome else _killed_row(campaign, i, outcome)
                    if outcome.get("rrd") is not None:
                        target = confined(out, "rrd", rrd_name(i))
                        target.parent.mkdir(exist_ok=True)
                        atomic_write(target, outcome["rrd"], "recording")
                        row["rrd"] = str(target)
                    fh.write(json_text(row, indent=None))
                    fh.flush()
                    os.fsync(fh.fileno())
                    ran += 1
                    failed += row["status"] != "ok"
                    bar.update(row)
                    nxt = next(todo, None)
                    if nxt is not None:
                        submit(nxt, 0)
            run_phase = time.perf_counter() - t_submit
        finally:
            for fut in pending:
                fut.cancel()
            try:
                client.close(timeout=5)
            except Exception:  # noqa: BLE001 - a client whose scheduler is gone may not close cleanly
                pass
            if cluster is not None:
                cluster.close()
    if interruption is not None:
        say(f"[{campaign.name}] stopped: the cluster failed ({interruption}); {ran} runs written, "
            f"{n_todo - ran} left unwritten")
    return CampaignResult(out=out, ran=ran, skipped=skipped, wall_s=time.perf_counter() - t_start,
                          run_phase_s=run_phase, workers=n_workers, total=total, failed=failed,
                          finished=interruption is None, interruption=interruption, infra_retries=retries,
                          max_in_flight=peak[0])


def _killed_row(campaign: Campaign, run_id: int, outcome: Mapping[str, Any]) -> dict[str, Any]:
    row = dict(campaign.run_spec(run_id))
    row.pop("fault", None)
    row.update(outcome)
    return row

