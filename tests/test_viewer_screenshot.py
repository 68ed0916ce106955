"""The main job's recording rendered by the real Rerun viewer (native, under Xvfb, software Vulkan).

Runs where ``Xvfb`` and Mesa's lavapipe exist (``.ci/run`` installs them when it can); the picture
must show the recording's own series in the plot area and the aircraft in the 3D view, not just
an empty viewer.
"""


import numpy as np
import pytest

from flightsmc.catalogue import load_scenario
from flightsmc.scenario import run_scenario
from flightsmc.viewer import screenshot, screenshot_prerequisites

_MISSING = screenshot_prerequisites()
pytestmark = [pytest.mark.viewer, pytest.mark.jsbsim,
              pytest.mark.skipif(_MISSING is not None, reason=f"no headless viewer here: {_MISSING}")]

f16_longitudinal = load_scenario("f16_longitudinal")


def _count(rgb: np.ndarray, condition) -> int:
    r, g, b = (rgb[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero(condition(r, g, b)))


@pytest.mark.slow
def test_main_job_recording_is_not_blank_in_the_real_viewer(tmp_path):
    from PIL import Image

    spec = f16_longitudinal.SPEC
    summary = run_scenario(spec, out=tmp_path / "run", duration_s=20.0, flight_points=spec.flight_points[:1],
                           quiet=True)
    png = screenshot([summary["runs"][0]["rrd"]], tmp_path / "shot.png", size=(1920, 1080), timeout_s=240.0)
    rgb = np.asarray(Image.open(png).convert("RGB"))
    h, w, _ = rgb.shape
    assert (w, h) in ((1920, 1080), (3840, 2160))  # the window, at scale 1 or 2
    plots = rgb[int(0.08 * h):int(0.95 * h), :int(0.58 * w)]  # the tracking tab
    packed = (plots[..., 0].astype(np.int64) << 16) | (plots[..., 1].astype(np.int64) << 8) | plots[..., 2]
    colours, counts = np.unique(packed, return_counts=True)
    background = colours[np.argmax(counts)]
    bg = np.array([background >> 16, (background >> 8) & 255, background & 255])
    assert colours.size > 1000
    assert np.mean(np.abs(plots.astype(int) - bg).sum(axis=-1) > 30) > 0.03
    area = plots.shape[0] * plots.shape[1] / 1e6  # megapixels: thresholds below scale with it
    # The series themselves: the ideal model (orange), the measured outputs (blue), the errors (purple).
    assert _count(plots, lambda r, g, b: (r > 180) & (g > 100) & (g < 200) & (b < 110)) > 1500 * area
    assert _count(plots, lambda r, g, b: (b > 200) & (r < 160) & (g > 130)) > 1500 * area
    assert _count(plots, lambda r, g, b: (r > 170) & (b > 200) & (g < 170)) > 1500 * area
    # The 3D view (top right) shows the aircraft's blue wings.
    view3d = rgb[int(0.08 * h):int(0.5 * h), int(0.62 * w):]
    assert _count(view3d, lambda r, g, b: (b > 200) & (r < 120) & (g > 100) & (g < 180)) > 300 * area


@pytest.mark.slow
def test_the_comparison_view_shows_both_runs_and_the_band_in_the_real_viewer(tmp_path):
    """The main job's SMC and its LQG baseline (20 s at M0.30) compared: the tracking tab's error panels (bottom
    left) hold both runs' traces in their own colours and the acceptable-RMS band, and the summary table (right)
    is drawn."""
    from PIL import Image

    from flightsmc.compare import RUN_COLOURS, write_comparison

    spec = f16_longitudinal.SPEC
    point = spec.flight_points[:1]
    rrds = [run_scenario(spec, out=tmp_path / name, duration_s=20.0, flight_points=point, quiet=True,
                         method=method)["runs"][0]["rrd"] for name, method in (("smc", None), ("lqg", "lqg"))]
    path, runs = write_comparison(rrds, tmp_path / "compare.rrd")
    assert len(runs) == 2
    png = screenshot([path], tmp_path / "compare.png", size=(1920, 1080), timeout_s=240.0)
    rgb = np.asarray(Image.open(png).convert("RGB"))
    h, w, _ = rgb.shape
    errors = rgb[int(0.55 * h):int(0.95 * h), :int(0.74 * w)]
    area = errors.shape[0] * errors.shape[1] / 1e6

    def near(colour, tol=28):
        c = np.array(colour[:3])
        return int(np.count_nonzero(np.abs(errors.astype(int) - c).sum(axis=-1) <= tol))

    for colour in RUN_COLOURS[:2]:  # two distinct traces: blue (A) and orange (B)
        assert near(colour) > 800 * area, colour
    # The acceptable-RMS band's lines: green, translucent over the dark background.
    assert _count(errors, lambda r, g, b: (g > 110) & (g > r + 30) & (g > b + 30)) > 300 * area
    table = rgb[int(0.08 * h):int(0.4 * h), int(0.76 * w):]
    assert np.mean(table.astype(int).sum(axis=-1) > 400) > 0.005  # the summary's text
