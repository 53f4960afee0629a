"""Client sub-commands: ``submit PICTURE [--wait]``, ``jobs``, ``cancel ID``, ``speed ID PERCENT``, ``schema``.

They reach the daemon over Zenoh at the endpoints of the cell config (``--config``) or
``--connect``. Exit codes: 0 success (a job done, or queued without ``--wait``), 1 the job ended
failed/cancelled/interrupted, 2 refused or no answer from the daemon.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from cell.cli import add_command
from cell.client import CellClient, CellClientError, daemon_endpoints
from cell.drawing_args import add_drawing_options, drawing_fields, picture_document
from cell.jobs import job_schema
from cell.keys import CellKeys
from cell.settings import DEFAULT_CONFIG, SettingsError, load_settings
from planning.errors import PlanningError
from planning.ordering import METHODS

_BAR = 30


def add_connection_options(parser: argparse.ArgumentParser) -> None:
    """``--config`` and ``--connect``: which cell, and where its daemon listens."""
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="cell.toml of the cell (keys, endpoints)")
    parser.add_argument("--connect", action="append", help="daemon endpoint (default: the config's listen endpoints)")


def open_client(args: argparse.Namespace) -> CellClient:
    """A client for the cell named by ``--config``/``--connect``; raises SettingsError."""
    settings = load_settings(args.config)
    return CellClient(CellKeys(settings.key_prefix), args.connect or daemon_endpoints(settings))


def job_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The job document for ``submit``: a PNG/JPEG, SVG or DXF file, or a JSON file of contours in mm."""
    path = Path(args.picture)
    if path.suffix.lower() == ".json":
        contours = json.loads(path.read_text())
        picture: dict[str, Any] = {"contours": contours["contours"] if isinstance(contours, dict) else contours}
    else:
        picture = picture_document(path.read_bytes(), drawing_fields(args))
    job: dict[str, Any] = {"picture": picture, "priority": args.priority, "dry_run": args.dry_run}
    if args.preview:
        job["preview"] = True
    placement = {k: v for k, v in (("width_mm", args.width_mm), ("origin_mm", args.origin_mm), ("scale", args.scale))
                 if v is not None}
    if placement:
        job["placement"] = placement
    for key, value in (("id", args.id), ("drawing_speed_mm_s", args.speed), ("clearance_mm", args.clearance),
                       ("method", args.method), ("seed", args.seed)):
        if value is not None:
            job[key] = value
    return job


def progress_line(doc: dict[str, Any]) -> str:
    """One status line: state, and a bar with contour and ETA while running."""
    progress = doc.get("progress")
    if not progress:
        return f"{doc.get('state', '?')}"
    done = int(round(progress["fraction"] * _BAR))
    contour = f" contour {progress['contour']}" if progress.get("contour") is not None else f" {progress['segment']}"
    speed = progress.get("speed", 1.0)
    slowed = f", speed {speed:.0%}" if speed < 1.0 else ""
    return f"[{'#' * done}{'.' * (_BAR - done)}] {progress['fraction']:4.0%}{contour}, ETA {progress['eta_s']:5.1f} s{slowed}"


class ProgressPrinter:
    """Shows a job's publications on ``stream``: on a terminal one line redrawn in place; else
    (a log, CI) a new line only when the state changes or progress passes another 10 %."""

    def __init__(self, prefix: str = "", stream: TextIO = sys.stderr) -> None:
        self.prefix = prefix
        self.stream = stream
        self.redraw = stream.isatty()
        self._last: tuple[str, int] | None = None

    def __call__(self, doc: dict[str, Any]) -> None:
        """Show one status publication."""
        if self.redraw:
            print(f"\r{self.prefix}{progress_line(doc):<70}", end="", file=self.stream, flush=True)
            return
        progress = doc.get("progress") or {}
        mark = (str(doc.get("state")), int(progress.get("fraction", 0.0) * 10))
        if mark != self._last:
            self._last = mark
            print(f"{self.prefix}{progress_line(doc)}", file=self.stream, flush=True)

    def close(self) -> None:
        """End the redrawn line."""
        if self.redraw:
            print(file=self.stream)


def follow_job(client: CellClient, job_id: str, timeout_s: float) -> int:
    """Follow a job with a progress line on stderr; print the final document; exit code."""
    show = ProgressPrinter(f"{job_id[:12]} ")
    final = client.follow(job_id, show, timeout_s)
    show.close()
    print(json.dumps({k: final.get(k) for k in ("id", "state", "error", "execution") if final.get(k) is not None}, indent=1))
    return 0 if final.get("state") == "done" else 1


