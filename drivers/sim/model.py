"""State and command semantics of the simulated JAKA arm (no sockets here).

Commanded targets are executed one controller cycle at a time by :meth:`ArmModel.tick`
(``servo_j`` over ``stepNum`` cycles, ``joint_move`` along a straight joint-space line), which
moves ``joint_actual_position``. Thread-safe: every public method takes the model's lock.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.limits import ArmLimits
from drivers.sim.options import SimFaults, SimVariant

log = logging.getLogger(__name__)

#: Message real controllers give for servo_j outside servo mode (sic).
NOT_IN_SERVO_MSG = "servoj command can only be excuted in servo move mode"
VERSION = "tracecell-sim 1.0"
#: Servo commands buffered at most (older substeps are dropped beyond it).
_MAX_BUFFER = 1000
#: Largest ``SimFaults.status_lag_cycles`` honoured, cycles.
_MAX_STATUS_LAG = 250
_NO_ERROR = "0x0"


@dataclass(frozen=True)
class RecordedSetpoint:
    """A servo_j target the simulated arm accepted.

    :param time_s: ``time.monotonic()`` when it was accepted, s.
    :param joints_rad: the absolute target, rad.
    """

    time_s: float
    joints_rad: np.ndarray


class Refusal(Exception):
    """A command the controller refuses: becomes an error reply."""

    def __init__(self, code: str, msg: str) -> None:
        super().__init__(msg)
        self.code = code
        self.msg = msg


@dataclass(frozen=True)
class Outcome:
    """Result of one request: reply data, or a refusal.

    ``close_after``: close the command connection after the reply (``quit`` or a drop fault);
    ``drop_status``: close the status connections too (drop fault).
    """

    data: dict[str, Any] | None
    refusal: Refusal | None
    close_after: bool = False
    drop_status: bool = False


PoseFn = Callable[[np.ndarray], np.ndarray]


class ArmModel:
    """The simulated controller.

    :param limits: joint limits (position check; ``v_max`` is the servo speed limit, as the controller's 180 deg/s cap).
    :param cycle_s: controller cycle, s.
    :param initial_joints_rad: start position, rad (default: middle of the position range, clipped to 0).
    :param variant: protocol variant switches (read live).
    :param faults: fault switches (read live).
    :param power_on_delay_s: time from ``power_on`` until powered, s.
    :param record: keep every accepted setpoint and request (for tests; off for long runs).
    :param tcp_pose: joints (rad) -> [x, y, z mm, rx, ry, rz deg]; without it poses are zeros.
    """

    def __init__(
        self,
        limits: ArmLimits,
        cycle_s: float,
        initial_joints_rad: np.ndarray | None,
        variant: SimVariant,
        faults: SimFaults,
        power_on_delay_s: float,
        record: bool,
        tcp_pose: PoseFn | None,
    ) -> None:
        self.limits = limits
        self.cycle_s = cycle_s
        self.variant = variant
        self.faults = faults
        self._power_on_delay_s = power_on_delay_s
        self._record = record
        self._tcp_pose = tcp_pose
        self._lock = threading.Lock()
        start = np.zeros(limits.n_joints) if initial_joints_rad is None else np.asarray(initial_joints_rad, float)
        self._actual = np.clip(start, limits.q_min, limits.q_max)
        self._target = self._actual.copy()  # last commanded position
        self._past: deque[np.ndarray] = deque([self._actual], maxlen=_MAX_STATUS_LAG + 1)  # one per tick
        self._buffer: deque[np.ndarray] = deque(maxlen=_MAX_BUFFER)
        self._powered_at: float | None = None
        self._enabled = False
        self._servo = False
        self._protective = False
        self._estop = False
        self._errcode = _NO_ERROR
        self._errmsg = ""
        self._rapid_rate = 1.0
        self._filter_type = 0
        self._accepted = 0
        self._dropped_overspeed = 0
        self.status_stalled = False
        self.recorded: list[RecordedSetpoint] = []
        self.requests: list[dict[str, Any]] = []
        self._handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
            "power_on": self._power_on,
            "power_off": self._power_off,
            "enable_robot": self._enable,
            "disable_robot": self._disable,
            "get_robot_state": self._get_robot_state,
            "get_joint_pos": lambda _r: {"joint_pos": _deg(self._reported_actual())},
            "get_tcp_pos": lambda _r: {"tcp_pos": self._pose(self._reported_actual())},
            "get_data": lambda _r: self._status_fields(),
            "get_version": lambda _r: {"version": VERSION},
            "servo_move": self._servo_move,
            "is_in_servomove": lambda _r: {"in_servomove": self._servo},
            "servo_j": self._servo_j,
            "joint_move": self._joint_move,
            "set_servo_move_filter": self._set_filter,
            "stop_program": self._stop_program,
            "clear_error": self._clear_error,
            "protective_stop_status": lambda _r: {"protective_stop": int(self._protective)},
            "rapid_rate": self._set_rapid_rate,
            "quit": lambda _r: {},
        }

    # -- public -------------------------------------------------------------------------------

    @property
    def accepted_setpoints(self) -> int:
        """servo_j targets accepted so far."""
        return self._accepted

    @property
    def ignored_setpoints(self) -> int:
        """servo_j answered "0" but ignored for overspeed (variant ``overspeed="drop"``)."""
        return self._dropped_overspeed

    @property
    def servo_filter(self) -> int:
        """Last ``filter_type`` set."""
        return self._filter_type

    @property
    def joints_rad(self) -> np.ndarray:
        """Actual joint position, rad."""
        with self._lock:
            return self._actual.copy()

    def handle(self, request: dict[str, Any]) -> Outcome:
        """Execute one request."""
        name = request.get("cmdName")
        with self._lock:
            if self._record:
                self.requests.append(request)
            handler = self._handlers.get(name) if isinstance(name, str) else None
            if handler is None:
                return Outcome(None, Refusal("1", f"unsupported command: {name!r}"))
            accepted_before = self._accepted
            try:
                data = handler(request)
            except Refusal as refusal:
                return Outcome(None, refusal)
            drop = self._accepted != accepted_before and self._accepted == self.faults.drop_after_setpoints
            return Outcome(data, None, close_after=drop or name == "quit", drop_status=drop)

    def recorded_snapshot(self) -> list[RecordedSetpoint]:
        """Copy of the accepted setpoints so far."""
        with self._lock:
            return list(self.recorded)

    def requests_snapshot(self) -> list[dict[str, Any]]:
        """Copy of the requests received so far."""
        with self._lock:
            return list(self.requests)

    def tick(self) -> None:
        """Advance one controller cycle: execute the next buffered substep."""
        with self._lock:
            if self._buffer:
                self._actual = self._buffer.popleft()
            self._past.append(self._actual)

    def status_packet(self) -> dict[str, Any]:
        """The status fields (without ``len``), in the order real controllers send them."""
        with self._lock:
            return self._status_fields()

    # -- state ---------------------------------------------------------------------------------

    @property
    def _powered(self) -> bool:
        return self._powered_at is not None and time.monotonic() >= self._powered_at

    def _require_motion_allowed(self) -> None:
        if self._estop:
            raise Refusal("2", "emergency stop active")
        if self._protective:
            raise Refusal("2", "protective stop active: clear_error to recover")
        if self._errcode != _NO_ERROR:
            raise Refusal("2", f"controller error {self._errcode}: {self._errmsg}")
        if not self._powered:
            raise Refusal("2", "robot is not powered on")
        if not self._enabled:
            raise Refusal("2", "robot is not enabled")

    def _reported_actual(self) -> np.ndarray:
        """The actual position as reported, rad: ``faults.status_lag_cycles`` ticks old."""
        lag = min(self.faults.status_lag_cycles, len(self._past) - 1)
        return self._past[-1 - lag] if lag > 0 else self._actual

    def _halt(self) -> None:
        self._buffer.clear()
        self._target = self._actual.copy()

    def _pose(self, joints_rad: np.ndarray) -> list[float]:
        if self._tcp_pose is None:
            return [0.0] * 6
        return [float(v) for v in self._tcp_pose(joints_rad.copy())]

    def _flag(self, value: bool, word_on: str, word_off: str) -> object:
        form = self.variant.state_format
        if form == "int":
            return int(value)
        if form == "bool":
            return value
        return word_on if value else word_off

    def _status_fields(self) -> dict[str, Any]:
        powered = self._powered
        task_state = 4 if powered and self._enabled else (2 if powered else 1)
        actual = self._reported_actual()
        return {
            "errcode": self._errcode,
            "errmsg": self._errmsg,
            "joint_actual_position": _deg(actual),
            "actual_position": self._pose(actual),
            "joint_position": _deg(self._target),
            "position": self._pose(self._target),
            "task_state": task_state,
            "powered_on": int(powered),
            "enabled": self._enabled,
            "paused": False,
            "inpos": not self._buffer,
            "emergency_stop": int(self._estop),
            "protective_stop": int(self._protective),
            "on_soft_limit": 0,
            "interp_state": 3 if self._buffer else 0,
            "rapidrate": self._rapid_rate,
        }

    # -- commands ------------------------------------------------------------------------------

    def _power_on(self, _request: dict[str, Any]) -> dict[str, Any]:
        if self.faults.refuse_power_on:
            raise Refusal("1", "power on refused (simulated fault)")
        if self._estop:
            raise Refusal("1", "emergency stop active")
        if self._powered_at is None:
            self._powered_at = time.monotonic() + self._power_on_delay_s
        return {}

    def _power_off(self, _request: dict[str, Any]) -> dict[str, Any]:
        self._powered_at = None
        self._enabled = self._servo = False
        self._halt()
        return {}

    def _enable(self, _request: dict[str, Any]) -> dict[str, Any]:
        if not self._powered:
            raise Refusal("1", "robot is not powered on")
        self._enabled = True
        return {}

    def _disable(self, _request: dict[str, Any]) -> dict[str, Any]:
        self._enabled = self._servo = False
        self._halt()
        return {}

    def _get_robot_state(self, _request: dict[str, Any]) -> dict[str, Any]:
        return {
            "power": self._flag(self._powered, "powered_on", "powered_off"),
            "enable": self._flag(self._enabled, "robot_enabled", "robot_disabled"),
        }

    def _servo_move(self, request: dict[str, Any]) -> dict[str, Any]:
        enter = _int_arg(request, "relFlag")
        if enter == 1:
            self._require_motion_allowed()
            self._servo = True
            self._halt()
        elif enter == 0:
            self._servo = False
        else:
            raise Refusal("1", "relFlag must be 0 (leave) or 1 (enter)")
        return {}

    def _servo_j(self, request: dict[str, Any]) -> dict[str, Any]:
        self._require_motion_allowed()
        if not self._servo:
            raise Refusal("-1", NOT_IN_SERVO_MSG)
        joints = _joints_arg(request, "jointPosition", self.limits.n_joints)
        relative = _int_arg(request, "relFlag")
        steps = _int_arg(request, "stepNum", default=1)
        if relative not in (0, 1) or steps < 1:
            raise Refusal("1", "relFlag must be 0 or 1 and stepNum >= 1")
        target = joints + self._target if relative else joints
        self._check_position(target)
        speed = np.abs(target - self._target) / (steps * self.cycle_s)
        # the wire carries 1e-6 deg: allow that much rounding per step
        tolerance = math.radians(2e-6) / (steps * self.cycle_s)
        if np.any(speed > self.limits.v_max + tolerance):
            joint = int(np.argmax(speed - self.limits.v_max))
            message = f"joint {joint + 1} target exceeds the speed limit ({math.degrees(speed[joint]):.1f} deg/s)"
            if self.variant.overspeed == "error":
                raise Refusal("2", message)
            self._dropped_overspeed += 1
            log.warning("servo_j ignored: %s", message)
            return {}
        start = self._target
        for i in range(1, steps + 1):
            self._buffer.append(start + (target - start) * (i / steps))
        self._target = target
        self._accepted += 1
        if self._record:
            self.recorded.append(RecordedSetpoint(time.monotonic(), target.copy()))
        self._apply_setpoint_faults()
        if self._accepted % 1000 == 0:
            log.info("%d servo_j accepted", self._accepted)
        return {}

    def _apply_setpoint_faults(self) -> None:
        n, f = self._accepted, self.faults
        if n == f.protective_stop_at_setpoint:
            log.warning("simulated protective stop at setpoint %d", n)
            self._protective = True
            self._halt()
        if n == f.emergency_stop_at_setpoint:
            log.warning("simulated emergency stop at setpoint %d", n)
            self._estop = True
            self._powered_at = None
            self._enabled = self._servo = False
            self._halt()
        if n == f.error_at_setpoint:
            log.warning("simulated controller error at setpoint %d", n)
            self._errcode, self._errmsg = "0x1004000a", "simulated controller error"
            self._halt()
        if n == f.status_stall_at_setpoint:
            log.warning("status stream stalls at setpoint %d", n)
            self.status_stalled = True
        if n == f.drop_after_setpoints:
            log.warning("dropping the connection after setpoint %d", n)

    def _joint_move(self, request: dict[str, Any]) -> dict[str, Any]:
        self._require_motion_allowed()
        if self._servo:
            raise Refusal("2", "joint_move not allowed in servo mode")
        joints = _joints_arg(request, "jointPosition", self.limits.n_joints)
        relative = _int_arg(request, "relFlag")
        speed_deg = request.get("speed")
        if not isinstance(speed_deg, int | float) or speed_deg <= 0:
            raise Refusal("1", "speed must be a positive number (deg/s)")
        target = joints + self._target if relative else joints
        self._check_position(target)
        speed = min(math.radians(speed_deg) * self._rapid_rate, float(self.limits.v_max.min()))
        steps = max(1, math.ceil(float(np.abs(target - self._target).max()) / (speed * self.cycle_s)))
        start = self._target
        for i in range(1, steps + 1):
            self._buffer.append(start + (target - start) * (i / steps))
        self._target = target
        return {}

    def _set_filter(self, request: dict[str, Any]) -> dict[str, Any]:
        if self._servo:
            raise Refusal("1", "set_servo_move_filter only allowed outside servo mode")
        kind = _int_arg(request, "filter_type")
        if kind not in (0, 1, 2, 3, 4):
            raise Refusal("1", f"unknown filter_type {kind}")
        self._filter_type = kind
        return {}

    def _stop_program(self, _request: dict[str, Any]) -> dict[str, Any]:
        self._halt()
        return {}

    def _clear_error(self, _request: dict[str, Any]) -> dict[str, Any]:
        self._protective = False
        self._errcode, self._errmsg = _NO_ERROR, ""
        return {}

    def _set_rapid_rate(self, request: dict[str, Any]) -> dict[str, Any]:
        rate = request.get("rate_value")
        if not isinstance(rate, int | float) or not 0 <= rate <= 1:
            raise Refusal("1", "rate_value must be within 0..1")
        self._rapid_rate = float(rate)
        return {}

    def _check_position(self, target: np.ndarray) -> None:
        outside = (target < self.limits.q_min) | (target > self.limits.q_max)
        if outside.any():
            joint = int(np.argmax(outside))
            raise Refusal("2", f"joint {joint + 1} target {math.degrees(target[joint]):.3f} deg beyond its limits")


def _deg(joints_rad: np.ndarray) -> list[float]:
    return [float(v) for v in np.degrees(joints_rad)]


def _int_arg(request: dict[str, Any], key: str, default: int | None = None) -> int:
    value = request.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise Refusal("1", f"{key} must be an integer")
    return value


def _joints_arg(request: dict[str, Any], key: str, n_joints: int) -> np.ndarray:
    value = request.get(key)
    if (
        not isinstance(value, list)
        or len(value) != n_joints
        or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    ):
        raise Refusal("1", f"{key} must be {n_joints} numbers (deg)")
    return np.radians(np.asarray(value, dtype=float))
