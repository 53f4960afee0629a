"""The job database's schema, its version, and the migrations from older versions.

The version is SQLite's ``PRAGMA user_version``. Releases before versioning never set it (0);
their schema counts as version 1. :func:`open_schema` brings a database to
:data:`SCHEMA_VERSION`:

- a new (empty) file gets the current schema; the store sets ``auto_vacuum = INCREMENTAL`` on a
  new file before anything else (so retention can give space back to the file system in small
  steps);
- an older version is first copied with SQLite's online backup API to
  ``<file>.v<old>-<UTC time>.bak`` beside it, then migrated forward in one transaction (all or
  nothing), then rewritten once by ``VACUUM`` to switch on incremental vacuum (a database created
  without it cannot switch otherwise; this needs free space about the size of the file — if it
  fails the database stays usable and retention still frees pages for reuse);
- a newer version (written by a newer release) is refused with :class:`SchemaTooNew`, the file
  untouched.
"""

from __future__ import annotations

import logging
import sqlite3
import time
from pathlib import Path

log = logging.getLogger(__name__)

SCHEMA_VERSION = 3
"""The version this release reads and writes."""

AUTO_VACUUM_INCREMENTAL = 2
"""``PRAGMA auto_vacuum`` value of incremental mode."""

_CURRENT = """
CREATE TABLE jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT UNIQUE NOT NULL,
    priority INTEGER NOT NULL,
    dry_run INTEGER NOT NULL,
    state TEXT NOT NULL,
    request TEXT,
    submitted_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    error TEXT,
    plan TEXT,
    execution TEXT,
    pruned_at REAL,
    pruned TEXT,
    request_brief TEXT
);
CREATE INDEX jobs_queue ON jobs (state, priority DESC, seq);
CREATE INDEX jobs_age ON jobs (updated_at);
CREATE INDEX jobs_unpruned ON jobs (updated_at) WHERE pruned_at IS NULL;
CREATE TABLE events (
    n INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id),
    state TEXT NOT NULL,
    at REAL NOT NULL,
    detail TEXT
);
CREATE INDEX events_job ON events (job_id, n);
CREATE TABLE plans (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id),
    report TEXT NOT NULL
);
"""
"""Version 2: version 1 plus ``pruned_at`` (UNIX time, s) / ``pruned`` (JSON list of the columns
retention dropped), the ``plans`` table (a job's whole plan report as JSON text, read only by
``jobs/<id>/plan``; ``jobs.plan`` holds its summary; jobs planned before it keep their whole
report in ``jobs.plan``), and indexes on the finishing time of all rows (deletion) and of the rows
not yet pruned (pruning), so a retention step never scans the rows it has already handled.
Version 3: ``request_brief``, the request without its picture payload (:mod:`cell.request_brief`),
written with the request, so ``jobs/<id>/info`` never reads the payload; NULL for jobs stored
before it (their brief is made from the request when read)."""

MIGRATIONS: dict[int, tuple[str, ...]] = {
    1: (
        "ALTER TABLE jobs ADD COLUMN pruned_at REAL",
        "ALTER TABLE jobs ADD COLUMN pruned TEXT",
        "CREATE INDEX jobs_age ON jobs (updated_at)",
        "CREATE INDEX jobs_unpruned ON jobs (updated_at) WHERE pruned_at IS NULL",
        "CREATE TABLE plans (job_id TEXT PRIMARY KEY REFERENCES jobs (id), report TEXT NOT NULL)",
    ),
    2: ("ALTER TABLE jobs ADD COLUMN request_brief TEXT",),
}
"""Statements taking version ``k`` to ``k + 1``."""


class SchemaError(Exception):
    """The schema cannot be brought to :data:`SCHEMA_VERSION`; the file is as it was."""


class SchemaTooNew(SchemaError):
    """The database was written by a newer release (its version is above :data:`SCHEMA_VERSION`)."""


class MigrationFailed(SchemaError):
    """The copy before migrating, or the migration itself, failed (rolled back)."""


