"""The package installs like any other (issue 16): a built wheel, installed in a fresh venv, works from an empty folder.

Built with ``pip wheel`` and installed without dependencies into a venv that sees the test environment's
site-packages (jsbsim, numpy ... are there already), so that the flightsmc imported is the wheel's, with its
catalogue and scenarios found through importlib.resources, not the checkout.
"""

import json
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.jsbsim, pytest.mark.slow]


def _run(args, cwd, env, timeout=600):
    proc = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (args, proc.stdout[-2000:], proc.stderr[-2000:])
    return proc.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    base = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(base / "dist")], base,
         dict(os.environ))
    wheel = next((base / "dist").glob("flightsmc-*.whl"))
    env_dir = base / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "FLIGHTSMC_AIRCRAFT_DIR")}
    env["PATH"] = f"{env_dir / 'bin'}{os.pathsep}{env['PATH']}"
    _run([str(python), "-m", "pip", "install", "--no-deps", "--force-reinstall", "-q", str(wheel)], base, env)
    work = base / "empty"
    work.mkdir()
    return python, work, env


@pytest.mark.slow
def test_the_wheel_runs_the_whole_chain_from_an_empty_folder(installed):
    python, work, env = installed
    fs = [str(python), "-m", "flightsmc.cli"]
    where = _run([str(python), "-c", "import flightsmc, flightsmc.catalogue as c; print(flightsmc.__file__); "
                  "print(c.aircraft_dir()); print(c.scenario_dir())"], work, env).split()
    assert all("site-packages" in w and str(ROOT) not in w for w in where), where  # the wheel's own files
    point = "mach=0.45,alt_ft=10000"
    assert "trimmed" in _run([*fs, "trim", "f16", "--point", point], work, env)
    _run([*fs, "linearize", "f16", "--point", point, "--channel", "longitudinal_att", "-o", "t.json"], work, env)
    _run([*fs, "design", "t.json", "--method", "static", "-o", "d.json"], work, env)
    _run([*fs, "fly", "d.json", "--point", point, "--duration", "5", "--out", "fly"], work, env)
    assert json.loads((work / "fly" / "summary.json").read_text())["runs"][0]["stable"]
    listing = _run([*fs, "scenario", "list"], work, env)
    assert "f16_longitudinal" in listing and "f16_thesis_lateral" in listing
    # A shipped scenario from the wheel's own data: the lateral one (its design takes seconds; the main job's tuned
    # design, a minute, is flown from the source tree by tests/test_closed_loop.py).
    _run([*fs, "scenario", "run", "f16_lateral", "--duration", "10", "--out", "sc"], work, env)
    rows = json.loads((work / "sc" / "summary.json").read_text())["runs"]
    assert len(rows) == 3 and all(r["stable"] for r in rows)
    assert sorted(p.name for p in work.iterdir()) == ["d.json", "fly", "sc", "t.json"]  # nothing else written


@pytest.mark.slow
def test_the_readme_python_example_runs(installed):
    # The README's ten-line example (the same as flightsmc/__init__.py's docstring), run as a user would.
    python, work, env = installed
    import flightsmc

    readme = (ROOT / "README.md").read_text()
    code = readme.split("```python\n", 1)[1].split("```", 1)[0]
    assert code.strip().splitlines() == [line[4:] for line in flightsmc.__doc__.split("::", 1)[1].strip(
        "\n").split("\n\nThe names below")[0].splitlines()]  # the two copies agree
    out = _run([str(python), "-c", code], work, env)
    lines = out.split()
    assert lines[0] == "observer" and lines[1] == "completed" and float(lines[2]) < 0.0125
