"""Campaigns that compare controllers side by side (issue 13) and draw their summary with matplotlib and
Rerun (issue 15).

Invariants: a controller may name any registered method (the lqg/lqi baselines keep their own Bryson
weights: the scenario's sliding-mode tuning is not passed to them) and is designed at the rate it is
flown; an effectiveness draw reaches the flight (a factor 1 changes nothing, 0.5 changes it) and
leaves every other draw alone; the side-by-side summary names the better controller by success rate,
then worst case; the pictures are matplotlib PNGs of the stated size that are not blank; ``campaign.rrd``
holds one series per controller and metric, one sample per run, equal to the results.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from rrd_reader import read_points, read_properties, series_colours, series_names

from flightsmc import campaign as cp
from flightsmc.campaign.figures import ENVELOPE_SIZE_PX, MONTECARLO_SIZE_PX
from flightsmc.errors import CampaignError
from flightsmc.record import entity_part

ROOT = Path(__file__).resolve().parents[1]
POINTS = ["mach=0.3,alt_ft=5000", "mach=0.45,alt_ft=10000"]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _head(extra_campaign: str = "", name: str = "b") -> str:
    return (f'[campaign]\nname = "{name}"\naircraft = "f16"\nchannel = "longitudinal_att"\nmaster_seed = 5\n'
            f'runs = 4\n{extra_campaign}[flight]\npoints = ["mach=0.3,alt_ft=5000"]\n')


# -- the campaign file -----------------------------------------------------------------------------

def test_a_scenarios_acceptable_rms_never_becomes_model_followings_shaping_scale():
    # output_scale is the flight tuning's acceptable RMS in a scenario and the plant's scaling before loop shaping
    # in model following (thesis §7.3.2): the main job's 0.005 rad / 1.5 ft/s reached the shaping before. The
    # sliding-mode methods with a flight tuning keep it; the region, the rate and the integrals still pass.
    from flightsmc.catalogue import load_scenario
    from flightsmc.scenario import options_for

    opts = dict(load_scenario("f16_longitudinal").SPEC.options()) | {"region": "re_max=-1", "controller_hz": 60.0}
    mf = options_for("model_following", opts)
    assert "output_scale" not in mf and mf["region"] == "re_max=-1" and mf["controller_hz"] == 60.0
    for method in ("static", "compensator", "observer"):
        assert options_for(method, opts)["output_scale"] == opts["output_scale"]


def test_an_observer_option_given_by_a_scenario_reaches_no_other_method():
    # A scenario may give the observer's delta and K_gamma (method_options): a static or compensator design's delta
    # bounds another switching function, and K_gamma is the observer's alone. Before, such a scenario flown with
    # --method static failed: "method 'static' takes no option(s) ['K_gamma']", and would have taken the observer's
    # delta as its own boundary layer.
    from dataclasses import replace

    from flightsmc.catalogue import load_scenario
    from flightsmc.methods import method as method_entry

    spec = replace(load_scenario("f16_longitudinal").SPEC, method_options={"observer": {"delta": 30.0, "K_gamma": 0.3}})
    assert spec.options()["delta"] == spec.options("observer")["delta"] == 30.0 and spec.options()["K_gamma"] == 0.3
    for other in ("static", "compensator", "model_following", "lqg", "lqi"):
        opts = spec.options(other)
        assert "delta" not in opts and "K_gamma" not in opts, other
        assert set(opts) <= method_entry(other).option_names() | {"integral", "tuning_points", "tuning_actuator_tau_s"}
    assert spec.options("static")["integral"] == "theta,V"
    # Keyed by method: a copy of the scenario made static (as tests/test_jsbsim_export.py makes one) takes none.
    assert "K_gamma" not in replace(spec, method="static").options()


def test_shipped_baseline_campaign_compares_the_main_job_with_the_lqg():
    from flightsmc.catalogue import load_scenario
    from flightsmc.scenario import options_for

    c = cp.load_campaign(ROOT / "scenarios" / "f16_baseline_campaign.toml")
    spec = load_scenario("f16_longitudinal").SPEC
    smc, lqg = c.controllers
    assert (smc.name, lqg.name, c.runs) == ("smc", "lqg", 200)
    assert c.flight_points == ("mach=0.3,alt_ft=5000", "mach=0.45,alt_ft=10000", "mach=0.5,alt_ft=15000")
    assert smc.design_point == lqg.design_point == "mach=0.3,alt_ft=5000"
    # The SMC is the main job's design: its method and its flight tuning (integral action, output scales).
    assert smc.method == spec.method == "observer" and dict(smc.options) == spec.options()
    # Like with like: the baseline is tuned for the scenario's requirements, plant set and budget (its Bryson scales
    # by the same search); none of the SMC's own options (the observer's delta and K_gamma, the integrals) reach it.
    assert lqg.method == "lqg" and dict(lqg.options) == spec.options("lqg")
    assert lqg.options["flight_tuning"] is True and lqg.options["tuning_points"] == spec.requirements.flight_points
    assert not {"delta", "K_gamma", "integral"} & set(lqg.options) and options_for("lqg", spec.design_options) == {}
    assert set(spec.options()) >= {"integral", "output_scale"}
    # The existing draws of f16_campaign.toml, plus effectiveness.
    base = cp.load_campaign(ROOT / "scenarios" / "f16_campaign.toml").uncertainty.to_json()
    here = c.uncertainty.to_json()
    assert {k: v for k, v in here.items() if k != "actuator_gain"} == base
    assert here["actuator_gain"] == {"elevator": {"uniform": [0.5, 1.2]}, "throttle": {"uniform": [0.6, 1.2]}}
    assert c.tracking_scale == {"theta": 0.05, "V": 10.0} and c.reference == "flight_point"


def test_controllers_name_their_method_and_take_the_options_it_takes(tmp_path):
    text = (_head() + '[design]\nmethod = "static"\npoint = "mach=0.3,alt_ft=5000"\n'
            'options = { region = "re_max=-1,abs_max=10", output_scale = { theta = 0.005 } }\n'
            '[controllers.smc]\n[controllers.lqg]\nmethod = "lqg"\n[controllers.lqi]\nmethod = "lqi"\n'
            '[controllers.own]\nmethod = "lqg"\noptions = { output_scale = { theta = 0.01 } }\n')
    c = cp.load_campaign(_write(tmp_path, text))
    by = {x.name: x for x in c.controllers}
    assert all(x.design_point == "mach=0.3,alt_ft=5000" for x in c.controllers)  # [design].point by default
    assert by["smc"].method == "static" and set(by["smc"].options) == {"region", "output_scale"}
    assert by["lqg"].options == {} and by["lqi"].options == {}  # region is not theirs, output_scale is their own
    assert by["own"].options == {"output_scale": {"theta": 0.01}}  # given explicitly: kept as given
    with pytest.raises(CampaignError, match=r"controllers\.x\.method must be one of \['auto', 'static'.*'lqg'"):
        cp.load_campaign(_write(tmp_path, _head() + '[design]\npoint = "mach=0.3,alt_ft=5000"\n'
                                '[controllers.x]\nmethod = "pid"\n', "m.toml"))
    with pytest.raises(CampaignError, match=r"controllers\.x needs exactly one of .*or give design\.point"):
        cp.load_campaign(_write(tmp_path, _head() + '[controllers.x]\nmethod = "lqg"\n', "n.toml"))


@pytest.mark.parametrize("value, match", [
    ("{ normal = [1.0, 0.1] }", r"uncertainty\.actuator_gain\.elevator must stay > 0"),
    ("{ uniform = [0.0, 1.0] }", r"uncertainty\.actuator_gain\.elevator must stay > 0"),
    ("-0.5", r"uncertainty\.actuator_gain\.elevator must stay > 0"),
    ("{ beta = [1, 2] }", r"actuator_gain\.elevator must be a number, \{ uniform"),
])
def test_effectiveness_draws_are_checked(tmp_path, value, match):
    text = (_head() + '[design]\npoint = "mach=0.3,alt_ft=5000"\n[uncertainty]\n'
            + f"actuator_gain = {{ elevator = {value} }}\n")
    with pytest.raises(CampaignError, match=match):
        cp.load_campaign(_write(tmp_path, text))


def test_the_exported_law_refuses_effectiveness(tmp_path):
    text = (_head() + 'controller = "jsbsim-xml"\n[design]\nmethod = "static"\npoint = "mach=0.3,alt_ft=5000"\n'
            "[uncertainty]\nactuator_gain = { elevator = 0.8 }\n")
    with pytest.raises(CampaignError, match=r"uncertainty\.actuator_gain: the exported JSBSim system .* does not model"
                                            r" .*effectiveness.*controller = 'python'"):
        cp.load_campaign(_write(tmp_path, text))


def test_effectiveness_draws_leave_the_other_draws_and_old_fingerprints_alone(tmp_path):
    base = _head() + ('[design]\npoint = "mach=0.3,alt_ft=5000"\n[uncertainty]\n'
                      "cg_shift_in = { uniform = [-3.0, 3.0] }\n")
    a = cp.load_campaign(_write(tmp_path, base, "a.toml"))
    drawn = base + "actuator_gain = { elevator = { uniform = [0.5, 1.2] } }\n"
    b = cp.load_campaign(_write(tmp_path, drawn, "b.toml"))
    assert "actuator_gain" not in a.definition()["uncertainty"]  # a campaign without it keeps its fingerprint
    gains = []
    for i in range(4):
        sa, sb = a.run_spec(i), b.run_spec(i)
        assert sa["inputs"] == {k: v for k, v in sb["inputs"].items() if k != "actuator_gain"}
        gains.append(sb["inputs"]["actuator_gain"]["elevator"])
    assert all(0.5 <= g <= 1.2 for g in gains) and len(set(gains)) == 4


# -- the side-by-side summary and its pictures (no JSBSim) -----------------------------------------

def _rows() -> list[dict]:
    """Ten draws x two points x two controllers; the lqg's error grows faster with the CG shift."""
    rng = np.random.default_rng(3)
    rows = []
    for draw in range(10):
        cg, gain = rng.uniform(-3, 3), rng.uniform(0.5, 1.2)
        for k, point in enumerate(POINTS):
            for ctrl, (base, slope) in (("smc", (0.2, 0.01)), ("lqg", (0.3, 0.03))):
                err = base + slope * cg + 0.1 * k
                rows.append({"run_id": len(rows), "draw": draw, "controller": ctrl, "flight_point": point,
                             "status": "ok", "stable": True,
                             "inputs": {"cg_shift_in": cg, "actuator_gain": {"elevator": gain},
                                        "sensor_noise": {"q": 0.001}, "turbulence_seed": 7 + draw, "noise_seed": 1},
                             "metrics": {"tracking_error": err, "tracking_rms.theta": 0.05 * err,
                                         "saturation_fraction": 0.01 * (draw + 1) * (2 if ctrl == "lqg" else 1)}})
    return rows


