"""The durable job queue: one SQLite database (WAL) in the cell's state directory.

It holds each job's full request, its current state, every state change with its time (UNIX
time, s), the plan report, the execution summary and errors. Every change is committed before
the call returns, so callers publish only what is already on disk. A plan report is kept twice:
its summary (:func:`plan_summary`: no contour points, no per-segment trajectory summary, a few
kB) with the job, which every read of a job decodes, and the whole report as standard JSON text
in a table of its own, read only by :meth:`JobStore.plan_text` (hundreds of kB for a picture).

Restart rules (:meth:`JobStore.recover`): a job that was ``running`` becomes ``interrupted``
(the arm is never resumed mid-motion by itself); a job that was ``planning`` or ``ready`` goes
back to ``queued`` (plans are deterministic and are not persisted, so it is planned again);
queued jobs stay queued, in their order.

Storage faults: a database that cannot be opened or fails SQLite's ``quick_check`` (corrupt, not
a database, unreadable or read-only folder) raises :class:`StorageError` at open and the file is
left as it is (the daemon refuses to start; a person decides). A write that fails (disk full,
read-only) is rolled back and raises :class:`StorageError`; the store stays usable.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell import jsontext
from cell.jobs import ErrorCode, JobState

DB_FILE = "jobs.sqlite3"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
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
    execution TEXT
);
CREATE INDEX IF NOT EXISTS jobs_queue ON jobs (state, priority DESC, seq);
CREATE TABLE IF NOT EXISTS events (
    n INTEGER PRIMARY KEY AUTOINCREMENT,
    job_id TEXT NOT NULL REFERENCES jobs (id),
    state TEXT NOT NULL,
    at REAL NOT NULL,
    detail TEXT
);
CREATE INDEX IF NOT EXISTS events_job ON events (job_id, n);
CREATE TABLE IF NOT EXISTS plans (
    job_id TEXT PRIMARY KEY REFERENCES jobs (id),
    report TEXT NOT NULL
);
"""

#: The parts of a plan report left out of its summary: the contour points and the trajectory's
#: per-segment summary (together ~99 % of a picture's report).
PLAN_DETAIL_KEYS = ("contours", "trajectory")

ALLOWED: dict[JobState, frozenset[JobState]] = {
    JobState.QUEUED: frozenset({JobState.PLANNING, JobState.FAILED, JobState.CANCELLED}),
    JobState.PLANNING: frozenset({JobState.READY, JobState.DONE, JobState.FAILED, JobState.CANCELLED, JobState.QUEUED}),
    JobState.READY: frozenset({JobState.RUNNING, JobState.FAILED, JobState.CANCELLED, JobState.QUEUED}),
    JobState.RUNNING: frozenset({JobState.DONE, JobState.FAILED, JobState.CANCELLED, JobState.INTERRUPTED}),
}
"""Transitions the store accepts; final states have none."""


class StoreError(Exception):
    """Base of the store's refusals."""


class DuplicateJobError(StoreError):
    """A job with this id already exists."""


class UnknownJobError(StoreError):
    """No job with this id."""


class TransitionError(StoreError):
    """The job's current state does not allow the requested change (e.g. it was cancelled)."""


class StorageError(StoreError):
    """The database cannot be opened or written (corrupt, disk full, read-only); nothing changed."""


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, separators=(",", ":"))


def _loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


def plan_summary(report: dict[str, Any]) -> dict[str, Any]:
    """A plan report without :data:`PLAN_DETAIL_KEYS`."""
    return {k: v for k, v in report.items() if k not in PLAN_DETAIL_KEYS}


@dataclass(frozen=True)
class JobRecord:
    """One job as stored. Times are UNIX time, s; JSON columns are decoded."""

    seq: int
    id: str
    priority: int
    dry_run: bool
    state: JobState
    request: dict[str, Any] | None
    submitted_at: float
    updated_at: float
    error: dict[str, Any] | None
    plan: dict[str, Any] | None
    execution: dict[str, Any] | None

    def summary(self) -> dict[str, Any]:
        """Short JSON form (for lists and status): no request, no plan."""
        out: dict[str, Any] = {
            "id": self.id,
            "state": self.state.value,
            "priority": self.priority,
            "dry_run": self.dry_run,
            "submitted_at": self.submitted_at,
            "updated_at": self.updated_at,
        }
        if self.error is not None:
            out["error"] = self.error
        return out


