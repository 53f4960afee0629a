"""Fault matrix against the simulated arm, through the real daemon process.

Every fault switch of :class:`drivers.sim.SimFaults`, at start-up (the first setpoint a job sends,
or the arm coming back faulty so that preparing it fails) and mid-stream, and a fault several
times in a row. For each row: the job's final state and reason, the arm at rest and sent nothing
after the fault, and the daemon serving the next job once the arm is back or cleared. One daemon
and one arm (power-cycled when a fault is sticky) serve the whole module; the last test checks
that every job submitted (its own included, so the check holds in any order) is accounted for
exactly once. The table is in docs/reliability.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from typing import Literal

import pytest

from drivers.sim import SimFaults, SimulatedArm
from support_daemon import ArmCell as Cell
from support_daemon import at_rest, job, wait_accepted, wait_state
from support_wait import until

TINY = [[-3.0, -3.0], [3.0, -3.0], [3.0, 3.0], [-3.0, 3.0]]  # ~300 setpoints (2.4 s) per job
MID = 60  # mid-stream: this many setpoints into the job's stream (~0.5 s)
FOLLOW_S = 40.0


@pytest.fixture(scope="module")
def cell(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cell]:
    c = Cell(tmp_path_factory.mktemp("faults-arm"), lambda job_id: job(TINY, id=job_id, drawing_speed_mm_s=60.0), FOLLOW_S)
    try:
        yield c
    finally:
        c.close()


@dataclasses.dataclass(frozen=True)
class SetpointFault:
    """A fault switch counted in accepted setpoints, its stop reason, and how the arm recovers."""

    switch: str
    reason: str
    recover: Literal["by_itself", "power_cycle"]


SETPOINT_FAULTS = [
    SetpointFault("drop_after_setpoints", "connection_lost", "by_itself"),
    SetpointFault("protective_stop_at_setpoint", "protective_stop", "power_cycle"),
    SetpointFault("emergency_stop_at_setpoint", "emergency_stop", "power_cycle"),
    SetpointFault("error_at_setpoint", "robot_error", "power_cycle"),
    SetpointFault("status_stall_at_setpoint", "status_silent", "power_cycle"),
]


def clear_switches(arm: SimulatedArm) -> None:
    """Turn every fault switch off, in place (the running simulator reads this very object)."""
    for field in dataclasses.fields(SimFaults):
        setattr(arm.faults, field.name, field.default)


def _fails_then_next_runs(cell: Cell, name: str, reason: str, recover: Literal["by_itself", "power_cycle"], n: int) -> None:
    final = cell.client.follow(name, timeout_s=FOLLOW_S)
    assert final["state"] == "failed", final
    assert final["error"]["error"] == reason, final["error"]
    assert at_rest(cell.arm)
    if reason != "status_silent":  # a silent arm keeps accepting until the silence is noticed
        assert cell.arm.accepted_setpoints == n, "setpoints were sent after the fault"
    if recover == "power_cycle":
        cell.power_cycle()
    else:
        clear_switches(cell.arm)
    assert cell.run(f"{name}-next")["state"] == "done"


@pytest.mark.parametrize("when", ["start-up", "mid-stream"])
@pytest.mark.parametrize("fault", SETPOINT_FAULTS, ids=[f.switch for f in SETPOINT_FAULTS])
def test_setpoint_fault(cell: Cell, fault: SetpointFault, when: str) -> None:
    n = cell.arm.accepted_setpoints + (1 if when == "start-up" else MID)
    setattr(cell.arm.faults, fault.switch, n)
    name = f"{fault.switch}-{when}"
    cell.submit(name)
    _fails_then_next_runs(cell, name, fault.reason, fault.recover, n)


def test_connection_dropped_three_times_in_a_row(cell: Cell) -> None:
    for i in range(3):
        n = cell.arm.accepted_setpoints + MID * (i + 1)
        cell.arm.faults.drop_after_setpoints = n
        final = cell.run(f"drop-row-{i}")
        assert final["state"] == "failed" and final["error"]["error"] == "connection_lost", final
        assert cell.arm.accepted_setpoints == n and at_rest(cell.arm)
    cell.arm.faults.drop_after_setpoints = None
    assert cell.run("drop-row-next")["state"] == "done"


def test_protective_stop_twice_in_a_row(cell: Cell) -> None:
    for i in range(2):
        cell.arm.faults.protective_stop_at_setpoint = cell.arm.accepted_setpoints + MID
        final = cell.run(f"protective-row-{i}")
        assert final["state"] == "failed" and final["error"]["error"] == "protective_stop", final
        assert at_rest(cell.arm)
        cell.power_cycle()
    assert cell.run("protective-row-next")["state"] == "done"


def test_reply_delay_mid_stream_fails_the_job(cell: Cell) -> None:
    cell.submit("reply-delay-mid")
    wait_state(cell.client, "reply-delay-mid", {"running"})
    wait_accepted(cell.arm, cell.arm.accepted_setpoints + 30)  # mid-stream
    cell.arm.faults.reply_delay_s = 1.0  # beyond the driver's 0.5 s servo_j reply timeout
    final = cell.client.follow("reply-delay-mid", timeout_s=FOLLOW_S)
    assert final["state"] == "failed", final
    assert final["error"]["error"] == "connection_lost", final["error"]
    cell.arm.faults.reply_delay_s = 0.0
    assert at_rest(cell.arm)
    assert cell.run("reply-delay-mid-next")["state"] == "done"


def test_small_reply_delay_is_tolerated(cell: Cell) -> None:
    cell.arm.faults.reply_delay_s = 0.05
    try:
        assert cell.run("reply-delay-small")["state"] == "done"
    finally:
        cell.arm.faults.reply_delay_s = 0.0


def _arm_attempts_refused(cell: Cell) -> int:
    """How often the executor found the arm not ready (refused, timed out, or its status stale)
    so far, from the daemon's log."""
    log = cell.daemon.log.read_text()
    return log.count("arm not ready") + log.count("resetting the arm connection: the robot's status is stale")


