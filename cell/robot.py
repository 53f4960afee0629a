"""The cell's robot: the one loaded robot model, and the driver-side limits derived from it.

``load_robot`` (``planning/kinematics/model.py``) reads a preset name, a robot TOML path or a
TOML pointing to a URDF into one :class:`~planning.kinematics.RobotModel` (kinematics, home,
limits with the servo speed cap applied, tool, default work plane). Drivers may not import the
planner, so they take :class:`~drivers.limits.ArmLimits`; :func:`arm_limits` is the only place
that value is made, so the planner, validator, executor, guard, stop profiles and simulated arm
all check against the same numbers.
"""

from __future__ import annotations

from pathlib import Path

from drivers.limits import ArmLimits
from planning.kinematics import RobotModel, load_robot


def arm_limits(robot: RobotModel) -> ArmLimits:
    """The drivers' copy of ``robot.limits`` (rad, rad/s, rad/s^2, rad/s^3; v_max servo-capped)."""
    lim = robot.limits
    return ArmLimits(q_min=lim.q_min, q_max=lim.q_max, v_max=lim.v_max, a_max=lim.a_max, j_max=lim.j_max)


def load_cell_robot(name_or_path: str | Path) -> tuple[RobotModel, ArmLimits]:
    """The robot ``name_or_path`` names (preset, TOML path, TOML with a URDF) and its driver limits.

    Raises:
        planning.errors.RobotModelError: unknown preset, missing or invalid file.
    """
    robot = load_robot(name_or_path)
    return robot, arm_limits(robot)
