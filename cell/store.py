"""The durable job queue: one SQLite database (WAL) in the cell's state directory.

It holds each job's full request (and its brief without the picture payload,
:mod:`cell.request_brief`, which every read for ``jobs/<id>/info`` decodes instead), its current
state, every state change with its time (UNIX time, s), the plan report, the execution summary
and errors. Every change is committed before the call returns, so callers publish only what is
already on disk. A plan report is kept twice:
its summary (:func:`plan_summary`: no contour points, no per-segment trajectory summary, a few
kB) with the job, which every read of a job decodes, and the whole report as standard JSON text
in a table of its own, read only by :meth:`JobStore.plan_text` (hundreds of kB for a picture).

Restart rules (:meth:`JobStore.recover`): a job that was ``running`` becomes ``interrupted``
(the arm is never resumed mid-motion by itself); a job that was ``planning`` or ``ready`` goes
back to ``queued`` (plans are deterministic and are not persisted, so it is planned again);
queued jobs stay queued, in their order.

Schema: versioned and migrated at open (:mod:`cell.store_schema`); a database of a newer release
raises :class:`SchemaTooNewError`. Retention (:mod:`cell.retention`) drives the bounded
``prune_step`` / ``delete_step`` / ``reclaim_step`` below.

WAL checkpoints run in a thread of their own (:mod:`cell.wal_checkpoint`), never inside a write.

Storage faults: a database that cannot be opened or fails SQLite's ``quick_check`` (corrupt, not
a database, unreadable or read-only folder) raises :class:`StorageError` at open and the file is
left as it is (the daemon refuses to start; a person decides). A write that fails (disk full,
read-only) is rolled back and raises :class:`StorageError`; the store stays usable.
"""

from __future__ import annotations

import dataclasses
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
from cell.jobs import FINAL_STATES, ErrorCode, JobState
from cell.request_brief import request_brief
from cell.store_schema import AUTO_VACUUM_INCREMENTAL, SchemaError, SchemaTooNew, open_schema
from cell.wal_checkpoint import WalCheckpointer

DB_FILE = "jobs.sqlite3"
WAL_SIZE_LIMIT_BYTES = 16 * 1024 * 1024
"""The WAL file is truncated back to this after a checkpoint (large deletes grow it), bytes."""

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


class SchemaTooNewError(StorageError):
    """The database was written by a newer release (schema version above this one's); left untouched."""


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(value, separators=(",", ":"))


def _standard(value: Any) -> str | None:
    """Standard JSON text (NaN and infinities as null: a refused submission may hold them), so
    the stored text can be served as it is."""
    return None if value is None else jsontext.dumps(value)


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
    pruned: dict[str, Any] | None = None
    """What retention dropped and when: ``{"at": UNIX time s, "dropped": [column, ...]}``; None if whole."""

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


_COLUMNS = "seq, id, priority, dry_run, state, request, submitted_at, updated_at, error, plan, execution, pruned_at, pruned"
#: The same columns with the request, plan and execution left out (None): a job's summary only.
_SUMMARY_COLUMNS = "seq, id, priority, dry_run, state, NULL, submitted_at, updated_at, error, NULL, NULL, pruned_at, pruned"
#: The same columns with the request's brief as the request.
_BRIEF_COLUMNS = _COLUMNS.replace("request", "request_brief", 1)


