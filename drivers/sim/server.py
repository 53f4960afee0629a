"""The simulated JAKA arm as real TCP servers: commands (10001) and status stream (10000).

One command client at a time: a newer connection replaces the older one (the older socket is
closed), as the protocol reference (docs/jaka-tcp-protocol.md) allows. Any number of status clients.
"""

from __future__ import annotations

import logging
import queue
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from drivers.clock import PeriodicClock
from drivers.errors import ProtocolError
from drivers.framing import JsonStreamDecoder
from drivers.limits import ArmLimits
from drivers.sim.encoding import encode_reply, encode_status
from drivers.sim.model import ArmModel, Outcome, PoseFn, RecordedSetpoint
from drivers.sim.options import SimFaults, SimVariant

log = logging.getLogger(__name__)

_POLL_S = 0.1  # wake-up interval of accept/recv loops (close() latency)
_CLOSE = object()


class _CommandSession:
    """One command client: a reader/dispatcher thread and a writer thread (reply delays, splits)."""

    def __init__(self, sock: socket.socket, peer: Any, model: ArmModel, on_drop: Callable[[], None]) -> None:
        self._sock = sock
        self._peer = peer
        self._model = model
        self._on_drop = on_drop
        self._closing = threading.Event()
        self._replies: queue.Queue[object] = queue.Queue()
        self._reader = threading.Thread(target=self._read_loop, name="sim-command-reader", daemon=True)
        self._writer = threading.Thread(target=self._write_loop, name="sim-command-writer", daemon=True)

    def start(self) -> None:
        self._reader.start()
        self._writer.start()

    @property
    def connected(self) -> bool:
        """The client is still connected (the reader runs until it disconnects or is closed)."""
        return self._reader.is_alive()

    def close(self) -> None:
        """Close the socket, join both threads."""
        self._closing.set()
        self._replies.put(_CLOSE)
        _shutdown(self._sock)
        for thread in (self._reader, self._writer):
            if thread is not threading.current_thread():
                thread.join()
        self._sock.close()

    def _read_loop(self) -> None:
        decoder = JsonStreamDecoder()
        servo_logged = 0
        while not self._closing.is_set():
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not data:
                log.info("command client %s disconnected", self._peer)
                break
            received = time.monotonic()
            try:
                requests = decoder.feed(data)
            except ProtocolError as exc:
                log.error("closing command connection %s: %s", self._peer, exc)
                break
            for request in requests:
                name = request.get("cmdName")
                if name == "servo_j":
                    servo_logged += 1
                    log.debug("servo_j %s", request.get("jointPosition"))
                else:
                    log.info("request %s", request)
                outcome = self._model.handle(request)
                self._replies.put((received + self._model.faults.reply_delay_s, self._encode(name, outcome), outcome))
                if outcome.close_after:
                    self._replies.put(_CLOSE)
                    return
        self._replies.put(_CLOSE)

    def _encode(self, name: Any, outcome: Outcome) -> bytes:
        cmd = name if isinstance(name, str) else None
        if outcome.refusal is None:
            return encode_reply("0", "", cmd, outcome.data)
        if self._model.variant.omit_cmd_name_in_errors:
            cmd = None
        return encode_reply(outcome.refusal.code, outcome.refusal.msg, cmd)

    def _write_loop(self) -> None:
        variant = self._model.variant
        drop_status = False
        while True:
            item = self._replies.get()
            if item is _CLOSE:
                break
            due, data, outcome = item  # type: ignore[misc]
            delay = due - time.monotonic()
            if delay > 0 and self._closing.wait(delay):
                break
            batch = [data]
            closing = outcome.close_after
            drop_status = outcome.drop_status
            if variant.reply_write == "coalesced" and not closing:
                time.sleep(variant.coalesce_window_s)
                while not closing:
                    try:
                        more = self._replies.get_nowait()
                    except queue.Empty:
                        break
                    if more is _CLOSE:
                        closing = True
                        break
                    batch.append(more[1])  # type: ignore[index]
                    closing = more[2].close_after  # type: ignore[index]
                    drop_status = more[2].drop_status  # type: ignore[index]
            if not self._send(b"".join(batch)) or closing:
                break
        _shutdown(self._sock)
        if drop_status and not self._closing.is_set():
            self._on_drop()

    def _send(self, data: bytes) -> bool:
        try:
            if self._model.variant.reply_write == "bytewise":
                for i in range(len(data)):
                    self._sock.sendall(data[i:i + 1])
                    time.sleep(0)
            else:
                self._sock.sendall(data)
        except OSError as exc:
            log.info("command client %s: send failed: %s", self._peer, exc)
            return False
        return True


