"""Calibration helpers shared by tests/test_calibration.py and bench/calibration.py: a known
work plane, tool and fixed point (base frame, mm), the joint poses that touch them, moving a
simulated arm with ``joint_move`` like a pendant, and ``tracecell calibrate`` driven through a
pipe (a line on its stdin per press of Enter)."""

from __future__ import annotations

import dataclasses
import json
import socket
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation
from support_daemon import ROOT, ArmPorts
from support_wait import until

from config import config_path
from drivers.framing import JsonStreamDecoder
from planning.kinematics import Kinematics, load_robot
from planning.workplane import WorkPlane

#: A tilted plane within the Zu 7's reach: 12 deg about base x then 25 deg about its normal.
PLANE = WorkPlane(
    np.array([430.0, 40.0, 35.0]),
    Rotation.from_euler("xz", [12.0, 25.0], degrees=True).as_matrix(),
)
PLANE_XY = np.array([[0.0, 0.0], [60.0, 0.0], [15.0, 55.0], [-40.0, 30.0], [20.0, -45.0]])
TOOL_OFFSET = np.array([4.0, -3.0, 95.0])  # flange frame, mm
TIP = np.array([440.0, 60.0, 80.0])  # base frame, mm
TILTS_DEG = [(0, 0), (25, 0), (-25, 0), (0, 25), (0, -25), (18, 18)]


def flange_poses(offset: np.ndarray, tip: np.ndarray, tilts_deg: list[tuple[float, float]]) -> np.ndarray:
    """Flange poses (N, 4, 4) putting the tip ``offset`` (flange frame) on ``tip`` (base frame),
    the tool pointing down and tilted about base x and y by ``tilts_deg``."""
    down = np.diag([1.0, -1.0, -1.0])
    poses = np.tile(np.eye(4), (len(tilts_deg), 1, 1))
    for pose, (ax, ay) in zip(poses, tilts_deg):
        pose[:3, :3] = Rotation.from_euler("xy", [ax, ay], degrees=True).as_matrix() @ down
        pose[:3, 3] = tip - pose[:3, :3] @ offset
    return poses


class Jog:
    """Moves a simulated arm like a pendant would: ``joint_move`` over its command port.

    :param command_port: the arm's command port on 127.0.0.1.
    :param reached: whether the arm holds still at the given joints (rad).
    """

    def __init__(self, command_port: int, reached: Callable[[np.ndarray], bool]) -> None:
        self.reached = reached
        self.sock = socket.create_connection(("127.0.0.1", command_port), timeout=5.0)
        self.decoder = JsonStreamDecoder()
        self.replies: list[dict] = []
        for cmd in ("power_on", "enable_robot"):
            self.call(cmd)

    def call(self, cmd: str, **args: object) -> dict:
        self.sock.sendall(json.dumps({"cmdName": cmd, **args}).encode())
        while not self.replies:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError("the simulated arm closed the connection")
            self.replies += self.decoder.feed(chunk)
        reply = self.replies.pop(0)
        assert reply["errorCode"] == "0", reply
        return reply

    def move(self, q_rad: np.ndarray) -> None:
        """Move to ``q_rad`` and wait until the arm is there."""
        self.call("joint_move", relFlag=0, jointPosition=np.degrees(q_rad).tolist(), speed=180.0, accel=720)
        until(lambda: self.reached(q_rad), 10.0, "the arm reaching the pose", poll_s=0.01)

    def close(self) -> None:
        """Close the command connection."""
        self.sock.close()


def cell_files(tmp: Path, arm: ArmPorts, tool_offset_mm: list[float] | None, robot_preset: bool = False) -> tuple[Path, Path]:
    """A cell.toml for the simulated arm and the robot file it names (a copy of the Zu 7 with
    ``tool_offset_mm``); ``robot_preset``: the cell names the preset instead."""
    robot = tmp / "zu7.toml"
    text = config_path("robots", "jaka-zu7.toml").read_text()
    if tool_offset_mm is not None:
        text = text.replace("offset_mm = [0.0, 0.0, 0.0]", f"offset_mm = {tool_offset_mm}")
    robot.write_text(text)
    cell = tmp / "cell.toml"
    cell.write_text(
        f'[cell]\nid = "calib"\nrobot = "{"jaka-zu7" if robot_preset else robot}"\n\n'
        f'[driver]\nkind = "jaka"\nhost = "127.0.0.1"\ncommand_port = {arm.command_port}\n'
        f"status_port = {arm.status_port}\n"
    )
    return cell, robot


def run_calibrate(target: str, cell: Path, jog: Jog, joints: np.ndarray, *extra: str) -> tuple[int, str]:
    """Run ``tracecell calibrate TARGET``; at each prompt move the arm to the next joints and
    press Enter (a line on its stdin). Returns the exit code and everything it printed."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "cell.cli", "calibrate", target, "--config", str(cell),
         "--points", str(len(joints)), *extra],
        cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert proc.stdin is not None and proc.stdout is not None
    printed: list[str] = []
    try:
        for q in joints:
            while "press Enter" not in (line := proc.stdout.readline()):
                assert line, f"calibrate ended early: {''.join(printed)}{proc.stderr.read() if proc.stderr else ''}"
                printed.append(line)
            printed.append(line)
            jog.move(q)
            proc.stdin.write("\n")
            proc.stdin.flush()
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, "".join(printed) + out + err


def plane_joints(model_tool_mm: list[float], heights_mm: np.ndarray | float = 0.0, xy: np.ndarray = PLANE_XY) -> np.ndarray:
    """IK of the Zu 7 (with that tool offset) with the tool on ``PLANE`` at ``xy``."""
    model = load_robot("jaka-zu7")
    tool = np.eye(4)
    tool[:3, 3] = model_tool_mm
    kin = Kinematics(dataclasses.replace(model, tool_offset_mm=tool))
    result = kin.ik_path(PLANE.tool_poses(xy, heights_mm), max_step_rad=None)
    assert result.all_ok
    return result.q
