"""Trim: put a catalogue aircraft in steady flight at a flight point.

Two trimmers, chosen by the catalogue's ``[trim].method``:

``fgtrim``
    JSBSim's own FGTrim (``do_trim``; mode ``[trim].fgtrim_mode``, 1 = full, or 5 = turn when the
    flight point has a bank angle). Its console output is captured; a failure becomes a
    :class:`~flightsmc.errors.TrimError`.
``least_squares``
    Our own trim for models where FGTrim fails (the AH-1S, whose rotor is governed): scipy
    least squares over the ``[[trim.controls]]`` properties and the attitude (theta, phi) on the
    residual ``[u', v', w', k p', k q', k r']`` (``k = [trim].moment_scale``). Each evaluation
    writes the inertial velocity along the flight path (``ic/vn-fps``, ``ic/ve-fps``,
    ``ic/vd-fps``), the attitude, ``run_ic``, then settles FCS lags and rotor inflow with
    integration suspended (see :meth:`flightsmc.flight.fdm.Session.settle`). Straight flight only.
``auto``
    FGTrim, then least squares (from the FGTrim result) if FGTrim fails or leaves a residual
    above ``[trim].tolerance``.

Whatever the trimmer, the residual accelerations reported are re-measured the same way the
linearisation evaluates the model (state written, FCS settled), so a :class:`TrimPoint` with a
small residual is an equilibrium of the model the triple describes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import jsbsim
import numpy as np
from scipy.optimize import least_squares

from ..errors import FlightPointError, TrimError
from .aircraft import Aircraft, load_aircraft, own_file
from .fdm import Session, captured_output, control_properties, new_session
from .flightpoint import FlightPoint, parse_flight_point

__all__ = ["RESIDUAL_UNITS", "TrimPoint", "trim", "trim_in_session", "load_trim_point"]

RESIDUAL_UNITS = {
    "udot": "ft/s^2",
    "vdot": "ft/s^2",
    "wdot": "ft/s^2",
    "pdot": "rad/s^2",
    "qdot": "rad/s^2",
    "rdot": "rad/s^2",
}
"""Residual accelerations a :class:`TrimPoint` reports (body axes), with units."""

_RESIDUAL_STATES = ("u", "v", "w", "p", "q", "r")


@dataclass(frozen=True)
class TrimPoint:
    """An aircraft in equilibrium at a flight point.

    Parameters
    ----------
    aircraft : str
        Catalogue name (``"f16"``).
    aircraft_path : str
        The aircraft file, when it was given as a file that is not found by its name
        (:func:`~flightsmc.flight.aircraft.find_aircraft_file`): a user's own, so that the linearisation
        and the flight from this point load that file (:meth:`aircraft_entry`); ``""`` otherwise.
    model : str
        JSBSim model name.
    flight_point : FlightPoint
    fcs : {"in_plant", "bypass"}
        Whether the model's own FCS is part of the plant (see the catalogue's ``[fcs]``).
    dt_s : float
        JSBSim time step, s.
    properties : mapping of str to float
        Every property setting applied before trim (catalogue ``[properties]``, FCS bypass).
    state : mapping of str to float
        Body state u, v, w [ft/s], p, q, r [rad/s], phi, theta, psi [rad], h [ft].
    controls : mapping of str to float
        Every control property (inputs with mirrors, trim controls) at trim.
    inputs : mapping of str to float
        Each catalogue input at trim (its unit), by input name: the ``u0`` of any channel.
    outputs : mapping of str to float
        Each catalogue output at trim (its unit), by output name: the ``y0`` of any channel.
    residuals : mapping of str to float
        Residual accelerations ``udot, vdot, wdot`` [ft/s^2], ``pdot, qdot, rdot`` [rad/s^2].
    method : {"fgtrim", "least_squares"}
        The trimmer that produced the point.
    conditions : mapping of str to float
        ``vt_fps``, ``vc_kts``, ``mach``, ``alpha_rad``, ``beta_rad``, ``gamma_rad``, ``qbar_psf``.
    wall_time_s : float
        Time the trim took on this machine, s.
    """

    aircraft: str
    model: str
    flight_point: FlightPoint
    fcs: str
    dt_s: float
    properties: Mapping[str, float]
    state: Mapping[str, float]
    controls: Mapping[str, float]
    inputs: Mapping[str, float]
    outputs: Mapping[str, float]
    residuals: Mapping[str, float]
    method: str
    conditions: Mapping[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0
    aircraft_path: str = ""

    def aircraft_entry(self) -> Aircraft:
        """The catalogue entry this point was trimmed with: :attr:`aircraft_path`, else by name."""
        return load_aircraft(self.aircraft_path or self.aircraft)

    @property
    def max_residual(self) -> float:
        """Largest absolute residual acceleration (ft/s^2 and rad/s^2 mixed)."""
        return max(abs(v) for v in self.residuals.values())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready representation."""
        return {
            "aircraft": self.aircraft,
            "model": self.model,
            "flight_point": self.flight_point.label,
            "fcs": self.fcs,
            "dt_s": self.dt_s,
            "properties": dict(self.properties),
            "state": dict(self.state),
            "controls": dict(self.controls),
            "inputs": dict(self.inputs),
            "outputs": dict(self.outputs),
            "residuals": dict(self.residuals),
            "residual_units": dict(RESIDUAL_UNITS),
            "max_residual": self.max_residual,
            "method": self.method,
            "conditions": dict(self.conditions),
            "wall_time_s": self.wall_time_s,
            **({"aircraft_path": self.aircraft_path} if self.aircraft_path else {}),
        }


