"""Preview in the air: the plan lifted by the clearance height along the plane normal, validated,
and never closer to the plane than the clearance, neither planned nor as streamed to the arm."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from planning.kinematics import load_robot
from planning.kinematics.dh import chain_frames
from planning.pipeline import PlanRequest, plan
from planning.trajectory import TrajectoryParams
from support_daemon import ROBOT, SQUARE, arm, daemons, job, planned  # noqa: F401 (fixtures)

CLEARANCE_MM = 12.0


def heights_mm(q: np.ndarray) -> np.ndarray:
    """Height of the TCP above the robot's default work plane (mm) at joint angles ``q`` (N, 6),
    by the plain D-H product (independent of the planner's kinematics)."""
    model = load_robot(ROBOT)
    tcp = (chain_frames(model.dh, q)[:, 6] @ model.tool_offset_mm)[:, :3, 3]
    return model.default_work_plane.to_plane(tcp)[:, 2]


def test_preview_plan_is_the_plan_lifted_by_the_clearance_and_passes_validation() -> None:
    request = dict(polylines=[SQUARE, {"points": [[12.0, -6.0], [20.0, 6.0]], "closed": False}], robot=ROBOT,
                   trajectory=TrajectoryParams(clearance_mm=CLEARANCE_MM))
    touching = plan(PlanRequest(**request))
    preview = plan(PlanRequest(**request, preview=True))
    assert touching.validation.passed and preview.validation.passed
    drawn = heights_mm(touching.trajectory.q)
    lifted = heights_mm(preview.trajectory.q)
    assert drawn.min() < 0.05  # the real job touches the plane: the check below can fail
    assert lifted.min() >= CLEARANCE_MM - 0.05
    labels = np.asarray(preview.trajectory.segment)
    draw = np.char.startswith(labels.astype(str), "draw:")
    np.testing.assert_allclose(lifted[draw], CLEARANCE_MM, atol=0.05)  # drawing at the clearance height
    base = load_robot(ROBOT).default_work_plane
    np.testing.assert_allclose(preview.work_plane.origin_mm, base.origin_mm + CLEARANCE_MM * base.normal, atol=1e-12)
    report = preview.to_dict()
    assert report["preview_lift_mm"] == CLEARANCE_MM and touching.to_dict()["preview_lift_mm"] is None
    assert set(labels[draw]) == {f"draw:{i}" for i in range(2)}


def test_a_preview_job_never_comes_closer_to_the_plane_than_the_clearance(daemons, arm) -> None:
    d = daemons(arm)
    doc = job(id="preview-1", preview=True, clearance_mm=CLEARANCE_MM)
    expected = planned(doc)
    with d.client() as c:
        assert c.submit(doc) == {"id": "preview-1", "state": "queued"}
        final = c.follow("preview-1", lambda _doc: None, timeout_s=60)
        assert final["state"] == "done", final
        info = c.info("preview-1")
    assert info["plan"]["preview_lift_mm"] == CLEARANCE_MM
    recorded = arm.recorded_joints_rad()
    np.testing.assert_allclose(recorded, expected.trajectory.q, atol=1e-7)
    assert heights_mm(recorded).min() >= CLEARANCE_MM - 0.05


def test_plan_preview_flag_writes_a_lifted_plan(tmp_path) -> None:
    contours = tmp_path / "square.json"
    contours.write_text(json.dumps([SQUARE]))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "cell.cli", "plan", str(contours), "--out", str(out), "--robot", ROBOT,
                           "--clearance-mm", str(CLEARANCE_MM), "--preview"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((out / "plan.json").read_text())
    assert report["preview_lift_mm"] == CLEARANCE_MM and report["validation"]["passed"]
    q = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1, usecols=range(1, 7))
    assert heights_mm(q).min() >= CLEARANCE_MM - 0.05
