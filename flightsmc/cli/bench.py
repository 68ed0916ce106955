"""The ``flightsmc bench`` sub-command (the benchmarks are :mod:`flightsmc.bench`)."""

from __future__ import annotations

import argparse
import json

from ..bench import bench_closed_loop, bench_design
from ..defaults import MAX_DURATION_S
from ..safe_io import cli_number

__all__ = ["register"]


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.design:
        result = bench_design(repeats=args.repeats)
        text = (f"{result['benchmark']}: median {result['median_s']:.3f} s over {result['repeats']} runs "
                f"(min {result['min_s']:.3f}, max {result['max_s']:.3f}); K(W) of the sliding matrix "
                f"{result['K_W']:.4g}\nthe main job's design: {result['main_job_design_s']:.1f} s (its three points "
                f"trimmed and linearised, then designed); the default design of its triple "
                f"({result['default_method']}): {result['default_design_s']:.1f} s")
    else:
        result = bench_closed_loop(duration_s=args.duration, repeats=args.repeats, controller=args.controller,
                                   compare_numpy=args.compare_numpy)
        text = (f"{result['benchmark']}: closed loop {result['closed_loop_steps_per_s']:.0f} steps/s, bare JSBSim "
                f"{result['bare_steps_per_s']:.0f} steps/s, ratio {result['ratio']:.2f} (CPU time: "
                f"{result['cpu_ratio']:.2f})")
        if args.compare_numpy:
            text += (f"; the law through numpy instead of its straight-line form: ratio {result['numpy_ratio']:.2f} "
                     f"(CPU time: {result['numpy_cpu_ratio']:.2f})")
    print(text)
    if args.json:
        print(json.dumps(result))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``flightsmc`` parser."""
    p = sub.add_parser("bench", help="benchmarks: closed-loop step rate against bare JSBSim (default), design speed")
    p.add_argument("--design", action="store_true",
                   help="time designs instead: the static design of a 12x4x6 triple, the main job's design and the "
                        "default design of its triple")
    p.add_argument("--controller", default="python", choices=["python", "jsbsim-xml"],
                   help="where the control law runs (closed-loop benchmark)")
    p.add_argument("--compare-numpy", action="store_true",
                   help="also fly the Python law through numpy (no straight-line fast path), alternately in one "
                        "process")
    p.add_argument("--duration", type=cli_number(lo=1.0, hi=MAX_DURATION_S), default=30.0,
                   help="seconds flown per closed-loop repeat")
    p.add_argument("--repeats", type=cli_number(lo=1, hi=1000, integer_only=True), default=5,
                   help="repeats of each measurement (1-1000, default 5)")
    p.add_argument("--json", action="store_true", help="also print the result as one JSON line (last line)")
    p.set_defaults(func=_cmd_bench)
