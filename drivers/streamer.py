"""The setpoint send loop shared by drivers: absolute-time schedule, pre-send check, stops.

:class:`Streamer` runs one stream on the calling thread (drivers call :func:`run_on_thread` to put
it on a dedicated thread and deliver progress on the caller's thread). It talks to the robot
through a :class:`ServoLink`, which sends without waiting for replies (replies are read on the
link's own thread), so reply parsing never delays a send.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from drivers.base import CancelToken, SendStats, Setpoints, StopReason, StreamProgress, StreamResult
from drivers.clock import PeriodicClock
from drivers.errors import CommandTimeoutError, DriverError, LimitViolationError, ProducerLateError
from drivers.guard import LimitViolation, SetpointGuard
from drivers.limits import ArmLimits
from drivers.realtime import ThreadClock, frozen_gc, set_thread_realtime
from drivers.stop_profile import deceleration_setpoints, estimate_motion

log = logging.getLogger(__name__)

#: A send later than this past its deadline is a late cycle, s.
DEFAULT_LATE_THRESHOLD_S = 0.004

#: Name of the reference of every setpoint after the first (see :class:`~drivers.guard.LimitViolation`).
PREVIOUS_SETPOINT = "previous setpoint"


class ServoLink(Protocol):
    """What the send loop needs from a robot connection."""

    def wire_rad(self, setpoint_rad: np.ndarray) -> np.ndarray:
        """The setpoint exactly as it will reach the robot (wire rounding applied), rad."""
        ...

    def send_setpoint(self, setpoint_rad: np.ndarray) -> None:
        """Send one setpoint without waiting for its reply; raises DriverError if it cannot."""
        ...

    def accepted_count(self) -> int:
        """Setpoints of this stream the robot has acknowledged as accepted."""
        ...

    def fault(self) -> tuple[StopReason, DriverError] | None:
        """The first fault seen (refused setpoint, stop flags, silence, lost link), or None."""
        ...

    def wait_answered(self, timeout_s: float) -> bool:
        """Wait until every setpoint sent has been answered; False on timeout or lost link."""
        ...


@dataclass(frozen=True)
class StreamSettings:
    """Tuning of the send loop.

    :param late_threshold_s: a send this late past its deadline is counted late, s.
    :param answer_timeout_s: at the end, how long to wait for outstanding replies, s.
    :param progress_every: post progress every this many sends.
    :param step_tolerance_rad: slack of the step check (wire rounding), rad.
    """

    late_threshold_s: float = DEFAULT_LATE_THRESHOLD_S
    answer_timeout_s: float = 1.0
    progress_every: int = 10
    step_tolerance_rad: float = 0.0


def _as_rows(setpoints: Setpoints, n_joints: int) -> Iterator[np.ndarray]:
    """Iterator of float rows; an array is validated whole before anything is sent."""
    if isinstance(setpoints, np.ndarray):
        if setpoints.ndim != 2 or setpoints.shape[1] != n_joints:
            raise ValueError(f"setpoints must have shape (N, {n_joints}), got {setpoints.shape}")
        return iter(np.asarray(setpoints, dtype=float))
    return (_row(item, n_joints) for item in setpoints)


def _row(item: object, n_joints: int) -> np.ndarray:
    row = np.asarray(item, dtype=float)
    if row.shape != (n_joints,):
        raise ValueError(f"setpoint must have shape ({n_joints},), got {row.shape}")
    return row


class Streamer:
    """Runs streams over one link.

    :param link: the robot connection.
    :param limits: the arm's limits (pre-send check, stop profile).
    :param period_s: time between setpoints, s.
    :param settings: loop tuning.
    """

    def __init__(
        self, link: ServoLink, limits: ArmLimits, period_s: float, settings: StreamSettings
    ) -> None:
        self._link = link
        self._limits = limits
        self._period = period_s
        self._settings = settings
        self._guard = SetpointGuard(limits, period_s, settings.step_tolerance_rad)

    def run(
        self,
        setpoints: Setpoints,
        start: Mapping[str, np.ndarray],
        cancels: Sequence[CancelToken],
        progress: Callable[[StreamProgress], None],
    ) -> StreamResult:
        """Stream ``setpoints`` (rad) from where the robot is.

        :param start: every position the robot may be at now, by name (e.g. ``"actual
            position"``, ``"commanded position"``), rad, at least one: the first setpoint sent must
            be within one period's reach of each; the first also seeds the stop profile's motion
            estimate (at rest there).
        """
        if not start:
            raise ValueError("start needs at least one position")
        # opened here, on the send thread: its own CPU and run-queue time, for the late causes
        with contextlib.closing(ThreadClock()) as thread_clock:
            return self._run(setpoints, start, cancels, progress, thread_clock)

    def _run(
        self,
        setpoints: Setpoints,
        start: Mapping[str, np.ndarray],
        cancels: Sequence[CancelToken],
        progress: Callable[[StreamProgress], None],
        thread_clock: ThreadClock,
    ) -> StreamResult:
        n = self._limits.n_joints
        rows = _as_rows(setpoints, n)
        item = next(rows, None)
        link, settings = self._link, self._settings
        previous = np.array([np.asarray(q, dtype=float) for q in start.values()])
        previous_names: Sequence[str] = tuple(start)
        history: deque[np.ndarray] = deque([previous[0]], maxlen=3)
        send_times: list[float] = []
        lateness: list[float] = []
        last_clock = thread_clock.read()
        cycle_clock: list[tuple[float, float, int]] | None = None if last_clock is None else []
        sent = decel_sent = late_cycles = 0
        decel: Iterator[np.ndarray] | None = None
        reason: StopReason | None = None
        error: DriverError | None = None
        violation: LimitViolation | None = None
        producer_error: BaseException | None = None
        clock = PeriodicClock(self._period)
        while True:
            if decel is None:
                if item is None:
                    reason = StopReason.COMPLETED
                    break
                if any(token.is_set() for token in cancels):
                    reason = StopReason.CANCELLED
                    decel = self._deceleration(history)
            target = item if decel is None else next(decel, None)
            if target is None:
                break
            deadline = clock.wait()
            fault = link.fault()
            if fault is not None:
                reason, error = fault
                break
            wire = link.wire_rad(target)
            before = history[-2] if sent + decel_sent >= 2 else None  # two sent setpoints before this one
            violation = self._guard.check(sent + decel_sent, wire, previous, previous_names, before)
            if violation is not None:
                log.error("stream stopped before sending: %s", violation)
                reason, error = StopReason.LIMIT_VIOLATION, LimitViolationError(violation)
                break
            try:
                link.send_setpoint(wire)
            except DriverError as exc:
                reason, error = StopReason.CONNECTION_LOST, exc
                break
            sent_at = time.monotonic()
            late = max(0.0, sent_at - deadline)
            send_times.append(sent_at)
            lateness.append(late)
            if cycle_clock is not None and last_clock is not None and (now_clock := thread_clock.read()) is not None:
                cycle_clock.append((now_clock[0] - last_clock[0], now_clock[1] - last_clock[1], now_clock[2] - last_clock[2]))
                last_clock = now_clock
            else:
                cycle_clock = None
            late_cycles += late > settings.late_threshold_s
            previous, previous_names = wire, (PREVIOUS_SETPOINT,)
            history.append(wire)
            if decel is None:
                sent += 1
            else:
                decel_sent += 1
            if (sent + decel_sent) % settings.progress_every == 0:
                progress(self._progress(sent, late_cycles, decel is not None))
            if decel is None:
                item, late_error, producer_error = self._pull(rows, sent, clock.next_deadline)
                if late_error is not None or producer_error is not None:
                    reason, error = StopReason.PRODUCER_LATE, late_error
                    decel = self._deceleration(history)
        if reason is not StopReason.CONNECTION_LOST:
            answered = link.wait_answered(settings.answer_timeout_s)
            fault = link.fault()
            if fault is not None and reason is not StopReason.LIMIT_VIOLATION and error is None:
                reason, error = fault
            elif not answered and error is None:
                reason = StopReason.CONNECTION_LOST
                error = CommandTimeoutError("servo_j", settings.answer_timeout_s)
        assert reason is not None
        progress(self._progress(sent, late_cycles, False))
        if producer_error is not None:
            raise producer_error
        return StreamResult(
            reason=reason,
            last_accepted_index=min(link.accepted_count(), sent) - 1,
            sent=sent,
            decel_sent=decel_sent,
            stats=SendStats.from_times(
                np.asarray(send_times), np.asarray(lateness), settings.late_threshold_s,
                None if cycle_clock is None else np.asarray(cycle_clock, dtype=float).reshape(-1, 3),
            ),
            error=error,
            violation=violation,
        )

    def _pull(
        self, rows: Iterator[np.ndarray], index: int, deadline: float
    ) -> tuple[np.ndarray | None, ProducerLateError | None, BaseException | None]:
        """Next row; a producer that makes it miss ``deadline`` (+ threshold) is late."""
        limit = deadline + self._settings.late_threshold_s
        before = time.monotonic()
        try:
            item = next(rows, None)
        except Exception as exc:  # the producer's own failure: stop the arm, then re-raise
            log.error("setpoint producer failed at %d: %s", index, exc)
            return None, None, exc
        after = time.monotonic()
        if item is not None and after > limit and before <= limit:
            late = ProducerLateError(index, after - deadline)
            log.error("%s; decelerating", late)
            return None, late, None
        return item, None, None

    def _deceleration(self, history: deque[np.ndarray]) -> Iterator[np.ndarray]:
        p, v, a = estimate_motion(np.array(history), self._period)
        profile = deceleration_setpoints(p, v, a, self._limits, self._period)
        log.info("decelerating to rest over %d setpoints", len(profile))
        return iter(profile)

    def _progress(self, sent: int, late_cycles: int, decelerating: bool) -> StreamProgress:
        accepted = min(self._link.accepted_count(), sent) - 1
        return StreamProgress(sent - 1, accepted, late_cycles, decelerating)


_DONE = object()


def _ignore(_progress: StreamProgress) -> None:
    """Progress sink when nobody listens."""


def run_on_thread(
    body: Callable[[Callable[[StreamProgress], None], threading.Event], StreamResult],
    on_progress: Callable[[StreamProgress], None] | None,
    realtime_priority: int | None = None,
    freeze_gc: bool = False,
) -> StreamResult:
    """Run ``body(post_progress, abort)`` on a dedicated thread; call ``on_progress`` here.

    ``abort`` is set if this (calling) thread is interrupted (e.g. KeyboardInterrupt), so the
    stream decelerates; the thread is always joined before returning or raising.
    ``realtime_priority`` (1-99) runs that thread under SCHED_FIFO where permitted;
    ``freeze_gc`` holds the process's cyclic garbage collector off while it runs (see
    :func:`~drivers.realtime.frozen_gc`).
    """
    events: queue.SimpleQueue[object] = queue.SimpleQueue()
    abort = threading.Event()
    outcome: dict[str, object] = {}

    # without a callback nothing is posted, so this thread never wakes (and never takes the GIL)
    # while the stream runs
    post: Callable[[StreamProgress], None] = events.put if on_progress is not None else _ignore

    def target() -> None:
        set_thread_realtime(realtime_priority)
        try:
            outcome["result"] = body(post, abort)
        except BaseException as exc:  # re-raised on the caller's thread
            outcome["error"] = exc
        finally:
            events.put(_DONE)

    with frozen_gc() if freeze_gc else contextlib.nullcontext():
        thread = threading.Thread(target=target, name="tracecell-stream")
        thread.start()
        try:
            while (event := events.get()) is not _DONE:
                try:
                    on_progress(event)  # type: ignore[misc]
                except Exception:
                    log.exception("on_progress callback failed")
        finally:
            abort.set()
            thread.join()
    if "error" in outcome:
        raise outcome["error"]  # type: ignore[misc]
    return outcome["result"]  # type: ignore[return-value]
