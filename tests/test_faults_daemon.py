"""Fault matrix against the daemon itself: kill -9 at every job state, a state directory on a
read-only or full file system, a corrupted database file, a bug in the intake. The table is in
docs/reliability.md.

Read-only and full disks are real: a small tmpfs mounted for the test (needs root, as in CI's
container); where mounting is not allowed those tests are skipped with the reason.
"""

from __future__ import annotations

import base64
import errno
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from cell.store import DB_FILE, JobStore
from drivers.sim import SimFaults
from support_daemon import (  # noqa: F401  (daemons: fixture)
    KEYS,
    ROOT,
    SLOW_MM_S,
    Daemon,
    at_rest,
    daemons,
    job,
    make_arm,
    stop_all,
    wait_accepted,
    wait_state,
)
from support_executor_faults import FAILING_JOB, INJECTED, site_dir
from support_wait import until

LOGO = base64.b64encode((ROOT / "config" / "samples" / "logo.png").read_bytes()).decode()
START_S = 30.0


def _states(state_dir: Path, ids: list[str]) -> dict[str, str]:
    store = JobStore(state_dir)
    try:
        return {i: store.get(i).state.value for i in ids}  # type: ignore[union-attr]
    finally:
        store.close()


def _ran_once(events: list[dict[str, str]]) -> bool:
    states = [e["state"] for e in events]
    return states.count("running") == 1 and states[-1] == "done" and states.count("done") == 1


def test_kill_9_at_every_job_state_then_restart(daemons) -> None:
    arm = make_arm(faults=SimFaults(refuse_power_on=True))  # holds the first job in "ready"
    try:
        d = daemons(arm, sub="cell")
        with d.client() as c:
            c.submit(job(id="was-ready"))
            wait_state(c, "was-ready", {"ready"})
            c.submit({"id": "was-planning", "picture": {"format": "png", "data_base64": LOGO}, "dry_run": True})
            c.submit(job(id="was-queued", dry_run=True))
            wait_state(c, "was-planning", {"planning"})
        d.kill()
        ids = ["was-ready", "was-planning", "was-queued"]
        assert _states(d.state_dir, ids) == {"was-ready": "ready", "was-planning": "planning", "was-queued": "queued"}
        assert arm.accepted_setpoints == 0
        arm.faults.refuse_power_on = False

        d = daemons(arm, sub="cell")  # same state folder
        with d.client() as c:
            for job_id in ids:
                assert c.follow(job_id, timeout_s=60)["state"] == "done", job_id
            ready_events = c.info("was-ready")["events"]
            assert [e["state"] for e in ready_events][:4] == ["queued", "planning", "ready", "queued"]
            assert _ran_once(ready_events)
            c.submit(job(id="was-running", drawing_speed_mm_s=SLOW_MM_S))
            wait_state(c, "was-running", {"running"})
            wait_accepted(arm, arm.accepted_setpoints + 50)  # streaming
        d.kill()
        assert at_rest(arm)  # the connection dropped with the process: the arm stopped
        n_after_kill = arm.accepted_setpoints

        d = daemons(arm, sub="cell")
        with d.client() as c:
            info = c.info("was-running")
            assert info["state"] == "interrupted" and info["error"]["error"] == "daemon_restarted"
            assert c.submit(job(id="after"))["state"] == "queued"
            assert c.follow("after", timeout_s=60)["state"] == "done"
            listed = c.list(50)
        assert arm.accepted_setpoints > n_after_kill  # the interrupted job was never resumed: only "after" ran
        assert sorted(j["id"] for j in listed["jobs"]) == sorted([*ids, "was-running", "after"])
    finally:
        arm.close()


