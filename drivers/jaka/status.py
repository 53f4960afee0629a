"""Parsing of a JAKA status packet (status port, or the data of ``get_data``) into RobotState."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from drivers.base import RobotState
from drivers.errors import DriverError, ProtocolError
from drivers.jaka.connection import JsonConnection
from drivers.jaka.protocol import joints_from_wire, parse_flag

log = logging.getLogger(__name__)


def state_from_status(packet: Mapping[str, Any], received_at: float, in_servo: bool) -> RobotState:
    """The RobotState a status packet describes.

    :param packet: the decoded JSON object.
    :param received_at: ``time.monotonic()`` when it arrived, s.
    :param in_servo: servo mode as last confirmed by the driver (the packet does not carry it).
    """
    if "joint_actual_position" not in packet:
        raise ProtocolError("status packet without joint_actual_position")
    commanded = packet.get("joint_position")
    return RobotState(
        joints_rad=joints_from_wire(packet["joint_actual_position"]),
        commanded_joints_rad=None if commanded is None else joints_from_wire(commanded),
        powered=parse_flag(packet.get("powered_on", 0)),
        enabled=parse_flag(packet.get("enabled", False)),
        in_servo=in_servo,
        error_code=str(packet.get("errcode", "0x0")),
        error_msg=str(packet.get("errmsg", "")),
        protective_stop=parse_flag(packet.get("protective_stop", 0)),
        emergency_stop=parse_flag(packet.get("emergency_stop", 0)),
        received_at=received_at,
    )


class StatusChannel:
    """The status stream (port 10000): keeps the latest RobotState.

    :param in_servo: callable giving the driver's confirmed servo mode (copied into each state).
    :param realtime_priority: SCHED_FIFO priority of the reader thread (None: normal).
    """

    def __init__(
        self,
        host: str,
        port: int,
        connect_timeout_s: float,
        io_timeout_s: float,
        in_servo: Callable[[], bool],
        n_joints: int,
        realtime_priority: int | None = None,
    ) -> None:
        self._conn = JsonConnection(
            "status", host, port, connect_timeout_s, io_timeout_s, self._on_packet, self._on_failure,
            realtime_priority,
        )
        self._in_servo = in_servo
        self._fresh = threading.Condition()
        self._state = RobotState(joints_rad=np.zeros(n_joints))
        self.packets = 0

    @property
    def failure(self) -> DriverError | None:
        """Why the stream failed, if it did."""
        return self._conn.failure

    @property
    def state(self) -> RobotState:
        """Latest state (``received_at`` 0.0 until the first packet)."""
        return self._state

    def open(self) -> None:
        """Connect (raises ConnectionLostError)."""
        self._conn.open()

    def close(self) -> None:
        """Disconnect and join the reader."""
        self._conn.close()

    def wait_packet(self, after: float, timeout_s: float) -> bool:
        """Wait for a packet received after ``after`` (monotonic s); False on timeout/failure."""
        deadline = time.monotonic() + timeout_s
        with self._fresh:
            while self._state.received_at <= after:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self.failure is not None:
                    return False
                self._fresh.wait(remaining)
        return True

    def refresh_servo(self) -> None:
        """Copy the driver's servo flag into the latest state now."""
        self._state = replace(self._state, in_servo=self._in_servo())

    def _on_packet(self, packet: dict[str, Any], received_at: float) -> None:
        try:
            state = state_from_status(packet, received_at, self._in_servo())
        except ProtocolError as exc:
            log.warning("ignoring malformed status packet: %s", exc)
            return
        with self._fresh:
            self._state = state
            self.packets += 1
            self._fresh.notify_all()

    def _on_failure(self, _failure: DriverError) -> None:
        with self._fresh:
            self._fresh.notify_all()
