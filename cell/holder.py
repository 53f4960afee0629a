"""One cell id, one daemon: the liveliness protocol that decides which daemon serves a cell.

On one Zenoh session, before anything else of the daemon starts:

1. wait until the session is connected to every ``connect`` endpoint (peer mode; at most
   ``zenoh.connect_wait_s``), so that the other daemons are reachable when it looks for them;
2. subscribe (with history) to ``<root>/alive/**`` and ``<root>/claim/**``;
3. declare ``<root>/claim/<identity>`` (:class:`cell.instance.Instance`: host, pid, start
   time, instance id) and wait ``zenoh.claim_settle_s``;
4. refuse if another daemon serves (an ``alive/<identity>`` token, or a plain ``alive`` token
   of a daemon without identity) or another starting daemon announced itself first
   (:func:`cell.instance.blocking_holder`); else serve: declare ``alive/<identity>`` and
   ``alive``, then undeclare the claim.

Two daemons racing: each declares its claim before it looks, and looks only ``claim_settle_s``
later, when the other's claim has reached it (delivery on a connected network takes ms); both
then compare the same two (start time, instance id) pairs and agree on the winner. The
subscriber stays while serving: a serving daemon that meets another serving one (a network
that was split and rejoined, or a link that came up late) hears of its token on the
reconnection; the one that ranks second calls ``on_displaced`` and stops serving.
"""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections.abc import Callable

import zenoh

from cell.instance import Instance, blocking_holder, displacing_holder
from cell.keys import CellKeys

log = logging.getLogger(__name__)

_CONNECT_POLL_S = 0.02


def connect_endpoints(config: zenoh.Config) -> list[str]:
    """The endpoints a peer-mode session dials and should reach before it claims a cell
    (none in client mode: opening the session already failed if no router was reachable)."""
    if json.loads(config.get_json("mode")) == "client":
        return []
    endpoints = json.loads(config.get_json("connect/endpoints"))
    if isinstance(endpoints, dict):  # per-mode lists
        endpoints = endpoints.get("peer", [])
    return [str(e) for e in endpoints]


def _locators(endpoint: str) -> set[str]:
    """What a link dialled to ``endpoint`` shows as its remote locator: ``proto/ip:port`` for
    each address its host resolves to (or the endpoint's ``proto/address`` as written)."""
    locator = endpoint.split("#", 1)[0].split("?", 1)[0]
    proto, _, address = locator.partition("/")
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return {locator}
    try:
        infos = socket.getaddrinfo(host.strip("[]"), int(port), proto=socket.IPPROTO_TCP)
    except OSError:
        return {locator}
    ips = {info[4][0] for info in infos}
    return {locator} | {f"{proto}/{f'[{ip}]' if ':' in ip else ip}:{port}" for ip in ips}


def wait_connected(session: zenoh.Session, endpoints: list[str], timeout_s: float, stop: threading.Event) -> bool:
    """Wait until ``session`` has a link dialled to each of ``endpoints``, at most
    ``timeout_s``; False if it gave up."""
    wanted = [_locators(e) for e in endpoints]
    deadline = time.monotonic() + timeout_s
    while True:
        reached = {str(link.dst) for link in session.info.links()}
        if all(candidates & reached for candidates in wanted):
            return True
        if time.monotonic() >= deadline or stop.wait(_CONNECT_POLL_S):
            return False


