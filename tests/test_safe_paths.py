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


def _jsbsim_like_root(tmp_path: Path) -> Path:
    """A JSBSim data folder of our own: model ``m`` (with a file of the user's beside it), engine/, systems/."""
    src = tmp_path / "jsbsim"
    (src / "aircraft" / "m").mkdir(parents=True)
    (src / "aircraft" / "m" / "m.xml").write_text("<fdm_config>\n</fdm_config>\n")
    (src / "aircraft" / "m" / "notes.txt").write_text("keep me")
    for sub in ("engine", "systems"):
        (src / sub).mkdir()
        (src / sub / f"{sub}.xml").write_text("<x/>")
    return src


@pytest.mark.parametrize("where", ["the root itself", "its aircraft folder"])
def test_a_root_is_never_written_into_the_jsbsim_data_it_copies_from(tmp_path, where):
    src = _jsbsim_like_root(tmp_path)
    before = {p: p.read_bytes() for p in _files(src) if p.is_file()}
    dest = src if where == "the root itself" else src / "aircraft"
    with pytest.raises(OutputError, match="JSBSim data the model is copied from"):
        aircraft_root("m", {"flightsmc_x": "<system/>"}, dest, source_root=src)
    assert {p: p.read_bytes() for p in _files(src) if p.is_file()} == before


def test_a_model_folder_flightsmc_did_not_write_is_refused_not_replaced(tmp_path):
    """A user's JSBSim root with their own ``aircraft/m``: refused, naming it; every file of theirs as it was."""
    src = _jsbsim_like_root(tmp_path)
    user = tmp_path / "user_root"
    (user / "aircraft" / "m").mkdir(parents=True)
    (user / "aircraft" / "m" / "m.xml").write_text("<fdm_config>mine</fdm_config>")
    (user / "aircraft" / "m" / "Systems").mkdir()
    (user / "aircraft" / "m" / "Systems" / "autopilot.xml").write_text("<system>mine</system>")
    before = {p: p.read_bytes() for p in _files(user) if p.is_file()}
    with pytest.raises(OutputError, match=r"aircraft/m exists and was not written by flightsmc"):
        aircraft_root("m", {"flightsmc_x": "<system/>"}, user, source_root=src)
    assert {p: p.read_bytes() for p in _files(user) if p.is_file()} == before


def test_a_root_of_its_own_is_rewritten_and_holds_no_link(tmp_path):
    """Written twice into the same folder: the second export replaces the first's model copy (its own, marked), the
    copied engine/ and systems/ are folders, not links into the installed data."""
    from flightsmc.flight.jsbsim_root import OWN_COPY_MARKER

    src = _jsbsim_like_root(tmp_path)
    dest = tmp_path / "root"
    aircraft_root("m", {"flightsmc_a": "<system name='a'/>"}, dest, source_root=src)
    aircraft_root("m", {"flightsmc_b": "<system name='b'/>"}, dest, source_root=src)
    model = dest / "aircraft" / "m"
    assert (model / OWN_COPY_MARKER).is_file()
    assert sorted(p.name for p in (model / "Systems").iterdir()) == ["flightsmc_b.xml"]
    assert 'system file="flightsmc_b"' in (model / "m.xml").read_text()
    assert 'flightsmc_a' not in (model / "m.xml").read_text()
    assert not any(p.is_symlink() for p in _files(dest))
    assert (dest / "engine" / "engine.xml").read_text() == "<x/>" and (dest / "systems").is_dir()


