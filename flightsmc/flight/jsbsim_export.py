"""Export a designed controller as a JSBSim ``<system>`` that flies inside JSBSim itself.

The exported system computes, in JSBSim's own flight-control loop, the same law the Python runner
(:mod:`flightsmc.flight.closed_loop`) computes: the sliding-mode law in deviation coordinates
about a trim, model following of the output error through a discrete ideal model (thesis §7.3.1),
and each input's rate and position limits. Everything is arithmetic on properties, written as
``<fcs_function>`` components. The law itself is its straight-line program
(:mod:`flightsmc.straight_line`: sums of products with the matrices as literals, ``sqrt`` for
the norms), the very program the Python runner executes as generated Python, with the same
operations in the same order; its states (compensator, observer, integrals) and the ideal model's
are discrete and updated once per controller period, as the Python zero-order-hold stepping does::

    target = y0 + C x_m,  base = u0 + L_x x_m + L_r r      reference block (eq. 7.2, 7.4)
    e   = target - scale * y                 output error y_m - (scale y - y0); a complementary-filtered
                                             airspeed enters as its estimate V_i + d (P/cf/<output>/*)
    u_e, s = law(e, x_c)                     static (eq. 4.76), compensator (eq. 5.20), observer
                                             (eq. 6.10, 6.14, 6.22), each with integral action (z in x_c)
    u   = min(max(base - u_e, u_prev - R T, lo), u_prev + R T, hi)   written to the input properties
    x_c <- x_c + (T/2)(k1 + k2)              Heun step with e held: k1 = x_c'(e, x_c), k2 = x_c'(e, x_c + T k1)
    z   <- z + (T/T_t) G_z^+ excess          anti-windup of integral action, excess = (base - u_e) - u
    x_m <- Phi x_m + Gamma r                 exact ZOH step of the ideal model

Properties (prefix ``P``, default ``flightsmc/<channel>``): ``P/enable`` (0/1, default 0:
switched out, the system writes nothing and its states hold), ``P/trim/y0/<output>`` and
``P/trim/u0/<input>`` (the trim the deviations are taken about: the design's unless given),
``P/ref/<output>`` (the pilot's demand on each tracked output, a deviation in that output's unit);
computed: ``P/target/<output>``, ``P/base/<input>`` (plain properties holding the trim when the
system has no ideal model: a host may then write the ideal trajectory there itself),
``P/e/<output>``, ``P/s<i>``, ``P/ue/<input>``, ``P/cmd/<input>``, ``P/excess/<input>`` (a law with
anti-windup), the law's intermediates ``P/law/*``, ``P/xm<i>``, ``P/xc<i>`` (write 0 to the states to
reset them, and 0 to ``P/cf/<output>/primed`` to restart a complementary filter).

Timing. The law channel runs once every ``frames`` JSBSim frames (``P/phase`` counts frames
while enabled; the law runs on the first frame of each period) and writes the commands before the
model's own flight control system runs in that frame (JSBSim loads every ``<system>`` before the
``<flight_control>``). With ``sampling="frame_end"`` (default) it reads every measurement as it
was at the end of the previous frame, as a host that calls ``run()`` and then reads properties
does (the Python runner): properties the propagator owns (body rates, attitude, position, ...)
are read from a copy taken each frame (``P/sample/<output>``), since in JSBSim 1.3 the FCS runs
after the propagator of its frame but before the auxiliary computations (airspeed, alpha, load
factor), which therefore already hold their previous-frame values. ``sampling="fcs"`` reads the
properties as the FCS sees them (fresher body rates and attitude, one frame less latency).

Not exported: the methods whose registry entry says why (:data:`flightsmc.methods.METHODS`), sensor noise, bias,
actuator lag and effectiveness.

One module of about 600 lines: every part (law, reference block, limits, complementary filters) writes
components of the one ``<system>`` through the same property names and program inlining. The JSBSim root
that loads a system is :mod:`flightsmc.flight.jsbsim_root`'s.
"""

from __future__ import annotations

import dataclasses
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DesignError
from ..methods import method
from ..safe_io import controller_frames
from ..smc.laws import StaticSMCLaw
from ..smcdesign import SMCDesign
from ..straight_line import (
    Expr,
    IfLe,
    Lin,
    Max,
    Prod,
    Program,
    Quot,
    Sqrt,
    clipped_program,
    has_stage,
    inlined,
    names_in,
    period_program,
)
from .aircraft import Aircraft, load_aircraft

