"""Issue 14, defects 4-9: every bad input or output path of the probe exits 2 with one line on stderr,
no traceback, and leaves no output file behind.

Each case runs ``flightsmc.cli.main([...])`` in-process in a fresh folder and compares the folder's
files before and after (nothing may appear, nothing may change); a few run as real subprocesses.
The message each case must contain is the part that tells the user what was wrong.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from reference_systems import thesis_triple

from flightsmc.cli import main

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> dict[str, dict]:
    """A triple and a static design of the thesis's §4.9.2 example, as JSON objects."""
    from flightsmc.methods import design

    triple = thesis_triple("thesis-4.9.2")
    return {"triple": triple.to_dict(), "design": design(triple, "static").to_dict()}


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else b"<dir>") for p in folder.rglob("*")}


def _deep(n: int) -> str:
    return "[" * n + "]" * n


def _campaign(extra: str = "", **over: str) -> str:
    fields = {"name": '"t"', "aircraft": '"f16"', "channel": '"longitudinal_att"', "runs": "4"} | over
    head = "".join(f"{k} = {v}\n" for k, v in fields.items())
    return (f"[campaign]\n{head}master_seed = 1\n[flight]\npoints = [\"mach=0.3,alt_ft=5000\"]\n"
            f"[design]\npoint = \"mach=0.3,alt_ft=5000\"\n{extra}")


def _setup(case: str, d: Path, base: dict) -> list[str]:
    """Write the inputs of ``case`` into ``d``; return the CLI arguments."""
    triple, design = json.loads(json.dumps(base["triple"])), json.loads(json.dumps(base["design"]))

    def put(name: str, data: object) -> str:
        (d / name).write_text(data if isinstance(data, str) else json.dumps(data))
        return str(d / name)

    def design_with(**gains: object) -> str:
        return put("d.json", dict(design, gains=dict(design["gains"], **gains)))

    t, dj = put("t.json", triple), put("good.json", design)
    (d / "adir").mkdir()
    (d / "adir" / "flightsmc_longitudinal_att.xml").mkdir()  # where export-jsbsim -o adir would write
    put("evil.py", "from pathlib import Path\nPath(__file__).with_name('evil-ran').write_text('ran')\nSPEC = None\n")
    cases = {
        # defect 4: unbounded work
        "delta=0": lambda: ["simulate", design_with(delta=0.0)],
        "1e308 in the design's triple": lambda: ["simulate", put("d.json", dict(design, triple=dict(
            triple, A=[[1e308] + r[1:] for r in triple["A"]])))],
        "compensator order 1000": lambda: ["design", t, "--method", "compensator", "--compensator-order", "1000",
                                           "-o", str(d / "o.json")],
        "grid of 10^6 points": lambda: ["envelope", "f16", "--grid", "mach=0.3:0.6:1000000,alt_ft=5000",
                                        "--channel", "longitudinal_att", "--out-dir", str(d / "env")],
        # defect 5: campaign files reaching outside
        "scenario by path": lambda: ["campaign", "run", put("c.toml", _campaign(scenario=f'"../{d.name}/evil"')),
                                     "-o", str(d / "out")],
        "scenario file name": lambda: ["campaign", "run", put("c.toml", _campaign(scenario='"evil.py"')),
                                       "-o", str(d / "out")],
        "campaign name a path": lambda: ["campaign", "run", put("c.toml", _campaign(name=f'"{d / "abs" / "x"}"'))],
        # defect 7: outputs that cannot be written, bad numbers, deep JSON, bad options
        "design -o a directory": lambda: ["design", t, "-o", str(d / "adir")],
        "design -o in a missing folder": lambda: ["design", t, "-o", str(d / "nope" / "x.json")],
        "design -o unwritable": lambda: ["design", t, "-o", "/proc/flightsmc-test.json"],
        "linearize -o a directory": lambda: ["linearize", "f16", "--channel", "longitudinal_att", "-o",
                                             str(d / "adir")],
        "linearize -o in a missing folder": lambda: ["linearize", "f16", "--channel", "longitudinal_att", "-o",
                                                     str(d / "nope" / "t.json")],
        "simulate --metrics a directory": lambda: ["simulate", dj, "--metrics", str(d / "adir")],
        "simulate --metrics before a failing --rrd": lambda: ["simulate", dj, "--metrics", str(d / "m.json"),
                                                              "--rrd", str(d / "nope" / "r.rrd")],
        "export -o a folder whose system file is a directory": lambda: ["export-jsbsim", dj, "--aircraft", "f16",
                                                                        "--channel", "longitudinal_att",
                                                                        "-o", str(d / "adir")],
        "envelope --out-dir a file": lambda: ["envelope", "f16", "--grid", "mach=0.3,alt_ft=5000", "--channel",
                                              "longitudinal_att", "--out-dir", t],
        "JSON nested 100000 deep": lambda: ["analyze", put("deep.json", _deep(100_000))],
        "JSON nested 100 deep": lambda: ["analyze", put("deep.json", '{"A": ' + _deep(100) + "}")],
        "1e308 in B": lambda: ["analyze", put("t2.json", dict(triple, B=[[1e308] * len(r) for r in triple["B"]]))],
        "non-numeric gain": lambda: ["simulate", design_with(alpha="fast")],
        "bench --repeats 0": lambda: ["bench", "--repeats", "0"],
        "bench --duration nan": lambda: ["bench", "--duration", "nan"],
        "malformed --scheduler": lambda: ["campaign", "run", put("c.toml", _campaign()), "--scheduler", "nonsense",
                                          "-o", str(d / "out")],
        "no scheduler there": lambda: ["campaign", "run", put("c.toml", _campaign()), "--scheduler",
                                       "tcp://127.0.0.1:9", "--connect-timeout", "1", "-o", str(d / "out")],
        # defect 9: lenient or inconsistent validation
        "triple without format": lambda: ["analyze", put("t2.json", {k: v for k, v in triple.items()
                                                                     if k != "format"})],
        "triple with an unknown key": lambda: ["analyze", put("t2.json", dict(triple, Bee=[[1]]))],
        "true as a number": lambda: ["analyze", put("t2.json", dict(triple, C=[[True] * len(triple["C"][0])]))],
        "alpha NaN": lambda: ["simulate", put("d.json", json.dumps(dict(design, gains=dict(design["gains"],
                                                                                             alpha=float("nan")))))],
        "alpha 1e308": lambda: ["simulate", design_with(alpha=1e308)],
        "delta < 0": lambda: ["simulate", design_with(delta=-0.1)],
        "design with an unknown key": lambda: ["simulate", put("d.json", dict(design, gians={}))],
        "--duration 1e308": lambda: ["simulate", dj, "--duration", "1e308"],
        "sampled simulation of 3.6e9 steps": lambda: ["simulate", dj, "--controller-hz", "1e6", "--duration", "3600"],
        "--x0 1e308": lambda: ["simulate", dj, "--x0", ",".join(["1e308"] * len(triple["A"]))],
        "--controller-hz 0": lambda: ["export-jsbsim", dj, "--aircraft", "f16", "--channel", "longitudinal_att",
                                      "--controller-hz", "0", "-o", str(d / "x.xml")],
        "rerun of a run the campaign lacks": lambda: ["campaign", "rerun", put("c.toml", _campaign()), "9999999",
                                                      "-o", str(d / "adir")],
        "summary of garbage": lambda: ["campaign", "summary", str(_garbage(d))],
        "summary of no rows": lambda: ["campaign", "summary", str(_garbage(d, ""))],
    }
    return cases[case]()


