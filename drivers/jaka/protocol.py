"""JAKA TCP protocol details on the client side: request encoding, units, value forms.

This module is the only place where radians become degrees (requests) and degrees become radians
(replies, status). Joint values are sent with :data:`WIRE_DECIMALS` decimals of a degree.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from drivers.errors import ProtocolError, command_error

COMMAND_PORT = 10001
STATUS_PORT = 10000

#: Decimals of a degree sent for joint values (resolution 1e-6 deg ~ 1.7e-8 rad).
WIRE_DECIMALS = 6
#: Largest rounding error of a joint value on the wire, rad.
WIRE_QUANTUM_RAD = math.radians(0.5 * 10.0**-WIRE_DECIMALS)

_TRUE_WORDS = {"powered_on", "robot_enabled", "true", "1", "on", "enabled"}
_FALSE_WORDS = {"powered_off", "robot_disabled", "false", "0", "off", "disabled"}


def encode_request(cmd_name: str, **args: Any) -> bytes:
    """A request ``{"cmdName": ..., **args}`` as the controller expects it (UTF-8, no terminator)."""
    return json.dumps({"cmdName": cmd_name, **args}, separators=(", ", ": ")).encode()


def wire_rad(joints_rad: np.ndarray) -> np.ndarray:
    """Joint values (rad) rounded to what the wire carries, rad."""
    return np.radians(np.round(np.degrees(joints_rad), WIRE_DECIMALS))


def encode_servo_j(joints_rad: np.ndarray, step_num: int) -> bytes:
    """An absolute ``servo_j`` request for joint values in rad (sent in degrees)."""
    values = ", ".join(f"{v:.{WIRE_DECIMALS}f}" for v in np.degrees(joints_rad))
    return (
        f'{{"cmdName": "servo_j", "relFlag": 0, "jointPosition": [{values}], "stepNum": {step_num}}}'
    ).encode()


def joints_from_wire(value: object, n_joints: int = 6) -> np.ndarray:
    """Joint values received in degrees -> rad; raises ProtocolError on a malformed list."""
    try:
        deg = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProtocolError(f"joint values are not numbers: {value!r}") from exc
    if deg.shape != (n_joints,) or not np.all(np.isfinite(deg)):
        raise ProtocolError(f"expected {n_joints} finite joint values, got {value!r}")
    return np.radians(deg)


def parse_flag(value: object) -> bool:
    """A state flag in any form controllers use: "powered_on"/"robot_enabled"..., 1/0, true/false."""
    if isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        return value != 0
    if isinstance(value, str):
        word = value.strip().lower()
        if word in _TRUE_WORDS:
            return True
        if word in _FALSE_WORDS:
            return False
    raise ProtocolError(f"unrecognised state flag {value!r}")


def check_reply(cmd_name: str, reply: Mapping[str, Any]) -> None:
    """Raise the specific RobotCommandError if ``reply`` carries a non-"0" ``errorCode``."""
    if "errorCode" not in reply:
        raise ProtocolError(f"reply to {cmd_name} has no errorCode: {dict(reply)!r}")
    code = str(reply["errorCode"])
    if code != "0":
        raise command_error(cmd_name, code, str(reply.get("errorMsg", "")))