def test_side_by_side_names_the_better_controller_where(tmp_path):
    rows = _rows()
    rows[-2]["stable"] = False  # one smc run diverges at the second point (the last draw)
    assert (rows[-2]["controller"], rows[-2]["flight_point"]) == ("smc", POINTS[1])
    summary = cp.write_summary(tmp_path, rows)
    side = {e["flight_point"]: e for e in summary["comparison"]}
    errs = {(c, p): [r["metrics"]["tracking_error"] for r in rows if (r["controller"], r["flight_point"]) == (c, p)]
            for c in ("smc", "lqg") for p in POINTS}
    first = side[POINTS[0]]
    assert first["better_worst"] == first["better_median"] == "smc"
    assert first["controllers"]["smc"]["worst_tracking_error"] == max(errs[("smc", POINTS[0])])
    assert first["controllers"]["lqg"]["median_tracking_error"] == pytest.approx(np.median(errs[("lqg", POINTS[0])]))
    assert first["worst_lower_by"] == pytest.approx(1 - max(errs[("smc", POINTS[0])]) / max(errs[("lqg", POINTS[0])]))
    assert first["controllers"]["lqg"]["worst_saturation"] == pytest.approx(0.2)
    # A diverged run: success 9/10 and an infinite worst case; the lqg is better there in the worst case.
    second = side[POINTS[1]]
    assert second["controllers"]["smc"]["success_rate"] == pytest.approx(0.9)
    assert second["controllers"]["smc"]["worst_tracking_error"] == "inf" and second["better_worst"] == "lqg"
    assert second["better_median"] == "lqg" and second["worst_lower_by"] is None
    text = (tmp_path / "summary.txt").read_text()
    assert "side by side" in text and "better worst case: lqg at 1 of 2 points, smc at 1 of 2 points" in text
    line = next(ln for ln in text.splitlines() if ln.startswith(POINTS[0]) and "lower" in ln)
    assert f"smc, {100 * first['worst_lower_by']:.1f} % lower" in line
    (tmp_path / "one").mkdir()
    assert "comparison" not in cp.write_summary(tmp_path / "one", [r for r in rows if r["controller"] == "smc"])


