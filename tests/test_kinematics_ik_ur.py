"""UR-type closed-form IK (JAKA Zu presets): all 8 branches, path following, singular and
unreachable poses, detection."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from planning.kinematics import Kinematics, load_robot
from planning.kinematics.fk import ForwardKinematics
from planning.kinematics.ik_numeric import NumericIK
from planning.kinematics.ik_spherical import N_BRANCHES, branch_label, is_spherical_wrist
from planning.kinematics.ik_ur import URTypeIK, is_ur_type
from support_kinematics import rotz

JAKA = ["jaka-zu3", "jaka-zu5", "jaka-zu7", "jaka-zu12"]


def _wrap(x: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * x))



def _assert_branches(kin: Kinematics, q: np.ndarray, tol_q: float = 1e-8) -> None:
    """The 8 branches of FK(q) contain q (mod 2 pi) and every finite one reproduces the pose."""
    poses = kin.fk(q)
    sols = URTypeIK(kin.model.dh, kin.model.tool_offset_mm).solve(poses)
    assert sols.shape == (len(q), N_BRANCHES, 6)
    err = np.abs(_wrap(sols - q[:, None])).max(axis=2)  # (N, 8), NaN for missing branches
    assert np.nanmin(err, axis=1).max() < tol_q
    finite = np.all(np.isfinite(sols), axis=2)
    assert np.array_equal(finite, np.any(np.isfinite(sols), axis=2))  # a branch is all NaN or none
    back = kin.fk(sols[finite])
    target = np.broadcast_to(poses[:, None], sols.shape[:2] + (4, 4))[finite]
    assert np.linalg.norm(back[:, :3, 3] - target[:, :3, 3], axis=1).max() < 1e-6  # mm
    assert np.abs(back[:, :3, :3] - target[:, :3, :3]).max() < 1e-9


def _random_regular_q(kin: Kinematics, n: int, seed: int) -> np.ndarray:
    """Joint vectors inside the limits, away from the wrist, elbow and shoulder singularities."""
    lim = kin.model.limits
    q = np.random.default_rng(seed).uniform(lim.q_min, lim.q_max, (4 * n, 6))
    th = q + kin.model.dh[:, 3]
    regular = (np.abs(np.sin(th[:, 4])) > 0.05) & (np.abs(np.sin(th[:, 2])) > 0.05) & (kin.manipulability(q) > 1e-3)
    q = q[regular][:n]
    assert len(q) == n
    return q


def test_detection():
    for name in JAKA:
        dh = load_robot(name).dh
        assert is_ur_type(dh) and not is_spherical_wrist(dh)
        assert Kinematics(load_robot(name)).closed_form
    paper = load_robot("paper-arm").dh
    assert is_spherical_wrist(paper) and not is_ur_type(paper)
    assert not is_ur_type(None)
    zu7 = load_robot("jaka-zu7").dh
    for row, col, value in [(3, 0, 5.0), (2, 2, np.pi / 2), (5, 2, np.pi / 2), (1, 0, 0.0), (4, 2, np.pi / 4)]:
        bent = zu7.copy()
        bent[row, col] = value
        assert not is_ur_type(bent), (row, col)
    with pytest.raises(ValueError):
        URTypeIK(paper, np.eye(4))


@pytest.mark.parametrize("name", JAKA)
def test_branches_contain_the_generating_solution(name):
    kin = Kinematics(load_robot(name))
    _assert_branches(kin, _random_regular_q(kin, 400, seed=3))


def test_sign_conventions_and_a_tool_offset():
    """Every sign pattern of alpha_1, alpha_4, alpha_5, a_2, a_3 (the UR pattern a_2, a_3 < 0,
    alpha_5 = -90 deg among them), lateral offsets split over d_2..d_4, theta offsets and a
    tilted tool: derived from the D-H products, so all of them solve."""
    model = load_robot("jaka-zu7")
    tool = np.eye(4)
    tool[:3, :3] = rotz(np.array(0.3))[:3, :3] @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    tool[:3, 3] = [10.0, -5.0, 120.0]
    for signs in itertools.product([1.0, -1.0], repeat=5):
        dh = model.dh.copy()
        dh[[0, 3, 4], 2] *= signs[:3]
        dh[[1, 2], 0] *= signs[3:]
        dh[:, 1] += [0.0, 20.0, -35.0, 0.0, 0.0, 0.0]
        dh[:, 3] = [0.1, -np.pi / 2, 0.2, np.pi / 2, -0.3, np.pi]
        kin = Kinematics(replace(model, dh=dh, tool_offset_mm=tool))
        assert kin.closed_form
        _assert_branches(kin, _random_regular_q(kin, 60, seed=int(sum(signs) + 10)))


def _dense_plane_path(kin: Kinematics, n: int = 2000) -> np.ndarray:
    """A 0.3 mm-spaced spiral over the default work plane (up to 90 mm out), lifted to 20 mm."""
    t = np.linspace(0.0, 6 * np.pi, n)
    rad = 15.0 + 75.0 * t / t[-1]
    xy = np.column_stack([rad * np.cos(t), rad * np.sin(t)])
    return kin.model.default_work_plane.tool_poses(xy, 20.0 * t / t[-1])


@pytest.mark.parametrize("name", JAKA)
def test_dense_path_one_branch_continuous_and_matches_numeric(name):
    kin = Kinematics(load_robot(name))
    poses = _dense_plane_path(kin)
    res = kin.ik_path(poses, kin.model.home_q)
    assert res.all_ok
    assert res.configuration in {branch_label(b) for b in range(N_BRANCHES)}
    assert np.abs(np.diff(res.q, axis=0)).max() < 0.02  # <= 0.3 mm steps: no flip, no 2 pi jump
    assert np.abs(res.q[0] - kin.model.home_q).max() < 0.3  # the configuration of home
    # The numeric solver, seeded near the start, follows the same configuration.
    q_num, converged = NumericIK(ForwardKinematics(kin.model)).solve_path(poses[::5], res.q[0] + 0.02)
    assert converged.all()
    assert np.abs(q_num - res.q[::5]).max() < 1e-6


@pytest.mark.parametrize("name", ["jaka-zu5", "jaka-zu12"])
def test_configuration_is_the_one_nearest_the_seed(name):
    """Seeded with a branch's exact solution at the first pose, the path follows that branch."""
    kin = Kinematics(load_robot(name))
    poses = _dense_plane_path(kin, n=300)
    lim = kin.model.limits
    sols = URTypeIK(kin.model.dh, kin.model.tool_offset_mm).solve(poses[:1])[0]
    followed = set()
    for b in np.flatnonzero(np.all(np.isfinite(sols), axis=1)):
        turns = np.stack([sols[b] + 2 * np.pi * k for k in (0, -1, 1)])  # into the limits if possible
        seed = turns[np.argmax((turns >= lim.q_min) & (turns <= lim.q_max), axis=0), np.arange(6)]
        res = kin.ik_path(poses, seed)
        if res.all_ok and res.configuration == branch_label(b):
            assert np.abs(res.q[0] - seed).max() < 1e-9
            followed.add(b)
    assert len(followed) >= 6


