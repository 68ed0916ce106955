"""JSBSim sessions: one loaded, configured FDM with quiet output and fast property access.

:func:`new_session` builds an FDM the one way every part of flightsmc needs it: the time step
set *before* ``load_model`` (FCS components and rotors cache dt at load), file output disabled
(some models write CSV into the working directory), JSBSim's console chatter captured at the
file-descriptor level (JSBSim prints from C++, so ``sys.stdout`` redirection does not catch it),
the catalogue's ``[properties]`` and the FCS choice applied, the rotor spun up on the ground when
the aircraft has a ``[spinup]``, and every input, output and trim-control property checked to
exist (writing a missing property silently creates it in JSBSim).

:func:`trimmed_session` rebuilds an FDM already at a :class:`~flightsmc.flight.trim.TrimPoint`:
same settings, same dt, state and controls written, ready for ``run()``. The closed-loop runner
writes ``u0 + du`` to the channel's input properties through :meth:`Session.node`.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import tempfile
import threading
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import jsbsim

from ..errors import AircraftError
from .aircraft import Aircraft, load_aircraft
from .jsbsim_root import aircraft_root

if TYPE_CHECKING:  # pragma: no cover
    from .trim import TrimPoint

__all__ = [
    "BODY_STATES",
    "BODY_STATE_PROPERTIES",
    "BODY_DERIVATIVE_PROPERTIES",
    "CapturedOutput",
    "captured_output",
    "Session",
    "new_session",
    "trimmed_session",
    "place_at_trim",
    "control_properties",
]

BODY_STATES = ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "h")
"""The body state written and read by a session: u, v, w [ft/s] (body axes), p, q, r [rad/s],
phi, theta, psi [rad] (Euler angles), h [ft] (altitude above sea level)."""

BODY_STATE_PROPERTIES = {
    "u": "velocities/u-fps",
    "v": "velocities/v-fps",
    "w": "velocities/w-fps",
    "p": "velocities/p-rad_sec",
    "q": "velocities/q-rad_sec",
    "r": "velocities/r-rad_sec",
    "phi": "attitude/phi-rad",
    "theta": "attitude/theta-rad",
    "psi": "attitude/psi-rad",
    "h": "position/h-sl-ft",
}
"""JSBSim property each body state is read from."""

_IC_PROPERTIES = {
    "h": "ic/h-sl-ft",
    "phi": "ic/phi-rad",
    "theta": "ic/theta-rad",
    "psi": "ic/psi-true-rad",
    "u": "ic/u-fps",
    "v": "ic/v-fps",
    "w": "ic/w-fps",
    "p": "ic/p-rad_sec",
    "q": "ic/q-rad_sec",
    "r": "ic/r-rad_sec",
}
# Written in this order: altitude, attitude, then body velocities and rates (the IC converts
# body velocities with the attitude it already holds).

BODY_DERIVATIVE_PROPERTIES = {
    "u": "accelerations/udot-ft_sec2",
    "v": "accelerations/vdot-ft_sec2",
    "w": "accelerations/wdot-ft_sec2",
    "p": "accelerations/pdot-rad_sec2",
    "q": "accelerations/qdot-rad_sec2",
    "r": "accelerations/rdot-rad_sec2",
    "phi": "velocities/phidot-rad_sec",
    "theta": "velocities/thetadot-rad_sec",
    "psi": "velocities/psidot-rad_sec",
    "h": "velocities/h-dot-fps",
}
"""JSBSim property holding the time derivative of each body state."""


# --------------------------------------------------------------------------------------------
# Console capture
# --------------------------------------------------------------------------------------------
@dataclass
class CapturedOutput:
    """Text JSBSim wrote to stdout/stderr inside :func:`captured_output` (filled on exit)."""

    text: str = ""


try:  # C stdio of this process (JSBSim's std::cout is synchronised with it)
    _LIBC = ctypes.CDLL(None)
except OSError:  # pragma: no cover
    _LIBC = None


def _flush_c() -> None:
    if _LIBC is not None:
        with contextlib.suppress(Exception):
            _LIBC.fflush(None)


class _CollectingLogger(jsbsim.FGLogger):
    """JSBSim logger that keeps the last messages instead of printing them (JSBSim >= 1.3)."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: list[str] = []

    def set_level(self, level: Any) -> None:
        pass

    def file_location(self, filename: str, line: int) -> None:
        pass

    def format(self, fmt: Any) -> None:
        pass

    def message(self, text: str) -> None:
        self.lines.append(text)
        del self.lines[:-200]

    def flush(self) -> None:
        pass


