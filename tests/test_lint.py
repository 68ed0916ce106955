"""The code base stays `ruff` clean (the rules are in pyproject.toml)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which("ruff")
    cmd = [ruff] if ruff else [sys.executable, "-m", "ruff"]
    try:
        proc = subprocess.run([*cmd, "check", "flightsmc", "tests", "scenarios"], cwd=ROOT, capture_output=True,
                              text=True, timeout=120)
    except FileNotFoundError:
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_import_layers_are_one_way():
    """The import-linter contract of pyproject.toml: no module imports a layer above its own."""
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    proc = subprocess.run([exe], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]


def test_import_layers_catch_a_deliberate_back_edge(tmp_path):
    """The same contract on a copy of the package where the triple (bottom layer) imports the scenarios: broken."""
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    shutil.copytree(ROOT / "flightsmc", tmp_path / "flightsmc", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    triple = tmp_path / "flightsmc" / "triple.py"
    triple.write_text(triple.read_text() + "\nfrom . import scenario  # noqa: E402,F401  deliberate back-edge\n")
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    proc = subprocess.run([exe], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode != 0
    assert "flightsmc.triple is not allowed to import flightsmc.scenario" in proc.stdout


def test_no_private_name_crosses_a_module():
    """``from X import _name`` between flightsmc's modules (or from a test) would couple them to internals."""
    import ast

    crossing = []
    for path in sorted([*(ROOT / "flightsmc").rglob("*.py"), *(ROOT / "tests").glob("*.py"),
                        *(ROOT / "scenarios").glob("*.py")]):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                if private:
                    crossing.append(f"{path.relative_to(ROOT)}: from {'.' * node.level}{node.module or ''} "
                                    f"import {', '.join(private)}")
    assert not crossing, "\n".join(crossing)


def test_no_test_edits_the_import_path():
    """Tests load scenarios through ``flightsmc.catalogue`` (as a user's installed package does), never by
    putting a folder on ``sys.path``."""
    import ast

    edits = []
    for path in sorted((ROOT / "tests").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Attribute) and node.attr == "path" and isinstance(node.value, ast.Name)
                    and node.value.id == "sys"):
                edits.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not edits, "sys.path used in " + ", ".join(edits)
