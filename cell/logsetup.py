"""Daemon logging on stderr, journald-friendly.

Under systemd (``$JOURNAL_STREAM`` set) each line starts with the syslog priority (``<3>``
error ... ``<7>`` debug), which journald turns into the entry's priority, and carries no
timestamp (journald adds its own). Elsewhere lines get a timestamp and the level name.
"""

from __future__ import annotations

import logging
import os
import sys

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3, logging.CRITICAL: 2}


class JournalFormatter(logging.Formatter):
    """``<priority>LEVEL name: message`` (exceptions on the following lines, same priority)."""

    def format(self, record: logging.LogRecord) -> str:
        prefix = f"<{_PRIORITY.get(record.levelno, 6)}>"
        return "\n".join(prefix + line for line in super().format(record).splitlines())


def configure(verbose: bool) -> None:
    """Replace the root handler with the daemon's stderr handler."""
    handler = logging.StreamHandler(sys.stderr)
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(JournalFormatter("%(levelname)s %(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, handlers=[handler], force=True)
