"""``tracecell watch``: a live terminal dashboard of one cell (plain ANSI redraw, Ctrl-C quits).

Subscribes to the heartbeat, the robot joints, every job's status and plan metrics; shows the
daemon (which instance holds the cell, and when the holder changed) and robot state, the
queue, the current job's progress and the latest metrics.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import Any

from cell.cli import add_command
from cell.cmd_client import guarded, add_connection_options, open_client, progress_line
from cell.instance import Instance

_CLEAR = "\x1b[H\x1b[2J"
_REDRAW_S = 0.25
_ONCE_TIMEOUT_S = 10.0


class Dashboard:
    """The latest publications, rendered as text."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.heartbeat: dict[str, Any] = {}
        self.heartbeat_seen = 0.0
        self.joints: dict[str, Any] = {}
        self.jobs: dict[str, dict[str, Any]] = {}
        self.metrics: dict[str, Any] = {}
        self.holder: Instance | None = None
        self.previous_holder: Instance | None = None
        self.holder_changed_at = 0.0

    def _saw(self, doc: dict[str, Any]) -> None:
        """Note the publishing instance (lock held); a new one is a change of holder."""
        try:
            instance = Instance.from_doc(doc["instance"])
        except (KeyError, TypeError, ValueError):
            return  # a daemon without identity
        if self.holder is not None and instance.id != self.holder.id:
            self.previous_holder, self.holder_changed_at = self.holder, time.time()
        self.holder = instance

    def on_heartbeat(self, _key: str, doc: dict[str, Any]) -> None:
        with self.lock:
            self.heartbeat, self.heartbeat_seen = doc, time.monotonic()
            self._saw(doc)

    def on_joints(self, _key: str, doc: dict[str, Any]) -> None:
        with self.lock:
            self.joints = doc
            self._saw(doc)

    def on_status(self, _key: str, doc: dict[str, Any]) -> None:
        with self.lock:
            self.jobs[doc["id"]] = doc
            if len(self.jobs) > 50:
                self.jobs.pop(next(iter(self.jobs)))
            self._saw(doc)

    def on_metrics(self, _key: str, doc: dict[str, Any]) -> None:
        with self.lock:
            self.metrics = doc
            self._saw(doc)

    def _holder_lines(self) -> list[str]:
        """Who holds the cell, and the last change of holder (lock held)."""
        lines = [f"held by {self.holder.describe() if self.holder else 'a daemon without identity'}"]
        if self.previous_holder is not None:
            at = time.strftime("%H:%M:%S", time.localtime(self.holder_changed_at))
            lines.append(f"holder changed at {at}: before, {self.previous_holder.describe()}")
        return lines

    def render(self) -> str:
        """The whole screen."""
        with self.lock:
            hb, joints, jobs, metrics = dict(self.heartbeat), dict(self.joints), list(self.jobs.values()), dict(self.metrics)
            age = time.monotonic() - self.heartbeat_seen if self.heartbeat_seen else math.inf
            holder = self._holder_lines()
        if not hb:
            return "waiting for the cell's heartbeat..."
        robot = hb.get("robot", {})
        stale = f"  (no heartbeat for {age:.0f} s)" if age > 3 * hb.get("period_s", 1.0) else ""
        degrees = " ".join(f"{math.degrees(v):7.1f}" for v in joints.get("joints_rad", []))
        lines = [
            f"cell {hb.get('cell')}  daemon {hb.get('daemon')}  seq {hb.get('seq')}  up {hb.get('uptime_s', 0):.0f} s{stale}",
            *holder,
            f"robot {robot.get('state')}  {robot.get('error', '')}",
            f"joints (deg) {degrees}",
            f"queue {hb.get('queue_depth')}  planning {hb.get('planning_job') or '-'}  current {hb.get('current_job') or '-'}",
            "",
        ]
        current = next((j for j in jobs if j["id"] == hb.get("current_job")), None)
        if current is not None:
            lines += [f"current job {current['id']}: {progress_line(current)}", ""]
        if metrics:
            m = metrics.get("metrics", {})
            lines.append(
                f"last plan {metrics.get('id')}: draw {m.get('draw_length_mm', 0):.0f} mm, free travel "
                f"{m.get('free_travel_mm', 0):.0f} mm (random {m.get('random_free_travel_mm', 0):.0f} mm), "
                f"planned in {m.get('planning_time_s', 0):.2f} s"
            )
            lines.append("")
        lines.append("recent jobs:")
        for job in reversed(jobs[-10:]):
            error = job.get("error", {}).get("error", "") if job.get("error") else ""
            lines.append(f"  {job['id']:34} {job['state']:12} {error}")
        return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Redraw until Ctrl-C."""
    board = Dashboard()
    with open_client(args) as client:
        keys = client.keys
        client.subscribe(keys.status, board.on_heartbeat)
        client.subscribe(keys.joints, board.on_joints)
        client.subscribe(keys.job_status("*"), board.on_status)
        client.subscribe(keys.job_metrics("*"), board.on_metrics)
        started = time.monotonic()
        try:
            while True:
                if args.once and not board.heartbeat_seen:
                    if time.monotonic() - started > _ONCE_TIMEOUT_S:
                        print("no heartbeat from the cell", file=sys.stderr)
                        return 2
                    time.sleep(0.05)
                    continue
                sys.stdout.write(("" if args.once else _CLEAR) + board.render() + "\n")
                sys.stdout.flush()
                if args.once:
                    return 0
                time.sleep(_REDRAW_S)
        except KeyboardInterrupt:
            return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``watch`` sub-command."""
    parser = add_command(subparsers, "watch")
    parser.add_argument("--once", action="store_true", help="draw one screen after the first heartbeat and exit")
    add_connection_options(parser)
    parser.set_defaults(func=guarded(run))
