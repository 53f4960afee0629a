"""Planning in a separate process, so it never takes CPU time from the streaming process.

One long-lived worker process (``spawn`` start method, so it shares nothing with the daemon's
threads) imports the planner once and plans one job at a time. Aborting a plan (a cancel, a
timeout, shutdown) kills the process; a fresh one is started for the next job. A worker
that dies mid-plan (e.g. a crash in a native library) fails that job with ``planner_crashed``;
an exception that is not a planning error (a bug) fails it with ``internal_error``, its stage and
contour in the error's ``details`` and its traceback in the log.
"""

from __future__ import annotations

import logging
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Any

import numpy as np

from cell.jobs import ErrorCode
from planning.internal import InternalError, where

if TYPE_CHECKING:  # the daemon's import of this module stays light; the worker imports the planner
    from planning.kinematics import RobotModel
    from planning.trajectory.params import TrajectoryParams
    from planning.workplane import WorkPlane

log = logging.getLogger(__name__)

_JOIN_S = 2.0


@dataclass(frozen=True)
class PlannedJob:
    """A finished plan as the daemon keeps it.

    Attributes:
        job_id: the job planned.
        report: the plan.json document (:meth:`PlanResult.to_dict`, with its ``validation``
            report and ``trajectory`` summary).
        passed: the validation verdict; only a passed plan is ever streamed.
        setpoints: (N, 6) joint setpoints, rad.
        period_s: setpoint period, s.
        labels: (N,) segment label per setpoint ("approach", "draw:<contour>", "transit", "return").
        planning_time_s: wall time the worker spent, s.
        work_plane: the plane the job was planned on (base frame).
        trajectory_params: the trajectory settings it was planned with (the move to its start
            is planned and validated with them).
    """

    job_id: str
    report: dict[str, Any]
    passed: bool
    setpoints: np.ndarray
    period_s: float
    labels: np.ndarray
    planning_time_s: float
    work_plane: WorkPlane
    trajectory_params: TrajectoryParams


@dataclass(frozen=True)
class PlanFailure:
    """A job the planner rejected: ``code`` is the planning error's code (or a cell code)."""

    job_id: str
    code: str
    message: str
    details: dict[str, Any] | None = None

    def to_error(self) -> dict[str, Any]:
        """The job's error document."""
        out: dict[str, Any] = {"error": self.code, "message": self.message}
        if self.details is not None:
            out["details"] = self.details
        return out


PlanOutcome = PlannedJob | PlanFailure


def _internal_failure(job_id: str, exc: InternalError) -> PlanFailure:
    """Log a bug's traceback (the worker's stderr: the daemon's log) and fail the job with
    ``internal_error``, the stage and contour in its details."""
    log.error("job %s: internal_error: %s\n%s", job_id, exc, exc.traceback_text)
    return PlanFailure(job_id, ErrorCode.INTERNAL_ERROR.value, str(exc), exc.details())


def _plan_one(job_id: str, spec_json: dict[str, Any], defaults_json: dict[str, Any], robot: RobotModel) -> PlanOutcome:
    """Plan one job (in the worker process); planning errors and bugs become :class:`PlanFailure`."""
    from cell.jobs import JobSpec
    from cell.plan_request import plan_request
    from cell.settings import PlanningSection
    from planning.errors import PlanningError
    from planning.pipeline import plan

    t0 = time.perf_counter()
    try:
        with where("request"):
            request = plan_request(JobSpec.model_validate(spec_json), PlanningSection.model_validate(defaults_json), robot)
        result = plan(request)
        with where("report"):
            plan_doc = result.to_dict()
    except PlanningError as exc:
        report = getattr(exc, "report", None)
        details = report.to_dict() if report is not None and hasattr(report, "to_dict") else None
        return PlanFailure(job_id, exc.code, str(exc), details)
    except InternalError as exc:
        return _internal_failure(job_id, exc)
    traj = result.trajectory
    return PlannedJob(
        job_id=job_id,
        report=plan_doc,
        passed=bool(result.validation.passed),
        setpoints=np.ascontiguousarray(traj.q, dtype=np.float64),
        period_s=float(traj.period_s),
        labels=np.asarray(traj.segment, dtype=str),
        planning_time_s=time.perf_counter() - t0,
        work_plane=result.work_plane,
        trajectory_params=result.request.trajectory,
    )


