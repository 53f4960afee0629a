"""The messages between the daemon and its stream process, and how they cross the pipes.

Two pipes connect a :class:`~drivers.stream_process.ProcessDriver` (daemon side) with the stream
process (:mod:`drivers.stream_host`):

- the command pipe, daemon -> stream process (blocking): :class:`Configure` (first, once), then
  :class:`Connect`, :class:`Prepare`, :class:`StreamOrder` (carries the whole setpoint array,
  so every setpoint is in the stream process before the first is sent), :class:`Cancel`,
  :class:`SetSpeed` (the live speed override), :class:`Stop`, :class:`Disconnect`, :class:`Exit`;
- the report pipe, stream process -> daemon (non-blocking on the writer's side): :class:`Hello`,
  :class:`StateReport` (the arm's latest state, at least every :data:`BEAT_S`: also the stream
  process's liveness beat), :class:`ProgressReport`, :class:`Reply` (to Connect, Prepare, Stop,
  Disconnect) and :class:`Outcome` (the :class:`~drivers.base.StreamResult` of a stream).

Each message is one frame: a 4-byte little-endian length, then the message pickled. A frame of
at most :data:`ATOMIC_FRAME_BYTES` is written by one ``write`` of at most ``PIPE_BUF`` bytes,
which the kernel performs whole or not at all, so a non-blocking writer can drop it when the pipe
is full without ever corrupting the stream of frames. Exceptions cross as :class:`WireError`
(class name, message, attributes) and are rebuilt as the same :mod:`drivers.errors` class.
"""

from __future__ import annotations

import os
import pickle
import select
import struct
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from drivers import errors
from drivers.base import RobotState, StreamProgress, StreamResult
from drivers.limits import ArmLimits

#: The stream process reports the arm's state at least this often, s (its liveness beat).
BEAT_S = 0.1
#: Largest frame written in one atomic write (POSIX PIPE_BUF), bytes.
ATOMIC_FRAME_BYTES = select.PIPE_BUF
_HEADER = struct.Struct("<I")


# -- daemon -> stream process ----------------------------------------------------------------


@dataclass(frozen=True)
class Configure:
    """The driver the stream process hosts: the arm's limits and the JAKA connection settings.

    :param config: a :class:`drivers.jaka.JakaConfig`.
    :param log_level: logging level of the stream process.
    """

    limits: ArmLimits
    config: Any
    log_level: int


@dataclass(frozen=True)
class _Numbered:
    """A command the daemon numbers (``seq``): replies and reports name the command they answer."""

    seq: int


@dataclass(frozen=True)
class Connect(_Numbered):
    """Open the arm's connections (reply: :class:`Reply`)."""


@dataclass(frozen=True)
class Prepare(_Numbered):
    """Power on, enable, enter servo mode (reply: :class:`Reply`)."""


@dataclass(frozen=True)
class StreamOrder:
    """Stream ``setpoints`` (an (N, n_joints) array, rad) one every ``period_s`` s (reply: :class:`Outcome`)."""

    seq: int
    setpoints: np.ndarray
    period_s: float


@dataclass(frozen=True)
class Cancel(_Numbered):
    """Bring stream ``seq`` to a controlled stop (no reply: the stream's Outcome says ``cancelled``)."""


@dataclass(frozen=True)
class SetSpeed(_Numbered):
    """Change the speed of stream ``seq`` to ``fraction`` of the planned speed (no reply: the
    stream's progress reports the speed; see :mod:`drivers.time_scale`)."""

    fraction: float


@dataclass(frozen=True)
class Stop(_Numbered):
    """Controlled stop of any running stream, then leave servo mode (reply: :class:`Reply`)."""


@dataclass(frozen=True)
class Disconnect(_Numbered):
    """Leave servo mode where possible and close the arm's connections (reply: :class:`Reply`)."""


@dataclass(frozen=True)
class Exit(_Numbered):
    """Disconnect and end the stream process (no reply: the process exits)."""


Command = Connect | Prepare | StreamOrder | Cancel | SetSpeed | Stop | Disconnect | Exit


