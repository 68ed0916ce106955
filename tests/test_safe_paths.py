"""Issue 14, defect 1 (data loss): ``export-jsbsim --install-root`` must never delete or write outside
the folder the user named, whatever the aircraft file's ``model`` says.

Before the fix, ``aircraft_root`` ran ``shutil.rmtree(dest / "aircraft" / model)`` with ``model``
taken unchecked from the aircraft TOML: an absolute ``model`` deleted that directory anywhere, a
``../..`` one climbed out of ``dest``. Each test plants a victim folder with a file in it and checks
it is still there, byte for byte, after the attempt; and that the attempt wrote nothing.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from flightsmc.cli import main
from flightsmc.errors import AircraftError, OutputError
from flightsmc.flight.aircraft import load_aircraft
from flightsmc.flight.jsbsim_root import aircraft_root
from flightsmc.safe_io import confined, plain_name, remove_tree

ROOT = Path(__file__).resolve().parents[1]


def _victim(tmp_path: Path) -> Path:
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "sub" / "precious.txt").write_text("keep me")
    return victim


def _intact(victim: Path) -> bool:
    return (victim / "sub" / "precious.txt").read_text() == "keep me"


def _aircraft_with_model(tmp_path: Path, model: str) -> Path:
    text = (ROOT / "aircraft" / "f16.toml").read_text().replace('model = "f16"', f"model = {model!r}", 1)
    assert f"model = {model!r}" in text
    path = tmp_path / "evil.toml"
    path.write_text(text)
    return path


def _small_design(tmp_path: Path) -> Path:
    from reference_systems import thesis_triple

    from flightsmc.methods import design

    return design(thesis_triple("thesis-4.9.2"), "static").save(tmp_path / "design.json")


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*")) if folder.exists() else []


@pytest.mark.parametrize("kind", ["absolute", "climbing"])
def test_export_refuses_a_model_that_is_a_path_and_touches_nothing(tmp_path, capsys, kind):
    victim = _victim(tmp_path)
    work = tmp_path / "work"
    work.mkdir()
    model = str(victim) if kind == "absolute" else "../../../victim"
    if kind == "climbing":  # root/aircraft/../../../victim is tmp_path/victim
        assert (work / "root" / "aircraft" / model).resolve() == victim.resolve()
    aircraft = _aircraft_with_model(tmp_path, model)
    design = _small_design(tmp_path)
    out, root = work / "system.xml", work / "root"
    status = main(["export-jsbsim", str(design), "--aircraft", str(aircraft), "--channel", "longitudinal_att",
                   "-o", str(out), "--install-root", str(root)])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "key 'model'" in err and "plain name" in err and str(aircraft) in err
    assert _intact(victim)
    assert not out.exists() and not root.exists() and _files(work) == []


@pytest.mark.parametrize("model", ["/tmp", "..", "../victim", "a/b", ".hidden", "", "x" * 200])
def test_aircraft_file_model_and_root_refuse_paths(tmp_path, model):
    victim = _victim(tmp_path)
    with pytest.raises(AircraftError, match="plain name"):
        load_aircraft(_aircraft_with_model(tmp_path, model))
    dest = tmp_path / "dest"
    with pytest.raises(AircraftError, match="plain name"):
        aircraft_root(model, {}, dest)  # the library function checks too, before writing anything
    assert _intact(victim) and not dest.exists()


def test_a_link_in_the_root_is_not_followed_out(tmp_path):
    """dest/aircraft/f16 planted as a link to the victim: the old copy is removed only inside dest."""
    victim = _victim(tmp_path)
    dest = tmp_path / "dest"
    (dest / "aircraft").mkdir(parents=True)
    (dest / "aircraft" / "f16").symlink_to(victim, target_is_directory=True)
    with pytest.raises(OutputError, match="leads outside"):
        aircraft_root("f16", {"flightsmc_x": "<system/>"}, dest)
    assert _intact(victim)


def test_a_catalogue_entry_leading_out_of_the_installed_tree_is_refused(tmp_path):
    """The model is read only from the installed aircraft/ tree: a link there pointing elsewhere is refused."""
    src = tmp_path / "jsbsim"
    (src / "aircraft").mkdir(parents=True)
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "m.xml").write_text("<fdm_config></fdm_config>")
    (src / "aircraft" / "m").symlink_to(outside, target_is_directory=True)
    with pytest.raises(AircraftError, match="leads outside"):
        aircraft_root("m", {}, tmp_path / "dest", source_root=src)
    assert not (tmp_path / "dest").exists()


def test_catalogue_lookup_by_name_is_a_name():
    with pytest.raises(AircraftError, match="plain name"):
        load_aircraft("../aircraft/f16")


def test_path_helpers(tmp_path):
    assert plain_name("f16", "model") == "f16"
    for bad in ("..", "../x", "/x", "a/b", "a\\b", ".x", "-x", "a..b", "", None, 3):
        with pytest.raises(OutputError):
            plain_name(bad, "name")
    assert confined(tmp_path, "a", "b") == tmp_path.resolve() / "a" / "b"
    for parts in (("..", "x"), ("/etc",), ("a", "../../x")):
        with pytest.raises(OutputError, match="leads outside"):
            confined(tmp_path, *parts)
    victim = _victim(tmp_path)
    for target in (tmp_path, victim.parent.parent, victim):  # root itself, above it, beside it
        with pytest.raises(OutputError):
            remove_tree(target, tmp_path / "root")
    assert _intact(victim)
    inside = tmp_path / "root" / "old"
    (inside / "deep").mkdir(parents=True)
    remove_tree(inside, tmp_path / "root")
    assert not inside.exists() and (tmp_path / "root").is_dir()