def _image(path: Path, size: tuple[int, int]) -> np.ndarray:
    from PIL import Image

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as img:
        assert img.format == "PNG" and img.mode == "RGB" and img.size == size
        pixels = np.asarray(img)
    colours = np.unique(pixels.reshape(-1, 3), axis=0)
    assert len(colours) > 100, f"{path.name}: {len(colours)} colours, a blank picture"
    return pixels


def _count(pixels: np.ndarray, rgba: tuple[float, ...]) -> int:
    rgb = np.round(np.array(rgba[:3]) * 255)
    return int(np.sum(np.all(np.abs(pixels.astype(float) - rgb) <= 1, axis=-1)))


def test_summary_pictures_are_matplotlib_pngs_that_show_the_values(tmp_path):
    from matplotlib import colormaps

    rows = _rows()
    summary = cp.write_summary(tmp_path, rows)
    assert sorted(summary["plots"]) == sorted(
        [f"envelope_{c}_{m}.png" for c in ("lqg", "smc") for m in ("tracking_error", "saturation")]
        + ["montecarlo_tracking_error.png", "montecarlo_saturation.png", "paired_tracking_error.png"])
    worst = {(t["controller"], t["flight_point"]): t["worst_tracking_error"] for t in summary["table"]}
    lo, hi = min(worst.values()), max(worst.values())
    for c in ("lqg", "smc"):
        pixels = _image(tmp_path / f"envelope_{c}_tracking_error.png", ENVELOPE_SIZE_PX)
        for p in POINTS:  # each cell is filled with the colour of its worst case on the shared scale
            colour = colormaps["viridis"]((worst[(c, p)] - lo) / (hi - lo))
            assert _count(pixels, colour) > 500, (c, p)
        _image(tmp_path / f"envelope_{c}_saturation.png", ENVELOPE_SIZE_PX)
    for name in ("montecarlo_tracking_error.png", "montecarlo_saturation.png"):
        pixels = _image(tmp_path / name, MONTECARLO_SIZE_PX)
        for j in range(2):  # both controllers' runs are drawn, in their own colours
            assert _count(pixels, colormaps["tab10"](j)) > 20, (name, j)
    pixels = _image(tmp_path / "paired_tracking_error.png", MONTECARLO_SIZE_PX)
    assert _count(pixels, colormaps["tab10"](0)) > 20  # the one pair's differences


