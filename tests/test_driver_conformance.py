"""Driver <-> simulated arm through real sockets on 127.0.0.1 (free ports)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from drivers.base import StopReason, StreamProgress
from drivers.errors import (
    CommandFailedError,
    CommandTimeoutError,
    ConnectionLostError,
    EmergencyStopError,
    LimitViolationError,
    MotionFailedError,
    NotReadyError,
    ProducerLateError,
    ProtectiveStopError,
    RobotFaultError,
    StateTimeoutError,
    StatusSilentError,
)
from drivers.guard import ACCELERATION_MARGIN, SetpointGuard
from drivers.jaka import JakaConfig, JakaDriver
from drivers.limits import ArmLimits
from drivers.sim import SimFaults, SimulatedArm, SimVariant
from support_wait import until

PERIOD = 0.008
#: wire resolution: 1e-6 deg
WIRE_TOL_RAD = math.radians(1e-6)
#: JAKA Zu7 per docs/jaka-tcp-protocol.md, "Arm data" (acceleration 720 deg/s^2, jerk 10x of it per second)
LIMITS = ArmLimits(
    q_min=np.radians([-360, -85, -175, -85, -360, -360]),
    q_max=np.radians([360, 265, 175, 265, 360, 360]),
    v_max=np.full(6, 3.14),
    a_max=np.full(6, math.radians(720)),
    j_max=np.full(6, math.radians(7200)),
)
HOME = np.radians([0.0, 90.0, 0.0, 90.0, 0.0, 0.0])


def motion(n: int, start: np.ndarray = HOME, amplitude: float = 0.15, period_s: float = 1.6) -> np.ndarray:
    """A smooth motion from rest at ``start``: q = start + A (1 - cos(2 pi t / T)) per joint, rad."""
    t = np.arange(1, n + 1) * PERIOD
    scale = np.linspace(1.0, 0.5, 6)
    return start + amplitude * (1.0 - np.cos(2 * np.pi * t / period_s))[:, None] * scale


def make_driver(arm: SimulatedArm, **config: object) -> JakaDriver:
    return JakaDriver(
        LIMITS, JakaConfig(command_port=arm.command_port, status_port=arm.status_port, **config)  # type: ignore[arg-type]
    )


@pytest.fixture
def arm() -> Iterator[SimulatedArm]:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, power_on_delay_s=0.05) as sim:
        yield sim


@pytest.fixture
def ready(arm: SimulatedArm) -> Iterator[tuple[SimulatedArm, JakaDriver]]:
    driver = make_driver(arm)
    with driver:
        driver.prepare()
        yield arm, driver


# -- start-up -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("variant", "terminator"),
    [
        (SimVariant(), b""),
        (SimVariant(state_format="int"), b"\n"),
        (SimVariant(state_format="bool", reply_write="bytewise"), b""),
        (SimVariant(reply_write="coalesced"), b"\n"),
    ],
    ids=["strings", "ints-newline", "bools-bytewise", "coalesced-newline"],
)
def test_startup_sequence_confirms_each_step(variant: SimVariant, terminator: bytes) -> None:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, power_on_delay_s=0.1, variant=variant) as arm:
        with make_driver(arm, request_terminator=terminator) as driver:
            assert not driver.state.powered
            np.testing.assert_allclose(driver.state.joints_rad, HOME, atol=1e-9)
            driver.prepare()
            names = [r["cmdName"] for r in arm.requests()]
            assert driver.state.in_servo
    # order: leave servo, filter, power (polled), enable (polled), enter servo (confirmed)
    firsts = [names.index(n) for n in ("servo_move", "set_servo_move_filter", "power_on", "enable_robot")]
    assert firsts == sorted(firsts)
    enter = max(i for i, r in enumerate(arm.requests()) if r == {"cmdName": "servo_move", "relFlag": 1})
    assert names[enter + 1] == "is_in_servomove"
    assert {"cmdName": "set_servo_move_filter", "filter_type": 0} in arm.requests()


def test_prepare_fails_with_robot_message_when_power_on_refused() -> None:
    with SimulatedArm(LIMITS, faults=SimFaults(refuse_power_on=True)) as arm, make_driver(arm) as driver:
        with pytest.raises(CommandFailedError) as info:
            driver.prepare()
    assert info.value.error_msg == "power on refused (simulated fault)"
    assert info.value.error_code == "1"


def test_prepare_times_out_when_power_never_confirmed() -> None:
    with SimulatedArm(LIMITS, power_on_delay_s=30.0) as arm, make_driver(arm, power_timeout_s=0.3) as driver:
        with pytest.raises(StateTimeoutError, match="power on"):
            driver.prepare()


def test_request_times_out_when_replies_are_delayed() -> None:
    with SimulatedArm(LIMITS, faults=SimFaults(reply_delay_s=0.6)) as arm:
        with make_driver(arm, command_timeout_s=0.2) as driver:
            with pytest.raises(CommandTimeoutError, match="servo_move"):
                driver.prepare()


def test_stream_refused_before_prepare(arm: SimulatedArm) -> None:
    with make_driver(arm) as driver:
        with pytest.raises(NotReadyError):
            driver.stream(motion(10, driver.state.joints_rad))
    assert arm.accepted_setpoints == 0


# -- streaming ----------------------------------------------------------------------------------


def test_recorded_setpoints_equal_input_and_wire_is_degrees(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    setpoints = motion(200)
    progress: list[StreamProgress] = []
    result = driver.stream(setpoints, on_progress=progress.append)
    assert result.reason is StopReason.COMPLETED and result.ok
    assert result.error is None and result.last_accepted_index == 199 and result.sent == 200
    assert result.stats.sent == 200 and result.decel_sent == 0
    np.testing.assert_allclose(arm.recorded_joints_rad(), setpoints, rtol=0, atol=WIRE_TOL_RAD)
    wire = [r for r in arm.requests() if r["cmdName"] == "servo_j"]
    assert all(r["relFlag"] == 0 and r["stepNum"] == 1 for r in wire)
    np.testing.assert_allclose([r["jointPosition"] for r in wire], np.degrees(setpoints), rtol=0, atol=1e-6)
    assert progress[-1].sent_index == 199 and progress[-1].accepted_index == 199
    # the simulated arm executed the targets; the status stream reports it back in rad
    until(lambda: np.abs(driver.state.joints_rad - setpoints[-1]).max() <= 1e-6, 2.0,
          lambda: f"the status reporting the last target: {driver.state.joints_rad} vs {setpoints[-1]}", poll_s=0.01)


@pytest.mark.parametrize("reply_write", ["coalesced", "bytewise"])
def test_stream_survives_split_and_coalesced_replies(reply_write: str) -> None:
    variant = SimVariant(reply_write=reply_write)  # type: ignore[arg-type]
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, variant=variant) as arm, make_driver(arm) as driver:
        driver.prepare()
        result = driver.stream(motion(60))
    assert result.reason is StopReason.COMPLETED and result.last_accepted_index == 59


def test_iterator_producer_and_step_num(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    driver.config = JakaConfig(**{**driver.config.__dict__, "step_num": 2})
    setpoints = motion(50)
    result = driver.stream((row for row in setpoints), period_s=2 * PERIOD)
    assert result.reason is StopReason.COMPLETED and result.last_accepted_index == 49
    assert {r["stepNum"] for r in arm.requests() if r["cmdName"] == "servo_j"} == {2}


def test_small_reply_delay_still_completes() -> None:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, faults=SimFaults(reply_delay_s=0.05)) as arm:
        with make_driver(arm) as driver:
            driver.prepare()
            result = driver.stream(motion(40))
    assert result.reason is StopReason.COMPLETED and result.last_accepted_index == 39


# -- fault switches -----------------------------------------------------------------------------


def test_connection_dropped_after_n_setpoints() -> None:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, faults=SimFaults(drop_after_setpoints=30)) as arm:
        with make_driver(arm) as driver:
            driver.prepare()
            result = driver.stream(motion(200))
            assert result.reason is StopReason.CONNECTION_LOST
            assert isinstance(result.error, ConnectionLostError)
            assert result.last_accepted_index == 29
            assert arm.accepted_setpoints == 30
            with pytest.raises(ConnectionLostError):
                result.raise_for_reason()
        # the arm is back: a new connection prepares and streams again from where it stopped
        with make_driver(arm) as driver:
            driver.prepare()
            again = driver.stream(motion(20, start=driver.state.joints_rad, amplitude=0.01))
        assert again.ok and arm.accepted_setpoints == 50


@pytest.mark.parametrize(
    ("faults", "reason", "error_type"),
    [
        (SimFaults(protective_stop_at_setpoint=25), StopReason.PROTECTIVE_STOP, ProtectiveStopError),
        (SimFaults(emergency_stop_at_setpoint=25), StopReason.EMERGENCY_STOP, EmergencyStopError),
        (SimFaults(error_at_setpoint=25), StopReason.ROBOT_ERROR, RobotFaultError),
    ],
    ids=["protective", "emergency", "controller-error"],
)
def test_robot_stops_mid_stream(faults: SimFaults, reason: StopReason, error_type: type) -> None:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, faults=faults) as arm, make_driver(arm) as driver:
        driver.prepare()
        result = driver.stream(motion(200))
        assert result.reason is reason
        assert isinstance(result.error, error_type)
        assert result.last_accepted_index == 24
        assert arm.accepted_setpoints == 25
        assert not driver.state.in_servo  # left servo mode (or tried to) after the fault
    if isinstance(result.error, RobotFaultError):
        assert result.error.errmsg == "simulated controller error"


@pytest.mark.parametrize("faults", [SimFaults(status_stall_at_setpoint=20), SimFaults(status_stall_at_s=0.0)])
def test_status_stream_goes_silent(faults: SimFaults) -> None:
    with SimulatedArm(LIMITS, initial_joints_rad=HOME) as arm, make_driver(arm, status_timeout_s=0.15) as driver:
        driver.prepare()
        arm.faults.status_stall_at_setpoint = faults.status_stall_at_setpoint
        arm.faults.status_stall_at_s = faults.status_stall_at_s
        result = driver.stream(motion(300))
        assert result.reason is StopReason.STATUS_SILENT
        assert isinstance(result.error, StatusSilentError) and result.error.silent_s > 0.15
        assert result.sent < 300
        assert result.last_accepted_index == result.sent - 1


def test_robot_that_stops_answering_is_a_lost_connection(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    arm.faults.reply_delay_s = 1.0
    result = driver.stream(motion(200))
    assert result.reason is StopReason.CONNECTION_LOST
    assert isinstance(result.error, CommandTimeoutError) and result.error.cmd_name == "servo_j"
    assert result.sent < 200
    arm.faults.reply_delay_s = 0.0  # let the teardown leave servo mode quickly


@pytest.mark.parametrize("omit_cmd_name", [False, True])
def test_overspeed_refused_by_robot_is_a_robot_error(omit_cmd_name: bool) -> None:
    slow = ArmLimits(
        LIMITS.q_min, LIMITS.q_max, np.full(6, 1.0), LIMITS.a_max, LIMITS.j_max
    )
    variant = SimVariant(omit_cmd_name_in_errors=omit_cmd_name)
    with SimulatedArm(slow, initial_joints_rad=HOME, variant=variant) as arm, make_driver(arm) as driver:
        driver.prepare()
        setpoints = motion(150, amplitude=0.4, period_s=1.2)  # peaks at ~2.1 rad/s on joint 1
        result = driver.stream(setpoints)
        assert result.reason is StopReason.ROBOT_ERROR
        assert isinstance(result.error, MotionFailedError)
        assert "speed limit" in result.error.error_msg
        recorded = arm.recorded_joints_rad()
        np.testing.assert_allclose(recorded, setpoints[: len(recorded)], atol=WIRE_TOL_RAD)
        assert result.last_accepted_index == len(recorded) - 1


def test_overspeed_silently_dropped_variant_is_not_recorded() -> None:
    slow = ArmLimits(
        LIMITS.q_min, LIMITS.q_max, np.full(6, 1.0), LIMITS.a_max, LIMITS.j_max
    )
    with SimulatedArm(slow, initial_joints_rad=HOME, variant=SimVariant(overspeed="drop")) as arm:
        with make_driver(arm) as driver:
            driver.prepare()
            result = driver.stream(motion(150, amplitude=0.4, period_s=1.2))
    assert result.reason is StopReason.COMPLETED  # the driver cannot tell: documented limitation
    assert arm.ignored_setpoints > 0 and arm.accepted_setpoints == 150 - arm.ignored_setpoints


# -- pre-send check -----------------------------------------------------------------------------


def approach_limit(joint: int, side: str, bad: int, step: float = 0.001) -> tuple[np.ndarray, np.ndarray]:
    """(start, setpoints): joint moves towards its limit at ``step`` rad per cycle, crossing it at ``bad``."""
    start = HOME.copy()
    sign = 1.0 if side == "max" else -1.0
    limit = LIMITS.q_max[joint] if side == "max" else LIMITS.q_min[joint]
    start[joint] = limit - sign * (bad + 0.5) * step
    setpoints = np.repeat(start[None], 2 * bad, axis=0)
    setpoints[:, joint] += sign * step * np.arange(1, 2 * bad + 1)
    return start, setpoints


@pytest.mark.parametrize(
    ("kind", "joint"),
    [("position_max", 2), ("position_min", 1), ("velocity", 4), ("acceleration", 3), ("not_finite", 0)],
)
def test_limit_violation_is_never_sent(kind: str, joint: int) -> None:
    bad = 70
    if kind.startswith("position"):
        start, setpoints = approach_limit(joint, kind.removeprefix("position_"), bad)
    else:
        start, setpoints = HOME, motion(120)
        if kind == "velocity":
            setpoints[bad:, joint] += 0.1  # 12.5 rad/s for one step
        elif kind == "acceleration":  # the speed jumps by 0.5 rad/s in one period: 62.5 rad/s^2
            setpoints[bad:, joint] += 0.5 * PERIOD * np.arange(1, len(setpoints) - bad + 1)
            assert np.abs(np.diff(setpoints, axis=0)).max() / PERIOD < LIMITS.v_max.min()
        else:
            setpoints[bad, joint] = np.nan
    with SimulatedArm(LIMITS, initial_joints_rad=start) as arm, make_driver(arm) as driver:
        driver.prepare()
        result = driver.stream(setpoints)
        recorded = arm.recorded_joints_rad()
    assert result.reason is StopReason.LIMIT_VIOLATION
    assert isinstance(result.error, LimitViolationError)
    assert result.violation is not None
    assert (result.violation.index, result.violation.joint, result.violation.kind) == (bad, joint, kind)
    assert result.sent == bad and result.last_accepted_index == bad - 1
    np.testing.assert_allclose(recorded, setpoints[:bad], atol=WIRE_TOL_RAD)
    assert np.all(recorded >= LIMITS.q_min) and np.all(recorded <= LIMITS.q_max)


def test_first_setpoint_must_be_near_the_actual_position(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    result = driver.stream(motion(20, start=HOME + 0.1))
    assert result.reason is StopReason.LIMIT_VIOLATION
    assert result.violation is not None and result.violation.index == 0 and result.violation.kind == "velocity"
    assert result.sent == 0 and result.last_accepted_index == -1
    assert arm.accepted_setpoints == 0


def test_guard_checks_the_first_step_from_every_reference() -> None:
    guard = SetpointGuard(LIMITS, PERIOD)
    max_step = float(LIMITS.v_max[0]) * PERIOD  # rad
    actual, commanded = HOME, HOME + np.array([0.0, 0.0, 3 * max_step, 0.0, 0.0, 0.0])
    stack, names = np.array([actual, commanded]), ("actual position", "commanded position")
    assert guard.check(0, (actual + commanded) / 2, stack, names) is not None  # 1.5 steps from each
    violation = guard.check(0, actual + 0.5 * max_step, stack, names)
    assert violation is not None
    assert (violation.index, violation.joint, violation.kind) == (0, 2, "velocity")
    assert violation.reference == "commanded position" and "commanded position" in str(violation)
    assert guard.check(0, commanded, np.array([commanded, commanded]), names) is None
    assert guard.check(3, actual, actual) is None  # a single reference, shape (n,)
    with pytest.raises(ValueError, match="names"):
        guard.check(0, actual, stack, names[:1])


def test_guard_refuses_an_acceleration_beyond_its_margin() -> None:
    """Two steps within the speed cap whose difference is an acceleration over the limit x the
    documented margin are refused (value and limit in rad/s^2); within the margin they pass; the
    start of a stream (no setpoint before the previous) is not checked for acceleration."""
    guard = SetpointGuard(LIMITS, PERIOD)
    a_lim = float(LIMITS.a_max[1])
    v0 = 1.0  # rad/s, well inside the 3.14 rad/s cap
    before = HOME
    previous = HOME + np.array([0.0, v0 * PERIOD, 0.0, 0.0, 0.0, 0.0])

    def after(accel: float) -> np.ndarray:
        return previous + np.array([0.0, (v0 + accel * PERIOD) * PERIOD, 0.0, 0.0, 0.0, 0.0])

    assert guard.check(2, after(0.99 * ACCELERATION_MARGIN * a_lim), previous, before=before) is None
    assert guard.check(2, after(-0.99 * ACCELERATION_MARGIN * a_lim), previous, before=before) is None
    violation = guard.check(2, after(-1.01 * ACCELERATION_MARGIN * a_lim), previous, before=before)
    assert violation is not None
    assert (violation.index, violation.joint, violation.kind) == (2, 1, "acceleration")
    assert violation.value == pytest.approx(1.01 * ACCELERATION_MARGIN * a_lim, rel=1e-6)
    assert violation.limit == pytest.approx(ACCELERATION_MARGIN * a_lim)
    assert "rad/s^2" in str(violation)
    assert guard.check(1, after(-1.01 * ACCELERATION_MARGIN * a_lim), previous) is None  # no `before`


def test_first_setpoint_must_be_near_the_commanded_position_too() -> None:
    """The status reports the actual position 250 cycles (2 s) late: right after a stream the
    arm looks still at its start. A stream from there is refused before sending anything; once
    the status has caught up (at rest), a stream from the commanded end runs."""
    with SimulatedArm(LIMITS, initial_joints_rad=HOME, faults=SimFaults(status_lag_cycles=250)) as arm:
        with make_driver(arm) as driver:
            driver.prepare()
            first = motion(100)  # 0.8 s, ends 0.3 rad (joint 0) from HOME
            assert driver.stream(first).ok
            n_accepted = arm.accepted_setpoints
            np.testing.assert_allclose(driver.state.joints_rad, HOME, atol=1e-9)  # the lagging actual
            refused = driver.stream(np.repeat(HOME[None], 20, axis=0))
            assert refused.reason is StopReason.LIMIT_VIOLATION, refused.error
            assert refused.violation is not None and refused.violation.index == 0
            assert refused.violation.kind == "velocity" and refused.violation.reference == "commanded position"
            assert refused.sent == 0 and refused.last_accepted_index == -1
            assert arm.accepted_setpoints == n_accepted and len(arm.recorded_joints_rad()) == n_accepted
            until(lambda: np.abs(driver.state.joints_rad - first[-1]).max() <= 1e-6, 5.0, "the status catching up")
            driver.prepare()  # the refusal left servo mode
            second = motion(50, start=first[-1])
            result = driver.stream(second)
            assert result.ok, result.error
            np.testing.assert_allclose(arm.recorded_joints_rad()[n_accepted:], second, atol=WIRE_TOL_RAD)


def test_stream_needs_a_fresh_status_packet(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    arm.faults.status_stall_at_s = 0.0  # status silent from now on
    result = driver.stream(motion(20))
    assert result.reason is StopReason.STATUS_SILENT and isinstance(result.error, StatusSilentError)
    assert result.sent == 0 and result.last_accepted_index == -1
    assert arm.accepted_setpoints == 0


def test_malformed_setpoint_array_raises_before_sending(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    with pytest.raises(ValueError, match="shape"):
        driver.stream(np.zeros((10, 5)))
    assert arm.accepted_setpoints == 0


# -- controlled stops ---------------------------------------------------------------------------


def assert_decelerated_to_rest(recorded: np.ndarray) -> None:
    """Velocities reach ~0 and finite-difference acceleration/jerk stay within the limits."""
    v = np.diff(recorded, axis=0) / PERIOD
    a = np.diff(v, axis=0) / PERIOD
    j = np.diff(a, axis=0) / PERIOD
    # the last step of a jerk-limited stop averages j T^2 / 6 (~1.3e-3 rad/s): at rest on the grid
    assert np.abs(v[-1]).max() <= LIMITS.j_max.max() * PERIOD**2 / 5
    assert np.all(np.abs(a) <= LIMITS.a_max * 1.05 + 0.05)
    assert np.all(np.abs(j) <= LIMITS.j_max * 1.05 + 5.0), np.abs(j).max()


def test_cancel_decelerates_to_rest_within_limits(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    cancel = threading.Event()
    setpoints = motion(400)

    def on_progress(p: StreamProgress) -> None:
        if p.sent_index >= 60:  # mid-motion, moving fast
            cancel.set()

    result = driver.stream(setpoints, on_progress=on_progress, cancel=cancel)
    assert result.reason is StopReason.CANCELLED and result.error is None
    assert 60 <= result.sent < 400 and result.decel_sent > 5
    recorded = arm.recorded_joints_rad()
    assert len(recorded) == result.sent + result.decel_sent
    np.testing.assert_allclose(recorded[: result.sent], setpoints[: result.sent], atol=WIRE_TOL_RAD)
    assert np.abs(np.diff(recorded[result.sent - 2 : result.sent], axis=0)).max() / PERIOD > 0.2
    assert_decelerated_to_rest(np.vstack([HOME, recorded]))
    assert driver.state.in_servo  # a cancel keeps servo mode: the next stream can start


def test_stop_from_another_thread_decelerates(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    started = threading.Event()
    stopper = threading.Thread(target=lambda: (started.wait(5), driver.stop()))
    stopper.start()
    try:
        result = driver.stream(motion(400), on_progress=lambda p: started.set() if p.sent_index >= 40 else None)
    finally:
        stopper.join()
    assert result.reason is StopReason.CANCELLED and result.decel_sent > 0
    assert_decelerated_to_rest(np.vstack([HOME, arm.recorded_joints_rad()]))
    assert not driver.state.in_servo


def test_late_producer_decelerates(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    setpoints = motion(200)

    def producer() -> Iterator[np.ndarray]:
        for i, row in enumerate(setpoints):
            if i == 50:
                time.sleep(0.05)  # the stimulus, not a wait: a producer 50 ms late with setpoint 50
            yield row

    result = driver.stream(producer())
    assert result.reason is StopReason.PRODUCER_LATE
    assert isinstance(result.error, ProducerLateError) and result.error.index == 50
    assert result.sent == 50 and result.decel_sent > 0
    recorded = arm.recorded_joints_rad()
    np.testing.assert_allclose(recorded[:50], setpoints[:50], atol=WIRE_TOL_RAD)
    assert_decelerated_to_rest(np.vstack([HOME, recorded]))


def test_failing_producer_decelerates_then_raises(ready: tuple[SimulatedArm, JakaDriver]) -> None:
    arm, driver = ready
    setpoints = motion(200)

    def producer() -> Iterator[np.ndarray]:
        yield from setpoints[:40]
        raise RuntimeError("planner crashed")

    with pytest.raises(RuntimeError, match="planner crashed"):
        driver.stream(producer())
    assert arm.accepted_setpoints > 40
    assert_decelerated_to_rest(np.vstack([HOME, arm.recorded_joints_rad()]))
