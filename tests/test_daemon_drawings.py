"""SVG and DXF jobs through the real daemon: real Zenoh, real simulated arm over TCP, real planner."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from support_daemon import arm, daemons, planned, wait_state  # noqa: F401  (arm, daemons: fixtures)
from support_drawings import dxf, svg

SMALL_SVG = svg(
    '<rect x="2" y="2" width="16" height="16" fill="none" stroke="black"/>'
    '<path d="M 4 10 C 8 4 12 16 16 10" fill="none" stroke="black"/>',
    width="20mm", height="20mm", viewbox="0 0 20 20",
)


def svg_job(data: bytes, **fields) -> dict:
    return {"picture": {"format": "svg", "data_base64": base64.b64encode(data).decode()},
            "placement": {"scale": "document"}, "drawing_speed_mm_s": 40.0, **fields}


def test_svg_job_streams_its_validated_plan_and_a_bomb_fails_with_its_code(daemons, arm):
    d = daemons(arm)
    doc = svg_job(SMALL_SVG, id="svg-1")
    expected = planned(doc)
    assert expected.validation.passed
    assert [c.closed for c in expected.contours] == [True, False]
    bomb = svg("<g>" * 5000 + "</g>" * 5000)
    with d.client() as c:
        assert c.submit(svg_job(bomb, id="bomb"))["state"] == "queued"
        assert c.submit(doc) == {"id": "svg-1", "state": "queued"}
        failed = wait_state(c, "bomb", {"failed"}, timeout_s=60)
        assert failed["error"]["error"] == "drawing_too_deep"
        final = c.follow("svg-1", lambda _doc: None, timeout_s=90)
        assert final["state"] == "done", final
        info = c.info("svg-1")
    assert info["plan"]["picture"]["source"] == "svg"
    assert info["plan"]["picture"]["picture_size_mm"] == pytest.approx([20.0, 20.0], rel=1e-5)
    recorded = arm.recorded_joints_rad()
    np.testing.assert_allclose(recorded, expected.trajectory.q, atol=1e-7)


def test_dxf_dry_run_with_a_layer_and_an_unknown_layer(daemons):
    d = daemons()

    def build(doc, msp):
        doc.layers.add("SEAM")
        msp.add_circle((0, 0), 6, dxfattribs={"layer": "SEAM"})
        msp.add_line((-20, 0), (20, 0), dxfattribs={"layer": "0"})

    data = base64.b64encode(dxf(build)).decode()
    ok = {"id": "dxf-1", "dry_run": True, "picture": {"format": "dxf", "data_base64": data, "layers": ["SEAM"]}}
    bad = {"id": "dxf-2", "dry_run": True, "picture": {"format": "dxf", "data_base64": data, "layers": ["WELD"]}}
    with d.client() as c:
        c.submit(ok)
        c.submit(bad)
        assert wait_state(c, "dxf-1", {"done", "failed"}, timeout_s=60)["state"] == "done"
        failed = wait_state(c, "dxf-2", {"done", "failed"}, timeout_s=60)
        plan = c.plan("dxf-1")["plan"]
    assert failed["state"] == "failed" and failed["error"]["error"] == "unknown_layer"
    assert "SEAM" in failed["error"]["message"]
    contours = plan["contours"]
    assert len(contours) == 1 and contours[0]["closed"]  # the drawing's own size: radius 6 mm
    assert np.allclose(np.linalg.norm(np.asarray(contours[0]["points"]), axis=1), 6.0, atol=1e-6)
