"""Jerk-limited deceleration to rest from the current commanded motion (ruckig)."""

from __future__ import annotations

import numpy as np
from ruckig import ControlInterface, DurationDiscretization, InputParameter, Result, Ruckig, Trajectory

from drivers.limits import ArmLimits


def estimate_motion(history: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (rad), velocity (rad/s), acceleration (rad/s^2) at the last of equally spaced setpoints.

    :param history: the last 1-3 setpoints, shape (k, n_joints), oldest first, rad.
    :param period_s: time between them, s.

    With three points the quadratic through them is differentiated at the last point (exact for
    constant acceleration); with two, constant velocity; with one, at rest.
    """
    q = np.asarray(history, dtype=float)
    p = q[-1].copy()
    if len(q) >= 3:
        v = (3.0 * q[-1] - 4.0 * q[-2] + q[-3]) / (2.0 * period_s)
        a = (q[-1] - 2.0 * q[-2] + q[-3]) / period_s**2
    elif len(q) == 2:
        v = (q[-1] - q[-2]) / period_s
        a = np.zeros_like(p)
    else:
        v = np.zeros_like(p)
        a = np.zeros_like(p)
    return p, v, a


def deceleration_setpoints(
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    limits: ArmLimits,
    period_s: float,
) -> np.ndarray:
    """Setpoints (rad, shape (m, n_joints)) every ``period_s`` from the given state to rest.

    Time-optimal per ruckig's velocity interface with the per-joint velocity (servo), acceleration
    and jerk limits; the first row is one period after the given state, the last is at rest.
    Velocity and acceleration are clipped to the limits first (they come from finite differences).
    Position limits are not considered here: the caller's pre-send check covers them.
    """
    n = limits.n_joints
    v_max = limits.v_max
    a_max = limits.a_max
    otg = Ruckig(n, period_s)
    inp = InputParameter(n)
    inp.control_interface = ControlInterface.Velocity
    inp.duration_discretization = DurationDiscretization.Discrete
    inp.current_position = np.asarray(position, dtype=float).tolist()
    inp.current_velocity = np.clip(velocity, -v_max, v_max).tolist()
    inp.current_acceleration = np.clip(acceleration, -a_max, a_max).tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = v_max.tolist()
    inp.max_acceleration = a_max.tolist()
    inp.max_jerk = limits.j_max.tolist()
    trajectory = Trajectory(n)
    result = otg.calculate(inp, trajectory)
    if result != Result.Working:
        raise ValueError(f"ruckig could not plan the stop: {result}")
    steps = max(1, int(round(trajectory.duration / period_s)))
    times = np.minimum(np.arange(1, steps + 1) * period_s, trajectory.duration)
    return np.array([trajectory.at_time(t)[0] for t in times], dtype=float)
