"""The daemon's handle on the stream process: a :class:`~drivers.base.Driver` whose JAKA driver
and real-time send loop run in a process of their own (:mod:`drivers.stream_host`).

Why a process: a thread of the daemon cannot run Python while another thread of the daemon holds
the interpreter lock (building a large reply, parsing a big submission, a garbage collection),
whatever its scheduling priority; a process has its own interpreter lock, memory and CPU time.

What crosses (messages: :mod:`drivers.stream_messages`): commands down, one at a time from the
caller's thread; the whole setpoint array before a stream starts; a cancel at any time. Reports
up, read by this object's reader thread: the arm's state (the :attr:`state` the executor and the
heartbeat see), progress (handed to ``on_progress`` on the caller's thread), replies, outcomes.

Faults of the process itself end the stream with a specific reason (the arm then holds its last
target: the controller executes no new setpoint, as the real one when servo commands stop):

- it exits (``kill -9``, a crash such as SIGSEGV): the report pipe reaches EOF at once ->
  ``stream_process_died`` (:class:`~drivers.errors.StreamProcessDiedError`, says how it ended);
- it stops reporting, not even its liveness beat (every 0.1 s) for ``silence_timeout_s``, with
  nothing waiting in the pipe (so a daemon that was itself busy is not mistaken for it): it is
  killed -> ``stream_process_hung`` (:class:`~drivers.errors.StreamProcessHungError`).

Either way the next :meth:`connect` starts a fresh process. The daemon's own death is handled on
the other side: the stream process stops the arm in a controlled way and exits.
"""

from __future__ import annotations

import itertools
import logging
import os
import queue
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable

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
from drivers.errors import NotReadyError, StreamProcessDiedError, StreamProcessError, StreamProcessHungError
from drivers.jaka import JakaConfig
from drivers.limits import ArmLimits
from drivers.stream_messages import (
    Cancel,
    Command,
    Configure,
    Connect,
    Disconnect,
    Exit,
    FrameReader,
    Hello,
    Outcome,
    Prepare,
    ProgressReport,
    Reply,
    SetSpeed,
    StateReport,
    Stop,
    StreamOrder,
    frame,
    write_all,
)

log = logging.getLogger(__name__)

#: How often a waiting caller looks at its cancel token and the process's liveness, s.
_POLL_S = 0.02
#: Longest wait for a process to exit after Exit, s (then it is killed).
_EXIT_TIMEOUT_S = 10.0
_GONE = object()


def describe_exit(returncode: int | None) -> str:
    """How a process ended, in words (``killed by signal SIGKILL``, ``exit code 1``)."""
    if returncode is None:
        return "still running"
    if returncode < 0:
        try:
            return f"killed by signal {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit code {returncode}"


