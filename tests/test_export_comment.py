"""Issue 14, defect 6: text from a design file cannot inject anything into the exported JSBSim XML.

``operating_point.flight_point`` went unescaped into the header comment: a crafted value closed the
comment and declared a DOCTYPE (with an entity) that JSBSim loaded silently, and an innocent ``--``
made the export fail with an internal error.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import replace

import pytest

from flightsmc.flight.jsbsim_export import system_xml

pytestmark = pytest.mark.jsbsim

CRAFTED = ('x --><!DOCTYPE system [<!ENTITY e SYSTEM "file:///etc/passwd">]><!-- ', "mach=0.3 -- then --", "a-",
           "é\u202e\x00<>&'\"")


@pytest.fixture(scope="module")
def f16_design():
    from flightsmc.flight.linearise import linearise
    from flightsmc.flight.trim import trim
    from flightsmc.scenario import design_for

    tp = trim("f16", "mach=0.3,alt_ft=5000")
    return design_for(linearise(tp, "longitudinal_att"), method="static", options={"region": "re_max=-1,abs_max=10"})


@pytest.mark.parametrize("text", CRAFTED)
def test_flight_point_text_stays_inside_one_comment(f16_design, text):
    op = dict(f16_design.triple.operating_point) | {"flight_point": text}
    design = replace(f16_design, triple=replace(f16_design.triple, operating_point=op))
    xml = system_xml(design, "f16", "longitudinal_att", controller_hz=60.0).xml
    head, body = xml.split("\n", 1)
    assert head == '<?xml version="1.0"?>'
    assert "<!DOCTYPE" not in xml and "<!ENTITY" not in xml and "&" not in xml.split("-->", 1)[0]
    assert xml.count("<!--") == 1 and xml.count("-->") == 1  # one comment, closed once, where it should be
    comment = xml[xml.index("<!--") + 4: xml.index("-->")]
    assert "--" not in comment and not comment.endswith("-")  # well-formed (XML 1.0 §2.5)
    assert ET.fromstring(body).tag == "system"
    clean = system_xml(f16_design, "f16", "longitudinal_att", controller_hz=60.0).xml
    assert xml.split("-->", 1)[1] == clean.split("-->", 1)[1]  # the law itself is untouched
