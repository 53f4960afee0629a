"""Work-plane and tool calibration: the fits against known geometry, and ``tracecell calibrate``
driven through a pipe against a simulated arm moved to known poses over the real protocol."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares
from support_calibration import (
    PLANE, PLANE_XY, TILTS_DEG, TIP, TOOL_OFFSET, Jog, cell_files, flange_poses, plane_joints, run_calibrate,
)
from support_daemon import Daemon

from cell.robot import load_cell_robot
from cell.robot_file import write_work_plane
from config import config_path
from drivers.sim import SimulatedArm
from planning.calibration import CalibrationError, fit_plane, fit_tool
from planning.kinematics import Kinematics, load_robot
from planning.workplane import WorkPlane

# -- the fits ----------------------------------------------------------------------------------


def test_plane_fit_recovers_a_known_plane_and_orients_it_by_the_tool() -> None:
    points = PLANE.to_base(PLANE_XY)
    fit = fit_plane(points, tool_z=-PLANE.normal)
    np.testing.assert_allclose(fit.plane.origin_mm, PLANE.origin_mm, atol=1e-9)
    np.testing.assert_allclose(fit.plane.rotation, PLANE.rotation, atol=1e-12)
    assert fit.max_residual_mm < 1e-9
    flipped = fit_plane(points, tool_z=PLANE.normal)  # the tool came from the other side
    np.testing.assert_allclose(flipped.plane.normal, -PLANE.normal, atol=1e-12)


def test_plane_fit_residual_is_the_distance_of_a_point_lifted_off_the_plane() -> None:
    heights = np.array([0.0, 0.0, 0.0, 0.3, 0.0])
    fit = fit_plane(PLANE.to_base(PLANE_XY, heights), tool_z=-PLANE.normal)
    # an independent reference: scipy's least_squares over the plane's normal (two angles) and
    # offset, minimising the orthogonal distances from the start of the true plane
    points = PLANE.to_base(PLANE_XY, heights)

    def distances(x: np.ndarray) -> np.ndarray:
        n = np.array([np.sin(x[0]) * np.cos(x[1]), np.sin(x[0]) * np.sin(x[1]), np.cos(x[0])])
        return points @ n - x[2]

    n0 = PLANE.normal
    start = [np.arccos(n0[2]), np.arctan2(n0[1], n0[0]), PLANE.origin_mm @ n0]
    reference = least_squares(distances, start, xtol=1e-15, ftol=1e-15, gtol=1e-15).fun
    np.testing.assert_allclose(np.sort(np.abs(fit.distances_mm)), np.sort(np.abs(reference)), atol=1e-8)
    assert fit.max_residual_mm == pytest.approx(np.abs(reference).max(), abs=1e-8)
    with pytest.raises(CalibrationError) as refused:
        fit_plane(PLANE.to_base(PLANE_XY, heights * 10), tool_z=-PLANE.normal, max_residual_mm=0.5)
    assert refused.value.code == "residual_too_high" and "point 4" in str(refused.value)


@pytest.mark.parametrize("xy", [
    [[0.0, 0.0], [60.0, 0.0], [120.0, 0.0]],
    [[0.0, 0.0], [60.0, 0.0], [30.0, 0.5], [-20.0, -0.4]],
])
def test_plane_fit_refuses_collinear_points(xy: list[list[float]]) -> None:
    with pytest.raises(CalibrationError) as refused:
        fit_plane(PLANE.to_base(np.array(xy)), tool_z=-PLANE.normal)
    assert refused.value.code == "collinear_points"


def test_plane_fit_refuses_too_few_and_non_finite_points() -> None:
    with pytest.raises(CalibrationError, match="3 points or more") as refused:
        fit_plane(PLANE.to_base(PLANE_XY[:2]), tool_z=-PLANE.normal)
    assert refused.value.code == "too_few_points"
    bad = PLANE.to_base(PLANE_XY)
    bad[2, 1] = np.nan
    with pytest.raises(CalibrationError) as refused:
        fit_plane(bad, tool_z=-PLANE.normal)
    assert refused.value.code == "invalid_points"


def test_tool_fit_recovers_a_known_offset_and_point() -> None:
    fit = fit_tool(flange_poses(TOOL_OFFSET, TIP, TILTS_DEG))
    np.testing.assert_allclose(fit.offset_mm, TOOL_OFFSET, atol=1e-9)
    np.testing.assert_allclose(fit.tip_mm, TIP, atol=1e-9)
    assert fit.max_residual_mm < 1e-9


def test_tool_fit_refuses_similar_orientations_and_a_moved_tip() -> None:
    with pytest.raises(CalibrationError) as refused:
        fit_tool(flange_poses(TOOL_OFFSET, TIP, [(0, 0), (2, 0), (0, 2), (1, 1)]))
    assert refused.value.code == "similar_orientations"
    with pytest.raises(CalibrationError) as refused:  # tilts about one axis only: offset along it unknown
        fit_tool(flange_poses(TOOL_OFFSET, TIP, [(0, 0), (25, 0), (-25, 0), (12, 0)]))
    assert refused.value.code == "similar_orientations"
    poses = flange_poses(TOOL_OFFSET, TIP, TILTS_DEG)
    poses[3, :3, 3] += [1.5, 0.0, 0.0]  # the tip slipped 1.5 mm for the fourth touch
    with pytest.raises(CalibrationError) as refused:
        fit_tool(poses)
    assert refused.value.code == "residual_too_high"


# -- the command against a simulated arm -------------------------------------------------------


@pytest.fixture
def sim() -> Iterator[tuple[SimulatedArm, Jog]]:
    model = load_robot("jaka-zu7")
    arm = SimulatedArm(load_cell_robot("jaka-zu7")[1], initial_joints_rad=model.home_q, status_period_s=0.01, power_on_delay_s=0.0)
    arm.start()
    jog = Jog(arm.command_port, lambda q: arm.status_packet()["inpos"] and np.allclose(arm.joints_rad, q, atol=1e-9))
    yield arm, jog
    jog.close()
    arm.close()


def test_calibrate_plane_recovers_a_known_plane_from_the_simulated_arm(tmp_path: Path, sim) -> None:
    arm, jog = sim
    tool = [0.0, 0.0, 80.0]
    cell, robot = cell_files(tmp_path, arm, tool)
    before = robot.read_text()
    code, printed = run_calibrate("plane", cell, jog, plane_joints(tool))
    assert code == 0, printed
    written = load_robot(robot).default_work_plane
    assert np.abs(written.origin_mm - PLANE.origin_mm).max() < 0.05
    # every point of a 200 mm square on the written plane within 0.05 mm of the true one
    corners = np.array([[-100.0, -100.0], [100.0, -100.0], [100.0, 100.0], [-100.0, 100.0]])
    assert np.abs(written.to_base(corners) - PLANE.to_base(corners)).max() < 0.05
    backups = list(tmp_path.glob("zu7.toml.*.bak"))
    assert len(backups) == 1 and backups[0].read_text() == before
    assert "flatness residual max" in printed and "written to" in printed


def test_calibrate_plane_on_a_preset_cell_writes_a_copy_and_points_the_cell_at_it(tmp_path: Path, sim) -> None:
    arm, jog = sim
    cell, _ = cell_files(tmp_path, arm, None, robot_preset=True)
    code, printed = run_calibrate("plane", cell, jog, plane_joints([0.0, 0.0, 0.0], xy=PLANE_XY[:3]))
    assert code == 0, printed
    copy = tmp_path / "robot-calib.toml"
    assert f'robot = "{copy}"' in cell.read_text()
    assert len(list(tmp_path.glob("cell.toml.*.bak"))) == 1
    assert np.abs(load_robot(copy).default_work_plane.origin_mm - PLANE.origin_mm).max() < 0.05
    assert load_robot("jaka-zu7").default_work_plane.origin_mm.tolist() == [400.0, 0.0, 0.0]
    # the daemon loads the arm's limits from the path cell.robot now names
    copied, preset = load_cell_robot(str(copy))[1], load_cell_robot("jaka-zu7")[1]
    for field in dataclasses.fields(preset):
        assert np.array_equal(getattr(copied, field.name), getattr(preset, field.name))


@pytest.mark.parametrize(("xy", "heights", "code"), [
    (np.array([[0.0, 0.0], [60.0, 0.0], [120.0, 0.0]]), 0.0, "collinear_points"),
    (PLANE_XY[:4], np.array([0.0, 0.0, 0.0, 2.0]), "residual_too_high"),
])
def test_calibrate_plane_refuses_bad_points_and_writes_nothing(tmp_path: Path, sim, xy, heights, code) -> None:
    arm, jog = sim
    cell, robot = cell_files(tmp_path, arm, [0.0, 0.0, 0.0])
    before = robot.read_text()
    exit_code, printed = run_calibrate("plane", cell, jog, plane_joints([0.0, 0.0, 0.0], heights, xy))
    assert exit_code == 3, printed
    assert f"refused: {code}:" in printed
    assert robot.read_text() == before and not list(tmp_path.glob("*.bak"))


def test_calibrate_tool_recovers_a_known_offset_from_the_simulated_arm(tmp_path: Path, sim) -> None:
    arm, jog = sim
    cell, robot = cell_files(tmp_path, arm, [0.0, 0.0, 0.0])
    model = load_robot(robot)
    flange = Kinematics(model)  # tool offset 0: the TCP is the flange
    poses = flange_poses(TOOL_OFFSET, TIP, TILTS_DEG[:5])
    joints = []
    for pose in poses:
        result = flange.ik(pose)
        assert result.all_ok
        joints.append(result.q[0])
    code, printed = run_calibrate("tool", cell, jog, np.array(joints))
    assert code == 0, printed
    written = load_robot(robot).tool_offset_mm
    assert np.abs(written[:3, 3] - TOOL_OFFSET).max() < 0.05
    np.testing.assert_allclose(written[:3, :3], np.eye(3), atol=1e-12)
    assert "tool fitted: residual max" in printed


def test_calibrate_aborts_when_the_input_ends_early(tmp_path: Path, sim) -> None:
    arm, _ = sim
    cell, _ = cell_files(tmp_path, arm, [0.0, 0.0, 0.0])
    proc = subprocess.run(
        [sys.executable, "-m", "cell.cli", "calibrate", "plane", "--config", str(cell)],
        input="\n", capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 1
    assert "aborted after 1 of 3 points" in proc.stderr
    assert not list(tmp_path.glob("*.bak"))


# -- over Zenoh, through the daemon --------------------------------------------------------------


def test_remote_calibration_through_the_daemon(tmp_path: Path) -> None:
    robot = tmp_path / "zu7.toml"
    robot.write_text(config_path("robots", "jaka-zu7.toml").read_text())
    before = robot.read_text()
    daemon = Daemon(tmp_path, robot=str(robot)).start()
    try:
        with daemon.client() as c:
            key = c.keys.calibrate
            joints = plane_joints([0.0, 0.0, 0.0]).tolist()
            dry = c.query(key("plane"), json.dumps({"joints_rad": joints}))
            assert dry["written"] is None and robot.read_text() == before
            poses = flange_poses(TOOL_OFFSET, TIP, [(0, 0), (2, 0), (0, 2), (1, 1)])
            flange = Kinematics(load_robot(robot))
            similar = [flange.ik(p).q[0].tolist() for p in poses]
            refused = c.query(key("tool"), json.dumps({"joints_rad": similar, "write": True}))
            bad = [c.query(key("plane"), text) for text in ('{"joints_rad": [[1, 2, 3]]}', "not json", '{"joints": []}')]
            unknown = c.query(key("sphere"), json.dumps({"joints_rad": joints}))
            written = c.query(key("plane"), json.dumps({"joints_rad": joints, "write": True}))
        # the CLI's remote mode: the joints the daemon publishes (its simulated arm rests at home)
        proc = subprocess.run(
            [sys.executable, "-m", "cell.cli", "calibrate", "plane", "--remote", "--config", str(daemon.config),
             "--points", "3", "--dry-run"],
            input="\n\n\n", capture_output=True, text=True, timeout=120,
        )
    finally:
        assert daemon.stop() == 0, daemon.log.read_text()
    assert refused["error"] == "similar_orientations"
    assert [b["error"] for b in bad] == ["invalid_request", "invalid_json", "invalid_request"]
    assert unknown["error"] == "unknown_target"
    assert written["written"] == str(robot) and Path(written["backup"]).read_text() == before
    assert dry["report"] == written["report"] and written["report"]["max_residual_mm"] < 1e-6
    plane = load_robot(robot).default_work_plane
    assert np.abs(plane.to_base(PLANE_XY) - PLANE.to_base(PLANE_XY)).max() < 0.05
    home_deg = np.round(np.degrees(load_robot("jaka-zu7").home_q), 4).tolist()
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert proc.stdout.count(f"joints {home_deg} deg") == 3 and "refused: collinear_points" in proc.stdout


def test_a_written_plane_replaces_the_comment_that_described_the_old_one(tmp_path: Path) -> None:
    """The preset's "horizontal plane" comment no longer describes a fitted plane: the section's
    comment becomes the calibration's; every other line of the file stays as it was."""
    preset = config_path("robots", "jaka-zu7.toml").read_text()
    robot = tmp_path / "robot.toml"
    robot.write_text(preset)
    tilted = WorkPlane.from_axes((430.0, 40.0, 35.0), (0.9, 0.4, 0.0), (0.1, -0.2, 1.0))
    write_work_plane(robot, tilted)
    text = robot.read_text()
    section = text[text.index("[work_plane]"):]
    assert "horizontal plane" not in section and "# measured by tracecell calibrate plane, " in section
    before, after = preset.splitlines(), text.splitlines()
    changed = {line for line in before if line not in after}
    assert all(line.startswith(("# horizontal plane", "# at heights", "origin_mm", "x_axis", "normal"))
               for line in changed), changed
    reloaded = load_robot(robot).default_work_plane
    np.testing.assert_allclose(reloaded.rotation, tilted.rotation, atol=1e-12)