def test_paired_differences_are_per_draw_and_say_who_is_better(tmp_path):
    """smc - lqg on the same draw: (0.2 + 0.01 cg) - (0.3 + 0.03 cg) = -0.1 - 0.02 cg, at both points; a draw on
    which one diverged is left out of the pair and counted."""
    rows = _rows()
    rows[-2]["stable"] = False  # the smc diverges at the second point on the last draw
    summary = cp.write_summary(tmp_path, rows)
    cgs = [r["inputs"]["cg_shift_in"] for r in rows if r["controller"] == "smc" and r["flight_point"] == POINTS[0]]
    want = [-0.1 - 0.02 * cg for cg in cgs]
    paired = {(e["flight_point"], e["pair"]): e for e in summary["paired"]}
    first, second = paired[(POINTS[0], "smc - lqg")], paired[(POINTS[1], "smc - lqg")]
    assert first["n"] == 10 and first["diverged"] == 0
    assert first["median_difference"] == pytest.approx(float(np.median(want)), abs=1e-12)
    assert first["first_better_share"] == pytest.approx(np.mean(np.array(want) < 0))
    assert second["n"] == 9 and second["diverged"] == 1
    assert "paired_tracking_error.png" in summary["plots"]
    text = (tmp_path / "summary.txt").read_text()  # every difference is below 0 (cg in [-3, 3]): smc on every draw
    assert f"smc - lqg at {POINTS[0]}: median tracking-error difference {np.median(want):.4g}, smc lower on 100 % of " \
           "10 draws" in text
    assert "smc lower on 100 % of 9 draws (1 with a diverged run left out)" in text
    (tmp_path / "one").mkdir()
    assert "paired" not in cp.write_summary(tmp_path / "one", [r for r in rows if r["controller"] == "smc"])


