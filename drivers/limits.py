"""Joint limits of an arm, as plain numpy arrays in SI units (rad, rad/s, rad/s^2, rad/s^3).

Drivers may not import the planner, so they take this plain value; the cell derives it from
the one loaded robot model in exactly one place (``cell/robot.py``). The field names are those
of the planner's ``planning.kinematics.JointLimits`` and mean the same: in particular ``v_max``
is the speed limit of servo streaming, the servo cap (JAKA servo mode: 180 deg/s) already
applied by the robot loader (``planning/kinematics/model.py``), so planner, validator, guard,
stop profiles and simulated arm all use one speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_FIELDS = ("q_min", "q_max", "v_max", "a_max", "j_max")


@dataclass(frozen=True)
class ArmLimits:
    """Per-joint limits; every field is a float array of one value per joint.

    :param q_min: lower position limits, rad.
    :param q_max: upper position limits, rad.
    :param v_max: speed limits of the servo stream, rad/s (> 0).
    :param a_max: acceleration limits, rad/s^2 (> 0).
    :param j_max: jerk limits, rad/s^3 (> 0).
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray

    def __post_init__(self) -> None:
        arrays = {name: np.array(getattr(self, name), dtype=float) for name in _FIELDS}
        n = arrays["q_min"].shape
        for name, value in arrays.items():
            if value.ndim != 1 or value.shape != n or n[0] == 0:
                raise ValueError(f"{name}: expected one value per joint, got shape {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name}: values must be finite")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if np.any(arrays["q_min"] >= arrays["q_max"]):
            raise ValueError("q_min must be below q_max for every joint")
        for name in _FIELDS[2:]:
            if np.any(arrays[name] <= 0):
                raise ValueError(f"{name}: values must be > 0")

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.q_min.shape[0])
