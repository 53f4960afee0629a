"""Retention under load: how long a retention step holds the job store, and what that does to
submissions made meanwhile.

A real SQLite store (WAL, incremental vacuum) in a temporary folder is filled with finished jobs
carrying picture-sized requests (``--jobs`` of ``--mb`` MB, plus a few of the 8 MB payload
limit). A submitter thread stores a small job every 10 ms, as the intake does, and times each
insert (lock wait included). First alone (the baseline), then while a retention pass prunes every
job, a second deletes every row, and both give the space back, with the shipped ``[retention]``
step sizes. Reports the longest step (store lock held), the submit latencies of both phases and
their ratio, and the file size before and after. Prints a table and writes JSON.

Run from the repository root:
    python -m bench.retention [--quick] [--jobs 150 --mb 1.0] [--json bench/results/retention.json]
"""

from __future__ import annotations

import argparse
import logging
import os
import tempfile
import threading
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any

import numpy as np

from bench.report import report
from cell.jobs import JobState
from cell.retention import DAY_S, PassReport, retention_pass
from cell.settings import RetentionSection
from cell.store import DB_FILE, JobStore, RetentionStep

ROOT = Path(__file__).resolve().parent.parent
SUBMIT_PERIOD_S = 0.01
LARGEST_PAYLOAD = 8_000_000  # jobs.max_payload_bytes
N_LARGEST = 3


def runqueue_wait_s() -> float:
    """Time this thread has spent runnable but waiting for a CPU, s (Linux schedstat)."""
    return int(Path("/proc/thread-self/schedstat").read_text().split()[1]) / 1e9


class TimedStore:
    """The store as retention sees it, noting per step how long the calling thread waited for a
    CPU meanwhile (other processes' SCHED_FIFO streaming threads preempt it on a shared machine)."""

    def __init__(self, store: JobStore) -> None:
        self.store = store
        self.steps: list[tuple[str, float, float, float]] = []  # kind, held s, CPU s, CPU wait s

    def _timed(self, kind: str, step: Callable[..., RetentionStep], *args: Any) -> RetentionStep:
        waited = runqueue_wait_s()
        result = step(*args)
        self.steps.append((kind, result.held_s, result.cpu_s, runqueue_wait_s() - waited))
        return result

    def prune_step(self, *args: Any) -> RetentionStep:
        return self._timed("prune", self.store.prune_step, *args)

    def delete_step(self, *args: Any) -> RetentionStep:
        return self._timed("delete", self.store.delete_step, *args)

    def reclaim_step(self, *args: Any) -> RetentionStep:
        return self._timed("reclaim", self.store.reclaim_step, *args)


class Submitter:
    """A thread inserting a small queued job every :data:`SUBMIT_PERIOD_S`; each insert's time, s."""

    def __init__(self, store: JobStore, prefix: str) -> None:
        self.store, self.prefix = store, prefix
        self.latencies: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Submitter:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        n = 0
        while not self._stop.wait(SUBMIT_PERIOD_S):
            started = time.monotonic()
            self.store.insert(f"{self.prefix}-{n}", {"picture": {"contours": [[[0, 0], [1, 0], [1, 1]]]}})
            self.latencies.append(time.monotonic() - started)
            n += 1


