"""The daemon's Zenoh interface: queryables, subscribers, publications, liveliness tokens.

Payloads are JSON text both ways (see docs/zenoh-api.md). Handlers run on Zenoh's threads and
never raise into Zenoh: a handler bug is logged and answered with ``{"error": "internal_error"}``.
Every publication carries the daemon's instance identity (``instance``). This module, the
holder protocol (cell/holder.py) and the client code are the only ones touching Zenoh.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from cell import jsontext
from cell.holder import CellHolder, connect_endpoints, wait_connected
from cell.instance import Instance
from cell.keys import CellKeys

log = logging.getLogger(__name__)


# Config keys holding file paths: relative ones are resolved against the config file's folder.
_PATH_KEYS = (
    *(f"transport/link/tls/{k}" for k in ("root_ca_certificate", "listen_private_key", "listen_certificate",
                                         "connect_private_key", "connect_certificate")),
    "transport/auth/usrpwd/dictionary_file",
)


def load_config(path: Path) -> zenoh.Config:
    """A Zenoh JSON5 config file, its relative certificate, key and credentials paths made
    relative to the file's folder (zenoh itself would resolve them against the working directory)."""
    config = zenoh.Config.from_file(str(path))
    for key in _PATH_KEYS:
        value = json.loads(config.get_json(key))
        if value and not Path(value).is_absolute():
            config.insert_json5(key, json.dumps(str(path.parent / value)))
    return config


def daemon_config(path: Path, listen: list[str], connect: list[str]) -> zenoh.Config:
    """The daemon's session config: the JSON5 file (:func:`load_config`), with non-empty endpoint
    lists replacing its own."""
    config = load_config(path)
    if listen:
        config.insert_json5("listen/endpoints", json.dumps(listen))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps(connect))
    return config


def client_config(connect: list[str]) -> zenoh.Config:
    """A client-side session: peer mode, connect to ``connect``, no listener, no multicast."""
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("open/return_conditions/declares", "false")
    return config


def encode(doc: dict[str, Any]) -> str:
    """A document as compact, standard JSON text (NaN and infinities become null)."""
    return jsontext.dumps(doc)


def decode(payload: zenoh.ZBytes | None) -> bytes:
    """A payload's bytes (empty if none)."""
    return b"" if payload is None else payload.to_bytes()


@dataclass(frozen=True)
class Handlers:
    """What the daemon does for each request (all return the JSON document to reply/publish)."""

    submit: Callable[[bytes], dict[str, Any]]
    enqueue: Callable[[bytes], None]
    cancel: Callable[[str], dict[str, Any]]
    info: Callable[[str], dict[str, Any]]
    list_jobs: Callable[[dict[str, str]], dict[str, Any]]
    #: the JSON text of a job's full plan reply, built from stored text (no parsing)
    plan: Callable[[str], str]
    #: the JSON text of a job's whole request (picture payload included), from stored text
    request: Callable[[str], str]
    #: the speed override: job id, payload, parameters
    speed: Callable[[str, bytes, dict[str, str]], dict[str, Any]]
    #: calibration: target (plane, tool), payload
    calibrate: Callable[[str, bytes], dict[str, Any]]


