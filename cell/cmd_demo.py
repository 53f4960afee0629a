"""``tracecell demo``: the whole cell on the embedded defaults with the bundled sample logo.

Starts ``tracecell daemon`` (simulated arm, Zenoh peer on loopback, a throw-away state folder),
submits ``config/samples/logo.png`` over Zenoh, follows it with a progress bar, prints the plan
and execution summary, then stops the daemon (SIGTERM). Exit code 0 if the job ended ``done``.
"""

from __future__ import annotations

import argparse
import base64
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from cell.client import CellClient, CellClientError, daemon_endpoints
from cell.cmd_client import ProgressPrinter
from cell.keys import CellKeys
from cell.settings import DEFAULT_CONFIG, load_settings
from config import config_path

SAMPLE_LOGO = config_path("samples", "logo.png")
_START_TIMEOUT_S = 30.0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` sub-command."""
    parser = subparsers.add_parser("demo", help="run the daemon with the simulated arm and draw the bundled logo")
    parser.add_argument("--picture", default=str(SAMPLE_LOGO), help="picture to draw (default: the bundled logo)")
    parser.add_argument("--width-mm", type=float, default=None, help="picture width on the plane, mm (default: the cell's)")
    parser.add_argument("--speed", type=float, default=None, help="drawing speed, mm/s (default: the cell's)")
    parser.add_argument("--dry-run", action="store_true", help="plan only, do not stream")
    parser.add_argument("--listen", default=None, help="daemon endpoint (default: the shipped zenoh.json5's)")
    parser.set_defaults(func=run)


def _start_daemon(folder: Path, listen: str | None, verbose: bool) -> tuple[subprocess.Popen[bytes], Path]:
    listen_line = f'listen = ["{listen}"]\n' if listen else ""
    config = folder / "cell.toml"
    config.write_text(
        f'[cell]\nstate_dir = "{folder / "state"}"\n'
        f'[zenoh]\nconfig = "{DEFAULT_CONFIG.parent / "zenoh.json5"}"\n{listen_line}'
    )
    command = [sys.executable, "-m", "cell.cli", *(["-v"] if verbose else []), "daemon", "--config", str(config)]
    return subprocess.Popen(command, stderr=(folder / "daemon.log").open("wb")), config


def _wait_up(client: CellClient, daemon: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + _START_TIMEOUT_S
    while True:
        try:
            client.list(1)
            return
        except CellClientError:
            if daemon.poll() is not None or time.monotonic() > deadline:
                raise


def _summary(info: dict[str, Any], plan: dict[str, Any], submitted_at: float) -> str:
    metrics = plan.get("metrics", {})
    traj = plan.get("trajectory", {})
    validation = plan.get("validation", {})
    execution = info.get("execution") or {}
    lines = [
        f"job         {info['id']}: {info['state']}" + (f" ({info['error']['error']}: {info['error'].get('message')})" if info.get("error") else ""),
        f"plan        {len(plan.get('contours', []))} contours, draw {metrics.get('draw_length_mm', 0):.0f} mm, "
        f"free travel {metrics.get('free_travel_mm', 0):.0f} mm (random order {metrics.get('random_free_travel_mm', 0):.0f} mm), "
        f"planned in {metrics.get('planning_time_s', 0):.2f} s",
    ]
    if traj:
        lines.append(
            f"trajectory  {plan.get('robot', {}).get('name')}: {traj.get('samples')} setpoints every {traj.get('period_s')} s, "
            f"cycle {metrics.get('cycle_time_s', 0):.1f} s (drawing {metrics.get('draw_time_s', 0):.1f} s, "
            f"moves {metrics.get('transit_time_s', 0):.1f} s), validation {'passed' if validation.get('passed') else 'FAILED'}, "
            f"max deviation {validation.get('max_deviation_mm', float('nan')):.3f} mm"
        )
    if execution:
        lines.append(
            f"execution   {execution['reason']}: {execution['sent']} setpoints sent, first at +{execution['started_at'] - submitted_at:.2f} s "
            f"after submit, send interval p50 {execution['interval_p50_s'] * 1e3:.2f} ms / p99 {execution['interval_p99_s'] * 1e3:.2f} ms, "
            f"{execution['late_cycles']} late cycles"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the demo; exit code 0 if the job ended done."""
    picture = Path(args.picture)
    job: dict[str, Any] = {
        "picture": {"format": "jpeg" if picture.suffix.lower() in (".jpg", ".jpeg") else "png",
                    "data_base64": base64.b64encode(picture.read_bytes()).decode()},
        "dry_run": args.dry_run,
    }
    if args.width_mm is not None:
        job["placement"] = {"width_mm": args.width_mm}
    if args.speed is not None:
        job["drawing_speed_mm_s"] = args.speed
    with tempfile.TemporaryDirectory(prefix="tracecell-demo-") as tmp:
        daemon, config = _start_daemon(Path(tmp), args.listen, args.verbose)
        try:
            settings = load_settings(config)
            with CellClient(CellKeys(settings.key_prefix), daemon_endpoints(settings)) as client:
                _wait_up(client, daemon)
                submitted_at = time.time()
                reply = client.submit(job)
                if reply.get("state") != "queued":
                    print(json.dumps(reply, indent=1), file=sys.stderr)
                    return 1
                print(f"submitted {picture.name} as job {reply['id']}")
                show = ProgressPrinter(stream=sys.stdout)
                client.follow(reply["id"], show)
                show.close()
                info = client.info(reply["id"])
                plan = client.plan(reply["id"]).get("plan") or {}
            print(_summary(info, plan, submitted_at))
            return 0 if info["state"] == "done" else 1
        except CellClientError as exc:
            print(f"tracecell demo: {exc}; daemon log:\n{(Path(tmp) / 'daemon.log').read_text()}", file=sys.stderr)
            return 1
        finally:
            daemon.terminate()
            daemon.wait(60)
