"""One cell id, one daemon: real daemon processes of one cell id on one Zenoh network (peer
mode on loopback, free ports, no multicast; a router session in this process where the test
needs one, the way a site router joins daemons).

Each test watches the network from a session the second daemon connects to directly (or the
router itself), so anything that daemon published or answered would be seen.
"""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from cell.store import JobStore
from support_daemon import KEYS, SLOW_MM_S, Daemon, free_port, job, wait_state
from support_wait import until

EXIT_S = 30.0


def _config(mode: str, listen: list[str], connect: list[str]) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("listen/endpoints", json.dumps(listen))
    config.insert_json5("connect/endpoints", json.dumps(connect))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("open/return_conditions/declares", "false")
    return config


class Observer:
    """A Zenoh session recording every publication under ``tracecell/**`` (close it)."""

    def __init__(self, config: zenoh.Config, endpoint: str) -> None:
        self.endpoint = endpoint
        self.session = zenoh.open(config)
        self.lock = threading.Lock()
        self.docs: list[tuple[str, dict[str, Any]]] = []
        self._sub = self.session.declare_subscriber("tracecell/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.docs.append((str(sample.key_expr), json.loads(sample.payload.to_string())))

    def publications(self, key: str | None = None) -> list[dict[str, Any]]:
        with self.lock:
            return [doc for k, doc in self.docs if key is None or k == key]

    def beats(self, key: str, pid: int) -> list[dict[str, Any]]:
        """The heartbeats on ``key`` from the daemon with ``pid`` so far."""
        return [b for b in self.publications(key) if b["instance"]["pid"] == pid]

    def wait_beat(self, key: str, pid: int, timeout_s: float = 20.0) -> dict[str, Any]:
        """The first heartbeat on ``key`` from the daemon with ``pid``."""
        return until(lambda: self.beats(key, pid), timeout_s, f"a heartbeat from pid {pid} on {key}")[0]

    def list_replies(self, key: str = KEYS.list) -> list[dict[str, Any]]:
        """Every reply to a get on jobs/list sent to all queryables, unconsolidated."""
        replies = self.session.get(key, target=zenoh.QueryTarget.ALL,
                                   consolidation=zenoh.ConsolidationMode.NONE, timeout=5)
        return [json.loads(r.ok.payload.to_string()) for r in replies if r.ok is not None]

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


@pytest.fixture()
def started() -> Iterator[list[Daemon]]:
    """Daemons a test spawned; at teardown each still running gets SIGTERM (kill fallback)."""
    daemons: list[Daemon] = []
    yield daemons
    for d in daemons:
        if d.alive():
            try:
                d.stop(timeout_s=30)
            except Exception:  # noqa: BLE001 - teardown must reap it
                d.kill()


def _observer(listen: bool, connect: list[str]) -> Observer:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    return Observer(_config("peer", [endpoint] if listen else [], connect), endpoint)


def _router() -> Observer:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    return Observer(_config("router", [endpoint], []), endpoint)


def _spawn(started: list[Daemon], folder: Path, **kwargs: Any) -> Daemon:
    folder.mkdir(exist_ok=True)
    d = Daemon(folder, **kwargs)
    started.append(d)
    d.spawn()
    return d


def test_a_second_daemon_of_a_served_cell_exits_1_serves_nothing_and_takes_over_later(tmp_path, started):
    first = _spawn(started, tmp_path / "first")
    first.wait_serving()
    assert first.process is not None
    observer = _observer(listen=True, connect=[first.endpoint])
    try:
        with first.client() as c:
            assert c.follow(c.submit(job(id="on-first", dry_run=True))["id"], timeout_s=60)["state"] == "done"
        observer.wait_beat(KEYS.status, first.process.pid)
        # the second connects to the first (a copied cell.toml on a second PC) and to the observer
        second = _spawn(started, tmp_path / "second", connect=(first.endpoint, observer.endpoint),
                        zenoh_extra="connect_wait_s = 1.0\n")
        assert second.process is not None
        while second.alive():  # while it runs, only the first answers a query sent to all
            replies = observer.list_replies()
            assert len(replies) == 1 and replies[0]["jobs"][0]["id"] == "on-first", replies
        assert second.process.wait(EXIT_S) == 1
        log = second.log.read_text()
        assert f"is already served by pid {first.process.pid} on " in log and "not serving it" in log, log
        assert "zenoh API up" not in log
        assert not second.state_dir.exists()  # never opened its state folder
        beats = observer.publications(KEYS.status)
        assert beats and {b["instance"]["pid"] for b in beats} == {first.process.pid}
        assert all(doc["instance"]["pid"] == first.process.pid for doc in observer.publications())
        assert len({b["instance"]["id"] for b in beats}) == 1
        assert first.alive() and len(observer.list_replies()) == 1
        tokens = {str(r.ok.key_expr) for r in observer.session.liveliness().get(KEYS.alive_all, timeout=5)}
        identity = beats[0]["instance"]
        assert tokens == {KEYS.alive, KEYS.alive_of(f"{identity['host']}/{first.process.pid}/"
                                                    f"{identity['started_at']:.6f}/{identity['id']}")}, tokens
        assert not list(observer.session.liveliness().get(KEYS.claims, timeout=5))  # the second's claim is gone

        # the first goes away; the second, restarted as systemd would, takes over with its own queue
        assert first.stop() == 0
        second.spawn()
        second.wait_serving()
        beat = observer.wait_beat(KEYS.status, second.process.pid)
        assert beat["instance"]["id"] != beats[0]["instance"]["id"] and beat["daemon"] == "running"
        with second.client() as c:
            assert c.list()["jobs"] == [] and c.info("on-first")["error"] == "unknown_job"
            assert c.follow(c.submit(job(id="on-second", dry_run=True))["id"], timeout_s=60)["state"] == "done"
        assert second.stop() == 0
    finally:
        observer.close()
    own = JobStore(second.state_dir)
    try:
        assert own.get("on-second") is not None and own.get("on-first") is None
    finally:
        own.close()


def test_daemons_of_different_cells_on_one_network_both_serve(tmp_path, started):
    one = _spawn(started, tmp_path / "one")
    one.wait_serving()
    two = _spawn(started, tmp_path / "two", cell_id="cell2", connect=(one.endpoint,))
    two.wait_serving()
    assert one.process is not None and two.process is not None
    observer = _observer(listen=False, connect=[one.endpoint, two.endpoint])
    try:
        observer.wait_beat("tracecell/cell1/status", one.process.pid)
        observer.wait_beat("tracecell/cell2/status", two.process.pid)
        assert [r["counts"] for r in observer.list_replies("tracecell/cell2/jobs/list")]
        assert len(observer.list_replies("tracecell/cell1/jobs/list")) == 1
    finally:
        observer.close()
    assert one.alive() and two.alive()
    assert one.stop() == 0 and two.stop() == 0


def _one_serving(pair: list[Daemon]) -> tuple[Daemon, Daemon]:
    """Wait until one of ``pair`` has exited with status 1; (winner, loser)."""
    exited = until(lambda: [d for d in pair if not d.alive()], EXIT_S, lambda: [d.log.read_text() for d in pair])
    assert len(exited) == 1, [d.log.read_text() for d in pair]
    loser = exited[0]
    assert loser.process is not None and loser.process.returncode == 1, loser.log.read_text()
    return next(d for d in pair if d is not loser), loser


@pytest.mark.parametrize("round_", range(5))
def test_two_daemons_started_together_end_with_exactly_one_serving(tmp_path, started, round_):
    router = _router()
    try:
        for name in ("a", "b"):
            (tmp_path / name).mkdir()
        pair = [Daemon(tmp_path / name, connect=(router.endpoint,), claim_settle_s=1.0)
                for name in ("a", "b")]
        started.extend(pair)
        for d in pair:  # back to back
            d.spawn()
        winner, loser = _one_serving(pair)
        assert winner.process is not None and loser.process is not None
        winner.wait_serving()
        router.wait_beat(KEYS.status, winner.process.pid)
        # three more of the winner's heartbeats (0.2 s apart), all after the loser exited: what the
        # loser could have published in flight has had that long to arrive
        assert loser.process.poll() is not None
        seen = len(router.beats(KEYS.status, winner.process.pid))
        until(lambda: len(router.beats(KEYS.status, winner.process.pid)) >= seen + 3, 20,
              "three more of the winner's heartbeats")
        assert {doc["instance"]["pid"] for doc in router.publications()} == {winner.process.pid}
        assert len(router.list_replies()) == 1
        log = loser.log.read_text()
        assert f"pid {winner.process.pid} on " in log and "not serving it" in log, (log, winner.log.read_text())
        assert not loser.state_dir.exists()
        assert winner.stop() == 0
    finally:
        router.close()


def test_daemons_that_served_apart_keep_one_when_the_network_joins(tmp_path, started):
    """Both start while the router they connect to is down, so both serve; when it comes up,
    the one that announced itself later stops serving, brings its running job to a controlled
    stop and exits 1."""
    # the router's port, held (bound, not listening: connections are refused) so that no other
    # program takes it before the router does
    reserved = socket.socket()
    reserved.bind(("127.0.0.1", 0))
    endpoint = f"tcp/127.0.0.1:{reserved.getsockname()[1]}"
    try:
        pair = [_spawn(started, tmp_path / name, connect=(endpoint,), zenoh_extra="connect_wait_s = 0.5\n")
                for name in ("a", "b")]
        for d in pair:
            d.wait_serving()
            assert "not connected to all of" in d.log.read_text()
        beats = {}
        for d in pair:
            with d.client() as c:
                got: list[dict[str, Any]] = []
                c.subscribe(d.keys.status, lambda _k, doc: got.append(doc))
                beats[d.tmp.name] = until(lambda: got, 10, f"a heartbeat of {d.tmp.name}")[0]["instance"]
        later = max(pair, key=lambda d: (beats[d.tmp.name]["started_at"], beats[d.tmp.name]["id"]))
        earlier = next(d for d in pair if d is not later)
        assert earlier.process is not None and later.process is not None
        with later.client() as c:
            c.submit(job(id="long", drawing_speed_mm_s=SLOW_MM_S))
            wait_state(c, "long", {"running"})
    finally:
        reserved.close()
    router = Observer(_config("router", [endpoint], []), endpoint)
    try:
        assert later.process.wait(EXIT_S) == 1
        assert "announced itself earlier" in later.log.read_text() and earlier.alive()
        router.wait_beat(KEYS.status, earlier.process.pid)
        with earlier.client() as c:
            assert c.list(1)["counts"] and c.info("long")["error"] == "unknown_job"
    finally:
        router.close()
    assert earlier.stop() == 0
    store = JobStore(later.state_dir)
    try:
        record = store.get("long")
    finally:
        store.close()
    assert record is not None and record.state.value == "interrupted", record
    assert record.error is not None and record.error["error"] == "shutting_down", record.error
