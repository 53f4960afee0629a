"""A TCP connection with a reader thread that decodes back-to-back JSON objects."""

from __future__ import annotations

import logging
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from drivers.errors import ConnectionLostError, DriverError, ProtocolError
from drivers.framing import JsonStreamDecoder
from drivers.realtime import set_thread_realtime

log = logging.getLogger(__name__)

_RECV_BYTES = 65536


class JsonConnection:
    """Connects to ``host:port`` and calls ``on_object(obj, received_at)`` for each object read.

    :param name: for logs and errors ("command", "status").
    :param io_timeout_s: send timeout, s (also the reader's wake-up interval).
    :param on_object: called on the reader thread; ``received_at`` is ``time.monotonic()``, s.
    :param on_failure: called once on the reader thread when the connection fails or closes.
    :param realtime_priority: SCHED_FIFO priority of the reader thread (None: normal).
    """

    def __init__(
        self,
        name: str,
        host: str,
        port: int,
        connect_timeout_s: float,
        io_timeout_s: float,
        on_object: Callable[[dict[str, Any], float], None],
        on_failure: Callable[[DriverError], None],
        realtime_priority: int | None = None,
    ) -> None:
        self.name = name
        self._realtime_priority = realtime_priority
        self._address = (host, port)
        self._connect_timeout_s = connect_timeout_s
        self._io_timeout_s = io_timeout_s
        self._on_object = on_object
        self._on_failure = on_failure
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self.failure: DriverError | None = None

    def open(self) -> None:
        """Connect and start the reader thread; raises ConnectionLostError if it cannot connect."""
        try:
            sock = socket.create_connection(self._address, timeout=self._connect_timeout_s)
        except OSError as exc:
            raise ConnectionLostError(f"cannot connect {self.name} channel to {self._address}: {exc}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(self._io_timeout_s)
        self._sock = sock
        self._closing.clear()
        self.failure = None
        self._thread = threading.Thread(target=self._read_loop, name=f"jaka-{self.name}-reader", daemon=True)
        self._thread.start()

    def send(self, data: bytes) -> None:
        """Send all of ``data``; raises ConnectionLostError on failure."""
        sock = self._sock
        if sock is None or self.failure is not None:
            raise self.failure or ConnectionLostError(f"{self.name} channel not connected")
        try:
            sock.sendall(data)
        except OSError as exc:
            raise ConnectionLostError(f"{self.name} channel send failed: {exc}") from exc

    def close(self) -> None:
        """Close the socket and join the reader thread (idempotent)."""
        self._closing.set()
        sock, self._sock = self._sock, None
        if sock is not None:
            try:
                sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass  # already disconnected by the peer
            sock.close()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _read_loop(self) -> None:
        set_thread_realtime(self._realtime_priority)
        decoder = JsonStreamDecoder()
        sock = self._sock
        assert sock is not None
        try:
            while not self._closing.is_set():
                try:
                    data = sock.recv(_RECV_BYTES)
                except TimeoutError:
                    continue
                if not data:
                    raise ConnectionLostError(f"{self.name} connection closed by the robot")
                now = time.monotonic()
                for obj in decoder.feed(data):
                    self._on_object(obj, now)
        except (OSError, ProtocolError, ConnectionLostError) as exc:
            if self._closing.is_set():
                return
            failure = exc if isinstance(exc, DriverError) else ConnectionLostError(f"{self.name} channel: {exc}")
            log.error("%s channel failed: %s", self.name, failure)
            self.failure = failure
            self._on_failure(failure)
