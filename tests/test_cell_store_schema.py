"""Schema versions of the job database: a database made by the release before versioning is
migrated forward (a copy kept first, all in one transaction), a newer one is refused, and the
daemon refuses to start on it with the message."""

from __future__ import annotations

import json
import sqlite3
import time
from pathlib import Path

import pytest

from cell.jobs import JobState
from cell.retention import DAY_S, retention_pass
from cell.settings import RetentionSection
from cell.store import DB_FILE, JobStore, SchemaTooNewError, StorageError
from cell.store_schema import AUTO_VACUUM_INCREMENTAL, SCHEMA_VERSION
from support_daemon import Daemon, job

# The schema exactly as the release before versioning (commit a942963) created it: a literal
# snapshot, so this test keeps checking the upgrade from what is deployed even as the code moves on.
V1_DDL = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT UNIQUE NOT NULL,
    priority INTEGER NOT NULL,
    dry_run INTEGER NOT NULL,
    state TEXT NOT NULL,
    request TEXT,
    submitted_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    error TEXT,
    plan TEXT,
    execution TEXT
);
CREATE INDEX IF NOT EXISTS jobs_queue ON jobs (state, priority DESC, seq);
CREATE TABLE IF NOT EXISTS events (
    n INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id),
    state TEXT NOT NULL,
    at REAL NOT NULL,
    detail TEXT
);
CREATE INDEX IF NOT EXISTS events_job ON events (job_id, n);
"""
T0 = 1_700_000_000.0


def make_v1(state_dir: Path, extra_sql: str = "", t0: float = T0) -> Path:
    """A version-1 database as that release left it (WAL, no user_version): a done job with its
    plan, a failed one, and two queued dry runs (priority 0, then priority 5), from ``t0`` (UNIX
    time, s) on, a second apart."""
    state_dir.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(state_dir / DB_FILE, isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.executescript(V1_DDL + extra_sql)
    rows = [
        ("done-1", 0, "done", {"picture": {"contours": [[[0, 0], [1, 0], [1, 1]]]}}, None, {"metrics": {"cycle_time_s": 2.0}, "contours": []}),
        ("failed-1", 0, "failed", {"picture": {"contours": []}}, {"error": "unreachable", "message": "m"}, None),
        ("queued-low", 0, "queued", job(id="queued-low", dry_run=True), None, None),
        ("queued-high", 5, "queued", job(id="queued-high", dry_run=True), None, None),
    ]
    for k, (job_id, priority, state, request, error, plan) in enumerate(rows):
        at = t0 + k
        db.execute(
            "INSERT INTO jobs (id, priority, dry_run, state, request, submitted_at, updated_at, error, plan)"
            " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (job_id, priority, int(request.get("dry_run", False)), state, json.dumps(request), at, at,
             error and json.dumps(error), plan and json.dumps(plan)),
        )
        db.execute("INSERT INTO events (job_id, state, at) VALUES (?, 'queued', ?)", (job_id, at))
        if state != "queued":
            db.execute("INSERT INTO events (job_id, state, at, detail) VALUES (?, ?, ?, ?)",
                       (job_id, state, at + 0.5, error and json.dumps(error)))
    db.close()
    return state_dir / DB_FILE


def _pragma(path: Path, name: str) -> int:
    db = sqlite3.connect(path)
    try:
        return db.execute(f"PRAGMA {name}").fetchone()[0]
    finally:
        db.close()


def test_a_new_database_records_the_version_and_incremental_vacuum(tmp_path: Path) -> None:
    JobStore(tmp_path).close()
    assert _pragma(tmp_path / DB_FILE, "user_version") == SCHEMA_VERSION
    assert _pragma(tmp_path / DB_FILE, "auto_vacuum") == AUTO_VACUUM_INCREMENTAL
    assert list(tmp_path.glob("*.bak")) == []


def test_a_version_1_database_is_migrated_after_a_backup(tmp_path: Path) -> None:
    db = make_v1(tmp_path)
    store = JobStore(tmp_path)
    try:
        assert _pragma(db, "user_version") == SCHEMA_VERSION
        assert store.space()["auto_vacuum"] == AUTO_VACUUM_INCREMENTAL
        done = store.get("done-1")
        assert done.state == JobState.DONE and done.plan["metrics"] == {"cycle_time_s": 2.0} and done.pruned is None
        assert store.get("failed-1").error == {"error": "unreachable", "message": "m"}
        assert [e["state"] for e in store.events("done-1")] == ["queued", "done"]
        assert store.next_queued().id == "queued-high"
        # a job stored before briefs were: its brief is made from the request when read
        brief, _events = store.get_brief_with_events("done-1")
        assert brief.request == {"picture": {"omitted": {"contours": {"bytes": 21, "contours": 1, "points": 3}}}}
        store.insert("new-1", {"picture": {}})
        # retention works on the migrated rows
        report = retention_pass(store, lambda: RetentionSection(keep_full_days=1, keep_row_days=10, pause_s=0),
                                now=T0 + 2 * DAY_S)
        assert report.pruned == 2 and store.get("done-1").request is None
        assert store.get("queued-low").request is not None
    finally:
        store.close()
    (backup,) = tmp_path.glob(f"{DB_FILE}.v1-*.bak")
    with sqlite3.connect(backup) as old:  # the copy is the old database, whole
        assert old.execute("PRAGMA user_version").fetchone() == (0,)
        assert old.execute("SELECT id FROM jobs ORDER BY seq").fetchall() == [
            ("done-1",), ("failed-1",), ("queued-low",), ("queued-high",)]
        columns = [row[1] for row in old.execute("PRAGMA table_info(jobs)")]
        assert "pruned_at" not in columns
    JobStore(tmp_path).close()  # opening again: nothing more to migrate, no second copy
    assert len(list(tmp_path.glob("*.bak"))) == 1


def test_a_failing_migration_changes_nothing(tmp_path: Path) -> None:
    # an index already named like one the migration creates makes its third statement fail
    db = make_v1(tmp_path, "CREATE INDEX jobs_age ON jobs (seq);")
    with pytest.raises(StorageError, match=f"from schema version 1 to {SCHEMA_VERSION} failed .*already exists.*rolled back"):
        JobStore(tmp_path)
    assert _pragma(db, "user_version") == 0
    with sqlite3.connect(db) as check:
        columns = [row[1] for row in check.execute("PRAGMA table_info(jobs)")]
        assert "pruned_at" not in columns and "pruned" not in columns  # the ALTERs were rolled back
        assert check.execute("SELECT COUNT(*) FROM jobs").fetchone() == (4,)


def _newer(tmp_path: Path) -> tuple[Path, bytes]:
    JobStore(tmp_path / "state").close()
    db = tmp_path / "state" / DB_FILE
    newer = sqlite3.connect(db)
    newer.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    newer.close()  # the last connection: checkpointed into the file
    return db, db.read_bytes()


def test_a_newer_database_is_refused_and_left_alone(tmp_path: Path) -> None:
    db, before = _newer(tmp_path)
    with pytest.raises(SchemaTooNewError, match=f"schema version {SCHEMA_VERSION + 1}, newer than this release"):
        JobStore(tmp_path / "state")
    assert db.read_bytes() == before
    assert list((tmp_path / "state").glob("*.bak")) == []


def test_the_daemon_refuses_to_start_on_a_newer_database(tmp_path: Path) -> None:
    db, before = _newer(tmp_path)
    daemon = Daemon(tmp_path, state_dir=tmp_path / "state")
    assert daemon.spawn().wait(60) == 1
    log = daemon.log.read_text()
    assert f"has schema version {SCHEMA_VERSION + 1}, newer than this release understands ({SCHEMA_VERSION})" in log, log
    assert db.read_bytes() == before


def test_the_daemon_migrates_and_runs_the_old_queue(tmp_path: Path) -> None:
    make_v1(tmp_path / "state", t0=time.time())  # recent: retention leaves the finished jobs alone
    daemon = Daemon(tmp_path, state_dir=tmp_path / "state").start()
    try:
        with daemon.client() as client:
            assert client.info("done-1")["state"] == "done"
            for job_id in ("queued-high", "queued-low"):  # the old queue is planned (dry runs)
                assert client.follow(job_id, timeout_s=60)["state"] == "done"
    finally:
        assert daemon.stop() == 0, daemon.log.read_text()
    assert f"migrated to schema version {SCHEMA_VERSION}" in daemon.log.read_text()
