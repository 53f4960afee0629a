"""The durable queue: ordering, transitions, events, restart rules, persistence across opens."""

from __future__ import annotations

import json

import pytest

from cell.jobs import JobState
from cell.store import DuplicateJobError, JobStore, TransitionError, UnknownJobError


@pytest.fixture()
def store(tmp_path):
    s = JobStore(tmp_path)
    yield s
    s.close()


def test_queue_order_is_priority_then_fifo(store):
    store.insert("a", {"id": "a"})
    store.insert("b", {"id": "b"}, priority=5)
    store.insert("c", {"id": "c"})
    store.insert("d", {"id": "d"}, priority=5)
    order = []
    while (job := store.next_queued()) is not None:
        order.append(job.id)
        store.transition(job.id, JobState.PLANNING)
    assert order == ["b", "d", "a", "c"]


def test_duplicate_id_is_refused(store):
    store.insert("a", {"id": "a"})
    with pytest.raises(DuplicateJobError):
        store.insert("a", {"id": "a"})


def test_transitions_record_events_and_refuse_illegal_moves(store):
    store.insert("a", {"id": "a"})
    store.transition("a", JobState.PLANNING)
    store.transition("a", JobState.READY, plan={"metrics": {"x": 1.0}})
    store.transition("a", JobState.RUNNING)
    done = store.transition("a", JobState.DONE, execution={"sent": 3})
    assert done.plan == {"metrics": {"x": 1.0}} and done.execution == {"sent": 3}
    assert [e["state"] for e in store.events("a")] == ["queued", "planning", "ready", "running", "done"]
    times = [e["at"] for e in store.events("a")]
    assert times == sorted(times)
    with pytest.raises(TransitionError):
        store.transition("a", JobState.CANCELLED)
    with pytest.raises(UnknownJobError):
        store.transition("nope", JobState.CANCELLED)


def test_rejected_job_is_stored_failed(store):
    record = store.insert("bad", None, state=JobState.FAILED, error={"error": "invalid_json", "message": "x"})
    assert record.state is JobState.FAILED and record.error["error"] == "invalid_json"
    assert store.next_queued() is None


def test_restart_rules_survive_reopening(tmp_path):
    store = JobStore(tmp_path)
    for job_id in ("run", "plan", "ready", "q1", "q2", "done"):
        store.insert(job_id, {"id": job_id})
    for job_id, path in {
        "run": [JobState.PLANNING, JobState.READY, JobState.RUNNING],
        "plan": [JobState.PLANNING],
        "ready": [JobState.PLANNING, JobState.READY],
        "done": [JobState.PLANNING, JobState.DONE],
    }.items():
        for state in path:
            store.transition(job_id, state)
    store.close()

    reopened = JobStore(tmp_path)
    changed = {r.id: r.state for r in reopened.recover()}
    assert changed == {"run": JobState.INTERRUPTED, "plan": JobState.QUEUED, "ready": JobState.QUEUED}
    assert reopened.get("run").error["error"] == "daemon_restarted"
    assert reopened.get("done").state is JobState.DONE
    assert reopened.count(JobState.QUEUED) == 4
    assert reopened.get("q1").request == {"id": "q1"}
    reopened.close()


def test_list_newest_first_with_state_filter(store):
    for job_id in ("a", "b", "c"):
        store.insert(job_id, {"id": job_id})
    store.transition("b", JobState.CANCELLED)
    assert [r.id for r in store.list(10)] == ["c", "b", "a"]
    assert [r.id for r in store.list(10, (JobState.CANCELLED,))] == ["b"]
    assert [r.id for r in store.list(1)] == ["c"]


def test_plan_summary_with_the_job_whole_report_apart(store):
    report = {
        "contours": [{"points": [[0.0, 0.0], [1.0, 2.0]], "closed": True}],
        "trajectory": {"samples": 3, "segments": [{"label": "draw:0"}]},
        "metrics": {"draw_length_mm": 2.2, "max_deviation_mm": float("nan")},
        "validation": {"passed": True},
    }
    store.insert("p", {"id": "p"})
    assert store.plan_text("p") is None and store.plan_text("nobody") is None
    store.transition("p", JobState.PLANNING)
    store.transition("p", JobState.READY, plan=report)
    record = store.get("p")
    assert set(record.plan) == {"metrics", "validation"}  # no contours, no trajectory
    assert record.plan["validation"] == {"passed": True}
    whole = json.loads(store.plan_text("p"))  # standard JSON: NaN became null
    assert whole["contours"] == report["contours"] and whole["trajectory"] == report["trajectory"]
    assert whole["metrics"]["max_deviation_mm"] is None
    listed = store.list(10)[0]
    assert listed.id == "p" and listed.plan is None and listed.request is None  # summaries only
