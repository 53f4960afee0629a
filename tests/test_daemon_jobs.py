"""The daemon as a real process: real Zenoh sessions (peer, loopback, free ports, no multicast),
a real simulated arm over TCP (in this process, so its recorded setpoints can be checked, or
inside the daemon), and the real planner.

Small contours are used so that plans are quick and streams last a few seconds.
"""

from __future__ import annotations

import base64
import json
import os
from typing import Any

import numpy as np
import pytest
import zenoh

from cell.store import JobStore
from cell.robot import load_cell_robot
from support_daemon import (  # noqa: F401  (arm, daemons: fixtures)
    KEYS,
    ROBOT,
    ROOT,
    SLOW_MM_S,
    SQUARE,
    arm,
    at_rest,
    daemons,
    job,
    planned,
    submit_until_drawing,
    wait_accepted,
    wait_state,
)
from support_wait import until


# -- tests ---------------------------------------------------------------------------------------


def test_submit_to_done_streams_exactly_the_validated_plan(daemons, arm):
    d = daemons(arm)
    doc = job(id="square-1")
    expected = planned(doc)
    assert expected.validation.passed
    statuses: list[dict[str, Any]] = []
    with d.client() as c:
        reply = c.submit(doc)
        assert reply == {"id": "square-1", "state": "queued"}
        final = c.follow("square-1", statuses.append, timeout_s=60)
        assert final["state"] == "done", final
        info = c.info("square-1")
        whole = c.plan("square-1")
        assert c.plan("no-such-job")["error"] == "unknown_job"
    states = [e["state"] for e in info["events"]]
    assert states == ["queued", "planning", "ready", "running", "done"]
    recorded = arm.recorded_joints_rad()
    assert recorded.shape == expected.trajectory.q.shape
    np.testing.assert_allclose(recorded, expected.trajectory.q, atol=1e-7)  # wire: 1e-6 deg
    progress = [s["progress"] for s in statuses if "progress" in s]
    assert progress and progress[-1]["fraction"] == pytest.approx(1.0)
    assert info["plan"]["validation"]["passed"] and info["execution"]["sent"] == len(expected.trajectory.q)
    causes = info["execution"]["late_causes"]  # every late cycle has one cause
    assert sum(causes[k] for k in ("run_queue", "on_cpu", "lock", "wake")) == info["execution"]["late_cycles"]
    # info carries the plan's summary; the contours and the trajectory summary are on jobs/<id>/plan
    assert "contours" not in info["plan"] and "trajectory" not in info["plan"]
    report = expected.to_dict()
    assert whole["id"] == "square-1"
    assert whole["plan"]["contours"] == json.loads(json.dumps(report["contours"]))
    assert whole["plan"]["trajectory"]["samples"] == len(expected.trajectory.q)
    assert {k: v for k, v in whole["plan"].items() if k not in ("contours", "trajectory")} == info["plan"]


def test_bad_jobs_fail_with_their_error_and_the_next_job_completes(daemons):
    d = daemons()
    noise = base64.b64encode(os.urandom(300)).decode()
    with d.client() as c:
        malformed = c.submit({"picture": {"contours": [SQUARE]}, "drawing_speed": 3})
        assert malformed["state"] == "failed" and malformed["error"] == "invalid_job"
        assert c.submit_raw("{not json")["error"] == "invalid_json"
        unreadable = c.submit({"id": "noise", "picture": {"format": "png", "data_base64": noise}})
        far = c.submit(job([[5000.0 + x, y] for x, y in SQUARE], id="far"))
        good = c.submit(job(id="good", dry_run=True))
        assert c.follow("noise")["error"]["error"] == "unreadable_picture"
        assert c.follow("far")["error"]["error"] == "unreachable"
        assert c.follow(good["id"], timeout_s=60)["state"] == "done"
        assert c.info(malformed["id"])["state"] == "failed"
    assert unreadable["state"] == far["state"] == "queued"
    assert d.alive()