def stored_version(db: sqlite3.Connection) -> int:
    """The schema version of an opened database: 0 for an empty file, 1 for a pre-versioning one."""
    (version,) = db.execute("PRAGMA user_version").fetchone()
    if version:
        return int(version)
    (tables,) = db.execute("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'jobs'").fetchone()
    return 1 if tables else 0


def backup_path(path: Path, version: int, at: float) -> Path:
    """Where the copy of a version-``version`` database is kept before migrating it."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(at))
    return path.with_name(f"{path.name}.v{version}-{stamp}.bak")


def open_schema(db: sqlite3.Connection, path: Path) -> None:
    """Create, migrate or refuse the schema of ``db`` (the file at ``path``); see the module doc.

    ``db`` is in autocommit mode (``isolation_level=None``). Raises :class:`SchemaTooNew`,
    :class:`MigrationFailed` (the copy or the migration failed; rolled back), or ``sqlite3.Error``
    when a new file cannot be written.
    """
    version = stored_version(db)
    if version > SCHEMA_VERSION:
        raise SchemaTooNew(
            f"the job database {path} has schema version {version}, newer than this release "
            f"understands ({SCHEMA_VERSION}): it was written by a newer tracecell; it was left as it "
            "is: run that release again, or restore the .bak copy made when it migrated the file"
        )
    if version == 0:
        _apply(db, _statements(_CURRENT))
        return
    if version < SCHEMA_VERSION:
        copy = backup_path(path, version, time.time())
        try:
            _backup(db, copy)
        except (sqlite3.Error, OSError) as exc:
            raise MigrationFailed(
                f"cannot keep a copy of the job database {path} (schema version {version}) as {copy} "
                f"before migrating it: {exc}; nothing was changed"
            ) from exc
        log.info("job database %s: schema version %d kept as %s; migrating to %d", path, version, copy, SCHEMA_VERSION)
        try:
            _migrate(db, version)
        except sqlite3.Error as exc:
            raise MigrationFailed(
                f"migrating the job database {path} from schema version {version} to {SCHEMA_VERSION} "
                f"failed ({exc}); it was rolled back and left as it was (a copy is in {copy})"
            ) from exc
        log.info("job database %s migrated to schema version %d", path, SCHEMA_VERSION)
    _enable_incremental_vacuum(db, path)


def _statements(script: str) -> list[str]:
    return [s.strip() for s in script.split(";") if s.strip()]


def _backup(db: sqlite3.Connection, copy: Path) -> None:
    """A consistent copy of ``db`` (WAL content included) at ``copy``, flushed to disk."""
    target = sqlite3.connect(copy)
    try:
        db.backup(target)
    finally:
        target.close()


def _migrate(db: sqlite3.Connection, version: int) -> None:
    """Apply every migration from ``version`` up in one transaction, recording the new version."""
    _apply(db, [statement for step in range(version, SCHEMA_VERSION) for statement in MIGRATIONS[step]])


def _apply(db: sqlite3.Connection, statements: list[str]) -> None:
    """Run ``statements`` and set the version to :data:`SCHEMA_VERSION`, all in one transaction
    (rolled back whole on any error)."""
    db.execute("BEGIN IMMEDIATE")
    try:
        for statement in statements:
            db.execute(statement)
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
        db.execute("COMMIT")
    except BaseException:
        db.execute("ROLLBACK")
        raise


def _enable_incremental_vacuum(db: sqlite3.Connection, path: Path) -> None:
    """Switch an existing database to incremental auto-vacuum (one ``VACUUM``), if not yet."""
    (mode,) = db.execute("PRAGMA auto_vacuum").fetchone()
    if mode == AUTO_VACUUM_INCREMENTAL:
        return
    started = time.monotonic()
    try:
        db.execute(f"PRAGMA auto_vacuum = {AUTO_VACUUM_INCREMENTAL}")
        db.execute("VACUUM")
    except sqlite3.Error as exc:
        log.warning("job database %s: cannot switch to incremental vacuum (%s); retention frees pages "
                    "for reuse but the file will not shrink", path, exc)
        return
    log.info("job database %s: switched to incremental vacuum in %.1f s", path, time.monotonic() - started)
