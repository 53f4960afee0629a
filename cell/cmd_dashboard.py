"""``tracecell dashboard``: the live web dashboard of a cell or a fleet (cell/dashboard/).

Zenoh side: ``--zenoh FILE`` (a session JSON5 file, e.g. a viewer's TLS and credentials, see
docs/security.md), else a peer connected to ``--connect`` (default: the listen endpoints of the
cell of ``--config``). ``--cell ID`` (repeatable) follows those cells; without it, every cell seen
under the prefix (a router with access control refuses such wildcard subscriptions: name the
cells there). HTTP side: ``--listen HOST:PORT`` (default 127.0.0.1:8080); an address other than
loopback needs ``--allow-remote`` (put a reverse proxy with TLS and authentication in front of
it: the dashboard has no login of its own). ``--operator`` shows and allows submit and cancel;
give it operator credentials (the router refuses a viewer's anyway).
"""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import json
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from cell.cli import add_command

log = logging.getLogger(__name__)
DEFAULT_LISTEN = "127.0.0.1:8080"


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[v6]:PORT`` too) -> (host, port); raises ValueError."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"--listen wants HOST:PORT, got {text!r}")
    return host.strip("[]") or "127.0.0.1", int(port)


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


_SETTINGS_PROBE = """
import json, sys
from cell.client import daemon_endpoints
from cell.settings import SettingsError, load_settings
try:
    settings = load_settings(sys.argv[1])
    print(json.dumps({"prefix": settings.zenoh.prefix, "endpoints": daemon_endpoints(settings)}))
except SettingsError as exc:
    print(json.dumps({"error": str(exc)}))
"""


def cell_settings(config: str) -> dict[str, Any]:
    """``{"prefix", "endpoints"}`` of a cell.toml, read in a short-lived child process: the
    settings model imports the planner (~60 MB resident) that the long-running dashboard does not
    need. Raises ValueError for an invalid file."""
    done = subprocess.run([sys.executable, "-c", _SETTINGS_PROBE, config], check=False, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}, timeout=120)
    if done.returncode != 0:
        raise ValueError(f"cannot read {config}: {done.stderr.strip()}")
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    if "error" in doc:
        raise ValueError(doc["error"])
    return doc


def _zenoh_config(args: argparse.Namespace) -> tuple[Any, str]:
    """The session config and the key prefix."""
    from cell.zenoh_api import client_config, load_config

    settings = cell_settings(args.config) if not (args.prefix and (args.zenoh or args.connect)) else {}
    prefix = args.prefix or settings["prefix"]
    if args.zenoh:
        return load_config(Path(args.zenoh).resolve()), prefix
    config = client_config(args.connect or settings["endpoints"])
    config.insert_json5("mode", '"client"')  # routed by a router; a daemon (a peer) accepts clients too
    return config, prefix


async def serve(args: argparse.Namespace, host: str, port: int) -> int:
    """Run until SIGTERM/SIGINT."""
    from aiohttp import web

    from cell.dashboard.fleet import Fleet
    from cell.dashboard.server import Changes, make_app

    config, prefix = _zenoh_config(args)
    loop = asyncio.get_running_loop()
    changes = Changes(loop)
    stop = asyncio.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    with Fleet(config, prefix, tuple(args.cell or ()), on_change=changes.notify) as fleet:
        runner = web.AppRunner(make_app(fleet, changes, "operator" if args.operator else "viewer"),
                               handle_signals=False, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, host, port)
        await site.start()
        bound = runner.addresses[0][1] if runner.addresses else port
        shown = f"[{host}]" if ":" in host else host
        print(f"dashboard on http://{shown}:{bound}/ ({'operator' if args.operator else 'viewer'}, "
              f"cells: {', '.join(args.cell) if args.cell else f'every cell under {prefix}/'})", flush=True)
        await stop.wait()
        await runner.cleanup()
    return 0


def run(args: argparse.Namespace) -> int:
    """Check the options, then serve."""
    from zenoh import ZError

    try:
        host, port = parse_listen(args.listen)
    except ValueError as exc:
        print(f"tracecell dashboard: {exc}", file=sys.stderr)
        return 2
    if not is_loopback(host) and not args.allow_remote:
        print(f"tracecell dashboard: {host} is not a loopback address; the dashboard has no login of its own, so "
              "binding elsewhere needs --allow-remote (and a reverse proxy with TLS and authentication in front)",
              file=sys.stderr)
        return 2
    try:
        return asyncio.run(serve(args, host, port))
    except (ValueError, OSError, ZError) as exc:
        print(f"tracecell dashboard: {exc}", file=sys.stderr)
        return 2


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``dashboard`` sub-command."""
    from config import config_path

    parser = add_command(subparsers, "dashboard")
    parser.add_argument("--listen", default=DEFAULT_LISTEN, help=f"HTTP address, HOST:PORT (default {DEFAULT_LISTEN}; port 0: any free one)")
    parser.add_argument("--allow-remote", action="store_true", help="allow a --listen address that is not loopback")
    parser.add_argument("--zenoh", help="Zenoh session JSON5 file (e.g. a viewer's TLS and credentials)")
    parser.add_argument("--config", default=str(config_path("cell.toml")), help="cell.toml (the prefix, and the endpoints without --zenoh)")
    parser.add_argument("--connect", action="append", help="daemon or router endpoint (default: the config's listen endpoints)")
    parser.add_argument("--cell", action="append", help="follow this cell id (repeatable; default: every cell seen)")
    parser.add_argument("--prefix", help="key prefix (default: the config's [zenoh] prefix)")
    parser.add_argument("--operator", action="store_true", help="show and allow submit and cancel (give operator credentials)")
    parser.set_defaults(func=run)
