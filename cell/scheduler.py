"""Moves jobs along: queued -> planning (worker process) -> ready -> executor; cancels; shutdown.

At most one job is being planned and one plan waits for the executor, so the next job is
planned while the current one streams. Jobs are taken highest priority first, then in
submission order. A cancel while planning terminates the planner process (the plan is dropped).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from cell.board import JobBoard
from cell.executor import Executor
from cell.jobs import ErrorCode, JobState
from cell.planner_worker import PlanFailure, PlannedJob, PlannerWorker, PlanOutcome
from cell.settings import CellSettings
from cell.store import StoreError

log = logging.getLogger(__name__)

_BUSY_TICK_S = 0.01
_IDLE_TICK_S = 1.0


class Scheduler:
    """The daemon's job loop, on its own thread.

    :param board: job states.
    :param planner: the planner process handle (used only under this object's lock).
    :param executor: the arm's executor.
    :param settings: returns the current settings (re-read each time: SIGHUP).
    """

    def __init__(
        self, board: JobBoard, planner: PlannerWorker, executor: Executor, settings: Callable[[], CellSettings]
    ) -> None:
        self.board = board
        self.planner = planner
        self.executor = executor
        self._settings = settings
        self._lock = threading.RLock()
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._stopping = False
        self._ready: PlannedJob | None = None
        self._thread = threading.Thread(target=self._run, name="tracecell-scheduler")

    def start(self) -> None:
        """Start the loop thread."""
        self._thread.start()

    def wake(self) -> None:
        """Look for work now (a job was submitted, the executor became idle)."""
        self._wake.set()

    @property
    def planning(self) -> str | None:
        """Id of the job being planned, or None."""
        return self.planner.current

    def _run(self) -> None:
        while not self._closing.is_set():
            with self._lock:
                self._step()
                busy = self.planner.busy
            self._wake.wait(_BUSY_TICK_S if busy else _IDLE_TICK_S)
            self._wake.clear()

    def _step(self) -> None:
        if self.planner.busy:
            outcome = self.planner.poll(0.0)
            if outcome is not None:
                self._planned(outcome)
            elif time.monotonic() - self.planner.started_at > self._settings().planning.timeout_s:
                job_id = self.planner.abort()
                if job_id is not None:
                    self._fail(job_id, {
                        "error": ErrorCode.PLANNING_TIMEOUT.value,
                        "message": f"planning took longer than {self._settings().planning.timeout_s:.0f} s",
                    })
        if self._ready is not None and self.executor.offer(self._ready):
            self._ready = None
        if not self._stopping and not self.planner.busy and self._ready is None:
            self._plan_next()

    def _plan_next(self) -> None:
        record = self.board.store.next_queued()
        if record is None or record.request is None:
            return
        try:
            self.board.transition(record.id, JobState.PLANNING)
        except StoreError as exc:
            log.info("job %s not planned: %s", record.id, exc)
            return
        settings = self._settings()
        self.planner.submit(record.id, record.request, settings.planning.model_dump(mode="json"))

    def _planned(self, outcome: PlanOutcome) -> None:
        record = self.board.store.get(outcome.job_id)
        if record is None:
            return
        if isinstance(outcome, PlanFailure):
            self._fail(outcome.job_id, outcome.to_error())
            return
        log.info("job %s planned in %.2f s: %d setpoints, validation %s", outcome.job_id,
                 outcome.planning_time_s, len(outcome.setpoints), "passed" if outcome.passed else "FAILED")
        self.board.metrics(outcome.job_id, outcome.report.get("metrics", {}))
        try:
            if record.dry_run:
                self.board.transition(outcome.job_id, JobState.DONE, plan=outcome.report)
            elif not outcome.passed:
                self.board.transition(outcome.job_id, JobState.FAILED, plan=outcome.report, error={
                    "error": "validation_failed",
                    "message": "the plan failed validation and is never streamed",
                    "details": outcome.report.get("validation"),
                })
            else:
                self.board.transition(outcome.job_id, JobState.READY, plan=outcome.report)
                self._ready = outcome
        except StoreError as exc:
            log.info("plan of job %s dropped: %s", outcome.job_id, exc)

    def _fail(self, job_id: str, error: dict[str, Any]) -> None:
        try:
            self.board.transition(job_id, JobState.FAILED, error=error)
        except StoreError as exc:
            log.info("job %s: %s", job_id, exc)

    def cancel(self, job_id: str) -> dict[str, Any]:
        """Cancel a job (any thread); returns the reply document."""
        with self._lock:
            record = self.board.store.get(job_id)
            if record is None:
                return {"error": ErrorCode.UNKNOWN_JOB.value, "details": f"no job {job_id!r}", "id": job_id}
            if record.state.final:
                return {
                    "error": ErrorCode.NOT_CANCELLABLE.value, "details": f"job is {record.state.value}",
                    "id": job_id, "state": record.state.value,
                }
            if self.planner.current == job_id:
                self.planner.abort()
            elif self._ready is not None and self._ready.job_id == job_id:
                self._ready = None
            elif self.executor.cancel(job_id):
                return {"id": job_id, "state": record.state.value, "cancel": "requested"}
            try:
                record = self.board.transition(job_id, JobState.CANCELLED)
            except StoreError as exc:
                return {"error": ErrorCode.NOT_CANCELLABLE.value, "details": str(exc), "id": job_id}
        self.wake()
        return {"id": job_id, "state": record.state.value}

    def shutdown(self, finish: bool, finish_timeout_s: float) -> None:
        """Stop taking jobs; re-queue the plan in progress and the waiting one; then stop the arm.

        ``finish``: let a running job finish (up to ``finish_timeout_s``, s) before stopping it.
        """
        with self._lock:
            self._stopping = True
            for job_id in (self.planner.abort(), self._ready.job_id if self._ready else None):
                if job_id is not None:
                    try:
                        self.board.transition(job_id, JobState.QUEUED)
                    except StoreError as exc:
                        log.info("job %s: %s", job_id, exc)
            self._ready = None
        if finish and not self.executor.idle:
            log.info("waiting up to %.0f s for job %s to finish", finish_timeout_s, self.executor.current)
            self.executor.join(finish_timeout_s)
        self._closing.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join()
        self.executor.close()
        self.planner.close()
