"""The driver interface the cell uses, and the value types it returns.

Units: joint positions in rad, times in s (``time.monotonic()`` for instants).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from drivers.errors import DriverError
from drivers.guard import LimitViolation

#: Controller cycle of JAKA servo mode, s (125 Hz).
DEFAULT_PERIOD_S = 0.008


@runtime_checkable
class CancelToken(Protocol):
    """Anything with ``is_set()``; :class:`threading.Event` is one."""

    def is_set(self) -> bool:
        """True once cancellation is requested."""
        ...


class StopReason(enum.Enum):
    """Why a stream ended."""

    COMPLETED = "completed"
    #: cancel requested; the arm was decelerated to rest along a jerk-limited profile.
    CANCELLED = "cancelled"
    #: the robot refused a setpoint or the status stream reports a controller error.
    ROBOT_ERROR = "robot_error"
    PROTECTIVE_STOP = "protective_stop"
    EMERGENCY_STOP = "emergency_stop"
    #: a socket closed or failed, the robot sent garbage, or it stopped answering requests.
    CONNECTION_LOST = "connection_lost"
    STATUS_SILENT = "status_silent"
    #: the setpoint iterator did not deliver in time; the arm was decelerated to rest.
    PRODUCER_LATE = "producer_late"
    #: a setpoint failed the pre-send check; it and everything after it were not sent.
    LIMIT_VIOLATION = "limit_violation"
    #: the stream process died (killed, crashed) mid-stream: nothing more was sent; the arm holds
    #: its last target (see drivers/stream_process.py).
    STREAM_PROCESS_DIED = "stream_process_died"
    #: the stream process stopped reporting (stopped, hung) and was killed: as above.
    STREAM_PROCESS_HUNG = "stream_process_hung"


@dataclass(frozen=True)
class RobotState:
    """Latest known state of the robot.

    :param joints_rad: actual joint positions, rad.
    :param commanded_joints_rad: commanded joint positions if the controller reports them, rad.
    :param powered: power on.
    :param enabled: robot enabled.
    :param in_servo: servo mode, as last confirmed by the driver.
    :param error_code: controller error (status ``errcode``), "0x0" when none.
    :param error_msg: controller error text.
    :param protective_stop: protective stop active.
    :param emergency_stop: emergency stop active.
    :param received_at: ``time.monotonic()`` of the status packet, s (0.0 = never).
    """

    joints_rad: np.ndarray
    commanded_joints_rad: np.ndarray | None = None
    powered: bool = False
    enabled: bool = False
    in_servo: bool = False
    error_code: str = "0x0"
    error_msg: str = ""
    protective_stop: bool = False
    emergency_stop: bool = False
    received_at: float = 0.0

    @property
    def has_error(self) -> bool:
        """True if the controller reports an error."""
        return self.error_code not in ("0x0", "0", "")


@dataclass(frozen=True)
class LateCauses:
    """Why the late sends of a stream were late, from the send thread's own scheduler accounting
    over each late cycle (from the send before it to this send; :class:`~drivers.realtime.ThreadClock`).

    :param run_queue: late cycles in which the thread waited, runnable, for a CPU at least half
        its lateness: the CPU went to other work of equal or higher priority (other real-time
        threads, interrupts) or real-time throttling.
    :param on_cpu: late cycles in which it was on a CPU at least half its lateness (a cycle's own
        work is ~0.1 ms): its virtual CPU was stopped by the host (steal), or it computed.
    :param lock: the others in which it was woken :data:`LOCK_WAKES` times or more: asleep,
        waiting for the interpreter lock (each wait for it wakes the thread at least twice more
        than the one wake-up from its sleep); another thread of its process ran Python.
    :param wake: the rest: asleep the whole time and woken once or twice, late: its timer fired
        late, or the host stopped its virtual CPU while it slept.
    :param run_queue_max_s: the longest wait for a CPU in any one cycle, late or not, s.
    """

    run_queue: int
    on_cpu: int
    lock: int
    wake: int
    run_queue_max_s: float


#: Wake-ups in one cycle from which a late cycle that was neither queued nor on a CPU counts as a
#: wait for the interpreter lock (:class:`LateCauses`).
LOCK_WAKES = 3


@dataclass(frozen=True)
class SendStats:
    """Timing of the setpoints sent by one stream.

    :param sent: setpoints sent (including a deceleration).
    :param interval_p50_s: median time between consecutive sends, s (nan if < 2 sent).
    :param interval_p99_s: 99th percentile of it, s.
    :param interval_max_s: maximum of it, s.
    :param lateness_max_s: largest delay of a send past its deadline, s.
    :param late_cycles: sends later than the late threshold.
    :param late_threshold_s: that threshold, s.
    :param late_causes: why they were late, or None where the thread's accounting is unavailable.
    """

    sent: int
    interval_p50_s: float
    interval_p99_s: float
    interval_max_s: float
    lateness_max_s: float
    late_cycles: int
    late_threshold_s: float
    late_causes: LateCauses | None = None

    @classmethod
    def from_times(
        cls, send_times: np.ndarray, lateness: np.ndarray, late_threshold_s: float,
        cycle_clock: np.ndarray | None = None,
    ) -> SendStats:
        """Stats from send instants (s) and per-send lateness (s); ``cycle_clock``, one row per
        send, is the send thread's ``(on_cpu_s, run_queue_s, runs)`` over the cycle that ended
        with it (see :class:`LateCauses`), None if unavailable."""
        intervals = np.diff(send_times)
        if len(intervals):
            p50, p99, top = (float(x) for x in np.percentile(intervals, [50, 99, 100]))
        else:
            p50 = p99 = top = float("nan")
        return cls(
            sent=int(len(send_times)),
            interval_p50_s=p50,
            interval_p99_s=p99,
            interval_max_s=top,
            lateness_max_s=float(lateness.max()) if len(lateness) else 0.0,
            late_cycles=int(np.count_nonzero(lateness > late_threshold_s)),
            late_threshold_s=late_threshold_s,
            late_causes=None if cycle_clock is None else _late_causes(lateness, late_threshold_s, cycle_clock),
        )


def _late_causes(lateness: np.ndarray, late_threshold_s: float, cycle_clock: np.ndarray) -> LateCauses:
    late = lateness > late_threshold_s
    on_cpu, run_queue, runs = cycle_clock[:, 0], cycle_clock[:, 1], cycle_clock[:, 2]
    queued = late & (run_queue >= lateness / 2)
    running = late & ~queued & (on_cpu >= lateness / 2)
    asleep = late & ~queued & ~running
    return LateCauses(
        run_queue=int(np.count_nonzero(queued)),
        on_cpu=int(np.count_nonzero(running)),
        lock=int(np.count_nonzero(asleep & (runs >= LOCK_WAKES))),
        wake=int(np.count_nonzero(asleep & (runs < LOCK_WAKES))),
        run_queue_max_s=float(run_queue.max()) if len(run_queue) else 0.0,
    )


@dataclass(frozen=True)
class StreamProgress:
    """Progress of a running stream (delivered to ``on_progress`` on the caller's thread).

    :param sent_index: index of the last input setpoint sent (-1: none yet).
    :param accepted_index: index of the last input setpoint the robot accepted (-1: none).
    :param late_cycles: late sends so far.
    :param decelerating: a stop profile is being streamed.
    :param plan_position: position in the input setpoints reached (index, fractional) when a speed
        override resamples them (then ``sent_index`` counts the setpoints sent); None: ``sent_index``.
    :param speed: the speed fraction in effect (1.0: as planned).
    :param target_speed: the speed fraction asked for (``speed`` ramps to it).
    """

    sent_index: int
    accepted_index: int
    late_cycles: int
    decelerating: bool
    plan_position: float | None = None
    speed: float = 1.0
    target_speed: float = 1.0


@dataclass(frozen=True)
class StreamResult:
    """Outcome of :meth:`Driver.stream`.

    :param reason: why it ended.
    :param last_accepted_index: index of the last *input* setpoint the robot accepted (-1: none).
    :param sent: input setpoints sent.
    :param decel_sent: stop-profile setpoints sent after the input (cancel, producer late).
    :param stats: send timing.
    :param error: the specific exception for a failure (carrying the robot's message), else None.
    :param violation: the failed pre-send check for LIMIT_VIOLATION, else None.
    """

    reason: StopReason
    last_accepted_index: int
    sent: int
    decel_sent: int
    stats: SendStats
    error: DriverError | None = None
    violation: LimitViolation | None = None

    @property
    def ok(self) -> bool:
        """True if every setpoint was sent and accepted."""
        return self.reason is StopReason.COMPLETED

    def raise_for_reason(self) -> None:
        """Raise :attr:`error` if the stream failed (a cancel is not a failure)."""
        if self.error is not None:
            raise self.error


ProgressCallback = Callable[[StreamProgress], None]
Setpoints = np.ndarray | Iterable[np.ndarray]


class Driver(ABC):
    """A robot that takes joint setpoints (rad) at a fixed period.

    Usable as a context manager (connect on enter, disconnect on exit).
    """

    @abstractmethod
    def connect(self) -> None:
        """Open the connections; raises ConnectionLostError (or a subclass of DriverError)."""

    @abstractmethod
    def prepare(self) -> None:
        """Power on, enable and enter servo mode, each confirmed within a timeout."""

    @abstractmethod
    def stream(
        self,
        setpoints: Setpoints,
        period_s: float = DEFAULT_PERIOD_S,
        on_progress: ProgressCallback | None = None,
        cancel: CancelToken | None = None,
    ) -> StreamResult:
        """Send joint setpoints (rad), one every ``period_s`` seconds, until done or stopped.

        ``setpoints`` is an (N, n_joints) array or an iterable yielding one row per setpoint.
        Blocks until the stream ends. Robot, connection, timing and limit failures are reported
        in the result, not raised; an exception raised by the setpoint iterator itself is
        re-raised after the arm has been decelerated to rest.
        """

    @abstractmethod
    def stop(self) -> None:
        """Controlled stop: decelerate a running stream to rest, then leave servo mode."""

    @abstractmethod
    def disconnect(self) -> None:
        """Stop, leave servo mode where possible, close every connection and thread."""

    def set_speed(self, fraction: float) -> bool:
        """Ask the running stream to go at ``fraction`` (0.1-1) of its planned speed; False when
        no stream runs or the driver has no speed override (this default)."""
        return False

    @property
    @abstractmethod
    def state(self) -> RobotState:
        """Latest known robot state."""

    def __enter__(self) -> Driver:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()
