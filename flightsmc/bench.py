"""Benchmarks (``flightsmc bench``): measured here, reported as medians, never asserted in tests.

``flightsmc bench`` flies the f16 longitudinal scenario with its SMC and in-memory recording on
and reports its JSBSim step rate as a ratio to bare JSBSim flying the same flight (the run's
commands replayed open loop into the same model), paired run by run in the same process; the
``.rrd`` write is timed apart (``recording_write_s``) and folded in as ``with_recording_ratio``. Every ratio is
also measured on the process's CPU clock (``cpu_ratio``), which a shared machine disturbs less than the wall
clock; ``--compare-numpy`` flies the Python law through numpy too (``numpy_*``), without its straight-line
fast path, alternately in the same process. Each timed run starts after a full garbage collection with the
collector off, as ``timeit`` times.
``flightsmc bench --design`` times the static design of a 12-state, 4-input,
6-output triple with three stable invariant zeros (so that Kimura–Davison holds on its working
triple), and once each the main job's design as its scenario makes it (trimmed and linearised at the design
point and its two other flight points, then designed) and the default design of that triple
(``flightsmc design t.json``: the method the analysis recommends, every option at its default).
"""

from __future__ import annotations

import contextlib
import gc
import platform
import statistics
import time
from collections.abc import Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from .triple import DesignTriple

__all__ = ["benchmark_triple", "bench_design", "bench_closed_loop"]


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
        **_main_job_design_times(),
        "benchmark": "static design, n=12, m=4, p=6, r=3",
        "method": an.method,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "repeats": repeats,
        "K_W": design.robustness.get("K_W"),
        "machine": f"{platform.machine()} {platform.processor() or ''} python {platform.python_version()}".strip(),
    }


def _main_job_design_times() -> dict[str, Any]:
    """Wall times [s] of the main job's design as its scenario makes it (trims and linearisations included) and of
    the default design of its triple (module notes)."""
    from .catalogue import load_scenario
    from .methods import design
    from .scenario import design_scenario

    t0 = time.perf_counter()
    _, _, triple, _ = design_scenario(load_scenario("f16_longitudinal").SPEC)
    t1 = time.perf_counter()
    default = design(triple)
    t2 = time.perf_counter()
    return {"main_job_design_s": t1 - t0, "default_design_s": t2 - t1, "default_method": default.method}


