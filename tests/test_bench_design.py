"""``flightsmc bench --design`` reports the main job's design time and the default design's (measured, never
asserted against a clock: these machines are shared)."""

import json
import math

import pytest

from flightsmc.cli import main


@pytest.mark.slow
@pytest.mark.jsbsim
def test_bench_design_reports_the_main_job_and_the_default_design(capsys):
    assert main(["bench", "--design", "--repeats", "1", "--json"]) == 0
    out = capsys.readouterr().out.splitlines()
    result = json.loads(out[-1])
    for key in ("main_job_design_s", "default_design_s", "median_s"):
        assert math.isfinite(result[key]) and result[key] > 0, key
    assert result["default_method"] == "static"  # the analysis's recommendation for the F-16's longitudinal_att
    assert any(line.startswith("the main job's design: ") for line in out)
