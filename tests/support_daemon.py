"""Helpers for tests (and benches) that run the real daemon: ``python -m cell.cli daemon`` as a
process with its own cell.toml, state folder and Zenoh port (peer mode on loopback, no
multicast), a simulated arm over real TCP (in the calling process, so its recorded setpoints can
be checked, or inside the daemon), and clients that are always closed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import pytest

from cell.board import JobBoard
from cell.client import CellClient, CellClientError
from cell.robot import load_cell_robot
from cell.executor import Executor
from cell.jobs import JobSpec, JobState
from cell.keys import CellKeys
from cell.plan_request import plan_request
from cell.planner_worker import PlannedJob
from cell.settings import DriverSection, PlanningSection
from cell.store import JobRecord, JobStore
from drivers.jaka import JakaConfig
from drivers.sim import SimFaults, SimulatedArm
from drivers.stream_process import ProcessDriver
from planning.kinematics import Kinematics
from planning.kinematics.model import load_robot
from planning.pipeline import PlanResult, plan
from planning.trajectory import TrajectoryParams
from support_wait import until, within

ROOT = Path(__file__).resolve().parents[1]
ROBOT = "paper-arm"
KEYS = CellKeys("tracecell/cell1")
# a 16 mm square, drawn at 40 mm/s: a stream of a few seconds
SQUARE = [[-8.0, -8.0], [8.0, -8.0], [8.0, 8.0], [-8.0, 8.0]]
SLOW_MM_S = 5.0  # the same square at this speed: a stream of ~15 s


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def job(contours: list[list[float]] = SQUARE, **fields: Any) -> dict[str, Any]:
    """A contours job drawing ``contours`` (one closed polyline, mm) at 40 mm/s, plus ``fields``."""
    return {"picture": {"contours": [contours]}, "drawing_speed_mm_s": 40.0, **fields}


def make_arm(command_port: int = 0, status_port: int = 0, faults: SimFaults | None = None) -> SimulatedArm:
    """A started simulated arm at the robot's home position, recording what it accepts."""
    return SimulatedArm(
        load_cell_robot(ROBOT)[1], command_port=command_port, status_port=status_port,
        initial_joints_rad=load_robot(ROBOT).home_q, faults=faults, record=True,
    ).start()


def power_cycle(arm: SimulatedArm, faults: SimFaults | None = None) -> SimulatedArm:
    """Close ``arm`` and start a fresh one on the same ports (what an operator's power cycle of a
    faulted controller looks like to the daemon: the connection drops, a healthy arm comes back)."""
    arm.close()
    return make_arm(arm.command_port, arm.status_port, faults)


class ArmPorts(Protocol):
    """Where an arm listens: a SimulatedArm, or the ports of a ``tracecell fake-robot``."""

    command_port: int
    status_port: int