def fill(store: JobStore, jobs: int, mb: float) -> int:
    """Store ``jobs`` finished jobs of ``mb`` MB of request and a fifth of that of plan, plus
    :data:`N_LARGEST` of the largest payload; the bytes stored."""
    total = 0
    sizes = [int(mb * 1e6)] * jobs + [LARGEST_PAYLOAD] * N_LARGEST
    for k, size in enumerate(sizes):
        job_id = f"old-{k}"
        store.insert(job_id, {"id": job_id, "picture": {"format": "png", "data_base64": "A" * size}})
        store.transition(job_id, JobState.PLANNING)
        store.transition(job_id, JobState.DONE, plan={"contours": ["B" * (size // 5)], "metrics": {"k": k}})
        total += size + size // 5
    return total


def _ms(values: list[float]) -> dict[str, float]:
    a = 1e3 * np.asarray(values)
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2)}


def run(jobs: int, mb: float, baseline_s: float) -> dict[str, Any]:
    """Fill, measure the baseline, run the retention passes under submissions; the figures."""
    settings = RetentionSection(keep_full_days=1.0, keep_row_days=2.0)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="tracecell-retention-") as tmp:
        store = JobStore(tmp)
        stored = fill(store, jobs, mb)
        store.close()  # checkpoint: the file holds it all
        size_before = (Path(tmp) / DB_FILE).stat().st_size
        store = JobStore(tmp)
        with Submitter(store, "base") as base:
            time.sleep(baseline_s)
        passes: list[PassReport] = []
        timed = TimedStore(store)
        started = time.monotonic()
        with Submitter(store, "load") as load:
            for days in (1.5, 2.5):  # prune everything, then delete everything
                passes.append(retention_pass(timed, lambda: settings, now=time.time() + days * DAY_S))  # type: ignore[arg-type]
        pass_s = time.monotonic() - started
        store.close()
        size_after = (Path(tmp) / DB_FILE).stat().st_size
    base_ms, load_ms = _ms(base.latencies), _ms(load.latencies)
    return {
        "jobs": f"{jobs} x {mb} MB + {N_LARGEST} x {LARGEST_PAYLOAD / 1e6:.0f} MB (request), plan a fifth of that",
        "stored_mb": round(stored / 1e6, 1),
        "file_before_mb": round(size_before / 1e6, 1),
        "file_after_mb": round(size_after / 1e6, 2),
        "step_sizes": f"rows {settings.rows_per_step}, bytes {settings.bytes_per_step}, pages {settings.pages_per_step}, pause {settings.pause_s} s",
        "pruned / deleted / pages_freed": f"{passes[0].pruned} / {passes[1].deleted} / {passes[0].pages_freed + passes[1].pages_freed}",
        "steps": passes[0].steps + passes[1].steps,
        "longest_step_ms": round(1e3 * max(p.longest_step_s for p in passes), 2),
        "longest_step_cpu_ms": round(1e3 * max(p.longest_step_cpu_s for p in passes), 2),
        "longest_step_less_cpu_wait_ms": round(1e3 * max(held - wait for _, held, _, wait in timed.steps), 2),
        "by_kind_max_ms (held / cpu / held less cpu wait)": {
            kind: " / ".join(f"{1e3 * max(s[k] if k < 3 else s[1] - s[3] for s in timed.steps if s[0] == kind):.1f}"
                             for k in (1, 2, 4))
            for kind in ("prune", "delete", "reclaim")
        },
        "steps_held_over_100ms (of which less cpu wait)": (
            f"{sum(held > 0.1 for _, held, _, _ in timed.steps)} "
            f"({sum(held - wait > 0.1 for _, held, _, wait in timed.steps)})"
        ),
        "passes_s": round(pass_s, 2),
        "submits_baseline": len(base.latencies),
        "submit_baseline_ms": base_ms,
        "submits_during_retention": len(load.latencies),
        "submit_during_retention_ms": load_ms,
        "submit_max_ratio": round(load_ms["max"] / base_ms["max"], 2),
        "submit_p99_ratio": round(load_ms["p99"] / base_ms["p99"], 2),
        "machine_load_1min (start, end)": f"{load_before:.1f}, {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs",
    }


def main(argv: list[str] | None = None) -> int:
    """Run, print the table, write the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=150, help="finished jobs of --mb each (default 150)")
    parser.add_argument("--mb", type=float, default=1.0, help="request size of those jobs, MB (default 1)")
    parser.add_argument("--quick", action="store_true", help="30 jobs of 1 MB (CI)")
    parser.add_argument("--json", type=Path, default=None, help="output (default bench/results/retention[-quick].json)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    jobs = 30 if args.quick else args.jobs
    figures = run(jobs, args.mb, baseline_s=3.0)
    report(figures, args.json or ROOT / "bench" / "results" / f"retention{'-quick' if args.quick else ''}.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
