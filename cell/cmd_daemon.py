"""``tracecell daemon [--config cell.toml]``: run the cell daemon in the foreground."""

from __future__ import annotations

import argparse
import logging

from cell import logsetup
from cell.cli import add_command
from cell.settings import DEFAULT_CONFIG, SettingsError

log = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``daemon`` sub-command."""
    parser = add_command(subparsers, "daemon")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help=f"cell.toml (default: {DEFAULT_CONFIG})")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Exit codes: 0 after a clean stop, 2 for a bad configuration, 1 if it cannot start (or
    another daemon holds the cell), 70 if the executor thread died (systemd restarts it)."""
    logsetup.configure(args.verbose)
    from cell.daemon import Daemon  # imported here: the other sub-commands stay light

    try:
        daemon = Daemon(args.config, verbose=args.verbose)
    except SettingsError as exc:
        log.error("%s", exc)
        return 2
    try:
        return daemon.run()
    except Exception as exc:  # noqa: BLE001 - the daemon's last word goes to the journal
        log.exception("daemon failed: %s", exc)
        return 1