class SimulatedArm:
    """A simulated JAKA controller listening on real TCP ports.

    :param limits: the arm's joint limits.
    :param host: address to bind (127.0.0.1 unless you mean to expose it).
    :param command_port: request port; 0 picks a free port (see :attr:`command_port`).
    :param status_port: status stream port; 0 picks a free port.
    :param status_period_s: status stream period, s (~0.03 on real controllers).
    :param cycle_s: controller cycle, s.
    :param initial_joints_rad: start position, rad.
    :param power_on_delay_s: time power-on takes, s.
    :param variant: protocol variant switches (mutable, read live).
    :param faults: fault switches (mutable, read live).
    :param record: keep accepted setpoints and requests in memory (tests).
    :param tcp_pose: joints (rad) -> TCP pose [mm, deg] for ``actual_position``; default zeros.
    """

    def __init__(
        self,
        limits: ArmLimits,
        *,
        host: str = "127.0.0.1",
        command_port: int = 0,
        status_port: int = 0,
        status_period_s: float = 0.03,
        cycle_s: float = 0.008,
        initial_joints_rad: np.ndarray | None = None,
        power_on_delay_s: float = 0.0,
        variant: SimVariant | None = None,
        faults: SimFaults | None = None,
        record: bool = True,
        tcp_pose: PoseFn | None = None,
    ) -> None:
        self.variant = variant or SimVariant()
        self.faults = faults or SimFaults()
        self._model = ArmModel(
            limits, cycle_s, initial_joints_rad, self.variant, self.faults, power_on_delay_s, record, tcp_pose
        )
        self.host = host
        self.command_port = command_port
        self.status_port = status_port
        self._status_period_s = status_period_s
        self._closing = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[socket.socket] = []
        self._session: _CommandSession | None = None
        self._session_lock = threading.Lock()
        self._status_clients: list[socket.socket] = []
        self._status_lock = threading.Lock()
        self._started_at = 0.0
        self.status_packets_sent = 0

    # -- lifecycle ----------------------------------------------------------------------------

    def start(self) -> SimulatedArm:
        """Bind both ports and start serving; :attr:`command_port`/:attr:`status_port` are then set."""
        command = self._listen(self.command_port)
        status = self._listen(self.status_port)
        self.command_port = command.getsockname()[1]
        self.status_port = status.getsockname()[1]
        self._started_at = time.monotonic()
        for name, target, args in (
            ("sim-command-accept", self._accept_commands, (command,)),
            ("sim-status-accept", self._accept_status, (status,)),
            ("sim-status-publish", self._publish_status, ()),
            ("sim-controller", self._control_loop, ()),
        ):
            thread = threading.Thread(target=target, args=args, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        log.info(
            "simulated arm listening: command %s:%d, status %s:%d",
            self.host, self.command_port, self.host, self.status_port,
        )
        return self

    def close(self) -> None:
        """Stop serving: close every socket and join every thread (idempotent)."""
        self._closing.set()
        for thread in self._threads:
            thread.join()
        self._threads.clear()
        for listener in self._listeners:
            listener.close()
        self._listeners.clear()
        with self._session_lock:
            session, self._session = self._session, None
        if session is not None:
            session.close()
        self._drop_status_clients()

    def __enter__(self) -> SimulatedArm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- observation (tests) ------------------------------------------------------------------

    @property
    def joints_rad(self) -> np.ndarray:
        """Actual joint position, rad."""
        return self._model.joints_rad

    @property
    def accepted_setpoints(self) -> int:
        """servo_j targets accepted so far."""
        return self._model.accepted_setpoints

    @property
    def ignored_setpoints(self) -> int:
        """servo_j ignored for overspeed (variant ``overspeed="drop"``)."""
        return self._model.ignored_setpoints

    def recorded_setpoints(self) -> list[RecordedSetpoint]:
        """Every accepted servo_j target (time, rad), oldest first (needs ``record=True``)."""
        return self._model.recorded_snapshot()

    def recorded_joints_rad(self) -> np.ndarray:
        """The accepted targets as an (M, n_joints) array, rad."""
        rows = [r.joints_rad for r in self.recorded_setpoints()]
        return np.array(rows).reshape(len(rows), self._model.limits.n_joints)

    def requests(self) -> list[dict[str, Any]]:
        """Every request received, decoded, oldest first (needs ``record=True``)."""
        return self._model.requests_snapshot()

    def status_packet(self) -> dict[str, Any]:
        """The status fields the next packet will carry."""
        return self._model.status_packet()

    # -- threads ------------------------------------------------------------------------------

    def _listen(self, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self.host, port))
            sock.listen(4)
        except OSError:
            sock.close()
            for listener in self._listeners:
                listener.close()
            self._listeners.clear()
            raise
        sock.settimeout(_POLL_S)
        self._listeners.append(sock)
        return sock

    def _accept(self, listener: socket.socket) -> tuple[socket.socket, Any] | None:
        while not self._closing.is_set():
            try:
                sock, peer = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return None
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.settimeout(_POLL_S)
            return sock, peer
        return None

    def _accept_commands(self, listener: socket.socket) -> None:
        while (accepted := self._accept(listener)) is not None:
            sock, peer = accepted
            session = _CommandSession(sock, peer, self._model, self._session_dropped)
            with self._session_lock:
                older, self._session = self._session, session
            if older is not None:
                if older.connected:
                    log.warning("new command client %s replaces the older one", peer)
                older.close()
            log.info("command client %s connected", peer)
            session.start()

    def _session_dropped(self) -> None:
        """A drop fault closed the command connection: close the status connections too.

        The dead session itself is joined when a new client replaces it or on :meth:`close`.
        """
        self._drop_status_clients()

    def _accept_status(self, listener: socket.socket) -> None:
        while (accepted := self._accept(listener)) is not None:
            sock, peer = accepted
            log.info("status client %s connected", peer)
            with self._status_lock:
                self._status_clients.append(sock)

    def _drop_status_clients(self) -> None:
        with self._status_lock:
            clients, self._status_clients = self._status_clients, []
        for sock in clients:
            _shutdown(sock)
            sock.close()

    def _publish_status(self) -> None:
        clock = PeriodicClock(self._status_period_s)
        while not self._closing.is_set():
            clock.wait()
            if self._status_stalled():
                continue
            packet = encode_status(self._model.status_packet())
            with self._status_lock:
                clients = list(self._status_clients)
            for sock in clients:
                try:
                    sock.sendall(packet)
                except OSError as exc:
                    log.info("status client dropped: %s", exc)
                    with self._status_lock:
                        if sock in self._status_clients:
                            self._status_clients.remove(sock)
                    sock.close()
            self.status_packets_sent += 1

    def _status_stalled(self) -> bool:
        at = self.faults.status_stall_at_s
        return self._model.status_stalled or (at is not None and time.monotonic() - self._started_at >= at)

    def _control_loop(self) -> None:
        clock = PeriodicClock(self._model.cycle_s)
        while not self._closing.is_set():
            clock.wait()
            self._model.tick()


def _shutdown(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass  # not connected any more
