"""The campaign metrics scatter recording (flightsmc.metrics_scatter) read back from its .rrd."""

import numpy as np
import pytest
from rerun.chunk import RrdReader
from rrd_reader import read_properties, series_names

from flightsmc.errors import FlightSmcError
from flightsmc.metrics_scatter import flatten_row, quantity_step, write_metrics_scatter


def rows(n: int = 40):
    rng = np.random.default_rng(7)
    out = []
    for _ in range(n):
        cg, mass = rng.uniform(-3, 3), rng.uniform(-1500, 1500)
        for ctrl, gain in (("smc", 0.01), ("lqg", 0.03)):
            out.append(flatten_row({"controller": ctrl, "inputs": {"cg_shift_in": cg, "mass_delta_lbs": mass},
                                    "metrics": {"tracking_error": 0.1 + gain * cg, "saturation_fraction": 0.2}}))
    out.append({"controller": "smc", "inputs.cg_shift_in": 0.0, "inputs.mass_delta_lbs": 1.0, "status": "failed"})
    out.append({"controller": "lqg", "inputs.cg_shift_in": None, "metrics.tracking_error": 9.0})
    return out


def read_points(path):
    """{entity: {timeline: indices, "values": values}} of every scalar chunk."""
    out = {}
    for chunk in RrdReader(str(path)).stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" not in batch.schema.names:
            continue
        d = out.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            if name.endswith(")") and "(x" in name:
                d.setdefault(name, []).extend(batch.column(name).cast("int64").to_pylist())
        d.setdefault("values", []).extend(row[0] for row in batch.column("Scalars:scalars").to_pylist())
    return out


def test_quantity_step_puts_hundreds_of_steps_across_the_span():
    assert quantity_step([-3.0, 3.0]) == pytest.approx(0.01)
    assert quantity_step([-1500.0, 1500.0]) == pytest.approx(10.0)
    assert quantity_step([0.9, 1.1]) == pytest.approx(0.001)
    assert quantity_step([2.0, 2.0]) == 1.0
    for span in (0.37, 6.0, 42.0, 3000.0):
        assert 100 <= span / quantity_step([0.0, span]) <= 1000


def test_flatten_row():
    assert flatten_row({"a": 1, "b": {"c": 2, "d": {"e": 3}}}) == {"a": 1, "b.c": 2, "b.d.e": 3}


def test_scatter_holds_every_run_per_controller_at_its_quantities(tmp_path):
    data = rows()
    path = write_metrics_scatter(tmp_path / "campaign.rrd", data, quantities=["inputs.cg_shift_in",
                                                                                "inputs.mass_delta_lbs"],
                                 metrics=["metrics.tracking_error", "metrics.saturation_fraction"],
                                 units={"inputs.cg_shift_in": "in", "metrics.tracking_error": "-"},
                                 title="f16 campaign: metrics against the draws")
    assert read_properties(path)["name"] == "f16 campaign: metrics against the draws"
    pts = read_points(path)
    assert set(pts) == {f"/metrics/metrics.{m}/{c}" for m in ("tracking_error", "saturation_fraction")
                        for c in ("smc", "lqg")}
    cg_line, mass_line = "inputs.cg_shift_in (x0.01)", "inputs.mass_delta_lbs (x10)"
    for ctrl, gain in (("smc", 0.01), ("lqg", 0.03)):
        p = pts[f"/metrics/metrics.tracking_error/{ctrl}"]
        assert len(p["values"]) == 40  # the failed row and the row without a quantity are left out
        cg = np.array(p[cg_line]) * 0.01
        np.testing.assert_allclose(p["values"], 0.1 + gain * cg, atol=gain * 0.005 + 1e-12)
        source = [r for r in data if r.get("controller") == ctrl and "metrics.tracking_error" in r
                  and r.get("inputs.cg_shift_in") is not None]
        np.testing.assert_array_equal(sorted(p[mass_line]), sorted(round(r["inputs.mass_delta_lbs"] / 10)
                                                                   for r in source))
    names = series_names(path)
    assert names["/metrics/metrics.tracking_error/smc"] == "smc [-]"


def test_scatter_refuses_nothing_to_plot(tmp_path):
    with pytest.raises(FlightSmcError, match="at least one quantity"):
        write_metrics_scatter(tmp_path / "x.rrd", rows(), quantities=[], metrics=["m"])
    with pytest.raises(FlightSmcError, match="no row has a number"):
        write_metrics_scatter(tmp_path / "x.rrd", rows(), quantities=["inputs.cg_shift_in"], metrics=["nope"])
    assert not (tmp_path / "x.rrd").exists()