__all__ = [
    "SAMPLINGS",
    "safe_property_name",
    "ExportedSystem",
    "system_xml",
    "export_system",
    "xml_expr",
]

#: Property prefixes JSBSim's propagator owns: at the FCS of a frame they already hold this
#: frame's values (the rest, e.g. ``velocities/vt-fps``, ``aero/*``, ``accelerations/*``, are
#: computed after the FCS and still hold the previous frame's).
_PROPAGATE_OWNED = re.compile(
    r"^(velocities/[uvw]-fps|velocities/[pqr]-rad_sec|velocities/v-(north|east|down)-fps|"
    r"velocities/h-dot-fps|attitude/|position/)"
)

SAMPLINGS = ("frame_end", "fcs")

#: Top-level property folders JSBSim's own models write: an exported law never writes inside them.
JSBSIM_NAMESPACES = frozenset({
    "accelerations", "aero", "atmosphere", "attitude", "external_reactions", "fcs", "flight-path", "forces",
    "gear", "ic", "inertia", "metrics", "moments", "position", "propulsion", "simulation", "velocities",
})


_COMMENT_UNSAFE = re.compile(r"[^A-Za-z0-9 _.,=:;+()/*#@%-]")


def _comment_text(value: Any) -> str:
    """``value`` as text safe inside an XML comment: characters outside a small set become ``_`` (no
    ``<``, ``>``, ``&``, quotes or control characters) and ``--`` is broken up, so that nothing a file
    says can end the comment or declare anything (a DOCTYPE, an entity) in the exported document."""
    text = _COMMENT_UNSAFE.sub("_", str(value))[:500]
    while "--" in text:
        text = text.replace("--", "-_-")
    return text


def _num(x: float) -> str:
    return repr(float(x))


def safe_property_name(name: str) -> str:
    """``name`` as one JSBSim property path component (starts with a letter or '_')."""
    name = re.sub(r"[^A-Za-z0-9_-]", "_", name)
    return name if re.match(r"[A-Za-z_]", name) else "_" + name


def _lin(terms: Sequence[tuple[float, str]], const: float = 0.0) -> str:
    """Function XML for ``Σ coef * prop + const`` on property names (zero coefficients dropped, unit
    ones written without a product)."""
    return xml_expr(Program.lin(terms, const), str)


def xml_expr(e: Expr, prop: Callable[[str], str]) -> str:
    """JSBSim function XML of a straight-line expression (:mod:`flightsmc.straight_line`): the same
    operations in the same order as its Python source (``<difference>``, ``<product>`` fold left to right;
    a :class:`Lin` is a ``<difference>`` of its terms, the later ones negated)."""
    if isinstance(e, str):
        return f"<p>{prop(e)}</p>"
    if isinstance(e, float):
        return f"<v>{_num(e)}</v>"
    if isinstance(e, Lin):
        # a + c2 t2 + ... as <difference>a (-c2) t2 ...</difference>: a - (-(c2 t2)) rounds as a + c2 t2 and
        # negating a coefficient or a property is exact, so the result is bit for bit the sum's; but JSBSim
        # 1.3's <sum> and <product> copy a reference-counted pointer per argument and <difference> does not
        # (FGFunction.cpp), which makes a long sum ~30 % dearer.
        parts = [_term(coef, t, prop, negate=p > 0) for p, (coef, t) in enumerate(e.terms)]
        if e.const != 0.0:
            parts.append(f"<v>{_num(-e.const if parts else e.const)}</v>")
        return parts[0] if len(parts) == 1 else "<difference>" + "".join(parts) + "</difference>"
    if isinstance(e, Prod):
        return "<product>" + "".join(xml_expr(f, prop) for f in e.factors) + "</product>"
    if isinstance(e, Quot):
        return f"<quotient>{xml_expr(e.num, prop)}{xml_expr(e.den, prop)}</quotient>"
    if isinstance(e, Sqrt):
        return f"<sqrt>{xml_expr(e.arg, prop)}</sqrt>"
    if isinstance(e, Max):
        return "<max>" + "".join(xml_expr(a, prop) for a in e.args) + "</max>"
    if isinstance(e, IfLe):
        return (f"<ifthen><le>{xml_expr(e.a, prop)}{xml_expr(e.b, prop)}</le>{xml_expr(e.then, prop)}"
                f"{xml_expr(e.other, prop)}</ifthen>")
    raise DesignError(f"internal error: not a straight-line expression: {e!r}")  # pragma: no cover