def test_campaign_recording_holds_one_sample_per_run_per_controller(tmp_path):
    rows = _rows()
    rows[5]["stable"] = False
    rows[6] = {k: v for k, v in rows[6].items() if k not in ("stable", "metrics")} | {"status": "failed",
                                                                                        "error": "RuntimeError: x"}
    summary = cp.write_summary(tmp_path, rows)
    path = tmp_path / summary["recording"]
    assert summary["recording"] == "campaign.rrd" and read_properties(path)["name"].startswith(tmp_path.name)
    pts = read_points(path)
    metrics = ("tracking_error", "tracking_rms.theta", "saturation_fraction")
    part = {(c, p): entity_part(f"{c} · {p}") for c in ("smc", "lqg", "smc_minus_lqg") for p in POINTS}
    assert set(pts) == {f"/metrics/{m}/{part[(c, p)]}" for m in metrics for c in ("smc", "lqg") for p in POINTS} | {
        f"/metrics/paired_tracking_error/{part[('smc_minus_lqg', p)]}" for p in POINTS}
    # Paired on the draw: smc - lqg = -0.1 - 0.02 cg at either point, one per draw and point both flew and finished;
    # the cg axis is the timeline's index, in steps of 0.01 in (an error of 0.02 x 0.005 at most).
    ok = {(r["controller"], r["draw"], r["flight_point"]): r["metrics"]["tracking_error"]
          for r in rows if r["status"] == "ok" and r["stable"]}
    for p in POINTS:
        d = pts[f"/metrics/paired_tracking_error/{part[('smc_minus_lqg', p)]}"]
        want = [e - ok[("lqg", k, q)] for (c, k, q), e in ok.items() if c == "smc" and q == p and ("lqg", k, q) in ok]
        assert sorted(d["values"]) == pytest.approx(sorted(want), abs=1e-12)
        np.testing.assert_allclose(d["values"], -0.1 - 0.02 * np.array(d["cg_shift_in (x0.01)"]) * 0.01, atol=1.1e-4)
    flown = {(c, p): [r for r in rows if (r["controller"], r["flight_point"]) == (c, p) and r["status"] == "ok"]
             for c in ("smc", "lqg") for p in POINTS}
    for (c, p), runs in flown.items():
        stable = [r for r in runs if r["stable"]]
        sat = pts[f"/metrics/saturation_fraction/{part[(c, p)]}"]["values"]  # one sample per flown run
        assert sorted(sat) == sorted(r["metrics"]["saturation_fraction"] for r in runs)
        q = pts[f"/metrics/tracking_error/{part[(c, p)]}"]  # a diverged run has no score to plot
        assert sorted(q["values"]) == sorted(r["metrics"]["tracking_error"] for r in stable)
        # The drawn quantities are the axes (seeds and constants are not), at the runs' values.
        assert set(q) - {"values"} == {"cg_shift_in (x0.01)", "actuator_gain.elevator (x0.001)"}
        np.testing.assert_allclose(sorted(np.array(q["cg_shift_in (x0.01)"]) * 0.01),
                                   sorted(r["inputs"]["cg_shift_in"] for r in stable), atol=0.005 + 1e-12)
    names = series_names(path)
    assert names[f"/metrics/tracking_error/{part[('lqg', POINTS[0])]}"] == f"lqg · {POINTS[0]} [-]"
    # One colour per controller everywhere, over all its points: the recording's are the PNGs' (matplotlib tab10, in
    # row order).
    from matplotlib import colormaps

    order = list(dict.fromkeys(r["controller"] for r in rows))
    colours = series_colours(path)
    for j, c in enumerate(order):
        for p in POINTS:
            assert colours[f"/metrics/tracking_error/{part[(c, p)]}"] == tuple(
                round(255 * v) for v in colormaps["tab10"](j)[:3])


