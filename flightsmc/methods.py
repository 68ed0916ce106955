"""The one registry of design methods: what each takes, designs, flies, exports, and when ``auto`` picks it.

Every consumer (the ``design`` command, the scenarios, the campaigns, the JSBSim export, the
analysis's recommendation) reads :data:`METHODS`; adding a method is one module with an options
dataclass, a design function and a runtime law, plus one :class:`Method` entry here.

:func:`design` is the dispatcher: ``design(triple, method="auto", region="re_max=-1", delta=0.3)``. Every
design it returns has flown its own sampled loop (:func:`verified`): ``info["sampled"]`` and the margins at
the plant input in ``robustness`` (``disk_margin``, ``effectiveness_range``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from . import baseline
from .analysis import analyze
from .errors import DesignError
from .integral import parse_outputs, with_integral_action
from .margins import margins_of
from .requirements import Requirements, requirement_table
from .robust import PoleRegion
from .safe_io import expect
from .sampled import DEFAULT_CONTROLLER_HZ, check_design, design_loop, requirement_for, sampled_loop
from .smc import compensator, model_following, observer, static
from .smcdesign import SMCDesign, register_law
from .triple import DesignTriple

__all__ = ["Method", "METHODS", "method", "design", "names", "verified"]


@dataclass(frozen=True)
class Method:
    """One design method.

    Attributes
    ----------
    name : str
        As in ``design.json``'s ``method``.
    summary : str
        One line: what it is and where in the thesis.
    options : type
        Its frozen options dataclass (keyword options of :func:`design` are its fields).
    designer : callable
        ``designer(triple, options) -> SMCDesign``.
    law : callable
        ``law(triple, matrices, gains)``: the runtime law of a design (see :mod:`flightsmc.smc.laws`).
    exports : str or None
        ``None`` when :mod:`flightsmc.flight.jsbsim_export` writes it as a JSBSim ``<system>``;
        otherwise why it does not.
    auto : str
        When ``method="auto"`` picks it (the analysis's recommendation), or that it never does.
    nested : str or None
        Name of a nested options field that takes the options the method does not take itself
        (model following passes ``region``, ``delta`` ... to its static surface design).
    integral : str or None
        ``None`` when :func:`design`'s ``integral`` (integral action, :mod:`flightsmc.integral`)
        applies to it; otherwise why not. A method whose options have an ``integral`` field takes it
        itself (``lqi``).
    baseline : bool
        One of the baselines every sliding-mode design is compared with (flown with the same requirements and
        tuner where a scenario states them, :meth:`flightsmc.scenario.ScenarioSpec.options`).
    states_requirements : bool
        Whether the method's ``output_scale``, ``turbulence`` and ``limit_sigmas`` options state the requirements
        it is held to when none are given (:func:`design`); model following's ``output_scale`` is a shaping scale.
    """

    name: str
    summary: str
    options: type
    designer: Callable[[DesignTriple, Any], SMCDesign]
    law: Callable[..., Any]
    exports: str | None
    auto: str
    nested: str | None = None
    integral: str | None = None
    baseline: bool = False
    states_requirements: bool = True

    def option_names(self) -> set[str]:
        """The keyword options :func:`design` accepts for this method."""
        own = {f.name for f in dataclasses.fields(self.options)}
        if self.nested is None:
            return own
        inner = next(f for f in dataclasses.fields(self.options) if f.name == self.nested)
        default = inner.default_factory() if inner.default_factory is not dataclasses.MISSING else inner.default
        return (own - {self.nested}) | {f.name for f in dataclasses.fields(type(default))}

    def make_options(self, given: Mapping[str, Any]) -> Any:
        """The options dataclass from keyword options (nested ones routed to the nested field).

        Raises
        ------
        DesignError
            On an option the method does not take (naming those it takes).
        """
        unknown = sorted(set(given) - self.option_names())
        if unknown:
            raise DesignError(f"method {self.name!r} takes no option(s) {unknown}; it takes "
                              f"{sorted(self.option_names())}")
        own = {f.name for f in dataclasses.fields(self.options)}
        top = {k: v for k, v in given.items() if k in own}
        rest = {k: v for k, v in given.items() if k not in own}
        if rest:
            base = self.options(**top)
            top[self.nested] = dataclasses.replace(getattr(base, self.nested), **rest)
        return self.options(**top)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("static", "Ch. 4: robust normal-matrix surface F = F2[K I]T_o^T and reaching gain N (eq. 4.76-4.81)",
               static.StaticOptions, static.design_static, static.runtime_law, None,
               "stable zeros and Kimura-Davison holds on the working triple"),
        Method("compensator", "Ch. 5: compensator x_c' = H x_c + D y of the smallest order restoring Kimura-Davison",
               compensator.CompensatorOptions, compensator.design_compensator, compensator.runtime_law, None,
               "stable zeros, Kimura-Davison fails"),
        Method("observer", "Ch. 6: observer-based compensator with the uncertainty distribution K",
               observer.ObserverOptions, observer.design_observer, observer.runtime_law, None,
               "zeros outside the open left half plane, or 0 < rank(CB) < m"),
        Method("model_following", "Ch. 7: error SMC on an H-infinity loop-shaped ideal model",
               model_following.ModelFollowingOptions, model_following.design_model_following,
               model_following.runtime_law,
               "model_following designs are not exported in this version: export the regulating design "
               "(static, compensator or observer); the exported system follows its own ideal model",
               "never (ask for it by name)", nested="static", states_requirements=False,
               integral="model_following integrates the errors already (W1 = diag(g (s + a)/s), §7.3.2); "
                        "--integral applies to static, compensator and observer"),
        Method("lqg", "baseline: discrete LQR (Bryson weights, flight-tuned on request) + Kalman filter fed the "
               "applied input (python-control)",
               baseline.LQGOptions, baseline.design_lqg, baseline.lqg_law,
               "lqg designs are not exported in this version; fly them with --controller python",
               "never (the baseline every sliding-mode design is compared with)", baseline=True,
               integral="the LQG baseline with integral action is --method lqi (--integral names its integrals)"),
        Method("lqi", "baseline: lqg with integrators on chosen outputs, back-calculation anti-windup",
               baseline.LQIOptions, baseline.design_lqi, baseline.lqi_law,
               "lqi designs are not exported in this version; fly them with --controller python",
               "never (the baseline every sliding-mode design is compared with)", baseline=True),
    )
}
for _m in METHODS.values():
    register_law(_m.name, _m.law)


def names() -> tuple[str, ...]:
    """The registered method names, in registry order."""
    return tuple(METHODS)


def method(name: str) -> Method:
    """The registry entry of ``name``.

    Raises
    ------
    DesignError
        If no method has that name.
    """
    try:
        return METHODS[name]
    except KeyError:
        raise DesignError(f"method must be one of auto, {', '.join(METHODS)}; got {name!r}") from None


#: Largest state dimension a design accepts (the thesis's and the catalogue's models have at most 15 states).
MAX_DESIGN_STATES = 60


#: The requirement options of a flight-tuned method (:class:`~flightsmc.requirements.Requirements`): for it,
#: ``output_scale`` is each output's acceptable RMS (for the baselines it is Bryson's scale, for model following
#: a shaping scale).
_REQUIREMENT_OPTIONS = ("output_scale", "turbulence", "limit_sigmas", "decay_rate", "manoeuvre")


def design(triple: DesignTriple, method_name: str = "auto", *, region: str | PoleRegion | None = None,
           compensator_order: int | None = None, integral: str | Sequence[str] | None = None,
           requirements: Requirements | None = None, **options: Any) -> SMCDesign:
    """Design for ``triple`` with a method by name (``auto``: the analysis's recommendation).

    ``region`` is a :class:`~flightsmc.robust.PoleRegion` or its text (``re_max=-0.5,abs_max=20``);
    ``compensator_order`` asks for a compensator of that order (and implies ``compensator`` under
    ``auto`` where the static design would do); ``integral`` (``"theta,V"`` or names) adds integral
    action on those outputs: the method designs on the triple augmented with their integrals
    (:func:`~flightsmc.integral.with_integral_action`; ``lqi`` takes them as its own option); other
    keyword options go to the method's options dataclass (``None`` values are left at their defaults).

    ``requirements`` (:class:`~flightsmc.requirements.Requirements`) is what the design is held to and reported
    against (``info["requirements"]``); a flight-tuned design (static, compensator, observer; a baseline with
    ``flight_tuning=True``) is also tuned for its acceptable RMS, turbulence, kσ, decay rate and manoeuvre where no
    option names them (the plant set of its flight points is linearised by :func:`flightsmc.scenario.design_for`).
    Default: the requirements the options state (``output_scale``, ``turbulence``, ``limit_sigmas``,
    ``decay_rate``, ``manoeuvre``; for the baselines ``output_scale`` is also their Bryson scale), except model
    following's (:attr:`Method.states_requirements`), else the defaults.

    Raises
    ------
    StructureError, RegionError, DesignError
        From the chosen design; an option the method does not take; ``auto`` on a triple no
        method can handle; integral action on a method that does not take it or on bad outputs.
    """
    expect(triple, DesignTriple, "triple", DesignError, hint="load one with load_triple or flightsmc.linearize")
    if triple.n > MAX_DESIGN_STATES:
        raise DesignError(f"the triple has {triple.n} states; the designs are for models of at most "
                          f"{MAX_DESIGN_STATES} (their searches grow as n^3 to n^6): reduce the model first "
                          "(residualise fast modes, or balanced truncation)")
    name = method_name
    if name == "auto":
        an = analyze(triple)
        name = "compensator" if compensator_order is not None and an.method == "static" else an.method
        if name == "none":
            raise DesignError(f"no design method applies: {an.reason}")
    entry = method(name)
    given = {k: v for k, v in options.items() if v is not None}
    if region is not None and region != "":
        given["region"] = PoleRegion.parse(region) if isinstance(region, str) else region
    if compensator_order is not None:
        if name != "compensator":
            raise DesignError(f"--compensator-order applies to method 'compensator', not {name!r}")
        given["order"] = compensator_order
    outputs = parse_outputs(integral)
    own_integral = "integral" in entry.option_names()
    if outputs and own_integral:
        given["integral"] = outputs
    elif outputs and entry.integral is not None:
        raise DesignError(f"--integral with method {name!r}: {entry.integral}")
    if requirements is not None:
        expect(requirements, Requirements, "requirements", DesignError, hint="a flightsmc.requirements.Requirements")
    opts = entry.make_options(given)  # the options' own checks first: their messages name the option
    if requirements is not None and entry.states_requirements and getattr(opts, "flight_tuning", False):
        stated = requirements.tuning_options()
        fill = {k: stated[k] for k in _REQUIREMENT_OPTIONS if k in stated and k not in given}
        if fill:  # a flight-tuned design is tuned for the requirements it is held to
            given = given | fill
            opts = entry.make_options(given)
    req = requirements or (Requirements.from_options(given) if entry.states_requirements else Requirements())
    # None options are left at their defaults, so a design from here always has a rate to fly at.
    hz = getattr(opts, "controller_hz", None) or DEFAULT_CONTROLLER_HZ
    plants = tuple(getattr(opts, "tuning_plants", ()) or ())
    if outputs and not own_integral:
        return verified(with_integral_action(entry.designer, triple, outputs, opts), hz, req, plants=plants)
    return verified(entry.designer(triple, opts), hz, req, plants=plants)


def plant_set_rows(design: SMCDesign, plants: Sequence[DesignTriple], hz: float, req: Requirements
                   ) -> list[dict[str, Any]]:
    """The requirement table of ``design``'s law on each other plant of its plant set (the same channel at another
    flight point or with actuator lags), each row named ``<requirement> at <plant>`` and reported, not enforced
    (``hard`` False): the tuning held the law to them there, the design point's rows decide."""
    rows: list[dict[str, Any]] = []
    for plant in plants:
        op = plant.operating_point if isinstance(plant.operating_point, Mapping) else {}
        lags = op.get("actuator_lags_s")
        where = str(op.get("flight_point", "another plant")) + (
            " with lags " + ", ".join(f"{k} {v:g} s" for k, v in lags.items()) if lags else "")
        loop = sampled_loop(plant, design.law(), hz)
        sampled = check_design(design, hz, loop=loop)
        robustness = margins_of(loop, requirement_for(design, hz)).robustness() if sampled["ok"] else {}
        table = requirement_table(plant, loop, sampled, robustness, req) if sampled["ok"] else [
            {"requirement": f"sampled loop decay at {hz:g} Hz", "value": float(sampled["decay_rate"]),
             "bound": float(sampled["min_decay"]), "unit": "1/s", "met": False,
             "text": f"the sampled loop decays at {sampled['decay_rate']:.4g} 1/s"}]
        rows += [r | {"requirement": f"{r['requirement']} at {where}", "text": f"at {where}: {r['text']}",
                      "hard": False, "plant": where} for r in table]
    return rows


def verified(design: SMCDesign, hz: float, requirements: Requirements | None = None, *,
             plants: Sequence[DesignTriple] = ()) -> SMCDesign:
    """``design`` with its sampled loop at ``hz`` checked and its margins at the plant input added.

    The loop is the design's runtime law on its plant as the runners step it (:mod:`flightsmc.sampled`);
    ``info["sampled"]`` gets :func:`~flightsmc.sampled.check_design`, ``robustness`` the ``disk_margin`` and
    ``effectiveness_range`` of :mod:`flightsmc.margins`, ``info["requirements"]`` each of ``requirements``
    (default :class:`~flightsmc.requirements.Requirements`) with its figure and ``met``
    (:func:`~flightsmc.requirements.requirement_table`), then the same on each of ``plants``, the other plants of
    the plant set (:func:`plant_set_rows`), and ``info["requirements_stated"]`` the requirements.

    Raises
    ------
    DesignError
        If the sampled loop does not meet its requirement (ρ, the rate and what to try).
    """
    loop = design_loop(design, hz)
    sampled = check_design(design, hz, loop=loop)
    if not sampled["ok"]:
        rate = sampled["decay_rate"]
        slowest = f"grows at {-rate:.4g} 1/s" if rate < 0 else f"decays at only {rate:.4g} 1/s"
        raise DesignError(
            f"the {design.method} design does not fly at controller_hz={hz:g} Hz: its sampled loop (plant held "
            f"over T = {1e3 / hz:.4g} ms, law inside its boundary layer as the runner steps it) has spectral radius "
            f"{sampled['spectral_radius']:.6g} > {sampled['bound']:.6g} (every mode must decay at >= "
            f"{sampled['min_decay']:g} 1/s); its slowest mode {slowest}. Try a higher controller_hz (--controller-hz), "
            "a lower max_pole, a larger delta, or regions closer to the origin (abs_max)"
        )
    margins = margins_of(loop, requirement_for(design, hz))
    robustness = {**design.robustness, **margins.robustness()}
    req = requirements or Requirements()
    rows = requirement_table(design.plant, loop, sampled, robustness, req) + plant_set_rows(design, plants, hz, req)
    return dataclasses.replace(design, info={**design.info, "sampled": sampled, "requirements": rows,
                                             "requirements_stated": req.to_dict()},
                               robustness=robustness)