def _term(coef: float, t: Expr, prop: Callable[[str], str], *, negate: bool) -> str:
    """Function XML of ``coef * t``, or of ``-(coef * t)`` with ``negate`` (a term after the first of a
    :class:`Lin`, subtracted by ``<difference>``): a unit coefficient writes no product, and JSBSim reads
    ``-x`` exactly (the property's sign)."""
    c = -coef if negate else coef
    if isinstance(t, Lin) and c == -1.0:  # -(a - b) is (-a) - (-b) exactly (rounding is symmetric)
        t, c = Lin(tuple((-k, x) for k, x in t.terms), -t.const), 1.0
    if isinstance(t, Prod) and c == -1.0 and isinstance(t.factors[0], (str, float)):  # -(a b) is (-a) b exactly
        first = t.factors[0]
        head = f"<p>-{prop(first)}</p>" if isinstance(first, str) else f"<v>{_num(-first)}</v>"
        return "<product>" + head + "".join(xml_expr(f, prop) for f in t.factors[1:]) + "</product>"
    if isinstance(t, str) and c in (1.0, -1.0):
        return f"<p>{'-' if c < 0 else ''}{prop(t)}</p>"
    body = xml_expr(t, prop)
    return body if c == 1.0 else f"<product><v>{_num(c)}</v>{body}</product>"


def _property_namer(base: str, inputs: Mapping[str, str], rename: Mapping[str, str]) -> Callable[[str], str]:
    """Property of a program variable: an input's own, a renamed output's, else ``base/<name>``."""
    def prop(name: str) -> str:
        return inputs.get(name) or rename.get(name) or f"{base}/{name}"
    return prop


def _program_components(assignments: Sequence[tuple[str, Expr]], prop: Callable[[str], str]) -> list[str]:
    """One ``<fcs_function>`` per assignment, in order."""
    return [_function(prop(name), xml_expr(e, prop)) for name, e in assignments]


def _in_place(order: Sequence[tuple[str, Expr]], x_next: Sequence[Expr], final: Sequence[Expr]) -> dict[str, int]:
    """The names of ``order`` (assignments in execution order) that can be written straight into state ``i``'s
    property: each of x_i's successors (its next state, then the anti-windup's) once no later assignment reads
    x_i or an earlier successor."""
    later: list[set[str]] = [set() for _ in range(len(order) + 1)]
    for p in range(len(order) - 1, -1, -1):
        later[p] = later[p + 1] | names_in(order[p][1])
    at = {name: p for p, (name, _) in enumerate(order)}
    found = {}
    for i, chain in enumerate(zip(x_next, final, strict=True)):
        held = {f"x{i}"}
        for n in dict.fromkeys(chain):  # the next state, then the hook's (when it differs)
            if not isinstance(n, str) or n not in at or held & later[at[n] + 1]:
                break
            found[n] = i
            held.add(n)
    return found


def _name_of(e: Expr) -> str:
    if not isinstance(e, str):  # pragma: no cover - next states are always assigned names or the state itself
        raise DesignError(f"internal error: a next state is not a variable: {e!r}")
    return e


def _function(name: str, body: str, outputs: Sequence[str] = ()) -> str:
    outs = "".join(f"\n   <output>{o}</output>" for o in outputs)
    return f'  <fcs_function name="{name}">\n   <function>{body}</function>{outs}\n  </fcs_function>'


@dataclass(frozen=True)
class ExportedSystem:
    """A generated JSBSim system and the names a host needs to drive it.

    Attributes
    ----------
    xml : str
        The ``<system>`` document.
    name : str
        System (and file stem) name.
    prefix : str
        Property prefix ``P``.
    enable : str
        ``P/enable``: 1 switches the controller in.
    frames : int
        JSBSim frames per controller period; ``period_s`` = frames * dt.
    period_s : float
    inputs, outputs : tuple of str
    tracked : tuple of str
        Outputs with a reference property ``P/ref/<name>`` (empty without an ideal model).
    props : dict of str to str or list
        ``s``, ``cmd``, ``ue``, ``e``, ``xm``, ``xc``, ``ref``, ``y0``, ``u0``, ``target``, ``base``
        (and ``excess`` for a law with anti-windup): the property names, in signal order;
        ``sample`` {key: end-of-frame copy}, ``complementary`` {output: {part: property}}.
    ideal_model : object or None
        The :class:`~flightsmc.ideal_model.IdealModel` compiled in.
    sampling : str
    complementary : dict of str to float
        The complementary airspeed filters compiled in (output -> crossover [rad/s]).
    """

    xml: str
    name: str
    prefix: str
    enable: str
    frames: int
    period_s: float
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    tracked: tuple[str, ...]
    props: Mapping[str, Any] = field(default_factory=dict)
    ideal_model: Any = None
    sampling: str = "frame_end"
    complementary: Mapping[str, float] = field(default_factory=dict)

    def write(self, path: str | Path) -> Path:
        """Write :attr:`xml` to ``path`` atomically (parents created)."""
        from ..safe_io import atomic_write

        return atomic_write(path, self.xml, "system XML", parents=True)


