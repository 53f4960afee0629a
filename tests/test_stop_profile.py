"""The stop profile (drivers/stop_profile.py) from any state a valid stream can be in.

Streams are time-optimal ruckig moves from rest to random far targets, planned like the moves of a
plan (planning/trajectory/profiles.py, at the limits less 1e-6), so some joints cruise at their
speed limit; the stream is cut after every setpoint (acceleration, cruise, deceleration) and the
stop is planned as the streamer plans it, from the last three setpoints sent, and checked by the
guard the way the streamer calls it (drivers/guard.py; the junction with the sent setpoints
included), with the JAKA wire's rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory

from cell.robot import load_cell_robot
from drivers.guard import LimitViolation, SetpointGuard
from drivers.jaka.protocol import WIRE_QUANTUM_RAD, wire_rad
from drivers.limits import ArmLimits
from drivers.stop_profile import deceleration_setpoints, estimate_motion, stoppable_state
from planning.trajectory.profiles import plan_segment

PERIOD_S = 0.008
HEADROOM = 1.0 - 1e-6
"""Moves are planned at this share of the limits (as planning/trajectory/transitions.py does)."""
PRESETS = ("paper-arm", "jaka-zu3", "jaka-zu5", "jaka-zu7", "jaka-zu12")
"""paper-arm is the test cells' robot (the failing cancel ran on it); its wrist's 8 pi rad/s^2
reaches the servo cap within 16 periods."""
MOVES_PER_PRESET = 4


def far_moves(limits: ArmLimits, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(setpoints (N + 1, n) rad from the start at rest, velocity, acceleration at each) of
    time-optimal moves from rest to far random targets, sampled every period (the samples
    past the end at the end, at rest)."""
    rng = np.random.default_rng(seed)
    span = limits.q_max - limits.q_min
    moves = []
    for _ in range(MOVES_PER_PRESET):
        start = limits.q_min + span * rng.uniform(0.25, 0.75, limits.n_joints)
        end = limits.q_min + span * rng.uniform(0.02, 0.98, limits.n_joints)
        seg = plan_segment(start, end, limits.v_max * HEADROOM, limits.a_max * HEADROOM,
                           limits.j_max * HEADROOM, PERIOD_S, discrete=False)  # time-optimal: at v_max
        moves.append(seg.evaluate(np.arange(np.ceil(seg.duration_s / PERIOD_S) + 1) * PERIOD_S))
    return moves


def stream_then_stop(
    q: np.ndarray, cut: int, limits: ArmLimits
) -> tuple[list[np.ndarray], np.ndarray, LimitViolation | None]:
    """Send q[1..cut] (q[0]: the start, at rest) and then the stop as drivers/streamer.py does:
    wire-rounded, the stop from the last three positions (the start counts while fewer were
    sent), every setpoint guarded against the previous one and, from the third on, the one
    before. Returns (the start and everything sent up to the first violation, the stop profile,
    that violation or None)."""
    guard = SetpointGuard(limits, PERIOD_S, 2 * WIRE_QUANTUM_RAD)  # the JAKA driver's slack
    positions = [q[0]] + [wire_rad(row) for row in q[1:cut + 1]]
    stop = deceleration_setpoints(*estimate_motion(np.array(positions[-3:]), PERIOD_S), limits, PERIOD_S)
    held = [stop[-1]] * 2  # the arm holds the last setpoint: at rest, it passes the checks again
    for row in [*(wire_rad(s) for s in stop), *(wire_rad(s) for s in held)]:
        sent = len(positions) - 1
        violation = guard.check(sent, row, positions[-1], None, positions[-2] if sent >= 2 else None)
        if violation is not None:
            return positions, stop, violation
        positions.append(row)
    return positions, stop, None


@pytest.mark.parametrize("preset", PRESETS)
def test_a_cancel_after_any_setpoint_of_a_move_stops_within_the_guards_limits(preset: str) -> None:
    limits = load_cell_robot(preset)[1]
    moves = far_moves(limits, seed=sum(map(ord, preset)))
    # the sample holds the failing shape: joints at their speed limit, and joints within
    # a^2 / (2 j) of it while still accelerating towards it
    assert any(np.any(np.abs(v) >= limits.v_max * (1 - 1e-5)) for _, v, _ in moves)
    assert any(np.any((v * a > 0) & (np.abs(v) + a**2 / (2 * limits.j_max) > limits.v_max * (1 - 1e-3))
                      & (np.abs(a) > 0.3 * limits.a_max)) for _, v, a in moves)
    jerk_slack = 8 * WIRE_QUANTUM_RAD / PERIOD_S**3  # four setpoints rounded, weights 1, 3, 3, 1
    for q, _, _ in moves:
        for cut in range(1, len(q)):
            positions, stop, violation = stream_then_stop(q, cut, limits)
            assert violation is None, f"cut after setpoint {cut - 1} of {len(q) - 1}: {violation}"
            # at rest: the stop's last step is that of its final jerk ramp, at most j T^3 / 6
            last_step = np.abs(positions[-3] - positions[-4])
            assert np.all(last_step <= (limits.j_max * PERIOD_S**3 / 6 + 2 * WIRE_QUANTUM_RAD) * (1 + 1e-6)), cut
            # jerk within the limit too, across the junction (third differences of what was sent)
            jerk = np.abs(np.diff(np.array(positions[max(0, cut - 3):]), 3, axis=0)) / PERIOD_S**3
            assert np.all(jerk <= limits.j_max + jerk_slack), (cut, (jerk / limits.j_max).max())


