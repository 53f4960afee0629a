"""``tracecell router --config FILE``: a Zenoh router for a site (e.g. the secure set-up).

The Zenoh Python package runs as a router (no ``zenohd`` binary is needed): this opens one
session with the given JSON5 file (relative certificate and credentials paths are taken from the
file's folder) and serves until SIGTERM or SIGINT. Zenoh's own log level comes from
``RUST_LOG`` (default ``warn``); access-control refusals are logged at TRACE (docs/security.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import threading
from pathlib import Path

import zenoh

from cell.cli import add_command
from cell.zenoh_api import load_config

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    """Serve as a router until SIGTERM/SIGINT; exit code 0."""
    zenoh.init_log_from_env_or("warn")
    config = load_config(Path(args.config).resolve())
    if args.listen:
        config.insert_json5("listen/endpoints", json.dumps(args.listen))
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    with zenoh.open(config) as session:
        log.info("router %s up, listening on %s", session.zid(), config.get_json("listen/endpoints"))
        stop.wait()
    log.info("router stopped")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``router`` sub-command."""
    parser = add_command(subparsers, "router")
    parser.add_argument("--config", required=True, help="the router's Zenoh JSON5 file")
    parser.add_argument("--listen", action="append", help="endpoint to listen on instead of the file's (repeatable)")
    parser.set_defaults(func=run)