def _check_fits(design: SMCDesign, ac: Aircraft, channel: str) -> None:
    triple = design.plant  # without integral-action states and outputs
    op = triple.operating_point or {}
    ac.check_fits(triple, channel, DesignError)
    for key, size in (("u0", triple.m), ("y0", triple.p)):
        value = op.get(key)
        if value is None or len(value) != size or not all(math.isfinite(float(v)) for v in value):
            raise DesignError(f"triple.operating_point.{key} must list {size} finite numbers (one per "
                              f"{'input' if key == 'u0' else 'output'}), got {value!r}")


def _law_of(design: SMCDesign) -> Any:
    """The design's runtime law, checked for the XML: a method that exports, finite numbers, a
    bounded ρ and a boundary layer δ > 0."""
    refusal = method(design.method).exports
    if refusal is not None:
        raise DesignError(refusal)
    law = design.law()  # DesignError on a missing matrix or a wrong shape
    if not has_stage(law):
        raise DesignError(f"the {design.method} law has no straight-line form to export; fly it with "
                          "--controller python")
    for name, value in _numbers(law):
        if not np.all(np.isfinite(value)):
            raise DesignError(f"the runtime law's {name} has non-finite entries: check the design's matrices and gains")
    for part in _parts(law):
        if isinstance(part, StaticSMCLaw) and not part.k * part.K_g < 1.0:
            raise DesignError(f"k K_g = {part.k * part.K_g:.3g} >= 1: rho of eq. 4.80 is unbounded; lower gains.K_g")
    if not law.delta > 0:
        raise DesignError(f"gains.delta must be > 0 for the boundary layer of eq. 2.33, got {law.delta}")
    return law


def _parts(law: Any) -> list[Any]:
    """The law and the laws it wraps (``inner`` of integral action, ``static`` of a compensator)."""
    out = [law]
    for attr in ("inner", "static"):
        sub = getattr(law, attr, None)
        if sub is not None:
            out += _parts(sub)
    return out


def _numbers(law: Any) -> list[tuple[str, np.ndarray]]:
    """(name, array) of every matrix and gain of the law and the laws it wraps."""
    found = []
    for part in _parts(law):
        for f in dataclasses.fields(part):
            value = getattr(part, f.name)
            if isinstance(value, (np.ndarray, float, int)) and not isinstance(value, bool):
                found.append((f.name, np.asarray(value, dtype=float)))
    return found


def _dt_of(design: SMCDesign, ac: Aircraft, dt_s: float | None) -> float:
    dt = dt_s if dt_s is not None else design.triple.operating_point.get("dt_s", ac.dt_s)
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise DesignError(f"JSBSim dt must be > 0 s, got {dt}")
    return dt