# -- JSBSim: a short campaign of a sliding-mode design against the baseline -----------------------

_SIDE = """
[campaign]
name = "side"
aircraft = "f16"
channel = "longitudinal_att"
master_seed = 5
runs = 8

[flight]
points = ["mach=0.30,alt_ft=5000", "mach=0.45,alt_ft=10000"]
duration_s = 4.0
controller_hz = 40.0
tracked = ["theta", "V"]
commands = [{ output = "theta", kind = "doublet", amplitude = 0.05, start_s = 0.5, width_s = 1.0 }]

[design]
method = "static"
options = { region = "re_max=-1,abs_max=10" }
point = "mach=0.30,alt_ft=5000"

[controllers.smc]

[controllers.lqg]
method = "lqg"

[uncertainty]
mass_delta_lbs = { uniform = [-800.0, 800.0] }
actuator_gain = { elevator = { uniform = [0.5, 1.2] }, throttle = { uniform = [0.6, 1.2] } }

[metrics]
tracking_scale = { theta = 0.05, V = 10.0 }
"""


@pytest.mark.slow
@pytest.mark.jsbsim
def test_a_campaign_flies_a_sliding_mode_design_against_the_lqg(tmp_path):
    from flightsmc.cli import main

    c = cp.load_campaign(_write(tmp_path, _SIDE))
    out = tmp_path / "side"
    res = cp.run_campaign(c, out, workers=1, quiet=True)
    assert res.finished and res.ran == 8 and res.failed == 0
    designs = {name: json.loads((out / "designs" / name / "mach0p3_alt_ft5000.json").read_text())
               for name in ("smc", "lqg")}
    assert designs["smc"]["method"] == "static" and designs["lqg"]["method"] == "lqg"
    # Designed at the rate flown: 40 Hz is 3 frames of JSBSim's 1/120 s.
    assert designs["lqg"]["gains"]["controller_hz"] == pytest.approx(40.0)
    assert designs["smc"]["info"]["sampled"]["hz"] == pytest.approx(40.0)
    rows = cp.read_results(out / cp.RESULTS)
    for r in rows.values():
        assert r["status"] == "ok" and r["stable"], r.get("error")
        gain = r["inputs"]["actuator_gain"]
        assert 0.5 <= gain["elevator"] <= 1.2 and 0.6 <= gain["throttle"] <= 1.2
    for i in range(0, 8, 2):  # a draw is flown by both controllers at the same point (paired)
        assert rows[i]["inputs"] == rows[i + 1]["inputs"] and rows[i]["flight_point"] == rows[i + 1]["flight_point"]
    summary = json.loads((out / "summary.json").read_text())
    assert [e["flight_point"] for e in summary["comparison"]] == list(c.flight_points)
    for e in summary["comparison"]:
        worst = {name: v["worst_tracking_error"] for name, v in e["controllers"].items()}
        assert e["better_worst"] == min(worst, key=worst.get)
    # campaign summary rewrites the pictures and the recording from results.jsonl.
    for name in [*summary["plots"], "campaign.rrd"]:
        (out / name).unlink()
    assert main(["campaign", "summary", str(out)]) == 0
    for name in summary["plots"]:
        _image(out / name, ENVELOPE_SIZE_PX if name.startswith("envelope") else MONTECARLO_SIZE_PX)
    pts = read_points(out / "campaign.rrd")
    for name in ("smc", "lqg"):  # one series per controller and flight point, one sample per run
        per_point = [pts[f"/metrics/tracking_error/{entity_part(f'{name} · {p}')}"]["values"] for p in c.flight_points]
        assert sum(len(v) for v in per_point) == 4
    first_lqg = pts[f"/metrics/tracking_error/{entity_part('lqg · ' + c.flight_points[0])}"]
    assert "actuator_gain.elevator" in " ".join(first_lqg)