def trim(aircraft: str | Aircraft, point: str | FlightPoint, *, fcs: str | None = None,
         method: str | None = None, tolerance: float | None = None) -> TrimPoint:
    """Trim a catalogue aircraft at a flight point (opens its own JSBSim session).

    Parameters
    ----------
    aircraft : str or Aircraft
        Catalogue name, path or loaded entry.
    point : str or FlightPoint
        E.g. ``"mach=0.45,alt_ft=10000"``.
    fcs : {"in_plant", "bypass"}, optional
        FCS choice; the catalogue default when ``None``.
    method : {"fgtrim", "least_squares", "auto"}, optional
        Overrides ``[trim].method``.
    tolerance : float, optional
        Largest accepted residual, ft/s^2 and rad/s^2; ``[trim].tolerance`` when ``None``.

    Raises
    ------
    TrimError
        If the point cannot be trimmed; the message names the flight point, the residual and
        any control or attitude at its limit.
    """
    session = new_session(aircraft, fcs=fcs)
    return trim_in_session(session, point, method=method, tolerance=tolerance)


def trim_in_session(session: Session, point: str | FlightPoint, *, method: str | None = None,
                    tolerance: float | None = None) -> TrimPoint:
    """Trim in an open session (reused across the points of an envelope).

    The controls are reset to their values at load before trimming, so the result does not
    depend on what the session did before.
    """
    ac = session.aircraft
    fp = parse_flight_point(point)
    how = method or ac.trim.method
    if how not in ("fgtrim", "least_squares", "auto"):
        raise TrimError(f"trim method {how!r}: expected 'fgtrim', 'least_squares' or 'auto'")
    tol = ac.trim.tolerance if tolerance is None else float(tolerance)
    t0 = time.perf_counter()
    for prop, value in session.initial_controls.items():
        session.set(prop, value)
    vt = _true_airspeed(session, fp)
    if fp.phi_deg != 0.0 and how != "fgtrim" and not ac.trim.controls:
        how = "fgtrim"

    notes: list[str] = []
    used = None
    if how in ("fgtrim", "auto"):
        ok, msg = _fgtrim(session, fp)
        if ok:
            residuals = _measure(session)
            if _worst(residuals) <= tol:
                used = "fgtrim"
            else:
                notes.append(f"FGTrim left a residual of {_worst(residuals):.3g}")
        else:
            notes.append(f"FGTrim failed ({msg})")
    if used is None and how in ("least_squares", "auto"):
        if fp.phi_deg != 0.0:
            raise FlightPointError(
                f"{ac.name} at {fp.label}: the least-squares trim handles straight flight only "
                "(phi_deg=0); turns need FGTrim"
            )
        start = how == "auto" and bool(notes) and notes[-1].startswith("FGTrim left")
        ok, why = _least_squares(session, fp, vt, tol, from_current=start)
        if ok:
            used = "least_squares"
        else:
            notes.append(why)
    if used is None:
        residuals = _measure(session)
        raise TrimError(
            f"{ac.name} cannot be trimmed at {fp.label} (vt={vt:.1f} ft/s): "
            f"largest residual {_describe_worst(residuals)}, tolerance {tol:g}; "
            + "; ".join(notes)
            + ". Try another speed or altitude (too slow or too high for this aircraft?)"
        )

    residuals = _measure(session)
    alpha = session.get("aero/alpha-rad")
    if vt > 1.0 and abs(math.degrees(alpha)) > ac.trim.alpha_limit_deg:
        raise TrimError(
            f"{ac.name} cannot be trimmed at {fp.label} (vt={vt:.1f} ft/s): the {used} trim "
            f"(residual {_worst(residuals):.2g}) needs alpha = {math.degrees(alpha):.1f} deg, "
            f"beyond the catalogue's [trim].alpha_limit_deg = {ac.trim.alpha_limit_deg:g} deg: "
            "too slow for this aircraft; try a higher speed"
        )
    state = session.body_state()
    controls = {p: session.get(p) for p in control_properties(ac)}
    return TrimPoint(
        aircraft=ac.name,
        aircraft_path=own_file(ac),
        model=ac.model,
        flight_point=fp,
        fcs=session.fcs,
        dt_s=session.dt_s,
        properties=dict(session.properties),
        state=state,
        controls=controls,
        inputs={n: session.get_input(n) for n in ac.inputs},
        outputs={n: session.get_output(n) for n in ac.outputs},
        residuals=residuals,
        method=used,
        conditions=_conditions(session),
        wall_time_s=time.perf_counter() - t0,
    )