def _garbage(d: Path, text: str = "hello\n{\"run_id\": 1}\nnot json at all\n") -> Path:
    folder = d / "results"
    folder.mkdir(exist_ok=True)
    (folder / "results.jsonl").write_text(text)
    return folder


MESSAGES = {
    "delta=0": "gains.delta must be a finite number > 0",
    "1e308 in the design's triple": "A: entries must lie within",
    "compensator order 1000": "exceeds the limit q <= n",
    "grid of 10^6 points": "exceeds the limit of 10000 points",
    "scenario by path": "campaign.scenario",
    "scenario file name": "campaign.scenario",
    "campaign name a path": "campaign.name must be a plain name",
    "design -o a directory": "is a directory",
    "design -o in a missing folder": "does not exist",
    "design -o unwritable": "cannot write",
    "linearize -o a directory": "is a directory",
    "linearize -o in a missing folder": "does not exist",
    "simulate --metrics a directory": "is a directory",
    "simulate --metrics before a failing --rrd": "--rrd",
    "export -o a folder whose system file is a directory": "is a directory",
    "envelope --out-dir a file": "is not a folder",
    "JSON nested 100000 deep": "nested deeper than",
    "JSON nested 100 deep": "nested deeper than",
    "1e308 in B": "B: entries must lie within",
    "non-numeric gain": "gains.alpha must be a finite number",
    "bench --repeats 0": "argument --repeats",
    "bench --duration nan": "argument --duration",
    "malformed --scheduler": "expected a Dask scheduler address",
    "no scheduler there": "no Dask scheduler answered",
    "triple without format": "missing key 'format'",
    "triple with an unknown key": "did you mean 'B'?",
    "true as a number": "expected numbers, got True",
    "alpha NaN": "gains.alpha must be a finite number",
    "alpha 1e308": "gains.alpha must be a finite number",
    "delta < 0": "gains.delta must be a finite number > 0",
    "design with an unknown key": "did you mean 'gains'?",
    "--duration 1e308": "argument --duration",
    "sampled simulation of 3.6e9 steps": "above the limit of 2e+06",
    "--x0 1e308": "--x0: expected finite",
    "--controller-hz 0": "argument --controller-hz",
    "rerun of a run the campaign lacks": "run_id must be an integer in 0 .. 3",
    "summary of garbage": "line 1 is not a result row",
    "summary of no rows": "holds no result rows",
}

