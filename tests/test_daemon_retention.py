"""Retention in the real daemon: switched on by SIGHUP, a finished job is pruned (its info says
what went and when), then deleted; jobs waiting meanwhile (ready for an arm that refuses to power
on, queued behind it) are never touched, however old. (A running job: tests/test_cell_retention.py.)
That nothing was touched is asserted only after passes that had the right to touch it are seen to
have run: every pass logs ``retention pass N: ...`` (docs/reliability.md)."""

from __future__ import annotations

import re
import signal
import time
from pathlib import Path
from typing import Any

from cell.retention import DAY_S
from drivers.sim import SimFaults
from support_daemon import Daemon, job, make_arm, wait_state
from support_wait import until

KEEP_FULL_S = 1.0
KEEP_ROW_S = 3.0
PERIOD_S = 0.5


def _retention(enabled: bool, keep_row_s: float = KEEP_ROW_S) -> str:
    return (f"[retention]\nenabled = {str(enabled).lower()}\nkeep_full_days = {KEEP_FULL_S / DAY_S!r}\n"
            f"keep_row_days = {keep_row_s / DAY_S!r}\ncheck_period_s = {PERIOD_S}\npause_s = 0.0\n")


def _reload(daemon: Daemon, old: str, new: str) -> float:
    """Replace the [retention] table and SIGHUP; the time of the signal (UNIX s)."""
    daemon.config.write_text(daemon.config.read_text().replace(old, new))
    at = time.time()
    daemon.process.send_signal(signal.SIGHUP)
    return at


def _until(client: Any, job_id: str, predicate: Any, timeout_s: float = 20.0) -> dict[str, Any]:
    """Poll the job's info until ``predicate(info)``; that info."""

    def probe() -> dict[str, Any] | None:
        info = client.info(job_id)
        return info if predicate(info) else None

    return until(probe, timeout_s, lambda: client.info(job_id))


def _passes(daemon: Daemon) -> list[tuple[int, str]]:
    """The retention passes the daemon logged: (number, what the line says after the number)."""
    return [(int(n), said) for n, said in re.findall(r"retention pass (\d+)(.*)", daemon.log.read_text())]


def _last_pass(daemon: Daemon) -> int:
    """The number of the last retention pass the daemon logged (0: none yet)."""
    logged = _passes(daemon)
    return logged[-1][0] if logged else 0


def _whole_passes(daemon: Daemon, n: int) -> None:
    """Wait until ``n`` retention passes have run that all began after this call: the pass after
    the last one logged may be under way already, so ``n + 1`` more must be logged."""
    first = _last_pass(daemon) + 2
    until(lambda: _last_pass(daemon) >= first + n - 1, 20 + 4 * n * PERIOD_S,
          lambda: f"retention passes {first}..{first + n - 1}: {daemon.log.read_text()[-2000:]}")


def test_sighup_switches_retention_on_prune_then_delete_never_a_waiting_job(tmp_path: Path) -> None:
    arm = make_arm(faults=SimFaults(refuse_power_on=True))
    daemon = Daemon(tmp_path, arm=arm, extra=_retention(False)).start()
    try:
        with daemon.client() as client:
            assert client.submit(job(id="old", dry_run=True))["state"] == "queued"
            assert client.follow("old", timeout_s=60)["state"] == "done"
            for job_id in ("waiting", "behind"):
                assert client.submit(job(id=job_id))["state"] == "queued"
            wait_state(client, "waiting", {"ready"}, timeout_s=60)
            # every job older than keep_row (the clock is the event), then two passes with retention off
            for job_id in ("old", "waiting", "behind"):
                _until(client, job_id, lambda i: time.time() - i["updated_at"] > KEEP_ROW_S, timeout_s=KEEP_ROW_S + 20)
            _whole_passes(daemon, 2)
            assert all(said == ": off (retention.enabled = false)" for _, said in _passes(daemon)), _passes(daemon)
            whole = client.info("old")
            assert whole["pruned"] is None and whole["request"]["id"] == "old"
            assert "contours" in client.plan("old")["plan"]

            # on, rows kept for an hour: "old" is pruned
            sighup_at = _reload(daemon, _retention(False), _retention(True, keep_row_s=3600.0))
            pruned = _until(client, "old", lambda i: i.get("pruned") is not None)
            assert pruned["pruned"]["dropped"] == ["request", "plan"]
            assert sighup_at <= pruned["pruned"]["at"] <= time.time()
            assert pruned["state"] == "done" and pruned["request"] is None
            assert pruned["plan"]["metrics"] == whole["plan"]["metrics"]
            assert client.plan("old")["plan"] == pruned["plan"]  # the whole report went too
            assert pruned["events"] == whole["events"]
            # rows kept for KEEP_ROW_S: "old" is deleted
            _reload(daemon, _retention(True, keep_row_s=3600.0), _retention(True))
            _until(client, "old", lambda i: i.get("error") == "unknown_job")
            _whole_passes(daemon, 2)  # two more passes, each with the right to delete any finished job

            for job_id in ("waiting", "behind"):
                info = client.info(job_id)
                assert info["state"] in {"queued", "planning", "ready"}, info
                assert time.time() - info["updated_at"] > KEEP_ROW_S + PERIOD_S, info
                assert info["pruned"] is None and info["request"]["id"] == job_id
    finally:
        assert daemon.stop() == 0, daemon.log.read_text()
        arm.close()
    log = daemon.log.read_text()
    assert re.search(r"retention pass \d+: 1 jobs pruned, 0 deleted", log), log
    assert re.search(r"retention pass \d+: 0 jobs pruned, 1 deleted", log), log
