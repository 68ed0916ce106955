"""The README's "Your own aircraft" example, run as written (in an empty folder, no environment variable):
draft the T38's catalogue file, check it, linearise, design and fly. The flight completes and tracks its command."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _example() -> list[list[str]]:
    section = README.read_text().split("## Your own aircraft", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```sh\n(.*?)```", section, re.S).group(1)
    return [shlex.split(line) for line in block.strip().splitlines()]


@pytest.mark.jsbsim
def test_the_readmes_own_aircraft_example_flies(tmp_path, monkeypatch, capsys):
    from flightsmc.cli import main

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("FLIGHTSMC_AIRCRAFT_PATH", raising=False)
    monkeypatch.delenv("FLIGHTSMC_AIRCRAFT_DIR", raising=False)
    commands = _example()
    assert [c[:2] for c in commands] == [["flightsmc", "aircraft"]] * 2 + [["flightsmc", c] for c in
                                                                           ("linearize", "design", "fly")]
    for argv in commands:
        assert main(argv[1:]) == 0, (argv, capsys.readouterr().err)
    summary = json.loads(next(tmp_path.glob("out/fly-*/summary.json")).read_text())
    run = summary["runs"][0]
    assert summary["aircraft"] == "T38" and run["end_reason"] == "completed" and run["stable"]
    step = 0.05  # the example's theta command [rad]
    assert run["tracking_rms"]["theta"] < 0.1 * step  # about 0.0015 rad flown on 2-core AMD EPYC, jsbsim 1.3.3
