"""IK: round trips FK(IK(x)) = x, one configuration along paths, unwrapping, unreachable poses."""

from __future__ import annotations

import numpy as np
import pytest

from planning.errors import UnreachableError
from planning.kinematics import IKResult, Kinematics, load_robot
from planning.kinematics.ik_spherical import SphericalWristIK, is_spherical_wrist
from support_kinematics import rotz


@pytest.fixture(scope="module")
def paper():
    return Kinematics(load_robot("paper-arm"))


@pytest.fixture(scope="module")
def zu7():
    return Kinematics(load_robot("jaka-zu7"))



def test_solver_choice(paper, zu7):
    assert paper.closed_form and is_spherical_wrist(paper.model.dh)
    assert zu7.closed_form and not is_spherical_wrist(zu7.model.dh)  # UR-type closed form


def test_closed_form_finds_the_generating_solution_among_its_branches(paper):
    model = paper.model
    rng = np.random.default_rng(5)
    q = rng.uniform(model.limits.q_min, model.limits.q_max, (500, 6))
    poses = paper.fk(q)
    sols = SphericalWristIK(model.dh, model.tool_offset_mm).solve(poses)  # (N, 8, 6)
    diff = np.angle(np.exp(1j * (sols - q[:, None])))
    assert np.nanmax(np.nanmin(np.abs(diff).max(axis=2), axis=1)) < 1e-8
    for b in range(8):  # every finite branch reproduces the pose
        ok = np.all(np.isfinite(sols[:, b]), axis=1)
        t = paper.fk(sols[ok, b])
        assert np.abs(t - poses[ok]).max() < 1e-8


@pytest.mark.parametrize("name", ["paper-arm", "jaka-zu5", "jaka-zu7"])
def test_round_trip_on_random_reachable_poses(name):
    kin = Kinematics(load_robot(name))
    lim = kin.model.limits
    rng = np.random.default_rng(9)
    q_true = rng.uniform(lim.q_min * 0.8, lim.q_max * 0.8, (80, 6))
    q_true = q_true[kin.manipulability(q_true) > 2e-3][:40]  # away from singularities
    assert len(q_true) >= 20
    for q in q_true:
        target = kin.fk(q)
        seed = q + rng.normal(0, 0.03, 6)  # a seed near the generating configuration
        res = kin.ik(target, seed)
        assert isinstance(res, IKResult)
        assert res.ok[0], (res.position_error_mm, res.orientation_error_rad)
        back = kin.fk(res.q[0])
        assert np.linalg.norm(back[:3, 3] - target[:3, 3]) < 1e-3
        assert np.abs(back[:3, :3] - target[:3, :3]).max() < 1e-6
        # the configuration nearest the seed (ill-conditioned poses may differ slightly in q)
        assert np.abs(res.q[0] - q).max() < 0.05


def _circle_path(kin: Kinematics, n: int = 600, radius: float = 80.0) -> np.ndarray:
    wp = kin.model.default_work_plane
    t = np.linspace(0, 2 * np.pi, n)
    return wp.tool_poses(np.column_stack([radius * np.cos(t), radius * np.sin(t)]), 0.0)


@pytest.mark.parametrize("name", ["paper-arm", "jaka-zu3", "jaka-zu7", "jaka-zu12"])
def test_dense_path_one_configuration(name):
    kin = Kinematics(load_robot(name))
    poses = _circle_path(kin)
    res = kin.ik_path(poses, kin.model.home_q)
    assert res.first_failure() is None
    assert res.all_ok
    assert res.position_error_mm.max() < 1e-3 and res.orientation_error_rad.max() < 1e-6
    steps = np.abs(np.diff(res.q, axis=0)).max()
    assert steps < 0.05  # 0.84 mm between samples: no flip, no 2 pi jump
    back = kin.fk(res.q)
    assert np.abs(back[:, :3, 3] - poses[:, :3, 3]).max() < 1e-3


