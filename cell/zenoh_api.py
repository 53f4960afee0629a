"""The daemon's Zenoh interface: queryables, subscribers, publications, liveliness token.

Payloads are JSON text both ways (see docs/zenoh-api.md). Handlers run on Zenoh's threads and
never raise into Zenoh: a handler bug is logged and answered with ``{"error": "internal_error"}``.
This module and the client code are the only ones touching Zenoh.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from cell import jsontext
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


class CellApi:
    """One Zenoh session of the daemon with every declaration on it (context manager).

    :param config: the session config (:func:`daemon_config`).
    :param keys: the cell's keys.
    :param handlers: the daemon's request handlers.
    """

    def __init__(self, config: zenoh.Config, keys: CellKeys, handlers: Handlers) -> None:
        self.keys = keys
        self._handlers = handlers
        self._session = zenoh.open(config)
        self._declared: list[Any] = []
        try:
            self._declare()
        except BaseException:
            self.close()
            raise

    def _declare(self) -> None:
        s, k, h = self._session, self.keys, self._handlers
        self._declared = [
            s.declare_queryable(k.submit, self._queryable(lambda q: h.submit(decode(q.payload)))),
            s.declare_queryable(k.list, self._queryable(lambda q: h.list_jobs(dict(q.parameters)))),
            s.declare_queryable(k.job_cancel("*"), self._queryable(lambda q: h.cancel(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_info("*"), self._queryable(lambda q: h.info(k.job_id_of(str(q.key_expr))))),
            s.declare_queryable(k.job_plan("*"), self._queryable(lambda q: h.plan(k.job_id_of(str(q.key_expr))))),
            s.declare_subscriber(k.enqueue, self._on_enqueue),
        ]
        self._heartbeat = s.declare_publisher(k.status)
        self._joints = s.declare_publisher(k.joints)
        self._token = s.liveliness().declare_token(k.alive)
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

    def publish(self, key: str, doc: dict[str, Any]) -> None:
        """Publish ``doc`` as JSON on ``key``; failures are logged, never raised."""
        try:
            self._session.put(key, encode(doc))
        except zenoh.ZError as exc:
            log.warning("cannot publish on %s: %s", key, exc)

    def heartbeat(self, doc: dict[str, Any]) -> None:
        """Publish the heartbeat."""
        try:
            self._heartbeat.put(encode(doc))
        except zenoh.ZError as exc:
            log.warning("cannot publish the heartbeat: %s", exc)

    def joints(self, doc: dict[str, Any]) -> None:
        """Publish the robot's joints."""
        try:
            self._joints.put(encode(doc))
        except zenoh.ZError as exc:
            log.warning("cannot publish the joints: %s", exc)

    def close(self) -> None:
        """Undeclare everything (the liveliness token first) and close the session."""
        for entity in [getattr(self, "_token", None), *self._declared]:
            if entity is not None:
                entity.undeclare()
        self._declared = []
        self._session.close()

    def __enter__(self) -> CellApi:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
