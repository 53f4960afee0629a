"""Robot presets: values, serialisation, errors, and a fully reachable default work plane."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from planning.errors import RobotModelError
from planning.kinematics import JointLimits, Kinematics, available_robots, load_robot

PRESETS = ["paper-arm", "jaka-zu3", "jaka-zu5", "jaka-zu7", "jaka-zu12"]
# Distance from singularities over the picture: scaled-Jacobian manipulability (see fk.py).
MIN_MANIPULABILITY = 4e-3


def test_paper_arm_is_table_1():
    m = load_robot("paper-arm")
    table = [[80, 210, 90, 0], [275, 0, 0, 90], [65, 310, 90, 0], [0, 0, -90, 0], [0, 0, 90, -90], [0, 54.5, 0, 90]]
    np.testing.assert_allclose(m.to_dict()["dh"], table, atol=1e-12)
    assert m.urdf_path is None


def test_jaka_limits_from_the_protocol_reference():
    zu3, zu12 = load_robot("jaka-zu3"), load_robot("jaka-zu12")
    np.testing.assert_allclose(np.degrees(zu3.limits.q_min), [-360, -85, -175, -85, -360, -360])
    np.testing.assert_allclose(np.degrees(zu3.limits.q_max), [360, 265, 175, 265, 360, 360])
    # the published 3.84 rad/s of the Zu3 wrist is clamped to the servo-mode cap (180 deg/s)
    np.testing.assert_allclose(zu3.limits.v_max, [3.14] * 3 + [math.pi] * 3)
    np.testing.assert_allclose(zu12.limits.v_max, [2.09] * 3 + [3.14] * 3)
    np.testing.assert_allclose(zu12.limits.a_max, math.radians(720))
    assert zu3.dh[1, 0] == 248.0 and zu3.dh[3, 1] == 115.0 and zu3.dh[5, 1] == 106.5  # vendor URDF values


@pytest.mark.parametrize("name", PRESETS)
def test_preset_serialises_to_json(name):
    m = load_robot(name)
    d = json.loads(json.dumps(m.to_dict()))
    assert d["name"] == name
    assert len(d["dh"]) == 6 and all(len(r) == 4 for r in d["dh"])
    lim = d["limits"]
    assert set(lim) == {"position_min_rad", "position_max_rad", "velocity_rad_s", "acceleration_rad_s2", "jerk_rad_s3"}
    assert all(j > a > 0 for j, a in zip(lim["jerk_rad_s3"], lim["acceleration_rad_s2"]))
    assert m.limits.contains(m.home_q)


def _grid(n: int = 21) -> np.ndarray:
    g = np.linspace(-100.0, 100.0, n)
    x, y = np.meshgrid(g, g)
    x[1::2] = x[1::2, ::-1]  # serpentine, so neighbours are neighbours
    return np.column_stack([x.ravel(), y.ravel()])


@pytest.mark.parametrize("name", PRESETS)
def test_default_work_plane_fully_reachable(name):
    m = load_robot(name)
    kin = Kinematics(m)
    wp = m.default_work_plane
    xy = _grid()
    poses = np.concatenate([wp.tool_poses(xy, 0.0), wp.tool_poses(xy[::-1], 30.0)])
    assert kin.first_unreachable(poses, m.home_q) is None
    res = kin.ik_path(poses, m.home_q, max_step_rad=None)
    assert res.all_ok
    assert kin.manipulability(res.q).min() > MIN_MANIPULABILITY
    margin = np.minimum(res.q - m.limits.q_min, m.limits.q_max - res.q).min()
    assert margin > math.radians(5)
    # home is the tool 50 mm above the centre, pointing into the plane (to 1 deg rounding)
    home_tcp = kin.fk(m.home_q)
    assert np.dot(home_tcp[:3, 2], -wp.normal) > math.cos(math.radians(5))
    assert abs(wp.to_plane(home_tcp[:3, 3])[0, 2] - 50.0) < 15.0


def test_servo_velocity_cap(tmp_path):
    assert all(load_robot(n).limits.v_max.max() <= math.pi for n in PRESETS)
    assert load_robot("paper-arm").limits.v_max.tolist() == [math.pi] * 6  # wrist published 2 pi
    text = (Path(__file__).resolve().parents[1] / "config" / "robots" / "jaka-zu3.toml").read_text()
    own = tmp_path / "zu3-fast-driver.toml"
    own.write_text(text.replace("[limits]\n", "[limits]\nservo_velocity_cap_rad_s = 10.0\n"))
    np.testing.assert_allclose(load_robot(str(own)).limits.v_max, [3.14] * 3 + [3.84] * 3)
    own.write_text(text.replace("[limits]\n", "[limits]\nservo_velocity_cap_rad_s = 0\n"))
    with pytest.raises(RobotModelError, match="servo_velocity_cap"):
        load_robot(str(own))


def test_unknown_robot_and_bad_files(tmp_path):
    with pytest.raises(RobotModelError, match="unknown robot"):
        load_robot("no-such-arm")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[kinematics]\ndh = [[0, 0, 0, 0]]\nhome_deg = [0,0,0,0,0,0]\n')
    with pytest.raises(RobotModelError):
        load_robot(str(bad))
    bad.write_text("not = [toml")
    with pytest.raises(RobotModelError):
        load_robot(str(bad))


def test_joint_limits_validation():
    z, one = np.zeros(6), np.ones(6)
    with pytest.raises(RobotModelError):
        JointLimits(one, z, one, one, one)  # q_min > q_max
    with pytest.raises(RobotModelError):
        JointLimits(-one, one, -one, one, one)  # negative velocity
    lim = JointLimits(-one, one, one, one, one)
    assert lim.contains(np.zeros((3, 6))).all() and not lim.contains(np.full(6, 2.0))
    assert set(available_robots()) >= set(PRESETS)
