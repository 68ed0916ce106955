"""The results file of a campaign, ``results.jsonl``: one JSON object per run, appended as each run finishes.

A row: ``run_id``, ``seed``, ``draw``, ``controller``, ``flight_point``, ``inputs`` (the drawn
values), ``status`` (``ok`` | ``failed``), ``error`` (failed rows), ``stable``, ``end_reason``,
``applied`` (the JSBSim properties the draw wrote), ``metrics`` (numbers only: ``tracking_error`` =
max over the tracked outputs of RMS error / tracking scale, ``tracking_peak_error``,
``tracking_rms.<out>``, ``tracking_peak.<out>``, ``saturation_fraction``, ``chattering_per_s``, ...),
and ``wall_s``/``worker``/``rrd`` (not metrics: they differ between executions). A run that diverges
is ``ok`` with ``stable: false``; a run that raises is ``failed`` with the exception.

The file is read as a stream (:func:`iter_results`): a torn last line (an interrupted write) is
skipped, any other line that is not a row is an error naming the file and the line.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import CampaignError
from ..safe_io import StagedOutputs, json_text, parse_json
from .definition import MAX_RUNS

__all__ = ["RESULTS", "iter_results", "read_results", "rewrite_results"]

RESULTS = "results.jsonl"


_ROW_STATUS = ("ok", "failed")


def _check_row(row: Any) -> str | None:
    """Why ``row`` is not a result row (``None`` if it is one)."""
    if not isinstance(row, dict):
        return f"expected an object, got {type(row).__name__}"
    rid = row.get("run_id")
    if isinstance(rid, bool) or not isinstance(rid, int) or not 0 <= rid < MAX_RUNS:
        return f"run_id must be an integer in 0 .. {MAX_RUNS - 1}, got {rid!r}"
    if row.get("status") not in _ROW_STATUS:
        return f"status must be one of {list(_ROW_STATUS)}, got {row.get('status')!r}"
    for key in ("controller", "flight_point"):
        if not isinstance(row.get(key), str):
            return f"{key} must be text, got {row.get(key)!r}"
    metrics = row.get("metrics", {})
    if not isinstance(metrics, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in metrics.values()):
        return "metrics must be an object of finite numbers"
    return None


def iter_results(path: str | Path) -> Iterable[dict[str, Any]]:
    """The rows of a ``results.jsonl``, streamed one line at a time (memory does not grow with the
    file). A torn last line (an interrupted write) is skipped; any other line that is not a row is
    an error.

    Raises
    ------
    CampaignError
        Naming the file, the line and what is wrong with it.
    """
    path = Path(path)
    if not path.exists():
        return
    try:
        fh = path.open("rb")
    except OSError as exc:
        raise CampaignError(f"{path}: cannot read the results ({exc.strerror})") from None
    with fh:
        pending: tuple[int, bytes] | None = None
        for number, raw in enumerate(fh, start=1):
            if pending is not None:  # the line before was not the last one: it must be a row
                yield _parse_row(path, *pending, last=False)
            pending = (number, raw) if raw.strip() else None
        if pending is not None:
            row = _parse_row(path, *pending, last=not pending[1].endswith(b"\n"))
            if row is not None:
                yield row


def _parse_row(path: Path, number: int, raw: bytes, *, last: bool) -> dict[str, Any] | None:
    try:
        if len(raw) > 2**24:
            raise CampaignError("line longer than 16 MiB")
        row = parse_json(raw.decode("utf-8"), f"{path}: line {number}", CampaignError)
        why = _check_row(row)
    except (CampaignError, UnicodeDecodeError) as exc:
        if last:
            return None  # a line torn by an interruption: that run is simply not finished
        raise CampaignError(f"{path}: line {number} is not a result row ({exc}); not a flightsmc results file, "
                            "or edited by hand") from None
    if why is not None:
        if last:
            return None
        raise CampaignError(f"{path}: line {number} is not a result row: {why}")
    return row


def read_results(path: str | Path) -> dict[int, dict[str, Any]]:
    """Rows of a ``results.jsonl`` by run_id (the last row of a run wins; a torn last line is
    skipped; any other line that is not a row is a :class:`~flightsmc.errors.CampaignError`)."""
    return {row["run_id"]: row for row in iter_results(path)}


def rewrite_results(path: Path, retry_failed: bool) -> set[int]:
    """Keep one row per finished run (the last), drop failed rows when they are to be retried and a
    torn last line; streamed to a temporary file and renamed. Returns the run ids kept."""
    last: dict[int, tuple[int, bool]] = {}  # run_id -> (index of its last row, that row is ok)
    count = 0
    for count, row in enumerate(iter_results(path), start=1):
        last[row["run_id"]] = (count - 1, row["status"] == "ok")
    keep = {i for i, (_, ok) in last.items() if ok or not retry_failed}
    end = path.read_bytes()[-1:] if path.exists() else b""
    if len(keep) == count and end in (b"", b"\n"):
        return keep
    with StagedOutputs() as staged:
        tmp = staged.path(path)
        with tmp.open("w") as fh:
            for k, row in enumerate(iter_results(path)):
                if row["run_id"] in keep and last[row["run_id"]][0] == k:
                    fh.write(json_text(row, indent=None))
    return keep
