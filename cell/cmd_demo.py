"""``tracecell demo``: the whole cell on the embedded defaults with the bundled sample logo.

Starts a private ``tracecell daemon``: cell id ``demo-<pid>`` (no real cell's), its simulated
arm, a throw-away state folder, a Zenoh peer on a free loopback port that connects nowhere
(no multicast or gossip scouting), so it can never reach, or be reached by, a cell service
running on the same PC. Before submitting ``config/samples/logo.png`` it waits for that
daemon's heartbeat (its pid, the demo cell id); it follows the job with a progress bar (every
status must come from that daemon), prints the plan and execution summary, then stops the
daemon (SIGTERM). Exit code 0 if the job ended ``done``; 1 otherwise, or if the daemon did not
start (the reason and its log are printed, nothing is submitted). With ``--dashboard`` it also
starts a ``tracecell dashboard`` (operator, loopback) following the demo cell and prints its
URL; without, it prints the command that starts one.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import queue
import re
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from cell.cli import add_command
from cell.client import CellClient, CellClientError
from cell.cmd_client import ProgressPrinter
from cell.instance import host_name
from cell.keys import CellKeys
from cell.settings import load_settings
from config import config_path

SAMPLE_LOGO = config_path("samples", "logo.png")
_START_TIMEOUT_S = 30.0
# The demo daemon's Zenoh session: a peer on loopback that dials nothing and finds nobody.
_PRIVATE_ZENOH = """{{
  mode: "peer",
  listen: {{ endpoints: [{endpoint}] }},
  connect: {{ endpoints: [] }},
  scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},
  open: {{ return_conditions: {{ declares: false }} }},
}}
"""


class DemoError(Exception):
    """The demo's own daemon did not start, or something else than it answered."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` sub-command."""
    parser = add_command(subparsers, "demo")
    parser.add_argument("--picture", default=str(SAMPLE_LOGO), help="picture to draw (default: the bundled logo)")
    parser.add_argument("--width-mm", type=float, default=None, help="picture width on the plane, mm (default: the cell's)")
    parser.add_argument("--speed", type=float, default=None, help="drawing speed, mm/s (default: the cell's)")
    parser.add_argument("--dry-run", action="store_true", help="plan only, do not stream")
    parser.add_argument("--listen", default=None, help="the demo daemon's endpoint (default: a free loopback port)")
    parser.add_argument("--dashboard", nargs="?", const="127.0.0.1:8080", default=None, metavar="HOST:PORT",
                        help="also run a web dashboard of the demo cell (default address 127.0.0.1:8080)")
    parser.set_defaults(func=run)


def _free_loopback_endpoint() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{probe.getsockname()[1]}"


def _start_daemon(folder: Path, listen: str | None, verbose: bool) -> tuple[subprocess.Popen[bytes], Path]:
    """The private daemon (see the module's docstring) and its cell.toml."""
    endpoint = listen or _free_loopback_endpoint()
    (folder / "zenoh.json5").write_text(_PRIVATE_ZENOH.format(endpoint=json.dumps(endpoint)))
    config = folder / "cell.toml"
    config.write_text(
        f'[cell]\nid = "demo-{os.getpid()}"\nstate_dir = "{folder / "state"}"\n'
        f'[zenoh]\nconfig = "{folder / "zenoh.json5"}"\nlisten = [{json.dumps(endpoint)}]\n'
        '[driver]\nkind = "sim"\n'
    )
    command = [sys.executable, "-m", "cell.cli", *(["-v"] if verbose else []), "daemon", "--config", str(config)]
    return subprocess.Popen(command, stderr=(folder / "daemon.log").open("wb")), config


def _start_dashboard(folder: Path, endpoint: str, cell_id: str, listen: str) -> tuple[subprocess.Popen[bytes], str]:
    """``tracecell dashboard`` following the demo cell, and its URL once it serves."""
    command = [sys.executable, "-m", "cell.cli", "dashboard", "--connect", endpoint, "--cell", cell_id,
               "--prefix", "tracecell", "--listen", listen, "--operator"]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=(folder / "dashboard.log").open("wb"))
    assert process.stdout is not None
    deadline = time.monotonic() + _START_TIMEOUT_S
    while time.monotonic() < deadline and process.poll() is None:
        if select.select([process.stdout], [], [], 0.2)[0]:
            found = re.search(r"(http://\S+/)", process.stdout.readline().decode())
            if found:
                return process, f"{found.group(1)}cell/{cell_id}"
    process.kill()
    process.wait(10)
    raise DemoError(f"its dashboard did not start: {(folder / 'dashboard.log').read_text()}")