def test_closed_form_and_numeric_agree_on_the_paper_arm(paper):
    """The numeric solver (forced) follows the same configuration as the closed form."""
    from planning.kinematics.ik_numeric import NumericIK
    from planning.kinematics.fk import ForwardKinematics

    poses = _circle_path(paper, n=200)
    closed = paper.ik_path(poses, paper.model.home_q)
    q_num, converged = NumericIK(ForwardKinematics(paper.model)).solve_path(poses, closed.q[0])
    assert converged.all()
    assert np.abs(q_num - closed.q).max() < 1e-6


def test_configuration_is_the_one_nearest_the_seed(paper):
    """Seeded with a branch's exact solution at the first pose, the path follows that branch."""
    from planning.kinematics.ik_spherical import branch_label

    poses = _circle_path(paper, n=100)
    sols = SphericalWristIK(paper.model.dh, paper.model.tool_offset_mm).solve(poses[:1])[0]
    followed = set()
    for b in range(8):
        if not np.all(np.isfinite(sols[b])):
            continue
        res = paper.ik_path(poses, sols[b])
        if res.all_ok and res.configuration == branch_label(b):
            assert np.abs(np.angle(np.exp(1j * (res.q[0] - sols[b])))).max() < 1e-9
            assert np.abs(np.diff(res.q, axis=0)).max() < 0.1
            followed.add(res.configuration)
    assert len(followed) >= 2
    assert paper.ik_path(poses, paper.model.home_q).configuration in followed


def test_unwrapping_across_pi_on_a_two_turn_joint(paper):
    """Spin the tool about its axis from 0.6 to 1.6 turns: q6 (+-2 pi) passes +-pi continuously."""
    wp = paper.model.default_work_plane
    base = wp.tool_poses(np.zeros((1, 2)), 10.0)[0]
    angles = np.linspace(0.0, 1.6 * np.pi, 400)
    poses = base @ rotz(angles)
    res = paper.ik_path(poses, paper.model.home_q)
    assert res.all_ok
    q6 = res.q[:, 5]
    assert np.abs(np.diff(q6)).max() < 0.05
    assert abs(abs(q6[-1] - q6[0]) - 1.6 * np.pi) < 1e-6  # moved 1.6 pi, never wrapped
    assert np.abs(np.diff(res.q[:, :5], axis=0)).max() < 1e-9  # only the flange joint turns


def test_unreachable_pose_detected_with_its_index(paper, zu7):
    for kin in (paper, zu7):
        poses = _circle_path(kin, n=100).copy()
        poses[37, :3, 3] += [3000.0, 0.0, 0.0]
        assert kin.first_unreachable(poses) == 37
        assert kin.first_unreachable(np.delete(poses, 37, axis=0)) is None
        with pytest.raises(UnreachableError) as err:
            kin.require_reachable(poses)
        assert err.value.index == 37 and err.value.code == "unreachable"
        assert err.value.position_mm[0] == pytest.approx(poses[37, 0, 3])
        assert "37" in str(err.value)


@pytest.mark.parametrize("name", ["paper-arm", "jaka-zu7"])
def test_solution_outside_position_limits_is_not_ok(name):
    from dataclasses import replace

    model = load_robot(name)
    lim = model.limits
    q_min = lim.q_min.copy()
    q_max = lim.q_max.copy()
    q_min[0] = model.home_q[0] + 0.05  # home pose's J1 angle is now below the limit,
    q_max[0] = model.home_q[0] + 0.2  # and so is every other branch's J1 (and J1 +- 2 pi)
    tight = Kinematics(replace(model, limits=replace(lim, q_min=q_min, q_max=q_max),
                               home_q=model.home_q + [0.1, 0, 0, 0, 0, 0]))
    poses = Kinematics(model).fk(model.home_q[None])
    res = tight.ik_path(poses, model.home_q)
    assert not res.ok[0]
    assert res.position_error_mm[0] < 1e-3  # solved, but rejected for the limit
    assert tight.first_unreachable(poses) == 0


def test_first_failure_none_and_index():
    ok = np.array([True, True, False, True])
    r = IKResult(np.zeros((4, 6)), ok, np.zeros(4), np.zeros(4), "x")
    assert r.first_failure() == 2
    assert IKResult(np.zeros((1, 6)), np.array([True]), np.zeros(1), np.zeros(1), "x").first_failure() is None