def run_submit(args: argparse.Namespace) -> int:
    """``submit``."""
    try:
        job = job_from_args(args)
    except (OSError, ValueError, KeyError, PlanningError) as exc:
        print(f"tracecell submit: cannot read {args.picture}: {exc}", file=sys.stderr)
        return 2
    with open_client(args) as client:
        reply = client.submit(job)
        if "id" not in reply or reply.get("state") in (None, "failed"):
            print(json.dumps(reply, indent=1), file=sys.stderr)
            return 2
        print(reply["id"])
        return follow_job(client, reply["id"], args.timeout) if args.wait else 0


def run_jobs(args: argparse.Namespace) -> int:
    """``jobs``: a table of recent jobs."""
    with open_client(args) as client:
        reply = client.list(args.limit, tuple(args.state or ()))
    if "error" in reply:
        print(json.dumps(reply), file=sys.stderr)
        return 2
    print(f"{'id':34} {'state':12} {'prio':>4} {'dry':3} error")
    for job in reply["jobs"]:
        error = job.get("error", {}).get("error", "") if job.get("error") else ""
        print(f"{job['id']:34} {job['state']:12} {job['priority']:>4} {'y' if job['dry_run'] else '-':3} {error}")
    print("counts: " + ", ".join(f"{k} {v}" for k, v in reply["counts"].items() if v))
    return 0


def run_cancel(args: argparse.Namespace) -> int:
    """``cancel ID``."""
    with open_client(args) as client:
        reply = client.cancel(args.id)
        print(json.dumps(reply))
        if "error" in reply:
            return 2
        return follow_job(client, args.id, args.timeout) if args.wait else 0


def run_schema(_args: argparse.Namespace) -> int:
    """``schema``: the job's JSON Schema."""
    print(json.dumps(job_schema(), indent=2))
    return 0


def run_speed(args: argparse.Namespace) -> int:
    """``speed ID PERCENT``."""
    with open_client(args) as client:
        reply = client.speed(args.id, args.percent)
    print(json.dumps(reply))
    return 2 if "error" in reply else 0


def guarded(run: Any) -> Any:
    """``run`` with configuration and daemon-unreachable errors turned into exit code 2."""
    def wrapped(args: argparse.Namespace) -> int:
        try:
            return int(run(args))
        except (SettingsError, CellClientError) as exc:
            print(f"tracecell {args.command}: {exc}", file=sys.stderr)
            return 2

    return wrapped


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``submit``, ``jobs``, ``cancel``, ``speed`` and ``schema``."""
    p = add_command(subparsers, "submit")
    p.add_argument("picture")
    p.add_argument("--wait", action="store_true", help="follow the job to its end with a progress bar")
    p.add_argument("--id", help="client-chosen job id")
    p.add_argument("--width-mm", type=float, help="picture width on the plane, mm (default: the cell's [planning] width_mm)")
    p.add_argument("--origin-mm", type=float, nargs=2, metavar=("X", "Y"), help="picture centre on the plane, mm")
    p.add_argument("--speed", type=float, help="drawing speed, mm/s (default: the cell's [planning.trajectory] draw_speed_mm_s)")
    p.add_argument("--clearance", type=float, help="travel height above the plane, mm (default: the cell's [planning.trajectory] clearance_mm)")
    p.add_argument("--preview", action="store_true",
                   help="run the whole job in the air, lifted by the clearance height along the plane normal")
    p.add_argument("--method", choices=sorted(METHODS), help="ordering method")
    p.add_argument("--seed", type=int, help="ordering seed")
    p.add_argument("--priority", type=int, default=0, help="higher runs first")
    p.add_argument("--dry-run", action="store_true", help="plan and validate only")
    p.add_argument("--timeout", type=float, default=3600.0, help="--wait gives up after this many s")
    add_drawing_options(p)
    add_connection_options(p)
    p.set_defaults(func=guarded(run_submit))

    p = add_command(subparsers, "jobs")
    p.add_argument("--limit", type=int, default=20)
    p.add_argument("--state", action="append", help="only jobs in this state (repeatable)")
    add_connection_options(p)
    p.set_defaults(func=guarded(run_jobs))

    p = add_command(subparsers, "cancel")
    p.add_argument("id")
    p.add_argument("--wait", action="store_true", help="follow the job to its end")
    p.add_argument("--timeout", type=float, default=120.0)
    add_connection_options(p)
    p.set_defaults(func=guarded(run_cancel))

    p = add_command(subparsers, "speed")
    p.add_argument("id")
    p.add_argument("percent", type=float, help="percent of the planned speed, 10-100 (the arm ramps to it)")
    add_connection_options(p)
    p.set_defaults(func=guarded(run_speed))

    p = add_command(subparsers, "schema")
    p.set_defaults(func=run_schema)
