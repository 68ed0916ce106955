"""`flightsmc aircraft new|check|list`: a catalogue file drafted from a JSBSim model (flightsmc.flight.scaffold)."""

import tomllib

import pytest

from flightsmc.cli import main
from flightsmc.errors import AircraftError
from flightsmc.flight.aircraft import load_aircraft
from flightsmc.flight.scaffold import COMMANDS, draft_text, jsbsim_models, read_model, scaffold

# A model of our own in a JSBSim root of our own (the layout of jsbsim's aircraft/): elevator through a summer
# with a clipto, an aerosurface_scale to radians and a rate-limited actuator; the rudder in a system file of the
# model's Systems/ folder, through a kinematic; the aileron with no rate declared anywhere.
_MODEL = """<?xml version="1.0"?>
<fdm_config name="Testbird" version="2.0">
 <propulsion>
  <engine file="jet"/>
  <engine file="jet"/>
 </propulsion>
 <ground_reactions>
  <contact type="BOGEY" name="NOSE"><retractable>1</retractable></contact>
 </ground_reactions>
 <system file="yaw"/>
 <flight_control name="test">
  <channel name="Pitch">
   <summer name="Pitch Sum">
    <input>fcs/elevator-cmd-norm</input>
    <input>fcs/pitch-trim-cmd-norm</input>
    <clipto><min>-0.8</min><max>0.9</max></clipto>
   </summer>
   <aerosurface_scale name="fcs/elevator-control">
    <input>fcs/pitch-sum</input>
    <range><min>-0.3</min><max>0.2</max></range>
   </aerosurface_scale>
   <actuator name="fcs/elevator-actuator">
    <input>fcs/elevator-control</input>
    <rate_limit>1.2</rate_limit>
    <output>fcs/elevator-pos-rad</output>
   </actuator>
  </channel>
  <channel name="Roll">
   <aerosurface_scale name="Aileron Control">
    <input>-fcs/aileron-cmd-norm</input>
    <range><min>-0.35</min><max>0.35</max></range>
    <output>fcs/aileron-pos-rad</output>
   </aerosurface_scale>
  </channel>
 </flight_control>
</fdm_config>
"""

_YAW = """<?xml version="1.0"?>
<system name="yaw">
 <channel name="Yaw">
  <kinematic name="Rudder Position">
   <input>fcs/rudder-cmd-norm</input>
   <traverse>
    <setting><position>-1</position><time>0</time></setting>
    <setting><position>1</position><time>0.5</time></setting>
   </traverse>
   <output>fcs/rudder-pos-norm</output>
  </kinematic>
 </channel>
</system>
"""


@pytest.fixture()
def root(tmp_path):
    folder = tmp_path / "root" / "aircraft" / "Testbird"
    (folder / "Systems").mkdir(parents=True)
    (folder / "Testbird.xml").write_text(_MODEL)
    (folder / "Systems" / "yaw.xml").write_text(_YAW)
    (tmp_path / "root" / "engine").mkdir()
    (tmp_path / "root" / "engine" / "jet.xml").write_text("<turbine_engine name='jet'/>")
    return tmp_path / "root"


def test_declared_limits_and_rates_are_read_through_the_fcs_chain(root):
    facts = read_model("Testbird", root)
    e, a, r, t = (facts.commands[k] for k in ("elevator", "aileron", "rudder", "throttle"))
    # The clipto of the summer the command feeds: the command's limits.
    assert (e.min.value, e.max.value) == (-0.8, 0.9) and "Pitch Sum" in e.min.source
    # 1.2 rad/s at the actuator, 0.3 rad per unit of command (the larger half of the range): 4 per second.
    assert e.rate_limit.value == pytest.approx(1.2 / 0.3) and "<rate_limit> 1.2" in e.rate_limit.source
    assert e.surfaces == ("fcs/elevator-pos-rad",)
    # The system file's kinematic: from -1 to 1 in 0.5 s, scaled by its last position (1): 4 per second.
    assert r.rate_limit.value == pytest.approx(4.0) and "kinematic" in r.rate_limit.source
    # Nothing declared: the guesses, marked by a missing source.
    assert a.rate_limit.source is None and a.rate_limit.value == COMMANDS["aileron"][2]
    assert (a.min.value, a.max.value) == (-1.0, 1.0)  # aerosurface_scale's default domain
    assert t.mirror == ("fcs/throttle-cmd-norm[1]",) and facts.engine_kind == "turbine"
    assert facts.retractable_gear and not facts.flaps and facts.pitch_trim