def test_info_stays_small_whatever_the_picture_and_the_whole_request_is_on_its_own_key(daemons):
    """Two picture jobs 1000x apart in size (bytes that are no picture: the planner fails them at
    once, so both records end alike): their info replies are a few hundred bytes and as long as
    each other; jobs/<id>/request returns each picture byte for byte."""
    d = daemons()
    pictures = {"small": os.urandom(3_000), "large": os.urandom(3_000_000)}
    info_text: dict[str, str] = {}
    with d.client(timeout_s=30) as c:
        for name, data in pictures.items():
            doc = {"id": name, "picture": {"format": "png", "data_base64": base64.b64encode(data).decode()},
                   "placement": {"width_mm": 40.0}, "priority": 7}
            assert c.submit(doc)["state"] == "queued"
            assert c.follow(name, timeout_s=60)["error"]["error"] == "unreadable_picture"
            info = c.info(name)
            info_text[name] = json.dumps(info, separators=(",", ":"))
            assert info["request"]["picture"] == {
                "format": "png", "mode": "outline", "fill_spacing_mm": 1.0, "fill_angle_deg": 45.0,
                "omitted": {"data_base64": {"bytes": len(doc["picture"]["data_base64"]) + 2, "picture_bytes": len(data)}},
            }
            assert info["request"]["placement"]["width_mm"] == 40.0 and info["request"]["priority"] == 7
            whole = c.request(name)
            assert whole["id"] == name and base64.b64decode(whole["request"]["picture"]["data_base64"]) == data
            assert {k: v for k, v in whole["request"].items() if k != "picture"} == \
                {k: v for k, v in info["request"].items() if k != "picture"}
        assert c.request("no-such-job") == {"error": "unknown_job", "details": "no job 'no-such-job'", "id": "no-such-job"}
        assert c.info("no-such-job")["error"] == "unknown_job"
        # a refused payload stored no request: null on the key, not unknown_job
        too_big = c.submit_raw("x" * 8_000_001)
        assert too_big["error"] == "payload_too_large" and c.request(too_big["id"]) == {"id": too_big["id"], "request": None}
    sizes = {name: len(text) for name, text in info_text.items()}
    assert max(sizes.values()) < 2_000, sizes
    # the same record but for the times' and the sizes' digits (the whole request differs by 4 MB)
    assert abs(sizes["large"] - sizes["small"]) <= 16, sizes


def test_cancel_while_planning_drops_the_plan(daemons, arm):
    d = daemons(arm)
    logo = base64.b64encode((ROOT / "config" / "samples" / "logo.png").read_bytes()).decode()
    with d.client() as c:
        c.submit({"id": "logo", "picture": {"format": "png", "data_base64": logo}})
        wait_state(c, "logo", {"planning"})
        assert c.cancel("logo") == {"id": "logo", "state": "cancelled"}
        assert c.submit(job(id="after"))["state"] == "queued"
        assert c.follow("after", timeout_s=60)["state"] == "done"
        assert [e["state"] for e in c.info("logo")["events"]] == ["queued", "planning", "cancelled"]
    assert len(arm.recorded_setpoints()) == len(planned(job(id="after")).trajectory.q)


def test_cancel_while_running_decelerates_the_arm_to_rest(daemons, arm):
    d = daemons(arm)
    with d.client() as c:
        expected = submit_until_drawing(c, arm, job(id="long"))  # 40 mm/s: well beyond the jerk's reach of rest
        reply = c.cancel("long")
        assert reply.get("cancel") == "requested", reply
        final = c.follow("long", timeout_s=30)
        execution = c.info("long")["execution"]
    assert final["state"] == "cancelled"
    assert at_rest(arm)
    assert execution["stream"] == "plan" and execution["reason"] == "cancelled", execution
    assert execution["decel_sent"] > 0
    recorded = arm.recorded_joints_rad()
    assert len(recorded) == execution["sent"] + execution["decel_sent"] < len(expected.q)
    np.testing.assert_allclose(recorded[: execution["sent"]], expected.q[: execution["sent"]], atol=1e-7)
    # slowing down to rest, not cut off at speed: at the cancel some joint stepped farther than
    # the jerk limit lets it come to rest from in one period (j T^3 / 2), and the last step is
    # within that reach on every joint
    bound = load_cell_robot(ROBOT)[1].j_max * expected.period_s**3 / 2
    steps = np.abs(np.diff(recorded, axis=0))
    assert np.any(steps[execution["sent"] - 2] > bound), (steps[execution["sent"] - 2], bound)
    assert np.all(steps[-1] <= bound + 1e-7), (steps[-1], bound)


def test_arm_dropping_the_connection_fails_the_job_and_the_next_runs_after_it_is_back(daemons, arm):
    d = daemons(arm)
    arm.faults.drop_after_setpoints = 150
    with d.client() as c:
        c.submit(job(id="dropped", drawing_speed_mm_s=SLOW_MM_S))
        final = c.follow("dropped", timeout_s=60)
        assert final["state"] == "failed" and final["error"]["error"] == "connection_lost", final
        arm.faults.drop_after_setpoints = None
        c.submit(job(id="next"))
        assert c.follow("next", timeout_s=60)["state"] == "done"


def test_kill_9_with_jobs_queued_and_one_running_then_restart(daemons, arm, tmp_path):
    d = daemons(arm, sub="first")
    with d.client() as c:
        c.submit(job(id="running", drawing_speed_mm_s=SLOW_MM_S))
        for i in range(3):
            c.submit(job(id=f"queued-{i}", dry_run=i > 0))
        wait_state(c, "running", {"running"})
        wait_accepted(arm, arm.accepted_setpoints + 50)  # streaming, not only marked running
    d.process.kill()
    d.process.wait(10)
    store = JobStore(d.tmp / "state")
    before = {job_id: store.get(job_id).state.value for job_id in ("running", "queued-0", "queued-1", "queued-2")}
    store.close()
    assert before["running"] == "running"
    assert all(before[f"queued-{i}"] in {"queued", "planning", "ready"} for i in range(3))

    restarted = daemons(arm, sub="first")  # same state folder
    with restarted.client() as c:
        info = c.info("running")
        assert info["state"] == "interrupted" and info["error"]["error"] == "daemon_restarted"
        for i in range(3):
            assert c.follow(f"queued-{i}", timeout_s=90)["state"] == "done"


