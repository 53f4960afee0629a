"""The simulated arm seen by a raw TCP client: reply bytes, refusals, status stream, clients."""

from __future__ import annotations

import json
import logging
import math
import socket
from collections.abc import Iterator

import numpy as np
import pytest
from support_wait import until

from drivers.framing import JsonStreamDecoder
from drivers.limits import ArmLimits
from drivers.sim import NOT_IN_SERVO_MSG, SimFaults, SimulatedArm, SimVariant

LIMITS = ArmLimits(
    q_min=np.radians([-360, -85, -175, -85, -360, -360]),
    q_max=np.radians([360, 265, 175, 265, 360, 360]),
    v_max=np.full(6, 2.0),
    a_max=np.full(6, 12.0),
    j_max=np.full(6, 120.0),
)
START = np.radians([10.0, 90.0, -20.0, 90.0, 0.0, 5.0])


class Client:
    """A raw JSON-over-TCP client (the decoder under test elsewhere splits replies)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.decoder = JsonStreamDecoder()
        self.raw = b""
        self.objects: list[dict] = []

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def read(self, count: int = 1) -> list[dict]:
        while len(self.objects) < count:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("closed")
            self.raw += chunk
            self.objects += self.decoder.feed(chunk)
        out, self.objects = self.objects[:count], self.objects[count:]
        return out

    def call(self, cmd: str, **args: object) -> dict:
        self.send(json.dumps({"cmdName": cmd, **args}).encode())
        return self.read()[0]

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def arm() -> Iterator[SimulatedArm]:
    with SimulatedArm(LIMITS, initial_joints_rad=START, status_period_s=0.01) as sim:
        yield sim


@pytest.fixture
def client(arm: SimulatedArm) -> Iterator[Client]:
    c = Client(arm.command_port)
    yield c
    c.close()


def power_up(client: Client) -> None:
    for cmd, args in (("power_on", {}), ("enable_robot", {}), ("servo_move", {"relFlag": 1})):
        assert client.call(cmd, **args)["errorCode"] == "0"


def test_reply_bytes_match_real_controllers(client: Client) -> None:
    client.call("get_robot_state")
    assert client.raw == (
        b'{"errorCode": "0", "errorMsg": "", "cmdName": "get_robot_state", '
        b'"power": "powered_off", "enable": "robot_disabled"}'
    )


@pytest.mark.parametrize(("form", "on", "off"), [("int", 1, 0), ("bool", True, False)])
def test_state_format_variants(form: str, on: object, off: object) -> None:
    with SimulatedArm(LIMITS, variant=SimVariant(state_format=form)) as sim:  # type: ignore[arg-type]
        c = Client(sim.command_port)
        try:
            c.call("power_on")
            reply = c.call("get_robot_state")
        finally:
            c.close()
    assert reply["power"] == on and reply["enable"] == off


def test_refusals(client: Client) -> None:
    joints = np.degrees(START).tolist()
    assert client.call("servo_move", relFlag=1)["errorCode"] == "2"  # not powered
    assert client.call("joint_move", relFlag=0, jointPosition=joints, speed=10)["errorCode"] == "2"
    assert client.call("power_on")["errorCode"] == "0"
    assert "not enabled" in client.call("joint_move", relFlag=0, jointPosition=joints, speed=10)["errorMsg"]
    assert client.call("enable_robot")["errorCode"] == "0"
    reply = client.call("servo_j", relFlag=0, jointPosition=joints)
    assert reply == {"errorCode": "-1", "errorMsg": NOT_IN_SERVO_MSG, "cmdName": "servo_j"}
    assert client.call("frobnicate")["errorCode"] == "1"
    assert client.call("shutdown")["errorCode"] == "1"  # never simulated


def test_servo_j_records_integrates_and_refuses_overspeed(arm: SimulatedArm, client: Client) -> None:
    power_up(client)
    target = START + 0.01  # 1.25 rad/s over one 8 ms step: accepted
    assert client.call("servo_j", relFlag=0, jointPosition=np.degrees(target).tolist(), stepNum=1)["errorCode"] == "0"
    too_fast = target + 0.02  # 2.5 rad/s > 2.0
    reply = client.call("servo_j", relFlag=0, jointPosition=np.degrees(too_fast).tolist(), stepNum=1)
    assert reply["errorCode"] == "2" and "speed limit" in reply["errorMsg"]
    # the same step spread over stepNum 2 is within the limit
    assert client.call("servo_j", relFlag=0, jointPosition=np.degrees(too_fast).tolist(), stepNum=2)["errorCode"] == "0"
    recorded = arm.recorded_joints_rad()
    np.testing.assert_allclose(recorded, [target, too_fast], atol=1e-12)
    until(lambda: np.abs(arm.joints_rad - too_fast).max() <= 1e-12, 2.0, "the arm at the target", poll_s=0.005)
    reply = client.call("get_joint_pos")
    np.testing.assert_allclose(reply["joint_pos"], np.degrees(too_fast), atol=1e-9)


def test_joint_move_is_integrated(arm: SimulatedArm, client: Client) -> None:
    client.call("power_on")
    client.call("enable_robot")
    goal = np.degrees(START) + [5.0, -5.0, 5.0, 0.0, 0.0, 0.0]
    assert client.call("joint_move", relFlag=0, jointPosition=goal.tolist(), speed=90.0, accel=720)["errorCode"] == "0"
    until(lambda: arm.status_packet()["inpos"], 3.0, "the move done (inpos)", poll_s=0.01)
    np.testing.assert_allclose(arm.status_packet()["joint_actual_position"], goal, atol=1e-9)


def test_status_lag_reports_an_old_actual_position_until_at_rest() -> None:
    lag = 50  # cycles: 0.4 s
    with SimulatedArm(LIMITS, initial_joints_rad=START, faults=SimFaults(status_lag_cycles=lag)) as sim:
        c = Client(sim.command_port)
        try:
            power_up(c)
            target = START + 0.01
            reply = c.call("servo_j", relFlag=0, jointPosition=np.degrees(target).tolist(), stepNum=1)
            assert reply["errorCode"] == "0"
            until(lambda: np.abs(sim.joints_rad - target).max() <= 1e-12, 2.0, "the arm at the target", poll_s=0.001)
            packet = sim.status_packet()  # the arm is there; its report still is not
            np.testing.assert_allclose(packet["joint_actual_position"], np.degrees(START), atol=1e-9)
            np.testing.assert_allclose(c.call("get_joint_pos")["joint_pos"], np.degrees(START), atol=1e-9)
            np.testing.assert_allclose(packet["joint_position"], np.degrees(target), atol=1e-9)
            until(lambda: np.allclose(sim.status_packet()["joint_actual_position"], np.degrees(target), rtol=0, atol=1e-9),
                  2 * lag * 0.008, "the lagged report reaching the target")
        finally:
            c.close()


def test_newline_terminated_and_pipelined_requests(client: Client) -> None:
    client.send(b'{"cmdName": "get_version"}\n{"cmdName": "is_in_servomove"}\n{"cmdName": "get_joint_pos"}')
    replies = client.read(3)
    assert [r["cmdName"] for r in replies] == ["get_version", "is_in_servomove", "get_joint_pos"]
    assert replies[1]["in_servomove"] is False
    np.testing.assert_allclose(replies[2]["joint_pos"], np.degrees(START), atol=1e-9)


def test_omitted_cmd_name_in_error_replies() -> None:
    with SimulatedArm(LIMITS, variant=SimVariant(omit_cmd_name_in_errors=True)) as sim:
        c = Client(sim.command_port)
        try:
            reply = c.call("servo_move", relFlag=1)
        finally:
            c.close()
    assert list(reply) == ["errorCode", "errorMsg"] and reply["errorCode"] == "2"


def test_status_stream_packets(arm: SimulatedArm) -> None:
    c = Client(arm.status_port)
    try:
        packets = c.read(3)
    finally:
        c.close()
    first = packets[0]
    assert list(first)[:4] == ["len", "errcode", "errmsg", "joint_actual_position"]
    for key in ("actual_position", "task_state", "powered_on", "enabled", "inpos", "emergency_stop",
                "protective_stop", "on_soft_limit", "interp_state", "rapidrate"):
        assert key in first
    raw_first = json.dumps(first, separators=(", ", ": ")).encode()
    assert first["len"] == len(raw_first)
    np.testing.assert_allclose(first["joint_actual_position"], np.degrees(START), atol=1e-9)
    assert first["errcode"] == "0x0" and first["task_state"] == 1


def test_newer_command_client_replaces_older(arm: SimulatedArm) -> None:
    old = Client(arm.command_port)
    try:
        assert old.call("get_version")["errorCode"] == "0"
        new = Client(arm.command_port)
        try:
            assert new.call("get_version")["errorCode"] == "0"
            old.sock.settimeout(2.0)
            assert old.sock.recv(100) == b""  # closed by the simulator
        finally:
            new.close()
    finally:
        old.close()


def test_only_a_connected_older_client_is_reported_replaced(
    arm: SimulatedArm, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="drivers.sim.server")
    old = Client(arm.command_port)
    assert old.call("get_version")["errorCode"] == "0"
    old.close()  # a reconnect after a clean disconnect (the driver's reset) replaces nobody
    until(lambda: "disconnected" in caplog.text, 2.0, "the simulator seeing the disconnect", poll_s=0.01)
    again = Client(arm.command_port)
    try:
        assert again.call("get_version")["errorCode"] == "0"
        assert "replaces the older one" not in caplog.text
        racing = Client(arm.command_port)  # a second live connection does replace it
        try:
            assert racing.call("get_version")["errorCode"] == "0"
        finally:
            racing.close()
    finally:
        again.close()
    assert "replaces the older one" in caplog.text


def test_close_releases_the_ports() -> None:
    sim = SimulatedArm(LIMITS).start()
    port = sim.command_port
    c = Client(port)
    sim.close()
    c.sock.settimeout(2.0)
    assert c.sock.recv(10) == b""
    c.close()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()


def test_degrees_on_the_wire(arm: SimulatedArm, client: Client) -> None:
    power_up(client)
    client.call("servo_j", relFlag=0, jointPosition=(np.degrees(START) + 0.5).tolist())
    np.testing.assert_allclose(arm.recorded_joints_rad()[0], START + math.radians(0.5), atol=1e-12)


def test_tcp_pose_function_feeds_status_and_get_tcp_pos() -> None:
    def pose(q: np.ndarray) -> np.ndarray:
        return np.array([100.0, 200.0, 300.0, 180.0, 0.0, math.degrees(q[0])])

    with SimulatedArm(LIMITS, initial_joints_rad=START, tcp_pose=pose) as sim:
        c = Client(sim.command_port)
        try:
            reply = c.call("get_tcp_pos")
        finally:
            c.close()
        assert sim.status_packet()["actual_position"] == reply["tcp_pos"]
    np.testing.assert_allclose(reply["tcp_pos"], [100.0, 200.0, 300.0, 180.0, 0.0, 10.0])
