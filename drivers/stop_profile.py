"""Jerk-limited deceleration to rest from the current commanded motion (ruckig).

The motion is known only from the last setpoints sent (:func:`estimate_motion`), and ruckig's
velocity interface bounds acceleration and jerk but not velocity: from a joint still
accelerating towards its speed limit the time-optimal stop first ramps the acceleration down
under the jerk limit, so its velocity peaks at v + a|a| / (2 j). :func:`stoppable_state` brings the
estimate into the set of states whose stop keeps the speed limit before the stop is planned
(docs/reliability.md, "The stop profile").
"""

from __future__ import annotations

import logging

import numpy as np
from ruckig import ControlInterface, DurationDiscretization, InputParameter, Result, Ruckig, Trajectory

from drivers.limits import ArmLimits

log = logging.getLogger(__name__)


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


def stoppable_state(
    velocity: np.ndarray, acceleration: np.ndarray, limits: ArmLimits, period_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """A state (rad/s, rad/s^2 per joint) from which the time-optimal jerk-limited stop keeps every
    joint within its speed limit, from a three-point estimate (:func:`estimate_motion`).

    The stop first ramps the acceleration to 0 at the jerk limit j, so its velocity travels
    a^2 / (2 j) further in the direction of a: the stoppable states are |v| <= v_max with
    v sign(a) + a^2 / (2 j) <= v_max. The state of a motion within the limits always is one, but
    the estimate is exact only for a constant acceleration: setpoints sent under a constant jerk
    s over their last two periods T are at (v + s T^2 / 3, a + s T). Per joint, in order:

    1. velocity and acceleration clipped to the limits;
    2. if outside the set, the smallest such correction that brings it in (s of the sign opposite
       to a, |s| <= j, |a| not crossing 0): at |s| = j, the state of setpoints that ramp the
       acceleration down at the jerk limit, as a time-optimal move reaching its speed limit does;
    3. if still outside, |a| lowered to sqrt(2 j (v_max - v sign(a))).

    A state inside the set is returned clipped and otherwise unchanged.
    """
    v_max, a_max, j_max = limits.v_max, limits.a_max, limits.j_max
    clipped_v = np.clip(np.asarray(velocity, dtype=float), -v_max, v_max)
    a = np.clip(np.asarray(acceleration, dtype=float), -a_max, a_max)
    sign, size = np.sign(a), np.abs(a)
    excess = np.maximum(clipped_v * sign + a**2 / (2.0 * j_max) - v_max, 0.0)
    # correction by s = -sign f j (0 <= f <= 1): the excess becomes
    # excess + f^2 j T^2 / 2 - f (j T^2 / 3 + |a| T), falling while |a| - f j T >= 0;
    # f is its smallest root, in the stable form 2 c / (b + sqrt(b^2 - 4 a c))
    b = j_max * period_s**2 / 3.0 + size * period_s
    disc = b**2 - 2.0 * j_max * period_s**2 * excess
    share = np.where(disc >= 0.0, 2.0 * excess / (b + np.sqrt(np.maximum(disc, 0.0))), 1.0)
    share = np.minimum(share, np.minimum(1.0, size / (j_max * period_s)))
    v = np.clip(clipped_v - sign * share * j_max * period_s**2 / 3.0, -v_max, v_max)
    room = v_max - v * sign  # velocity the ramp of a to 0 may still add, >= 0
    stoppable = sign * np.minimum(size - share * j_max * period_s, np.sqrt(2.0 * j_max * room))
    changed = np.flatnonzero(stoppable != a)
    if changed.size:
        log.debug(
            "stop from outside the stoppable states: joints %s (v, a) (%s, %s) -> (%s, %s) rad/s, rad/s^2",
            changed.tolist(), clipped_v[changed].round(4).tolist(), a[changed].round(4).tolist(),
            v[changed].round(4).tolist(), stoppable[changed].round(4).tolist(),
        )
    return v, stoppable


def deceleration_setpoints(
    position: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    limits: ArmLimits,
    period_s: float,
) -> np.ndarray:
    """Setpoints (rad, shape (m, n_joints)) every ``period_s`` from the given state to rest.

    Time-optimal per ruckig's velocity interface with the per-joint acceleration and jerk limits,
    from :func:`stoppable_state` of the given state (so every joint's velocity stays within the
    servo speed limit, which that interface does not bound itself); the first row is one period
    after the given state, the last is at rest. Position limits are not considered here: the
    caller's pre-send check covers them.
    """
    n = limits.n_joints
    v, a = stoppable_state(velocity, acceleration, limits, period_s)
    otg = Ruckig(n, period_s)
    inp = InputParameter(n)
    inp.control_interface = ControlInterface.Velocity
    inp.duration_discretization = DurationDiscretization.Discrete
    inp.current_position = np.asarray(position, dtype=float).tolist()
    inp.current_velocity = v.tolist()
    inp.current_acceleration = a.tolist()
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_acceleration = limits.a_max.tolist()
    inp.max_jerk = limits.j_max.tolist()
    trajectory = Trajectory(n)
    result = otg.calculate(inp, trajectory)
    if result != Result.Working:
        raise ValueError(f"ruckig could not plan the stop: {result}")
    steps = max(1, int(round(trajectory.duration / period_s)))
    times = np.minimum(np.arange(1, steps + 1) * period_s, trajectory.duration)
    return np.array([trajectory.at_time(t)[0] for t in times], dtype=float)