def system_xml(design: SMCDesign, aircraft: str | Aircraft, channel: str, *, controller_hz: float | None = None,
               dt_s: float | None = None, u0: Sequence[float] | None = None, y0: Sequence[float] | None = None,
               ideal_model: Any = "lqr", tracked: Sequence[str] | None = None, prefix: str | None = None,
               sampling: str = "frame_end", complementary: Mapping[str, float] | None = None,
               anti_windup: bool = True, rate_mismatch_ok: bool = False) -> ExportedSystem:
    """The JSBSim ``<system>`` of a design (see the module docstring).

    Parameters
    ----------
    design : SMCDesign
        Designed on a triple linearised from ``aircraft``'s ``channel``.
    aircraft : str or Aircraft
    channel : str
    controller_hz : float, optional
        Controller rate (default: the rate the design was verified at, :attr:`SMCDesign.controller_hz`), a
        whole number of frames: the law runs every ``1 / (controller_hz dt)`` frames. Another rate is refused
        where the design's sampled loop fails its requirement
        (:func:`~flightsmc.flight.closed_loop.check_flown_rate`) unless ``rate_mismatch_ok``.
    dt_s : float, optional
        JSBSim time step the system will run at (default: the design's, else the catalogue's).
    u0, y0 : sequence of float, optional
        The trim the deviations are taken about (default: the design's operating point).
    ideal_model : "lqr", IdealModel or None
        ``"lqr"``: the reference the Python runner builds for commands on ``tracked``
        (:func:`~flightsmc.flight.closed_loop.default_ideal_model`: the LQR ideal model, inputs weighted by a
        quarter of their range, seen through the command lag); ``None``: regulation only.
    tracked : sequence of str, optional
        Outputs the reference commands (default: the first m outputs).
    prefix : str, optional
        Property prefix (default ``flightsmc/<channel>``).
    sampling : {"frame_end", "fcs"}
    complementary : mapping of output name to float, optional
        Airspeed outputs the law reads through the complementary filter of this crossover [rad/s]
        (:class:`~flightsmc.flight.closed_loop.ComplementaryAirspeed`); default: the design's own
        ``info["complementary"]``; ``{}``: none.
    anti_windup : bool
        Run the law's ``clipped`` hook (back-calculation of integral action) after the limits, as the
        Python runner does unless ``FlightConfig.anti_windup`` is off.

    Raises
    ------
    DesignError
        On a design that does not fit the aircraft or channel, wrong matrix sizes, an unsupported
        method, or invalid options.
    """
    from ..ideal_model import IdealModel

    ac = load_aircraft(aircraft)
    _check_fits(design, ac, channel)
    law = _law_of(design)
    triple = design.plant  # the signals flown; the law integrates any integral-action states itself
    if sampling not in SAMPLINGS:
        raise DesignError(f"sampling must be one of {list(SAMPLINGS)}, got {sampling!r}")
    dt = _dt_of(design, ac, dt_s)
    from .closed_loop import check_flown_rate

    if controller_hz is None:
        controller_hz = design.controller_hz
    frames = controller_frames(controller_hz, dt, DesignError)
    T = frames * dt
    check_flown_rate(design, 1.0 / T, mismatch_ok=rate_mismatch_ok)
    op = triple.operating_point
    u0 = [float(v) for v in (op["u0"] if u0 is None else u0)]
    y0 = [float(v) for v in (op["y0"] if y0 is None else y0)]
    if len(u0) != triple.m or len(y0) != triple.p or not all(math.isfinite(v) for v in u0 + y0):
        raise DesignError(f"u0 must have {triple.m} and y0 {triple.p} finite entries, got {u0} and {y0}")
    ch = ac.channel(channel)
    P = prefix or f"flightsmc/{safe_property_name(ch.name)}"
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*(/[A-Za-z_][A-Za-z0-9_-]*)*", P):
        raise DesignError(f"prefix {P!r} is not a JSBSim property path (letters, digits, '_', '-', '/')")
    if P.split("/")[0] in JSBSIM_NAMESPACES:
        raise DesignError(f"prefix {P!r} is inside JSBSim's own {P.split('/')[0]}/ properties, which its models "
                          f"write; choose a folder of your own, e.g. flightsmc/{safe_property_name(ch.name)}")

    model = None
    if ideal_model == "lqr":  # the Python runner's own reference for these outputs, command lag included
        from .closed_loop import default_ideal_model
        from .config import Command, FlightConfig

        tracked = tuple(triple.outputs[: triple.m]) if tracked is None else tuple(tracked)
        model = default_ideal_model(triple, FlightConfig(commands=tuple(Command(o) for o in tracked),
                                                         tracked=tracked), ac, tracked)
    elif isinstance(ideal_model, IdealModel):
        model = ideal_model
        if model.C.shape[0] != triple.p or model.L_x.shape[0] != triple.m:
            raise DesignError(f"the ideal model has {model.C.shape[0]} outputs and {model.L_x.shape[0]} inputs; "
                              f"the design's triple has p={triple.p}, m={triple.m}")
    elif ideal_model is not None:
        raise DesignError(f"ideal_model must be 'lqr', an IdealModel or None, got {ideal_model!r}")
    if complementary is None:
        complementary = dict(design.info.get("complementary") or {})
    program, law_u, law_s, x_next = period_program(law, T, [f"y{j}" for j in range(triple.p)],
                                                   [f"x{i}" for i in range(law.n_xc)])

    outs = [safe_property_name(n) for n in triple.outputs]
    ins = [safe_property_name(n) for n in triple.inputs]
    n_xc = law.n_xc
    m = triple.m
    props: dict[str, Any] = {
        "e": [f"{P}/e/{o}" for o in outs], "s": [f"{P}/s{i}" for i in range(len(law_s))],
        "ue": [f"{P}/ue/{n}" for n in ins], "cmd": [f"{P}/cmd/{n}" for n in ins],
        "xc": [f"{P}/xc{i}" for i in range(n_xc)],
        "y0": [f"{P}/trim/y0/{o}" for o in outs], "u0": [f"{P}/trim/u0/{n}" for n in ins],
        "target": [f"{P}/target/{o}" for o in outs], "base": [f"{P}/base/{n}" for n in ins],
        "xm": [], "ref": [], "sample": {}, "complementary": {},
    }
    decl: list[tuple[str, float]] = [(f"{P}/enable", 0.0), (f"{P}/phase", 0.0)]
    decl += list(zip(props["y0"], y0, strict=True)) + list(zip(props["u0"], u0, strict=True))
    decl += list(zip(props["target"], y0, strict=True)) + list(zip(props["base"], u0, strict=True))
    decl += [(x, 0.0) for x in props["xc"]]
    if model is not None:
        n_m = model.A_m.shape[0]  # the model may carry prefilter or command-lag states beyond the plant's
        props["xm"] = [f"{P}/xm{i}" for i in range(n_m)]
        props["ref"] = [f"{P}/ref/{safe_property_name(n)}" for n in model.tracked]
        decl += [(x, 0.0) for x in props["xm"] + props["ref"]]

    comps: list[str] = []
    # Reference block: target = y0 + y_m, base = u0 + L_x x_m + L_r r (eq. 7.2, 7.4). Without an
    # ideal model they are plain properties holding the trim, which a host may overwrite.
    if model is not None:
        nq = len(model.tracked)
        for i in range(triple.p):
            terms = [(1.0, props["y0"][i])] + [(model.C[i, j], props["xm"][j]) for j in range(n_m)]
            comps.append(_function(props["target"][i], _lin(terms)))
        for i in range(m):
            terms = [(1.0, props["u0"][i])] + [(model.L_x[i, j], props["xm"][j]) for j in range(n_m)]
            terms += [(model.L_r[i, j], props["ref"][j]) for j in range(nq)]
            comps.append(_function(props["base"][i], _lin(terms)))
    # Measurements: the property, or its end-of-previous-frame copy (sampler channel below).
    sampler: list[str] = []

    def measured(prop: str, key: str) -> str:
        if sampling == "frame_end" and _PROPAGATE_OWNED.match(prop):
            copy = f"{P}/sample/{key}"
            if key not in props["sample"]:
                props["sample"][key] = copy
                sampler.append(f'  <pure_gain name="{copy}">\n   <input>{prop}</input>\n   <gain>1.0</gain>\n'
                               '  </pure_gain>')
            return copy
        return prop

    scales = [ac.outputs[n].scale for n in triple.outputs]
    # e = target - scale y  (= y_m - (scale y - y0)); a complementary-filtered airspeed enters as its estimate.
    filtered = _complementary_components(triple, ac, P, complementary, T, measured, props, decl, comps)
    for i, name in enumerate(triple.outputs):
        y_i = filtered.get(name)
        y_term = (-1.0, y_i) if y_i is not None else (-scales[i], measured(ac.outputs[name].property, outs[i]))
        comps.append(_function(props["e"][i], _lin([(1.0, props["target"][i]), y_term])))
    # The law (stage a), its Heun step (stage b) and, after the limits, its anti-windup hook: one
    # straight-line program (flightsmc.straight_line), the one the Python runner executes.
    names = {**{f"y{j}": e for j, e in enumerate(props["e"])}, **{f"x{i}": x for i, x in enumerate(props["xc"])}}
    hook = (clipped_program(law, T, [_name_of(e) for e in x_next], [f"excess{i}" for i in range(m)])
            if n_xc and anti_windup else None)
    hook_prog, final = hook if hook is not None else (Program(), list(x_next))
    clash = {n for n, _ in hook_prog.assignments} & {n for n, _ in program.assignments}
    if clash:  # pragma: no cover - a bug in a law's straight-line form
        raise DesignError(f"internal error: the anti-windup program reuses the names {sorted(clash)}")
    step_live = inlined(program.live(law_u + law_s + x_next), law_u + law_s + x_next)
    hook_live = inlined(hook_prog.live(final), final)
    rename = {n: props["xc"][i] for n, i in _in_place(step_live + hook_live, x_next, final).items()}
    for outputs, targets in ((law_u, props["ue"]), (law_s, props["s"])):
        for e, target in zip(outputs, targets, strict=True):
            if isinstance(e, str) and e not in names and e not in rename:
                rename[e] = target
    if hook is not None:
        props["excess"] = [f"{P}/excess/{n}" for n in ins]
        names.update({f"excess{i}": x for i, x in enumerate(props["excess"])})
    prop = _property_namer(f"{P}/law", names, rename)
    comps += _program_components(step_live, prop)
    for outputs, targets in ((law_u, props["ue"]), (law_s, props["s"])):
        for e, target in zip(outputs, targets, strict=True):
            if not isinstance(e, str) or prop(e) != target:
                comps.append(_function(target, xml_expr(e, prop)))
    # u = min(max(base - u_e, u_prev - R T, lo), u_prev + R T, hi), u_prev the input as it stands.
    for i, name in enumerate(triple.inputs):
        spec = ac.inputs[name]
        prev, step = spec.property, spec.rate_limit * T
        body = (f"<min><max><difference><p>{props['base'][i]}</p><p>{props['ue'][i]}</p></difference>"
                f"<difference><p>{prev}</p><v>{_num(step)}</v></difference><v>{_num(spec.min)}</v></max>"
                f"<difference><p>{prev}</p><v>{_num(-step)}</v></difference><v>{_num(spec.max)}</v></min>")
        comps.append(_function(props["cmd"][i], body, spec.properties))
    # The anti-windup hook (excess = (base - u_e) - cmd, zero unless a limit clipped), then the states not
    # already written in place by the program (each next state replaces its state once nothing reads it).
    for i, excess in enumerate(props.get("excess", [])):
        comps.append(_function(excess, f"<difference><difference><p>{props['base'][i]}</p><p>{props['ue'][i]}</p>"
                                       f"</difference><p>{props['cmd'][i]}</p></difference>"))
    comps += _program_components(hook_live, prop)
    for i, e in enumerate(final):
        if prop(_name_of(e)) != props["xc"][i]:
            comps.append(_function(props["xc"][i], xml_expr(e, prop)))
    if model is not None:
        Phi, Gamma = model.discretise(T)
        comps += _discrete_update(props["xm"], Phi, Gamma, props["ref"], f"{P}/xm-next")

    name = f"flightsmc_{safe_property_name(ch.name)}"
    c = _comment_text  # text from files (the flight point, names) cannot end or extend the comment
    head = (f"<?xml version=\"1.0\"?>\n<!-- Generated by flightsmc export-jsbsim: {c(design.method)} sliding-mode "
            f"controller for {c(ac.name)} channel {c(ch.name)}\n     ({c(', '.join(triple.inputs))} <- "
            f"{c(', '.join(triple.outputs))}), designed at {c(op.get('flight_point', '?'))}; controller period "
            f"{T:.6g} s = {frames} frame(s) of {dt:.6g} s;\n     sampling {sampling}. Set {c(P)}/enable to 1 to "
            f"switch it in; {c(P)}/ref/* are the pilot's demands (deviations from trim). -->\n")
    lines = [head + f'<system name="{name}">']
    lines += [f'  <property value="{_num(val)}">{prop}</property>' for prop, val in decl]
    law_exec = f"{P}/enable"
    if frames > 1:
        # P/phase counts frames while enabled; the law runs when it is 1 (first frame of a period).
        lines.append(f'  <channel name="flightsmc clock" execute="{P}/enable">')
        if frames == 2:
            lines.append(_function(f"{P}/phase", f"<difference><v>1.0</v><p>{P}/phase</p></difference>"))
            law_exec = f"{P}/phase"
        else:
            lines.append(_function(f"{P}/phase", f"<mod><sum><p>{P}/phase</p><v>1.0</v></sum><v>{frames}.0</v></mod>"))
            lines.append(f'  <switch name="{P}/gate">\n   <default value="0"/>\n   <test value="1">\n'
                         f'    {P}/phase eq 1\n   </test>\n  </switch>')
            law_exec = f"{P}/gate"
        lines.append("  </channel>")
    lines.append(f'  <channel name="flightsmc law" execute="{law_exec}">')
    lines += comps
    lines.append("  </channel>")
    if sampler:
        lines.append('  <channel name="flightsmc end-of-frame samples">')
        lines += sampler
        lines.append("  </channel>")
    lines.append("</system>\n")
    xml = "\n".join(lines)
    try:
        root_element = ET.fromstring(xml.split("\n", 1)[1])
    except ET.ParseError as exc:  # pragma: no cover - a bug in this generator
        raise DesignError(f"internal error: the generated system is not well-formed XML ({exc})") from None
    if root_element.tag != "system" or "<!DOCTYPE" in xml or "<!ENTITY" in xml:  # pragma: no cover
        raise DesignError("internal error: the generated document declares a DOCTYPE or an entity")
    return ExportedSystem(xml=xml, name=name, prefix=P, enable=f"{P}/enable", frames=frames, period_s=T,
                          inputs=tuple(triple.inputs), outputs=tuple(triple.outputs),
                          tracked=() if model is None else tuple(model.tracked), props=props,
                          ideal_model=model, sampling=sampling,
                          complementary={k: float(v) for k, v in complementary.items()})


