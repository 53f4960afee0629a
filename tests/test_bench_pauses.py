"""bench.pauses: the platform pause probe records what it spins through."""

from __future__ import annotations

from bench.pauses import GAP_NS, run


def test_probe_covers_its_time_and_lists_only_long_gaps() -> None:
    figures = run(0.3, cpu=None, priority=None)  # normal scheduling: never starves the test run
    # one 900 ms window is cut at the end time: about the whole 0.3 s is spun
    assert 0.25 <= figures["seconds_spun"] <= 0.6
    assert figures["sched_fifo"] is False
    counts = [figures["gaps_at_least_ms"][k] for k in ("0.5", "1.0", "2.0", "4.0", "8.0")]
    assert counts == sorted(counts, reverse=True)  # cumulative counts
    assert all(g["gap_ms"] >= 1.0 for g in figures["gaps_over_1ms"])
    assert figures["max_gap_ms"] == 0.0 or figures["max_gap_ms"] >= GAP_NS / 1e6