def bench_closed_loop(*, duration_s: float = 30.0, repeats: int = 3, controller: str = "python",
                      compare_numpy: bool = False) -> dict[str, Any]:
    """Closed-loop JSBSim step rate of the f16 longitudinal scenario (SMC and recording on) against the
    bare JSBSim step rate of the same model at the same trim, measured alternately in one process.

    Each rate is measured twice: on the wall clock, and on the process's CPU clock
    (``time.process_time``), which leaves out the time the process waits for a core on a shared
    machine (``cpu_*`` fields; the paired ratio ``cpu_ratio``).

    ``compare_numpy`` (Python controller only) also flies, in the same process and alternately, the law
    through numpy as :meth:`~flightsmc.smc.laws.Controller.step` runs it, without the straight-line fast
    path of :meth:`~flightsmc.smc.laws.Controller.list_stepper` (``numpy_*`` fields).

    Returns
    -------
    dict
        ``closed_loop_steps_per_s``, ``bare_steps_per_s`` (medians) and their paired ``ratio``.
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

    if controller not in ("python", "jsbsim-xml"):
        raise SimulationError(f"--controller must be 'python' or 'jsbsim-xml', got {controller!r}")
    if compare_numpy and controller != "python":
        raise SimulationError("--compare-numpy compares the Python controller's law paths; use --controller python")
    path = Path(__file__).resolve().parents[1] / "scenarios" / "f16_longitudinal.py"
    spec_mod = importlib.util.spec_from_file_location("f16_longitudinal", path)
    if spec_mod is None or spec_mod.loader is None or not path.exists():
        raise SimulationError(f"the benchmark flies scenarios/f16_longitudinal.py, not found at {path}")
    module = importlib.util.module_from_spec(spec_mod)
    spec_mod.loader.exec_module(module)
    spec = module.SPEC
    tp = trim(spec.aircraft, spec.design_point)
    design = design_for(linearise(tp, spec.channel), method=spec.method, options=spec.options())
    cfg = FlightConfig(duration_s=duration_s, controller_hz=spec.controller_hz, commands=spec.commands,
                       tracked=spec.tracked, turbulence=spec.turbulence)
    if controller == "jsbsim-xml":
        return _bench_jsbsim_xml(spec, tp, design, cfg, repeats=repeats)
    steps = int(round(duration_s / tp.dt_s))
    turb = spec.turbulence.properties() if spec.turbulence else {}
    paths = {"": design} | ({"numpy_": _numpy_path_design(design)} if compare_numpy else {})
    found: dict[str, dict[str, list[float]]] = {key: {k: [] for k in ("closed", "bare", "paired", "cpu_closed",
                                                                      "cpu_bare", "cpu_paired")} for key in paths}
    writes = []
    with tempfile.TemporaryDirectory() as tmp:
        for d in paths.values():  # warm-up
            fly(d, tp, FlightConfig(duration_s=1.0, commands=spec.commands, tracked=spec.tracked))
        for _ in range(repeats):
            for key, d in paths.items():
                session = trimmed_session(tp)
                with _without_gc():
                    t0, c0 = time.perf_counter(), time.process_time()
                    run = fly(d, tp, cfg, session=session)
                    t1, c1 = time.perf_counter(), time.process_time()
                if not key:
                    write_recording(Path(tmp) / "bench.rrd", run.record("bench"))
                    writes.append(time.perf_counter() - t1)
                frames = int(round(1.0 / (run.metrics["controller_hz"] * tp.dt_s)))
                wall, cpu = _replay_rate(tp, turb, run, frames)
                r = found[key]
                r["closed"].append(steps / (t1 - t0))
                r["cpu_closed"].append(steps / (c1 - c0))
                r["bare"].append(wall)
                r["cpu_bare"].append(cpu)
                r["paired"].append(r["closed"][-1] / wall)
                r["cpu_paired"].append(r["cpu_closed"][-1] / cpu)
    w = statistics.median(writes)
    result: dict[str, Any] = {
        "benchmark": f"f16 longitudinal closed loop ({design.method} SMC in Python, every signal recorded) against "
                     f"the same flight replayed open loop, {duration_s:g} s x {repeats}",
        "controller": controller,
        "jsbsim_dt_s": tp.dt_s,
        "controller_hz": run.metrics["controller_hz"],
        "recording_write_s": w,
        "machine": f"{platform.machine()} python {platform.python_version()}",
    }
    for key, r in found.items():
        c, b = statistics.median(r["closed"]), statistics.median(r["bare"])
        result |= {f"{key}closed_loop_steps_per_s": c, f"{key}bare_steps_per_s": b,
                   f"{key}ratio": statistics.median(r["paired"]), f"{key}ratio_of_medians": c / b,
                   f"{key}ratios": r["paired"], f"{key}cpu_ratio": statistics.median(r["cpu_paired"]),
                   f"{key}cpu_ratios": r["cpu_paired"]}
        if not key:
            result["with_recording_ratio"] = steps / (steps / c + w) / b
    return result


class _NumpyPath:
    """A runtime law seen without its straight-line form, so that :class:`~flightsmc.smc.laws.Controller`
    steps it through numpy (the Python loop as it was before the fast path)."""

    _HIDDEN = ("stage", "clipped_stage", "has_stage", "list_law")

    def __init__(self, law: Any) -> None:
        self._law = law

    def __getattr__(self, name: str) -> Any:
        if name in self._HIDDEN:
            raise AttributeError(name)
        return getattr(self._law, name)


def _numpy_path_design(design: Any) -> Any:
    """``design`` whose ``law()`` is :class:`_NumpyPath` of its law."""
    import dataclasses

    base = type(design)

    class NumpyPathDesign(base):  # type: ignore[misc, valid-type]
        def law(self) -> Any:
            return _NumpyPath(base.law(self))

    return NumpyPathDesign(**{f.name: getattr(design, f.name) for f in dataclasses.fields(design)})


def _bench_jsbsim_xml(spec: Any, tp: Any, design: Any, cfg: Any, *, repeats: int,
                      sample_every: int = 4) -> dict[str, Any]:
    """The ``jsbsim-xml`` branch of :func:`bench_closed_loop`: the law exported as a JSBSim system.

    ``closed_loop_steps_per_s`` is the JSBSim frame rate of the flight loop with the system
    switched in and the runner sampling the record every ``sample_every`` controller periods (4:
    15 Hz at the scenario's 60 Hz; :func:`~flightsmc.flight.jsbsim_runner.fly_jsbsim_xml`); in
    between Python only writes the precomputed ideal-model target and feedforward (five property
    writes) and calls ``run()``. (The ideal model inside JSBSim, ``reference="xml"``, costs more
    XML components a frame than those writes cost Python.) Loading the model copy, assembling
    the run and writing the .rrd are timed apart (``assemble_s``, ``recording_write_s``) and also
    reported folded in (``with_recording_ratio``).

    ``bare_steps_per_s`` is bare JSBSim flying *the same flight*: the closed-loop run's recorded
    commands replayed open loop into an unmodified model, each held over its recorded interval
    (two property writes per sample, the same duration and nearly the same trajectory, no
    controller). A JSBSim frame of the manoeuvring F-16 costs up to twice a frame
    at steady trim on this model, so a bare run held at trim (``trim_bare_steps_per_s``,
    ``ratio_vs_trim_bare``) measures the manoeuvre as much as the controller. ``ratio`` is the
    median over the repeats of each run's closed-loop rate over its own replay's rate (paired:
    a shared, noisy machine disturbs it less than a ratio of medians, ``ratio_of_medians``).
    """
    import tempfile
    from pathlib import Path

    from .flight.jsbsim_export import system_xml
    from .flight.jsbsim_runner import channel_of, fly_jsbsim_xml, xml_session
    from .record import write_recording

    ac = load_aircraft_for(tp)
    cfg = replace(cfg, sample_every=sample_every)
    system = system_xml(design, ac, channel_of(design, ac), controller_hz=cfg.controller_hz, dt_s=tp.dt_s,
                        u0=[tp.inputs[n] for n in design.plant.inputs],
                        y0=[tp.outputs[n] for n in design.plant.outputs], ideal_model=None)
    closed, bare, trim_bare, assemble, writes, paired, cpu_paired = [], [], [], [], [], [], []
    turb = spec.turbulence.properties() if cfg.turbulence is not None else {}
    with tempfile.TemporaryDirectory() as tmp:
        fly_jsbsim_xml(design, tp, replace(cfg, duration_s=1.0), system=system)  # warm-up
        for _ in range(repeats):
            session = xml_session(tp, system)
            with _without_gc():
                t0 = time.perf_counter()
                run = fly_jsbsim_xml(design, tp, cfg, session=session, system=system)
                t1 = time.perf_counter()
            write_recording(Path(tmp) / "bench.rrd", run.record("bench"))
            t2 = time.perf_counter()
            frames = run.metrics["jsbsim_frames"]
            closed.append(frames / run.metrics["loop_wall_s"])
            assemble.append(t1 - t0 - run.metrics["loop_wall_s"])
            writes.append(t2 - t1)
            wall, cpu = _replay_rate(tp, turb, run, system.frames * sample_every)
            bare.append(wall)
            trim_bare.append(_bare_rate(tp, turb, frames))
            paired.append(closed[-1] / bare[-1])
            cpu_paired.append(frames / run.metrics["loop_cpu_s"] / cpu)
    c, b, tb = statistics.median(closed), statistics.median(bare), statistics.median(trim_bare)
    w, a = statistics.median(writes), statistics.median(assemble)
    with_rec = frames / (frames / c + a + w)
    return {
        "benchmark": f"f16 longitudinal closed loop ({design.method} SMC as a JSBSim system, record "
                     f"sampled every {sample_every} periods) against the same flight replayed open loop, "
                     f"{cfg.duration_s:g} s x {repeats}",
        "sample_every": sample_every,
        "controller": "jsbsim-xml",
        "jsbsim_dt_s": tp.dt_s,
        "controller_hz": 1.0 / system.period_s,
        "end_reason": run.end_reason,
        "closed_loop_steps_per_s": c,
        "bare_steps_per_s": b,
        "ratio": statistics.median(paired),
        "ratio_of_medians": c / b,
        "ratios": paired,
        "cpu_ratio": statistics.median(cpu_paired),
        "cpu_ratios": cpu_paired,
        "trim_bare_steps_per_s": tb,
        "ratio_vs_trim_bare": c / tb,
        "assemble_s": a,
        "recording_write_s": w,
        "with_recording_ratio": with_rec / b,
        "machine": f"{platform.machine()} python {platform.python_version()}",
    }


@contextlib.contextmanager
def _without_gc() -> Iterator[None]:
    """As ``timeit`` times: a full collection first, then the collector off while timing. A collection's pause
    depends on the whole heap of the process (the design, the modules loaded), not on what is timed, and
    falling into one run of a few changed its ratio by 2x."""
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _replay_rate(tp: Any, properties: dict[str, float], run: Any, frames: int) -> tuple[float, float]:
    """Frames per second (wall clock, process CPU clock) of bare JSBSim replaying ``run``'s recorded
    commands open loop, each held for ``frames`` frames (the frames between two recorded samples): the
    same flight."""
    from .flight.fdm import trimmed_session

    ac = tp.aircraft_entry()
    session = trimmed_session(tp, aircraft=ac)
    for prop, value in properties.items():
        session.fdm[prop] = value
    u0 = [tp.inputs[n] for n in run.inputs]
    setters = [session.node(p).set_double_value for n in run.inputs for p in ac.inputs[n].properties]
    owner = [i for i, n in enumerate(run.inputs) for _ in ac.inputs[n].properties]
    U = [[row[i] + u0[i] for i in owner] for row in run.u.tolist()]
    run_fdm = session.fdm.run
    with _without_gc():
        t0, c0 = time.perf_counter(), time.process_time()
        for row in U[:-1]:
            for set_value, value in zip(setters, row, strict=True):
                set_value(value)
            for _ in range(frames):
                run_fdm()
        for set_value, value in zip(setters, U[-1], strict=True):
            set_value(value)
        run_fdm()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = (len(U) - 1) * frames + 1
    return n / wall, n / cpu


def _bare_rate(tp: Any, properties: dict[str, float], frames: int) -> float:
    """Bare JSBSim frames per second of a fresh session at ``tp``."""
    from .flight.fdm import trimmed_session

    session = trimmed_session(tp)
    for prop, value in properties.items():
        session.fdm[prop] = value
    run_fdm = session.fdm.run
    with _without_gc():
        t0 = time.perf_counter()
        for _ in range(frames):
            run_fdm()
        wall = time.perf_counter() - t0
    return frames / wall


def load_aircraft_for(tp: Any) -> Any:
    """The catalogue aircraft of a trim point."""

    return tp.aircraft_entry()