class Daemon:
    """``python -m cell.cli daemon`` with its own cell.toml, state folder and Zenoh port.

    :param tmp: folder for cell.toml, the log and (unless ``state_dir``) the state folder.
    :param arm: an arm to connect to as ``driver.kind = "jaka"``; None: the daemon's own.
    :param extra: more cell.toml text (whole sections).
    :param state_dir: the state folder (default ``tmp/state``).
    :param driver_extra: more ``[driver]`` lines.
    :param site_dir: a folder put before the repository on the daemon's ``PYTHONPATH`` (e.g. one
        with a ``sitecustomize.py``, see :mod:`support_faults`); the planner process inherits it.
    :param cell_id: ``cell.id``.
    :param connect: ``zenoh.connect`` endpoints (other daemons, a router).
    :param zenoh_extra: more ``[zenoh]`` lines.
    :param claim_settle_s: ``zenoh.claim_settle_s`` (short: loopback delivers in ms); None leaves
        the daemon's default (and a checkout older than the setting can read the file).
    :param endpoint: the listen endpoint (default: a free port on 127.0.0.1).
    :param robot: the robot model.
    :param root: the source tree to run the daemon from (benches run an older checkout too).
    :param heartbeat_period_s: the daemon's heartbeat period, s.
    """

    def __init__(
        self,
        tmp: Path,
        arm: ArmPorts | None = None,
        extra: str = "",
        state_dir: Path | None = None,
        driver_extra: str = "",
        site_dir: Path | None = None,
        cell_id: str = "cell1",
        connect: tuple[str, ...] = (),
        zenoh_extra: str = "",
        claim_settle_s: float | None = 0.3,
        endpoint: str | None = None,
        robot: str = ROBOT,
        root: Path = ROOT,
        heartbeat_period_s: float = 0.2,
    ) -> None:
        self.tmp = tmp
        self.root = root
        self.state_dir = state_dir or tmp / "state"
        self.endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
        self.keys = CellKeys(f"tracecell/{cell_id}")
        driver = (
            f'[driver]\nkind = "jaka"\ncommand_port = {arm.command_port}\nstatus_port = {arm.status_port}\n'
            f"reconnect_period_s = 0.3\nstatus_timeout_s = 1.0\n{driver_extra}"
            if arm is not None
            else f"[driver]\nreconnect_period_s = 0.3\nstatus_timeout_s = 1.0\n{driver_extra}[sim]\npower_on_delay_s = 0.0\n"
        )
        self.config = tmp / "cell.toml"
        claim = "" if claim_settle_s is None else f"claim_settle_s = {claim_settle_s}\n"
        self.config.write_text(
            f'[cell]\nid = "{cell_id}"\nstate_dir = "{self.state_dir}"\nrobot = "{robot}"\n'
            f'[zenoh]\nconfig = "{root / "config" / "zenoh.json5"}"\nlisten = ["{self.endpoint}"]\n'
            f"connect = {json.dumps(list(connect))}\n"
            f"heartbeat_period_s = {heartbeat_period_s}\n{claim}{zenoh_extra}" + driver + extra
        )
        self.process: subprocess.Popen[bytes] | None = None
        self.log = tmp / "daemon.log"
        self.pythonpath = os.pathsep.join(str(p) for p in (site_dir, root) if p is not None)

    def spawn(self) -> subprocess.Popen[bytes]:
        """Start the process without waiting for its API."""
        env = {**os.environ, "PYTHONPATH": self.pythonpath}
        with self.log.open("ab") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "cell.cli", "daemon", "--config", str(self.config)],
                cwd=self.root, env=env, stdout=log, stderr=subprocess.STDOUT,
            )
        return self.process

    def start(self, timeout_s: float = 30.0) -> Daemon:
        """Start the process and wait until its API answers; a daemon that does not come up is
        killed before the failure is raised (nothing is left running)."""
        self.spawn()
        try:
            self.wait_serving(timeout_s)
            return self
        except BaseException:
            self.kill()
            raise

    def wait_serving(self, timeout_s: float = 30.0) -> None:
        """Wait until the spawned process answers ``jobs/list`` on its endpoint; fails at once if
        the process exits meanwhile."""
        process = self.process
        assert process is not None

        def answers(c: CellClient) -> bool:
            try:
                c.list(1)  # waits up to the client's timeout for the reply
                return True
            except CellClientError:
                assert process.poll() is None, self.log.read_text()
                return False

        with self.client(timeout_s=1.0) as c:
            until(lambda: answers(c), timeout_s, "the daemon coming up", poll_s=0.0)

    def client(self, timeout_s: float = 10.0) -> CellClient:
        """A client session on this daemon (close it: use ``with``)."""
        return CellClient(self.keys, [self.endpoint], timeout_s)

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 30.0) -> int:
        """Signal the process and wait for its exit code; one still running after ``timeout_s``
        is killed (kill -9) and the stop fails."""
        assert self.process is not None
        if self.process.poll() is None:
            self.process.send_signal(sig)
        try:
            return self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"the daemon did not exit within {timeout_s} s of signal {sig}: killed") from None

    def kill(self) -> None:
        """kill -9 (if it still runs), and reap it."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(10)

    def alive(self) -> bool:
        """The process runs."""
        return self.process is not None and self.process.poll() is None


@pytest.fixture()
def arm() -> Iterator[SimulatedArm]:
    """A simulated arm in the test process (recording)."""
    sim = make_arm()
    yield sim
    sim.close()


DaemonFactory = Callable[..., Daemon]


def daemon_factory(tmp_path: Path) -> tuple[DaemonFactory, list[Daemon]]:
    """``make(arm=None, extra="", sub="", state_dir=None, site_dir=None)`` starting daemons
    (:class:`Daemon`'s arguments), and the list of them."""
    started: list[Daemon] = []

    def make(arm: SimulatedArm | None = None, extra: str = "", sub: str = "", state_dir: Path | None = None,
             site_dir: Path | None = None) -> Daemon:
        folder = tmp_path / sub if sub else tmp_path
        folder.mkdir(exist_ok=True)
        d = Daemon(folder, arm, extra, state_dir, site_dir=site_dir)
        started.append(d)  # before it starts: a start that fails is stopped too
        return d.start()

    return make, started


def terminate(process: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGTERM ``process`` if it still runs, kill it after ``timeout_s``; its exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        return process.wait(timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait(10)


def stop_all(started: list[Daemon]) -> None:
    """SIGTERM every daemon still running (kill -9 after 30 s); each must exit 0. Every one is
    stopped before the first failure is raised."""
    failures: list[str] = []
    for d in started:
        if not d.alive():
            continue
        try:
            code = d.stop()
        except AssertionError as exc:
            failures.append(f"{d.tmp}: {exc}")
            continue
        if code != 0:
            failures.append(f"{d.tmp}: exit {code}\n{d.log.read_text()[-4000:]}")
    assert not failures, "\n".join(failures)


@pytest.fixture()
def daemons(tmp_path: Path) -> Iterator[DaemonFactory]:
    """Start daemons with :func:`daemon_factory`; all are stopped (exit 0) at teardown."""
    make, started = daemon_factory(tmp_path)
    try:
        yield make
    finally:
        stop_all(started)


def planned(doc: dict[str, Any], defaults: PlanningSection | None = None) -> PlanResult:
    """The plan the daemon makes for ``doc`` (planning is deterministic) under the cell's
    ``[planning]`` settings ``defaults`` (None: the shipped defaults)."""
    return plan(plan_request(JobSpec.model_validate(doc), defaults or PlanningSection(), ROBOT))


def wait_state(client: CellClient, job_id: str, states: set[str], timeout_s: float = 30.0) -> dict[str, Any]:
    """Poll the job's info until its state is one of ``states``; its info."""

    def probe() -> dict[str, Any] | None:
        info = client.info(job_id)
        return info if info.get("state") in states else None

    return until(probe, timeout_s, lambda: f"job {job_id} reaching {states}: {client.info(job_id).get('state')}",
                 poll_s=0.02)


def at_rest(arm: SimulatedArm, within_s: float = 2.0) -> bool:
    """The arm stops moving (two reads 0.2 s apart agree) within ``within_s``: the simulated
    controller may still be executing the last few buffered setpoints of a stop profile. A quiet
    period, not an event: the simulated arm has no sign that no more setpoints will come (its
    ``inpos`` can be true between two setpoints of a stream), so this is called only once the
    sender is known to be done (the job final, the daemon or its stream process gone)."""

    def still() -> bool:
        before = arm.joints_rad.copy()
        time.sleep(0.2)  # the quiet period the check is made over, not a wait for an event
        return np.allclose(before, arm.joints_rad, atol=1e-9)

    return bool(within(still, within_s, poll_s=0.0))


class ArmCell:
    """A daemon driving a simulated arm of this process (replaced on a power cycle), one client,
    and every job id submitted; module-scoped fixtures of the fault matrices hold one.

    :param tmp: the daemon's folder.
    :param job_doc: the job document submitted under a given id.
    :param follow_s: how long :meth:`run` follows a job, s.
    """

    def __init__(self, tmp: Path, job_doc: Callable[[str], dict[str, Any]], follow_s: float = 40.0) -> None:
        self.arm = make_arm()
        try:
            self.daemon = Daemon(tmp, self.arm, driver_extra="reposition_speed_fraction = 1.0\n").start()
        except BaseException:
            self.arm.close()
            raise
        self.client: CellClient = self.daemon.client()
        self.submitted: list[str] = []
        self._job_doc = job_doc
        self._follow_s = follow_s

    def submit(self, job_id: str) -> None:
        """Submit the job as ``job_id``; it must be queued."""
        reply = self.client.submit(self._job_doc(job_id))
        assert reply == {"id": job_id, "state": "queued"}, reply
        self.submitted.append(job_id)

    def run(self, job_id: str) -> dict[str, Any]:
        """Submit and follow to the end; the final status document."""
        self.submit(job_id)
        return self.client.follow(job_id, timeout_s=self._follow_s)

    def power_cycle(self, faults: SimFaults | None = None) -> None:
        """Replace the arm by a fresh one on the same ports (optionally born with ``faults``)."""
        self.arm = power_cycle(self.arm, faults)

    def close(self) -> None:
        """Close the client, stop the daemon (exit 0), close the arm."""
        self.client.close()
        try:
            assert self.daemon.stop() == 0, self.daemon.log.read_text()
        finally:
            self.arm.close()


def _proc_stat(pid: int) -> tuple[str, int] | None:
    """(state letter, parent pid) of a process from /proc, or None if it does not exist."""
    try:
        fields = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return fields[0], int(fields[1])


def stream_process_pid(daemon: Daemon, other_than: int | None = None, timeout_s: float = 20.0) -> int:
    """The pid of the daemon's stream process (its child running ``drivers.stream_host``), other
    than ``other_than`` (a replaced one); waits up to ``timeout_s`` for it to appear."""
    assert daemon.process is not None
    parent = daemon.process.pid

    def find() -> int | None:
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == other_than:
                continue
            stat = _proc_stat(int(entry.name))
            try:
                cmdline = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if stat is not None and stat[1] == parent and b"drivers.stream_host" in cmdline:
                return int(entry.name)
        return None

    return until(find, timeout_s, "a stream process appearing")


def process_gone(pid: int, within_s: float) -> bool:
    """The process exits (gone, or a zombie nobody reaped) within ``within_s``."""

    def gone() -> bool:
        stat = _proc_stat(pid)
        return stat is None or stat[0] in "ZX"

    return bool(within(gone, within_s, poll_s=0.02))


def process_stopped(pid: int, within_s: float) -> bool:
    """The process is stopped by a signal (state ``T``) within ``within_s`` (False at once if it
    is gone)."""

    def stopped_or_gone() -> str | None:
        stat = _proc_stat(pid)
        if stat is None:
            return "gone"
        return "stopped" if stat[0] in "Tt" else None

    return within(stopped_or_gone, within_s, poll_s=0.01) == "stopped"


def wait_accepted(arm: SimulatedArm, n: int, within_s: float = 30.0) -> int:
    """Wait until ``arm`` has accepted at least ``n`` setpoints (a positive event: e.g. a stream
    well into its plan, ``n`` >= 1); the count then."""

    def count() -> int | None:
        accepted = arm.accepted_setpoints
        return accepted if accepted >= n else None

    return until(count, within_s, lambda: f"the arm accepting {n} setpoints (it accepted {arm.accepted_setpoints})",
                 poll_s=0.01)


def submit_until_drawing(client: CellClient, arm: SimulatedArm, doc: dict[str, Any], into: int = 50) -> Any:
    """Submit ``doc`` and wait until the arm has accepted ``into`` setpoints of its first
    contour (the pen on the paper, moving); the job's planned trajectory."""
    traj = planned(doc).trajectory
    draw_start = next(s.start for s in traj.segments if s.kind == "draw")
    client.submit(doc)
    wait_state(client, doc["id"], {"running"})
    wait_accepted(arm, draw_start + into)
    return traj


def settled_count(read: Callable[[], int], quiet_s: float = 0.1, within_s: float = 5.0) -> int:
    """A counter's value once it has not changed for ``quiet_s`` (what was in flight has
    arrived); raises if it keeps changing for ``within_s``. A quiet period, not an event (the
    simulated arm cannot tell what is still on the wire): used only once the sender has stopped
    sending (its job final, its process stopped or gone), to read where the count ended."""
    deadline = time.monotonic() + within_s
    value, since = read(), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.01)
        now_value = read()
        if now_value != value:
            value, since = now_value, time.monotonic()
        elif time.monotonic() - since >= quiet_s:
            return value
    raise AssertionError(f"the count kept changing for {within_s} s (last {value})")


class Published:
    """The board's publisher: keeps what would go on Zenoh."""

    def __init__(self) -> None:
        self.docs: list[tuple[str, dict[str, Any]]] = []

    def publish(self, key: str, doc: dict[str, Any]) -> None:
        self.docs.append((key, doc))


def run_job(ex: Executor, store: JobStore, job_id: str, setpoints: np.ndarray, period_s: float) -> dict[str, Any]:
    """Store a job as ready, hand its plan (``setpoints`` rad, every ``period_s`` s) over as the
    scheduler does, wait for the end (at most 30 s); the final record as a dict."""
    store.insert(job_id, job(id=job_id))
    store.transition(job_id, JobState.PLANNING)
    store.transition(job_id, JobState.READY)
    model = load_robot(ROBOT)
    plan = PlannedJob(job_id, {}, True, setpoints, period_s, np.full(len(setpoints), "draw:0"), 0.0,
                      model.default_work_plane, TrajectoryParams(period_s=period_s))
    assert ex.offer(plan)

    def final() -> JobRecord | None:
        record = store.get(job_id)
        return record if record is not None and record.state.final else None

    record = until(final, 30, lambda: f"job {job_id} final: {store.get(job_id)}")
    return dataclasses.asdict(record)


@contextlib.contextmanager
def running_executor(tmp_path: Path, arm: SimulatedArm, settings: DriverSection) -> Iterator[tuple[Executor, JobStore]]:
    """The daemon's executor on a real job store and, as in the daemon, the JAKA driver in a stream
    process of its own, connected to ``arm``; all closed after."""
    limits = load_cell_robot(ROBOT)[1]
    store = JobStore(tmp_path)
    board = JobBoard(store, Published(), KEYS)
    driver = ProcessDriver(limits, JakaConfig(command_port=arm.command_port, status_port=arm.status_port))
    ex = Executor(driver, Kinematics(load_robot(ROBOT)), lambda: settings, board, threading.Event().set)
    ex.start()
    try:
        yield ex, store
    finally:
        ex.close()
        driver.close()
        store.close()
