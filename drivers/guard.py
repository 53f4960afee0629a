"""The last check before a setpoint leaves the PC, independent of any planner.

Every setpoint must be finite, inside the joint position limits, and reachable from the previous
one (the robot's actual position for the first) within one period at the servo speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.limits import ArmLimits


@dataclass(frozen=True)
class LimitViolation:
    """One failed check.

    :param index: index of the setpoint in the stream.
    :param joint: joint number, 0-based.
    :param kind: ``"not_finite"``, ``"position_min"``, ``"position_max"`` or ``"velocity"``.
    :param value: the offending value (rad, or rad/s for ``"velocity"``).
    :param limit: the limit it broke (same unit).
    """

    index: int
    joint: int
    kind: str
    value: float
    limit: float

    def __str__(self) -> str:
        unit = "rad/s" if self.kind == "velocity" else "rad"
        return (
            f"setpoint {self.index} joint {self.joint}: {self.kind} {self.value:.6g} {unit} "
            f"beyond limit {self.limit:.6g} {unit}"
        )


class SetpointGuard:
    """Checks setpoints against position limits and the step-implied speed.

    :param limits: the arm's limits; the speed limit used is ``limits.servo_velocity_rad_s``.
    :param period_s: time between setpoints, s (the step of one period gives the speed).
    :param step_tolerance_rad: slack on each step, rad (e.g. the wire format's rounding).
    """

    def __init__(self, limits: ArmLimits, period_s: float, step_tolerance_rad: float = 0.0) -> None:
        if period_s <= 0:
            raise ValueError("period_s must be > 0")
        self._min = limits.position_min_rad
        self._max = limits.position_max_rad
        self._speed = limits.servo_velocity_rad_s
        self._max_step = self._speed * period_s + step_tolerance_rad
        self._period_s = period_s

    def check(self, index: int, setpoint: np.ndarray, previous: np.ndarray) -> LimitViolation | None:
        """The first violation of ``setpoint`` (rad) after ``previous`` (rad), or ``None``."""
        bad = ~np.isfinite(setpoint)
        if bad.any():
            joint = int(np.argmax(bad))
            return LimitViolation(index, joint, "not_finite", float(setpoint[joint]), float("nan"))
        below = setpoint < self._min
        if below.any():
            joint = int(np.argmax(below))
            return LimitViolation(index, joint, "position_min", float(setpoint[joint]), float(self._min[joint]))
        above = setpoint > self._max
        if above.any():
            joint = int(np.argmax(above))
            return LimitViolation(index, joint, "position_max", float(setpoint[joint]), float(self._max[joint]))
        step = np.abs(setpoint - previous)
        fast = step > self._max_step
        if fast.any():
            joint = int(np.argmax(fast))
            return LimitViolation(
                index, joint, "velocity", float(step[joint] / self._period_s), float(self._speed[joint])
            )
        return None
