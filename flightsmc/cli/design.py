"""The ``flightsmc`` sub-commands of the design core (``analyze``, ``design``, ``simulate``)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..defaults import MAX_DURATION_S
from ..errors import SimulationError
from ..formatting import format_complex
from ..safe_io import StagedOutputs, cli_number, json_text

__all__ = ["register", "parse_vector", "design_triple", "design_report", "margin_lines", "requirement_lines",
           "MAX_DURATION_S", "MAX_STATE"]

#: Longest simulated or flown time accepted on the command line [s] (one hour).
#: Largest |x0_i| accepted for a linear simulation (deviation from trim, the state's unit).
MAX_STATE = 1e6


def parse_vector(text: str, name: str, *, limit: float = MAX_STATE) -> np.ndarray:
    """Parse ``"0.1,0.2,-1"`` into a float vector of finite entries with |x| <= ``limit``, or raise a
    SimulationError naming ``name``."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SimulationError(f"{name}: expected comma-separated numbers like 0.1,0.2, got {text!r}") from None
    if not values or not np.all(np.isfinite(values)) or max(abs(v) for v in values) > limit:
        raise SimulationError(f"{name}: expected finite comma-separated numbers with |x| <= {limit:g}, got {text!r}")
    return np.array(values)


def design_triple(triple, *, method: str = "auto", region: str | None = None,
                  compensator_order: int | None = None, **options):
    """Design for ``triple`` by method name: :func:`flightsmc.methods.design`."""
    from ..methods import design

    return design(triple, method, region=region, compensator_order=compensator_order, **options)


def _cmd_analyze(args: argparse.Namespace) -> int:
    from ..analysis import analyze
    from ..triple import load_triple

    triple = load_triple(args.triple)
    an = analyze(triple)
    if args.json:
        print(json_text(an.to_dict()), end="")
    else:
        print(an.summary())
    return 0


def _cmd_design(args: argparse.Namespace) -> int:
    from ..errors import DesignError
    from ..requirements import design_unmet
    from ..scenario import parse_assignments
    from ..triple import load_triple

    with StagedOutputs() as staged:
        staged.reserve(args.output, "-o")  # before the design work
        triple = load_triple(args.triple)
        design = design_triple(triple, method=args.method, region=args.region, alpha=args.alpha,
                               delta=args.delta, K_f=args.K_f, K_g=args.K_g, K_a=args.K_a, K_gamma=args.K_gamma,
                               max_pole=args.max_pole, rho_N=args.rho_N, compensator_order=args.compensator_order,
                               integral=args.integral, controller_hz=args.controller_hz,
                               turbulence=args.turbulence,
                               output_scale=parse_assignments(args.output_scale, "--output-scale") or None,
                               complementary=parse_assignments(args.complementary, "--complementary") or None,
                               sensor_noise=parse_assignments(args.sensor_noise, "--sensor-noise") or None,
                               limit_sigmas=args.limit_sigmas,
                               flight_tuning=False if args.no_flight_tuning else True if args.flight_tuning else None)
        for line in design_report(design):
            print(line)
        missed = design_unmet(design)
        if missed and not args.accept_unmet:
            more = f" (and {len(missed) - 1} more, listed above)" if len(missed) > 1 else ""
            raise DesignError(f"the {design.method} design is below its requirements: {missed[0]}{more}; nothing "
                              "written. Try another --method, --region or --controller-hz, or --accept-unmet to "
                              "write it with its unmet requirements recorded")
        design.save(staged.path(args.output))
    print(f"wrote {args.output}" + (f" (below its requirements: {len(missed)} unmet, recorded in the file)"
                                    if missed else ""))
    return 0