def _wait_up(client: CellClient, daemon: subprocess.Popen[bytes], cell_id: str) -> dict[str, Any]:
    """The first heartbeat of ``daemon`` itself (its pid on this host, the demo's cell id,
    serving); raises DemoError if it exits or stays silent for ``_START_TIMEOUT_S``."""
    beats: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
    client.subscribe(client.keys.status, lambda _k, doc: beats.put(doc))
    deadline = time.monotonic() + _START_TIMEOUT_S
    while True:
        if daemon.poll() is not None:
            raise DemoError(f"its daemon exited with status {daemon.returncode} before it was up")
        if time.monotonic() > deadline:
            raise DemoError(f"its daemon did not come up within {_START_TIMEOUT_S:.0f} s")
        try:
            beat = beats.get(timeout=0.1)
        except queue.Empty:
            continue
        instance = beat.get("instance") or {}
        mine = (instance.get("pid"), instance.get("host"), beat.get("cell")) == (daemon.pid, host_name(), cell_id)
        if not mine:
            raise DemoError(f"a daemon other than its own answered on {client.keys.status}: {beat}")
        if beat.get("daemon") == "running":
            return instance


def _from(instance: dict[str, Any], show: ProgressPrinter) -> Any:
    """``show`` for status publications that come from ``instance``; DemoError for others."""
    def on_status(doc: dict[str, Any]) -> None:
        if doc.get("instance") != instance:
            raise DemoError(f"a job status came from another daemon than its own: {doc.get('instance')}")
        show(doc)

    return on_status


def _ms(seconds: float | None) -> str:
    """A send interval in ms, or "n/a" when the stream ended before two setpoints were sent."""
    return "n/a" if seconds is None else f"{seconds * 1e3:.2f} ms"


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
            f"after submit, send interval p50 {_ms(execution.get('interval_p50_s'))} / p99 {_ms(execution.get('interval_p99_s'))}, "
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
        dashboard: subprocess.Popen[bytes] | None = None
        try:
            settings = load_settings(config)
            with CellClient(CellKeys(settings.key_prefix), settings.zenoh.listen) as client:
                instance = _wait_up(client, daemon, settings.cell.id)
                print(f"demo daemon: cell {settings.cell.id}, pid {daemon.pid}, {settings.zenoh.listen[0]}, "
                      f"simulated arm, state in a throw-away folder")
                if args.dashboard:
                    dashboard, url = _start_dashboard(Path(tmp), settings.zenoh.listen[0], settings.cell.id, args.dashboard)
                    print(f"dashboard: {url}")
                else:
                    print(f"dashboard: none running; start one with `tracecell demo --dashboard`, or while this runs: "
                          f"tracecell dashboard --connect {settings.zenoh.listen[0]} --cell {settings.cell.id}")
                submitted_at = time.time()
                reply = client.submit(job)
                if reply.get("state") != "queued":
                    print(json.dumps(reply, indent=1), file=sys.stderr)
                    return 1
                print(f"submitted {picture.name} as job {reply['id']}")
                show = ProgressPrinter(stream=sys.stdout)
                client.follow(reply["id"], _from(instance, show))
                show.close()
                info = client.info(reply["id"])
                plan = client.plan(reply["id"]).get("plan") or {}
            print(_summary(info, plan, submitted_at))
            return 0 if info["state"] == "done" else 1
        except (CellClientError, DemoError) as exc:
            print(f"tracecell demo: {exc}; daemon log:\n{(Path(tmp) / 'daemon.log').read_text()}", file=sys.stderr)
            return 1
        finally:
            if dashboard is not None:
                dashboard.terminate()
                dashboard.wait(30)
            daemon.terminate()
            daemon.wait(60)
