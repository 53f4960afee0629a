"""Singularities: a job whose motion would come near one is refused where the motion is made
(planning/trajectory/singularity.py, the configuration check of planning/trajectory/assemble.py),
never handed to the validator as a plan it rejects; the arm's configurations
(Kinematics.configuration_of, first_outside_configuration) against the closed-form branches."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from planning.errors import SingularityError, TrajectoryError, UnreachableError
from planning.kinematics import MIN_MANIPULABILITY, Kinematics, load_robot
from planning.kinematics.ik_spherical import branch_label
from planning.pipeline import PlanRequest, plan
from planning.trajectory import TrajectoryParams

PRESETS = ("paper-arm", "jaka-zu3", "jaka-zu7", "jaka-zu12")


def stroke(a: tuple[float, float], b: tuple[float, float]) -> dict:
    return {"points": [list(a), list(b)], "closed": False}


def ring(cx: float, cy: float, r: float, n: int = 40) -> dict:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return {"points": np.c_[cx + r * np.cos(t), cy + r * np.sin(t)].tolist(), "closed": True}


@pytest.mark.parametrize("preset", PRESETS)
def test_a_joint_state_is_in_the_one_branch_that_solves_its_pose_back_to_it(preset: str) -> None:
    model = load_robot(preset)
    kin = Kinematics(model)
    rng = np.random.default_rng(sum(map(ord, preset)))
    q = rng.uniform(model.limits.q_min, model.limits.q_max, (200, 6))
    q = q[kin.manipulability(q) > 2 * MIN_MANIPULABILITY]  # away from where branches meet
    assert len(q) > 50
    for state in q:
        branch = kin.configuration_of(state)
        assert branch is not None
        pose = kin.fk(state)[None]
        assert kin.first_outside_configuration(pose, branch, state) is None
        # the path IK from the state itself follows that branch and gives the state back
        res = kin.ik_path(pose, state)
        assert res.configuration == branch_label(branch)
        np.testing.assert_allclose(res.q[0], state, atol=1e-6)


def test_a_point_only_another_configuration_reaches_is_refused_before_drawing() -> None:
    """On jaka-zu7 the plane corner near (150, -112) mm is past joint 4's limit in the
    configuration at home and reachable in another: drawing it would change configuration on
    the way (through a singularity, which the validator refuses). The job is refused as
    ``unreachable`` naming the point, on one process and on two alike."""
    model = load_robot("jaka-zu7")
    kin = Kinematics(model)
    poses = model.default_work_plane.tool_poses(np.array([[150.38, -111.82]]), 0.0)
    assert kin.first_unreachable(poses, model.home_q) is None  # reachable...
    assert kin.first_outside_configuration(poses, kin.configuration_of(model.home_q), model.home_q) == 0  # ...elsewhere
    errors = []
    for workers in (1, 2):
        jobs = [ring(60.0 + 8 * k, 0.0, 3.0) for k in range(8)] + [ring(150.0, -112.0, 2.0)]
        with pytest.raises(UnreachableError) as err:
            plan(PlanRequest(polylines=jobs, robot=model, trajectory=TrajectoryParams(workers=workers)))
        errors.append(str(err.value))
    assert errors[0] == errors[1]
    assert "contour 8 point" in errors[0] and "another arm configuration than the one at home" in errors[0]


def test_a_stroke_through_a_near_singular_pose_is_refused_naming_where() -> None:
    model = load_robot("paper-arm")
    errors = []
    for workers in (1, 2):
        jobs = [ring(-40.0 + 8 * k, 0.0, 3.0) for k in range(8)] + [stroke((-113.3, 120.0), (-113.3, 130.6))]
        with pytest.raises(SingularityError) as err:
            plan(PlanRequest(polylines=jobs, robot=model, trajectory=TrajectoryParams(workers=workers)))
        errors.append(err.value)
    one, two = errors
    assert str(one) == str(two) and one.code == "singularity"
    assert str(one).startswith("contour 8 passes near a singularity of the arm at (-113.")
    assert one.manipulability < MIN_MANIPULABILITY
    back = pickle.loads(pickle.dumps(one))  # it crosses from the forked worker
    assert (type(back), str(back), back.position_mm, back.manipulability) == (
        SingularityError, str(one), one.position_mm, one.manipulability)


def test_the_planner_refuses_exactly_the_jobs_the_validator_would_reject(monkeypatch) -> None:
    """Strokes from inside jaka-zu7's reach out to random points of the band where the
    manipulability falls through the threshold (near its shoulder singularity, where the
    configuration at home ends), and small rings there: planned with the trajectory stage's check, and again with the check switched off and
    validated. Those the planner plans pass the validator, the unchecked plans too; every other
    outcome is the same, except that what the planner refuses as ``singularity`` the unchecked
    plan either fails the validator's manipulability check on or is refused for later on."""
    from planning.trajectory import assemble, contour_batch

    model = load_robot("jaka-zu7")
    kin = Kinematics(model)
    plane = model.default_work_plane
    xs, ys = np.meshgrid(np.arange(-305.0, -270.0, 1.0), np.arange(-70.0, 30.0, 2.0))
    xy = np.c_[xs.ravel(), ys.ravel()]
    # each point on its own, in the configuration a job's IK takes from home
    solved = [[kin.ik(pose, model.home_q) for pose in plane.tool_poses(xy, h)] for h in (0.0, 1.0, 5.0)]
    reachable = np.array([all(res[i].all_ok for res in solved) for i in range(len(xy))])
    manipulability = kin.manipulability(np.nan_to_num(np.vstack([res.q for res in solved[0]])))
    edge = xy[reachable & (manipulability > 0.3 * MIN_MANIPULABILITY) & (manipulability < 3 * MIN_MANIPULABILITY)]
    assert len(edge) > 20
    rng = np.random.default_rng(11)
    jobs = []
    for point in edge[rng.choice(len(edge), 24, replace=False)]:
        inward = point + np.array([15.0, 0.0]) + rng.uniform(-3.0, 3.0, 2)
        jobs.append(stroke(tuple(inward), tuple(point)) if rng.random() < 0.7 else ring(*point, rng.uniform(0.2, 0.6)))

    def outcomes(checked: bool) -> list[str]:
        out = []
        for job in jobs:
            try:
                result = plan(PlanRequest(polylines=[job], robot=model))
            except (SingularityError, UnreachableError, TrajectoryError) as exc:
                assert checked or exc.code != "singularity"  # unchecked, nothing refuses a singularity
                out.append(exc.code)
                continue
            if checked:
                assert result.validation.passed, result.validation.failure_counts
            out.append("singularity" if result.validation.failure_counts.get("manipulability") else "planned")
        return out

    checked = outcomes(True)
    monkeypatch.setattr(contour_batch, "check_manipulability", lambda *args: None)
    monkeypatch.setattr(assemble, "check_manipulability", lambda *args: None)
    unchecked = outcomes(False)
    for mine, theirs in zip(checked, unchecked):
        if mine == "singularity":
            # refused where the unchecked plan comes near the singularity; unchecked, the plan
            # goes on and either fails validation there or a later part of it is refused
            assert theirs != "planned"
        else:
            assert theirs == mine
    assert "planned" in checked
    assert sum(m == t == "singularity" for m, t in zip(checked, unchecked)) >= 3, " ".join(checked) + " | " + " ".join(unchecked)
