"""CLI sub-commands of the JSBSim front end (``trim``, ``linearize``, ``envelope``).

::

    flightsmc trim aircraft/f16.toml --point mach=0.45,alt_ft=10000 [-o trim.json]
    flightsmc linearize aircraft/f16.toml --point mach=0.45,alt_ft=10000 --channel longitudinal \\
        [--reduce N] [--reduce-method balanced|residualise] -o triple.json
    flightsmc envelope aircraft/f16.toml --grid mach=0.3:0.6:4,alt_ft=5000:15000:3 \\
        --channel longitudinal [--out-dir DIR]

``AIRCRAFT`` is a catalogue file or name (``f16``). ``--fcs in_plant|bypass`` chooses whether the
model's own flight control system is part of the plant (catalogue default otherwise).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FlightSmcError, LinearisationError, TrimError
from ..formatting import format_complex
from ..safe_io import check_output_dir, check_output_file, cli_number, write_json
from ..triple import DesignTriple

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the flight sub-commands to the ``flightsmc`` parser."""
    p = sub.add_parser("trim", help="trim a catalogue aircraft at a flight point",
                       description="Trim a catalogue aircraft at a flight point and print the result.")
    _common(p)
    p.add_argument("--method", choices=["fgtrim", "least_squares", "auto"], default=None,
                   help="trimmer (default: the catalogue's [trim].method)")
    p.add_argument("-o", "--output", type=Path, default=None, help="write the trim point as JSON")
    p.set_defaults(func=_cmd_trim)

    p = sub.add_parser("linearize", aliases=["linearise"],
                       help="trim and linearise a channel into a design triple",
                       description="Trim at a flight point and linearise a channel into a "
                                   "flightsmc.triple/1 JSON file (deviation coordinates).")
    _common(p)
    p.add_argument("--channel", required=True, help="catalogue channel, e.g. longitudinal")
    p.add_argument("--reduce", type=cli_number(lo=0, integer_only=True), default=None, metavar="N",
                   help="reduce to N states (default: the channel's reduce_order; 0: none)")
    p.add_argument("--reduce-method", choices=["balanced", "residualise"], default=None)
    p.add_argument("-o", "--output", type=Path, default=Path("triple.json"),
                   help="triple JSON to write (default triple.json)")
    p.set_defaults(func=_cmd_linearize)

    p = sub.add_parser("envelope", help="trim and linearise over a grid of flight points",
                       description="One row per flight point: trimmed?, poles, invariant zeros, "
                                   "rank(CB), Kimura-Davison, recommended method. Writes the triples.")
    p.add_argument("aircraft", help="catalogue file (aircraft/f16.toml) or name (f16)")
    p.add_argument("--grid", default=None,
                   help="grid, e.g. mach=0.3:0.6:4,alt_ft=5000:15000:3 or mach=0.3|0.45,alt_ft=5000 "
                        "(default: the catalogue's [flight_points].envelope)")
    p.add_argument("--channel", default=None, help="channel (default: the first in the catalogue)")
    p.add_argument("--fcs", choices=["in_plant", "bypass"], default=None)
    p.add_argument("--reduce", type=cli_number(lo=0, integer_only=True), default=None, metavar="N")
    p.add_argument("--reduce-method", choices=["balanced", "residualise"], default=None)
    p.add_argument("--out-dir", type=Path, default=None,
                   help="directory for the triples (default envelope-<aircraft>-<channel>)")
    p.set_defaults(func=_cmd_envelope)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("aircraft", help="catalogue file (aircraft/f16.toml) or name (f16)")
    p.add_argument("--point", default=None,
                   help="flight point, e.g. mach=0.45,alt_ft=10000 (keys mach, vc_kts, vt_fps, "
                        "alt_ft, gamma_deg, phi_deg, psi_deg); default: the catalogue's first")
    p.add_argument("--fcs", choices=["in_plant", "bypass"], default=None,
                   help="model's own FCS in the plant or bypassed (default: catalogue)")


def _complex_list(values: Any) -> str:
    return "[" + format_complex(values, 3, pairs=True, empty="") + "]"


def _point(ac: Any, text: str | None) -> Any:
    from ..flight.flightpoint import parse_flight_point

    if text is None:
        if not ac.flight_points:
            raise TrimError(f"{ac.path}: no default flight point; give --point")
        return ac.flight_points[0]
    return parse_flight_point(text)


def _cmd_trim(args: argparse.Namespace) -> int:
    from ..flight.aircraft import load_aircraft
    from ..flight.trim import RESIDUAL_UNITS, trim

    if args.output is not None:
        check_output_file(args.output, "-o")  # before the trim
    ac = load_aircraft(args.aircraft)
    fp = _point(ac, args.point)
    tp = trim(ac, fp, fcs=args.fcs, method=args.method)
    print(f"{ac.name} ({ac.model}) trimmed at {fp.label} by {tp.method} in {tp.wall_time_s:.3f} s, "
          f"fcs={tp.fcs}")
    c = tp.conditions
    print(f"  vt {c['vt_fps']:.2f} ft/s  vc {c['vc_kts']:.2f} kts  mach {c['mach']:.4f}  "
          f"alpha {np.degrees(c['alpha_rad']):.3f} deg  beta {np.degrees(c['beta_rad']):.3f} deg  "
          f"theta {np.degrees(tp.state['theta']):.3f} deg  phi {np.degrees(tp.state['phi']):.3f} deg")
    print("  residuals: " + "  ".join(f"{k} {v:.2e} {RESIDUAL_UNITS[k]}" for k, v in tp.residuals.items()))
    print("  inputs:    " + "  ".join(f"{k} {v:.5f}" for k, v in tp.inputs.items()))
    print("  controls:  " + "  ".join(f"{k} {v:.5f}" for k, v in tp.controls.items()))
    if args.output is not None:
        write_json(args.output, tp.to_dict(), "-o")
        print(f"  wrote {args.output}")
    return 0


