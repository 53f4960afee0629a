"""The JAKA TCP driver: start-up sequence, streaming servo_j, stops."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.base import (
    DEFAULT_PERIOD_S,
    CancelToken,
    Driver,
    ProgressCallback,
    RobotState,
    SendStats,
    Setpoints,
    StopReason,
    StreamProgress,
    StreamResult,
)
from drivers.errors import (
    CommandTimeoutError,
    DriverError,
    EmergencyStopError,
    NotReadyError,
    ProtectiveStopError,
    RobotCommandError,
    RobotFaultError,
    StateTimeoutError,
    StatusSilentError,
)
from drivers.jaka import protocol
from drivers.jaka.command_channel import CommandChannel
from drivers.jaka.status import StatusChannel, state_from_status
from drivers.limits import ArmLimits
from drivers.realtime import helper_priority
from drivers.streamer import StreamSettings, Streamer, run_on_thread

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JakaConfig:
    """Connection and behaviour settings of :class:`JakaDriver` (times in s).

    :param host: controller address.
    :param command_port: request port (10001 on real controllers).
    :param status_port: status stream port (10000).
    :param step_num: ``stepNum`` of each servo_j (the robot spreads a target over stepNum x 8 ms).
    :param servo_filter: ``filter_type`` for ``set_servo_move_filter`` (0 none, 1 joint low-pass).
    :param lpf_cf_hz: cut-off for filter type 1, Hz.
    :param request_terminator: appended to each request (``b""``, or ``b"\\n"`` for some clients).
    :param connect_timeout_s: TCP connect timeout, and the wait for the first status packet.
    :param io_timeout_s: socket send timeout (also the reader threads' wake-up interval).
    :param command_timeout_s: reply timeout of ordinary requests.
    :param power_timeout_s: time allowed for power-on to be confirmed.
    :param enable_timeout_s: time allowed for enabling to be confirmed.
    :param servo_timeout_s: time allowed for servo mode to be confirmed.
    :param poll_interval_s: interval of state polling during start-up.
    :param status_timeout_s: a status stream silent this long is a fault.
    :param reply_timeout_s: a servo_j unanswered this long means the robot stopped answering.
    :param late_threshold_s: a send this late is counted as a late cycle.
    :param realtime_priority: SCHED_FIFO priority (1-99) of the streaming thread; the reader
        threads run one below (:func:`~drivers.realtime.helper_priority`: real-time too, so that
        none of them is preempted by ordinary work while holding the GIL the sender needs, but
        preempted by the sender), or None (normal scheduling). Needs root or CAP_SYS_NICE; without it the
        threads keep normal scheduling and one warning is logged.
    :param freeze_gc: hold the process's cyclic garbage collector off while streaming (a full
        collection holds the GIL for milliseconds); cyclic garbage made meanwhile is collected
        after the stream.
    """

    host: str = "127.0.0.1"
    command_port: int = protocol.COMMAND_PORT
    status_port: int = protocol.STATUS_PORT
    step_num: int = 1
    servo_filter: int = 0
    lpf_cf_hz: float = 10.0
    request_terminator: bytes = b""
    connect_timeout_s: float = 3.0
    io_timeout_s: float = 0.5
    command_timeout_s: float = 2.0
    power_timeout_s: float = 20.0
    enable_timeout_s: float = 10.0
    servo_timeout_s: float = 3.0
    poll_interval_s: float = 0.05
    status_timeout_s: float = 0.25
    reply_timeout_s: float = 0.5
    late_threshold_s: float = 0.004
    realtime_priority: int | None = 50
    freeze_gc: bool = True


class JakaDriver(Driver):
    """Streams joint setpoints (rad) to a JAKA controller over its TCP protocol.

    :param limits: the arm's limits, used by the pre-send check and the stop profile.
    :param config: connection settings.
    """

    def __init__(self, limits: ArmLimits, config: JakaConfig | None = None) -> None:
        self.limits = limits
        self.config = config or JakaConfig()
        c = self.config
        self._in_servo = False
        self._commands = CommandChannel(
            c.host, c.command_port, c.connect_timeout_s, c.io_timeout_s, c.request_terminator,
            helper_priority(c.realtime_priority),
        )
        self._status = StatusChannel(
            c.host, c.status_port, c.connect_timeout_s, c.io_timeout_s, lambda: self._in_servo, limits.n_joints,
            helper_priority(c.realtime_priority),
        )
        self._connected = False
        self._stream_lock = threading.Lock()
        self._stop_request = threading.Event()
        self._refusal: tuple[StopReason, DriverError] | None = None

    # -- Driver interface ---------------------------------------------------------------------

    @property
    def state(self) -> RobotState:
        """Latest robot state from the status stream (joints in rad)."""
        return self._status.state

    def wait_state(self, after: float, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` (s) for a status packet received after ``after`` (monotonic s);
        False on timeout, and at once if the status connection has failed."""
        return self._status.wait_packet(after, timeout_s)

    def connect(self) -> None:
        """Open both ports and wait for the first status packet."""
        if self._connected:
            return
        try:
            self._commands.open()
            self._status.open()
            if not self._status.wait_packet(0.0, self.config.connect_timeout_s):
                raise self._status.failure or StatusSilentError(self.config.connect_timeout_s)
        except DriverError:
            self._close_channels()
            raise
        self._connected = True
        log.info("connected to %s (command %d, status %d)", self.config.host, self.config.command_port, self.config.status_port)

    def prepare(self) -> None:
        """Leave servo mode, set the filter, power on, enable, enter servo mode; each confirmed."""
        self._require_connected()
        c = self.config
        self._set_servo(False)
        filter_args: dict[str, float] = {"lpf_cf": c.lpf_cf_hz} if c.servo_filter == 1 else {}
        self._request("set_servo_move_filter", filter_type=c.servo_filter, **filter_args)
        if not self._robot_flags()[0]:
            log.info("powering on")
            self._request("power_on", timeout_s=c.power_timeout_s)
            self._poll("power on", lambda: self._robot_flags()[0], c.power_timeout_s)
        if not self._robot_flags()[1]:
            log.info("enabling")
            self._request("enable_robot", timeout_s=c.enable_timeout_s)
            self._poll("enable", lambda: self._robot_flags()[1], c.enable_timeout_s)
        self._set_servo(True)
        log.info("ready: powered, enabled, in servo mode")

    def stream(
        self,
        setpoints: Setpoints,
        period_s: float = DEFAULT_PERIOD_S,
        on_progress: ProgressCallback | None = None,
        cancel: CancelToken | None = None,
    ) -> StreamResult:
        """Stream absolute servo_j setpoints (rad) every ``period_s`` s on a dedicated thread.

        ``setpoints``: an (N, 6) array (validated before anything is sent) or an iterable of
        rows. An iterable is pulled on the streaming thread right after each send; if a row
        arrives after its send deadline plus the late threshold, the producer is late: the row
        is dropped, the arm decelerates to rest and the reason is PRODUCER_LATE. An exception
        raised by the producer also decelerates the arm and is then re-raised here.

        The first setpoint must be within one period's reach (servo speed limit) of both the
        actual and, when the status reports it, the commanded position in a status packet
        received after this call began (so after servo mode was entered): otherwise nothing is
        sent and the reason is LIMIT_VIOLATION. No such packet within ``status_timeout_s``:
        nothing is sent and the reason is STATUS_SILENT (CONNECTION_LOST if the status link failed).

        On cancel (``cancel.is_set()`` or :meth:`stop`), the arm decelerates to rest along a
        jerk-limited profile and the reason is CANCELLED. Every other failure stops sending at
        once and servo mode is left where the connection allows. Raises NotReadyError if not
        connected and in servo mode, ValueError for a malformed setpoint array.
        """
        self._require_connected()
        if not self._in_servo:
            raise NotReadyError("not in servo mode: call prepare() first")
        if not self._stream_lock.acquire(blocking=False):
            raise NotReadyError("a stream is already running")
        try:
            self._stop_request.clear()
            self._refusal = None
            self._commands.begin_servo()
            start = self._fresh_start()
            result = self._no_fresh_status() if start is None else self._run(setpoints, start, period_s, on_progress, cancel)
            log.info(
                "stream ended: %s, %d sent, last accepted %d, %d decel, %d late",
                result.reason.value, result.sent, result.last_accepted_index, result.decel_sent, result.stats.late_cycles,
            )
            if result.error is not None and result.reason is not StopReason.CONNECTION_LOST:
                self._leave_servo_quietly()
            return result
        finally:
            self._stream_lock.release()

    def stop(self) -> None:
        """Decelerate a running stream to rest (waits for it), then leave servo mode."""
        self._stop_request.set()
        with self._stream_lock:
            self._stop_request.clear()
        if self._connected and self._in_servo:
            self._set_servo(False)

    def disconnect(self) -> None:
        """Stop, leave servo mode where possible, close both connections (idempotent)."""
        if self._connected:
            try:
                self.stop()
            except DriverError as exc:
                log.warning("could not leave servo mode before disconnecting: %s", exc)
        self._close_channels()
        self._connected = False

    # -- ServoLink (used by the Streamer on the streaming thread) -------------------------------

    def wire_rad(self, setpoint_rad: np.ndarray) -> np.ndarray:
        """The setpoint as the wire carries it (1e-6 deg resolution), rad."""
        return protocol.wire_rad(setpoint_rad)

    def send_setpoint(self, setpoint_rad: np.ndarray) -> None:
        """Send one absolute servo_j (rad -> deg here) without waiting for the reply."""
        self._commands.send_servo(protocol.encode_servo_j(setpoint_rad, self.config.step_num))

    def accepted_count(self) -> int:
        """servo_j of this stream answered with errorCode "0"."""
        return self._commands.servo_ok

    def wait_answered(self, timeout_s: float) -> bool:
        """Wait for the replies to every servo_j sent."""
        return self._commands.wait_servo_answered(timeout_s)

    def fault(self) -> tuple[StopReason, DriverError] | None:
        """The first fault visible now, or None."""
        failure = self._commands.failure or self._status.failure
        if failure is not None:
            return StopReason.CONNECTION_LOST, failure
        if self._refusal is not None:
            return self._refusal
        refused = self._commands.servo_error
        if refused is not None:
            self._refusal = self._classify_refusal(refused)
            return self._refusal
        now = time.monotonic()
        state = self.state
        silent = now - state.received_at
        if silent > self.config.status_timeout_s:
            return StopReason.STATUS_SILENT, StatusSilentError(silent)
        flagged = self._flagged(state, "")
        if flagged is not None:
            return flagged
        if self._commands.oldest_servo_age(now) > self.config.reply_timeout_s:
            return StopReason.CONNECTION_LOST, CommandTimeoutError("servo_j", self.config.reply_timeout_s)
        return None

    # -- helpers --------------------------------------------------------------------------------

    @staticmethod
    def _flagged(state: RobotState, detail: str) -> tuple[StopReason, DriverError] | None:
        suffix = f": {detail}" if detail else ""
        if state.emergency_stop:
            return StopReason.EMERGENCY_STOP, EmergencyStopError(f"emergency stop{suffix}")
        if state.protective_stop:
            return StopReason.PROTECTIVE_STOP, ProtectiveStopError(f"protective stop{suffix}")
        if state.has_error:
            return StopReason.ROBOT_ERROR, RobotFaultError(state.error_code, state.error_msg)
        return None

    def _classify_refusal(self, refused: RobotCommandError) -> tuple[StopReason, DriverError]:
        """A refused servo_j: ask the controller (get_data) whether a stop or error explains it."""
        try:
            reply = self._commands.request("get_data", self.config.command_timeout_s)
            state = state_from_status(reply, time.monotonic(), self._in_servo)
        except DriverError as exc:
            log.warning("could not read the state after a refused servo_j: %s", exc)
            return StopReason.ROBOT_ERROR, refused
        return self._flagged(state, refused.error_msg) or (StopReason.ROBOT_ERROR, refused)

    def _fresh_start(self) -> dict[str, np.ndarray] | None:
        """Where the arm may be (rad), by name, from a status packet received from now on.

        The actual position can trail the commanded one (the controller still executing buffered
        setpoints, a lagging status) and a packet from before servo mode may be stale, so both
        positions of a new packet are taken. None if no packet comes within ``status_timeout_s``.
        """
        if not self._status.wait_packet(time.monotonic(), self.config.status_timeout_s):
            return None
        state = self.state
        start = {"actual position": state.joints_rad}
        if state.commanded_joints_rad is not None:
            start["commanded position"] = state.commanded_joints_rad
        return start

    def _no_fresh_status(self) -> StreamResult:
        """The result of a stream that sent nothing for want of a fresh status packet."""
        failure = self._status.failure
        reason, error = (
            (StopReason.CONNECTION_LOST, failure) if failure is not None
            else (StopReason.STATUS_SILENT, StatusSilentError(time.monotonic() - self.state.received_at))
        )
        log.error("no fresh status packet within %.3f s, nothing sent: %s", self.config.status_timeout_s, error)
        empty = np.empty(0)
        stats = SendStats.from_times(empty, empty, self.config.late_threshold_s)
        return StreamResult(reason=reason, last_accepted_index=-1, sent=0, decel_sent=0, stats=stats, error=error)

    def _run(
        self,
        setpoints: Setpoints,
        start: dict[str, np.ndarray],
        period_s: float,
        on_progress: ProgressCallback | None,
        cancel: CancelToken | None,
    ) -> StreamResult:
        """Run the send loop on its own thread from the positions ``start`` (rad), by name."""
        settings = StreamSettings(
            late_threshold_s=self.config.late_threshold_s,
            answer_timeout_s=self.config.reply_timeout_s,
            step_tolerance_rad=2 * protocol.WIRE_QUANTUM_RAD,
        )
        streamer = Streamer(self, self.limits, period_s, settings)
        tokens = [self._stop_request] if cancel is None else [self._stop_request, cancel]

        def body(post: Callable[[StreamProgress], None], abort: threading.Event) -> StreamResult:
            return streamer.run(setpoints, start, [*tokens, abort], post)

        return run_on_thread(body, on_progress, self.config.realtime_priority, self.config.freeze_gc)

    def _require_connected(self) -> None:
        if not self._connected:
            raise NotReadyError("not connected: call connect() first")

    def _request(self, cmd_name: str, timeout_s: float | None = None, **args: object) -> dict[str, object]:
        return self._commands.request(cmd_name, timeout_s or self.config.command_timeout_s, **args)

    def _robot_flags(self) -> tuple[bool, bool]:
        """(powered, enabled) from get_robot_state."""
        reply = self._request("get_robot_state")
        return protocol.parse_flag(reply.get("power")), protocol.parse_flag(reply.get("enable"))

    def _poll(self, what: str, done: Callable[[], bool], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                raise StateTimeoutError(f"{what} not confirmed within {timeout_s:.1f} s")
            time.sleep(self.config.poll_interval_s)

    def _set_servo(self, enter: bool) -> None:
        """servo_move relFlag 1/0, confirmed with is_in_servomove."""
        self._request("servo_move", relFlag=1 if enter else 0)

        def confirmed() -> bool:
            reply = self._request("is_in_servomove")
            return protocol.parse_flag(reply.get("in_servomove")) == enter

        self._poll("entering servo mode" if enter else "leaving servo mode", confirmed, self.config.servo_timeout_s)
        self._in_servo = enter
        self._status.refresh_servo()

    def _leave_servo_quietly(self) -> None:
        try:
            self._set_servo(False)
        except DriverError as exc:
            log.warning("could not leave servo mode after the fault: %s", exc)

    def _close_channels(self) -> None:
        self._commands.close()
        self._status.close()
        self._in_servo = False
        self._status.refresh_servo()