def _exit_if_orphaned(parent_pid: int) -> Callable[[int, FrameType | None], None]:
    """SIGTERM handler of the worker: ignored while the daemon lives (it ends the worker itself, in
    order: systemd's stop signals every process of the service at once), exit if it is gone."""

    def on_sigterm(_signum: int, _frame: FrameType | None) -> None:
        if os.getppid() != parent_pid:
            os._exit(0)

    return on_sigterm


def _worker_main(conn: multiprocessing.connection.Connection, verbose: bool) -> None:
    """Entry point of the worker process: plan each request received until told to stop."""
    signal.signal(signal.SIGTERM, _exit_if_orphaned(os.getppid()))
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        stream=sys.stderr,
        format="%(levelname)s planner[%(process)d] %(name)s: %(message)s",
    )
    import planning.pipeline  # noqa: F401  (warm the imports before the first job)

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        job_id, spec_json, defaults_json, robot = message
        try:
            outcome = _plan_one(job_id, spec_json, defaults_json, robot)
        except Exception as exc:  # a bug outside the tagged stages must fail the job, not the worker
            outcome = _internal_failure(job_id, InternalError.from_exception(exc))
        conn.send(outcome)


class PlannerWorker:
    """The daemon's handle on the planner process (used from one thread at a time).

    :param robot: the cell's robot model (the daemon's one loaded object): every job is planned for it.
    :param verbose: debug logging in the worker.
    """

    def __init__(self, robot: RobotModel, verbose: bool = False) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._robot = robot
        self._verbose = verbose
        self._process: multiprocessing.process.BaseProcess | None = None
        self._conn: multiprocessing.connection.Connection | None = None
        self.current: str | None = None
        self.started_at = 0.0

    def _ensure_process(self) -> multiprocessing.connection.Connection:
        if self._process is None or not self._process.is_alive():
            parent, child = self._ctx.Pipe()
            process = self._ctx.Process(
                target=_worker_main, args=(child, self._verbose), name="tracecell-planner", daemon=True
            )
            process.start()
            child.close()
            self._process, self._conn = process, parent
            log.info("planner process %d started", process.pid)
        assert self._conn is not None
        return self._conn

    def start(self) -> None:
        """Start the worker process now (it imports the planner while the daemon starts)."""
        self._ensure_process()

    @property
    def busy(self) -> bool:
        """A job is being planned."""
        return self.current is not None

    def submit(self, job_id: str, spec_json: dict[str, Any], defaults_json: dict[str, Any]) -> None:
        """Start planning a job for the cell's robot (the worker must be idle)."""
        if self.current is not None:
            raise RuntimeError(f"planner busy with {self.current}")
        self._ensure_process().send((job_id, spec_json, defaults_json, self._robot))
        self.current = job_id
        self.started_at = time.monotonic()

    def poll(self, timeout_s: float) -> PlanOutcome | None:
        """The current job's outcome if it finished within ``timeout_s`` (s), else None."""
        if self.current is None or self._conn is None:
            return None
        job_id = self.current
        try:
            if not self._conn.poll(timeout_s):
                if self._process is not None and self._process.is_alive():
                    return None
                outcome: PlanOutcome = PlanFailure(
                    job_id, ErrorCode.PLANNER_CRASHED.value,
                    f"the planner process exited (code {self._process.exitcode if self._process else None})",
                )
            else:
                outcome = self._conn.recv()
        except (EOFError, OSError) as exc:
            outcome = PlanFailure(job_id, ErrorCode.PLANNER_CRASHED.value, f"the planner process died: {exc}")
        if isinstance(outcome, PlanFailure) and outcome.code == ErrorCode.PLANNER_CRASHED.value:
            self._kill()
        self.current = None
        return outcome

    def abort(self) -> str | None:
        """Drop the current plan (terminates the process; the next job starts a new one)."""
        job_id, self.current = self.current, None
        if job_id is not None:
            log.info("aborting the plan of job %s", job_id)
            self._kill()
            self._ensure_process()
        return job_id

    def _kill(self) -> None:
        process, conn = self._process, self._conn
        self._process = self._conn = None
        if conn is not None:
            conn.close()
        if process is not None:
            process.kill()  # SIGKILL: the worker ignores SIGTERM while the daemon lives
            process.join()

    def close(self) -> None:
        """Stop the worker process (aborting any plan)."""
        self.current = None
        if self._conn is not None and self._process is not None and self._process.is_alive():
            try:
                self._conn.send(None)
                self._process.join(_JOIN_S)
            except OSError:
                pass  # the worker is gone already
        self._kill()