@pytest.mark.parametrize("name", ["jaka-zu3", "jaka-zu7"])
def test_one_branch_is_that_column_of_all_eight(name):
    """Solving one branch (what a long path follows) gives exactly that branch's column of
    the 8-branch solve, on regular, wrist-singular and unreachable poses."""
    kin = Kinematics(load_robot(name))
    solver = URTypeIK(kin.model.dh, kin.model.tool_offset_mm)
    q = _random_regular_q(kin, 60, seed=5)
    q[20:30, 4] = -kin.model.dh[4, 3]  # theta_5 = 0: wrist singular
    poses = kin.fk(q)
    poses[50, :3, 3] += [3000.0, 0.0, 0.0]  # out of reach
    every = solver.solve(poses, q_seed=q[0])
    assert np.isnan(every[50]).all() and np.isfinite(every[:20]).all(axis=2).any(axis=1).all()
    for branch in range(N_BRANCHES):
        np.testing.assert_array_equal(solver.solve(poses, branch, q[0])[:, 0], every[:, branch])


def test_unreachable_poses_are_nan_and_not_ok():
    kin = Kinematics(load_robot("jaka-zu7"))
    solver = URTypeIK(kin.model.dh, kin.model.tool_offset_mm)
    poses = _dense_plane_path(kin, n=100).copy()
    poses[40, :3, 3] += [3000.0, 0.0, 0.0]  # beyond the reach: planar 2R fails in every branch
    poses[60, :3, 3] = [0.0, 0.0, 300.0]  # p5 inside the |d_4| cylinder about axis 1: no joint 1
    sols = solver.solve(poses[[40, 60]])
    assert np.isnan(sols).all()
    res = kin.ik_path(poses, kin.model.home_q, max_step_rad=None)
    assert np.flatnonzero(~res.ok).tolist() == [40, 60]
    assert np.isinf(res.position_error_mm[[40, 60]]).all()
    assert kin.first_unreachable(poses) == 40


def test_wrist_singularity_holds_q6():
    """q5 = 0 (tool z parallel to axes 2-4): q6 is free; it stays at the seed's, then continuous."""
    kin = Kinematics(load_robot("jaka-zu7"))
    solver = URTypeIK(kin.model.dh, kin.model.tool_offset_mm)
    q_sing = np.array([0.3, 1.2, -1.5, 0.4, 0.0, 0.7])
    pose = kin.fk(q_sing)
    sols = solver.solve(pose[None], q_seed=q_sing)[0]
    assert np.isfinite(sols).all()
    back = kin.fk(sols)
    assert np.abs(back - pose).max() < 1e-9
    singular = np.abs(np.sin(sols[:, 4])) < 1e-9  # the shoulder=front branches (0..3)
    assert singular[:4].all() and not singular[4:].any()
    assert np.abs(sols[singular, 5] - q_sing[5]).max() < 1e-12  # held at the seed's q6
    res = kin.ik(pose, q_sing)
    assert res.ok[0] and np.abs(_wrap(res.q[0] - q_sing)).max() < 1e-9

    # Spinning the tool about its axis while singular: only q4 - q6 matters; q6 stays held.
    spin = pose @ rotz(np.linspace(0.0, 1.0, 200))
    res = kin.ik_path(spin, q_sing)
    assert res.all_ok and np.isfinite(res.q).all()
    assert np.abs(res.q[:, 5] - q_sing[5]).max() < 1e-9
    assert np.abs(np.diff(res.q, axis=0)).max() < 0.01

    # A path that becomes singular half-way: q6 holds the last regular value, no jump.
    q_path = np.tile(q_sing, (101, 1))
    q_path[:, 4] = np.r_[np.linspace(0.2, 0.0, 51), np.zeros(50)]
    res = kin.ik_path(kin.fk(q_path), q_path[0])
    assert res.all_ok
    assert np.abs(res.q - q_path).max() < 1e-6
