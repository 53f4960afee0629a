"""Cost of one dashboard following three cells: CPU (% of one core) and memory (RSS).

Three real daemons (each with its simulated arm, publishing ``robot/joints`` at 10 Hz) behind one
Zenoh router, one ``tracecell dashboard`` process connected to the router, and two Server-Sent
Event readers on it (the fleet page's stream and a cell page's, as two open browser tabs).
Measured from /proc over a window with nothing to follow (the baseline: the dashboard alone on the
router) and over a window while each cell draws a job (joints, progress ~12 Hz and heartbeats of
three cells). Targets: < 5 % of one core, < 150 MB.

Run from the repository root:
    python -m bench.dashboard [--window-s 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from support_daemon import Daemon, job
from support_dashboard import DashboardProcess, PlainRouter

from bench.report import report

CELLS = ("bench-a", "bench-b", "bench-c")
SQUARE = [[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]]
_TICK_S = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """User + system CPU time of a process, s."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK_S


def rss_mb(pid: int) -> float:
    """Resident set size, MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def cpu_percent(pid: int, window_s: float) -> float:
    """CPU use over ``window_s`` as % of one core."""
    c0, t0 = cpu_s(pid), time.monotonic()
    time.sleep(window_s)
    return 100 * (cpu_s(pid) - c0) / (time.monotonic() - t0)


class SseReader(threading.Thread):
    """Reads an event stream until ``stop``; counts events."""

    def __init__(self, url: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.url, self.stop, self.events = url, stop, 0

    def run(self) -> None:
        with urllib.request.urlopen(self.url, timeout=30) as stream:
            while not self.stop.is_set():
                line = stream.readline()
                if not line:
                    return
                if line.startswith(b"data:"):
                    self.events += 1


def run(window_s: float) -> dict[str, Any]:
    """Both windows; the figures."""
    with tempfile.TemporaryDirectory(prefix="tracecell-bench-dashboard-") as tmp:
        folder = Path(tmp)
        router = PlainRouter(folder)
        daemons: list[Daemon] = []
        dashboard: DashboardProcess | None = None
        stop = threading.Event()
        try:
            dashboard = DashboardProcess(folder, "--connect", router.endpoint)
            pid = dashboard.process.pid
            readers = [SseReader(dashboard.url + path, stop) for path in ("/api/events/fleet", f"/api/events/cell/{CELLS[0]}")]
            for r in readers:
                r.start()
            idle_cpu = cpu_percent(pid, window_s)
            idle_rss = rss_mb(pid)
            for cell in CELLS:
                (folder / cell).mkdir()
                daemons.append(Daemon(folder / cell, cell_id=cell, connect=(router.endpoint,), heartbeat_period_s=1.0).start())
            seconds = window_s + 5.0
            for d in daemons:
                with d.client() as client:
                    client.submit(job(SQUARE, id="bench", drawing_speed_mm_s=160.0 / seconds))
            time.sleep(3.0)  # planned and streaming
            events0 = sum(r.events for r in readers)
            busy_cpu = cpu_percent(pid, window_s)
            events = sum(r.events for r in readers) - events0
            busy_rss = rss_mb(pid)
            followed = dashboard.get("/api/fleet")["cells"]
            return {
                "cells_followed": sum(1 for c in followed if c["alive"]),
                "window_s": window_s,
                "idle_cpu_pct_of_one_core": round(idle_cpu, 2),
                "idle_rss_mb": round(idle_rss, 1),
                "three_cells_cpu_pct_of_one_core": round(busy_cpu, 2),
                "three_cells_rss_mb": round(busy_rss, 1),
                "cpu_ratio_three_cells_to_idle": round(busy_cpu / idle_cpu, 2) if idle_cpu > 0 else None,
                "sse_events_per_s": round(events / window_s, 1),
                "target_cpu_pct": 5.0,
                "target_rss_mb": 150.0,
                "met": busy_cpu < 5.0 and busy_rss < 150.0,
            }
        finally:
            stop.set()
            if dashboard is not None:
                dashboard.stop()
            for d in daemons:
                if d.alive():
                    d.stop()
            router.stop()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window-s", type=float, default=20.0, help="length of each measuring window, s")
    parser.add_argument("--json", default=str(ROOT / "bench" / "results" / "dashboard.json"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    report(run(args.window_s), Path(args.json))


if __name__ == "__main__":
    main()