@pytest.mark.parametrize(
    ("switch", "faults", "clear"),
    [
        pytest.param("refuse_power_on", SimFaults(refuse_power_on=True), "switch", id="refuse_power_on"),
        # slower than the driver's 2 s command timeout
        pytest.param("reply_delay_s", SimFaults(reply_delay_s=2.5), "switch", id="reply_delay_s"),
        pytest.param("status_stall_at_s", SimFaults(status_stall_at_s=0.0), "power_cycle", id="status_stall_at_s"),
    ],
)
def test_arm_coming_back_faulty_holds_the_job_ready_until_cleared(
    cell: Cell, switch: str, faults: SimFaults, clear: str
) -> None:
    cell.power_cycle(faults)
    name = f"{switch}-start-up"
    cell.submit(name)
    wait_state(cell.client, name, {"ready"})
    attempts = _arm_attempts_refused(cell)
    until(lambda: _arm_attempts_refused(cell) >= attempts + 2, 20, "two more attempts to ready the arm refused")
    assert cell.client.info(name)["state"] == "ready"  # waits for the arm, does not fail
    assert cell.arm.accepted_setpoints == 0
    if clear == "switch":
        clear_switches(cell.arm)
    else:
        cell.power_cycle()
    final = cell.client.follow(name, timeout_s=FOLLOW_S)
    assert final["state"] == "done", final
    assert cell.daemon.alive()


def test_every_job_is_accounted_for_once(cell: Cell) -> None:
    """Whichever tests of the module ran before (or none: run alone), every job submitted to the
    daemon is listed exactly once, finished; this test's own job makes the check never empty."""
    assert cell.run("accounting")["state"] == "done"
    listed = cell.client.list(500)
    ids = [j["id"] for j in listed["jobs"]]
    assert sorted(ids) == sorted(cell.submitted), "lost or duplicated jobs"
    assert all(j["state"] in {"done", "failed"} for j in listed["jobs"])
    assert listed["counts"]["failed"] == sum(1 for j in listed["jobs"] if j["state"] == "failed")
    assert cell.daemon.alive()