def test_200_jobs_submitted_fast_are_all_accounted_for(daemons):
    d = daemons(extra="[jobs]\nmax_queued = 120\n")
    n = 200
    rejected: list[dict[str, Any]] = []
    with d.client() as c:
        c.subscribe(KEYS.rejected, lambda _k, doc: rejected.append(doc))
        replies = {}
        for i in range(n):
            doc = job(id=f"j{i:03d}", dry_run=True) if i % 10 else {"id": f"j{i:03d}", "picture": {}}
            if i % 2:
                replies[f"j{i:03d}"] = c.submit(doc)
            else:
                c.enqueue(doc)

        def refused_ids() -> set[str]:
            """The jobs heard refused: on jobs/rejected (puts) or in a submit's reply."""
            return {r["id"] for r in rejected} | {k for k, r in replies.items() if "state" not in r}

        def settled() -> tuple[dict[str, int], set[str]] | None:
            counts = c.list(1)["counts"]
            refused = refused_ids()
            return (counts, refused) if counts["done"] + counts["failed"] + len(refused) >= n else None

        def unsettled() -> str:
            """The jobs neither final nor heard refused: what the daemon says of each, and whether
            its log refused them (a refusal notice lost on the way, or a put never taken)."""
            refused = refused_ids()
            log_text = d.log.read_text()
            open_jobs = {}
            for i in range(n):
                job_id = f"j{i:03d}"
                info = c.info(job_id)
                if info.get("state") not in {"done", "failed"} and job_id not in refused:
                    open_jobs[job_id] = (info.get("state") or info["error"], job_id in log_text)
            return f"counts {c.list(1)['counts']}, {len(rejected)} refusals heard; open (state, in log): {open_jobs}"

        counts, refused = until(settled, 150, unsettled, poll_s=0.5)
        accounted = {}
        for i in range(n):
            info = c.info(f"j{i:03d}")
            accounted[f"j{i:03d}"] = info.get("state") or info["error"]
    for job_id, state in accounted.items():
        assert state in {"done", "failed"} or (state == "unknown_job" and job_id in refused), (job_id, state)
    assert counts["done"] + counts["failed"] + len(refused) == n
    assert counts["failed"] == n // 10


def test_plain_zenoh_clients_can_use_the_api(daemons):
    """Plain get/put/subscribe with JSON text: what zenoh's own example programs do."""
    d = daemons()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([d.endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    beats: list[dict[str, Any]] = []
    statuses: list[dict[str, Any]] = []
    with zenoh.open(conf) as session:
        session.declare_subscriber(KEYS.status, lambda s: beats.append(json.loads(s.payload.to_string())))
        session.declare_subscriber(KEYS.job("*", "status"), lambda s: statuses.append(json.loads(s.payload.to_string())))
        replies = list(session.get(KEYS.submit, payload='{"picture": {"contours": []}}', timeout=10))
        reply = json.loads(replies[0].ok.payload.to_string())
        assert reply["error"] == "invalid_job" and reply["state"] == "failed"
        session.put(KEYS.enqueue, '{"id": "plain-put", "picture": {"format": "png", "data_base64": "AAAA"}}')

        def not_failed() -> str:
            """What the daemon holds of the put job, what was heard of it, and the daemon's log."""
            info = [r.ok.payload.to_string() if r.ok else r.err.payload.to_string()
                    for r in session.get(KEYS.job_info("plain-put"), timeout=10)]
            heard = [s for s in statuses if s["id"] == "plain-put"]
            return f"plain-put failed: info {str(info)[:1500]}, statuses heard {heard}\n{d.log.read_text()[-3000:]}"

        until(lambda: any(s["id"] == "plain-put" and s["state"] == "failed" for s in statuses), 20, not_failed)
        until(lambda: len(beats) >= 3, 20, "three heartbeats")
        listed = json.loads(list(session.get(KEYS.list + "?limit=5", timeout=10))[0].ok.payload.to_string())
        alive = list(session.liveliness().get(KEYS.alive, timeout=5))
    assert [j["id"] for j in listed["jobs"]][0] == "plain-put"
    assert len(alive) == 1
    assert len(beats) >= 3 and [b["seq"] for b in beats] == sorted(b["seq"] for b in beats)
    assert beats[-1]["daemon"] == "running" and beats[-1]["robot"]["state"] in {"ready", "connected", "disconnected"}