# --------------------------------------------------------------------------------------------
def _true_airspeed(session: Session, fp: FlightPoint) -> float:
    """True airspeed, ft/s, of the flight point at its altitude (JSBSim's atmosphere)."""
    session.set("ic/h-sl-ft", fp.alt_ft)
    if fp.speed_key == "vt_fps":
        return fp.speed
    if fp.speed == 0.0:
        return 0.0
    if fp.speed_key == "mach":
        session.set("ic/mach", fp.speed)
    else:
        session.set("ic/vc-kts", fp.speed)
    return session.get("ic/vt-fps")


def _fgtrim(session: Session, fp: FlightPoint) -> tuple[bool, str]:
    s = session
    s.set("ic/h-sl-ft", fp.alt_ft)
    s.set("ic/psi-true-deg", fp.psi_deg)
    s.set("ic/phi-deg", fp.phi_deg)
    s.set("ic/theta-deg", fp.gamma_deg)
    for key in ("ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec", "ic/beta-deg"):
        s.set(key, 0.0)
    s.set("ic/gamma-deg", fp.gamma_deg)
    {"mach": lambda: s.set("ic/mach", fp.speed), "vc_kts": lambda: s.set("ic/vc-kts", fp.speed),
     "vt_fps": lambda: s.set("ic/vt-fps", fp.speed)}[fp.speed_key]()
    mode = 5 if fp.phi_deg != 0.0 else s.aircraft.trim.fgtrim_mode
    with captured_output() as log:
        s.run_ic()
        try:
            s.fdm.do_trim(mode)
            ok = True
        except (jsbsim.TrimFailureError, RuntimeError) as exc:
            ok = False
            err = str(exc)
    if ok:
        # Re-measure at the trimmed body state with the FCS settled.
        s.write_state(s.body_state())
        return True, ""
    lines = [ln.strip() for ln in log.text.splitlines() if ln.strip()]
    detail = next((ln for ln in lines if "fail" in ln.lower()), err or (lines[-1] if lines else ""))
    return False, detail[:200]