class CellHolder:
    """The claim and the watch of one daemon on its session (close it).

    :param session: the daemon's session.
    :param keys: the cell's keys.
    """

    def __init__(self, session: zenoh.Session, keys: CellKeys) -> None:
        self._session = session
        self._keys = keys
        self._lock = threading.Lock()
        self._serving: dict[str, Instance] = {}
        self._claiming: dict[str, Instance] = {}
        self.me: Instance | None = None
        self._on_displaced: Callable[[Instance], None] | None = None
        self._displaced = False
        self._tokens: list[zenoh.LivelinessToken] = []
        self._claim_token: zenoh.LivelinessToken | None = None
        liveliness = session.liveliness()
        self._subscribers = [
            liveliness.declare_subscriber(keys.alive_all, self._on_alive, history=True),
            liveliness.declare_subscriber(keys.claims, self._on_claim, history=True),
        ]

    def _instance_of(self, key: str) -> Instance | None:
        identity = self._keys.identity_of(key)
        return None if identity is None else Instance.from_chunks(identity)

    # -- liveliness samples (Zenoh threads) ------------------------------------------------------

    def _track(self, sample: zenoh.Sample, into: dict[str, Instance]) -> Instance | None:
        key = str(sample.key_expr)
        log.debug("liveliness %s %s", sample.kind, key)
        instance = self._instance_of(key)
        if instance is None:
            return None
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                into.pop(key, None)
                return None
            into[key] = instance
        return instance

    def _on_alive(self, sample: zenoh.Sample) -> None:
        try:
            other = self._track(sample, self._serving)
            me = self.me
            if other is None or me is None or other.id == me.id or self._on_displaced is None:
                return
            with self._lock:
                winner = displacing_holder(me, self._serving.values())
                first = winner is not None and not self._displaced
                self._displaced = self._displaced or winner is not None
            if winner is None:
                log.warning("another daemon also serves cell %s: %s; it announced itself later and will stop",
                            self._keys.root, other.describe())
            elif first:
                log.error("another daemon serves cell %s and announced itself earlier: %s", self._keys.root,
                          winner.describe())
                self._on_displaced(winner)
        except Exception:
            log.exception("handling the liveliness token %s failed", sample.key_expr)

    def _on_claim(self, sample: zenoh.Sample) -> None:
        try:
            other = self._track(sample, self._claiming)
            if other is not None and self._on_displaced is not None and self.me is not None and other.id != self.me.id:
                log.info("a daemon is starting for cell %s (%s); it will find this one serving and refuse",
                         self._keys.root, other.describe())
        except Exception:
            log.exception("handling the liveliness token %s failed", sample.key_expr)

    # -- the protocol ------------------------------------------------------------------------------

    def claim(self, settle_s: float, stop: threading.Event) -> str | None:
        """Announce this daemon (sets :attr:`me`), wait ``settle_s`` (or until ``stop``), and
        return why it must not serve, or None if it may."""
        self.me = me = Instance.new()
        self._claim_token = self._session.liveliness().declare_token(self._keys.claim_of(me.chunks))
        log.info("claiming cell %s as %s; waiting %.2f s for another daemon of it", self._keys.root, me.describe(), settle_s)
        stop.wait(settle_s)
        serving, claiming, anonymous = self._tokens_now(settle_s)
        with self._lock:
            serving.update(self._serving)
            claiming.update(self._claiming)
        blocker = blocking_holder(me, serving.values(), claiming.values())
        if blocker is not None and blocker in serving.values():
            return f"cell {self._keys.root} is already served by {blocker.describe()}"
        if blocker is not None:
            return f"cell {self._keys.root} is being claimed by a daemon that announced itself first: {blocker.describe()}"
        if anonymous:
            return f"cell {self._keys.root} is already served by a daemon that does not name itself (an older tracecell)"
        return None

    def _tokens_now(self, timeout_s: float) -> tuple[dict[str, Instance], dict[str, Instance], bool]:
        """The ``alive/<identity>`` and ``claim/<identity>`` tokens on the network now, asked
        afresh (the subscriber's view may miss a token declared at the very moment it was
        declared itself), and whether a plain ``alive`` token is there."""
        found: tuple[dict[str, Instance], dict[str, Instance]] = ({}, {})
        anonymous = False
        for into, key in zip(found, (self._keys.alive_all, self._keys.claims)):
            for reply in self._session.liveliness().get(key, timeout=timeout_s):
                if reply.ok is None:
                    continue
                token = str(reply.ok.key_expr)
                anonymous = anonymous or token == self._keys.alive
                instance = self._instance_of(token)
                if instance is not None:
                    into[token] = instance
        return found[0], found[1], anonymous

    def serve(self, on_displaced: Callable[[Instance], None]) -> None:
        """Hold the cell: declare ``alive/<identity>`` and ``alive``, drop the claim, and call
        ``on_displaced(winner)`` (once, on a Zenoh thread) if a daemon ranking first shows up."""
        assert self.me is not None, "claim() first"
        liveliness = self._session.liveliness()
        self._tokens = [liveliness.declare_token(self._keys.alive_of(self.me.chunks)),
                        liveliness.declare_token(self._keys.alive)]
        if self._claim_token is not None:
            self._claim_token.undeclare()
            self._claim_token = None
        self._on_displaced = on_displaced
        with self._lock:
            winner = displacing_holder(self.me, self._serving.values())
            self._displaced = winner is not None
        if winner is not None:
            on_displaced(winner)

    def withdraw(self) -> None:
        """Stop holding the cell: undeclare the tokens (idempotent)."""
        self._on_displaced = None
        for token in [*self._tokens, self._claim_token]:
            if token is not None:
                token.undeclare()
        self._tokens, self._claim_token = [], None

    def close(self) -> None:
        """Undeclare the tokens and the subscribers (the session stays open)."""
        self.withdraw()
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._subscribers = []
