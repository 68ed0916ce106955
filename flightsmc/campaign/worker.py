"""One run, on a worker: the uncertainty applied to JSBSim, the flight, its row.

:func:`task_for` makes the self-contained payload of a run (plain data); :func:`run_remote` is the
Dask task that flies it (:func:`execute_run`, which turns every error of the run into a failed row)
and brings its recording home as bytes.

Mass and CG. ``mass_delta_lbs`` is taken from or added to the fuel on board (``propulsion/tank[i]/
contents-lbs``, shared in proportion to the contents, bounded by the tanks' capacity), then the
model's first point mass (``inertia/pointmass-location-X-inches``; the f16's 230 lbs pilot) is
moved so that the CG ends ``cg_shift_in`` from where it was (moving 230 lbs by ~270 in for a 3 in
shift also raises I_yy by ~6 %: part of the uncertainty); :func:`~flightsmc.flight.mass.apply_mass_change`.
Aero scaling uses writable JSBSim properties: ``metrics/Sw-sqft`` scales every aerodynamic force and
moment (q̄ S C), ``metrics/aero-rp-x-in`` moves the aerodynamic reference point (static margin,
i.e. C_mα). Property writes happen after the trim is placed, so an uncertain aircraft starts off
trim and the controller has to absorb it. Actuator lags, sensor noise and bias are
:class:`~flightsmc.flight.closed_loop.FlightConfig` settings of the flight.

Recordings travel with the results: a worker makes a run's ``.rrd`` in a temporary folder of its
own and returns its bytes with the row; the client writes them as ``DIR/rrd/run-<id>.rrd``. With
``--rrd-url URL`` the workers write them through fsspec under that URL instead (``s3://...``,
``file://...``). A remote cluster needs no shared file system.

The test-only fault injection (:mod:`~flightsmc.campaign.faults`) is one call before the flight.
"""

from __future__ import annotations

import math
import os
import socket
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import CampaignError
from .definition import TIME_LIMIT_S, Campaign
from .faults import bad_properties, inject
from .preparation import load_reference

__all__ = ["task_for", "rrd_name", "RunTimeLimitError", "flat_metrics", "execute_run", "run_remote", "fly_task"]


def task_for(campaign: Campaign, context: Mapping[str, Any], run_id: int, out: Path | None,
          record: bool, *, rrd_url: str | None = None) -> dict[str, Any]:
    """The self-contained payload of one run (plain data: picklable, no live objects).

    ``rrd`` is where :func:`execute_run` writes the recording (a local path, for runs flown in this
    process); ``record`` asks :func:`run_remote` for the recording's bytes instead (or, with
    ``rrd_url``, to write it there through fsspec), so that recordings travel with the results.
    """
    from dataclasses import asdict

    spec = campaign.run_spec(run_id)
    return {
        "campaign": campaign.name, "spec": spec,
        "design": context["designs"][spec["controller"]][spec["flight_point"]],
        "trim": context["trims"][spec["flight_point"]], "aircraft": campaign.aircraft,
        "channel": campaign.channel, "controller": campaign.controller, "time_limit_s": campaign.time_limit_s,
        "reference": context.get("references", {}).get(spec["flight_point"]),
        "flight": {"duration_s": campaign.duration_s, "controller_hz": campaign.controller_hz,
                   "commands": [asdict(c) for c in campaign.commands],
                   "tracked": None if campaign.tracked is None else list(campaign.tracked),
                   "turbulence": None if campaign.turbulence is None else asdict(campaign.turbulence),
                   "properties": dict(campaign.properties), "free_axes": campaign.free_axes},
        "tracking_scale": dict(campaign.tracking_scale),
        "rrd": str(out / "rrd" / rrd_name(run_id)) if record and out is not None else None,
        "record": bool(record), "rrd_url": rrd_url,
    }


def rrd_name(run_id: int) -> str:
    return f"run-{run_id:05d}.rrd"


class RunTimeLimitError(CampaignError):
    """A run took longer than its campaign's ``time_limit_s`` (raised inside the run's thread)."""


