"""The ``flightsmc campaign run|summary|rerun`` sub-commands (:mod:`flightsmc.campaign`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..campaign import (
    EXIT_UNFINISHED,
    MAX_RUNS,
    RESULTS,
    execute_run,
    iter_results,
    load_campaign,
    prepare_campaign,
    read_results,
    run_campaign,
    task_for,
    write_summary,
)
from ..errors import CampaignError
from ..safe_io import FolderLock, cli_number, json_text

__all__ = ["register"]

DESCRIPTION = "Campaigns: flight-envelope sweeps, gain scheduling and Monte Carlo robustness on Dask."


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``flightsmc campaign run|summary|rerun``."""
    p = sub.add_parser("campaign", help="envelope sweeps and Monte Carlo campaigns on Dask",
                       description="Run campaigns (TOML) of closed-loop JSBSim flights on a Dask cluster.")
    cs = p.add_subparsers(dest="campaign_command", metavar="ACTION", required=True)
    r = cs.add_parser("run", help="run or resume a campaign", description=DESCRIPTION,
                      epilog="Exit status: 0 every run flown and ok; 1 every run flown, some failed (rows); 2 bad "
                             f"input; {EXIT_UNFINISHED} the campaign did not finish (the cluster failed): rerun the "
                             "same command to resume.")
    r.add_argument("file", type=Path, help="campaign TOML file")
    r.add_argument("-o", "--out", type=Path, default=None, help="output directory (default out/<campaign name>)")
    r.add_argument("--workers", type=cli_number(lo=1, hi=1024, integer_only=True), default=None,
                   help="LocalCluster worker processes (default: CPU count)")
    r.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler, tcp://host:port")
    r.add_argument("--connect-timeout", type=cli_number(lo=0.1, hi=600), default=10.0, metavar="S",
                   help="seconds to wait for the scheduler to answer (default 10)")
    r.add_argument("--runs", type=cli_number(lo=1, hi=MAX_RUNS, integer_only=True), default=None, metavar="K",
                   help="run only the first K runs")
    r.add_argument("--record", action="store_true", default=None,
                   help="one .rrd per run, made by the workers and written into OUT/rrd/ by this process")
    r.add_argument("--rrd-url", default=None, metavar="URL",
                   help="with --record: the workers write the .rrd files under this fsspec URL instead "
                        "(e.g. s3://bucket/campaign); nothing travels back")
    r.add_argument("--no-retry-failed", action="store_true", help="on resume, keep failed rows instead of retrying")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.set_defaults(func=_cmd_run)
    s = cs.add_parser("summary", help="(re)write and print the summary of a results directory")
    s.add_argument("out", type=Path, help="campaign output directory")
    s.set_defaults(func=_cmd_summary)
    e = cs.add_parser("rerun", help="re-fly one run of a campaign alone (no Dask), e.g. with a recording")
    e.add_argument("file", type=Path)
    e.add_argument("run_id", type=cli_number(lo=0, hi=MAX_RUNS - 1, integer_only=True))
    e.add_argument("-o", "--out", type=Path, required=True,
                   help="the campaign's output directory (its trims and designs are reused; rrd/ goes there)")
    e.add_argument("--record", action="store_true", help="write OUT/rrd/run-<id>.rrd")
    e.set_defaults(func=_cmd_rerun)


def _cmd_run(args: argparse.Namespace) -> int:
    campaign = load_campaign(args.file)
    if args.rrd_url is not None and not (args.record or campaign.record):
        raise CampaignError("--rrd-url needs --record (or campaign.record = true)")
    out = args.out or Path("out") / campaign.name
    res = run_campaign(campaign, out, workers=args.workers, scheduler=args.scheduler, runs=args.runs,
                       record=args.record, retry_failed=not args.no_retry_failed, quiet=args.quiet,
                       rrd_url=args.rrd_url, connect_timeout_s=args.connect_timeout)
    print((out / "summary.txt").read_text(), end="")
    print(f"{res.ran} runs flown ({res.skipped} already done), {res.failed} failed; "
          + (f"{res.runs_per_s:.3f} runs/s on {res.workers} worker(s); " if res.ran else "")
          + f"results: {out / RESULTS}")
    if not res.finished:
        left = res.total - res.skipped - res.ran
        print(f"flightsmc campaign run: the campaign did not finish: {left} of {res.total} runs left unwritten "
              f"({res.interruption}); run the same command again to resume", file=sys.stderr)
        return EXIT_UNFINISHED
    return 0 if all(r["status"] == "ok" for r in iter_results(out / RESULTS) if r["run_id"] < res.total) else 1


def _cmd_summary(args: argparse.Namespace) -> int:
    path = args.out / RESULTS
    if not path.exists():
        raise CampaignError(f"{path}: no results file; run `flightsmc campaign run FILE -o {args.out}` first")
    rows = read_results(path)
    if not rows:
        raise CampaignError(f"{path}: holds no result rows; run `flightsmc campaign run FILE -o {args.out}`")
    write_summary(args.out, rows)
    print((args.out / "summary.txt").read_text(), end="")
    return 0


def _cmd_rerun(args: argparse.Namespace) -> int:
    campaign = load_campaign(args.file)
    campaign.run_spec(args.run_id)  # refuses a run the campaign does not have, before anything is written
    if not (args.out / "campaign.json").is_file():
        raise CampaignError(f"{args.out}: no campaign.json; give the output folder of a campaign run "
                            f"(flightsmc campaign run {args.file} -o DIR)")
    with FolderLock(args.out, f"campaign {campaign.name}", CampaignError, command=f"campaign rerun {args.file}"):
        context = prepare_campaign(campaign, args.out)
        row = execute_run(task_for(campaign, context, args.run_id, args.out, args.record))
    print(json_text(row), end="")
    return 0 if row["status"] == "ok" else 1
