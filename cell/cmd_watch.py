"""``tracecell watch``: a live terminal dashboard of one cell (plain ANSI redraw, Ctrl-C quits).

Subscribes to the heartbeat, the robot joints, every job's status and plan metrics; shows the
daemon (which instance holds the cell, and when the holder changed) and robot state, the
queue, the current job's progress and the latest metrics. On a terminal, keys change the
running job's speed override (``jobs/<id>/speed``, operators only): ``-`` / ``+`` by 10 %,
``1`` ... ``9`` to 10 ... 90 %, ``0`` back to 100 %.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import select
import sys
import termios
import threading
import time
import tty
from collections.abc import Iterator
from typing import Any

from cell.cli import add_command
from cell.client import CellClient, CellClientError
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
        self.note = ""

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
            lines += [f"current job {current['id']}: {progress_line(current)}",
                      "speed: - / + by 10 %, 1-9: 10-90 %, 0: 100 %", ""]
        if self.note:
            lines += [self.note, ""]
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


def speed_for_key(key: str, current: float) -> float | None:
    """The speed (percent) key ``key`` asks for when the job runs at ``current`` percent, or None."""
    if key == "-":
        return max(10.0, current - 10.0)
    if key == "+":
        return min(100.0, current + 10.0)
    if key.isdigit():
        return 100.0 if key == "0" else 10.0 * int(key)
    return None


def on_key(board: Dashboard, client: CellClient, key: str) -> None:
    """Apply a speed key to the current job; the reply becomes the dashboard's note."""
    with board.lock:
        job_id = board.heartbeat.get("current_job")
        progress = (board.jobs.get(job_id) or {}).get("progress") or {}
    percent = speed_for_key(key, 100.0 * progress.get("speed", 1.0))
    if job_id is None or percent is None:
        return
    try:
        reply = client.speed(job_id, percent)
    except CellClientError as exc:
        reply = {"error": "no_reply", "details": str(exc)}
    note = f"speed {percent:.0f} % asked" if "error" not in reply else f"speed refused: {reply['error']}: {reply.get('details')}"
    with board.lock:
        board.note = note


@contextlib.contextmanager
def keys_read() -> Iterator[bool]:
    """Single keys from a terminal on stdin (cbreak mode, restored after); yields False when
    stdin is not a terminal."""
    if not sys.stdin.isatty():
        yield False
        return
    saved = termios.tcgetattr(sys.stdin)
    tty.setcbreak(sys.stdin)
    try:
        yield True
    finally:
        termios.tcsetattr(sys.stdin, termios.TCSADRAIN, saved)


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
            with keys_read() as interactive:
                return _loop(args, board, client, started, interactive and not args.once)
        except KeyboardInterrupt:
            return 0


def _loop(args: argparse.Namespace, board: Dashboard, client: CellClient, started: float, interactive: bool) -> int:
    """Draw (once, or every ``_REDRAW_S`` s taking speed keys) until done."""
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
        if interactive and select.select([sys.stdin], [], [], _REDRAW_S)[0]:
            on_key(board, client, sys.stdin.read(1))
        elif not interactive:
            time.sleep(_REDRAW_S)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``watch`` sub-command."""
    parser = add_command(subparsers, "watch")
    parser.add_argument("--once", action="store_true", help="draw one screen after the first heartbeat and exit")
    add_connection_options(parser)
    parser.set_defaults(func=guarded(run))