@pytest.mark.parametrize("case", sorted(MESSAGES))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, base, tmp_path, capsys):
    args = _setup(case, tmp_path, base)
    before = _snapshot(tmp_path)
    t0 = time.perf_counter()
    status = main(args)
    elapsed = time.perf_counter() - t0
    out = capsys.readouterr()
    assert status == 2, (case, out.err)
    assert out.err.count("\n") == 1 and out.err.startswith("flightsmc "), out.err
    assert "Traceback" not in out.err and MESSAGES[case] in out.err, out.err
    assert _snapshot(tmp_path) == before, f"{case}: files appeared or changed"
    assert not (tmp_path / "evil-ran").exists()  # no scenario file was executed
    assert elapsed < 120  # generous: these are refusals, not work (no wall-clock claim beyond "returns")


def test_export_with_controller_hz_above_the_frame_rate_is_refused_for_a_fitting_design(tmp_path, capsys):
    """--controller-hz 1e308 used to be flown at 120 Hz silently; here with a design that fits the f16."""
    pytest.importorskip("jsbsim")
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for

    tp = trim("f16", "mach=0.3,alt_ft=5000")
    d = design_for(linearise(tp, "longitudinal_att"), method="static", options={"region": "re_max=-1,abs_max=10"})
    path = d.save(tmp_path / "d.json")
    for hz in ("1e308", "121"):
        assert main(["export-jsbsim", str(path), "--aircraft", "f16", "--channel", "longitudinal_att",
                     "--controller-hz", hz, "-o", str(tmp_path / "x.xml")]) == 2
        err = capsys.readouterr().err
        assert "JSBSim's frame rate 1/dt = 120 Hz" in err and err.count("\n") == 1
    assert not (tmp_path / "x.xml").exists()
    assert main(["fly", str(path), "--controller-hz", "1e308", "--duration", "1", "--out", str(tmp_path / "f")]) == 2
    assert "frame rate" in capsys.readouterr().err and not (tmp_path / "f").exists()


@pytest.mark.parametrize("args, message", [
    (["analyze", "DEEP"], "nested deeper than"),
    (["bench", "--repeats", "0"], "argument --repeats"),
    (["campaign", "summary", "GARBAGE"], "is not a result row"),
])
def test_bad_input_in_a_real_process(tmp_path, args, message):
    (tmp_path / "deep.json").write_text(_deep(100_000))
    args = [str(tmp_path / "deep.json") if a == "DEEP" else str(_garbage(tmp_path)) if a == "GARBAGE" else a
            for a in args]
    proc = subprocess.run([sys.executable, "-m", "flightsmc.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_simulate_refuses_a_law_too_stiff_to_integrate_in_bounded_work(base):
    """delta = 0 reached the integrator through the library (not the reader): the simulation stops
    after its evaluation budget with a SimulationError instead of running for ever."""
    from dataclasses import replace

    from flightsmc.errors import SimulationError
    from flightsmc.linear_sim import simulate_linear
    from flightsmc.smcdesign import SMCDesign

    design = SMCDesign.from_dict(base["design"])
    law = replace(design, gains=dict(design.gains, delta=0.0)).law()
    with pytest.raises(SimulationError, match="more than 20000 evaluations"):
        simulate_linear(law, design.triple, [0.1] * design.triple.n, duration=10.0, max_evaluations=20_000)
    run = simulate_linear(design.law(), design.triple, [0.1] * design.triple.n, duration=10.0,
                          max_evaluations=20_000)  # the nominal law needs far fewer
    assert not run.metrics["diverged"]
