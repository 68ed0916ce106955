"""The tested dependency versions: ``constraints.txt`` pins what the suite passed with, inside the declared ranges."""

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    return pins


def test_every_declared_dependency_is_pinned_inside_its_range():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = [Requirement(r) for r in project["dependencies"] + project["optional-dependencies"]["test"]]
    pins = _pins()
    for req in declared:
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is declared in pyproject.toml but not pinned in constraints.txt"
        assert req.specifier.contains(pins[name], prereleases=True), (
            f"constraints.txt pins {req.name}=={pins[name]}, outside the declared {req.specifier}")


def test_numerical_dependencies_have_an_upper_bound():
    """An untested major version (numpy 3, scipy 2, python-control 0.11, slycot 0.8) is not installed silently."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {canonicalize_name(Requirement(r).name): Requirement(r) for r in project["dependencies"]}
    for name in ("numpy", "scipy", "control", "slycot", "jsbsim"):
        assert any(s.operator in ("<", "==") for s in declared[name].specifier), f"{name}: no upper bound"


def test_the_readmes_set_up_commands_install_with_the_constraints():
    block = re.search(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1).splitlines()
    assert len(block) == 2
    assert all(line.startswith("python -m pip install -c constraints.txt -e ") for line in block)
