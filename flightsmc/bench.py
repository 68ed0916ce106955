"""Benchmarks (``flightsmc bench``): measured here, reported as medians, never asserted in tests.

``flightsmc bench --design`` times the static design of a 12-state, 4-input, 6-output triple with
three stable invariant zeros (so that Kimura–Davison holds on its working triple).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from typing import Any

import numpy as np

from .triple import DesignTriple

__all__ = ["benchmark_triple", "bench_design", "register"]


def benchmark_triple(n: int = 12, m: int = 4, p: int = 6, r: int = 3, *, seed: int = 0) -> DesignTriple:
    """A random triple in the structure of eq. 4.6–4.9 with ``r`` stable invariant zeros, rotated
    by a random orthogonal similarity so that no structure is visible in its coordinates."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    # Unobservable block of (A11^b, A211^b): zero rows below A11o in the first r columns.
    A[r: n - m, :r] = 0.0
    A[:r, :r] = np.diag(-rng.uniform(0.5, 3.0, r))
    B = np.vstack([np.zeros((n - m, m)), rng.normal(size=(m, m)) + 3.0 * np.eye(m)])
    C = np.hstack([np.zeros((p, n - p)), np.linalg.qr(rng.normal(size=(p, p)))[0]])
    T = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return DesignTriple(A=T @ A @ T.T, B=T @ B, C=C @ T.T)


def bench_design(*, repeats: int = 7, seed: int = 0) -> dict[str, Any]:
    """Median wall time of :func:`~flightsmc.smc.static.design_static` on :func:`benchmark_triple`."""
    from .analysis import analyze
    from .smc.static import design_static

    triple = benchmark_triple(seed=seed)
    an = analyze(triple)
    times = []
    design = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        design = design_static(triple)
        times.append(time.perf_counter() - t0)
    assert design is not None
    return {
        "benchmark": "static design, n=12, m=4, p=6, r=3",
        "method": an.method,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
        "K_W": design.robustness.get("K_W"),
        "machine": f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()}".strip(),
    }


def _cmd_bench(args: argparse.Namespace) -> int:
    result = bench_design(repeats=args.repeats)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{result['benchmark']}: median {result['median_s']:.3f} s over {result['repeats']} runs "
              f"(min {result['min_s']:.3f}, max {result['max_s']:.3f}); K(W) of the sliding matrix "
              f"{result['K_W']:.4g}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``flightsmc`` parser."""
    p = sub.add_parser("bench", help="benchmarks (design speed)")
    p.add_argument("--design", action="store_true", help="time the static design of a 12x4x6 triple (default)")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=_cmd_bench)
