"""Exceptions raised (or carried in a :class:`~drivers.base.StreamResult`) by every driver.

Catch :class:`DriverError` for all of them. Errors reported by the robot keep the robot's own
``errorMsg`` text in :attr:`RobotCommandError.error_msg`.
"""

from __future__ import annotations


class DriverError(Exception):
    """Base of every driver failure."""


class ProtocolError(DriverError):
    """Bytes from the robot that are not the protocol (malformed JSON, unknown value forms)."""


class ConnectionLostError(DriverError):
    """A TCP connection to the robot closed or failed."""


class CommandTimeoutError(DriverError):
    """No reply to a request within its timeout.

    :param cmd_name: the request's ``cmdName``.
    :param timeout_s: how long the driver waited, seconds.
    """

    def __init__(self, cmd_name: str, timeout_s: float) -> None:
        super().__init__(f"no reply to {cmd_name!r} within {timeout_s:.3f} s")
        self.cmd_name = cmd_name
        self.timeout_s = timeout_s


class StateTimeoutError(DriverError):
    """The robot did not reach a state (powered, enabled, servo mode) within the timeout."""


class NotReadyError(DriverError):
    """The driver is not in the state an operation needs (not connected, not prepared)."""


class RobotCommandError(DriverError):
    """The robot answered a request with a non-"0" ``errorCode``.

    :param cmd_name: the request's ``cmdName``.
    :param error_code: the reply's ``errorCode`` string (e.g. ``"2"``).
    :param error_msg: the reply's ``errorMsg``, verbatim.
    """

    def __init__(self, cmd_name: str, error_code: str, error_msg: str) -> None:
        super().__init__(f"{cmd_name} failed: errorCode {error_code}: {error_msg}")
        self.cmd_name = cmd_name
        self.error_code = error_code
        self.error_msg = error_msg


class CommandFailedError(RobotCommandError):
    """errorCode "1": function call failed (e.g. unsupported command)."""


class MotionFailedError(RobotCommandError):
    """errorCode "2": motion command failed (unreachable target, not powered/enabled, ...)."""


class PermissionDeniedError(RobotCommandError):
    """errorCode "3": remote-control permission not granted."""


class NotInServoModeError(RobotCommandError):
    """errorCode "-1": ``servo_j`` sent outside servo mode."""


_BY_CODE: dict[str, type[RobotCommandError]] = {
    "1": CommandFailedError,
    "2": MotionFailedError,
    "3": PermissionDeniedError,
    "-1": NotInServoModeError,
}


def command_error(cmd_name: str, error_code: str, error_msg: str) -> RobotCommandError:
    """The specific :class:`RobotCommandError` subclass for ``error_code`` (base class if unknown)."""
    return _BY_CODE.get(error_code, RobotCommandError)(cmd_name, error_code, error_msg)


class RobotFaultError(DriverError):
    """The status stream reports a controller error (``errcode`` other than "0x0").

    :param errcode: the controller's hex error code string.
    :param errmsg: the controller's error text, verbatim.
    """

    def __init__(self, errcode: str, errmsg: str) -> None:
        super().__init__(f"controller error {errcode}: {errmsg}")
        self.errcode = errcode
        self.errmsg = errmsg


class ProtectiveStopError(DriverError):
    """The robot is in protective stop."""


class EmergencyStopError(DriverError):
    """The robot is in emergency stop."""


class StatusSilentError(DriverError):
    """The status stream stopped arriving.

    :param silent_s: seconds since the last status packet.
    """

    def __init__(self, silent_s: float) -> None:
        super().__init__(f"no status packet for {silent_s:.3f} s")
        self.silent_s = silent_s


class ProducerLateError(DriverError):
    """A setpoint producer (iterator) did not deliver the next setpoint in time.

    :param index: index of the setpoint that was late.
    :param late_s: how late it was, seconds past its deadline.
    """

    def __init__(self, index: int, late_s: float) -> None:
        super().__init__(f"setpoint {index} arrived {late_s * 1e3:.2f} ms after its deadline")
        self.index = index
        self.late_s = late_s


class LimitViolationError(DriverError):
    """A setpoint failed the pre-send check; it was not sent.

    :param violation: what was violated (a :class:`drivers.guard.LimitViolation`).
    """

    def __init__(self, violation: object) -> None:
        super().__init__(str(violation))
        self.violation = violation


class StreamProcessError(DriverError):
    """The stream process (drivers/stream_process.py) is gone or does not answer."""


class StreamProcessDiedError(StreamProcessError):
    """The stream process exited (killed, crashed); the message says how."""


class StreamProcessHungError(StreamProcessError):
    """The stream process sent nothing, not even its liveness beat, for too long; it was killed."""
