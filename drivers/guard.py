"""The last check before a setpoint leaves the PC, independent of any planner.

Every setpoint must be finite, inside the joint position limits, and reachable from the previous
one within one period at the servo speed limit. The first setpoint of a stream must be reachable
from *every* position the robot may be at (e.g. both its actual and its commanded position, which
differ while the controller still executes buffered setpoints or the status lags).

From the third setpoint of a stream on (two sent setpoints before it), the acceleration is
checked too: the second difference (s_k - 2 s_{k-1} + s_{k-2}) / T^2 must stay within the
acceleration limit times :data:`ACCELERATION_MARGIN`, plus the slack the wire rounding can add
to a second difference (``step_tolerance_rad`` / T^2). The first two setpoints are left to the
step check from every possible start position, as that start (the arm at rest, known only to
the reposition tolerance) is not a setpoint of the stream.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from drivers.limits import ArmLimits

ACCELERATION_MARGIN = 1.05
"""Share of the acceleration limit the guard's finite-difference estimate may reach. Every
stream is planned within the limit as the same estimate measures it (the plan validator's
second differences; the stop profile and the move to a plan's start are jerk-limited ruckig
profiles, whose second difference is an average of the acceleration over two periods and so
within the limit), so the 5 % are for the one stencil that spans the switch from a plan to its
stop profile (planned from a three-point motion estimate) and for floating-point rounding, not
for any planned motion."""


@dataclass(frozen=True)
class LimitViolation:
    """One failed check.

    :param index: index of the setpoint in the stream.
    :param joint: joint number, 0-based.
    :param kind: ``"not_finite"``, ``"position_min"``, ``"position_max"``, ``"velocity"`` or
        ``"acceleration"``.
    :param value: the offending value (rad, rad/s for ``"velocity"``, rad/s^2 for
        ``"acceleration"``).
    :param limit: the limit it broke (same unit).
    :param reference: for ``"velocity"``, the name of the position the step was measured from
        (e.g. ``"previous setpoint"``, ``"actual position"``, ``"commanded position"``); else ``""``.
    """

    index: int
    joint: int
    kind: str
    value: float
    limit: float
    reference: str = ""

    def __str__(self) -> str:
        unit = {"velocity": "rad/s", "acceleration": "rad/s^2"}.get(self.kind, "rad")
        origin = f" (step from the {self.reference})" if self.reference else ""
        return (
            f"setpoint {self.index} joint {self.joint}: {self.kind} {self.value:.6g} {unit} "
            f"beyond limit {self.limit:.6g} {unit}{origin}"
        )


class SetpointGuard:
    """Checks setpoints against position limits, the step-implied speed and acceleration.

    :param limits: the arm's limits; the speed limit used is ``limits.v_max`` (the servo stream's),
        the acceleration limit ``limits.a_max`` (times :data:`ACCELERATION_MARGIN`).
    :param period_s: time between setpoints, s (the step of one period gives the speed).
    :param step_tolerance_rad: slack on each step, rad (e.g. the wire format's rounding).
    """

    def __init__(self, limits: ArmLimits, period_s: float, step_tolerance_rad: float = 0.0) -> None:
        if period_s <= 0:
            raise ValueError("period_s must be > 0")
        self._min = limits.q_min
        self._max = limits.q_max
        self._speed = limits.v_max
        self._max_step = self._speed * period_s + step_tolerance_rad
        self._accel = limits.a_max * ACCELERATION_MARGIN
        self._max_second_difference = self._accel * period_s**2 + step_tolerance_rad
        self._period_s = period_s

    def check(
        self, index: int, setpoint: np.ndarray, previous: np.ndarray, names: Sequence[str] | None = None,
        before: np.ndarray | None = None,
    ) -> LimitViolation | None:
        """The first violation of ``setpoint`` (rad) after ``previous`` (rad), or ``None``.

        :param previous: the position the step starts from, shape (n,), or a (k, n) stack of
            positions the robot may be at: the step must be within the cap from every row, rad.
        :param names: one name per row of ``previous`` for the violation (default
            ``"reference <i>"``).
        :param before: the setpoint sent one period before ``previous`` (a single row then),
            rad: the second difference is checked against the acceleration limit; None: not
            checked (the start of a stream).
        """
        references = np.atleast_2d(np.asarray(previous, dtype=float))
        labels = [f"reference {i}" for i in range(len(references))] if names is None else list(names)
        if len(labels) != len(references):
            raise ValueError(f"{len(labels)} names for {len(references)} references")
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
        for label, reference in zip(labels, references):
            step = np.abs(setpoint - reference)
            fast = step > self._max_step
            if fast.any():
                joint = int(np.argmax(fast))
                return LimitViolation(
                    index, joint, "velocity", float(step[joint] / self._period_s), float(self._speed[joint]), label
                )
        if before is not None:
            second = np.abs(setpoint - 2.0 * references[0] + np.asarray(before, dtype=float))
            fast = second > self._max_second_difference
            if fast.any():
                joint = int(np.argmax(fast))
                return LimitViolation(
                    index, joint, "acceleration", float(second[joint] / self._period_s**2),
                    float(self._accel[joint]), labels[0],
                )
        return None
