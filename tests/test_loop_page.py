"""The loop page shows the loop the margins were computed on: its loop-at-a-time responses give the design's own
disk margins (the thesis's §4.9.2 example at 60 Hz; the requirement table's figures come from python-control's
disk_margins on a refined grid, these from a 4000-point grid, within 0.5 deg)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference_systems import thesis_triple

from flightsmc.loop_page import LOOP_PAGE_SIZE_PX, loop_page, loop_responses
from flightsmc.methods import design
from flightsmc.sampled import design_loop


@pytest.fixture(scope="module")
def lateral():
    return design(thesis_triple("thesis-4.9.2"), "static", controller_hz=60.0)


def _phase_margin_deg(L: np.ndarray) -> float:
    """Balanced disk phase margin of a SISO response on a grid: α = 1 / max |1/(1+L) - 1/2|."""
    alpha = 1.0 / float(np.max(np.abs(1.0 / (1.0 + L) - 0.5)))
    return math.degrees(2.0 * math.atan(alpha / 2.0))


def test_the_pages_responses_give_the_designs_disk_margins(lateral):
    d = lateral
    loop = design_loop(d, 60.0)
    omega = np.geomspace(1e-3, 0.999 * math.pi * 60.0, 4000)
    per, _ = loop_responses(loop, omega)
    rows = {r["requirement"]: r["value"] for r in d.info["requirements"]}
    for name, L in per.items():
        assert _phase_margin_deg(L) == pytest.approx(rows[f"{name}: phase margin"], abs=0.5), name


def test_the_page_is_a_picture_of_its_size(lateral):
    img = loop_page(lateral, 60.0, title="test")
    assert img.dtype == np.uint8 and img.shape == (LOOP_PAGE_SIZE_PX[1], LOOP_PAGE_SIZE_PX[0], 3)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # curves and text, not a blank canvas