_LOGGERS: dict[int, _CollectingLogger] = {}


def _quiet_jsbsim_logger() -> None:
    """Route JSBSim's log messages (thread-local logger) to a collector, once per thread."""
    key = threading.get_ident()
    if key not in _LOGGERS and hasattr(jsbsim, "set_logger"):
        _LOGGERS[key] = _CollectingLogger()
        jsbsim.set_logger(_LOGGERS[key])


@contextlib.contextmanager
def captured_output() -> Iterator[CapturedOutput]:
    """Capture everything written to file descriptors 1 and 2 (C++ ``std::cout`` included).

    JSBSim's buffered log messages go to a collecting logger installed by :func:`new_session`
    (they may be written after the call that produced them, so fd capture alone misses them).

    Yields
    ------
    CapturedOutput
        Its ``text`` holds the captured output once the ``with`` block has left.
    """
    out = CapturedOutput()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    _flush_c()
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            _flush_c()
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            out.text = tmp.read().decode("utf-8", "replace")


# --------------------------------------------------------------------------------------------
# Session
# --------------------------------------------------------------------------------------------
@dataclass
class Session:
    """A loaded JSBSim FDM with its aircraft and the settings applied to it.

    Not frozen: it wraps a live simulation. ``properties`` records every setting applied
    before trim (catalogue ``[properties]`` then the FCS choice), in order.

    Attributes
    ----------
    fdm : jsbsim.FGFDMExec
    aircraft : Aircraft
    fcs : {"in_plant", "bypass"}
    dt_s : float
        Integration time step, s.
    properties : dict of str to float
    initial_controls : dict of str to float
        Control properties as loaded (before any trim); a trim starts from them.
    load_messages : str
        What JSBSim printed or logged while loading the model.
    """

    fdm: Any
    aircraft: Aircraft
    fcs: str
    dt_s: float
    properties: dict[str, float] = field(default_factory=dict)
    initial_controls: dict[str, float] = field(default_factory=dict)
    load_messages: str = ""
    _nodes: dict[str, Any] = field(default_factory=dict, repr=False)
    _scratch: Any = field(default=None, repr=False)

    # -- properties ---------------------------------------------------------------------------
    def has(self, name: str) -> bool:
        """Whether the FDM has the property ``name``."""
        return self.fdm.get_property_manager().get_node(name) is not None

    def node(self, name: str) -> Any:
        """The property node of ``name`` (``get_double_value`` / ``set_double_value``, ~0.04 µs).

        Raises
        ------
        AircraftError
            If the model has no such property (JSBSim would silently create it on a write).
        """
        node = self._nodes.get(name)
        if node is None:
            node = self.fdm.get_property_manager().get_node(name)
            if node is None:
                raise AircraftError(
                    f"JSBSim model {self.aircraft.model!r} has no property {name!r} "
                    f"(referenced by {self.aircraft.path})"
                )
            self._nodes[name] = node
        return node

    def get(self, name: str) -> float:
        """Value of the property ``name``."""
        return self.node(name).get_double_value()

    def set(self, name: str, value: float) -> None:
        """Write the property ``name`` (it must exist)."""
        self.node(name).set_double_value(float(value))

    def set_input(self, name: str, value: float) -> None:
        """Write an aircraft input (its property and its mirrors) by input name."""
        for prop in self.aircraft.inputs[name].properties:
            self.set(prop, value)

    def get_input(self, name: str) -> float:
        """Read an aircraft input (its main property) by input name."""
        return self.get(self.aircraft.inputs[name].property)

    def get_output(self, name: str) -> float:
        """Read an aircraft output ``scale * property`` by output name."""
        spec = self.aircraft.outputs[name]
        return spec.scale * self.get(spec.property)

    # -- state --------------------------------------------------------------------------------
    def body_state(self) -> dict[str, float]:
        """The current body state (see :data:`BODY_STATES`)."""
        return {k: self.get(p) for k, p in BODY_STATE_PROPERTIES.items()}

    def body_derivatives(self) -> dict[str, float]:
        """Time derivatives of the body state at the current frame (ft/s², rad/s², rad/s, ft/s)."""
        return {k: self.get(p) for k, p in BODY_DERIVATIVE_PROPERTIES.items()}

    def settle(self, frames: int | None = None) -> None:
        """Run ``frames`` frames with integration suspended and trim status on.

        The state does not move; FCS filters, actuators and rotor inflow reach their quasi-steady
        values (JSBSim passes filter and actuator inputs straight through while trimming).
        """
        n = self.aircraft.settle_frames if frames is None else frames
        fdm = self.fdm
        fdm.suspend_integration()
        fdm.set_trim_status(True)
        try:
            for _ in range(n):
                fdm.run()
        finally:
            fdm.set_trim_status(False)
            fdm.resume_integration()

    def write_state(self, state: Mapping[str, float], *, settle: bool = True) -> None:
        """Put the FDM at a body state (through ``ic/*`` and ``run_ic``), keeping the controls.

        Parameters
        ----------
        state : mapping
            Values for every name in :data:`BODY_STATES` (units there).
        settle : bool
            Then run :meth:`settle` so the derivatives read afterwards are quasi-steady.
        """
        for key in ("h", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"):
            self.set(_IC_PROPERTIES[key], state[key])
        self.run_ic()
        if settle:
            self.settle()

    def write_flight_condition(self, *, vt_fps: float, gamma_rad: float, psi_rad: float,
                               theta_rad: float, phi_rad: float, alt_ft: float,
                               settle: bool = True) -> None:
        """Put the FDM at an airspeed / flight path with a chosen attitude (zero body rates).

        The inertial velocity is ``vt_fps`` along the flight path (no wind); the body velocity
        follows from the attitude.
        """
        self.set("ic/h-sl-ft", alt_ft)
        self.set("ic/psi-true-rad", psi_rad)
        self.set("ic/theta-rad", theta_rad)
        self.set("ic/phi-rad", phi_rad)
        self.set("ic/vn-fps", vt_fps * math.cos(gamma_rad) * math.cos(psi_rad))
        self.set("ic/ve-fps", vt_fps * math.cos(gamma_rad) * math.sin(psi_rad))
        self.set("ic/vd-fps", -vt_fps * math.sin(gamma_rad))
        for key in ("p", "q", "r"):
            self.set(_IC_PROPERTIES[key], 0.0)
        self.run_ic()
        if settle:
            self.settle()

    def run_ic(self) -> None:
        """``run_ic`` (console captured: some models re-open output files) and, when the
        catalogue says so, propulsion steady state.

        Raises
        ------
        AircraftError
            If JSBSim cannot initialise the model (its ``BaseError``, a ``RuntimeError``: e.g. a property only
            FlightGear defines), naming the model and the file.
        """
        try:
            with captured_output():
                self.fdm.run_ic()
        except RuntimeError as exc:
            raise AircraftError(f"{self.aircraft.path}: JSBSim cannot initialise model {self.aircraft.model!r} "
                                f"({str(exc).strip()}): a model that needs FlightGear's properties cannot be flown "
                                "here") from None
        if self.aircraft.engine_steady_state:
            self.fdm.get_propulsion().get_steady_state()

    def restore_dt(self) -> None:
        """Set dt back after a call that zeroes it (``FGLinearization``)."""
        self.fdm.set_dt(self.dt_s)


def _check_properties(session: Session, aircraft: Aircraft) -> None:
    wanted: list[tuple[str, str]] = []
    for spec in aircraft.inputs.values():
        wanted += [(p, f"[inputs.{spec.name}]") for p in spec.properties]
    for spec in aircraft.outputs.values():
        wanted.append((spec.property, f"[outputs.{spec.name}]"))
    for i, c in enumerate(aircraft.trim.controls):
        wanted += [(p, f"[[trim.controls]] #{i + 1}") for p in (c.property,) + c.mirror]
        if c.guess_property:
            wanted.append((c.guess_property, f"[[trim.controls]] #{i + 1} guess_property"))
    for name in aircraft.properties:
        wanted.append((name, "[properties]"))
    for name in aircraft.fcs.bypass:
        wanted.append((name, "[fcs].bypass"))
    pm = session.fdm.get_property_manager()
    for prop, where in wanted:
        if pm.get_node(prop) is None:
            raise AircraftError(
                f"{aircraft.path}: {where}: JSBSim model {aircraft.model!r} has no property "
                f"{prop!r}; check the spelling (list them with fdm.query_property_catalog)"
            )


def new_session(aircraft: str | Aircraft, *, fcs: str | None = None, dt_s: float | None = None,
                extra_properties: Mapping[str, float] | None = None, spinup: bool = True,
                systems: Mapping[str, str] | None = None) -> Session:
    """Load and configure a JSBSim FDM for a catalogue aircraft.

    Parameters
    ----------
    aircraft : str or Aircraft
        Catalogue name, path or loaded :class:`Aircraft`.
    fcs : {"in_plant", "bypass"}, optional
        Whether the model's own FCS is part of the plant; the catalogue default when ``None``.
    dt_s : float, optional
        Time step, s; the catalogue's ``dt_s`` when ``None``.
    extra_properties : mapping, optional
        More settings, applied last.
    spinup : bool
        Run the catalogue's ``[spinup]`` ground run (rotorcraft) after configuring.
    systems : mapping of str to str, optional
        ``{name: <system> XML}`` to load with the model: the model is loaded from a copy of its
        directory in a temporary JSBSim root (kept alive by the session) whose aircraft file
        includes them; the installed package is never edited.

    The session's ``load_messages`` holds what JSBSim printed or logged while loading.

    Raises
    ------
    AircraftError
        If JSBSim cannot load the model, or a property the catalogue names does not exist.
    """
    ac = load_aircraft(aircraft)
    fcs_choice = ac.fcs.default if fcs is None else fcs
    fcs_props = ac.fcs_properties(fcs_choice)
    dt = ac.dt_s if dt_s is None else float(dt_s)
    scratch = tempfile.TemporaryDirectory(prefix="flightsmc-jsbsim-")
    root = None
    if systems:
        aircraft_root(ac.model, dict(systems), scratch.name)
        root = scratch.name
    err = ""
    _quiet_jsbsim_logger()
    logger = _LOGGERS.get(threading.get_ident())
    n_logged = len(logger.lines) if logger is not None else 0
    with captured_output() as log:
        fdm = jsbsim.FGFDMExec(root)
        fdm.set_debug_level(0)
        fdm.set_output_path(scratch.name)  # models that insist on CSV output write here
        fdm.set_dt(dt)
        try:
            ok = fdm.load_model(ac.model)
        except Exception as exc:  # jsbsim raises BaseError / RuntimeError on a bad model
            ok = False
            err = str(exc)
        if ok:
            fdm.disable_output()
            fdm.disable_input()  # no sockets (the 737 declares an input port)
    messages = log.text + "".join(logger.lines[n_logged:] if logger is not None else [])
    if not ok:
        where = (f"a copy with systems {sorted(systems or {})} in {root}" if root
                 else f"{jsbsim.get_default_root_dir()}/aircraft")
        raise AircraftError(
            f"{ac.path}: JSBSim cannot load model {ac.model!r} from {where} "
            f"({(err or messages).strip()[-300:] or 'no message'})"
        )
    session = Session(fdm=fdm, aircraft=ac, fcs=fcs_choice, dt_s=dt)
    session._scratch = scratch
    session.load_messages = messages
    _check_properties(session, ac)
    settings = dict(ac.properties)
    settings.update(fcs_props)
    settings.update(extra_properties or {})
    for name, value in settings.items():
        if name not in ac.properties and name not in fcs_props and not session.has(name):
            raise AircraftError(f"JSBSim model {ac.model!r} has no property {name!r} (extra_properties)")
        session.fdm[name] = value
    session.properties = settings
    session.initial_controls = _control_snapshot(session)
    if spinup and ac.spinup is not None:
        _spin_up(session)
    return session


def control_properties(aircraft: Aircraft) -> list[str]:
    """Every control property of an aircraft: inputs (with mirrors) and trim controls."""
    props: list[str] = []
    for spec in aircraft.inputs.values():
        props += [p for p in spec.properties if p not in props]
    for c in aircraft.trim.controls:
        props += [p for p in (c.property,) + c.mirror if p not in props]
    return props


def _control_snapshot(session: Session) -> dict[str, float]:
    return {p: session.get(p) for p in control_properties(session.aircraft)}


def _spin_up(session: Session) -> None:
    """Ground run of ``[spinup].duration_s`` with ``[spinup].properties`` (rotor rpm survives run_ic)."""
    spec = session.aircraft.spinup
    assert spec is not None
    s = session
    s.set("ic/terrain-elevation-ft", 0.0)
    s.set("ic/h-agl-ft", spec.agl_ft)
    for key in ("u", "v", "w", "p", "q", "r", "phi", "theta"):
        s.set(_IC_PROPERTIES[key], 0.0)
    with captured_output():
        s.fdm.run_ic()
        for name, value in spec.properties.items():
            s.fdm[name] = value
        for _ in range(int(round(spec.duration_s / s.dt_s))):
            s.fdm.run()


def trimmed_session(trim_point: TrimPoint, *, aircraft: str | Aircraft | None = None,
                    systems: Mapping[str, str] | None = None) -> Session:
    """A fresh session at a trim point, ready to fly from it.

    Same catalogue settings, FCS choice and dt as the trim; the trimmed controls (every
    property in ``trim_point.controls``) and the body state are written, ``run_ic`` and a
    settle are done, and integration is left running.

    Parameters
    ----------
    trim_point : TrimPoint
    aircraft : str or Aircraft, optional
        The catalogue entry; loaded by ``trim_point.aircraft`` when ``None``.
    systems : mapping of str to str, optional
        ``<system>`` XML to load with the model (see :func:`new_session`).
    """
    ac = load_aircraft(aircraft) if aircraft is not None else trim_point.aircraft_entry()
    base = set(ac.properties) | set(ac.fcs_properties(trim_point.fcs))
    extra = {k: v for k, v in trim_point.properties.items() if k not in base}
    session = new_session(ac, fcs=trim_point.fcs, dt_s=trim_point.dt_s, extra_properties=extra, systems=systems)
    place_at_trim(session, trim_point)
    return session


def place_at_trim(session: Session, trim_point: TrimPoint) -> None:
    """Write a trim point's controls and state into an open session (and settle).

    The state is written twice: once with the settle (FCS lags and rotor inflow to their
    quasi-steady values), then again through ``run_ic`` alone. Flying straight after the settle's
    trim-mode frames gives a rotor a first-step kick (ah1s at hover: 0.13 ft/s of heave in one
    1/120 s step, a wrong initial output error for a controller); the second ``run_ic`` starts
    the integration from the trimmed state cleanly (fixed-wing runs are unchanged to 1e-3).
    """
    for prop, value in trim_point.controls.items():
        session.set(prop, value)
    session.write_state(trim_point.state)
    session.write_state(trim_point.state, settle=False)
