"""The daemon under a short soak (the CI-sized run of bench/soak.py), and SIGHUP reloading cell.toml."""

from __future__ import annotations

import signal
from pathlib import Path

from bench.soak import Retention
from bench.soak import run as soak
from support_daemon import Daemon, job
from support_wait import until


def test_short_soak_loses_nothing_keeps_the_heartbeat_and_prunes() -> None:
    # retention in seconds: full record 3 s, row 15 s, a pass every second
    figures = soak(24.0, heartbeat_s=0.3, retention=Retention(True, 0.05, 0.25, 1.0))
    assert figures["jobs_lost"] == 0 and figures["stored_exactly_once"], figures
    assert figures["jobs_done"] >= 2, figures
    assert figures["failures_by_cause"] == {}, figures
    # every 10th job is bad and must fail with its own code
    assert figures["expected_failures_by_cause"].get("failed:unreachable", 0) >= 1, figures
    assert figures["bad_jobs_with_wrong_code"] == {}, figures
    assert figures["daemon_exit_code"] == 0
    # the heartbeat period asked for is the daemon's: it says so, and the beats come that often
    assert figures["heartbeat_period_reported_s"] == 0.3, figures
    assert 0.25 < figures["heartbeat_gap_mean_s"] < 0.4, figures
    assert figures["heartbeat_gap_max_s"] < 1.5, figures  # no silence while jobs plan and stream
    # pruning and deletion ran during the soak, and no job's row went before its time
    assert figures["pruned_checks"].get("pruned", 0) >= 1 and "not_pruned" not in figures["pruned_checks"], figures
    assert figures["deleted_by_retention"] >= 1, figures


def _sighup(daemon: Daemon, outcome: str) -> None:
    """SIGHUP the daemon and wait for its log to say ``outcome`` once more than before: the reload
    is done (applied or refused) when the line is written."""
    seen = daemon.log.read_text().count(outcome)
    daemon.process.send_signal(signal.SIGHUP)
    until(lambda: daemon.log.read_text().count(outcome) > seen, 10, f"{outcome!r} in the log")


def test_sighup_reloads_cell_toml_and_a_bad_file_keeps_the_running_config(tmp_path: Path) -> None:
    daemon = Daemon(tmp_path).start()
    try:
        with daemon.client() as client:
            assert client.submit(job(dry_run=True))["state"] == "queued"
            good = daemon.config.read_text()
            daemon.config.write_text(good + "[jobs]\nmax_payload_bytes = 64\n")
            _sighup(daemon, "SIGHUP: configuration reloaded")
            reply = client.submit(job(dry_run=True))
            assert reply.get("error") == "payload_too_large", reply

            daemon.config.write_text(good + "[jobs]\nno_such_key = 1\n")
            _sighup(daemon, "SIGHUP: keeping the current configuration")
            assert daemon.alive()
            assert client.submit(job(dry_run=True)).get("error") == "payload_too_large"  # still the last good config
    finally:
        assert daemon.stop() == 0, daemon.log.read_text()
    log = daemon.log.read_text()
    assert "keeping the current configuration" in log
