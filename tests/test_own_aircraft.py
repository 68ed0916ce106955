"""Designs carry their aircraft: a triple linearised from a user's own catalogue file (outside the shipped
catalogue) records a copy of it (``operating_point.aircraft_file``: name, text, SHA-256), so ``fly`` and
``export-jsbsim`` of a design made from it work from another folder after the file has moved, with no environment
variable; ``--aircraft FILE`` overrides it; ``FLIGHTSMC_AIRCRAFT_PATH`` adds folders to the catalogue; an unknown
aircraft's error says how to point at a file. Before, ``fly`` answered ``unknown aircraft 'T38'`` (exit 2)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from flightsmc.errors import AircraftError, TripleError
from flightsmc.flight.aircraft import CATALOGUE_DIR, aircraft_of, load_aircraft

pytestmark = pytest.mark.jsbsim


def _own_copy(folder: Path, name: str = "myf16") -> Path:
    """The shipped F-16 file under a name the catalogue does not have, as a user's own file."""
    text = (CATALOGUE_DIR / "f16.toml").read_text().replace('name = "f16"', f'name = "{name}"', 1)
    assert f'name = "{name}"' in text
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def own_design(tmp_path_factory):
    """A static design of the user's own file's longitudinal_att channel, saved; the file then moved away."""
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.methods import design

    home = tmp_path_factory.mktemp("own")
    toml = _own_copy(home / "aircraft")
    tp = trim(str(toml), "mach=0.30,alt_ft=5000")
    assert tp.aircraft == "myf16" and tp.aircraft_path == str(toml.resolve())
    triple = linearise(tp, "longitudinal_att")  # finds the file through the trim point, not by name
    path = design(triple, "static", flight_tuning=False).save(home / "design.json")
    moved = toml.rename(home / "elsewhere.toml")
    return path, moved


def test_a_design_of_a_users_own_file_flies_and_exports_after_the_file_moved(own_design, tmp_path, monkeypatch,
                                                                             capsys):
    from flightsmc.cli import main

    path, _ = own_design
    monkeypatch.delenv("FLIGHTSMC_AIRCRAFT_PATH", raising=False)
    monkeypatch.chdir(tmp_path)
    copy = json.loads(path.read_text())["triple"]["operating_point"]["aircraft_file"]
    assert copy["name"] == "myf16.toml" and 'name = "myf16"' in copy["toml"]
    assert main(["fly", str(path), "--duration", "2", "--out", "fly"]) == 0
    assert "static design of myf16" in capsys.readouterr().out
    assert json.loads((tmp_path / "fly" / "summary.json").read_text())["runs"][0]["end_reason"] == "completed"
    assert main(["export-jsbsim", str(path), "-o", "xml"]) == 0
    assert (tmp_path / "xml" / "flightsmc_longitudinal_att.xml").is_file()


def test_a_design_prefers_the_catalogues_file_only_when_it_is_the_same(own_design, tmp_path, monkeypatch):
    path, moved = own_design
    op = json.loads(path.read_text())["triple"]["operating_point"]
    monkeypatch.setenv("FLIGHTSMC_AIRCRAFT_PATH", str(tmp_path))
    same = tmp_path / "myf16.toml"
    same.write_text(op["aircraft_file"]["toml"])
    assert aircraft_of(op).path == same  # found by name and the same file: that one
    same.write_text(op["aircraft_file"]["toml"].replace("F-16 airframe", "edited", 1) + "\n")
    entry = aircraft_of(op)  # another file of that name: the design's own copy
    assert entry.path.name == "the design's copy of myf16.toml" and entry.sha256 == op["aircraft_file"]["sha256"]
    assert aircraft_of(op, moved).path == moved  # --aircraft FILE overrides


def test_an_edited_copy_is_refused_rather_than_flown(own_design, tmp_path, capsys):
    from flightsmc.cli import main

    path, _ = own_design
    data = json.loads(path.read_text())
    data["triple"]["operating_point"]["aircraft_file"]["toml"] += "\n# edited\n"
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(data))
    assert main(["fly", str(edited), "--duration", "1", "--out", str(tmp_path / "f")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sha256 does not match its text" in err, err
    from flightsmc.triple import DesignTriple

    with pytest.raises(TripleError, match="aircraft_file: its sha256 does not match"):
        DesignTriple.from_dict(data["triple"])


def test_the_search_path_adds_to_the_catalogue_and_an_unknown_name_says_how_to_point_at_a_file(tmp_path,
                                                                                              monkeypatch):
    monkeypatch.setenv("FLIGHTSMC_AIRCRAFT_PATH", os.pathsep.join([str(tmp_path / "missing"), str(tmp_path)]))
    _own_copy(tmp_path, "mine")
    assert load_aircraft("mine").path == tmp_path / "mine.toml"
    assert load_aircraft("f16").path == CATALOGUE_DIR / "f16.toml"  # the shipped catalogue is still there
    with pytest.raises(AircraftError, match=r"unknown aircraft 'T38': .*--aircraft FILE.*FLIGHTSMC_AIRCRAFT_PATH"):
        load_aircraft("T38")
