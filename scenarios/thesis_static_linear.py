"""Linear demo: the static output-feedback SMC of thesis §4.9.2 (El-Khazali and DeCarlo's plant).

Aircraft: none (a linear 4-state, 2-input, 3-output thesis example). Flight condition: n/a.
Purpose: design the Chapter 4 static controller (robust normal-matrix sliding surface, reaching
gain N), simulate it on the nominal plant and on seeded ±20 % perturbed plants, print a summary
table, and write a Rerun recording and a metrics JSON per run plus ``summary.json`` in the scenarios'
common format (a linear plant has no limits: ``saturation_fraction`` is 0 and ``chattering`` is the
largest total variation of an input per second).

    python scenarios/thesis_static_linear.py --out out/thesis_static [--duration 10] [--seed 0] [--spawn]

View the recording with ``rerun out/thesis_static/nominal.rrd``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from flightsmc.errors import FlightSmcError
from flightsmc.linear_sim import LinearRun, perturbed_plant, simulate_linear
from flightsmc.record import RunRecord, write_recording
from flightsmc.smc.static import StaticOptions, design_static
from flightsmc.triple import DesignTriple

#: The regular-form triple printed in thesis §4.9.2.
A = [[-1, -1.4142, 1.4142, 0], [0, 0, 0, -1], [-0.7071, -1, 1, 0], [-0.7071, 0, 1, 0]]
B = [[0, 0], [0, 0], [0, -1], [-1, 0]]
C = [[0, 1, 0, 0], [0, 0, 0, -1], [0, 0, -1, 0]]
X0 = [1.0, 0.05, 0.01, 0.2]


def record(run: LinearRun, path: Path, title: str, *, plant: str, seed: int | None, method: str) -> None:
    """Write one run as a Rerun recording."""
    m = run.metrics
    events = [(0.0, "INFO", "start: regulation from x0")]
    if m["reach_time_s"] is not None:
        events.append((m["reach_time_s"], "INFO", f"||s|| entered the boundary layer (delta={run.delta:g})"))
    events.append((float(run.t[-1]), "ERROR" if m["diverged"] else "INFO",
                   "diverged" if m["diverged"] else "end of run"))
    write_recording(path, RunRecord(t=run.t, outputs={n: run.y[:, i] for i, n in enumerate(run.outputs)},
                                    inputs={n: run.u[:, i] for i, n in enumerate(run.inputs)}, s=run.s,
                                    delta=run.delta, events=events, title=title, metrics=m,
                                    properties={"scenario": "thesis_static_linear", "plant": plant, "seed": seed,
                                                "method": method, "flight_point": "linear (thesis §4.9.2)"}))


def summary_row(name: str, run: LinearRun, rrd: Path) -> dict:
    """A ``summary.json`` row in the scenarios' common format (the plant stands for the flight point)."""
    m = run.metrics
    tv = np.sum(np.abs(np.diff(run.u, axis=0)), axis=0) / max(m["duration_s"], 1e-12)
    return {
        "flight_point": f"linear {name}",
        "stable": not m["diverged"],
        "end_reason": "diverged" if m["diverged"] else "completed",
        "boundary_layer_reached": m["reach_time_s"] is not None,
        "tracking_rms": {o: float(np.sqrt(np.mean(run.y[:, i] ** 2))) for i, o in enumerate(run.outputs)},
        "saturation_fraction": 0.0,
        "chattering": float(np.max(tv)) if tv.size else 0.0,
        "rrd": str(rrd),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time per run [s]")
    parser.add_argument("--out", type=Path, default=Path("out/thesis_static"), help="output directory")
    parser.add_argument("--perturbed", type=int, default=5, help="number of seeded ±20%% perturbed plants")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first perturbed plant")
    parser.add_argument("--spawn", action="store_true", help="open the Rerun viewer on the nominal run")
    args = parser.parse_args(argv)
    try:
        triple = DesignTriple(A, B, C, states=("x1", "x2", "x3", "x4"), inputs=("u1", "u2"),
                              outputs=("y1", "y2", "y3"), operating_point={"source": "thesis §4.9.2"})
        design = design_static(triple, StaticOptions())
    except FlightSmcError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    design.save(args.out / "design.json")
    poles = ", ".join(f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g}{p.imag:+.4g}j"
                      for p in design.sliding_poles)
    print(f"thesis §4.9.2 static design: sliding poles {{{poles}}}, K(W) of the sliding matrix "
          f"{design.robustness['K_W']:.4g} (thesis: 1.9303), nu {design.robustness['nu']:.4g} (thesis: 2.4483)")
    law = design.law()
    seeds = range(args.seed, args.seed + args.perturbed)
    plants = [("nominal", triple)] + [(f"perturbed_{k}", perturbed_plant(triple, fraction=0.2, seed=k))
                                      for k in seeds]
    rows, summary_rows = [], []
    for k, (name, plant) in enumerate(plants):
        run = simulate_linear(law, plant, X0, duration=args.duration)
        (args.out / f"{name}.metrics.json").write_text(json.dumps(run.metrics, indent=1) + "\n")
        rrd = args.out / f"{name}.rrd"
        record(run, rrd, f"thesis_static_linear · {design.method} · {name} plant", plant=name,
               seed=None if k == 0 else seeds[k - 1], method=design.method)
        rows.append((name, run.metrics))
        summary_rows.append(summary_row(name, run, rrd))
    summary = {"scenario": "thesis_static_linear", "method": design.method, "seed": args.seed, "runs": summary_rows}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{'plant':<14}{'diverged':>9}{'reach [s]':>11}{'settle [s]':>12}{'|y(T)|/|y0|':>13}{'peak |u|':>10}")
    for name, m in rows:
        reach = "never" if m["reach_time_s"] is None else f"{m['reach_time_s']:.3f}"
        settle = "never" if m["settling_time_s"] is None else f"{m['settling_time_s']:.3f}"
        print(f"{name:<14}{m['diverged']!s:>9}{reach:>11}{settle:>12}"
              f"{m['y_final_norm'] / m['y0_norm']:>13.2e}{m['u_peak']:>10.3g}")
    print(f"wrote {args.out / 'nominal.rrd'} (view: rerun {args.out / 'nominal.rrd'}), design.json, metrics")
    if args.spawn:
        from flightsmc.viewer import spawn_viewer

        spawn_viewer(args.out / "nominal.rrd")
    return 1 if any(m["diverged"] for _, m in rows) else 0


if __name__ == "__main__":
    sys.exit(main())
