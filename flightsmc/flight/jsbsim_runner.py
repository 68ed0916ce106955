"""Fly a design with its exported JSBSim system instead of the Python law (``--controller jsbsim-xml``).

:func:`fly_jsbsim_xml` exports the design (:func:`~flightsmc.flight.jsbsim_export.system_xml`)
about the trim it is flown from, loads it into a copy of the aircraft definition in a temporary
JSBSim root (:func:`~flightsmc.flight.jsbsim_root.aircraft_root`; the installed files are not
touched), switches it in and runs JSBSim. The law, the ideal model and the limits all run inside
JSBSim; Python only writes the pilot's reference when it changes (piecewise-constant commands), reads
the law's s, u_e and command each controller period and the outputs and flight data on the recorded
periods. The bookkeeping is the Python runner's (:class:`~flightsmc.flight.bookkeeping.RunBook`: limits
and the boundary layer over every step flown, samples every ``sample_every``-th step), so the result is a
:class:`~flightsmc.flight.bookkeeping.FlightRun` like the Python runner's, with
``metrics["loop_wall_s"]`` and ``metrics["loop_cpu_s"]``, the wall and process CPU time of the flight
loop alone.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import SimulationError
from ..ideal_model import IdealModel
from ..smcdesign import SMCDesign
from .aircraft import Aircraft, load_aircraft
from .axes import SideLaw, other_axes
from .bookkeeping import FLIGHT_PROPERTIES, RECORDED_FLIGHT_DATA, FlightRun, RunBook
from .closed_loop import (
    apply_flight_settings,
    check_flight_arguments,
    check_signal_maps,
    departure_reason,
    prepare_flight,
    switch_gust_on,
)
from .config import FlightConfig
from .fdm import Session, trimmed_session
from .jsbsim_export import ExportedSystem, system_xml
from .trim import TrimPoint

__all__ = ["channel_of", "xml_session", "fly_jsbsim_xml"]


def channel_of(design: SMCDesign, aircraft: Aircraft) -> str:
    """The aircraft channel a design was made for (its operating point's, else the first channel
    with the design's inputs and outputs)."""
    triple = design.plant
    name = triple.operating_point.get("channel")
    if name in aircraft.channels:
        return name
    for ch in aircraft.channels.values():
        if tuple(ch.inputs) == tuple(triple.inputs) and tuple(ch.outputs) == tuple(triple.outputs):
            return ch.name
    raise SimulationError(f"no channel of {aircraft.name!r} has the design's inputs {list(triple.inputs)} and "
                          f"outputs {list(triple.outputs)}")


def xml_session(trim_point: TrimPoint, system: ExportedSystem, *, aircraft: str | Aircraft | None = None) -> Session:
    """A session at ``trim_point`` on a copy of the model that loads ``system`` (switched out).

    :func:`~flightsmc.flight.fdm.trimmed_session` with the system loaded through its
    ``systems`` option (a copy of the model in a temporary JSBSim root);
    ``session.load_messages`` holds what JSBSim printed or logged while loading.

    Raises
    ------
    AircraftError
        If JSBSim cannot load the copy.
    """
    return trimmed_session(trim_point, aircraft=aircraft, systems={system.name: system.xml})


def _compile(getters: list, setters: list, run: Any, frames: int) -> tuple[Any, Any, Any]:
    """Straight-line ``sample() -> tuple`` (reads ``getters[0]``), ``period(values, n_frames) -> tuple``
    (writes ``values`` to ``setters``, runs the frames, reads ``getters[1]``) and ``frames_only() -> tuple``
    (the frames of a period whose written values did not change, then ``getters[1]``), without per-call
    list building."""
    ns: dict[str, Any] = {"run": run}
    ns.update({f"g{i}": g for i, g in enumerate(getters[0])})
    ns.update({f"h{i}": g for i, g in enumerate(getters[1])})
    ns.update({f"w{i}": w for i, w in enumerate(setters)})
    read_after = "    return (" + "".join(f"h{i}(), " for i in range(len(getters[1]))) + ")"
    src = ["def sample():", "    return (" + "".join(f"g{i}(), " for i in range(len(getters[0]))) + ")",
           "def period(values, n_frames):"]
    if setters:
        src.append("    " + ", ".join(f"v{i}" for i in range(len(setters))) + ", = values")
        src += [f"    w{i}(v{i})" for i in range(len(setters))]
    src += ["    if n_frames == 1:", "        run()", "    else:"] + ["        run()"] * frames
    src.append(read_after)
    src += ["def frames_only():"] + ["    run()"] * frames + [read_after]
    exec("\n".join(src), ns)  # noqa: S102 - source built above from fixed names only
    return ns["sample"], ns["period"], ns["frames_only"]


def fly_jsbsim_xml(design: SMCDesign, trim_point: TrimPoint, config: FlightConfig | None = None, *,
                   aircraft: str | Aircraft | None = None, ideal_model: IdealModel | None = None,
                   session: Session | None = None, system: ExportedSystem | None = None,
                   reference: str = "host", others: Sequence[SMCDesign] = ()) -> FlightRun:
    """Fly ``design`` from ``trim_point`` with the law running inside JSBSim as an exported system.

    Parameters and result as :func:`~flightsmc.flight.closed_loop.fly`, plus:

    session : Session, optional
        A session from :func:`xml_session` for ``system`` (built here by default).
    system : ExportedSystem, optional
        The exported system (by default exported here about ``trim_point``).
    others : sequence of SMCDesign
        As :func:`~flightsmc.flight.closed_loop.fly`'s: they, and the default hold, run in Python beside the
        exported law.
    reference : {"host", "xml"}
        Where the ideal model runs. ``"host"`` (default): its trajectory is computed up front, as
        the Python runner does (it does not see the plant), and written to ``P/target/*`` and
        ``P/base/*`` once per period (five property writes for the f16 channel, cheaper than
        the ideal model in XML); ``"xml"``: the exported ideal model runs inside JSBSim and
        Python writes only the pilot's reference ``P/ref/*`` when it changes.

    Raises
    ------
    SimulationError
        As :func:`fly`; also for sensor noise, bias, actuator lag or effectiveness, which the exported
        system does not model, and for an input with a catalogue backlash unless
        ``backlash_compensation`` is off (the exported system does not compensate it).
    """
    check_flight_arguments(design, trim_point, config)
    cfg = config or FlightConfig()
    ac = load_aircraft(aircraft) if aircraft is not None else trim_point.aircraft_entry()
    triple = design.plant
    if reference not in ("host", "xml"):
        raise SimulationError(f"reference must be 'host' or 'xml', got {reference!r}")
    check_signal_maps(cfg, triple)
    complementary = dict((design.info.get("complementary") if cfg.complementary is None else cfg.complementary) or {})
    for what, mapping, none in (("sensor_noise", cfg.sensor_noise, 0.0), ("sensor_bias", cfg.sensor_bias, 0.0),
                                ("actuator_tau_s", cfg.actuator_tau_s, 0.0), ("actuator_gain", cfg.actuator_gain, 1.0)):
        if any(float(v) != none for v in mapping.values()):
            raise SimulationError(f"{what} is not modelled by the exported JSBSim system; fly with the Python "
                                  "controller (--controller python)")
    backlashed = [n for n in triple.inputs if ac.inputs[n].backlash > 0]
    if cfg.backlash_compensation and backlashed:
        raise SimulationError(f"the exported JSBSim system does not compensate the backlash of {backlashed} "
                              f"(aircraft {ac.name!r}); fly with the Python controller (--controller python), "
                              "or turn the compensation off (backlash_compensation=False, --no-backlash-compensation) "
                              "to fly the backlash as it is")
    setup = prepare_flight(design, trim_point, cfg, ac, ideal_model)
    dt = trim_point.dt_s
    u0, y0, model = setup.u0, setup.y0, setup.model
    if system is None:
        system = system_xml(design, ac, channel_of(design, ac), controller_hz=1.0 / setup.T, dt_s=dt,
                            u0=u0.tolist(), y0=y0.tolist(), ideal_model=model if reference == "xml" else None,
                            complementary=complementary, anti_windup=cfg.anti_windup,
                            rate_mismatch_ok=cfg.plant_mismatch)
    if bool(system.props.get("excess")) != (cfg.anti_windup and getattr(design.law(), "clipped", None) is not None):
        raise SimulationError(f"the system was exported {'with' if system.props.get('excess') else 'without'} the "
                              f"law's anti-windup but the flight has anti_windup={cfg.anti_windup}; export it with "
                              "the flight's")
    if dict(system.complementary) != complementary:
        raise SimulationError(f"the system was exported with the complementary filters {dict(system.complementary)} "
                              f"but the flight asks for {complementary}; export it with the flight's")
    if (system.ideal_model is not None) != (reference == "xml" and model is not None):
        raise SimulationError(f"reference={reference!r} needs a system exported "
                              f"{'with' if reference == 'xml' else 'without'} an ideal model")
    frames, T = system.frames, system.period_s
    if abs(T - setup.T) > 1e-12:
        raise SimulationError(f"the system runs every {T:g} s but the configuration asks for "
                              f"{1.0 / setup.T:g} Hz at dt = {dt:g} s")
    n_steps, R, Y_m, U_ff = setup.n_steps, setup.R, setup.Y_m, setup.U_ff

    axes, axes_note = other_axes(design, trim_point, ac, 1.0 / setup.T, others=others, free_axes=cfg.free_axes)
    s = session if session is not None else xml_session(trim_point, system, aircraft=ac)
    apply_flight_settings(s, trim_point, cfg)
    side = [SideLaw(a, trim_point, ac, setup.T, s) for a in axes]  # Python laws beside the exported one
    for prop, value in zip(system.props["u0"] + system.props["y0"], np.concatenate([u0, y0]), strict=True):
        s.set(prop, value)
    for prop, value in zip(system.props["base"] + system.props["target"], np.concatenate([u0, y0]), strict=True):
        s.set(prop, value)

    # What is read: the outputs and flight data of a recorded period (before its frames), and each
    # period the law's s, u_e and command (after the law ran in the first frame), for the limits and the
    # boundary layer of every step flown. Shared properties are read once.
    out_props = [ac.outputs[n].property for n in triple.outputs]
    recorded = [FLIGHT_PROPERTIES[k] for k in RECORDED_FLIGHT_DATA]
    envelope_keys = ("alpha_deg", "nz_g", "agl_ft", "phi", "theta", "p", "q", "r", "vt_fps", "h_ft")
    before = list(dict.fromkeys(out_props + recorded + [FLIGHT_PROPERTIES[k] for k in envelope_keys]))
    i_out = [before.index(p) for p in out_props]
    i_rec = [before.index(FLIGHT_PROPERTIES[k]) for k in RECORDED_FLIGHT_DATA]
    i_alpha, i_nz, i_agl, i_phi, i_theta, i_p, i_q, i_r, i_vt, i_h = (before.index(FLIGHT_PROPERTIES[k])
                                                                      for k in envelope_keys)
    m = triple.m
    after = system.props["s"] + system.props["ue"] + system.props["cmd"]
    if reference == "xml":  # the base the system computed (for the demand and saturation record)
        after = after + system.props["base"]
    if reference == "host" and model is not None:
        written = system.props["target"] + system.props["base"]
        written_rows = np.hstack([y0 + Y_m, u0 + U_ff]).tolist()
    elif model is not None:
        written = system.props["ref"]
        written_rows = R.tolist()
    else:
        written, written_rows = [], [[]] * (n_steps + 1)
    sample, period, frames_only = _compile([[s.node(p).get_double_value for p in before],
                                            [s.node(p).get_double_value for p in after]],
                                           [s.node(p).set_double_value for p in written], s.fdm.run, frames)
    gust_at = math.inf if cfg.gust is None else cfg.gust.start_s
    every = max(1, cfg.sample_every)
    book = RunBook(setup, triple, trim_point.flight_point.label, law=design.law(), gains=design.gains, every=every)
    measured_rows: list[tuple] = []  # the `before` values of each recorded step
    law_rows: list[tuple] = []  # the `after` values of each step flown
    recorded_steps: list[int] = []
    last_written: list[float] | None = None
    s.set(system.enable, 1.0)
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n_steps + 1):
        n_frames = 1 if k == n_steps else frames  # the law runs in the first frame; the last step needs no more
        if k < n_steps:
            for law in side:
                law.step()
        if k % every:
            # An unrecorded period: the law runs inside JSBSim; Python writes the reference only
            # when it changed, and reads the law's outputs after the frames.
            if written and written_rows[k] != last_written:
                last_written = written_rows[k]
                law_rows.append(period(last_written, n_frames))
            elif n_frames == frames:
                law_rows.append(frames_only())
            else:
                law_rows.append(period(last_written or [], 1))
            continue
        measured = sample()
        nan = any(measured[i] != measured[i] for i in i_out)
        reason = departure_reason(setup.envelope, nan=nan, alpha=measured[i_alpha], nz=measured[i_nz],
                                  agl=measured[i_agl], phi=measured[i_phi], theta=measured[i_theta],
                                  p=measured[i_p], q=measured[i_q], r=measured[i_r], vt=measured[i_vt],
                                  h=measured[i_h])
        if reason is not None:
            book.end_reason = reason
            book.ending_frame = [measured[i] for i in i_rec]
            break
        if k * T >= gust_at:
            gust_at = math.inf
            book.events.append(switch_gust_on(s, cfg.gust, k * T))
        last_written = written_rows[k]
        law_rows.append(period(last_written, n_frames))
        measured_rows.append(measured)
        recorded_steps.append(k)
    loop_wall, loop_cpu = time.perf_counter() - t0, time.process_time() - c0
    s.set(system.enable, 0.0)

    n_flown = len(law_rows)
    book.steps_flown = n_flown
    law_out = np.array(law_rows).reshape(n_flown, len(after))
    n_s = len(system.props["s"])  # m, or p for an observer law (its σ)
    s_all = law_out[:, :n_s]
    u_e_all, command_all = law_out[:, n_s:n_s + m], law_out[:, n_s + m:n_s + 2 * m]
    demand_all = (law_out[:, n_s + 2 * m:] if reference == "xml" else u0 + U_ff[:n_flown]) - u_e_all
    book.limits_from(demand_all, command_all)
    for k in range(n_flown):
        book.check_layer(k * T, s_all[k])
        if book.reached:
            break
    measured_all = np.array(measured_rows).reshape(len(measured_rows), len(before))
    y_dev = np.array([ac.outputs[n].scale for n in triple.outputs]) * measured_all[:, i_out] - y0
    for j, k in enumerate(recorded_steps):
        book.sample(k * T, k, y_dev[j], command_all[k], demand_all[k], s_all[k], measured_all[j, i_rec])
    book.other_axes = {"note": axes_note, "laws": [law.report() for law in side]}
    run = book.flight_run()
    run.metrics["controller"] = "jsbsim-xml"
    run.metrics["loop_wall_s"] = loop_wall
    run.metrics["loop_cpu_s"] = loop_cpu
    run.metrics["jsbsim_frames"] = (n_flown - 1) * frames + 1 if book.end_reason == "completed" else n_flown * frames
    return run
