"""Who a daemon is (its instance identity) and which of several daemons of one cell id may serve.

Every daemon run is an :class:`Instance`: a random id, the host, the pid and the moment it
announced itself on the network (UNIX time, s). The identity travels in the key of its
liveliness tokens (``<root>/claim/<identity>`` while it checks, ``<root>/alive/<identity>``
while it serves, see docs/zenoh-api.md) and in every publication. Of the daemons of one cell,
a serving one always keeps the cell; among daemons starting together the one that announced
itself first wins (ties broken by the instance id), so every daemon reaches the same verdict
from the same tokens.
"""

from __future__ import annotations

import os
import re
import socket
import time
import uuid
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

_UNSAFE_IN_CHUNK = re.compile(r"[^A-Za-z0-9._-]")
_IDENTITY_CHUNKS = 4


def key_chunk(text: str) -> str:
    """``text`` usable as one Zenoh key chunk: characters other than letters, digits, ``.``,
    ``_`` and ``-`` become ``_`` (never empty: ``unknown`` for an empty text)."""
    return _UNSAFE_IN_CHUNK.sub("_", text) or "unknown"


def host_name() -> str:
    """This PC's host name as one key chunk (:func:`key_chunk`)."""
    return key_chunk(socket.gethostname())


@dataclass(frozen=True)
class Instance:
    """One daemon run.

    :param id: random, unique (uuid4 hex).
    :param host: host name (a key chunk, :func:`host_name`).
    :param pid: process id on ``host``.
    :param started_at: when it announced itself on the network, UNIX time, s.
    """

    id: str
    host: str
    pid: int
    started_at: float

    @classmethod
    def new(cls) -> Instance:
        """This process, announcing itself now."""
        return cls(uuid.uuid4().hex, host_name(), os.getpid(), round(time.time(), 6))

    @property
    def rank(self) -> tuple[float, str]:
        """Order among daemons starting together: the smallest wins."""
        return self.started_at, self.id

    @property
    def chunks(self) -> str:
        """``<host>/<pid>/<started_at>/<id>``: the key chunks naming this instance."""
        return f"{self.host}/{self.pid}/{self.started_at:.6f}/{self.id}"

    @classmethod
    def from_chunks(cls, text: str) -> Instance | None:
        """The instance named by :attr:`chunks` (None if ``text`` is not four such chunks)."""
        parts = text.split("/")
        if len(parts) != _IDENTITY_CHUNKS:
            return None
        host, pid, started_at, instance_id = parts
        try:
            return cls(instance_id, host, int(pid), float(started_at))
        except ValueError:
            return None

    @classmethod
    def from_doc(cls, doc: dict[str, Any]) -> Instance:
        """The instance of a publication's ``instance`` object (:meth:`doc`); raises KeyError,
        TypeError or ValueError if it is not one."""
        return cls(str(doc["id"]), str(doc["host"]), int(doc["pid"]), float(doc["started_at"]))

    def doc(self) -> dict[str, Any]:
        """The identity as carried by publications: ``id``, ``host``, ``pid``, ``started_at``."""
        return {"id": self.id, "host": self.host, "pid": self.pid, "started_at": self.started_at}

    def describe(self) -> str:
        """For people: pid, host, start time (UTC) and instance id."""
        started = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(self.started_at))
        return f"pid {self.pid} on {self.host}, started {started} UTC (instance {self.id})"


def blocking_holder(me: Instance, serving: Iterable[Instance], claiming: Iterable[Instance]) -> Instance | None:
    """At start-up: the daemon that keeps ``me`` from serving, or None if ``me`` may serve.

    :param serving: instances seen serving the cell (``alive/<identity>`` tokens).
    :param claiming: instances seen starting for the cell (``claim/<identity>`` tokens).
    A serving daemon always wins; else any starting one that ranks before ``me``.
    """
    others = [i for i in serving if i.id != me.id]
    if not others:
        others = [i for i in claiming if i.id != me.id and i.rank < me.rank]
    return min(others, key=lambda i: i.rank) if others else None


def displacing_holder(me: Instance, serving: Iterable[Instance]) -> Instance | None:
    """While ``me`` serves: another serving daemon that ranks before ``me`` (two daemons that
    served apart and then met on one network), or None if ``me`` keeps the cell."""
    earlier = [i for i in serving if i.id != me.id and i.rank < me.rank]
    return min(earlier, key=lambda i: i.rank) if earlier else None
