"""Retention of finished jobs on a real SQLite store: what is pruned, what is deleted, what is never
touched, that the work comes in bounded steps, and that the file shrinks; plus the settings."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

import pytest

from cell.jobs import JobState
from cell.retention import DAY_S, retention_pass
from cell.settings import RetentionSection, SettingsError, load_settings
from cell.store import DB_FILE, PLAN_KEPT, JobStore

BIG = "x" * 200_000  # a picture-sized request field, bytes
PLAN = {"contours": [{"points": [[0.0, 0.0]] * 5000}], "trajectory": {"n": 1}, "metrics": {"cycle_time_s": 1.5},
        "period_s": 0.008, "validation": {"ok": True}}
EXECUTION = {"sent": 120, "late_cycles": 0}
FAIL = {"error": "unreachable", "message": "out of reach"}


def _finish(store: JobStore, job_id: str, final: JobState) -> None:
    """Take a fresh job through the states to ``final``."""
    store.insert(job_id, {"id": job_id, "picture": BIG})
    if final == JobState.CANCELLED:
        store.transition(job_id, final)
        return
    store.transition(job_id, JobState.PLANNING)
    if final == JobState.FAILED:
        store.transition(job_id, final, error=FAIL, plan=PLAN)
        return
    store.transition(job_id, JobState.READY, plan=PLAN)
    store.transition(job_id, JobState.RUNNING)
    store.transition(job_id, final, execution=EXECUTION,
                     error={"error": "daemon_restarted", "message": "x"} if final == JobState.INTERRUPTED else None)


def _settings(**fields) -> RetentionSection:
    return RetentionSection(**{"keep_full_days": 1.0, "keep_row_days": 2.0, "pause_s": 0.0, **fields})


@pytest.fixture()
def store(tmp_path: Path):
    s = JobStore(tmp_path)
    yield s
    s.close()


def _unfinished(store: JobStore) -> dict[str, JobState]:
    """One job in each state retention must never touch."""
    paths = {"q": (), "p": (JobState.PLANNING,), "r": (JobState.PLANNING, JobState.READY),
             "u": (JobState.PLANNING, JobState.READY, JobState.RUNNING)}
    for job_id, path in paths.items():
        store.insert(job_id, {"id": job_id, "picture": BIG})
        for state in path:
            store.transition(job_id, state, plan=PLAN if state == JobState.READY else None)
    return {job_id: path[-1] if path else JobState.QUEUED for job_id, path in paths.items()}


def test_prune_after_keep_full_then_delete_after_keep_row_never_unfinished(store: JobStore) -> None:
    finals = {f"f-{s.value}": s for s in (JobState.DONE, JobState.FAILED, JobState.CANCELLED, JobState.INTERRUPTED)}
    for job_id, state in finals.items():
        _finish(store, job_id, state)
    unfinished = _unfinished(store)
    events_before = {j: store.events(j) for j in finals}
    now = time.time()

    # younger than keep_full: nothing happens
    report = retention_pass(store, _settings, now=now + 0.9 * DAY_S)
    assert (report.pruned, report.deleted) == (0, 0)
    assert all(store.get(j).request is not None and store.get(j).pruned is None for j in finals)

    # past keep_full: request and the bulky plan go; state, events, error, metrics, execution stay
    report = retention_pass(store, _settings, now=now + 1.1 * DAY_S)
    assert (report.pruned, report.deleted) == (len(finals), 0)
    for job_id, state in finals.items():
        record = store.get(job_id)
        assert record.state == state and record.request is None
        assert record.pruned is not None and now <= record.pruned["at"] <= time.time()
        assert "request" in record.pruned["dropped"]
        if state in (JobState.CANCELLED,):
            assert record.plan is None and record.pruned["dropped"] == ["request"]
        else:
            assert record.plan == {k: v for k, v in PLAN.items() if k in PLAN_KEPT}
            assert record.plan["metrics"] == PLAN["metrics"] and "contours" not in record.plan
            assert record.pruned["dropped"] == ["request", "plan"]
        assert store.events(job_id) == events_before[job_id]
    assert store.get("f-failed").error == FAIL
    assert store.get("f-done").execution == EXECUTION
    assert store.get("f-interrupted").error["error"] == "daemon_restarted"

    # past keep_row: the finished rows and their events go; unfinished jobs are untouched throughout
    report = retention_pass(store, _settings, now=now + 2.1 * DAY_S)
    assert (report.pruned, report.deleted) == (0, len(finals))
    assert all(store.get(j) is None and store.events(j) == [] for j in finals)
    for job_id, state in unfinished.items():
        record = store.get(job_id)
        assert record.state == state and record.request["picture"] == BIG and record.pruned is None
    assert retention_pass(store, _settings, now=now + 1000 * DAY_S).deleted == 0
    assert store.next_queued().id == "q"


def test_work_is_chunked_by_rows_bytes_and_pages(store: JobStore, tmp_path: Path) -> None:
    for i in range(12):
        _finish(store, f"j{i:02d}", JobState.DONE)
    now = time.time()
    # rows: at most 5 jobs per step
    settings = _settings(rows_per_step=5, bytes_per_step=10**9, pages_per_step=100)
    report = retention_pass(store, lambda: settings, now=now + 1.5 * DAY_S)
    prunes = [n for kind, n in report.step_counts if kind == "prune"]
    assert report.pruned == 12 and prunes == [5, 5, 2, 0]
    pages = [n for kind, n in report.step_counts if kind == "reclaim"]
    assert pages[-1] == 0 and max(pages) == 100 and sum(pages) == report.pages_freed > 5 * 100
    assert store.space()["free_pages"] == 0

    # bytes: each job carries ~260 kB (request 200 kB + plan); a step stops at the job that
    # reaches the budget: 500 kB -> 2 jobs a step
    for i in range(6):
        _finish(store, f"k{i}", JobState.DONE)
    report = retention_pass(store, lambda: _settings(bytes_per_step=500_000, pages_per_step=64),
                            now=now + 1.5 * DAY_S)
    assert [n for kind, n in report.step_counts if kind == "prune"] == [2, 2, 2, 0]
    assert max(n for kind, n in report.step_counts if kind == "reclaim") <= 64


def test_space_is_given_back_to_the_file_system(tmp_path: Path) -> None:
    store = JobStore(tmp_path)
    for i in range(20):
        _finish(store, f"j{i}", JobState.DONE)
    store.close()  # checkpoint: the file holds everything
    db = tmp_path / DB_FILE
    full = db.stat().st_size
    store = JobStore(tmp_path)
    assert store.space()["auto_vacuum"] == 2  # incremental, set when the file was created
    report = retention_pass(store, _settings, now=time.time() + 1.5 * DAY_S)
    store.close()
    assert report.pruned == 20 and report.pages_freed > 0
    assert db.stat().st_size < full / 5, (db.stat().st_size, full)
    with sqlite3.connect(db) as check:
        assert check.execute("PRAGMA integrity_check").fetchone() == ("ok",)


def test_disabled_retention_does_nothing(store: JobStore) -> None:
    _finish(store, "old", JobState.DONE)
    report = retention_pass(store, lambda: _settings(enabled=False), now=time.time() + 1000 * DAY_S)
    assert report.steps == 0 and store.get("old").request is not None


def test_settings_defaults_fractions_and_validation(tmp_path: Path) -> None:
    defaults = load_settings().retention
    assert defaults.enabled and (defaults.keep_full_days, defaults.keep_row_days) == (30.0, 365.0)
    config = tmp_path / "cell.toml"
    config.write_text("[retention]\nkeep_full_days = 0.000694\nkeep_row_days = 0.0035\n")
    retention = load_settings(config).retention
    assert retention.keep_full_days * DAY_S == pytest.approx(60.0, rel=1e-3)
    for bad, word in (("keep_full_days = 2.0\nkeep_row_days = 1.0", "keep_row_days"),
                      ("keep_full_days = 0", "keep_full_days"), ("pages_per_step = 0", "pages_per_step"),
                      ("keep_days = 3", "keep_days")):
        config.write_text(f"[retention]\n{bad}\n")
        with pytest.raises(SettingsError, match=word):
            load_settings(config)


def test_a_job_read_during_deletion_comes_with_its_events_or_not_at_all(store: JobStore) -> None:
    """``get_brief_with_events`` (what ``jobs/<id>/info`` replies from) never pairs a job with the empty
    event list a deletion between two reads would leave."""
    ids = [f"race-{k}" for k in range(150)]
    for job_id in ids:
        _finish(store, job_id, JobState.DONE)
    deleter = threading.Thread(target=lambda: retention_pass(store, lambda: _settings(rows_per_step=1), now=time.time() + 2.1 * DAY_S))
    seen_with_events = 0
    deleter.start()
    while deleter.is_alive():
        for job_id in ids:
            found = store.get_brief_with_events(job_id)
            if found is None:
                continue
            record, events = found
            assert [e["state"] for e in events] == ["queued", "planning", "ready", "running", "done"], (job_id, events)
            assert record.state == JobState.DONE
            seen_with_events += 1
    deleter.join()
    assert seen_with_events > 0 and all(store.get_brief_with_events(j) is None for j in ids)
