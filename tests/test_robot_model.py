"""One robot model: a preset name, a robot TOML path or a TOML pointing to a URDF load into one
RobotModel; the drivers' limits are derived from it in one place (cell/robot.py) with the servo
speed cap applied once; the real daemon and ``tracecell fake-robot`` run on a robot given by path
and by URDF (tests/robots/zu7-urdf.toml -> tests/robots/zu7.urdf)."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.stream import start_fake_robot
from cell.jobs import JobSpec
from cell.plan_request import plan_request
from cell.robot import arm_limits, load_cell_robot
from cell.settings import PlanningSection, load_settings
from config import config_path
from drivers.jaka.protocol import wire_rad
from planning.errors import RobotModelError
from planning.kinematics import Kinematics, available_robots, load_robot
from planning.kinematics.model import SERVO_VELOCITY_CAP_RAD_S
from planning.pipeline import plan
from support_daemon import ROOT, Daemon, job, terminate, wait_state

FIXTURES = Path(__file__).resolve().parent / "robots"
URDF_TOML = FIXTURES / "zu7-urdf.toml"
LIMIT_FIELDS = ("q_min", "q_max", "v_max", "a_max", "j_max")


def copy_preset(tmp_path: Path, preset: str, file_name: str) -> Path:
    """``config/robots/<preset>.toml`` copied to ``tmp_path/file_name`` (not a preset name)."""
    target = tmp_path / file_name
    shutil.copy(config_path("robots", f"{preset}.toml"), target)
    return target


def own_arm(tmp_path: Path) -> Path:
    """A robot TOML of its own: the jaka-zu7 preset renamed, with another home pose (so plans for
    it differ from the preset's)."""
    toml = copy_preset(tmp_path, "jaka-zu7", "arm.toml")
    text = toml.read_text()
    assert 'name = "jaka-zu7"' in text and "home_deg = [17.0, 41.0," in text
    toml.write_text(text.replace('name = "jaka-zu7"', 'name = "arm-by-path"').replace("home_deg = [17.0, 41.0,", "home_deg = [21.0, 41.0,"))
    return toml


def copy_urdf_robot(tmp_path: Path) -> Path:
    """The URDF robot fixture (TOML and URDF) copied into ``tmp_path``; the TOML's path."""
    for name in ("zu7-urdf.toml", "zu7.urdf"):
        shutil.copy(FIXTURES / name, tmp_path / name)
    return tmp_path / "zu7-urdf.toml"


def test_a_robot_toml_given_by_path_is_the_preset(tmp_path: Path) -> None:
    preset = load_robot("jaka-zu7")
    by_path = load_robot(str(copy_preset(tmp_path, "jaka-zu7", "arm.toml")))
    np.testing.assert_array_equal(by_path.dh, preset.dh)
    np.testing.assert_array_equal(by_path.home_q, preset.home_q)
    for name in LIMIT_FIELDS:
        np.testing.assert_array_equal(getattr(by_path.limits, name), getattr(preset.limits, name))
    np.testing.assert_array_equal(by_path.default_work_plane.origin_mm, preset.default_work_plane.origin_mm)


def test_an_unknown_robot_is_named_and_a_path_is_never_suffixed(tmp_path: Path) -> None:
    with pytest.raises(RobotModelError, match="presets: jaka-zu12") as caught:
        load_robot("no-such-arm")
    assert "no-such-arm.toml" in str(caught.value)
    missing = tmp_path / "arm.toml"
    with pytest.raises(RobotModelError) as caught:
        load_robot(str(missing))
    assert str(missing) in str(caught.value) and "arm.toml.toml" not in str(caught.value)


def test_a_urdf_robot_takes_urdf_limits_and_toml_acceleration_and_jerk() -> None:
    model = load_robot(str(URDF_TOML))
    dh_preset = load_robot("jaka-zu7")
    assert model.dh is None and model.tool_frame == "flange"
    # positions: the URDF's (written from the preset's limits)
    np.testing.assert_allclose(model.limits.q_min, dh_preset.limits.q_min, atol=1e-12)
    np.testing.assert_allclose(model.limits.q_max, dh_preset.limits.q_max, atol=1e-12)
    # speeds: the URDF's, its 2 pi rad/s wrist capped at the servo cap; joint 6 (velocity 0 in the
    # URDF, i.e. none) from the TOML; the TOML's other (zero) entries are unused
    np.testing.assert_allclose(model.limits.v_max, [3.14, 3.14, 3.14, np.pi, np.pi, 2.5])
    np.testing.assert_allclose(model.limits.a_max, np.full(6, 4 * np.pi), rtol=1e-12)
    np.testing.assert_allclose(model.limits.j_max, np.full(6, 250 * np.pi), rtol=1e-12)
    # the same arm as the D-H preset: FK agrees (the URDF was written from the preset's table)
    q = dh_preset.home_q + np.linspace(-0.3, 0.3, 6)
    np.testing.assert_allclose(Kinematics(model).fk(q), Kinematics(dh_preset).fk(q), atol=1e-9)


def test_a_urdf_joint_without_a_speed_limit_needs_one_in_the_toml(tmp_path: Path) -> None:
    toml = copy_urdf_robot(tmp_path)
    text = toml.read_text()
    toml.write_text("\n".join(line for line in text.splitlines() if not line.startswith("velocity_rad_s")))
    with pytest.raises(RobotModelError, match=r"no velocity_rad_s for joint\(s\) 6; set \[limits\] velocity_rad_s"):
        load_robot(str(toml))


@pytest.mark.parametrize("robot", [*available_robots(), str(URDF_TOML)])
def test_the_drivers_limits_are_the_models_with_the_servo_cap(robot: str) -> None:
    model, limits = load_cell_robot(robot)
    for name in LIMIT_FIELDS:
        np.testing.assert_array_equal(getattr(limits, name), getattr(model.limits, name))
    assert np.all(limits.v_max <= SERVO_VELOCITY_CAP_RAD_S)
    assert dataclasses.asdict(arm_limits(model)).keys() == set(LIMIT_FIELDS)


def test_the_paper_arms_wrist_speed_is_capped_where_it_is_loaded() -> None:
    """The file says 2 pi rad/s on the wrist; planner and drivers both see pi."""
    model, limits = load_cell_robot("paper-arm")
    np.testing.assert_allclose(model.limits.v_max, [np.pi] * 6)
    np.testing.assert_allclose(limits.v_max, [np.pi] * 6)


def test_a_relative_robot_path_in_cell_toml_is_relative_to_its_folder(tmp_path: Path) -> None:
    (tmp_path / "robots").mkdir()
    copy_preset(tmp_path / "robots", "paper-arm", "my-arm.toml")
    config = tmp_path / "cell.toml"
    config.write_text('[cell]\nrobot = "robots/my-arm.toml"\n')
    settings = load_settings(config)
    assert settings.cell.robot == str((tmp_path / "robots" / "my-arm.toml").resolve())
    assert load_robot(settings.cell.robot).name == "paper-arm"
    config.write_text('[cell]\nrobot = "paper-arm"\n')
    assert load_settings(config).cell.robot == "paper-arm"


def test_the_daemon_refuses_a_missing_robot_file_as_a_configuration_error(tmp_path: Path) -> None:
    config = tmp_path / "cell.toml"
    config.write_text(f'[cell]\nstate_dir = "{tmp_path / "state"}"\nrobot = "/nonexistent/arm.toml"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "cell.cli", "daemon", "--config", str(config)],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert "[cell] robot" in proc.stderr and "/nonexistent/arm.toml" in proc.stderr
    assert "arm.toml.toml" not in proc.stderr and "Traceback" not in proc.stderr


@dataclasses.dataclass(frozen=True)
class Ports:
    """Where a ``tracecell fake-robot`` listens."""

    command_port: int
    status_port: int


@pytest.mark.parametrize("kind", ["path", "urdf"])
def test_daemon_and_fake_robot_run_a_robot_given_by_path(tmp_path: Path, kind: str) -> None:
    """The daemon (``cell.robot`` a TOML path, relative to cell.toml) plans and streams a job to
    ``tracecell fake-robot --model PATH``; the arm receives exactly the plan made for that robot."""
    robot_toml = own_arm(tmp_path) if kind == "path" else copy_urdf_robot(tmp_path)
    record = tmp_path / "arm.npz"
    proc, command_port, status_port = start_fake_robot(str(robot_toml), tmp_path / "arm.log", None, ("--record", str(record)))
    daemon = Daemon(tmp_path, arm=Ports(command_port, status_port), robot=robot_toml.name)
    doc = job(id=f"by-{kind}")
    try:
        daemon.start()
        with daemon.client() as c:
            assert c.submit(doc)["state"] == "queued"
            info = wait_state(c, doc["id"], {"done", "failed", "cancelled", "interrupted"}, timeout_s=90)
        assert info["state"] == "done", info
        assert daemon.stop() == 0, daemon.log.read_text()
    finally:
        if daemon.alive():
            daemon.kill()
        terminate(proc, 30.0)
    assert proc.returncode == 0, (tmp_path / "arm.log").read_text()
    model = load_robot(str(robot_toml))
    assert f"fake-robot {model.name} ready" in (tmp_path / "arm.log").read_text()
    expected = plan(plan_request(JobSpec.model_validate(doc), PlanningSection(), model))
    preset = plan(plan_request(JobSpec.model_validate(doc), PlanningSection(), "jaka-zu7"))
    assert expected.validation.passed
    assert expected.trajectory.q.shape != preset.trajectory.q.shape or not np.allclose(expected.trajectory.q, preset.trajectory.q)
    received = np.load(record)["joints_rad"]
    # the arm started at the robot's home, the plan's first setpoint: no reposition move, so it
    # received the plan, setpoint for setpoint (to the wire's resolution)
    assert received.shape == expected.trajectory.q.shape
    np.testing.assert_allclose(received, wire_rad(expected.trajectory.q), atol=1e-9)


def test_the_daemon_imports_no_command_module() -> None:
    """The daemon's robot comes from cell/robot.py, not from a ``cell/cmd_*`` command module."""
    probe = "import sys, cell.daemon; print(sorted(m for m in sys.modules if m.startswith('cell.cmd_')))"
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