def ruckig_stop_velocities(v: np.ndarray, a: np.ndarray, limits: ArmLimits) -> np.ndarray:
    """Velocities (rad/s, (samples, n)) of ruckig's velocity-interface stop from (v, a) at a
    0.1 ms grid: the stop as ruckig itself samples it, not as a formula."""
    n = limits.n_joints
    otg, inp, trajectory = Ruckig(n), InputParameter(n), Trajectory(n)
    inp.control_interface = ControlInterface.Velocity
    inp.current_velocity, inp.current_acceleration = v.tolist(), a.tolist()
    inp.target_velocity, inp.target_acceleration = [0.0] * n, [0.0] * n
    inp.max_acceleration, inp.max_jerk = limits.a_max.tolist(), limits.j_max.tolist()
    assert otg.calculate(inp, trajectory) == Result.Working
    times = np.arange(0.0, trajectory.duration + 1e-4, 1e-4)
    return np.array([trajectory.at_time(t)[1] for t in times])


def test_the_stoppable_state_is_one_from_which_ruckig_stops_within_the_speed_limit() -> None:
    limits = load_cell_robot("paper-arm")[1]
    rng = np.random.default_rng(7)
    tight = 0
    for _ in range(300):
        v = rng.uniform(-1.02, 1.02, 6) * limits.v_max
        a = rng.uniform(-1.02, 1.02, 6) * limits.a_max
        sv, sa = stoppable_state(v, a, limits, PERIOD_S)
        peak = np.abs(ruckig_stop_velocities(sv, sa, limits)).max(axis=0)
        assert np.all(peak <= limits.v_max * (1 + 1e-12)), (v, a)
        # a state ruckig already stops within the limit is kept (clipped only)
        inside = np.abs(ruckig_stop_velocities(np.clip(v, -limits.v_max, limits.v_max),
                                               np.clip(a, -limits.a_max, limits.a_max), limits)).max(axis=0)
        keep = inside <= limits.v_max
        np.testing.assert_array_equal(sv[keep], np.clip(v, -limits.v_max, limits.v_max)[keep])
        np.testing.assert_array_equal(sa[keep], np.clip(a, -limits.a_max, limits.a_max)[keep])
        # a corrected one is not corrected further than needed: its stop reaches the limit
        np.testing.assert_allclose(peak[~keep], limits.v_max[~keep], rtol=1e-5)
        tight += int((~keep).sum())
    assert tight > 20  # the sample exercises the correction


def test_setpoints_ramping_the_acceleration_down_to_the_speed_limit_give_back_their_state() -> None:
    """A time-optimal ramp to v_max ends with a constant jerk -j from states exactly on the
    stoppable boundary (v_max - v = a^2 / (2 j)); the three-point estimate of its setpoints is
    outside (it lags by j T), and the correction recovers the exact state (the cubic's
    derivatives at the last setpoint)."""
    # a ramp of the acceleration over 12.5 periods (the presets ramp within two, so a window of
    # two periods at -j ends at a = 0 there)
    limits = ArmLimits(np.full(6, -10.0), np.full(6, 10.0), np.full(6, 3.0), np.full(6, 12.0), np.full(6, 120.0))
    j = limits.j_max
    t = np.array([-2.0, -1.0, 0.0])[:, None] * PERIOD_S
    for fraction in (0.1, 0.5, 0.9, 1.0):  # a three periods earlier at most a_max
        a0 = fraction * (limits.a_max - 2 * j * PERIOD_S)
        v0 = limits.v_max - a0**2 / (2 * j)
        q = 0.5 + v0 * t + a0 * t**2 / 2 - j * t**3 / 6
        _, v, a = estimate_motion(q, PERIOD_S)
        assert np.all(v + a**2 / (2 * j) > limits.v_max)  # the estimate alone would overshoot
        sv, sa = stoppable_state(v, a, limits, PERIOD_S)
        np.testing.assert_allclose(sa, a0, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sv, v0, rtol=1e-12)
