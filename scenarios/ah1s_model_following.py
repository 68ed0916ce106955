"""AH-1S model-following sliding-mode control with an H∞ loop-shaping ideal model (thesis Chapter 7).

Aircraft: JSBSim ``ah1s``, channel ``full`` (8 rigid-body states; collective, longitudinal and lateral
cyclic, pedal -> heave velocity, pitch and roll attitude, heading rate, roll and pitch rate).
Designed at hover, flown on the nonlinear model at hover, 60, 100 and 120 kts (500 ft), with a step
in each of heave velocity, pitch attitude, roll attitude and heading rate in turn (one run each).

Design (:mod:`flightsmc.smc.model_following`): Glover–McFarlane loop shaping of the scaled plant,
W1 = diag(g_i (s + a_i)/s), W2 = diag(1, 1, 1, 1, 0.2, 0.2), observer-form controller as the
ideal model with a prefilter that holds steps despite the hover's slow zeros (the u-zero at
+0.008 rad/s: a held pitch attitude makes the aircraft accelerate, and it does); the error SMC on
the shaped plant with T_s, the static surface with invariant-zero elimination and the control
law of eq. 7.24–7.27. Heave velocity is scaled by 2 ft/s (not the default 10) so that the H∞
design weighs heave errors against attitude errors of about 3 deg: with 10 ft/s the ideal model
lets a yaw-rate step couple into heave far more.

Per run: ``<point>_<demand>.rrd`` (plant against ideal model for the six outputs, the four switching
functions, the four actuator demands against their limits) and the decoupling figures
(steady-state error of the demanded output, peak of the three others as a fraction of their own
step amplitudes) in ``summary.json``; a table is printed.

    python scenarios/ah1s_model_following.py --out out/ah1s_mf [--duration 30] [--spawn]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from flightsmc.errors import FlightSmcError
from flightsmc.flight.aircraft import load_aircraft
from flightsmc.flight.closed_loop import Command, FlightConfig, FlightRun, fly
from flightsmc.flight.linearise import linearise
from flightsmc.flight.trim import trim
from flightsmc.record import write_recording
from flightsmc.scenario import prepare_output_dir, run_summary_row
from flightsmc.smc.model_following import (
    ModelFollowingOptions,
    decoupling_figures,
    design_model_following,
    ideal_model_of,
)

NAME = "ah1s_model_following"
AIRCRAFT = "ah1s"
CHANNEL = "full"
DESIGN_POINT = "vt_fps=0,alt_ft=500"
FLIGHT_POINTS = ("vt_fps=0,alt_ft=500", "vc_kts=60,alt_ft=500", "vc_kts=100,alt_ft=500", "vc_kts=120,alt_ft=500")
#: Step amplitude of each demand (deviation from trim, in the output's unit).
STEPS = {"hdot": 5.0, "theta": math.radians(3.0), "phi": math.radians(3.0), "psidot": math.radians(5.0)}
STEP_AT_S = 1.0
OPTIONS = ModelFollowingOptions(output_scale={"hdot": 2.0})


def design(options: ModelFollowingOptions = OPTIONS) -> tuple[Any, Any]:
    """Trim and linearise at hover and design; returns (design, hover trim point)."""
    tp = trim(AIRCRAFT, DESIGN_POINT)
    return design_model_following(linearise(tp, CHANNEL), options), tp


def position_limit_hit(run: FlightRun, *, tol: float = 1e-9) -> bool:
    """True when an applied input reached one of its position limits (rate limiting not counted)."""
    for i, name in enumerate(run.inputs):
        lo, hi = run.limits[name]
        if np.any(run.u[:, i] <= lo + tol) or np.any(run.u[:, i] >= hi - tol):
            return True
    return False


def fly_demand(des: Any, tp: Any, demand: str, *, duration_s: float, controller_hz: float = 120.0) -> FlightRun:
    """One step-demand run of ``des`` from ``tp``; α is not a limit (undefined at hover)."""
    model = ideal_model_of(des)
    cfg = FlightConfig(duration_s=duration_s, controller_hz=controller_hz,
                       commands=(Command(demand, "step", STEPS[demand], start_s=STEP_AT_S),),
                       tracked=model.tracked, alpha_limits_deg=(-181.0, 181.0))
    return fly(des, tp, cfg, ideal_model=model)


def run_row(run: FlightRun, demand: str, rrd: Path) -> dict[str, Any]:
    """The ``summary.json`` row of one run."""
    fig = decoupling_figures(run.t, run.y, run.y_ideal, run.outputs, demand, STEPS, start_s=STEP_AT_S)
    return run_summary_row(run, rrd) | {
        "demand": demand,
        "amplitude": STEPS[demand],
        **fig,
        "boundary_layer_fraction": run.metrics["boundary_layer_fraction"],
        "position_limit_hit": position_limit_hit(run),
        "groundspeed_end_kts": float(run.flight["groundspeed_kts"][-1]),
        "duration_s": run.metrics["duration_s"],
    }


def print_table(rows: list[dict[str, Any]]) -> None:
    """Tracking error (RMS of y - y_m of the demanded output / step), steady-state error, cross-coupling, ground
    speed at the end."""
    print(f"{'flight point':<24}{'demand':>8}{'stable':>8}{'rms e/r':>9}{'ss err':>8}{'model ss':>9}"
          f"{'cross':>7}{'(worst)':>9}{'sat.':>6}{'limit':>7}{'gs kt':>7}")
    for r in rows:
        worst = max(r["cross_coupling"], key=r["cross_coupling"].get) if r["cross_coupling"] else "-"
        rel = r["tracking_rms"][r["demand"]] / abs(r["amplitude"])
        print(f"{r['flight_point']:<24}{r['demand']:>8}{r['stable']!s:>8}{rel:>9.3f}"
              f"{r['steady_state_error_fraction']:>8.3f}{r['model_steady_state_error_fraction']:>9.3f}"
              f"{r['cross_coupling_fraction']:>7.3f}{worst:>9}{r['saturation_fraction']:>6.3f}"
              f"{r['position_limit_hit']!s:>7}{r['groundspeed_end_kts']:>7.1f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0], epilog=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=30.0, help="seconds flown per run (step at 1 s)")
    parser.add_argument("--out", type=Path, default=Path("out") / NAME, help="output directory")
    parser.add_argument("--seed", type=int, default=0, help="unused (no turbulence); kept for the common CLI")
    parser.add_argument("--points", help="flight points, ';'-separated (default: hover, 60, 100, 120 kts)")
    parser.add_argument("--demands", help="demands, ','-separated (default: hdot,theta,phi,psidot)")
    parser.add_argument("--spawn", action="store_true", help="open the first recording in the Rerun viewer")
    args = parser.parse_args(argv)
    try:
        out = prepare_output_dir(args.out)
        points = [p.strip() for p in args.points.split(";") if p.strip()] if args.points else list(FLIGHT_POINTS)
        demands = [d.strip() for d in args.demands.split(",") if d.strip()] if args.demands else list(STEPS)
        unknown = sorted(set(demands) - set(STEPS))
        if unknown:
            print(f"{NAME}: error: unknown demand(s) {unknown}; choose from {list(STEPS)}", file=sys.stderr)
            return 2
        load_aircraft(AIRCRAFT)
        t0 = time.perf_counter()
        des, hover = design()
        des.save(out / "design.json")
        rows = []
        for point in points:
            tp = hover if point == DESIGN_POINT else trim(AIRCRAFT, point)
            for demand in demands:
                run = fly_demand(des, tp, demand, duration_s=args.duration)
                label = point.replace("=", "").replace(",", "_").replace(".", "p")
                info = {"scenario": NAME, "aircraft": AIRCRAFT, "channel": CHANNEL, "design_point": DESIGN_POINT,
                        "method": des.method, "seed": args.seed, "demand": demand}
                rrd = write_recording(out / f"{label}_{demand}.rrd",
                                      run.record(f"{NAME} · {AIRCRAFT} · {demand} step · {point}", info),
                                      recording_id=f"{NAME}-{label}-{demand}")
                rows.append(run_row(run, demand, rrd))
    except FlightSmcError as exc:
        print(f"{NAME}: error: {exc}", file=sys.stderr)
        return 2
    summary = {
        "scenario": NAME,
        "aircraft": AIRCRAFT,
        "design_point": DESIGN_POINT,
        "duration_s": args.duration,
        "steps": STEPS,
        "design": {"gamma_min": des.gains["gamma_min"], "gamma": des.gains["gamma"],
                   "sliding_poles": [[z.real, z.imag] for z in des.sliding_poles],
                   "lambda_max_L": des.info["lambda_max_L"], "warnings": des.info["warnings"]},
        "runs": rows,
        "wall_time_s": time.perf_counter() - t0,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print_table(rows)
    print(f"wrote {out}/summary.json and {len(rows)} recordings")
    if args.spawn and rows:
        from flightsmc.viewer import spawn_viewer

        spawn_viewer(rows[0]["rrd"])
    return 0 if all(r["stable"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