class _Child:
    """One stream process: the process, both pipe ends this side keeps, its reader thread."""

    def __init__(self, owner: ProcessDriver) -> None:
        command_r, command_w = os.pipe()
        report_r, report_w = os.pipe()
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "drivers.stream_host", "--command-fd", str(command_r),
                 "--report-fd", str(report_w)],
                pass_fds=(command_r, report_w), stdin=subprocess.DEVNULL, env=env, start_new_session=True,
            )
        except OSError:
            for fd in (command_r, command_w, report_r, report_w):
                os.close(fd)
            raise
        os.close(command_r)
        os.close(report_w)
        os.set_blocking(command_w, False)
        self.command_fd = command_w
        self.report_fd = report_r
        self.inbox: queue.SimpleQueue[object] = queue.SimpleQueue()
        self.gone = threading.Event()
        self.last_report_at = time.monotonic()
        self._owner = owner
        self._reader = threading.Thread(target=self._read, name="tracecell-stream-reports", daemon=True)
        self._reader.start()

    @property
    def pid(self) -> int:
        """The process id."""
        return self.process.pid

    def _read(self) -> None:
        reader = FrameReader(self.report_fd)
        while True:
            try:
                message = reader.read()
            except Exception as exc:  # noqa: BLE001  (a garbled pipe is a dead process to us)
                log.error("stream process %d: unreadable report (%s)", self.pid, exc)
                message = None
            if message is None:
                self.gone.set()
                self.inbox.put(_GONE)
                return
            self.last_report_at = time.monotonic()
            if isinstance(message, StateReport):
                self._owner._state = message.state
            else:
                self.inbox.put(message)

    def reports_waiting(self) -> bool:
        """Bytes are waiting in the report pipe (the reader thread has not caught up yet)."""
        try:
            readable, _, _ = select.select([self.report_fd], [], [], 0)
        except (OSError, ValueError):
            return False
        return bool(readable)

    def kill(self) -> None:
        """SIGKILL (works on a stopped process too) and reap."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()

    def close(self) -> None:
        """Reap the (ended) process, join the reader, close the pipe ends."""
        self.process.wait()
        self._reader.join()
        os.close(self.command_fd)
        os.close(self.report_fd)


class ProcessDriver(Driver):
    """A JAKA driver in a stream process of its own.

    :param limits: the arm's limits (pre-send check and stop profile, in the stream process).
    :param config: the JAKA connection and timing settings.
    :param silence_timeout_s: a stream process silent this long is hung (killed), s.
    :param start_timeout_s: longest wait for a new stream process to come up, s.
    :param log_level: logging level of the stream process.
    """

    def __init__(
        self,
        limits: ArmLimits,
        config: JakaConfig,
        silence_timeout_s: float = 1.0,
        start_timeout_s: float = 30.0,
        log_level: int = logging.INFO,
    ) -> None:
        self.limits = limits
        self.config = config
        self.silence_timeout_s = silence_timeout_s
        self.start_timeout_s = start_timeout_s
        self._log_level = log_level
        self._child: _Child | None = None
        self._state = RobotState(joints_rad=np.zeros(limits.n_joints))
        self._seq = itertools.count(1)
        self._lock = threading.Lock()  # one command or stream at a time
        self._send_lock = threading.Lock()  # one writer of the command pipe at a time
        self._streaming: int | None = None  # seq of the running stream
        self._connected = False
        self.memory_lock = "none"
        self.scheduling = "not started"

    # -- Driver interface ---------------------------------------------------------------------

    @property
    def state(self) -> RobotState:
        """The arm's latest state as the stream process last reported it (joints rad)."""
        return self._state

    @property
    def pid(self) -> int | None:
        """The stream process's pid while one runs, else None."""
        child = self._child
        return None if child is None or child.gone.is_set() else child.pid

    def connect(self) -> None:
        """Start a stream process if none runs, then open the arm's connections in it."""
        with self._lock:
            self._ensure_child()
            self._call(Connect(next(self._seq)))
            self._connected = True

    def prepare(self) -> None:
        """Power on, enable, enter servo mode (in the stream process); each confirmed."""
        with self._lock:
            self._require_connected()
            self._call(Prepare(next(self._seq)))

    def stream(
        self,
        setpoints: Setpoints,
        period_s: float = DEFAULT_PERIOD_S,
        on_progress: ProgressCallback | None = None,
        cancel: CancelToken | None = None,
    ) -> StreamResult:
        """Send the whole (N, n_joints) array (rad) to the stream process, which streams it one
        every ``period_s`` s (see :meth:`JakaDriver.stream`); block until it ends.

        Progress arrives on this thread; ``cancel`` is passed on (the stream decelerates to rest).
        A lazy iterable cannot cross processes: ``setpoints`` must be an array (ValueError
        otherwise, also for a wrong shape). The stream process dying or hanging ends the stream
        with ``stream_process_died`` / ``stream_process_hung`` (module docstring).
        """
        if not isinstance(setpoints, np.ndarray):
            raise ValueError("the stream process takes an (N, n_joints) setpoint array, not an iterable")
        q = np.ascontiguousarray(setpoints, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.limits.n_joints:
            raise ValueError(f"setpoints must have shape (N, {self.limits.n_joints}), got {q.shape}")
        with self._lock:
            self._require_connected()
            seq = next(self._seq)
            last: StreamProgress | None = None
            try:
                self._streaming = seq
                self._send(StreamOrder(seq, q, period_s))
                cancelled = False
                while True:
                    if cancel is not None and not cancelled and cancel.is_set():
                        self._send(Cancel(seq))
                        cancelled = True
                    message = self._next_report()
                    if isinstance(message, ProgressReport) and message.seq == seq:
                        last = message.progress
                        _deliver(on_progress, last)
                    elif isinstance(message, Outcome) and message.seq == seq:
                        return message.stream_result()
                    elif isinstance(message, Reply) and message.seq == seq:
                        raise _rebuilt(message)
            except StreamProcessError as exc:
                return self._lost(exc, last)
            finally:
                self._streaming = None

    def set_speed(self, fraction: float) -> bool:
        """Ask the running stream for ``fraction`` (0.1-1) of its planned speed (the stream
        process ramps to it, see :mod:`drivers.time_scale`); False if no stream runs."""
        seq, child = self._streaming, self._child
        if seq is None or child is None or child.gone.is_set():
            return False
        try:
            self._send_to(child, SetSpeed(seq, float(fraction)))
        except StreamProcessError as exc:
            log.warning("cannot change the speed: %s", exc)
            return False
        return True

    def stop(self) -> None:
        """Controlled stop of a running stream (waits for it), then leave servo mode."""
        self._cancel_running()
        with self._lock:
            if self._running():
                self._call(Stop(next(self._seq)))

    def disconnect(self) -> None:
        """Stop a running stream (waits for it), leave servo mode where possible and close the
        arm's connections; the stream process stays up for the next :meth:`connect`."""
        self._cancel_running()
        with self._lock:
            self._connected = False
            if self._running():
                try:
                    self._call(Disconnect(next(self._seq)))
                except StreamProcessError as exc:
                    log.warning("disconnecting: %s", exc)

    def close(self) -> None:
        """Disconnect and end the stream process (killed if it does not exit in time)."""
        with self._lock:
            self._connected = False
            child, self._child = self._child, None
            if child is None:
                return
            if not child.gone.is_set():
                try:
                    self._send_to(child, Exit(next(self._seq)))
                    child.process.wait(_EXIT_TIMEOUT_S)
                except (StreamProcessError, subprocess.TimeoutExpired):
                    log.warning("stream process %d did not exit: killing it", child.pid)
                    child.kill()
            child.close()
            log.info("stream process %d ended (%s)", child.pid, describe_exit(child.process.returncode))

    # -- process -------------------------------------------------------------------------------

    def _cancel_running(self) -> None:
        """Cancel the stream another thread is running, if any (it decelerates to rest)."""
        seq, child = self._streaming, self._child
        if seq is not None and child is not None and not child.gone.is_set():
            try:
                self._send_to(child, Cancel(seq))
            except StreamProcessError as exc:
                log.warning("cannot cancel the stream: %s", exc)

    def _running(self) -> bool:
        return self._child is not None and not self._child.gone.is_set()

    def _require_connected(self) -> None:
        if not self._connected or not self._running():
            raise NotReadyError("not connected: call connect() first")

    def _ensure_child(self) -> None:
        if self._running():
            return
        if self._child is not None:
            self._child.kill()
            self._child.close()
        child = self._child = _Child(self)
        self._send(Configure(self.limits, self.config, self._log_level))
        deadline = time.monotonic() + self.start_timeout_s
        while not isinstance(hello := self._next_report(deadline), Hello):
            pass
        self.memory_lock = hello.memory_lock
        self.scheduling = hello.scheduling
        log.info("stream process %d up (memory locked: %s; threads: %s; the send thread asks for priority %s)",
                 child.pid, hello.memory_lock, hello.scheduling, self.config.realtime_priority)

    def _send(self, command: Configure | Command) -> None:
        assert self._child is not None
        self._send_to(self._child, command)

    def _send_to(self, child: _Child, command: Configure | Command) -> None:
        """Write one command; a process that takes nothing for ``silence_timeout_s`` is hung."""
        try:
            with self._send_lock:
                if write_all(child.command_fd, frame(command), self.silence_timeout_s):
                    return
        except OSError as exc:
            raise self._died(child, f"cannot send {type(command).__name__}: {exc}") from None
        raise self._hung(child, f"it took no {type(command).__name__} for {self.silence_timeout_s:.1f} s")

    def _call(self, command: Command) -> None:
        """Send a command and wait for its reply; raise the error it carries."""
        self._send(command)
        while True:
            message = self._next_report()
            if isinstance(message, Reply) and message.seq == command.seq:
                if message.error is not None:
                    raise _rebuilt(message)
                return

    def _next_report(self, deadline: float | None = None) -> object:
        """The next report for the caller (None after ``_POLL_S`` without one, to let it look at
        its cancel token); raises StreamProcessDiedError / StreamProcessHungError. With a
        ``deadline`` (monotonic s; start-up, before any beat) silence is allowed until then."""
        child = self._child
        assert child is not None
        try:
            message = child.inbox.get(timeout=_POLL_S)
        except queue.Empty:
            now = time.monotonic()
            if deadline is not None:
                if now > deadline:
                    raise self._hung(child, f"it did not start within {self.start_timeout_s:.0f} s") from None
                return None
            silent = now - child.last_report_at
            if silent > self.silence_timeout_s and not child.reports_waiting():
                raise self._hung(child, f"it sent nothing for {silent:.1f} s (stopped or hung)") from None
            return None
        if message is _GONE:
            raise self._died(child, "")
        return message

    def _died(self, child: _Child, detail: str) -> StreamProcessDiedError:
        try:
            child.process.wait(_EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            child.kill()
        how = describe_exit(child.process.returncode)
        self._connected = False
        log.error("stream process %d died (%s)%s", child.pid, how, f": {detail}" if detail else "")
        return StreamProcessDiedError(f"the stream process {child.pid} died ({how})")

    def _hung(self, child: _Child, detail: str) -> StreamProcessHungError:
        child.kill()
        self._connected = False
        log.error("stream process %d hung: %s; killed", child.pid, detail)
        return StreamProcessHungError(f"the stream process {child.pid} hung ({detail}) and was killed")

    def _lost(self, exc: StreamProcessError, last: StreamProgress | None) -> StreamResult:
        """The result of a stream whose process died or hung: counts from its last progress."""
        reason = StopReason.STREAM_PROCESS_HUNG if isinstance(exc, StreamProcessHungError) else StopReason.STREAM_PROCESS_DIED
        sent = 0 if last is None else last.sent_index + 1
        nan = float("nan")
        stats = SendStats(
            sent=sent, interval_p50_s=nan, interval_p99_s=nan, interval_max_s=nan, lateness_max_s=nan,
            late_cycles=0 if last is None else last.late_cycles, late_threshold_s=self.config.late_threshold_s,
        )
        accepted = -1 if last is None else last.accepted_index
        return StreamResult(reason=reason, last_accepted_index=accepted, sent=sent, decel_sent=0, stats=stats, error=exc)


def _rebuilt(reply: Reply) -> Exception:
    assert reply.error is not None
    return reply.error.rebuild()


def _deliver(on_progress: Callable[[StreamProgress], None] | None, progress: StreamProgress) -> None:
    if on_progress is None:
        return
    try:
        on_progress(progress)
    except Exception:
        log.exception("on_progress callback failed")