def design_report(design) -> list[str]:
    """What ``flightsmc design`` prints of a design: method, sliding poles, robustness, margins, tuning."""
    from ..margins import rms_shortfalls

    lines = [f"method: {design.method} - {design.info.get('reason', '')}"]
    if design.info.get("integral"):
        lines.append(f"integral action on {', '.join(design.info['integral'])} (designed on the augmented triple: "
                     f"{', '.join(design.triple.outputs)})")
    lines.append(f"sliding poles: {format_complex(design.sliding_poles, empty='none (no switching function)')}")
    measures = {k: v for k, v in design.robustness.items() if k not in ("disk_margin", "effectiveness_range")}
    if measures:
        lines.append("robustness of the sliding matrix: " + "  ".join(f"{k}={v:.4g}" for k, v in measures.items()))
    if "lambda_max_L" in design.info:
        lines.append(f"lambda_max(L(N)) = {design.info['lambda_max_L']:.4g}   ||N|| = {design.info['N_norm']:.4g}")
        if design.info.get("L_obstruction", 0.0) > 1e-9:
            lines.append(f"  no N gives L(N) <= 0 here: F C A does not vanish on ker C (relative size "
                         f"{design.info['L_obstruction']:.3g}, eq. 4.81); N trades lambda_max against ||N||")
    if design.info.get("closed_loop_poles"):
        cl = max(abs(complex(*p)) for p in design.info["closed_loop_poles"])
        lines.append(f"fastest closed-loop pole |lambda| = {cl:.4g} rad/s")
    lines += margin_lines(design)
    lines += requirement_lines(design)
    lines += [f"warning: {warning}" for warning in design.info.get("warnings", [])]
    tuning = design.info.get("flight_tuning")
    if tuning:
        rms = tuning["predicted"].get("rms", {})
        robust = tuning.get("robust_to_effectiveness", True) and tuning.get("cost") is not None
        over = (f", {tuning['cost']:.3g} over the effectiveness factors" if robust
                else ", nominal only: no design kept the degraded plant stable")
        lines.append(
            f"flight tuning for {tuning['predicted']['turbulence']} turbulence (nominal cost "
            f"{tuning['cost_initial']:.3g} -> {tuning.get('cost_nominal', tuning['cost_initial']):.3g}{over}); "
            "predicted RMS: " + ", ".join(f"{k} {v:.3g}" for k, v in rms.get("outputs", {}).items()) + "; inputs "
            + ", ".join(f"{k} {v:.3g} ({rms['input_rates'][k]:.3g}/s)" for k, v in rms.get("inputs", {}).items()))
        short = rms_shortfalls(design.info)
        lines.append("  acceptable RMS (--output-scale or its default): "
                     + ("met as predicted" if not short else "not met - " + "; ".join(short)))
    return lines


def margin_lines(design) -> list[str]:
    """The sampled-loop and plant-input margin block ``flightsmc design`` prints."""
    sampled, rob = design.info.get("sampled"), design.robustness
    if not sampled or "disk_margin" not in rob:
        return []
    lines = [f"sampled loop at {sampled['hz']:g} Hz: spectral radius {sampled['spectral_radius']:.6g} "
             f"(slowest mode decays at {sampled['decay_rate']:.4g} 1/s; required >= {sampled['min_decay']:g} 1/s)",
             "margins at the plant input (balanced disk, sampled loop; effectiveness = factor on the applied input):"]
    cap = rob["effectiveness_range"].get("cap", [None, None])

    def rng(lo_hi) -> str:
        lo, hi = lo_hi
        return (f"[{lo:.3g}{' (cap)' if lo == cap[0] else ''}, {hi:.3g}{' (cap)' if hi == cap[1] else ''}]")

    dm = rob["disk_margin"]
    per = rob["effectiveness_range"]["per_input"]
    for name, mg in dm["loop_at_a_time"].items():
        lines.append(f"  {name:<16} GM {mg['gain_db']:6.3g} dB  PM {mg['phase_deg']:6.3g} deg  "
                     f"effectiveness {rng(per[name])}")
    both = dm["simultaneous"]
    lines.append(f"  {'all at once':<16} GM {both['gain_db']:6.3g} dB  PM {both['phase_deg']:6.3g} deg  "
                 f"effectiveness {rng(rob['effectiveness_range']['common'])}")
    from ..requirements import Requirements, design_unmet

    req = design.info.get("requirements_stated") or Requirements().to_dict()
    lo, hi = req["effectiveness"]
    stated = (f"{req['gain_margin_db']:g} dB / {req['phase_margin_deg']:g} deg and effectiveness {lo:g}-{hi:g}")
    default = Requirements()
    head = ("MIL-F-9490D " if (req["gain_margin_db"], req["phase_margin_deg"]) == (default.gain_margin_db,
                                                                               default.phase_margin_deg) else "")
    missed = design_unmet(design)
    lines.append(f"  {head}{stated}: " + ("met" if not missed else "not met - " + "; ".join(missed)))
    return lines