class _TimeLimit:
    """Raise :class:`RunTimeLimitError` in the calling thread after ``seconds``.

    The exception is delivered asynchronously (``PyThreadState_SetAsyncExc``) at the thread's next
    Python instruction: the flight loops step JSBSim from Python, so a run is stopped within one
    frame; a single C call that never returns is not interrupted (the cluster's own timeouts apply).
    """

    def __init__(self, seconds: float) -> None:
        import threading

        self.seconds, self.thread = seconds, threading.get_ident()
        self.lock, self.fired, self.done = threading.Lock(), False, False
        self.timer = threading.Timer(seconds, self._fire)
        self.timer.daemon = True

    def _fire(self) -> None:
        import ctypes

        with self.lock:
            if not self.done:
                self.fired = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread),
                                                           ctypes.py_object(RunTimeLimitError))

    def __enter__(self) -> _TimeLimit:
        self.timer.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        import ctypes

        self.timer.cancel()
        with self.lock:
            self.done = True
            if self.fired:  # fired but maybe not yet delivered: withdraw it
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self.thread), None)


def _finite(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def flat_metrics(metrics: Mapping[str, Any], tracking_scale: Mapping[str, float]) -> dict[str, float]:
    """The numeric metrics of a :class:`~flightsmc.flight.closed_loop.FlightRun` as a flat mapping."""
    out: dict[str, float | None] = {}
    tracked = list(metrics.get("tracked", [])) or list(metrics["tracking"])
    errs, peaks = [], []
    for name, v in metrics["tracking"].items():
        out[f"tracking_rms.{name}"] = v["rms"]
        out[f"tracking_peak.{name}"] = v["peak"]
        if name in tracked and v["rms"] is not None:
            sc = float(tracking_scale.get(name, 1.0))
            errs.append(v["rms"] / sc)
            peaks.append(v["peak"] / sc)
    out["tracking_error"] = max(errs) if errs else None
    out["tracking_peak_error"] = max(peaks) if peaks else None
    for name, v in metrics["control"].items():
        out[f"control_rms.{name}"] = v["rms"]
        out[f"control_peak.{name}"] = v["peak"]
        out[f"chattering_per_s.{name}"] = v["chattering_per_s"]
    for name, v in (metrics.get("inputs") or {}).items():  # the limits split: position and rate, per input
        out[f"position_limited.{name}"] = v.get("position_limited_fraction")
        out[f"rate_limited.{name}"] = v.get("rate_limited_fraction")
    for key in ("saturation_fraction", "chattering_per_s", "boundary_layer_fraction", "s_rms", "duration_s",
                "reach_time_s", "settling_time_s"):
        out[key] = metrics.get(key)
    return {k: f for k, v in out.items() if v is not None and (f := _finite(v)) is not None}


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """Fly one run from its payload (:func:`task_for`); returns its row. Never raises for a run's own
    errors (they become ``status: failed``), including a run longer than ``time_limit_s``; a
    test-only ``exit`` fault kills the process."""
    spec = task["spec"]
    row: dict[str, Any] = dict(spec)
    fault = row.pop("fault", None)
    t0 = time.perf_counter()
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    limit = float(task.get("time_limit_s") or TIME_LIMIT_S)
    try:
        try:
            with _TimeLimit(limit):
                result = _fly(task, fault)
        except RunTimeLimitError:
            raise RunTimeLimitError(f"the run took longer than campaign.time_limit_s = {limit:g} s and was "
                                    "stopped") from None
        row.update(result)
        row["status"] = "ok"
    except Exception as exc:  # noqa: BLE001 - every run error becomes a row
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_remote(task: Mapping[str, Any]) -> dict[str, Any]:
    """The Dask task of one run: :func:`execute_run` with the recording made in a temporary folder of
    the worker and returned as bytes (``{"row": row, "rrd": bytes | None}``) for the client to write
    under its output folder, or, with ``task["rrd_url"]``, written there through fsspec (any URL
    fsspec opens: ``file://``, ``s3://`` ...). A remote cluster needs no shared file system."""
    import tempfile

    if not task.get("record"):
        return {"row": execute_run(dict(task, rrd=None)), "rrd": None}
    name = rrd_name(task["spec"]["run_id"])
    with tempfile.TemporaryDirectory(prefix="flightsmc-rrd-") as tmp:
        row = execute_run(dict(task, rrd=str(Path(tmp) / name)))
        data = Path(row["rrd"]).read_bytes() if row.get("status") == "ok" and row.get("rrd") else None
    if data is not None and task.get("rrd_url"):
        import fsspec

        url = f"{task['rrd_url'].rstrip('/')}/{name}"
        try:
            with fsspec.open(url, "wb", auto_mkdir=True) as fh:
                fh.write(data)
        except Exception as exc:  # noqa: BLE001 - the recording failed, the run did not
            row.update(status="failed", error=f"{type(exc).__name__}: writing the recording to {url}: {exc}")
            return {"row": row, "rrd": None}
        row["rrd"] = url
        data = None
    return {"row": row, "rrd": data}


def _fly(task: Mapping[str, Any], fault: str | None) -> dict[str, Any]:
    from ..record import write_recording

    spec = task["spec"]
    run, applied = fly_task(task, fault)
    result = {"stable": run.stable, "end_reason": run.end_reason, "applied": applied,
              "metrics": flat_metrics(run.metrics, task["tracking_scale"])}
    if task.get("rrd"):
        rid = f"{task['campaign']}-run{spec['run_id']:05d}"
        title = f"{task['campaign']} run {spec['run_id']} ({spec['controller']} at {spec['flight_point']})"
        result["rrd"] = str(write_recording(task["rrd"], run.record(title), recording_id=rid))
    return result


def fly_task(task: Mapping[str, Any], fault: str | None = None) -> tuple[Any, dict[str, float]]:
    """Fly one run's payload: its :class:`~flightsmc.flight.closed_loop.FlightRun` (time series
    included) and the JSBSim properties the draw wrote. Raises on the run's own errors."""
    from ..flight.aircraft import load_aircraft
    from ..flight.closed_loop import Command, FlightConfig, Turbulence, fly
    from ..flight.fdm import trimmed_session
    from ..flight.mass import apply_mass_change
    from ..flight.trim import load_trim_point
    from ..smcdesign import SMCDesign

    spec, inputs, fl = task["spec"], task["spec"]["inputs"], task["flight"]
    inject(fault, spec["run_id"])  # test only: no-op unless the campaign file asks for a fault
    design = SMCDesign.from_dict(task["design"], source=f"design of run {spec['run_id']}")
    tp = load_trim_point(task["trim"])
    ac = load_aircraft(task["aircraft"])
    system = None
    if task.get("controller", "python") == "jsbsim-xml":
        from ..flight.jsbsim_export import system_xml
        from ..flight.jsbsim_runner import xml_session

        # Exported about the trim it is flown from, the ideal model computed by the host (as fly_jsbsim_xml).
        system = system_xml(design, ac, task["channel"], controller_hz=fl["controller_hz"], dt_s=tp.dt_s,
                            u0=[tp.inputs[n] for n in design.triple.inputs],
                            y0=[tp.outputs[n] for n in design.triple.outputs], ideal_model=None)
        s = xml_session(tp, system, aircraft=ac)
    else:
        s = trimmed_session(tp, aircraft=ac)
    props = dict(fl["properties"])
    applied = apply_mass_change(s, inputs.get("mass_delta_lbs", 0.0), inputs.get("cg_shift_in", 0.0))
    for prop, factor in inputs.get("scale", {}).items():
        props[prop] = s.get(prop) * factor
    for prop, delta in inputs.get("offset", {}).items():
        props[prop] = s.get(prop) + delta
    props.update(bad_properties(fault))  # test only: empty unless asked for
    turb = fl["turbulence"]
    cfg = FlightConfig(
        duration_s=fl["duration_s"], controller_hz=fl["controller_hz"],
        commands=tuple(Command(**c) for c in fl["commands"]),
        tracked=None if fl["tracked"] is None else tuple(fl["tracked"]),
        turbulence=None if turb is None else Turbulence(**(turb | {"seed": inputs["turbulence_seed"]})),
        properties=props, sensor_noise=inputs.get("sensor_noise", {}), sensor_bias=inputs.get("sensor_bias", {}),
        actuator_tau_s=inputs.get("actuator_tau_s", {}), actuator_gain=inputs.get("actuator_gain", {}),
        noise_seed=inputs["noise_seed"], free_axes=bool(fl.get("free_axes", False)))
    model = None
    if task.get("reference") is not None:
        model = load_reference(task["reference"])
        ref = task["reference"]
        plant = design.plant  # the plant alone (a design with integral action carries the augmented triple)
        if (tuple(ref["inputs"]), tuple(ref["outputs"])) != (plant.inputs, plant.outputs):
            raise CampaignError(f"the reference at {spec['flight_point']} has inputs {ref['inputs']} and outputs "
                                f"{ref['outputs']}, the design's plant {list(plant.inputs)} and {list(plant.outputs)}")
    if system is not None:
        from ..flight.jsbsim_runner import fly_jsbsim_xml

        run = fly_jsbsim_xml(design, tp, cfg, aircraft=ac, session=s, system=system, ideal_model=model)
    else:
        run = fly(design, tp, cfg, aircraft=ac, session=s, ideal_model=model)
    applied.update(props)
    return run, applied

