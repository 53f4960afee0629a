"""Soak run: jobs submitted continuously to the real daemon (its own simulated arm) for a while.

Reports jobs done, failures by cause (a small share of deliberately bad jobs is mixed in and
counted apart as expected), memory growth of the daemon process (RSS from /proc), late
streaming cycles (from each job's execution summary) and heartbeat gaps, and checks that every
job submitted is accounted for exactly once. Prints a table and writes JSON.

Run from the repository root:
    python -m bench.soak [--seconds 300 | --quick] [--json bench/results/soak.json]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from bench.report import report
from tests.support_daemon import KEYS, Daemon, job

log = logging.getLogger("bench.soak")
ROOT = Path(__file__).resolve().parent.parent
TINY = [[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]
BAD_EVERY = 10  # every 10th job is deliberately bad (alternately unreachable and invalid)
IN_FLIGHT = 2  # jobs kept submitted but unfinished, so the next is planned while one streams
RSS_PERIOD_S = 2.0


def rss_kib(pid: int) -> int:
    """Resident set size of a process, KiB (``VmRSS`` of /proc/<pid>/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def soak_job(n: int) -> tuple[dict[str, Any], bool]:
    """The n-th job and whether it is meant to fail."""
    job_id = f"soak-{n:05d}"
    if n % BAD_EVERY == BAD_EVERY - 1:
        if (n // BAD_EVERY) % 2:
            return {"id": job_id, "picture": {"contours": [TINY]}, "drawing_speed_mm_s": -1}, True
        return job([[x + 5000.0, y] for x, y in TINY], id=job_id), True
    return job(TINY, id=job_id, drawing_speed_mm_s=60.0), False


class Heartbeats:
    """Arrival times of the daemon's heartbeat (monotonic, s)."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self._lock = threading.Lock()

    def on_beat(self, _key: str, _doc: dict[str, Any]) -> None:
        with self._lock:
            self.times.append(time.monotonic())

    def gaps(self) -> np.ndarray:
        with self._lock:
            return np.diff(np.asarray(self.times))


def run(seconds: float, heartbeat_s: float) -> dict[str, Any]:
    """One soak of ``seconds``; the figures."""
    with tempfile.TemporaryDirectory(prefix="tracecell-soak-") as tmp:
        daemon = Daemon(Path(tmp), extra="[jobs]\nlist_limit = 100000\n").start()
        assert daemon.process is not None
        pid = daemon.process.pid
        beats = Heartbeats()
        outcomes: Counter[str] = Counter()
        expected: Counter[str] = Counter()
        executions: list[dict[str, Any]] = []
        rss: list[tuple[float, int]] = []
        submitted: list[str] = []
        pending: dict[str, bool] = {}
        t0 = time.monotonic()
        try:
            with daemon.client(timeout_s=30) as client:
                client.subscribe(KEYS.status, beats.on_beat)
                next_rss = t0
                while time.monotonic() - t0 < seconds or pending:
                    now = time.monotonic()
                    if now >= next_rss:
                        rss.append((now - t0, rss_kib(pid)))
                        next_rss += RSS_PERIOD_S
                    while now - t0 < seconds and len(pending) < IN_FLIGHT:
                        doc, bad = soak_job(len(submitted))
                        reply = client.submit(doc)
                        submitted.append(doc["id"])
                        pending[doc["id"]] = bad
                        if "state" not in reply:
                            outcomes[f"refused:{reply['error']}"] += 1
                            pending.pop(doc["id"])
                    for job_id, bad in list(pending.items()):
                        info = client.info(job_id)
                        if info["state"] not in {"done", "failed", "cancelled", "interrupted"}:
                            continue
                        pending.pop(job_id)
                        cause = info["state"] if info["state"] == "done" else f"{info['state']}:{info['error']['error']}"
                        (expected if bad else outcomes)[cause] += 1
                        if info.get("execution"):
                            executions.append(info["execution"])
                    time.sleep(0.1)
                rss.append((time.monotonic() - t0, rss_kib(pid)))
                listed = client.list(100_000)
        finally:
            exit_code = daemon.stop()
    elapsed = time.monotonic() - t0
    stored = [j["id"] for j in listed["jobs"]]
    gaps = beats.gaps()
    late = sum(e["late_cycles"] for e in executions)
    rss_after_warmup = [kib for t, kib in rss if t >= min(30.0, seconds / 3)] or [rss[-1][1]]
    return {
        "seconds": round(elapsed, 1),
        "jobs_submitted": len(submitted),
        "jobs_done": outcomes["done"],
        "failures_by_cause": {k: v for k, v in outcomes.items() if k != "done"},
        "expected_failures_by_cause": dict(expected),
        "accounted_once": sorted(stored) == sorted(submitted),
        "setpoints_streamed": sum(e["sent"] for e in executions),
        "late_cycles": late,
        "interval_p99_max_ms": round(1e3 * max((e["interval_p99_s"] or 0) for e in executions), 3) if executions else None,
        "interval_max_ms": round(1e3 * max((e["interval_max_s"] or 0) for e in executions), 3) if executions else None,
        "rss_start_kib": rss[0][1],
        "rss_after_warmup_kib": rss_after_warmup[0],
        "rss_end_kib": rss[-1][1],
        "rss_max_kib": max(kib for _, kib in rss),
        "rss_growth_after_warmup_kib": rss[-1][1] - rss_after_warmup[0],
        "heartbeats": int(len(gaps) + 1),
        "heartbeat_period_s": heartbeat_s,
        "heartbeat_gap_max_s": round(float(gaps.max()), 3) if len(gaps) else None,
        "heartbeat_gaps_over_2_periods": int((gaps > 2 * heartbeat_s).sum()),
        "daemon_exit_code": exit_code,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the soak, print the table, write the JSON; exit 1 if anything was lost or failed unexpectedly."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="length of the run, s (default 300)")
    parser.add_argument("--quick", action="store_true", help="a 30 s run (CI)")
    parser.add_argument("--json", type=Path, default=None, help="output (default bench/results/soak[-quick].json)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    seconds = 30.0 if args.quick else args.seconds
    figures = run(seconds, heartbeat_s=0.2)
    report(figures, args.json or ROOT / "bench" / "results" / f"soak{'-quick' if args.quick else ''}.json")
    ok = figures["accounted_once"] and not figures["failures_by_cause"] and figures["daemon_exit_code"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
