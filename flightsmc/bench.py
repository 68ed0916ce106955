"""Benchmarks (``flightsmc bench``): measured here, reported as medians, never asserted in tests.

``flightsmc bench`` flies the f16 longitudinal scenario with its SMC and recording on and reports its
JSBSim step rate as a ratio to the bare JSBSim step rate of the same model, measured alternately in
the same process. ``flightsmc bench --design`` times the static design of a 12-state, 4-input,
6-output triple with three stable invariant zeros (so that Kimura–Davison holds on its working
triple).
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

__all__ = ["benchmark_triple", "bench_design", "bench_closed_loop", "register"]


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


def bench_closed_loop(*, duration_s: float = 30.0, repeats: int = 3, controller: str = "python") -> dict[str, Any]:
    """Closed-loop JSBSim step rate of the f16 longitudinal scenario (SMC and recording on) against the
    bare JSBSim step rate of the same model at the same trim, measured alternately in one process.

    Returns
    -------
    dict
        ``closed_loop_steps_per_s``, ``bare_steps_per_s`` (medians) and their ``ratio``.
    """
    import importlib.util
    import tempfile
    from pathlib import Path

    from .errors import SimulationError
    from .flight.closed_loop import FlightConfig, fly
    from .flight.fdm import trimmed_session
    from .flight.linearise import linearise
    from .flight.trim import trim
    from .record import write_recording
    from .scenario import design_for

    if controller != "python":
        raise SimulationError(f"--controller {controller!r} is not available in this version (only 'python')")
    path = Path(__file__).resolve().parents[1] / "scenarios" / "f16_longitudinal.py"
    spec_mod = importlib.util.spec_from_file_location("f16_longitudinal", path)
    if spec_mod is None or spec_mod.loader is None or not path.exists():
        raise SimulationError(f"the benchmark flies scenarios/f16_longitudinal.py, not found at {path}")
    module = importlib.util.module_from_spec(spec_mod)
    spec_mod.loader.exec_module(module)
    spec = module.SPEC
    tp = trim(spec.aircraft, spec.design_point)
    design = design_for(linearise(tp, spec.channel), method=spec.method, options=spec.design_options)
    cfg = FlightConfig(duration_s=duration_s, controller_hz=spec.controller_hz, commands=spec.commands,
                       tracked=spec.tracked, turbulence=spec.turbulence)
    steps = int(round(duration_s / tp.dt_s))
    closed, bare = [], []
    with tempfile.TemporaryDirectory() as tmp:
        fly(design, tp, FlightConfig(duration_s=1.0, commands=spec.commands, tracked=spec.tracked))  # warm-up
        for _ in range(repeats):
            session = trimmed_session(tp)
            t0 = time.perf_counter()
            run = fly(design, tp, cfg, session=session)
            write_recording(Path(tmp) / "bench.rrd", run.record("bench"))
            closed.append(steps / (time.perf_counter() - t0))
            session = trimmed_session(tp)
            for prop, value in (spec.turbulence.properties() if spec.turbulence else {}).items():
                session.fdm[prop] = value
            run_fdm = session.fdm.run
            t0 = time.perf_counter()
            for _ in range(steps):
                run_fdm()
            bare.append(steps / (time.perf_counter() - t0))
    c, b = statistics.median(closed), statistics.median(bare)
    return {
        "benchmark": f"f16 longitudinal closed loop ({design.method} SMC, recording on), {duration_s:g} s x {repeats}",
        "controller": controller,
        "jsbsim_dt_s": tp.dt_s,
        "controller_hz": run.metrics["controller_hz"],
        "closed_loop_steps_per_s": c,
        "bare_steps_per_s": b,
        "ratio": c / b,
        "machine": f"{platform.machine()} python {platform.python_version()}",
    }


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.design:
        result = bench_design(repeats=args.repeats)
        text = (f"{result['benchmark']}: median {result['median_s']:.3f} s over {result['repeats']} runs "
                f"(min {result['min_s']:.3f}, max {result['max_s']:.3f}); K(W) of the sliding matrix "
                f"{result['K_W']:.4g}")
    else:
        result = bench_closed_loop(duration_s=args.duration, repeats=args.repeats, controller=args.controller)
        text = (f"{result['benchmark']}: closed loop {result['closed_loop_steps_per_s']:.0f} steps/s, bare JSBSim "
                f"{result['bare_steps_per_s']:.0f} steps/s, ratio {result['ratio']:.2f}")
    print(text)
    if args.json:
        print(json.dumps(result))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``flightsmc`` parser."""
    p = sub.add_parser("bench", help="benchmarks: closed-loop step rate against bare JSBSim (default), design speed")
    p.add_argument("--design", action="store_true", help="time the static design of a 12x4x6 triple instead")
    p.add_argument("--controller", default="python", choices=["python", "jsbsim-xml"],
                   help="where the control law runs (closed-loop benchmark)")
    p.add_argument("--duration", type=float, default=30.0, help="seconds flown per closed-loop repeat")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--json", action="store_true", help="also print the result as one JSON line (last line)")
    p.set_defaults(func=_cmd_bench)