def _record(row: tuple[Any, ...]) -> JobRecord:
    seq, job_id, priority, dry_run, state, request, submitted, updated, error, plan, execution, pruned_at, pruned = row
    return JobRecord(
        seq, job_id, priority, bool(dry_run), JobState(state), _loads(request), submitted, updated,
        _loads(error), _loads(plan), _loads(execution),
        None if pruned_at is None else {"at": pruned_at, "dropped": _loads(pruned)},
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
            if self._db.execute("PRAGMA page_count").fetchone()[0] == 0:  # a new file: before WAL writes page 1
                self._db.execute(f"PRAGMA auto_vacuum={AUTO_VACUUM_INCREMENTAL}")
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.execute(f"PRAGMA journal_size_limit={WAL_SIZE_LIMIT_BYTES}")
            # freed pages are not zeroed one by one (that writes a whole picture into the WAL);
            # retention gives them back to the file system in the same pass (incremental vacuum)
            self._db.execute("PRAGMA secure_delete=FAST")
            (check,) = self._db.execute("PRAGMA quick_check(1)").fetchone()
            if check != "ok":
                raise sqlite3.DatabaseError(f"quick_check: {check}")
            open_schema(self._db, self.path)
            self._db.execute("PRAGMA wal_autocheckpoint=0")  # the checkpointer's thread does it
        except SchemaError as exc:
            self._db.close()
            raise (SchemaTooNewError if isinstance(exc, SchemaTooNew) else StorageError)(str(exc)) from exc
        except sqlite3.Error as exc:
            self._db.close()
            raise StorageError(
                f"the job database {self.path} is unusable ({exc}); it was left as it is: "
                "move it aside to start with an empty queue"
            ) from exc
        self._checkpointer = WalCheckpointer(self.path).start()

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
        """Close the database (further calls fail); the last connection checkpoints the WAL."""
        self._checkpointer.stop()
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
                        "INSERT INTO jobs (id, priority, dry_run, state, request, request_brief, submitted_at,"
                        " updated_at, error) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                        (job_id, priority, int(dry_run), state.value, _standard(request),
                         _standard(None if request is None else request_brief(request)), now, now, _dumps(error)),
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
            return self._events(job_id)

    def get_brief_with_events(self, job_id: str) -> tuple[JobRecord, list[dict[str, Any]]] | None:
        """The job with its request's brief (:func:`~cell.request_brief.request_brief`) as
        ``request`` and its state changes (as :meth:`events`), read together so that retention
        cannot delete the events between the two reads; None if there is no such job. The whole
        request is not read (only for a job stored before briefs were, which is made from it)."""
        with self._lock:
            row = self._db.execute(
                f"SELECT {_BRIEF_COLUMNS}, CASE WHEN request_brief IS NULL THEN request END FROM jobs WHERE id = ?",
                (job_id,),
            ).fetchone()
            if row is None:
                return None
            events = self._events(job_id)
        record = _record(row[:-1])
        if record.request is None and row[-1] is not None:
            record = dataclasses.replace(record, request=request_brief(json.loads(row[-1])))
        return record, events

    def request_text(self, job_id: str) -> str | None:
        """The job's whole request as the stored JSON text (not decoded), or None: no such job, no
        request stored (a refused payload), or retention dropped it (see :meth:`exists`)."""
        with self._lock:
            row = self._db.execute("SELECT request FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else row[0]

    def exists(self, job_id: str) -> bool:
        """Whether the job is stored (nothing of it is decoded)."""
        with self._lock:
            return self._db.execute("SELECT 1 FROM jobs WHERE id = ?", (job_id,)).fetchone() is not None

    def _events(self, job_id: str) -> list[dict[str, Any]]:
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

    # -- retention (cell/retention.py drives these in small steps) ------------------------------

    def prune_step(self, finished_before: float, max_rows: int, max_bytes: int) -> RetentionStep:
        """Drop the request and the bulky part of the plan report (:data:`PLAN_KEPT` stays) of the
        oldest finished jobs last changed before ``finished_before`` (UNIX time, s): at most
        ``max_rows`` jobs, stopping once ``max_bytes`` of text were dropped (so at most that plus
        one job). State, events, error and execution summary stay; ``pruned`` records what went
        and when.
        """
        with self._lock:
            started = _clocks()
            with self._write():
                now, dropped_bytes, count = time.time(), 0, 0
                for job_id in self._finished_before(finished_before, max_rows, unpruned=True):
                    size, plan = self._db.execute(f"SELECT {_SIZE}, plan FROM jobs WHERE id = ?", (job_id,)).fetchone()
                    kept = None if plan is None else {k: v for k, v in json.loads(plan).items() if k in PLAN_KEPT}
                    dropped = ["request"] + ([] if plan is None else ["plan"])
                    self._db.execute(
                        "UPDATE jobs SET request = NULL, request_brief = NULL, plan = ?, pruned_at = ?, pruned = ?"
                        " WHERE id = ?",
                        (_dumps(kept), now, _dumps(dropped), job_id),
                    )
                    self._db.execute("DELETE FROM plans WHERE job_id = ?", (job_id,))
                    count, dropped_bytes = count + 1, dropped_bytes + size
                    if dropped_bytes >= max_bytes:
                        break
            return RetentionStep.since(count, started)

    def delete_step(self, finished_before: float, max_rows: int, max_bytes: int) -> RetentionStep:
        """Delete the oldest finished jobs (row and events) last changed before ``finished_before``
        (UNIX time, s): at most ``max_rows``, stopping once ``max_bytes`` of stored text went."""
        with self._lock:
            started = _clocks()
            with self._write():
                deleted_bytes, count = 0, 0
                for job_id in self._finished_before(finished_before, max_rows, unpruned=False):
                    (size,) = self._db.execute(f"SELECT {_SIZE} FROM jobs WHERE id = ?", (job_id,)).fetchone()
                    self._db.execute("DELETE FROM events WHERE job_id = ?", (job_id,))
                    self._db.execute("DELETE FROM plans WHERE job_id = ?", (job_id,))
                    self._db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
                    count, deleted_bytes = count + 1, deleted_bytes + size
                    if deleted_bytes >= max_bytes:
                        break
            return RetentionStep.since(count, started)

    def _finished_before(self, before: float, limit: int, unpruned: bool) -> list[str]:
        """Ids of the oldest ``limit`` finished jobs last changed before ``before`` (index only)."""
        rows = self._db.execute(
            f"SELECT id FROM jobs {'INDEXED BY jobs_unpruned' if unpruned else 'INDEXED BY jobs_age'}"
            f" WHERE {'pruned_at IS NULL AND ' if unpruned else ''}updated_at < ? AND state IN ({_FINAL_MARKS})"
            " ORDER BY updated_at LIMIT ?",
            (before, *_FINAL_VALUES, limit),
        ).fetchall()
        return [job_id for (job_id,) in rows]

    def reclaim_step(self, max_pages: int) -> RetentionStep:
        """Give back at most ``max_pages`` free pages to the file system (incremental vacuum; the
        file shrinks at the next WAL checkpoint). Counts the pages given back; 0 when none are free
        or the database is not in incremental auto-vacuum mode.

        Raises:
            StorageError: the database cannot be written.
        """
        with self._lock:
            started = _clocks()
            before = self._free_pages()
            try:
                # executescript steps the pragma to completion (execute() frees a single page)
                self._db.executescript(f"BEGIN IMMEDIATE; PRAGMA incremental_vacuum({int(max_pages)}); COMMIT;")
            except sqlite3.Error as exc:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise StorageError(f"cannot write the job database: {exc}") from exc
            return RetentionStep.since(before - self._free_pages(), started)

    def space(self) -> dict[str, int]:
        """The database's pages: ``page_size`` (bytes), ``pages`` (file), ``free_pages``, ``auto_vacuum``."""
        with self._lock:
            return {
                "page_size": self._db.execute("PRAGMA page_size").fetchone()[0],
                "pages": self._db.execute("PRAGMA page_count").fetchone()[0],
                "free_pages": self._free_pages(),
                "auto_vacuum": self._db.execute("PRAGMA auto_vacuum").fetchone()[0],
            }

    def _free_pages(self) -> int:
        return int(self._db.execute("PRAGMA freelist_count").fetchone()[0])


@dataclass(frozen=True)
class RetentionStep:
    """One retention step: how many jobs (or pages) it handled, how long it held the store (wall
    time, s) and the CPU time of the holding thread meanwhile, s (held_s - cpu_s: waiting for
    the disk or for a CPU)."""

    count: int
    held_s: float
    cpu_s: float

    @classmethod
    def since(cls, count: int, started: tuple[float, float]) -> RetentionStep:
        """The step that began at ``started`` (:func:`_clocks`) and ends now."""
        return cls(count, time.monotonic() - started[0], time.thread_time() - started[1])


def _clocks() -> tuple[float, float]:
    """Wall (monotonic) and this thread's CPU clock, s."""
    return time.monotonic(), time.thread_time()


PLAN_KEPT = frozenset({"metrics", "period_s", "draw_speed_mm_s", "clearance_mm", "draw_height_mm"})
"""Plan report keys a pruned job keeps (its figures); contours, tour, trajectory and validation go."""

_FINAL_VALUES = tuple(sorted(s.value for s in FINAL_STATES))
_FINAL_MARKS = ", ".join("?" * len(_FINAL_VALUES))
_SIZE = (
    "COALESCE(length(request), 0) + COALESCE(length(plan), 0)"
    " + COALESCE((SELECT length(report) FROM plans WHERE plans.job_id = jobs.id), 0)"
)
