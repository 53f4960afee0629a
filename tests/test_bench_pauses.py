"""bench.pauses: the platform pause probe records what it spins through."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

from bench.pauses import GAP_NS, ROOT, run


def test_probe_covers_its_time_and_lists_only_long_gaps() -> None:
    figures = run(0.3, cpu=None, priority=None)  # normal scheduling: never starves the test run
    # one 900 ms window is cut at the end time: about the whole 0.3 s is spun
    assert 0.25 <= figures["seconds_spun"] <= 0.6
    assert figures["sched_fifo"] is False
    counts = [figures["gaps_at_least_ms"][k] for k in ("0.5", "1.0", "2.0", "4.0", "8.0")]
    assert counts == sorted(counts, reverse=True)  # cumulative counts
    assert all(g["gap_ms"] >= 1.0 for g in figures["gaps_over_1ms"])
    assert figures["max_gap_ms"] == 0.0 or figures["max_gap_ms"] >= GAP_NS / 1e6


def test_sleep_probe_wakes_every_period_and_lists_only_late_wakes() -> None:
    figures = run(0.3, cpu=None, priority=None, sleep_s=0.01)
    assert figures["mode"] == "sleep" and 28 <= figures["wakes"] <= 31  # one per 10 ms of 0.3 s
    counts = [figures["late_at_least_ms"][k] for k in ("0.5", "1.0", "2.0", "4.0", "8.0")]
    assert counts == sorted(counts, reverse=True) and counts[0] == len(figures["late_wakes"])
    assert all(w["late_ms"] > GAP_NS / 1e6 and w["wakeups"] >= 1 for w in figures["late_wakes"])


def test_sleep_probe_stops_at_sigterm_with_its_figures(tmp_path: Path) -> None:
    out = tmp_path / "sleep.json"
    probe = subprocess.Popen(
        [sys.executable, "-m", "bench.pauses", "--sleep", "0.008", "--seconds", "600", "--priority", "0",
         "--cpu", "-1", "--json", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert probe.stdout is not None and probe.stdout.readline().strip() == "probing"
        probe.send_signal(signal.SIGTERM)
        assert probe.wait(30) == 0
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.wait()
    figures = json.loads(out.read_text())
    # (SIGTERM may arrive before the first 8 ms wake-up: zero wakes is a correct count then)
    assert figures["mode"] == "sleep" and figures["seconds_slept"] < 600
    assert 0 <= figures["wakes"] <= figures["seconds_slept"] / 0.008 + 1
