"""The cell daemon: wiring of store, planner process, executor, scheduler and Zenoh API.

Signals: SIGTERM/SIGINT stop accepting jobs, re-queue what is being planned, bring a running
job to a controlled stop (``interrupted``) or let it finish (``shutdown.on_sigterm``), persist
and exit 0. SIGHUP reloads ``cell.toml``: planning defaults, job limits, shutdown behaviour,
driver retry/reposition settings and publication rates apply at once; the cell id, Zenoh
endpoints, robot and driver connection are read only at start (a restart applies them).
systemd: READY=1 once the API is up, WATCHDOG=1 from the main loop, STOPPING=1 on shutdown.
A dead executor thread (see :mod:`cell.executor`) is never silent: the main loop sees it, the
daemon shuts down as on SIGTERM and exits with :data:`EXIT_EXECUTOR_DIED`, so systemd's
``Restart=on-failure`` starts a fresh one (the job that was running comes back ``interrupted``).

One cell id, one daemon (cell/holder.py): before it opens its state folder or touches the arm,
the daemon checks on the network that no other daemon serves its cell id; if one does, it exits
with status 1 naming it (systemd's ``Restart=on-failure`` retries until the other is gone). A
daemon that, while serving, meets one that holds the cell first stops serving at once, brings a
running job to a controlled stop and exits 1 too.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from cell import notify
from cell.board import JobBoard
from cell.calibration import RemoteCalibration
from cell.executor import Executor
from cell.instance import Instance
from cell.intake import Intake, Refusal, reply_for
from cell.jobs import ErrorCode, JobState
from cell.keys import CellKeys
from cell.planner_worker import PlannerWorker
from cell.retention import RetentionWorker
from cell.robot import load_cell_robot
from cell.scheduler import Scheduler
from cell.settings import DEFAULT_CONFIG, CellSettings, SettingsError, load_settings
from cell.speed import speed_override
from cell.store import JobRecord, JobStore, plan_summary
from cell.zenoh_api import CellApi, Handlers, daemon_config, encode
from drivers.jaka import JakaConfig
from drivers.sim import SimulatedArm
from drivers.stream_process import ProcessDriver
from planning.errors import RobotModelError
from planning.kinematics import Kinematics

log = logging.getLogger(__name__)

EXIT_EXECUTOR_DIED = 70
"""Exit status after the executor thread died (EX_SOFTWARE): systemd restarts the daemon."""

_RESTART_ONLY = ("cell", "sim")
_DRIVER_AT_START = {"kind", "host", "command_port", "status_port", "status_timeout_s", "stream_silence_s"}
# zenoh settings a SIGHUP needs no restart for: the publication rates apply at once, the claim is made only at start
_ZENOH_NOT_PENDING = {"heartbeat_period_s", "joints_period_s", "claim_settle_s", "connect_wait_s"}


class Daemon:
    """One run of the daemon.

    :param config_path: the ``cell.toml`` to load (and reload on SIGHUP).
    :param verbose: debug logging (also in the planner process).
    """

    def __init__(self, config_path: str | Path | None, verbose: bool = False) -> None:
        self.config_path = config_path
        self.verbose = verbose
        self.settings: CellSettings = load_settings(config_path)
        try:
            self.robot, self.limits = load_cell_robot(self.settings.cell.robot)
        except RobotModelError as exc:
            raise SettingsError(f"{config_path or 'cell.toml'}: [cell] robot: {exc}") from exc
        self.keys = CellKeys(self.settings.key_prefix)
        self.api: CellApi | None = None
        self._stop = threading.Event()
        self._reload = threading.Event()
        self._state = "starting"
        self._started = time.monotonic()
        self._seq = 0
        self._displaced_by: Instance | None = None
        self._arm: SimulatedArm | None = None

    # -- publisher for the board (publications start once the API is up) ---------------------

    def publish(self, key: str, doc: dict[str, Any]) -> None:
        """Publish on the API if it is up."""
        if self.api is not None:
            self.api.publish(key, doc)

    # -- run ------------------------------------------------------------------------------------

    def run(self) -> int:
        """Serve until SIGTERM/SIGINT (exit code 0); 1 if another daemon holds the cell;
        :data:`EXIT_EXECUTOR_DIED` if the executor thread died."""
        previous = self._install_signals()
        try:
            s = self.settings
            api = CellApi(daemon_config(s.zenoh.config, s.zenoh.listen, s.zenoh.connect), self.keys)
            try:
                refusal = api.claim(s.zenoh.claim_settle_s, s.zenoh.connect_wait_s, self._stop)
                if refusal is not None or self._stop.is_set():
                    if refusal is not None:
                        log.error("%s: not serving it (exit status 1; systemd retries while it runs)", refusal)
                    api.close()
                    return 0 if refusal is None else 1
            except BaseException:
                api.close()
                raise
            return self._serve(api)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)

    def _serve(self, api: CellApi) -> int:
        """Open the state folder and the arm, serve on ``api`` until told to stop; exit code."""
        self.api = api
        try:
            self._start(self.settings)
            self._main_loop()
        finally:
            self._shutdown()
        if self.executor.death is not None:
            return EXIT_EXECUTOR_DIED
        return 0 if self._displaced_by is None else 1

    def _start(self, s: CellSettings) -> None:
        """Open the state folder, start the arm (if simulated), planner, executor, scheduler and
        serve the API."""
        assert self.api is not None
        store = JobStore(s.cell.state_dir)
        self.store = store
        recovered = store.recover()
        for record in recovered:
            log.info("restart: job %s is now %s", record.id, record.state.value)
        robot, limits = self.robot, self.limits
        if s.driver.kind == "sim":
            if not self.verbose:
                logging.getLogger("drivers.sim").setLevel(logging.WARNING)  # it logs every request
            self._arm = arm = SimulatedArm(
                limits, command_port=s.sim.command_port, status_port=s.sim.status_port,
                status_period_s=s.sim.status_period_s, power_on_delay_s=s.sim.power_on_delay_s,
                initial_joints_rad=robot.home_q, record=False,
            ).start()
            host, command_port, status_port = "127.0.0.1", arm.command_port, arm.status_port
        else:
            host, command_port, status_port = s.driver.host, s.driver.command_port, s.driver.status_port
        jaka = JakaConfig(
            host=host, command_port=command_port, status_port=status_port, status_timeout_s=s.driver.status_timeout_s
        )
        board = JobBoard(store, self, self.keys)
        self.intake = Intake(
            board, s.jobs.max_payload_bytes, s.jobs.max_queued, s.planning.max_contours, s.planning.max_points
        )
        planner = PlannerWorker(robot, self.verbose)
        planner.start()
        self.scheduler: Scheduler
        # the arm's driver and its send loop live in a stream process of their own
        self.stream_driver = ProcessDriver(
            limits, jaka, s.driver.stream_silence_s, log_level=logging.DEBUG if self.verbose else logging.INFO
        )
        executor = Executor(self.stream_driver, Kinematics(robot), lambda: self.settings.driver, board,
                            lambda: self.scheduler.wake())
        self.executor = executor
        self.scheduler = Scheduler(board, planner, executor, lambda: self.settings)
        handlers = Handlers(
            self._submit, self._enqueue, self.scheduler.cancel, self._info, self._list, self._plan, self._request,
            speed=lambda job_id, payload, params: speed_override(self.store, executor.set_speed, job_id, payload, params),
            calibrate=RemoteCalibration(Path(self.config_path or DEFAULT_CONFIG).resolve(), lambda: self.settings).handle,
        )
        self.api.serve(handlers, self._on_displaced)
        for record in recovered:
            board.announce(record)
        executor.start()
        self.scheduler.start()
        self.retention = RetentionWorker(self.store, lambda: self.settings.retention).start()
        self._state = "running"
        notify.notify("READY=1")
        assert self.api.instance is not None
        log.info("daemon ready: cell %s, robot %s, driver %s, state in %s; %s",
                 s.cell.id, s.cell.robot, s.driver.kind, s.cell.state_dir, self.api.instance.describe())

    def _on_displaced(self, winner: Instance) -> None:
        """Another daemon holds the cell (Zenoh thread): stop serving (the main loop withdraws)."""
        self._displaced_by = winner
        self._stop.set()

    def _install_signals(self) -> dict[int, Any]:
        def on_stop(signum: int, _frame: FrameType | None) -> None:
            log.info("signal %s: shutting down", signal.Signals(signum).name)
            self._stop.set()

        def on_hup(_signum: int, _frame: FrameType | None) -> None:
            self._reload.set()

        handlers = {signal.SIGTERM: on_stop, signal.SIGINT: on_stop, signal.SIGHUP: on_hup}
        return {sig: signal.signal(sig, fn) for sig, fn in handlers.items()}

    def _main_loop(self) -> None:
        """Heartbeat, joints and watchdog on absolute deadlines until told to stop."""
        watchdog = notify.watchdog_period_s()
        now = time.monotonic()
        next_beat = next_joints = now
        next_dog = now if watchdog else float("inf")
        while not self._stop.is_set():
            if not self.executor.alive:
                log.critical("the executor thread died (%s): stopping, exit status %d for a restart",
                             self.executor.death, EXIT_EXECUTOR_DIED)
                return
            now = time.monotonic()
            if now >= next_beat:
                self._heartbeat()
                next_beat += self.settings.zenoh.heartbeat_period_s
                next_beat = max(next_beat, now)
            if now >= next_joints:
                self._publish_joints()
                next_joints = max(next_joints + self.settings.zenoh.joints_period_s, now)
            if now >= next_dog:
                notify.notify("WATCHDOG=1")
                next_dog = max(next_dog + (watchdog or 1.0), now)
            if self._reload.is_set():
                self._reload.clear()
                self._reload_settings()
            self._stop.wait(max(0.0, min(next_beat, next_joints, next_dog) - time.monotonic()))

    def _shutdown(self) -> None:
        self._state = "stopping"
        notify.notify("STOPPING=1")
        intake = getattr(self, "intake", None)
        if intake is not None:
            intake.accepting = False
        if self._displaced_by is not None and self.api is not None:
            self.api.withdraw()  # the cell is the other daemon's: not one more reply or publication
            log.error("cell %s is held by %s: stopped serving it; stopping (exit status 1)",
                      self.settings.cell.id, self._displaced_by.describe())
        self._heartbeat()
        s = self.settings.shutdown
        if hasattr(self, "scheduler"):
            finish = s.on_sigterm == "finish" and self._displaced_by is None
            self.scheduler.shutdown(finish=finish, finish_timeout_s=s.finish_timeout_s)
        if hasattr(self, "stream_driver"):
            self.stream_driver.close()
        self._state = "stopped"
        self._heartbeat()
        if self.api is not None:
            self.api.close()
            self.api = None
        if self._arm is not None:
            self._arm.close()
        if hasattr(self, "retention"):
            self.retention.stop()
        if hasattr(self, "store"):
            self.store.close()
        log.info("daemon stopped")

    def _reload_settings(self) -> None:
        try:
            new = load_settings(self.config_path)
        except SettingsError as exc:
            log.error("SIGHUP: keeping the current configuration: %s", exc)
            return
        old = self.settings
        pending = [name for name in _RESTART_ONLY if getattr(old, name) != getattr(new, name)]
        if old.zenoh.model_dump(exclude=_ZENOH_NOT_PENDING) != new.zenoh.model_dump(exclude=_ZENOH_NOT_PENDING):
            pending.append("zenoh endpoints/prefix")
        if old.driver.model_dump(include=_DRIVER_AT_START) != new.driver.model_dump(include=_DRIVER_AT_START):
            pending.append("driver connection")
        self.settings = new
        self.intake.max_payload_bytes = new.jobs.max_payload_bytes
        self.intake.max_queued = new.jobs.max_queued
        self.intake.max_contours = new.planning.max_contours
        self.intake.max_points = new.planning.max_points
        if hasattr(self, "retention"):
            self.retention.wake()
        log.info("SIGHUP: configuration reloaded%s",
                 f"; a restart is needed for: {', '.join(pending)}" if pending else "")

    # -- publications ---------------------------------------------------------------------------

    def _heartbeat(self) -> None:
        if self.api is None or not self.api.serving:
            return
        self._seq += 1
        self.api.heartbeat({
            "cell": self.settings.cell.id,
            "seq": self._seq,
            "at": time.time(),
            "period_s": self.settings.zenoh.heartbeat_period_s,
            "daemon": self._state,
            "pid": os.getpid(),
            "uptime_s": time.monotonic() - self._started,
            "robot": self.executor.robot_status(),
            "queue_depth": self.store.count(JobState.QUEUED),
            "current_job": self.executor.current,
            "planning_job": self.scheduler.planning,
        })

    def _publish_joints(self) -> None:
        assert self.api is not None
        status = self.executor.robot_status()
        self.api.joints({"at": time.time(), "joints_rad": status["joints_rad"], "state": status["state"]})

    # -- request handlers (Zenoh threads) ------------------------------------------------------------

    def _take(self, payload: bytes, via: str) -> JobRecord | Refusal:
        """Hand a submission to the intake; log a refusal (the refusals the daemon itself sees:
        Zenoh's access control drops unauthorised requests before they reach it)."""
        outcome = self.intake.submit(payload)
        if isinstance(outcome, Refusal):
            log.warning("submission %s on %s refused: %s: %s", outcome.job_id or "without an id", via,
                        outcome.code.value, outcome.message)
        else:
            self.scheduler.wake()
        return outcome

    def _submit(self, payload: bytes) -> dict[str, Any]:
        outcome = self._take(payload, "jobs/submit")
        return outcome.to_reply() if isinstance(outcome, Refusal) else reply_for(outcome)

    def _enqueue(self, payload: bytes) -> None:
        outcome = self._take(payload, "jobs/enqueue")
        if isinstance(outcome, Refusal):
            self.publish(self.keys.rejected, {**outcome.to_reply(), "at": time.time()})

    def _info(self, job_id: str) -> dict[str, Any]:
        """The reply of ``jobs/<id>/info``: the record with the request's brief (no picture
        payload: that is on ``jobs/<id>/request``), read without decoding the payload."""
        found = self.store.get_brief_with_events(job_id)
        if found is None:
            return _unknown_job(job_id)
        record, events = found
        return {
            **record.summary(),
            "request": record.request,
            "events": events,
            "plan": None if record.plan is None else plan_summary(record.plan),
            "execution": record.execution,
            "pruned": record.pruned,
        }

    def _plan(self, job_id: str) -> str:
        """The reply of ``jobs/<id>/plan``: the stored report's text inserted as it is (never
        decoded and encoded again: a picture's report is hundreds of kB)."""
        return _stored_reply(job_id, "plan", self.store.plan_text(job_id), self.store.exists)

    def _request(self, job_id: str) -> str:
        """The reply of ``jobs/<id>/request``: the whole request (picture payload included) as
        stored, inserted as it is (a picture's is megabytes)."""
        return _stored_reply(job_id, "request", self.store.request_text(job_id), self.store.exists)

    def _list(self, params: dict[str, str]) -> dict[str, Any]:
        cap = self.settings.jobs.list_limit
        try:
            limit = min(max(int(params.get("limit", cap)), 1), cap)
            states = tuple(JobState(v) for v in params["state"].split(",")) if params.get("state") else ()
        except ValueError as exc:
            return {"error": "invalid_parameters", "details": str(exc)}
        return {
            "jobs": [r.summary() for r in self.store.list(limit, states)],
            "counts": {state.value: self.store.count(state) for state in JobState},
        }


def _stored_reply(job_id: str, name: str, text: str | None, exists: Callable[[str], bool]) -> str:
    """``{"id": job_id, name: <text>}`` with the stored JSON ``text`` inserted as it is (never
    decoded and encoded again); ``null`` if there is none; ``unknown_job`` if the job does not exist."""
    if text is None and not exists(job_id):
        return encode(_unknown_job(job_id))
    head = encode({"id": job_id})[:-1]
    return f'{head},"{name}":{text or "null"}}}'


def _unknown_job(job_id: str) -> dict[str, Any]:
    return {"error": ErrorCode.UNKNOWN_JOB.value, "details": f"no job {job_id!r}", "id": job_id}
