"""Who may command the cell (docs/security.md): the shipped secure configs, a real site router
process (mutual TLS, user/password, access control) on loopback, the real daemon connected to it
as a client, a simulated arm in this process. One router and one daemon serve the whole module.
"""

from __future__ import annotations

import json
import queue
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from cell.client import CellClientError
from cell.store import JobStore
from drivers.sim import SimulatedArm
from support_daemon import KEYS, free_port, job, make_arm, planned, wait_state
from support_security import Router, SecureClient, SecureDaemon, client_config, make_cell_folder, make_certs
from support_wait import until


class Cell:
    """The module's router, daemon and arm, and sessions of any user."""

    def __init__(self, folder: Path, passwords: dict[str, str], router: Router, daemon: SecureDaemon,
                 arm: SimulatedArm) -> None:
        self.folder, self.passwords, self.router, self.daemon, self.arm = folder, passwords, router, daemon, arm

    def config(self, user: str | None, password: str | None = None, cert: str | None = "operator",
               mode: str = "client", cert_folder: Path | None = None) -> zenoh.Config:
        """A session config for ``user`` (its own password unless ``password``)."""
        if user is not None and password is None:
            password = self.passwords[user]
        return client_config(self.folder, self.router.endpoint, user, password, cert=cert, mode=mode,
                             cert_folder=cert_folder)

    def client(self, user: str, timeout_s: float = 2.0) -> SecureClient:
        """A client-mode session of ``user`` (with its own certificate)."""
        return SecureClient(KEYS, self.config(user, cert=user), timeout_s)

    def job_ids(self) -> set[str]:
        """Every job in the daemon's store (read directly, not through Zenoh)."""
        store = JobStore(self.daemon.state_dir)
        try:
            return {r.id for r in store.list(10_000)}
        finally:
            store.close()


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cell]:
    folder = tmp_path_factory.mktemp("secure-cell")
    passwords = make_cell_folder(folder)
    router = Router(folder, f"tls/127.0.0.1:{free_port()}", passwords["operator"]).start()
    arm = make_arm()
    daemon: SecureDaemon | None = None
    try:
        daemon = SecureDaemon(folder, router, passwords["operator"], arm).start()
        yield Cell(folder, passwords, router, daemon, arm)
    finally:
        if daemon is not None and daemon.alive():
            assert daemon.stop() == 0, daemon.log.read_text()
        arm.close()
        assert router.stop() == 0, router.log.read_text()


def no_reply(client: SecureClient, key: str, payload: str | None = None) -> float:
    """Assert a get on ``key`` gets no reply; how long it took to return, s."""
    started = time.monotonic()
    with pytest.raises(CellClientError, match="no reply"):
        client.query(key, payload)
    return time.monotonic() - started


def test_operator_job_runs_and_a_viewer_can_neither_submit_nor_cancel_nor_set_the_speed_nor_calibrate(cell: Cell) -> None:
    doc = job(id="op-square")
    with cell.client("operator", timeout_s=10) as op, cell.client("viewer") as viewer:
        assert op.submit(doc) == {"id": "op-square", "state": "queued"}
        wait_state(op, "op-square", {"running"}, timeout_s=60)
        refused_s = [
            no_reply(viewer, KEYS.job_cancel("op-square")),
            no_reply(viewer, KEYS.job_speed("op-square"), '{"percent": 50}'),
            no_reply(viewer, KEYS.calibrate("plane"), '{"joints_rad": [[0, 0, 0, 0, 0, 0]]}'),
            no_reply(viewer, KEYS.submit, '{"id": "viewer-get", "picture": {"contours": [[[0,0],[9,0],[9,9]]]}}'),
            no_reply(viewer, f"{KEYS.root}/**"),
        ]
        viewer.enqueue(job(id="viewer-put", dry_run=True))
        # the operator may set the speed (100 %: the stream stays the plan itself, checked below)
        speed = op.speed("op-square", 100)
        assert speed == {"id": "op-square", "state": "running", "percent": 100.0} or speed["error"] == "not_running"
        final = op.follow("op-square", timeout_s=60)
        assert final["state"] == "done", final
        events = [e["state"] for e in op.info("op-square")["events"]]
        listed = {j["id"] for j in op.list()["jobs"]}
        # the router refused the viewer's put (a positive event after it was handled): it was dropped
        until(lambda: any("Username(viewer)" in line and KEYS.enqueue in line for line in cell.router.refusals()["acl"]),
              10, lambda: f"the router refusing the viewer's put: {cell.router.refusals()['acl']}")
        assert "viewer-get" not in cell.job_ids() and "viewer-put" not in cell.job_ids()
        assert "viewer-get" not in listed and "viewer-put" not in listed
        # the operator may cancel
        assert op.submit(job(id="op-cancel"))["state"] == "queued"
        assert op.cancel("op-cancel")["state"] in {"cancelled", "running"}
        assert op.follow("op-cancel", timeout_s=30)["state"] == "cancelled"
    assert events == ["queued", "planning", "ready", "running", "done"]
    assert len(cell.arm.recorded_setpoints()) == len(planned(doc).trajectory.q)  # op-cancel never moved it
    assert max(refused_s) < 0.5, refused_s  # the router answers a refused get at once, no timeout