class CellApi:
    """One Zenoh session of the daemon with every declaration on it (context manager).

    Opening it joins the network and declares nothing of the cell yet: :meth:`claim` checks
    that no other daemon serves the cell (cell/holder.py), :meth:`serve` then declares the
    queryables, subscriber, publishers and ``alive`` tokens.

    :param config: the session config (:func:`daemon_config`).
    :param keys: the cell's keys.
    """

    def __init__(self, config: zenoh.Config, keys: CellKeys) -> None:
        self.keys = keys
        self._connect = connect_endpoints(config)
        self._session = zenoh.open(config)
        self._declared: list[Any] = []
        self._serving = False
        self.instance: Instance | None = None
        try:
            self._holder = CellHolder(self._session, keys)
        except BaseException:
            self._session.close()
            raise

    def claim(self, settle_s: float, connect_wait_s: float, stop: threading.Event) -> str | None:
        """Look for another daemon of the cell (sets :attr:`instance`); why this one must not
        serve, or None. Waits up to ``connect_wait_s`` for the connect endpoints first."""
        if not wait_connected(self._session, self._connect, connect_wait_s, stop) and not stop.is_set():
            log.warning("not connected to all of %s after %.1f s: a daemon of this cell behind them is not seen "
                        "now (it will be when they connect)", self._connect, connect_wait_s)
        refusal = self._holder.claim(settle_s, stop)
        self.instance = self._holder.me
        return refusal

    def serve(self, handlers: Handlers, on_displaced: Callable[[Instance], None]) -> None:
        """Serve the cell after a successful :meth:`claim`; ``on_displaced(winner)`` is called
        (on a Zenoh thread) if another daemon turns out to hold the cell."""
        self._handlers = handlers
        self._declare()
        self._serving = True
        self._holder.serve(on_displaced)

    @property
    def serving(self) -> bool:
        """Between :meth:`serve` and :meth:`withdraw`."""
        return self._serving

    def _declare(self) -> None:
        s, k, h = self._session, self.keys, self._handlers
        self._declared = [
            s.declare_queryable(k.submit, self._queryable(lambda q: h.submit(decode(q.payload)))),
            s.declare_queryable(k.list, self._queryable(lambda q: h.list_jobs(dict(q.parameters)))),
            s.declare_queryable(k.job_cancel("*"), self._queryable(lambda q: h.cancel(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_info("*"), self._queryable(lambda q: h.info(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_plan("*"), self._queryable(lambda q: h.plan(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_request("*"), self._queryable(lambda q: h.request(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_speed("*"), self._queryable(
                lambda q: h.speed(k.job_id_of(str(q.key_expr)), decode(q.payload), dict(q.parameters)))),
            s.declare_queryable(k.calibrate("*"), self._queryable(
                lambda q: h.calibrate(str(q.key_expr).rsplit("/", 1)[-1], decode(q.payload)))),
            s.declare_subscriber(k.enqueue, self._on_enqueue),
        ]
        self._heartbeat = s.declare_publisher(k.status)
        self._joints = s.declare_publisher(k.joints)
        self._declared += [self._heartbeat, self._joints]
        log.info("zenoh API up under %s/ (session %s, routers %s)", k.root, self._session.zid(),
                 [str(z) for z in self._session.info.routers_zid()] or "none")

    def _queryable(self, handle: Callable[[zenoh.Query], dict[str, Any] | str]) -> Callable[[zenoh.Query], None]:
        """A query callback replying the handler's document (or ready JSON text) as JSON."""
        def on_query(query: zenoh.Query) -> None:
            try:
                doc = handle(query)
            except Exception:
                log.exception("handling a query on %s failed", query.key_expr)
                doc = {"error": "internal_error", "details": "see the daemon's log"}
            try:
                query.reply(query.key_expr, doc if isinstance(doc, str) else encode(doc))
            except zenoh.ZError as exc:
                log.warning("cannot reply on %s: %s", query.key_expr, exc)

        return on_query

    def _on_enqueue(self, sample: zenoh.Sample) -> None:
        try:
            self._handlers.enqueue(sample.payload.to_bytes())
        except Exception:
            log.exception("handling a put on %s failed", sample.key_expr)

    def _put(self, put: Callable[[str], None], what: str, doc: dict[str, Any]) -> None:
        """``doc`` with the instance identity, as JSON; nothing unless serving; never raises."""
        if not self._serving or self.instance is None:
            return
        try:
            put(encode({**doc, "instance": self.instance.doc()}))
        except zenoh.ZError as exc:
            log.warning("cannot publish %s: %s", what, exc)

    def publish(self, key: str, doc: dict[str, Any]) -> None:
        """Publish ``doc`` as JSON on ``key``; failures are logged, never raised."""
        self._put(lambda payload: self._session.put(key, payload), f"on {key}", doc)

    def heartbeat(self, doc: dict[str, Any]) -> None:
        """Publish the heartbeat."""
        self._put(lambda payload: self._heartbeat.put(payload), "the heartbeat", doc)

    def joints(self, doc: dict[str, Any]) -> None:
        """Publish the robot's joints."""
        self._put(lambda payload: self._joints.put(payload), "the joints", doc)

    def withdraw(self) -> None:
        """Stop serving: undeclare the liveliness tokens, then everything else; publications
        stop (idempotent; the session stays open)."""
        self._serving = False
        self._holder.withdraw()
        for entity in self._declared:
            entity.undeclare()
        self._declared = []

    def close(self) -> None:
        """Withdraw, undeclare the holder's subscribers and close the session."""
        self.withdraw()
        self._holder.close()
        self._session.close()

    def __enter__(self) -> CellApi:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
