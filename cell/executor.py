"""Streams validated plans to the arm, one job at a time, on the executor's own thread.

The executor decides; the setpoints are sent by the driver, which in the daemon is a
:class:`~drivers.stream_process.ProcessDriver`: the send loop runs in a stream process of its
own, which gets each whole plan before its stream starts, so nothing the daemon does delays a
setpoint. That process dying or hanging mid-stream fails the job ``stream_process_died`` /
``stream_process_hung``; the next job starts a fresh one.

For each job: bring the arm to ready (connect, power, enable, servo mode; retried every
``driver.reconnect_period_s`` while it is unavailable — the job stays ``ready`` meanwhile), move
it to the plan's first setpoint if it is elsewhere (e.g. after an interrupted job: planned like
every move of a plan, lifting straight off the plane first if the tool is below the clearance,
at ``driver.reposition_speed_fraction`` of the limits, and validated by the plan validator;
see :mod:`planning.reposition`: a move that cannot be planned or fails validation fails the
job ``reposition_failed`` and nothing is sent), then stream.
Each stream starts from the arm *at rest* as seen in fresh status packets (see
:meth:`Executor._wait_at_rest`): a status packet that predates preparing the arm, or an actual
position still trailing the controller's commanded one, is never the start of a move.
Outcomes: every setpoint accepted -> ``done``; cancel -> the driver decelerates to rest ->
``cancelled``; a daemon stop -> same controlled stop -> ``interrupted``; a driver fault
(connection lost, robot error, protective stop, ...) -> ``failed`` with the stop reason as the
error code and the driver's message; the driver is then reset and the next job waits until the
arm is ready again. Each job first confirms the arm (prepare again), so an arm lost while idle
holds the job in ``ready`` rather than failing it.

A dead executor is never silent. Any other exception while a job is handed over (a bug, e.g. a
``ValueError`` re-raised from the stream process) is logged with its traceback, the arm is
brought to a controlled stop (the driver is reset: a stream still running decelerates to rest,
servo mode is left), the job fails ``internal_error`` and the thread carries on with the next
job. Whatever escapes that (an exception while handling it, or a ``BaseException``) ends the
thread; :attr:`Executor.alive` turns false and :attr:`Executor.death` holds the exception, and
the daemon then exits with a non-zero status so that systemd restarts it (docs/reliability.md).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cell.board import JobBoard
from cell.jobs import ErrorCode, JobState
from cell.planner_worker import PlannedJob
from cell.settings import DriverSection
from cell.store import StoreError
from drivers.base import Driver, RobotState, StopReason, StreamProgress, StreamResult
from drivers.errors import DriverError, StatusSilentError
from planning.kinematics import Kinematics
from planning.reposition import Reposition, plan_reposition

log = logging.getLogger(__name__)

_IDLE_CHECK_S = 0.5
_STALE_STATUS_S = 1.0
_FRESH_STATUS_S = 0.3
#: Longest wait for the arm to be seen at rest before a stream, s.
_SETTLE_TIMEOUT_S = 5.0
_SETTLE_POLL_S = 0.005


@dataclass
class _Slot:
    plan: PlannedJob
    cancel: threading.Event
    interrupt: bool = False
    streaming_plan: bool = False  # the plan itself streams (not the move to its start)


def _draw_contour(label: str) -> int | None:
    return int(label.split(":", 1)[1]) if label.startswith("draw:") else None


def progress_doc(plan: PlannedJob, progress: StreamProgress) -> dict[str, Any]:
    """Progress of a stream: fraction of the plan done, current segment and contour, speed
    fraction (asked for and in effect) and ETA (s: the plan's remaining time at the asked speed)."""
    n = len(plan.setpoints)
    at = progress.sent_index if progress.plan_position is None else progress.plan_position
    i = min(max(int(at), 0), n - 1)
    label = str(plan.labels[i])
    return {
        "fraction": (at + 1) / n,
        "setpoint": i + 1,
        "setpoints": n,
        "segment": label,
        "contour": _draw_contour(label),
        "eta_s": (n - 1 - at) * plan.period_s / progress.target_speed,
        "speed": progress.target_speed,
        "speed_now": progress.speed,
        "late_cycles": progress.late_cycles,
        "decelerating": progress.decelerating,
    }


def execution_doc(result: StreamResult, started_at: float, kind: str) -> dict[str, Any]:
    """The execution summary stored with a finished job (times UNIX s, intervals s)."""
    s = result.stats
    return {
        "stream": kind,
        "reason": result.reason.value,
        "sent": result.sent,
        "last_accepted_index": result.last_accepted_index,
        "decel_sent": result.decel_sent,
        "started_at": started_at,
        "finished_at": time.time(),
        "late_cycles": s.late_cycles,
        "interval_p50_s": s.interval_p50_s,
        "interval_p99_s": s.interval_p99_s,
        "interval_max_s": s.interval_max_s,
        "lateness_max_s": s.lateness_max_s,
        "late_causes": None if s.late_causes is None else dataclasses.asdict(s.late_causes),
    }


class Executor:
    """Owns the driver; runs the jobs handed to it on its own thread.

    :param driver: the arm (not yet connected).
    :param kinematics: the arm's model (plans and validates the move to a plan's start).
    :param settings: returns the current ``[driver]`` settings (re-read on each use: SIGHUP).
    :param board: where job states go.
    :param on_idle: called (on the executor thread) whenever it becomes free for the next job.
    """

    def __init__(
        self,
        driver: Driver,
        kinematics: Kinematics,
        settings: Callable[[], DriverSection],
        board: JobBoard,
        on_idle: Callable[[], None],
    ) -> None:
        self.driver = driver
        self.kinematics = kinematics
        self._settings = settings
        self.board = board
        self._on_idle = on_idle
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._slot: _Slot | None = None
        self._connected = False
        self._prepared = False
        self._streaming = False
        self._last_error = ""
        self._next_attempt = 0.0
        self._death: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="tracecell-executor")

    # -- control (any thread) -----------------------------------------------------------------

    def start(self) -> None:
        """Start the executor thread (it connects to the arm right away)."""
        self._thread.start()

    @property
    def alive(self) -> bool:
        """The thread was started and has not died (False once :attr:`death` is set)."""
        return self._death is None and (self._thread.is_alive() or self._thread.ident is None)

    @property
    def death(self) -> BaseException | None:
        """What ended the thread, or None while it runs (or after a clean :meth:`close`)."""
        return self._death

    @property
    def idle(self) -> bool:
        """No job handed over (a new one may be offered)."""
        with self._lock:
            return self._slot is None

    @property
    def current(self) -> str | None:
        """Id of the job handed over (ready, waiting for the arm, or running), or None."""
        with self._lock:
            return None if self._slot is None else self._slot.plan.job_id

    def offer(self, plan: PlannedJob) -> bool:
        """Hand over a ready job if idle; returns whether it was taken."""
        with self._lock:
            if self._slot is not None or self._closing.is_set():
                return False
            self._slot = _Slot(plan, threading.Event())
        self._wake.set()
        return True

    def cancel(self, job_id: str, interrupt: bool = False) -> bool:
        """Stop ``job_id`` in a controlled way (``interrupt``: a daemon stop, not a user cancel)."""
        with self._lock:
            slot = self._slot
            if slot is None or slot.plan.job_id != job_id:
                return False
            slot.interrupt = interrupt
            slot.cancel.set()
        self._wake.set()
        return True

    def set_speed(self, job_id: str, fraction: float) -> bool:
        """Speed override of running job ``job_id`` (``fraction`` of its planned speed, 0.1-1);
        False if it is not the job streaming its plan right now."""
        with self._lock:
            slot = self._slot
            if slot is None or slot.plan.job_id != job_id or not slot.streaming_plan:
                return False
        return self.driver.set_speed(fraction)

    def close(self) -> None:
        """Stop the thread (a running job is stopped as interrupted first), disconnect the arm."""
        current = self.current
        self._closing.set()
        if current is not None:
            self.cancel(current, interrupt=True)
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join()
        self.driver.disconnect()

    def join(self, timeout_s: float) -> bool:
        """Wait until no job is handed over; True if idle within ``timeout_s`` (s)."""
        deadline = time.monotonic() + timeout_s
        while not self.idle:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.05)
        return True

    def robot_status(self) -> dict[str, Any]:
        """For the heartbeat: ``state`` (disconnected, connected, ready, running, fault), error, joints."""
        state = self.driver.state
        if not self._connected:
            name = "disconnected"
        elif state.emergency_stop or state.protective_stop or state.has_error:
            name = "fault"
        elif self._streaming:
            name = "running"
        elif self._prepared:
            name = "ready"
        else:
            name = "connected"
        doc: dict[str, Any] = {"state": name, "joints_rad": [float(v) for v in state.joints_rad]}
        if self._last_error:
            doc["error"] = self._last_error
        return doc

    # -- executor thread --------------------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:
            self._death = exc
            log.critical("the executor thread died: %s: %s", type(exc).__name__, exc, exc_info=True)
            with self._lock:
                slot, self._slot = self._slot, None
            if slot is not None:
                try:
                    self._fail_quietly(slot.plan.job_id, f"the executor died: {type(exc).__name__}: {exc}",
                                       ErrorCode.INTERNAL_ERROR)
                except Exception:  # the daemon exits on the death anyway; a restart recovers the job
                    log.exception("job %s: could not be failed", slot.plan.job_id)

    def _loop(self) -> None:
        while not self._closing.is_set():
            with self._lock:
                slot = self._slot
            if slot is None:
                self._check_health()
                self._wake.wait(_IDLE_CHECK_S)
                self._wake.clear()
                continue
            try:
                self._execute(slot)
            except (DriverError, StoreError) as exc:
                log.exception("executing job %s failed: %s", slot.plan.job_id, exc)
                self._fail_quietly(slot.plan.job_id, f"{type(exc).__name__}: {exc}")
                self._reset(str(exc))
            except Exception as exc:  # a bug: stop the arm, fail the job, carry on
                log.exception("job %s: internal error in the executor: %s", slot.plan.job_id, exc)
                self._reset(f"internal error: {type(exc).__name__}: {exc}")  # a running stream decelerates first
                self._fail_quietly(slot.plan.job_id, f"internal error in the executor: {type(exc).__name__}: {exc}",
                                   ErrorCode.INTERNAL_ERROR)
            with self._lock:
                self._slot = None
            if not self._closing.is_set():
                self._on_idle()

    def _check_health(self) -> None:
        if not self._prepared:
            self._ready(threading.Event(), blocking=False)
        elif time.monotonic() - self.driver.state.received_at > _STALE_STATUS_S:
            self._reset("the robot's status stream went silent")

    def _reset(self, reason: str) -> None:
        log.warning("resetting the arm connection: %s", reason)
        self._last_error = reason
        self._prepared = False
        self._connected = False
        self.driver.disconnect()

    def _ensure_ready(self, cancel: threading.Event) -> bool:
        """Ready with a live status stream (a connection lost while idle is re-opened first)."""
        while self._ready(cancel):
            if time.monotonic() - self.driver.state.received_at <= _FRESH_STATUS_S:
                return True
            self._reset("the robot's status is stale")
        return False

    def _ready(self, cancel: threading.Event, blocking: bool = True) -> bool:
        """Connect and prepare the arm; retries while ``blocking`` until cancelled or closing."""
        while not (self._prepared or cancel.is_set() or self._closing.is_set()):
            wait = self._next_attempt - time.monotonic()
            if wait > 0:
                if not blocking:
                    return False
                self._wake.wait(wait)
                self._wake.clear()
                continue
            try:
                if not self._connected:
                    self.driver.connect()
                    self._connected = True
                self.driver.prepare()
                self._prepared = True
                self._last_error = ""
                log.info("arm ready")
            except DriverError as exc:
                self._last_error = f"{type(exc).__name__}: {exc}"
                log.warning("arm not ready (%s); retrying in %.1f s", self._last_error, self._settings().reconnect_period_s)
                self._next_attempt = time.monotonic() + self._settings().reconnect_period_s
                if self._connected:
                    self._reset(self._last_error)
                if not blocking:
                    return False
        return self._prepared

    def _execute(self, slot: _Slot) -> None:
        plan = slot.plan
        job_id = plan.job_id
        # confirm the arm right before each job (an idle connection may have died unnoticed):
        # an arm that is gone or faulted keeps the job ready instead of failing it
        self._prepared = False
        if not self._ensure_ready(slot.cancel) or slot.cancel.is_set():
            self._finish_unstarted(slot)
            return
        try:
            record = self.board.transition(job_id, JobState.RUNNING)
        except StoreError as exc:
            log.info("job %s not started: %s", job_id, exc)
            return
        started_at = time.time()
        move = self._reposition(plan)
        if move is not None and not move.passed:
            log.error("job %s: %s; nothing is sent", job_id, move.message())
            self.board.transition(
                job_id, JobState.FAILED, execution={"stream": "reposition", "reposition": move.to_dict()},
                error={"error": ErrorCode.REPOSITION_FAILED.value, "message": move.message()},
            )
            return
        self._streaming = True
        try:
            result, kind = None, "reposition"
            if move is not None:
                result = self.driver.stream(move.q, plan.period_s, cancel=slot.cancel)
            if result is None or result.reason is StopReason.COMPLETED:
                kind = "plan"
                if result is not None:
                    self._wait_at_rest()  # the controller may still be executing the move's tail
                slot.streaming_plan = True
                result = self.driver.stream(
                    plan.setpoints,
                    plan.period_s,
                    on_progress=lambda p: self.board.progress(record, progress_doc(plan, p)),
                    cancel=slot.cancel,
                )
        finally:
            self._streaming = slot.streaming_plan = False
        execution = execution_doc(result, started_at, kind)
        if move is not None:
            execution["reposition"] = move.to_dict()
        if result.reason is StopReason.COMPLETED:
            self.board.transition(job_id, JobState.DONE, execution=execution)
        elif result.reason is StopReason.CANCELLED:
            state = JobState.INTERRUPTED if slot.interrupt else JobState.CANCELLED
            error = {"error": ErrorCode.SHUTTING_DOWN.value, "message": "stopped by the daemon's shutdown"} if slot.interrupt else None
            self.board.transition(job_id, state, execution=execution, error=error)
        else:
            message = str(result.error) if result.error is not None else result.reason.value
            self.board.transition(
                job_id, JobState.FAILED, execution=execution, error={"error": result.reason.value, "message": message}
            )
            self._reset(f"{result.reason.value}: {message}")

    def _fail_quietly(self, job_id: str, message: str, code: ErrorCode = ErrorCode.EXECUTOR_ERROR) -> None:
        try:
            self.board.transition(job_id, JobState.FAILED, error={"error": code.value, "message": message})
        except StoreError as exc:
            log.info("job %s: %s", job_id, exc)

    def _finish_unstarted(self, slot: _Slot) -> None:
        """A job that never started: back to the queue on a daemon stop, else cancelled."""
        state = JobState.QUEUED if slot.interrupt or self._closing.is_set() else JobState.CANCELLED
        try:
            self.board.transition(slot.plan.job_id, state)
        except StoreError as exc:
            log.info("job %s: %s", slot.plan.job_id, exc)

    def _reposition(self, plan: PlannedJob) -> Reposition | None:
        """The validated move from where the arm is at rest to the plan's first setpoint
        (None: already there, within ``driver.reposition_tolerance_rad``)."""
        here = self._wait_at_rest()
        target = plan.setpoints[0]
        offset = float(np.max(np.abs(here - target)))
        if offset <= self._settings().reposition_tolerance_rad:
            return None
        log.info("planning the move to the plan's start (max joint offset %.3f rad)", offset)
        return plan_reposition(self.kinematics, plan.work_plane, plan.trajectory_params, here, target,
                               self._settings().reposition_speed_fraction)

    def _wait_at_rest(self) -> np.ndarray:
        """Where the arm is at rest, rad, from two status packets received after this call.

        The latest status may predate :meth:`Driver.prepare` (which stops whatever the controller
        still executes, e.g. the buffered tail of the previous stream) and an actual position
        trails the commanded one while the arm moves, so neither is a safe start for a move: the
        first setpoint is checked by the controller against where it really is. At rest means
        both packets' actual positions agree and, where the controller reports its commanded
        position, it agrees with the actual one, each within ``reposition_tolerance_rad``.
        Returns the commanded position when reported (the controller's reference for the next
        target), else the actual one. Raises StatusSilentError if no packet arrives for
        ``_STALE_STATUS_S``, DriverError if the arm is not seen at rest within ``_SETTLE_TIMEOUT_S``.
        """
        tolerance = self._settings().reposition_tolerance_rad
        since = time.monotonic()
        deadline = since + _SETTLE_TIMEOUT_S
        previous: RobotState | None = None
        while True:
            state = self.driver.state
            if state.received_at > since and (previous is None or state.received_at > previous.received_at):
                if previous is not None and _at_rest(previous, state, tolerance):
                    reference = state.joints_rad if state.commanded_joints_rad is None else state.commanded_joints_rad
                    return np.asarray(reference, dtype=float)
                previous = state
            now = time.monotonic()
            if now - max(state.received_at, since) > _STALE_STATUS_S:
                raise StatusSilentError(now - state.received_at)
            if now > deadline:
                raise DriverError(f"the arm was not seen at rest within {_SETTLE_TIMEOUT_S:.1f} s")
            time.sleep(_SETTLE_POLL_S)


def _at_rest(before: RobotState, after: RobotState, tolerance_rad: float) -> bool:
    """Two successive states (rad) show the arm still: actual unchanged, commanded reached."""
    if np.max(np.abs(after.joints_rad - before.joints_rad)) > tolerance_rad:
        return False
    commanded = after.commanded_joints_rad
    return commanded is None or bool(np.max(np.abs(commanded - after.joints_rad)) <= tolerance_rad)