@pytest.mark.jsbsim
def test_effectiveness_reaches_the_flight_unknown_to_the_controller(tmp_path):
    base = _SIDE.replace("runs = 8", "runs = 2").replace(
        'actuator_gain = { elevator = { uniform = [0.5, 1.2] }, throttle = { uniform = [0.6, 1.2] } }\n', "")
    plain = cp.load_campaign(_write(tmp_path, base, "plain.toml"))
    context = cp.prepare_campaign(plain, tmp_path / "out")
    flown = {}
    for label, gain in (("none", None), ("one", "1.0"), ("half", "0.5")):
        mass = "mass_delta_lbs = { uniform = [-800.0, 800.0] }\n"
        text = base if gain is None else base.replace(mass, mass + f"actuator_gain = {{ elevator = {gain} }}\n")
        c = cp.load_campaign(_write(tmp_path, text, f"{label}.toml"))
        flown[label] = cp.execute_run(cp.task_for(c, context, 0, None, record=False))  # the smc run of draw 0
        assert flown[label]["status"] == "ok", flown[label].get("error")
    assert flown["one"]["metrics"] == flown["none"]["metrics"]  # a factor 1 is no change at all
    assert flown["half"]["metrics"]["tracking_rms.theta"] != flown["none"]["metrics"]["tracking_rms.theta"]
    assert flown["half"]["inputs"]["mass_delta_lbs"] == flown["none"]["inputs"]["mass_delta_lbs"]


@pytest.mark.jsbsim
def test_effectiveness_of_an_input_the_channel_lacks_is_refused(tmp_path):
    text = _head() + ('[design]\nmethod = "static"\noptions = { region = "re_max=-1,abs_max=10" }\n'
                      'point = "mach=0.3,alt_ft=5000"\n[uncertainty]\nactuator_gain = { aileron = 0.8 }\n')
    c = cp.load_campaign(_write(tmp_path, text))
    with pytest.raises(CampaignError, match=r"uncertainty\.actuator_gain: \['aileron'\] are not signals of channel "
                                            r"'longitudinal_att'"):
        cp.prepare_campaign(c, tmp_path / "out")
    assert not (tmp_path / "out" / "campaign.json").exists()


def test_position_and_rate_limits_are_pictured_apart_per_input(tmp_path):
    """A run's limit fractions per input (position and rate) each get their Monte Carlo picture, in the controllers'
    colours; rows without them (an older campaign's) get none."""
    from matplotlib import colormaps

    rows = _rows()
    for r in rows:
        k = 2.0 if r["controller"] == "lqg" else 1.0
        r["metrics"] |= {"position_limited.elevator": 0.01 * k * (r["draw"] + 1), "rate_limited.elevator": 0.002 * k,
                         "position_limited.throttle": 0.0, "rate_limited.throttle": 0.03 * k}
    summary = cp.write_summary(tmp_path, rows)
    split = sorted(n for n in summary["plots"] if n.startswith(("montecarlo_position", "montecarlo_rate")))
    assert split == ["montecarlo_position_limited_elevator.png", "montecarlo_position_limited_throttle.png",
                     "montecarlo_rate_limited_elevator.png", "montecarlo_rate_limited_throttle.png"]
    pixels = _image(tmp_path / "montecarlo_position_limited_elevator.png", MONTECARLO_SIZE_PX)
    for j in range(2):
        assert _count(pixels, colormaps["tab10"](j)) > 20, j
    (tmp_path / "old").mkdir()
    assert not any(n.startswith("montecarlo_position") for n in cp.write_summary(tmp_path / "old", _rows())["plots"])
