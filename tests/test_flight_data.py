"""The recorded flight data derived from the sampled JSBSim properties (flightsmc.flight.bookkeeping.flight_data)."""

import numpy as np
import pytest

from flightsmc.flight.bookkeeping import RECORDED_FLIGHT_DATA, flight_data


def _samples(n=5):
    d = {k: np.zeros(n) for k in RECORDED_FLIGHT_DATA}
    d["vn"], d["vd"] = np.full(n, 400.0), np.full(n, -400.0 * np.tan(np.radians(3.0)))  # climbing at 3 deg
    d["psi"] = np.radians([359.0, 359.5, 0.2, 1.0, 2.0])  # across north
    d["phi"], d["theta"] = np.radians(np.arange(n)), np.radians(np.full(n, 4.0))
    return d


def test_flight_path_angle_heading_change_and_altitude():
    pos = np.column_stack([np.arange(5.0), np.zeros(5), -np.arange(5.0) * 2.0])
    f = flight_data(_samples(), pos, outputs=("q", "V", "theta"))
    np.testing.assert_allclose(f["gamma_deg"], 3.0, atol=1e-12)
    np.testing.assert_allclose(f["heading_change_deg"], [0.0, 0.5, 1.2, 2.0, 3.0], atol=1e-9)  # no jump at north
    np.testing.assert_allclose(f["altitude_change_ft"], np.arange(5.0) * 2.0)
    np.testing.assert_allclose(f["phi_deg"], np.arange(5.0), atol=1e-12)
    assert "theta_deg" not in f and "beta_deg" in f  # theta is the channel's output: drawn once, in its plot


def test_an_angle_the_channel_measures_is_not_drawn_twice():
    f = flight_data(_samples(), np.zeros((5, 3)), outputs=("p", "beta", "r", "phi"))
    assert not {"beta_deg", "phi_deg"} & set(f) and f["theta_deg"] == pytest.approx(4.0)