def _cmd_linearize(args: argparse.Namespace) -> int:
    from ..flight.aircraft import load_aircraft
    from ..flight.fdm import new_session
    from ..flight.linearise import linearise
    from ..flight.trim import trim_in_session

    check_output_file(args.output, "-o")  # before the trim
    ac = load_aircraft(args.aircraft)
    ch = ac.channel(args.channel)
    fp = _point(ac, args.point)
    t0 = time.perf_counter()
    session = new_session(ac, fcs=args.fcs or ch.fcs)
    tp = trim_in_session(session, fp)
    triple = linearise(tp, ch, aircraft=ac, session=session, reduce_order=args.reduce,
                       reduce_method=args.reduce_method)
    triple.save(args.output)
    _summary(triple, tp, time.perf_counter() - t0)
    print(f"  wrote {args.output}")
    return 0


def _summary(triple: DesignTriple, tp: Any, elapsed: float) -> None:
    CB = triple.C @ triple.B
    print(f"{tp.aircraft} {triple.operating_point['channel']} at {tp.flight_point.label} "
          f"({tp.method}, residual {tp.max_residual:.1e}, {elapsed:.2f} s): n={triple.n} "
          f"m={triple.m} p={triple.p}")
    print(f"  states {list(triple.states)}  inputs {list(triple.inputs)}  outputs {list(triple.outputs)}")
    print(f"  poles {_complex_list(np.linalg.eigvals(triple.A))}")
    print(f"  rank(CB) = {np.linalg.matrix_rank(CB)} (singular values "
          f"{', '.join(f'{s:.3g}' for s in np.linalg.svd(CB, compute_uv=False))})")
    for w in triple.operating_point.get("linearisation", {}).get("warnings", []):
        print(f"  warning: {w}")


def _analyse(triple: DesignTriple) -> dict[str, str]:
    """Analysis columns of an envelope row; poles only if flightsmc.analysis is not there yet."""
    row = {"poles": _complex_list(np.linalg.eigvals(triple.A)),
           "rank_CB": str(np.linalg.matrix_rank(triple.C @ triple.B)),
           "zeros": "-", "KD": "-", "method": "-"}
    try:
        from ..analysis import analyze
    except ImportError:
        row["method"] = "(analysis not available)"
        return row
    try:
        a = analyze(triple)
    except FlightSmcError as exc:
        row["method"] = f"analysis failed: {exc}"
        return row
    row["zeros"] = _complex_list(a.invariant_zeros)
    row["rank_CB"] = str(a.rank_CB)
    row["KD"] = "yes" if a.kimura_davison else "no"
    row["method"] = f"{a.method}" + (f" ({a.reason})" if getattr(a, "reason", "") else "")
    return row


def _cmd_envelope(args: argparse.Namespace) -> int:
    from ..flight.aircraft import load_aircraft
    from ..flight.fdm import new_session
    from ..flight.flightpoint import parse_grid
    from ..flight.linearise import linearise
    from ..flight.trim import trim_in_session

    t0 = time.perf_counter()
    ac = load_aircraft(args.aircraft)
    ch = ac.channel(args.channel or next(iter(ac.channels)))
    grid = args.grid or ac.envelope
    if grid is None:
        raise TrimError(f"{ac.path}: no [flight_points].envelope grid; give --grid")
    points = parse_grid(grid)
    out_dir = check_output_dir(args.out_dir or Path(f"envelope-{ac.name}-{ch.name}"), "--out-dir")
    session = new_session(ac, fcs=args.fcs or ch.fcs)
    rows = []
    for fp in points:
        row = {"point": fp.label}
        try:
            tp = trim_in_session(session, fp)
            row["trimmed"] = f"yes ({tp.method}, {tp.max_residual:.0e})"
            triple = linearise(tp, ch, aircraft=ac, session=session, reduce_order=args.reduce,
                               reduce_method=args.reduce_method)
            name = fp.label.replace(",", "_").replace("=", "")
            triple.save(out_dir / f"{name}.json")
            row.update(_analyse(triple))
        except TrimError as exc:
            row.update(trimmed="no", poles="-", zeros="-", rank_CB="-", KD="-",
                       method=f"trim failed: {_short(exc)}")
        except LinearisationError as exc:
            row.update(poles="-", zeros="-", rank_CB="-", KD="-",
                       method=f"linearisation failed: {_short(exc)}")
        rows.append(row)
    cols = ["point", "trimmed", "poles", "zeros", "rank_CB", "KD", "method"]
    widths = {c: max(len(c), *(len(r[c]) for r in rows)) for c in cols[:-1]}
    print(f"{ac.name} channel {ch.name} ({', '.join(ch.states)} | {', '.join(ch.inputs)} -> "
          f"{', '.join(ch.outputs)}), {len(points)} points")
    print("  ".join(c.ljust(widths.get(c, 0)) for c in cols))
    for r in rows:
        print("  ".join(r[c].ljust(widths.get(c, 0)) for c in cols))
    ok = sum(r["trimmed"].startswith("yes") for r in rows)
    print(f"{ok}/{len(rows)} trimmed; triples in {out_dir}/; {time.perf_counter() - t0:.2f} s")
    return 0


def _short(exc: Exception, limit: int = 160) -> str:
    text = str(exc)
    return text if len(text) <= limit else text[: limit - 3] + "..."
