"""Checks on what a simulated arm recorded: the setpoints' finite differences against the limits
of the test robot (velocity, acceleration, jerk), with the slack the wire's rounding adds."""

from __future__ import annotations

import numpy as np
from support_daemon import ROBOT

from cell.robot import load_cell_robot
from planning.trajectory.differences import limit_ratios

LIMITS = load_cell_robot(ROBOT)[1]
"""The driver limits of the test robot (what the simulated arm and the pre-send guard enforce)."""
PERIOD_S = 0.008
"""The arm's servo period, s."""
_QUANTUM_RAD = np.radians(1e-6)
WIRE_SLACK = np.array([
    _QUANTUM_RAD / PERIOD_S / LIMITS.v_max.min(),
    2 * _QUANTUM_RAD / PERIOD_S**2 / LIMITS.a_max.min(),
    4 * _QUANTUM_RAD / PERIOD_S**3 / LIMITS.j_max.min(),
])
"""What the wire's rounding (to 1e-6 deg, so at most half that per setpoint) can add to the
recorded setpoints' velocity, acceleration and jerk ratios (first, second, third differences)."""


def ratios(q: np.ndarray, period_s: float = PERIOD_S) -> np.ndarray:
    """(3,) worst joint |v|/v_max, |a|/a_max, |j|/j_max of uniform samples ``q`` (rad, every ``period_s``)."""
    return limit_ratios(q, period_s, LIMITS.v_max, LIMITS.a_max, LIMITS.j_max).max(axis=1)


def assert_recorded_within_limits(recorded: np.ndarray) -> None:
    """Setpoints an arm recorded (rad, one per servo period) keep every limit, up to the wire's rounding."""
    assert len(recorded) > 3, len(recorded)
    assert np.all(ratios(recorded) <= 1.0 + WIRE_SLACK), ratios(recorded)
