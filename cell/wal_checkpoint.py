"""WAL checkpoints off the write path: a thread with its own SQLite connection.

SQLite's automatic checkpoint runs inside the commit that crosses the WAL threshold (1000
pages), i.e. in whichever write happens to come then — a submission, a state change or a
retention step — and holds the store's lock while it copies pages and syncs the file (measured:
a submit's worst latency 374 ms under retention on a loaded machine, 76 ms with this thread;
``bench/retention.py``). The store switches the automatic checkpoint off and this thread runs a
``PASSIVE`` checkpoint every ``period_s`` on a second connection instead: WAL mode lets it copy
pages while the store keeps writing, and it never takes the store's lock.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from pathlib import Path

log = logging.getLogger(__name__)


class WalCheckpointer:
    """Checkpoint the WAL of the database at ``path`` every ``period_s`` (s) until :meth:`stop`."""

    def __init__(self, path: Path, period_s: float = 0.5) -> None:
        self.path = path
        self.period_s = period_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="wal-checkpoint", daemon=True)

    def start(self) -> WalCheckpointer:
        """Start the thread."""
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread (after the checkpoint under way, if any)."""
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        try:
            db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        except sqlite3.Error as exc:
            log.error("cannot open %s for checkpoints: %s", self.path, exc)
            return
        try:
            while not self._stop.wait(self.period_s):
                try:
                    db.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchall()
                except sqlite3.Error as exc:  # disk full, I/O error: the next one tries again
                    log.debug("checkpoint of %s failed: %s", self.path, exc)
        finally:
            db.close()
