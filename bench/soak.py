"""Soak run: jobs submitted continuously to the real daemon (its own simulated arm) for a while.

Reports jobs done, failures by cause (a share of deliberately bad jobs is mixed in; each must end
with its own expected error code), jobs lost (must be 0), memory of the daemon process (RSS from
/proc), the database size (file + WAL) over time, late streaming cycles (from each job's
execution summary) and heartbeat gaps. The daemon runs with retention set to minutes
(``--keep-full-min``, ``--keep-row-min``) so pruning, deletion and vacuum run during the soak,
or with retention off (``--no-prune``) as the baseline. Prints a table and writes JSON.

A job is lost if its final state was never seen, or if its row is gone at the end without
retention having had the right to delete it (finished less than ``keep_row`` before the end).

Run from the repository root:
    python -m bench.soak [--seconds 300 | --quick] [--no-prune] [--heartbeat-s 0.2] [--json out.json]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from bench.report import report
from cell.store import DB_FILE
from support_daemon import KEYS, Daemon, job

log = logging.getLogger("bench.soak")
SIDE_MM = 6.0
POINTS_PER_SIDE = 50  # a 6 mm square given as 200 points: a request of a few kB, drawn in ~0.4 s
BAD_EVERY = 10  # every 10th job is deliberately bad (alternately unreachable and invalid)
IN_FLIGHT = 2  # jobs kept submitted but unfinished, so the next is planned while one streams
SAMPLE_PERIOD_S = 2.0
SERIES_PERIOD_S = 60.0  # the size/RSS series in the JSON: one point a minute
FINAL = {"done", "failed", "cancelled", "interrupted"}
SEEN_LAG_S = 1.0  # a job's final state is seen this long after it happened, at most (0.1 s polls)


def square(side_mm: float = SIDE_MM, per_side: int = POINTS_PER_SIDE) -> list[list[float]]:
    """A closed square centred on the origin, ``per_side`` points per side, mm."""
    h = side_mm / 2
    corners = [(-h, -h), (h, -h), (h, h), (-h, h), (-h, -h)]
    out = []
    for (x0, y0), (x1, y1) in zip(corners, corners[1:]):
        out += [[round(x0 + (x1 - x0) * k / per_side, 4), round(y0 + (y1 - y0) * k / per_side, 4)] for k in range(per_side)]
    return out


SQUARE = square()


def soak_job(n: int) -> tuple[dict[str, Any], str | None]:
    """The n-th job and the error code it must fail with (None: it must be ``done``)."""
    job_id = f"soak-{n:05d}"
    if n % BAD_EVERY == BAD_EVERY - 1:
        if (n // BAD_EVERY) % 2:
            return {"id": job_id, "picture": {"contours": [SQUARE]}, "drawing_speed_mm_s": -1}, "invalid_job"
        return job([[x + 5000.0, y] for x, y in SQUARE], id=job_id), "unreachable"
    return job(SQUARE, id=job_id, drawing_speed_mm_s=60.0), None


def rss_kib(pid: int) -> int:
    """Resident set size of a process, KiB (``VmRSS`` of /proc/<pid>/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def db_kib(state_dir: Path) -> tuple[int, int]:
    """Size of the job database on disk: the file and its WAL, KiB."""
    files = [state_dir / DB_FILE, state_dir / f"{DB_FILE}-wal"]
    main, wal = (f.stat().st_size // 1024 if f.exists() else 0 for f in files)
    return main, wal


@dataclass(frozen=True)
class Retention:
    """The daemon's retention during the soak (minutes); ``enabled = False``: keep everything."""

    enabled: bool = True
    keep_full_min: float = 2.0
    keep_row_min: float = 5.0
    check_period_s: float = 20.0

    def toml(self) -> str:
        """The ``[retention]`` table."""
        return (
            f"[retention]\nenabled = {str(self.enabled).lower()}\nkeep_full_days = {self.keep_full_min / 1440!r}\n"
            f"keep_row_days = {self.keep_row_min / 1440!r}\ncheck_period_s = {self.check_period_s}\n"
        )


class Heartbeats:
    """Arrival times of the daemon's heartbeat (monotonic, s)."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.period_s: float | None = None
        """The period the daemon says it beats at, s (its last heartbeat)."""
        self._lock = threading.Lock()

    def on_beat(self, _key: str, doc: dict[str, Any]) -> None:
        with self._lock:
            self.times.append(time.monotonic())
            self.period_s = doc.get("period_s")

    def gaps(self) -> np.ndarray:
        with self._lock:
            return np.diff(np.asarray(self.times))


def run(seconds: float, heartbeat_s: float, retention: Retention | None = None) -> dict[str, Any]:
    """One soak of ``seconds`` with the daemon's heartbeat every ``heartbeat_s``; the figures."""
    retention = retention or Retention()
    with tempfile.TemporaryDirectory(prefix="tracecell-soak-") as tmp:
        daemon = Daemon(
            Path(tmp), extra="[jobs]\nlist_limit = 100000\n" + retention.toml(), heartbeat_period_s=heartbeat_s
        ).start()
        assert daemon.process is not None
        pid = daemon.process.pid
        beats = Heartbeats()
        outcomes: Counter[str] = Counter()
        expected: Counter[str] = Counter()
        wrong_code: Counter[str] = Counter()
        executions: list[dict[str, Any]] = []
        samples: list[tuple[float, int, int, int]] = []  # (t s, RSS KiB, database file KiB, WAL KiB)
        submitted: list[str] = []
        pending: dict[str, str | None] = {}
        refused: set[str] = set()  # submissions answered with an error: never jobs
        finished_at: dict[str, float] = {}  # job id -> when its final state was seen (monotonic, s)
        pruned_checks: Counter[str] = Counter()
        t0 = time.monotonic()
        try:
            with daemon.client(timeout_s=30) as client:
                client.subscribe(KEYS.status, beats.on_beat)
                next_sample = t0
                while time.monotonic() - t0 < seconds or pending:
                    now = time.monotonic()
                    if now >= next_sample:
                        samples.append((now - t0, rss_kib(pid), *db_kib(daemon.state_dir)))
                        next_sample += SAMPLE_PERIOD_S
                        if retention.enabled:
                            check_pruned(client, finished_at, now, retention, pruned_checks)
                    while now - t0 < seconds and len(pending) < IN_FLIGHT:
                        doc, code = soak_job(len(submitted))
                        reply = client.submit(doc)
                        submitted.append(doc["id"])
                        pending[doc["id"]] = code
                        if "state" not in reply:
                            outcomes[f"refused:{reply['error']}"] += 1
                            pending.pop(doc["id"])
                            refused.add(doc["id"])
                    for job_id, code in list(pending.items()):
                        info = client.info(job_id)
                        if info["state"] not in FINAL:
                            continue
                        pending.pop(job_id)
                        finished_at[job_id] = time.monotonic()
                        cause = info["state"] if info["state"] == "done" else f"{info['state']}:{info['error']['error']}"
                        if code is None:
                            outcomes[cause] += 1
                        elif cause == f"failed:{code}":
                            expected[cause] += 1
                        else:
                            wrong_code[f"expected {code}, got {cause}"] += 1
                        if info.get("execution"):
                            executions.append(info["execution"])
                    time.sleep(0.1)
                samples.append((time.monotonic() - t0, rss_kib(pid), *db_kib(daemon.state_dir)))
                listed = client.list(100_000)
                listed_at = time.monotonic()
        finally:
            exit_code = daemon.stop()
    end = time.monotonic()
    elapsed = end - t0
    stored = [j["id"] for j in listed["jobs"]]
    # a job is seen final up to a poll (0.1 s) after it finished: a row finished SEEN_LAG_S before
    # the listing may have been deleted by right
    deletable_before = listed_at - retention.keep_row_min * 60 + SEEN_LAG_S if retention.enabled else -np.inf
    jobs = set(submitted) - refused
    gone = jobs - set(stored)
    lost = sorted((jobs - set(finished_at)) | {j for j in gone if finished_at.get(j, np.inf) > deletable_before})
    gaps = beats.gaps()
    late = sum(e["late_cycles"] for e in executions)
    rss_after_warmup = [kib for t, kib, *_ in samples if t >= min(30.0, seconds / 3)] or [samples[-1][1]]
    return {
        "seconds": round(elapsed, 1),
        "retention": retention.toml().replace("\n", "; ").strip("; ") if retention.enabled else "off",
        "jobs_submitted": len(submitted),
        "jobs_done": outcomes["done"],
        "jobs_lost": len(lost),
        "lost_ids": lost[:20],
        "failures_by_cause": {k: v for k, v in outcomes.items() if k != "done"},
        "expected_failures_by_cause": dict(expected),
        "bad_jobs_with_wrong_code": dict(wrong_code),
        "stored_exactly_once": len(stored) == len(set(stored)) and set(stored) <= jobs,
        "deleted_by_retention": len(gone - set(lost)),
        "pruned_checks": dict(pruned_checks),
        "setpoints_streamed": sum(e["sent"] for e in executions),
        "late_cycles": late,
        "interval_p99_max_ms": round(1e3 * max((e["interval_p99_s"] or 0) for e in executions), 3) if executions else None,
        "interval_max_ms": round(1e3 * max((e["interval_max_s"] or 0) for e in executions), 3) if executions else None,
        "rss_start_kib": samples[0][1],
        "rss_after_warmup_kib": rss_after_warmup[0],
        "rss_end_kib": samples[-1][1],
        "rss_max_kib": max(s[1] for s in samples),
        "rss_growth_after_warmup_kib": samples[-1][1] - rss_after_warmup[0],
        "db_start_kib": samples[0][2],
        "db_end_kib": samples[-1][2],
        "db_max_kib": max(s[2] for s in samples),
        "wal_end_kib": samples[-1][3],
        "wal_max_kib": max(s[3] for s in samples),
        "heartbeats": int(len(gaps) + 1),
        "heartbeat_period_s": heartbeat_s,
        "heartbeat_period_reported_s": beats.period_s,
        "heartbeat_gap_mean_s": round(float(gaps.mean()), 4) if len(gaps) else None,
        "heartbeat_gap_max_s": round(float(gaps.max()), 3) if len(gaps) else None,
        "heartbeat_gaps_over_2_periods": int((gaps > 2 * heartbeat_s).sum()),
        "daemon_exit_code": exit_code,
        "series_t_s_rss_db_wal_kib": per_period(samples, SERIES_PERIOD_S),
    }


def per_period(samples: list[tuple[float, int, int, int]], period_s: float) -> list[list[float]]:
    """The first sample of each ``period_s`` window, and the last sample: ``[t s, values...]``."""
    out: list[list[float]] = []
    window = -1.0
    for k, (t, *values) in enumerate(samples):
        if t // period_s != window or k == len(samples) - 1:
            window = t // period_s
            out.append([round(t, 1), *values])
    return out


def check_pruned(client: Any, finished_at: dict[str, float], now: float, retention: Retention, checks: Counter[str]) -> None:
    """Look at the newest job that retention must have pruned but may not have deleted yet
    (finished more than keep_full + a pass period + a margin ago, less than keep_row ago):
    count whether its info says it was pruned."""
    margin_s = min(5.0, (retention.keep_row_min - retention.keep_full_min) * 60 / 4)
    old = now - retention.keep_full_min * 60 - retention.check_period_s - margin_s
    young = now - retention.keep_row_min * 60 + margin_s
    candidates = [j for j, t in finished_at.items() if young < t < old]
    if not candidates:
        return
    info = client.info(max(candidates, key=finished_at.__getitem__))
    if info.get("error") == "unknown_job":
        checks["already_deleted"] += 1
    else:
        checks["pruned" if info.get("pruned") and info.get("request") is None else "not_pruned"] += 1


def main(argv: list[str] | None = None) -> int:
    """Run the soak, print the table, write the JSON; exit 1 if anything was lost or failed unexpectedly."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="length of the run, s (default 300)")
    parser.add_argument("--quick", action="store_true", help="a 30 s run (CI)")
    parser.add_argument("--heartbeat-s", type=float, default=0.2, help="the daemon's heartbeat period, s (default 0.2)")
    parser.add_argument("--no-prune", action="store_true", help="retention off (the baseline for the database size)")
    parser.add_argument("--keep-full-min", type=float, default=2.0, help="retention: full record kept, min (default 2)")
    parser.add_argument("--keep-row-min", type=float, default=5.0, help="retention: row kept, min (default 5)")
    parser.add_argument("--retention-period-s", type=float, default=20.0, help="retention pass period, s (default 20)")
    parser.add_argument("--json", type=Path, default=None, help="output (default bench/results/soak[-quick].json)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    seconds = 30.0 if args.quick else args.seconds
    retention = Retention(not args.no_prune, args.keep_full_min, args.keep_row_min, args.retention_period_s)
    figures = run(seconds, heartbeat_s=args.heartbeat_s, retention=retention)
    report(figures, args.json or ROOT / "bench" / "results" / f"soak{'-quick' if args.quick else ''}.json")
    ok = (not figures["jobs_lost"] and figures["stored_exactly_once"] and not figures["failures_by_cause"]
          and not figures["bad_jobs_with_wrong_code"] and figures["daemon_exit_code"] == 0)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