_COLUMNS = "seq, id, priority, dry_run, state, request, submitted_at, updated_at, error, plan, execution"
#: The same columns with the request, plan and execution left out (None): a job's summary only.
_SUMMARY_COLUMNS = "seq, id, priority, dry_run, state, NULL, submitted_at, updated_at, error, NULL, NULL"


def _record(row: tuple[Any, ...]) -> JobRecord:
    seq, job_id, priority, dry_run, state, request, submitted, updated, error, plan, execution = row
    return JobRecord(
        seq, job_id, priority, bool(dry_run), JobState(state), _loads(request), submitted, updated,
        _loads(error), _loads(plan), _loads(execution),
    )


class JobStore:
    """Thread-safe access to the job database at ``state_dir/jobs.sqlite3`` (created if needed)."""

    def __init__(self, state_dir: str | Path) -> None:
        path = Path(state_dir)
        self.path = path / DB_FILE
        self._lock = threading.Lock()
        try:
            path.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        except (OSError, sqlite3.Error) as exc:
            raise StorageError(f"cannot open the job database {self.path}: {exc}") from exc
        try:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("PRAGMA foreign_keys=ON")
            (check,) = self._db.execute("PRAGMA quick_check(1)").fetchone()
            if check != "ok":
                raise sqlite3.DatabaseError(f"quick_check: {check}")
            self._db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            self._db.close()
            raise StorageError(
                f"the job database {self.path} is unusable ({exc}); it was left as it is: "
                "move it aside to start with an empty queue"
            ) from exc

    @contextmanager
    def _write(self) -> Iterator[None]:
        """One write transaction (hold the lock): committed, or rolled back on any error.

        Raises:
            StorageError: SQLite could not write (disk full, read-only, I/O error).
        """
        try:
            self._db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise StorageError(f"cannot write the job database: {exc}") from exc
        try:
            yield
            self._db.execute("COMMIT")
        except BaseException as exc:
            try:
                self._db.execute("ROLLBACK")
            except sqlite3.Error:
                pass  # SQLite already rolled back (e.g. SQLITE_FULL)
            if isinstance(exc, sqlite3.Error) and not isinstance(exc, sqlite3.IntegrityError):
                raise StorageError(f"cannot write the job database: {exc}") from exc
            raise

    def close(self) -> None:
        """Close the database (further calls fail)."""
        with self._lock:
            self._db.close()

    def insert(
        self,
        job_id: str,
        request: dict[str, Any] | None,
        *,
        priority: int = 0,
        dry_run: bool = False,
        state: JobState = JobState.QUEUED,
        error: dict[str, Any] | None = None,
    ) -> JobRecord:
        """Store a new job (``queued``, or ``failed`` with ``error`` for a rejected submission).

        Raises:
            DuplicateJobError: ``job_id`` is taken.
            StorageError: the database cannot be written.
        """
        now = time.time()
        with self._lock:
            try:
                with self._write():
                    self._db.execute(
                        "INSERT INTO jobs (id, priority, dry_run, state, request, submitted_at, updated_at, error)"
                        " VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                        (job_id, priority, int(dry_run), state.value, _dumps(request), now, now, _dumps(error)),
                    )
                    self._db.execute(
                        "INSERT INTO events (job_id, state, at, detail) VALUES (?, ?, ?, ?)",
                        (job_id, state.value, now, _dumps(error)),
                    )
            except sqlite3.IntegrityError:
                raise DuplicateJobError(f"a job with id {job_id!r} already exists") from None
            return self._get(job_id)  # type: ignore[return-value]

    def transition(
        self,
        job_id: str,
        state: JobState,
        *,
        error: dict[str, Any] | None = None,
        plan: dict[str, Any] | None = None,
        execution: dict[str, Any] | None = None,
    ) -> JobRecord:
        """Move a job to ``state`` (recording the event), optionally storing error/plan/execution.

        ``plan``: the whole plan report (its summary goes with the job, all of it to the plans table).

        Raises:
            UnknownJobError: no such job.
            TransitionError: the current state does not allow ``state``.
            StorageError: the database cannot be written.
        """
        now = time.time()
        with self._lock, self._write():
            current = self._get(job_id)
            if current is None:
                raise UnknownJobError(f"no job {job_id!r}")
            if state not in ALLOWED.get(current.state, frozenset()):
                raise TransitionError(f"job {job_id!r} is {current.state.value}, cannot become {state.value}")
            sets = ["state = ?", "updated_at = ?"]
            args: list[Any] = [state.value, now]
            summary = None if plan is None else plan_summary(plan)
            for column, value in (("error", error), ("plan", summary), ("execution", execution)):
                if value is not None:
                    sets.append(f"{column} = ?")
                    args.append(_dumps(value))
            self._db.execute(f"UPDATE jobs SET {', '.join(sets)} WHERE id = ?", (*args, job_id))
            if plan is not None:
                self._db.execute(
                    "INSERT OR REPLACE INTO plans (job_id, report) VALUES (?, ?)", (job_id, jsontext.dumps(plan))
                )
            self._db.execute(
                "INSERT INTO events (job_id, state, at, detail) VALUES (?, ?, ?, ?)",
                (job_id, state.value, now, _dumps(error)),
            )
            record = self._get(job_id)
        return record  # type: ignore[return-value]

    def get(self, job_id: str) -> JobRecord | None:
        """The job, or None."""
        with self._lock:
            return self._get(job_id)

    def plan_text(self, job_id: str) -> str | None:
        """The job's whole plan report as standard JSON text (not decoded), or None if not planned.

        Jobs stored before the plans table existed keep their whole report with the job."""
        with self._lock:
            row = self._db.execute(
                "SELECT COALESCE(plans.report, jobs.plan) FROM jobs LEFT JOIN plans ON plans.job_id = jobs.id"
                " WHERE jobs.id = ?",
                (job_id,),
            ).fetchone()
        return None if row is None else row[0]

    def _get(self, job_id: str) -> JobRecord | None:
        row = self._db.execute(f"SELECT {_COLUMNS} FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else _record(row)

    def next_queued(self) -> JobRecord | None:
        """The queued job to plan next: highest priority, then first submitted."""
        with self._lock:
            row = self._db.execute(
                f"SELECT {_COLUMNS} FROM jobs WHERE state = ? ORDER BY priority DESC, seq LIMIT 1",
                (JobState.QUEUED.value,),
            ).fetchone()
        return None if row is None else _record(row)

    def count(self, *states: JobState) -> int:
        """Number of jobs in any of ``states``."""
        marks = ", ".join("?" * len(states))
        with self._lock:
            (n,) = self._db.execute(
                f"SELECT COUNT(*) FROM jobs WHERE state IN ({marks})", [s.value for s in states]
            ).fetchone()
        return int(n)

    def list(self, limit: int, states: tuple[JobState, ...] = ()) -> list[JobRecord]:
        """The newest ``limit`` jobs (optionally only those in ``states``), newest first: their
        summaries (``request``, ``plan`` and ``execution`` are None)."""
        where = f"WHERE state IN ({', '.join('?' * len(states))})" if states else ""
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_SUMMARY_COLUMNS} FROM jobs {where} ORDER BY seq DESC LIMIT ?",
                (*[s.value for s in states], limit),
            ).fetchall()
        return [_record(r) for r in rows]

    def events(self, job_id: str) -> list[dict[str, Any]]:
        """Every state change of a job, oldest first: ``{"state", "at", "error"?}``."""
        with self._lock:
            rows = self._db.execute(
                "SELECT state, at, detail FROM events WHERE job_id = ? ORDER BY n", (job_id,)
            ).fetchall()
        out = []
        for state, at, detail in rows:
            event: dict[str, Any] = {"state": state, "at": at}
            if detail is not None:
                event["error"] = _loads(detail)
            out.append(event)
        return out

    def recover(self) -> list[JobRecord]:
        """Apply the restart rules (module docstring); returns the jobs changed, in queue order."""
        with self._lock:
            rows = self._db.execute(
                "SELECT id, state FROM jobs WHERE state IN (?, ?, ?) ORDER BY seq",
                (JobState.RUNNING.value, JobState.PLANNING.value, JobState.READY.value),
            ).fetchall()
        changed = []
        for job_id, state in rows:
            if state == JobState.RUNNING.value:
                error = {"error": ErrorCode.DAEMON_RESTARTED.value, "message": "the daemon stopped while the job was running"}
                changed.append(self.transition(job_id, JobState.INTERRUPTED, error=error))
            else:
                changed.append(self.transition(job_id, JobState.QUEUED))
        return changed