def test_viewer_reads_status_list_and_info_but_not_the_wildcard(cell: Cell) -> None:
    beats: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
    everything: list[str] = []
    with cell.client("viewer") as viewer, cell.client("viewer") as wildcard:
        # refused as a whole (in a session of its own: a session hands what its allowed
        # subscribers receive to every matching local subscriber, this one included)
        wildcard.subscribe(f"{KEYS.root}/**", lambda k, _doc: everything.append(k))
        viewer.subscribe(KEYS.status, lambda _k, doc: beats.put(doc))
        first = beats.get(timeout=5)
        second = beats.get(timeout=5)
        assert first["cell"] == "cell1" and second["seq"] > first["seq"]
        assert "counts" in viewer.list(5)  # viewers may query jobs/list, jobs/<id>/info and .../request
        assert viewer.info("no-such-job")["error"] == "unknown_job"
        assert viewer.request("no-such-job")["error"] == "unknown_job"
        with cell.client("operator") as op:
            doc = job(id="viewer-reads", dry_run=True)
            assert op.submit(doc)["state"] == "queued"
        # the whole request, picture included
        assert viewer.request("viewer-reads")["request"]["picture"] == doc["picture"]
        alive = list(viewer.session.liveliness().get(KEYS.alive, timeout=2))
        assert len(alive) == 1
    assert everything == []


@pytest.mark.parametrize(("cert", "user"), [("viewer", "operator"), ("operator", "viewer"), ("guest", "operator")])
def test_a_role_needs_its_own_certificate_with_its_password(cell: Cell, cert: str, user: str) -> None:
    """Certificate and user name together make the role: a viewer's (or a guest's) certificate with
    the operator's password, or the operator's certificate with the viewer's password, gets no
    role at all (cannot submit, cannot even read); the operator's own pair can submit."""
    mixed = f"mixed-{cert}-{user}"
    with SecureClient(KEYS, cell.config(user, cert=cert), timeout_s=2) as wrong:
        assert len(list(wrong.session.info.routers_zid())) == 1  # authenticated: the CA and password are good
        no_reply(wrong, KEYS.submit, json.dumps(job(id=mixed, dry_run=True)))
        wrong.enqueue(job(id=f"{mixed}-put", dry_run=True))
        no_reply(wrong, KEYS.list)
    with SecureClient(KEYS, cell.config("operator", cert="operator"), timeout_s=10) as right:
        assert right.submit(job(id=f"right-{cert}-{user}", dry_run=True))["state"] == "queued"
        assert right.follow(f"right-{cert}-{user}", timeout_s=60)["state"] == "done"
    assert not {mixed, f"{mixed}-put"} & cell.job_ids()
    assert cell.router.refusals()["no_policy"]


@pytest.mark.parametrize("mode", ["client", "peer"])
@pytest.mark.parametrize("who", ["wrong password", "no credentials", "no certificate", "unknown role"])
def test_others_get_nothing(cell: Cell, who: str, mode: str) -> None:
    config = {
        "wrong password": lambda: cell.config("operator", "not-the-password", mode=mode),
        "no credentials": lambda: cell.config(None, mode=mode),
        "no certificate": lambda: cell.config("operator", cert=None, mode=mode),
        "unknown role": lambda: cell.config("guest", cert="guest", mode=mode),
    }[who]()
    before = cell.job_ids()
    no_policy = len(cell.router.refusals()["no_policy"])
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        assert mode == "client" and who != "unknown role"  # a client that cannot connect raises
        return
    with session:
        routers, peers = list(session.info.routers_zid()), list(session.info.peers_zid())
        if who == "unknown role":
            assert len(routers) == 1  # authenticated, but no policy: the ACL's default deny
        else:
            assert routers == [] and peers == [], (routers, peers)  # peer mode: open() did not raise
        started = time.monotonic()
        replies = list(session.get(KEYS.submit, payload='{"picture": {"contours": [[[0,0],[9,0],[9,9]]]}}', timeout=2))
        replies += list(session.get(KEYS.list, timeout=2))
        assert replies == [] and time.monotonic() - started < 1.0
        if who == "unknown role":  # connected: the router denies every message of this session, and says so
            until(lambda: len(cell.router.refusals()["no_policy"]) > no_policy, 10, "the router's default deny")
        # else no router and no peer (asserted above): nothing this session sends goes anywhere
        session.put(KEYS.enqueue, '{"id": "intruder", "picture": {"contours": [[[0,0],[9,0],[9,9]]]}}')
    assert cell.job_ids() == before


def test_refusals_are_logged_where_they_are_seen(cell: Cell, tmp_path: Path) -> None:
    """Zenoh refuses before the daemon sees anything: those refusals are in the router's log; the
    daemon logs the refusals it makes itself (here a duplicate id)."""
    with cell.client("viewer") as viewer:
        no_reply(viewer, KEYS.submit, "{}")
    other_ca = tmp_path / "other-ca"
    make_certs(other_ca, "operator")  # the same names, signed by another CA
    plain_tcp = cell.config("operator", cert=None)
    plain_tcp.insert_json5("connect/endpoints", json.dumps([cell.router.endpoint.replace("tls/", "tcp/")]))
    plain_tcp.insert_json5("connect/timeout_ms", "1000")
    for config in (cell.config("operator", "bad-password"), cell.config(None), cell.config("operator", cert=None),
                   cell.config("operator", cert_folder=other_ca), plain_tcp):
        with pytest.raises(zenoh.ZError):
            zenoh.open(config)
    with cell.client("guest"), cell.client("operator") as op:
        assert op.submit(job(id="twice", dry_run=True))["state"] == "queued"
        assert op.submit(job(id="twice", dry_run=True))["error"] == "duplicate_id"
    until(lambda: "submission twice on jobs/submit refused: duplicate_id" in cell.daemon.log.read_text(), 5,
          lambda: f"the refusal in the daemon's log: {cell.daemon.log.read_text()}")
    refusals = cell.router.refusals()
    assert all(refusals.values()), refusals
    assert any("Username(viewer)" in line and "Query (ingress) on tracecell/cell1/jobs/submit" in line
               for line in refusals["acl"]), refusals["acl"]