def test_the_draft_marks_its_guesses_and_loads(root, tmp_path):
    text = draft_text(read_model("Testbird", root), points=["vc_kts=300,alt_ft=10000"])
    data = tomllib.loads(text)
    assert data["inputs"]["elevator"]["rate_limit"] == pytest.approx(4.0)
    assert data["inputs"]["throttle"]["mirror"] == ["fcs/throttle-cmd-norm[1]"]
    assert data["properties"]["gear/gear-cmd-norm"] == 0.0 and "fcs/flap-cmd-norm" not in data["properties"]
    assert set(data["channels"]) == {"longitudinal", "longitudinal_att", "lateral", "lateral_full"}
    block = text[text.index("[inputs.aileron]"):text.index("[inputs.rudder]")]
    assert "# rate limit a guess" in block
    assert "# thrust scale: a guess" in text
    path = tmp_path / "Testbird.toml"
    path.write_text(text)
    ac = load_aircraft(path)
    assert ac.channel("longitudinal").outputs == ("q", "V") and ac.inputs["rudder"].rate_limit == pytest.approx(4.0)


def test_c172x_aileron_rate_is_its_actuators():
    # c172x.xml: aileron command -> aerosurface_scale range [-20, 15] deg x 0.01745 -> actuator <rate_limit> 1.57
    # rad/s; in command units the rate is 1.57 / (20 x 0.01745) per second.
    aileron = read_model("c172x").commands["aileron"]
    assert aileron.rate_limit.value == pytest.approx(1.57 / (20 * 0.01745))
    assert "fcs/left-aileron-actuator" in aileron.rate_limit.source


def test_an_unknown_model_names_the_models_available(capsys):
    with pytest.raises(AircraftError, match="no JSBSim model 'NoSuchPlane'.*T38"):
        read_model("NoSuchPlane")
    with pytest.raises(AircraftError, match="did you mean 'T38'"):
        read_model("t38")
    assert main(["aircraft", "new", "NoSuchPlane"]) == 2
    err = capsys.readouterr().err
    assert "c310" in err and err.count("\n") == 1 and "Traceback" not in err


def test_a_model_without_an_engine_is_refused():
    with pytest.raises(AircraftError, match="no engine"):
        scaffold("SGS")


def test_an_existing_file_is_refused_with_one_line(tmp_path, capsys):
    out = tmp_path / "T38.toml"
    out.write_text("mine\n")
    assert main(["aircraft", "new", "T38", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err and err.count("\n") == 1
    assert out.read_text() == "mine\n"


def test_list_shows_the_catalogue_and_the_models(capsys):
    assert main(["aircraft", "list"]) == 0
    out = capsys.readouterr().out
    assert "f16" in out and "(in the catalogue as c172x)" in out and "  T38" in out
    assert set(jsbsim_models()) >= {"T38", "c310", "A4", "f16"}


@pytest.mark.jsbsim
def test_scaffolded_t38_loads_trims_and_checks(tmp_path, capsys):
    from flightsmc.flight.fdm import new_session
    from flightsmc.flight.trim import trim

    out = tmp_path / "T38.toml"
    assert main(["aircraft", "new", "T38", "-o", str(out)]) == 0
    ac = load_aircraft(out)
    assert ac.model == "T38" and ac.inputs["throttle"].mirror == ("fcs/throttle-cmd-norm[1]",)
    session = new_session(ac)
    assert session.has(ac.inputs["elevator"].property)
    # The measured thrust scale is about throttle units: 1 / (dT/dthrottle) from steps at the first point.
    tp = trim(ac, ac.flight_points[0])
    assert tp.max_residual <= ac.trim.tolerance and tp.conditions["alpha_rad"] < 0.2
    assert 1e-5 < ac.outputs["thrust"].scale < 1e-3
    capsys.readouterr()
    assert main(["aircraft", "check", str(out), "--point", ac.flight_points[0].label]) == 0
    text = capsys.readouterr().out
    for ch in ("longitudinal", "longitudinal_att", "lateral", "lateral_full"):
        assert f"  {ch} " in text
    assert "rank(CB) 2/2" in text and "auto: static" in text and "all trimmed and analysed" in text


@pytest.mark.jsbsim
def test_a_model_that_needs_flightgear_is_one_line_not_a_traceback(tmp_path, capsys):
    """JSBSim's L17 reads ``fcs/flaps-pos-deg``, which only FlightGear defines: its run_ic raised a RuntimeError
    through every command that opens a session; Session.run_ic now says so as an AircraftError."""
    from flightsmc.cli import main

    out = tmp_path / "L17.toml"
    assert main(["aircraft", "new", "L17", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "JSBSim cannot initialise model 'L17'" in err and "Traceback" not in err, err
    assert not out.exists()
