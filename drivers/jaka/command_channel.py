"""The command channel (port 10001): requests, replies matched to them, servo_j accounting."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from drivers.errors import CommandTimeoutError, ConnectionLostError, DriverError, RobotCommandError, command_error
from drivers.jaka.connection import JsonConnection
from drivers.jaka.protocol import check_reply, encode_request

log = logging.getLogger(__name__)


@dataclass
class _Pending:
    name: str
    sent_at: float
    waiter: threading.Event | None  # None for servo_j (counted, not awaited)
    reply: dict[str, Any] | None = field(default=None)
    abandoned: bool = False


class CommandChannel:
    """Requests on port 10001.

    Replies come back in request order; each is matched to the oldest pending request with the
    same ``cmdName`` (or to the oldest pending request if ``cmdName`` is missing, as in some
    error replies). A request whose wait timed out stays pending so that its late reply is not
    mistaken for the answer to a newer one.

    :param terminator: bytes appended to each request (``b""`` or ``b"\\n"``).
    :param realtime_priority: SCHED_FIFO priority of the reader thread (None: normal).
    """

    def __init__(
        self,
        host: str,
        port: int,
        connect_timeout_s: float,
        io_timeout_s: float,
        terminator: bytes = b"",
        realtime_priority: int | None = None,
    ) -> None:
        self._conn = JsonConnection(
            "command", host, port, connect_timeout_s, io_timeout_s, self._on_reply, self._on_failure,
            realtime_priority,
        )
        self._terminator = terminator
        self._lock = threading.Condition()
        self._pending: deque[_Pending] = deque()
        self._servo_sent = 0
        self._servo_answered = 0
        self._servo_ok = 0
        self._servo_error: RobotCommandError | None = None

    @property
    def failure(self) -> DriverError | None:
        """Why the connection failed, if it did."""
        return self._conn.failure

    def open(self) -> None:
        """Connect (raises ConnectionLostError)."""
        self._conn.open()

    def close(self) -> None:
        """Disconnect and join the reader."""
        self._conn.close()
        with self._lock:
            self._pending.clear()
            self._lock.notify_all()

    def request(self, cmd_name: str, timeout_s: float, **args: Any) -> dict[str, Any]:
        """Send a request and wait for its reply; returns the reply object.

        Raises the specific RobotCommandError for a non-"0" errorCode, CommandTimeoutError, or
        ConnectionLostError.
        """
        entry = _Pending(cmd_name, time.monotonic(), threading.Event())
        self._send(entry, encode_request(cmd_name, **args))
        assert entry.waiter is not None
        if not entry.waiter.wait(timeout_s):
            with self._lock:
                entry.abandoned = True
            raise CommandTimeoutError(cmd_name, timeout_s)
        if entry.reply is None:
            raise self.failure or ConnectionLostError("command channel closed")
        check_reply(cmd_name, entry.reply)
        return entry.reply

    def begin_servo(self) -> None:
        """Reset the servo_j counters for a new stream."""
        with self._lock:
            self._servo_sent = self._servo_answered = self._servo_ok = 0
            self._servo_error = None

    def send_servo(self, payload: bytes) -> None:
        """Send an encoded servo_j without waiting; its reply is counted by the reader."""
        self._send(_Pending("servo_j", time.monotonic(), None), payload)

    @property
    def servo_ok(self) -> int:
        """servo_j replies with errorCode "0" since :meth:`begin_servo`."""
        return self._servo_ok

    @property
    def servo_error(self) -> RobotCommandError | None:
        """The first refused servo_j since :meth:`begin_servo`."""
        return self._servo_error

    def oldest_servo_age(self, now: float) -> float:
        """Seconds the oldest unanswered servo_j has waited (0.0 if none)."""
        with self._lock:
            for entry in self._pending:
                if entry.waiter is None:
                    return now - entry.sent_at
        return 0.0

    def wait_servo_answered(self, timeout_s: float) -> bool:
        """Wait until every servo_j sent has a reply; False on timeout or failure."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while self._servo_answered < self._servo_sent:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.failure is not None:
                    return False
                self._lock.wait(remaining)
        return True

    def _send(self, entry: _Pending, payload: bytes) -> None:
        with self._lock:
            self._pending.append(entry)
            try:
                self._conn.send(payload + self._terminator)
            except ConnectionLostError:
                self._pending.remove(entry)
                raise
            if entry.waiter is None:
                self._servo_sent += 1

    def _on_reply(self, reply: dict[str, Any], _received_at: float) -> None:
        name = reply.get("cmdName")
        with self._lock:
            index = next(
                (i for i, entry in enumerate(self._pending) if name is None or entry.name == name), None
            )
            if index is None:
                log.warning("reply matches no pending request: %.200r", reply)
                return
            if index:
                log.warning("reply to %s skips %d earlier unanswered request(s)", name, index)
            entry = self._pending[index]
            del self._pending[index]
            if entry.waiter is None:
                self._count_servo(reply)
                self._lock.notify_all()
                return
        if entry.abandoned:
            log.warning("late reply to %s after its timeout: %.200r", entry.name, reply)
        entry.reply = reply
        entry.waiter.set()

    def _count_servo(self, reply: dict[str, Any]) -> None:
        self._servo_answered += 1
        code = str(reply.get("errorCode", ""))
        if code == "0":
            self._servo_ok += 1
        elif self._servo_error is None:
            self._servo_error = command_error("servo_j", code, str(reply.get("errorMsg", "")))
            log.error("robot refused servo_j: %s", self._servo_error)

    def _on_failure(self, _failure: DriverError) -> None:
        with self._lock:
            waiting = [entry.waiter for entry in self._pending if entry.waiter is not None]
            self._pending.clear()
            self._lock.notify_all()
        for waiter in waiting:
            waiter.set()