def test_export_cli_refuses_a_users_model_folder_in_one_line(tmp_path, capsys):
    """``export-jsbsim --install-root`` pointed at a JSBSim root whose ``aircraft/f16`` is the user's: exit 2, one
    line naming the folder, their files intact, no system XML written."""
    from reference_systems import f16_longitudinal_att

    from flightsmc.methods import design

    path = design(f16_longitudinal_att(), "static", flight_tuning=False).save(tmp_path / "design.json")
    user = tmp_path / "user_root"
    (user / "aircraft" / "f16").mkdir(parents=True)
    (user / "aircraft" / "f16" / "f16.xml").write_text("<fdm_config>mine</fdm_config>")
    out = tmp_path / "system.xml"
    status = main(["export-jsbsim", str(path), "--aircraft", "f16", "--channel", "longitudinal_att", "-o", str(out),
                   "--install-root", str(user)])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "aircraft/f16 exists and was not written by flightsmc" in err
    assert (user / "aircraft" / "f16" / "f16.xml").read_text() == "<fdm_config>mine</fdm_config>"
    assert sorted(p.name for p in (user / "aircraft" / "f16").iterdir()) == ["f16.xml"]
    assert not out.exists()


def test_two_points_naming_one_condition_are_refused_before_any_work(tmp_path):
    """Two spellings of one flight condition would write one recording and one metrics file for two flights."""
    from flightsmc.catalogue import load_scenario
    from flightsmc.errors import SimulationError
    from flightsmc.scenario import check_distinct_points, run_scenario

    out = tmp_path / "out"
    with pytest.raises(SimulationError, match=r"'mach=0.30,alt_ft=5000.0' and 'mach=0.3,alt_ft=5000' are the same"):
        run_scenario(load_scenario("f16_lateral").SPEC, out=out, quiet=True,
                     flight_points=["mach=0.3,alt_ft=5000", "mach=0.30,alt_ft=5000.0"])
    assert not out.exists()
    check_distinct_points(["mach=0.3,alt_ft=5000", "mach=0.3,alt_ft=5001"])  # distinct conditions pass


def test_an_error_leaves_no_folder_it_created(tmp_path):
    """``output_folder``: on an error the folders it made are removed while empty; a folder that existed, or one a
    finished flight wrote into, stays."""
    from flightsmc.scenario import output_folder

    def fail(path, write=False):
        with pytest.raises(RuntimeError), output_folder(path) as out:
            if write:
                (out / "run.rrd").write_text("finished")
            raise RuntimeError("trim failed")

    fail(tmp_path / "a" / "b" / "c")
    assert sorted(tmp_path.iterdir()) == []
    (tmp_path / "mine").mkdir()
    fail(tmp_path / "mine" / "out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"] and not any((tmp_path / "mine").iterdir())
    fail(tmp_path / "mine")
    assert (tmp_path / "mine").is_dir()
    fail(tmp_path / "w" / "out", write=True)
    assert (tmp_path / "w" / "out" / "run.rrd").read_text() == "finished"


@pytest.fixture(scope="module")
def f16_static_design(tmp_path_factory):
    from reference_systems import f16_longitudinal_att

    from flightsmc.methods import design

    return design(f16_longitudinal_att(), "static", flight_tuning=False).save(
        tmp_path_factory.mktemp("d") / "design.json")


def test_fly_at_a_point_that_does_not_trim_leaves_no_output_folder(tmp_path, capsys, f16_static_design):
    out = tmp_path / "runs" / "fly"
    assert main(["fly", str(f16_static_design), "--point", "vc_kts=40,alt_ft=5000", "--out", str(out),
                 "--duration", "5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err and "cannot be trimmed" in err, err
    assert not (tmp_path / "runs").exists()


def test_a_flight_departed_at_its_first_frame_is_a_row(tmp_path, capsys, f16_static_design):
    """Trimmed in an 80° climb, the F-16 is beyond the pitch limit before the law runs once: a departed row with no
    step flown, and its recording, not a crash."""
    out = tmp_path / "fly"
    assert main(["fly", str(f16_static_design), "--point", "mach=0.3,alt_ft=5000,gamma_deg=80", "--out", str(out),
                 "--duration", "5", "--fail-on-departure"]) == 1
    import json

    row, = json.loads((out / "summary.json").read_text())["runs"]
    assert row["end_reason"].startswith("departed: pitch 8") and not row["stable"]
    assert row["flight_peaks"]["theta_deg"] > 60.0 and Path(row["rrd"]).is_file()