def _complementary_components(triple: Any, ac: Aircraft, P: str, spec: Mapping[str, float], T: float,
                               measured: Callable[[str, str], str], props: dict[str, Any],
                               decl: list[tuple[str, float]], comps: list[str]) -> dict[str, str]:
    """Components of the complementary airspeed filters of ``spec`` (output -> crossover [rad/s]), as
    :class:`~flightsmc.flight.closed_loop.ComplementaryAirspeed` steps them once a period::

        V_a = (scale y - y0) + y0,   V_i = |v_NED|,   d <- d + (1 - e^{-w T}) (V_a - V_i - d)  (d = V_a - V_i
        at the first period: ``P/cf/<out>/primed`` is 0 until then),   estimate = V_i + d

    Returns {output: the property of its estimate}, which the law reads instead of the air data.
    """
    from .bookkeeping import FLIGHT_PROPERTIES
    from .closed_loop import ComplementaryAirspeed

    found = {}
    for name, crossover in spec.items():
        f = ComplementaryAirspeed.for_output(triple, ac, name, float(crossover), T)  # SimulationError on a bad spec
        o = safe_property_name(name)
        cf = {k: f"{P}/cf/{o}/{k}" for k in ("airspeed", "inertial", "diff", "d", "primed", "estimate")}
        props["complementary"][name] = cf
        decl += [(cf["d"], 0.0), (cf["primed"], 0.0)]
        y_meas = measured(ac.outputs[name].property, o)
        y0 = props["y0"][f.index]
        dy = _lin([(ac.outputs[name].scale, y_meas), (-1.0, y0)])
        comps.append(_function(cf["airspeed"], f"<sum>{dy}<p>{y0}</p></sum>"))
        vel = [measured(FLIGHT_PROPERTIES[k], k) for k in ("vn", "ve", "vd")]
        comps.append(_function(cf["inertial"], "<sqrt><sum>" + "".join(f"<product><p>{v}</p><p>{v}</p></product>"
                                                                       for v in vel) + "</sum></sqrt>"))
        comps.append(_function(cf["diff"], f"<difference><p>{cf['airspeed']}</p><p>{cf['inertial']}</p></difference>"))
        step = f"<sum><p>{cf['d']}</p><product><v>{_num(f.gain)}</v><difference><p>{cf['diff']}</p><p>{cf['d']}</p>" \
               "</difference></product></sum>"
        comps.append(_function(cf["d"], f"<ifthen><p>{cf['primed']}</p>{step}<p>{cf['diff']}</p></ifthen>"))
        comps.append(_function(cf["primed"], "<v>1.0</v>"))
        comps.append(_function(cf["estimate"], f"<sum><p>{cf['inertial']}</p><p>{cf['d']}</p></sum>"))
        found[name] = cf["estimate"]
    return found


def _discrete_update(x: Sequence[str], Ad: np.ndarray, Bd: np.ndarray, w: Sequence[str], tmp: str) -> list[str]:
    """Components for x <- Ad x + Bd w: next values into ``tmp/<i>``, then copied (a state that
    depends only on itself is updated in place)."""
    comps = []
    n = len(x)
    in_place = n == 1
    targets = list(x) if in_place else [f"{tmp}{i}" for i in range(n)]
    for i in range(n):
        terms = list(zip(Ad[i], x, strict=True)) + list(zip(Bd[i], w, strict=True))
        comps.append(_function(targets[i], _lin(terms)))
    if not in_place:
        comps += [f'  <pure_gain name="{x[i]}">\n   <input>{targets[i]}</input>\n   <gain>1.0</gain>\n  </pure_gain>'
                  for i in range(n)]
    return comps


def export_system(design: SMCDesign, path: str | Path, aircraft: str | Aircraft, channel: str,
                  **options: Any) -> ExportedSystem:
    """Validate, generate and write the system (nothing is written when validation fails).

    ``options`` are those of :func:`system_xml`.
    """
    system = system_xml(design, aircraft, channel, **options)
    system.write(path)
    return system