def _least_squares(session: Session, fp: FlightPoint, vt: float, tol: float, *,
                   from_current: bool) -> tuple[bool, str]:
    s = session
    spec = s.aircraft.trim
    controls = spec.controls
    gamma, psi = math.radians(fp.gamma_deg), math.radians(fp.psi_deg)
    lim = math.radians(spec.attitude_limit_deg)
    k = spec.moment_scale

    def apply(z: np.ndarray) -> None:
        for c, value in zip(controls, z[:-2], strict=True):
            for prop in (c.property,) + c.mirror:
                s.set(prop, value)
        s.write_flight_condition(vt_fps=vt, gamma_rad=gamma, psi_rad=psi, theta_rad=z[-2],
                                 phi_rad=z[-1], alt_ft=fp.alt_ft)

    def residual(z: np.ndarray) -> np.ndarray:
        apply(z)
        d = s.body_derivatives()
        return np.array([d["u"], d["v"], d["w"], k * d["p"], k * d["q"], k * d["r"]])

    lo = np.array([c.min for c in controls] + [-lim, -lim])
    hi = np.array([c.max for c in controls] + [lim, lim])
    if from_current:
        z0 = [s.get(c.property) for c in controls] + [s.get("attitude/theta-rad"),
                                                      s.get("attitude/phi-rad")]
    else:
        theta0 = gamma + math.radians(spec.theta_guess_deg)
        s.write_flight_condition(vt_fps=vt, gamma_rad=gamma, psi_rad=psi, theta_rad=theta0,
                                 phi_rad=0.0, alt_ft=fp.alt_ft)
        z0 = [s.get(c.guess_property) if c.guess_property else c.guess for c in controls]
        z0 += [theta0, 0.0]
    z0 = np.clip(np.array(z0, dtype=float), lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    try:
        with captured_output():
            sol = least_squares(residual, z0, bounds=(lo, hi), x_scale=0.1, xtol=1e-14, ftol=1e-14,
                                gtol=1e-14, max_nfev=400)
    except ValueError as exc:  # SciPy's "Residuals are not finite": the model returned NaN accelerations
        return False, f"the least-squares trim stopped: the model's accelerations are not finite ({exc})"[:200]
    apply(sol.x)
    worst = _worst(_measure(s))
    if worst <= tol:
        return True, ""
    names = [c.property for c in controls] + ["theta", "phi"]
    at_limit = []
    for name, value, a, b in zip(names, sol.x, lo, hi, strict=True):
        span = b - a
        if value <= a + 1e-6 * span or value >= b - 1e-6 * span:
            side, bound = ("lower", a) if value <= a + 1e-6 * span else ("upper", b)
            if name in ("theta", "phi"):
                at_limit.append(f"{name} at its {side} limit {math.degrees(bound):g} deg")
            else:
                at_limit.append(f"{name} at its {side} limit {bound:g}")
    limit_text = ("; at limit: " + ", ".join(at_limit)) if at_limit else "; no control at a limit"
    return False, f"least squares stopped with residual {worst:.3g} ({sol.message}){limit_text}"


def _measure(session: Session) -> dict[str, float]:
    d = session.body_derivatives()
    return {f"{k}dot": d[k] for k in _RESIDUAL_STATES}


def _worst(residuals: Mapping[str, float]) -> float:
    return max(abs(v) for v in residuals.values())


def _describe_worst(residuals: Mapping[str, float]) -> str:
    key = max(residuals, key=lambda k: abs(residuals[k]))
    return f"|{key}| = {abs(residuals[key]):.3g} {RESIDUAL_UNITS[key]}"


def _conditions(session: Session) -> dict[str, float]:
    props = {
        "vt_fps": "velocities/vt-fps",
        "vc_kts": "velocities/vc-kts",
        "mach": "velocities/mach",
        "alpha_rad": "aero/alpha-rad",
        "beta_rad": "aero/beta-rad",
        "gamma_rad": "flight-path/gamma-rad",
        "qbar_psf": "aero/qbar-psf",
        "altitude_ft": "position/h-sl-ft",
        "wingspan_ft": "metrics/bw-ft",
    }
    return {k: session.get(p) for k, p in props.items()}


def load_trim_point(data: Mapping[str, Any]) -> TrimPoint:
    """Rebuild a :class:`TrimPoint` from :meth:`TrimPoint.to_dict` output."""
    return TrimPoint(
        aircraft=data["aircraft"], model=data["model"],
        flight_point=parse_flight_point(data["flight_point"]), fcs=data["fcs"],
        dt_s=float(data["dt_s"]), properties=dict(data["properties"]), state=dict(data["state"]),
        controls=dict(data["controls"]), inputs=dict(data["inputs"]), outputs=dict(data["outputs"]),
        residuals=dict(data["residuals"]), method=data["method"],
        conditions=dict(data.get("conditions", {})), wall_time_s=float(data.get("wall_time_s", 0.0)),
        aircraft_path=str(data.get("aircraft_path", "")),
    )

