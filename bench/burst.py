"""Submission burst: many clients (threads, each with its own Zenoh session) submit at once.

Every client submits its jobs back to back as soon as all are connected; the daemon's queue limit
(``jobs.max_queued``) is set below the burst so that some submissions are refused
(``queue_full``). Reports accepted / rejected by code, submit latency percentiles, the time until
every accepted job is final, and whether every accepted job is stored exactly once. Jobs are
small dry runs (planning only): the intake and the queue are measured, not the arm.

Run from the repository root:
    python -m bench.burst [--clients 20 --jobs 10 --max-queued 150 | --quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from bench.report import report
from support_daemon import Daemon, job

log = logging.getLogger("bench.burst")
TINY = [[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]


def client_burst(daemon: Daemon, index: int, n_jobs: int, start: threading.Barrier,
                 results: list[tuple[str, float, dict[str, Any]]]) -> None:
    """One client: connect, wait for the others, submit ``n_jobs`` back to back."""
    with daemon.client(timeout_s=60) as client:
        start.wait()
        for k in range(n_jobs):
            job_id = f"burst-{index:03d}-{k:03d}"
            t = time.perf_counter()
            reply = client.submit(job(TINY, id=job_id, dry_run=True))
            results.append((job_id, time.perf_counter() - t, reply))


def run(n_clients: int, n_jobs: int, max_queued: int) -> dict[str, Any]:
    """One burst; the figures."""
    results: list[tuple[str, float, dict[str, Any]]] = []
    with tempfile.TemporaryDirectory(prefix="tracecell-burst-") as tmp:
        daemon = Daemon(Path(tmp), extra=f"[jobs]\nmax_queued = {max_queued}\nlist_limit = 100000\n").start()
        try:
            start = threading.Barrier(n_clients)
            threads = [threading.Thread(target=client_burst, args=(daemon, i, n_jobs, start, results))
                       for i in range(n_clients)]
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            burst_s = time.perf_counter() - t0
            accepted = [job_id for job_id, _, reply in results if reply.get("state") == "queued"]
            with daemon.client(timeout_s=30) as client:
                deadline = time.monotonic() + 600
                while True:
                    counts = client.list(1)["counts"]
                    if counts["queued"] + counts["planning"] + counts["ready"] + counts["running"] == 0:
                        break
                    if time.monotonic() > deadline:
                        raise RuntimeError(f"jobs not drained: {counts}")
                    time.sleep(0.2)
                drain_s = time.perf_counter() - t0
                listed = client.list(100_000)
        finally:
            exit_code = daemon.stop()
    latency = np.array([dt for _, dt, _ in results])
    rejected = Counter(reply["error"] for _, _, reply in results if "state" not in reply)
    stored = sorted(j["id"] for j in listed["jobs"])
    return {
        "clients": n_clients,
        "jobs_per_client": n_jobs,
        "max_queued": max_queued,
        "submitted": len(results),
        "accepted": len(accepted),
        "rejected_by_code": dict(rejected),
        "burst_s": round(burst_s, 3),
        "submissions_per_s": round(len(results) / burst_s, 1),
        "latency_p50_ms": round(1e3 * float(np.percentile(latency, 50)), 2),
        "latency_p90_ms": round(1e3 * float(np.percentile(latency, 90)), 2),
        "latency_p99_ms": round(1e3 * float(np.percentile(latency, 99)), 2),
        "latency_max_ms": round(1e3 * float(latency.max()), 2),
        "drained_after_s": round(drain_s, 1),
        "final_counts": {k: v for k, v in listed["counts"].items() if v},
        "accepted_stored_once": stored == sorted(accepted),
        "daemon_exit_code": exit_code,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the burst, print the table, write the JSON; exit 1 if an accepted job was lost."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=20, help="concurrent clients (default 20)")
    parser.add_argument("--jobs", type=int, default=10, help="jobs per client (default 10)")
    parser.add_argument("--max-queued", type=int, default=150, help="the daemon's jobs.max_queued (default 150)")
    parser.add_argument("--quick", action="store_true", help="10 clients x 10 jobs, max_queued 60 (CI)")
    parser.add_argument("--json", type=Path, default=None, help="output (default bench/results/burst[-quick].json)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    clients, jobs, max_queued = (10, 10, 60) if args.quick else (args.clients, args.jobs, args.max_queued)
    figures = run(clients, jobs, max_queued)
    report(figures, args.json or ROOT / "bench" / "results" / f"burst{'-quick' if args.quick else ''}.json")
    return 0 if figures["accepted_stored_once"] and figures["daemon_exit_code"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
