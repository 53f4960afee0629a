"""Robot kinematics: models (D-H or URDF), FK, Jacobians, manipulability and path IK (mm, rad).

Public API::

    model = load_robot("paper-arm")          # or "jaka-zu7", or a path to a robot .toml
    kin = Kinematics(model)
    T = kin.fk(q)                            # (N, 4, 4) base->TCP, mm
    res = kin.ik_path(poses, q_seed)         # IKResult: one configuration, continuous, FK-checked
    kin.first_unreachable(poses)             # cheap reachability gate

Path IK is closed form (vectorised over the path, 8 branches, one followed) for spherical-wrist
D-H arms (ik_spherical.py, the paper arm) and UR-type D-H arms (ik_ur.py, the JAKA Zu presets),
numeric (Pinocchio, warm-started) otherwise, e.g. for URDF arms; ``kin.closed_form`` tells which.
"""

from planning.kinematics.ik import MIN_MANIPULABILITY, IKResult, Kinematics, ORIENTATION_TOL_RAD, POSITION_TOL_MM
from planning.kinematics.model import JointLimits, RobotModel, available_robots, load_robot

__all__ = [
    "IKResult",
    "JointLimits",
    "Kinematics",
    "MIN_MANIPULABILITY",
    "ORIENTATION_TOL_RAD",
    "POSITION_TOL_MM",
    "RobotModel",
    "available_robots",
    "load_robot",
]