def requirement_lines(design) -> list[str]:
    """The requirement table ``flightsmc design`` prints: each requirement, the design's figure, its bound and
    whether it is met (hard ones refuse the design; predicted ones are reported)."""
    rows = design.info.get("requirements") or []
    if not rows:
        return []

    def fig(v) -> str:
        return f"[{v[0]:.3g}, {v[1]:.3g}]" if isinstance(v, list) else f"{v:.4g}"

    width = max(len(r["requirement"]) for r in rows)
    lines = ["requirements (a hard one unmet refuses the design; a predicted one is reported):",
             f"  {'requirement':<{width}}  {'figure':>16}  {'bound':>14}  {'kind':<9}  met"]
    for r in rows:
        unit = f" {r['unit']}" if r["unit"] else ""
        lines.append(f"  {r['requirement']:<{width}}  {fig(r['value']) + unit:>16}  {fig(r['bound']) + unit:>14}  "
                     f"{'hard' if r['hard'] else 'predicted':<9}  {'yes' if r['met'] else 'NO'}")
    return lines


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..linear_sim import sampled_linear_run, simulate_linear
    from ..smcdesign import load_design
    from ..triple import load_triple

    with StagedOutputs() as staged:  # both outputs or neither, checked before the simulation
        staged.reserve(args.metrics, "--metrics")
        staged.reserve(args.rrd, "--rrd")
        design = load_design(args.design)
        plant = load_triple(args.plant) if args.plant else design.plant
        x0 = parse_vector(args.x0, "--x0") if args.x0 else np.ones(plant.n) * 0.1
        if args.controller_hz is None:
            run = simulate_linear(design.law(), plant, x0, duration=args.duration)
        else:
            run = sampled_linear_run(design.law(), plant, x0, hz=args.controller_hz, duration=args.duration)
            print(f"sampled at {args.controller_hz:g} Hz (zero-order hold); series at the sampling instants")
        m = run.metrics
        print(f"diverged: {m['diverged']}   ||y0|| = {m['y0_norm']:.4g}   ||y(T)|| = {m['y_final_norm']:.4g}")
        print(f"reach time into ||s|| <= delta: {m['reach_time_s']}   settling time: {m['settling_time_s']}")
        print(f"peak |u|: {m['u_peak']:.4g}")
        if args.rrd:
            from ..record import RunRecord, write_recording

            plant_name = Path(args.plant or args.design).name
            record = RunRecord(
                t=run.t, outputs={n: run.y[:, i] for i, n in enumerate(run.outputs)},
                inputs={n: run.u[:, i] for i, n in enumerate(run.inputs)}, s=run.s, delta=run.delta,
                events=_events(run), title=f"simulate · {design.method} · linear plant {plant_name}",
                units=plant.units, metrics=m,
                properties={"scenario": "simulate", "design": str(args.design), "plant": plant_name,
                            "method": design.method, "flight_point": plant.operating_point.get("flight_point"),
                            "aircraft": plant.operating_point.get("aircraft")},
            )
            write_recording(staged.path(args.rrd), record)
        if args.metrics:
            staged.write(args.metrics, json_text(m))
    for option, path in (("--metrics", args.metrics), ("--rrd", args.rrd)):
        if path:
            print(f"wrote {path}" + (f" (view with: rerun {path})" if option == "--rrd" else ""))
    return 1 if m["diverged"] else 0


def _events(run) -> list[tuple[float, str, str]]:
    m = run.metrics
    ev: list[tuple[float, str, str]] = [(0.0, "INFO", "start of run")]
    if m["reach_time_s"] is not None:
        ev.append((m["reach_time_s"], "INFO", f"||s|| entered the boundary layer delta={run.delta:g}"))
    if m["diverged"]:
        ev.append((float(run.t[-1]), "ERROR", "run diverged"))
    ev.append((float(run.t[-1]), "INFO", "end of run"))
    return ev