# -- stream process -> daemon ----------------------------------------------------------------


@dataclass(frozen=True)
class WireError:
    """An exception as it crosses the pipe: its class name, message and attributes."""

    kind: str
    message: str
    attributes: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, exc: BaseException) -> WireError:
        """The wire form of ``exc`` (attributes that do not pickle are left out)."""
        attributes = {}
        for name, value in vars(exc).items():
            try:
                pickle.dumps(value)
            except Exception:  # noqa: BLE001  (anything unpicklable simply stays behind)
                continue
            attributes[name] = value
        return cls(type(exc).__name__, str(exc), attributes)

    def rebuild(self) -> Exception:
        """The exception again: the same :mod:`drivers.errors` class (or ValueError), message and
        attributes; any other class becomes a :class:`~drivers.errors.DriverError` naming it."""
        cls = getattr(errors, self.kind, None)
        if isinstance(cls, type) and issubclass(cls, errors.DriverError):
            exc = cls.__new__(cls)
            Exception.__init__(exc, self.message)
            exc.__dict__.update(self.attributes)
            return exc
        if self.kind == "ValueError":
            return ValueError(self.message)
        return errors.DriverError(f"{self.kind} in the stream process: {self.message}")


@dataclass(frozen=True)
class Hello:
    """The stream process is up.

    :param pid: its process id.
    :param memory_lock: what of its memory is locked in RAM: ``"all"``, ``"current"`` or ``"none"``
        (see :func:`drivers.realtime.lock_memory`).
    :param scheduling: what its threads got (:func:`drivers.realtime.describe_scheduling`; the
        send thread runs one priority above).
    """

    pid: int
    memory_lock: str
    scheduling: str


@dataclass(frozen=True)
class StateReport:
    """The arm's latest state as the stream process sees it (``received_at`` monotonic s)."""

    state: RobotState


@dataclass(frozen=True)
class ProgressReport:
    """Progress of stream ``seq``."""

    seq: int
    progress: StreamProgress


@dataclass(frozen=True)
class Reply:
    """The answer to command ``seq``: ``error`` is None on success."""

    seq: int
    error: WireError | None = None


@dataclass(frozen=True)
class Outcome:
    """The end of stream ``seq``: the result (its ``error`` travels apart, as a WireError)."""

    seq: int
    result: StreamResult
    error: WireError | None = None

    def stream_result(self) -> StreamResult:
        """The StreamResult with its error rebuilt."""
        error = None if self.error is None else self.error.rebuild()
        return replace(self.result, error=error)


Report = Hello | StateReport | ProgressReport | Reply | Outcome


# -- framing ---------------------------------------------------------------------------------


def frame(message: object) -> bytes:
    """One frame: length header and the pickled message."""
    body = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(body)) + body


def write_all(fd: int, data: bytes, timeout_s: float | None) -> bool:
    """Write every byte of ``data`` to ``fd`` (blocking or not), waiting up to ``timeout_s`` (None:
    forever) for room; False on timeout. Raises OSError (e.g. EPIPE: the reader is gone)."""
    view = memoryview(data)
    while view:
        try:
            written = os.write(fd, view)
        except BlockingIOError:
            _, writable, _ = select.select([], [fd], [], timeout_s)
            if not writable:
                return False
            continue
        view = view[written:]
    return True


class FrameReader:
    """Reads frames from a blocking pipe ``fd``: :meth:`read` returns the next message, None at EOF."""

    def __init__(self, fd: int) -> None:
        self._fd = fd

    def _exactly(self, n: int) -> bytes | None:
        chunks = bytearray()
        while len(chunks) < n:
            data = os.read(self._fd, min(n - len(chunks), 1 << 20))
            if not data:
                return None
            chunks += data
        return bytes(chunks)

    def read(self) -> object | None:
        """The next message, or None when the writer closed its end (its process died)."""
        header = self._exactly(_HEADER.size)
        if header is None:
            return None
        (length,) = _HEADER.unpack(header)
        body = self._exactly(length)
        return None if body is None else pickle.loads(body)