@contextmanager
def tmpfs(where: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` mounted at ``where`` (the tests run as root, as CI does: a failed mount fails)."""
    where.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    assert done.returncode == 0, f"cannot mount a tmpfs (run the tests as root): {done.stderr.decode().strip()}"
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)


def _refused_to_start(d: Daemon) -> str:
    assert d.spawn().wait(START_S) == 1
    return d.log.read_text()


def test_read_only_state_directory_refuses_to_start(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "ro", "1m") as mount:
        (mount / "state").mkdir()
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
        log = _refused_to_start(Daemon(tmp_path, state_dir=mount / "state"))
    assert "cannot open the job database" in log or "is unusable" in log, log


def _fill(folder: Path) -> Path:
    filler = folder / "filler"
    with filler.open("wb", buffering=0) as f:  # unbuffered: nothing left to flush at close on a full disk
        try:
            while True:
                f.write(b"\0" * 65536)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    return filler


def test_full_disk_refuses_submissions_and_recovers(daemons, tmp_path: Path) -> None:
    with tmpfs(tmp_path / "small", "2m") as mount:
        d = daemons(state_dir=mount / "state", sub="cell")
        with d.client() as c:
            assert c.follow(c.submit(job(id="before", dry_run=True))["id"], timeout_s=30)["state"] == "done"
            filler = _fill(mount)
            accepted, refusal = [], None
            for i in range(200):  # free pages inside the database may take a few more
                reply = c.submit(job(id=f"full-{i}", dry_run=True))
                if "state" not in reply:
                    refusal = reply
                    break
                accepted.append(reply["id"])
            assert refusal is not None and refusal["error"] == "storage_error", refusal
            assert d.alive() and c.list(1)["counts"]  # still serving reads and the heartbeat
            filler.unlink()
            assert c.submit(job(id="after", dry_run=True))["state"] == "queued"
            assert c.follow("after", timeout_s=30)["state"] == "done"
            for job_id in accepted:  # accepted while filling: planned and recorded, or still to be
                assert c.follow(job_id, timeout_s=30)["state"] == "done", job_id
            assert c.info(refusal["id"])["error"] == "unknown_job"  # refused: never became a job
        assert d.stop() == 0


@pytest.mark.parametrize("damage", ["garbage", "torn_page"])
def test_corrupted_database_refuses_to_start_and_keeps_the_file(tmp_path: Path, damage: str) -> None:
    state = tmp_path / "state"
    store = JobStore(state)
    for i in range(200):
        store.insert(f"job-{i}", job(id=f"job-{i}"))
    store.close()  # checkpoints the WAL into the main file
    db = state / DB_FILE
    data = bytearray(db.read_bytes())
    if damage == "garbage":
        data[:] = b"this is not an SQLite database" * 100
    else:
        page = 4096
        data[3 * page:4 * page] = bytes(range(256)) * (page // 256)
    db.write_bytes(bytes(data))
    log = _refused_to_start(Daemon(tmp_path, state_dir=state))
    assert "is unusable" in log and "move it aside" in log, log
    assert db.read_bytes() == bytes(data)  # left as it was, for a person to look at


def test_a_submission_the_intake_fails_on_is_refused_in_public_and_the_daemon_goes_on(tmp_path: Path) -> None:
    """A bug in the intake on one submission (injected: its JSON parse raises, through
    tests/support_executor_faults.py): by get the reply is ``internal_error`` with the job's id;
    by put the same refusal is published on ``jobs/rejected`` (it used to be only logged: the job
    was lost without a word); nothing is stored for it, and the next job runs."""
    d = Daemon(tmp_path, site_dir=site_dir(tmp_path / "site", "intake_json"))
    try:
        d.start()
        with d.client() as c:
            rejected: list[dict] = []
            c.subscribe(KEYS.rejected, lambda _k, doc: rejected.append(doc))
            bad = job(id=FAILING_JOB, dry_run=True)
            reply = c.submit(bad)
            assert reply["error"] == "internal_error" and reply["id"] == FAILING_JOB, reply
            c.enqueue(bad)
            heard = until(lambda: [r for r in rejected if r.get("id") == FAILING_JOB], 20,
                          lambda: f"refusals heard {rejected}\n{d.log.read_text()[-3000:]}")
            assert heard[0]["error"] == "internal_error", heard
            assert c.info(FAILING_JOB)["error"] == "unknown_job"
            assert c.submit(job(id="after", dry_run=True)) == {"id": "after", "state": "queued"}
            assert c.follow("after", timeout_s=60)["state"] == "done"
        log_text = d.log.read_text()
        assert log_text.count("a submission failed inside the daemon") == 2 and INJECTED in log_text
    finally:
        stop_all([d])