def register(sub: argparse._SubParsersAction) -> None:
    """Add the design sub-commands to the ``flightsmc`` parser."""
    from ..methods import names as method_names

    p = sub.add_parser("analyze", help="structural analysis of a triple and the recommended method")
    p.add_argument("triple", help="flightsmc.triple/1 JSON file")
    p.add_argument("--json", action="store_true", help="print the analysis as JSON")
    p.set_defaults(func=_cmd_analyze)

    p = sub.add_parser("design", help="design a sliding-mode controller (or the lqg / lqi baseline) for a triple")
    p.add_argument("triple", help="flightsmc.triple/1 JSON file")
    p.add_argument("--method", default="auto", choices=["auto", *method_names()])
    p.add_argument("--region", help="pole region, e.g. re_max=-0.45,abs_max=0.8 "
                   "(keys re_max, re_min, abs_max, zeta_min)")
    p.add_argument("--alpha", type=cli_number(lo=0, hi=1e6), help="convergence rate alpha of eq. 4.77")
    p.add_argument("--delta", type=cli_number(lo=0, hi=1e6, lo_open=True),
                   help="boundary-layer constant of eq. 2.33")
    p.add_argument("--K-f", dest="K_f", type=cli_number(lo=0, hi=1e6), help="unmatched output uncertainty bound K_f")
    p.add_argument("--K-g", dest="K_g", type=cli_number(lo=0, hi=1e6), help="matched input uncertainty bound K_g")
    p.add_argument("--K-a", dest="K_a", type=cli_number(lo=0, hi=1e6), help="additive uncertainty bound K_a")
    p.add_argument("--K-gamma", dest="K_gamma", type=cli_number(lo=0, hi=1e6),
                   help="observer design: the constant K_gamma of rho (eq. 6.6); with --delta it fixes the injection "
                        "gain K_gamma/delta the law flies (default: the flight tuning's)")
    p.add_argument("--max-pole", dest="max_pole", type=cli_number(lo=0, hi=1e6, lo_open=True),
                   help="bound on |lambda| of the linear closed loop [rad/s] (default 30)")
    p.add_argument("--rho-N", dest="rho_N", type=cli_number(lo=0, hi=1e6), help="weight on ||N|| in eq. C.8")
    p.add_argument("--compensator-order", dest="compensator_order", type=cli_number(lo=1, integer_only=True),
                   help="compensator order q (Chapter 5); also on triples where static design works")
    p.add_argument("--integral", metavar="OUT[,OUT]",
                   help="integral action on these outputs' tracking errors (the method designs on the triple "
                        "augmented with their integrals; with --method lqi, its integrated outputs)")
    p.add_argument("--controller-hz", dest="controller_hz", type=cli_number(lo=0, hi=1e6, lo_open=True),
                   help="rate the law runs at [Hz] (default 60): the design's sampled loop must be stable at it")
    p.add_argument("--turbulence", choices=["light", "moderate", "severe"], default=None,
                   help="turbulence the flight tuning designs for (default light)")
    p.add_argument("--output-scale", dest="output_scale", metavar="OUT=RMS[,OUT=RMS]",
                   help="acceptable RMS of outputs in that turbulence, e.g. theta=0.005,V=1.5 "
                        "(sets each loop's bandwidth)")
    p.add_argument("--sensor-noise", dest="sensor_noise", metavar="OUT=RMS[,OUT=RMS]",
                   help="white sensor noise the flight tuning charges the law for, e.g. q=0.001,theta=0.001,V=0.2 "
                        "(default: none, or 2 %% of each output's typical command for the compensator)")
    p.add_argument("--limit-sigmas", dest="limit_sigmas", metavar="K", type=cli_number(lo=1, hi=100),
                   help="the flight tuning keeps K predicted RMS of each input inside its headroom (default 3; "
                        "more where an input has little travel left above trim)")
    p.add_argument("--complementary", metavar="OUT=RAD_S", help="read an airspeed output through a complementary "
                   "filter of this crossover, e.g. V=0.1 (gusts are not chased)")
    tuning = p.add_mutually_exclusive_group()
    tuning.add_argument("--no-flight-tuning", dest="no_flight_tuning", action="store_true",
                        help="keep the region-based design (no tuning for turbulence, actuator limits and margins)")
    tuning.add_argument("--flight-tuning", dest="flight_tuning", action="store_true",
                        help="tune the lqg / lqi baseline's Bryson scales by the same search and requirements as the "
                             "sliding-mode designs (they are tuned by default)")
    p.add_argument("--accept-unmet", dest="accept_unmet", action="store_true",
                   help="write a design that misses a hard requirement (MIL-F-9490D 6 dB / 45 deg disk margins, "
                        "effectiveness 0.5-1.5 per input); without it such a design is refused: exit 2, "
                        "nothing written")
    p.add_argument("-o", "--output", default="design.json", help="design JSON to write")
    p.set_defaults(func=_cmd_design)

    p = sub.add_parser("simulate", help="simulate a design on a linear plant")
    p.add_argument("design", help="flightsmc.design/1 JSON file")
    p.add_argument("--plant", help="plant triple (default: the design's own triple)")
    p.add_argument("--x0", help="initial state, comma-separated (default 0.1 each)")
    p.add_argument("--duration", type=cli_number(lo=0, hi=MAX_DURATION_S, lo_open=True), default=10.0,
                   help="simulated time [s]")
    # Checked by sampled_linear_run (finite, > 0, a bounded number of steps), whose message says so.
    p.add_argument("--controller-hz", dest="controller_hz", type=float,
                   help="run the law sampled at this rate [Hz] with zero-order hold (default: continuous)")
    p.add_argument("--metrics", help="write the metrics JSON here")
    p.add_argument("--rrd", help="write a Rerun recording here")
    p.set_defaults(func=_cmd_simulate)
