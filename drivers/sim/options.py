"""Switches of the simulated arm: protocol variants and injected faults.

Both are plain mutable dataclasses read live by the running simulator, so a test may flip a
switch mid-stream (``arm.faults.reply_delay_s = 1.0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass
class SimVariant:
    """Ways real controllers differ (see docs/jaka-tcp-protocol.md).

    :param state_format: form of ``power`` / ``enable`` in ``get_robot_state`` replies:
        ``"string"`` ("powered_on"/"robot_enabled", as observed), ``"int"`` (1/0), ``"bool"``.
    :param reply_write: ``"whole"`` (one write per reply), ``"bytewise"`` (one write per byte),
        ``"coalesced"`` (replies collected for ``coalesce_window_s`` and written together).
    :param coalesce_window_s: collection window of ``"coalesced"``, s.
    :param overspeed: what a servo_j beyond the speed limit does (unconfirmed on real arms):
        ``"error"`` replies errorCode "2"; ``"drop"`` replies "0" and ignores the target.
    :param omit_cmd_name_in_errors: error replies carry no ``cmdName`` (seen on real arms).

    Requests are accepted with or without a ``\\n`` terminator in every variant.
    """

    state_format: Literal["string", "int", "bool"] = "string"
    reply_write: Literal["whole", "bytewise", "coalesced"] = "whole"
    coalesce_window_s: float = 0.02
    overspeed: Literal["error", "drop"] = "error"
    omit_cmd_name_in_errors: bool = False


@dataclass
class SimFaults:
    """Injected faults; ``None`` / 0 / False = off. Setpoint counts are 1-based totals of accepted servo_j.

    :param drop_after_setpoints: after accepting and answering the N-th servo_j, close the
        command and status connections.
    :param protective_stop_at_setpoint: enter protective stop right after accepting the N-th.
    :param emergency_stop_at_setpoint: enter emergency stop (power lost) after the N-th.
    :param error_at_setpoint: raise a controller error (status ``errcode``) after the N-th.
    :param reply_delay_s: every reply is written this long after its request arrived, s.
    :param status_stall_at_setpoint: stop publishing status after the N-th setpoint.
    :param status_stall_at_s: stop publishing status this long after ``start()``, s.
    :param refuse_power_on: ``power_on`` fails with errorCode "1".
    :param status_lag_cycles: the reported actual position (status ``joint_actual_position`` and
        ``actual_position``, ``get_joint_pos``, ``get_tcp_pos``) is this many controller cycles
        old (at most 250), as from a slow measurement pipeline or a starved controller: while the
        arm moves it trails the commanded ``joint_position``; at rest the two agree again.
    """

    drop_after_setpoints: int | None = None
    protective_stop_at_setpoint: int | None = None
    emergency_stop_at_setpoint: int | None = None
    error_at_setpoint: int | None = None
    reply_delay_s: float = 0.0
    status_stall_at_setpoint: int | None = None
    status_stall_at_s: float | None = None
    refuse_power_on: bool = False
    status_lag_cycles: int = 0
