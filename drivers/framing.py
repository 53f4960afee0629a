"""Incremental decoder for a byte stream of back-to-back JSON objects (no delimiters).

Used by the driver for replies and status packets and by the simulated arm for requests: objects
may be split across reads, several may arrive in one read, and whitespace (e.g. a ``\\n``
terminator) between objects is ignored. Object boundaries are found by a scanner that tracks
braces and strings, so incomplete input simply waits and garbage raises
:class:`~drivers.errors.ProtocolError` as soon as it is recognisable.
"""

from __future__ import annotations

import json
import re
from typing import Any

from drivers.errors import ProtocolError

_OUTSIDE_STRING = re.compile(rb'[{}"]')
_INSIDE_STRING = re.compile(rb'["\\]')
_WHITESPACE = b" \t\r\n"
_OPEN_BRACE = ord("{")

#: Largest object accepted by default, bytes (real status packets are ~9 kB).
DEFAULT_MAX_OBJECT_BYTES = 1 << 20


class JsonStreamDecoder:
    """Feed bytes, get back the complete JSON objects (dicts) they finish.

    :param max_object_bytes: an object growing beyond this raises ProtocolError.

    After a ProtocolError the stream is unusable (there is no way to resynchronise); the
    caller should drop the connection.
    """

    def __init__(self, max_object_bytes: int = DEFAULT_MAX_OBJECT_BYTES) -> None:
        self._max = max_object_bytes
        self._buf = bytearray()
        self._pos = 0  # next byte to scan
        self._start = 0  # start of the object being scanned (valid while depth > 0)
        self._depth = 0
        self._in_string = False
        self._escape = False

    @property
    def pending_bytes(self) -> int:
        """Bytes received that do not yet form a complete object."""
        return len(self._buf)

    def feed(self, data: bytes) -> list[dict[str, Any]]:
        """Add ``data``; return the objects completed by it, in order."""
        buf = self._buf
        buf += data
        out: list[dict[str, Any]] = []
        end = len(buf)
        while True:
            if self._depth == 0:
                pos = self._pos
                while pos < end and buf[pos] in _WHITESPACE:
                    pos += 1
                self._pos = pos
                if pos == end:
                    break
                if buf[pos] != _OPEN_BRACE:
                    raise ProtocolError(f"expected a JSON object, got {bytes(buf[pos:pos + 40])!r}")
                self._start = pos
                self._depth = 1
                self._pos = pos + 1
            if not self._scan_object(out):
                break
        self._compact()
        return out

    def _scan_object(self, out: list[dict[str, Any]]) -> bool:
        """Scan the current object; True if it completed (appended to ``out``), False if input ran out."""
        buf = self._buf
        end = len(buf)
        while True:
            if self._in_string:
                if self._escape:
                    if self._pos >= end:
                        return self._check_size()
                    self._pos += 1
                    self._escape = False
                m = _INSIDE_STRING.search(buf, self._pos)
                if m is None:
                    self._pos = end
                    return self._check_size()
                self._pos = m.end()
                if buf[m.start()] == 0x5C:  # backslash
                    self._escape = True
                else:
                    self._in_string = False
                continue
            m = _OUTSIDE_STRING.search(buf, self._pos)
            if m is None:
                self._pos = end
                return self._check_size()
            self._pos = m.end()
            char = buf[m.start()]
            if char == 0x22:  # quote
                self._in_string = True
            elif char == _OPEN_BRACE:
                self._depth += 1
            else:
                self._depth -= 1
                if self._depth == 0:
                    out.append(self._decode(bytes(buf[self._start:self._pos])))
                    return True

    def _check_size(self) -> bool:
        if self._pos - self._start > self._max:
            raise ProtocolError(f"JSON object longer than {self._max} bytes")
        return False

    @staticmethod
    def _decode(raw: bytes) -> dict[str, Any]:
        try:
            return json.loads(raw)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ProtocolError(f"malformed JSON object {raw[:80]!r}: {exc}") from exc

    def _compact(self) -> None:
        cut = self._start if self._depth else self._pos
        if cut:
            del self._buf[:cut]
            self._pos -= cut
            self._start = 0
