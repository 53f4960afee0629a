"""A client of a cell's Zenoh API (used by the CLI, the dashboard, the demo and the tests).

Plain Zenoh underneath: gets on the queryables, a subscriber on the status keys, JSON text.
"""

from __future__ import annotations

import json
import queue
import time
from collections.abc import Callable
from typing import Any

import zenoh

from cell.jobs import FINAL_STATES
from cell.keys import CellKeys
from cell.settings import CellSettings
from cell.zenoh_api import client_config

_FINAL = {s.value for s in FINAL_STATES}


class CellClientError(Exception):
    """The daemon did not answer, or answered with an error the caller asked to raise."""


def daemon_endpoints(settings: CellSettings) -> list[str]:
    """Where a client on this PC reaches the daemon: its listen endpoints (0.0.0.0 -> 127.0.0.1)."""
    endpoints = settings.zenoh.listen or json.loads(
        zenoh.Config.from_file(str(settings.zenoh.config)).get_json("listen/endpoints")
    )
    return [e.replace("0.0.0.0", "127.0.0.1").replace("[::]", "127.0.0.1") for e in endpoints]


class CellClient:
    """A Zenoh session talking to one cell (context manager; always close it).

    :param keys: the cell's keys.
    :param connect: endpoints to connect to (the daemon's), for the default client session.
    :param timeout_s: query timeout, s.
    :param config: a whole session config instead (e.g. an operator's TLS and credentials, see
        docs/security.md); ``connect`` is then ignored. A refused client-mode session raises
        ``zenoh.ZError`` here.
    """

    def __init__(
        self,
        keys: CellKeys,
        connect: list[str],
        timeout_s: float = 10.0,
        config: zenoh.Config | None = None,
    ) -> None:
        self.keys = keys
        self.timeout_s = timeout_s
        self._session = zenoh.open(config if config is not None else client_config(connect))
        self._subscribers: list[zenoh.Subscriber] = []

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session (e.g. for ``session.info`` checks)."""
        return self._session

    def close(self) -> None:
        """Undeclare the subscribers, close the session."""
        for sub in self._subscribers:
            sub.undeclare()
        self._subscribers.clear()
        self._session.close()

    def __enter__(self) -> CellClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- queries ----------------------------------------------------------------------------------

    def query(self, key: str, payload: str | None = None, parameters: str = "") -> dict[str, Any]:
        """The first reply to a get on ``key`` as a JSON document; raises CellClientError if none."""
        selector = f"{key}?{parameters}" if parameters else key
        for reply in self._session.get(selector, payload=payload, timeout=self.timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string())
            raise CellClientError(f"error reply on {key}: {reply.err.payload.to_string()}")
        raise CellClientError(f"no reply on {key} within {self.timeout_s:.0f} s: is the daemon running?")

    def submit(self, job: dict[str, Any]) -> dict[str, Any]:
        """Submit a job; the reply is ``{"id", "state"}`` or ``{"error", "details"}``."""
        return self.query(self.keys.submit, json.dumps(job))

    def submit_raw(self, payload: str | bytes) -> dict[str, Any]:
        """Submit a payload as is (for malformed-input checks)."""
        text = payload.decode("utf-8", "replace") if isinstance(payload, bytes) else payload
        return self.query(self.keys.submit, text)

    def enqueue(self, job: dict[str, Any]) -> None:
        """Fire-and-forget submission (the outcome appears on the job's status key). A full
        transmission queue delays the put rather than dropping it (Zenoh's default for a put)."""
        self._session.put(self.keys.enqueue, json.dumps(job), congestion_control=zenoh.CongestionControl.BLOCK)

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Cancel a job."""
        return self.query(self.keys.job_cancel(job_id))

    def speed(self, job_id: str, percent: float) -> dict[str, Any]:
        """Set the running job's speed to ``percent`` (10-100) of its planned speed."""
        return self.query(self.keys.job_speed(job_id), json.dumps({"percent": percent}))

    def info(self, job_id: str) -> dict[str, Any]:
        """A job's record: state, request without its picture payload (see :meth:`request`),
        events, plan summary (no contours, no trajectory summary: see :meth:`plan`), execution."""
        return self.query(self.keys.job_info(job_id))

    def request(self, job_id: str) -> dict[str, Any]:
        """A job's whole request, picture payload included: ``{"id", "request"}`` (``request``
        null for a refused payload or once retention dropped it)."""
        return self.query(self.keys.job_request(job_id))

    def plan(self, job_id: str) -> dict[str, Any]:
        """A job's whole plan report: ``{"id", "plan"}`` (``plan`` null until planned)."""
        return self.query(self.keys.job_plan(job_id))

    def list(self, limit: int | None = None, states: tuple[str, ...] = ()) -> dict[str, Any]:
        """Recent jobs (newest first) and the counts per state."""
        params = [f"limit={limit}"] if limit else []
        if states:
            params.append(f"state={','.join(states)}")
        return self.query(self.keys.list, parameters=";".join(params))

    # -- subscriptions ---------------------------------------------------------------------------

    def subscribe(self, key: str, callback: Callable[[str, dict[str, Any]], None]) -> None:
        """Call ``callback(key, doc)`` for each publication on ``key`` (wildcards allowed)."""

        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), json.loads(sample.payload.to_string()))

        self._subscribers.append(self._session.declare_subscriber(key, on_sample))

    def follow(
        self,
        job_id: str,
        on_status: Callable[[dict[str, Any]], None] | None = None,
        timeout_s: float = 600.0,
    ) -> dict[str, Any]:
        """Wait until the job reaches a final state; returns its last status (or info) document.

        ``on_status`` sees every status publication (progress included). Raises CellClientError
        on timeout.
        """
        updates: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        self.subscribe(self.keys.job_status(job_id), lambda _k, doc: updates.put(doc))
        info = self.info(job_id)
        if info.get("state") in _FINAL:
            return info
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise CellClientError(f"job {job_id} not finished within {timeout_s:.0f} s")
            try:
                doc = updates.get(timeout=min(remaining, 1.0))
            except queue.Empty:
                info = self.info(job_id)  # a publication may have been missed (reconnect)
                if info.get("state") in _FINAL:
                    return info
                continue
            if on_status is not None:
                on_status(doc)
            if doc.get("state") in _FINAL:
                return doc


def is_final(state: str | None) -> bool:
    """True for done, failed, cancelled, interrupted."""
    return state in _FINAL
