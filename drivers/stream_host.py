"""The stream process: hosts the JAKA driver and its real-time send loop, away from the daemon.

Started by :class:`drivers.stream_process.ProcessDriver` as
``python -m drivers.stream_host --command-fd N --report-fd M`` (the two pipe ends it inherits).
It imports only :mod:`drivers` (numpy, ruckig): no Zenoh, no SQLite, no job documents, so
nothing a client does to the daemon can take this interpreter's lock or its CPU time. At start
it freezes what the imports left to the garbage collector, locks its memory
(:func:`~drivers.realtime.lock_memory`) and keeps thread stacks small (locked pages are
resident); every one of its threads runs under SCHED_FIFO where allowed (see :func:`main`): the
send thread at ``JakaConfig.realtime_priority``, the others one below
(:func:`~drivers.realtime.helper_priority`), so none holding the interpreter lock is preempted
by ordinary load while the send thread waits for it, and the send thread preempts them. The
interpreter's switch interval is :data:`~drivers.realtime.GIL_SWITCH_INTERVAL_S` (0.5 ms, not
5 ms): the longest the send thread waits for the lock behind another busy thread of this process.

Threads: the *command reader* reads the command pipe (a :class:`~drivers.stream_messages.Cancel`
or :class:`~drivers.stream_messages.Stop` sets the stream's cancel token at once, even while the
main thread streams; a :class:`~drivers.stream_messages.SetSpeed` asks the stream's
:class:`~drivers.time_scale.TimeScaler` for a new speed: every stream's setpoints are pulled from
one, which gives the plan's own samples unchanged at full speed); the *main* thread runs each command in turn (a stream runs in
:meth:`JakaDriver.stream`, whose send loop is on its own real-time thread and only ever hands
progress to this one through an in-memory queue); the *state reporter* forwards each status
packet, at least every :data:`~drivers.stream_messages.BEAT_S` (the liveness beat).

Reports never wait on the daemon: progress and state are written with one non-blocking atomic
write each and dropped when the pipe is full (both are cumulative: the next one says it all);
only a command's reply and a stream's outcome wait for room, and only after the stream has ended.

The daemon gone (command pipe at EOF, or this process's parent changed — checked every cycle by
the stream's cancel token): a running stream is brought to the controlled stop (deceleration to
rest along the commanded motion), the arm leaves servo mode, the connections close and the
process exits. It never keeps streaming for a dead daemon. SIGTERM and SIGINT are ignored (it
runs in a session of its own, away from a terminal's Ctrl-C): they would cut that stop short.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import logging
import os
import pickle
import queue
import signal
import sys
import threading
import time

from drivers.base import StreamProgress
from drivers.jaka import JakaDriver
from drivers.realtime import (
    GIL_SWITCH_INTERVAL_S,
    describe_scheduling,
    helper_priority,
    lock_memory,
    set_thread_realtime,
)
from drivers.stream_messages import (
    ATOMIC_FRAME_BYTES,
    BEAT_S,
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
    WireError,
    frame,
    write_all,
)
from drivers.time_scale import TimeScaler

log = logging.getLogger(__name__)

#: Stack size of the threads this process starts, bytes (locked memory is resident memory).
_STACK_BYTES = 1 << 20
#: Longest wait for room in the report pipe for a reply or an outcome, s.
_DELIVER_TIMEOUT_S = 10.0


class ReportWriter:
    """The report pipe's writing end, set non-blocking; safe from any thread.

    :param fd: the pipe's writing end.
    :param deliver_timeout_s: longest wait of :meth:`deliver` for room in the pipe, s.
    """

    def __init__(self, fd: int, deliver_timeout_s: float = _DELIVER_TIMEOUT_S) -> None:
        os.set_blocking(fd, False)
        self._fd = fd
        self._deliver_timeout_s = deliver_timeout_s
        self._lock = threading.Lock()
        self._gone = False
        self.dropped = 0

    def offer(self, message: object) -> bool:
        """Write a small message if that needs no waiting at all; False if dropped (pipe full,
        another writer busy, daemon gone). Never blocks."""
        data = frame(message)
        if len(data) > ATOMIC_FRAME_BYTES or self._gone or not self._lock.acquire(blocking=False):
            self.dropped += 1
            return False
        try:
            os.write(self._fd, data)  # at most PIPE_BUF bytes: written whole, or not at all
            return True
        except BlockingIOError:
            self.dropped += 1
            return False
        except OSError:
            self._gone = True
            return False
        finally:
            self._lock.release()

    def deliver(self, message: object) -> bool:
        """Write a message, waiting for room up to ``deliver_timeout_s``; False if it could not."""
        with self._lock:
            if self._gone:
                return False
            try:
                if write_all(self._fd, frame(message), self._deliver_timeout_s):
                    return True
            except OSError:
                self._gone = True
                return False
        log.error("the daemon read no report for %.1f s: %s dropped", self._deliver_timeout_s, type(message).__name__)
        return False


class _StreamToken:
    """Cancel token of one stream: cancelled by the daemon, or the daemon is gone (checked each
    cycle: ``getppid`` changes when the parent dies)."""

    def __init__(self, cancel: threading.Event, parent_pid: int) -> None:
        self._cancel = cancel
        self._parent_pid = parent_pid

    def is_set(self) -> bool:
        """True once the stream must stop."""
        return self._cancel.is_set() or os.getppid() != self._parent_pid


class StreamHost:
    """Serves one daemon's commands with ``driver`` until told to exit or the daemon is gone.

    :param driver: the arm's driver (not connected yet).
    :param commands: the command pipe.
    :param reports: the report pipe.
    :param parent_pid: the daemon's pid.
    """

    def __init__(self, driver: JakaDriver, commands: FrameReader, reports: ReportWriter, parent_pid: int) -> None:
        self._driver = driver
        self._reader = commands
        self._reports = reports
        self._parent_pid = parent_pid
        self._queue: queue.SimpleQueue[Command | None] = queue.SimpleQueue()
        self._cancels: dict[int, threading.Event] = {}
        self._scalers: dict[int, TimeScaler] = {}
        self._early_speeds: dict[int, float] = {}  # asked for before the stream's scaler existed
        self._cancels_lock = threading.Lock()
        self._closing = threading.Event()

    def run(self, memory_lock: str) -> int:
        """Serve; returns the exit code (0)."""
        reader = threading.Thread(target=self._read_commands, name="stream-commands", daemon=True)
        reporter = threading.Thread(target=self._report_state, name="stream-state")
        reader.start()
        reporter.start()
        self._reports.deliver(Hello(os.getpid(), memory_lock, describe_scheduling()))
        try:
            while (command := self._queue.get()) is not None and not isinstance(command, Exit):
                self._execute(command)
            if command is None:
                log.warning("the daemon is gone: stopping the arm and exiting")
        finally:
            self._closing.set()
            self._disconnect_quietly()
            reporter.join()
        return 0

    # -- command reader thread -------------------------------------------------------------------

    def _read_commands(self) -> None:
        while True:
            try:
                message = self._reader.read()
            except (OSError, EOFError, pickle.UnpicklingError) as exc:
                log.error("unreadable command pipe (%s): treating the daemon as gone", exc)
                message = None
            if message is None:
                self._cancel_all()
                self._queue.put(None)
                return
            if isinstance(message, StreamOrder):
                with self._cancels_lock:
                    self._cancels[message.seq] = threading.Event()
            elif isinstance(message, Cancel):
                with self._cancels_lock:
                    event = self._cancels.get(message.seq)
                if event is not None:
                    event.set()
                continue
            elif isinstance(message, SetSpeed):
                with self._cancels_lock:
                    scaler = self._scalers.get(message.seq)
                    if scaler is None and message.seq in self._cancels:
                        self._early_speeds[message.seq] = message.fraction
                if scaler is not None:
                    log.info("stream %d: speed %.0f%% asked", message.seq, 100 * scaler.request(message.fraction))
                continue
            elif isinstance(message, (Stop, Exit)):
                self._cancel_all()
            self._queue.put(message)  # type: ignore[arg-type]

    def _cancel_all(self) -> None:
        with self._cancels_lock:
            for event in self._cancels.values():
                event.set()

    # -- main thread ---------------------------------------------------------------------------

    def _execute(self, command: Command) -> None:
        if isinstance(command, StreamOrder):
            self._stream(command)
            return
        error = None
        try:
            if isinstance(command, Connect):
                self._driver.connect()
            elif isinstance(command, Prepare):
                self._driver.prepare()
            elif isinstance(command, Stop):
                self._driver.stop()
            elif isinstance(command, Disconnect):
                self._driver.disconnect()
        except Exception as exc:  # every failure goes back to the daemon, which decides
            log.warning("%s failed: %s: %s", type(command).__name__, type(exc).__name__, exc)
            error = WireError.of(exc)
        self._reports.deliver(Reply(command.seq, error))

    def _stream(self, order: StreamOrder) -> None:
        scaler = TimeScaler(order.setpoints, self._driver.limits, order.period_s)
        with self._cancels_lock:
            cancel = self._cancels[order.seq]
            self._scalers[order.seq] = scaler
            if order.seq in self._early_speeds:
                scaler.request(self._early_speeds.pop(order.seq))
        token = _StreamToken(cancel, self._parent_pid)

        def post(progress: StreamProgress) -> None:
            timed = dataclasses.replace(
                progress, plan_position=scaler.position, speed=scaler.rate, target_speed=scaler.target
            )
            self._reports.offer(ProgressReport(order.seq, timed))

        try:
            result = self._driver.stream(scaler, order.period_s, on_progress=post, cancel=token)
            report: Outcome | Reply = Outcome(
                order.seq, dataclasses.replace(result, error=None),
                None if result.error is None else WireError.of(result.error),
            )
        except Exception as exc:  # refused before anything was sent (not ready, bad array)
            log.error("stream %d refused: %s: %s", order.seq, type(exc).__name__, exc)
            report = Reply(order.seq, WireError.of(exc))
        finally:
            with self._cancels_lock:
                self._cancels.pop(order.seq, None)
                self._scalers.pop(order.seq, None)
                self._early_speeds.pop(order.seq, None)
        if os.getppid() != self._parent_pid:
            log.warning("the daemon died during stream %d: the arm was brought to rest", order.seq)
        self._reports.deliver(report)

    def _disconnect_quietly(self) -> None:
        try:
            self._driver.disconnect()
        except Exception as exc:  # exiting anyway: the connections close with the process
            log.warning("disconnecting failed: %s", exc)

    # -- state reporter thread -------------------------------------------------------------------

    def _report_state(self) -> None:
        last = -1.0
        while not self._closing.is_set():
            started = time.monotonic()
            fresh = self._driver.wait_state(last, BEAT_S)
            state = self._driver.state
            last = state.received_at
            self._reports.offer(StateReport(state))
            if not fresh:
                self._closing.wait(max(0.0, BEAT_S - (time.monotonic() - started)))


def main(argv: list[str] | None = None) -> int:
    """Entry point: read the configuration, prepare the process, serve."""
    parser = argparse.ArgumentParser(description="tracecell stream process (started by the daemon)")
    parser.add_argument("--command-fd", type=int, required=True)
    parser.add_argument("--report-fd", type=int, required=True)
    args = parser.parse_args(argv)
    parent_pid = os.getppid()
    commands = FrameReader(args.command_fd)
    configure = commands.read()
    if not isinstance(configure, Configure):
        print("stream process: no configuration received", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=configure.log_level, stream=sys.stderr,
        format="%(levelname)s stream[%(process)d] %(name)s: %(message)s",
    )
    # the daemon ends this process (Exit), or its death does: a terminal's Ctrl-C or systemd's stop
    # (which signals every process of the service at once) must not cut a controlled stop short
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    # every thread of this process runs under SCHED_FIFO (threads inherit it from this one): a
    # thread of normal priority holding the interpreter lock could be preempted by ordinary load
    # while the send thread waits for that lock (priority inversion); one below the send thread
    # (which sets its own when a stream starts), so that it preempts them
    set_thread_realtime(helper_priority(configure.config.realtime_priority))
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    threading.stack_size(_STACK_BYTES)
    gc.collect()
    gc.freeze()  # what the imports left is never scanned again
    memory_lock = lock_memory()
    host = StreamHost(JakaDriver(configure.limits, configure.config), commands, ReportWriter(args.report_fd), parent_pid)
    return host.run(memory_lock)


if __name__ == "__main__":
    sys.exit(main())
