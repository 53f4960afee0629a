"""A calibration session against ``tracecell fake-robot``, for the record: tool, then work plane.

Starts ``tracecell fake-robot`` (a Zu 7) on free loopback ports, writes a cell.toml naming it and
a copy of the Zu 7's robot file (tool offset 0), and runs ``tracecell calibrate tool`` then
``tracecell calibrate plane`` exactly as an operator would (README "Setting up a cell"): at each
prompt the arm is moved with ``joint_move`` over its command port (a stand-in for the pendant) to
a pose that touches a known fixed point in five orientations (the tool) or five points of a
known tilted plane with the known tool (the plane), and Enter is pressed (a line on the
command's stdin). Prints both sessions as the commands printed them, the sections written to the
robot file, and a table of the errors against the known geometry (mm; the tests demand < 0.05).

Run from the repository root:
    python -m bench.calibration [--json out.json]
"""

from __future__ import annotations

import argparse
import logging
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the tests' helpers import each other by module name

from support_calibration import PLANE, PLANE_XY, TILTS_DEG, TIP, TOOL_OFFSET, Jog, cell_files, flange_poses, plane_joints, run_calibrate
from support_daemon import free_port, terminate

from bench.report import report
from drivers.framing import JsonStreamDecoder
from planning.kinematics import Kinematics, load_robot

log = logging.getLogger(__name__)
SQUARE_200 = np.array([[-100.0, -100.0], [100.0, -100.0], [100.0, 100.0], [-100.0, 100.0]])
"""Corners of a 200 mm square on the plane (plane frame, mm): where the written plane is compared."""


class StatusReader(threading.Thread):
    """Keeps the latest packet of the arm's status stream (JAKA port 10000 style)."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.latest: dict[str, Any] = {}
        self.lock = threading.Lock()

    def run(self) -> None:
        decoder = JsonStreamDecoder()
        while chunk := self.sock.recv(65536):
            for packet in decoder.feed(chunk):
                with self.lock:
                    self.latest = packet

    def at_rest_at(self, q_rad: np.ndarray) -> bool:
        """The last packet reports the arm in position at ``q_rad`` (within 1e-6 rad)."""
        with self.lock:
            packet = self.latest
        return bool(packet.get("inpos")) and np.allclose(np.radians(packet["joint_actual_position"]), q_rad, atol=1e-6)


def fake_robot(folder: Path) -> tuple[subprocess.Popen[bytes], SimpleNamespace]:
    """``tracecell fake-robot`` on two free ports; the process and its ports."""
    ports = SimpleNamespace(command_port=free_port(), status_port=free_port())
    log_file = (folder / "fake-robot.log").open("ab")
    process = subprocess.Popen(
        [sys.executable, "-m", "cell.cli", "fake-robot", "--port", str(ports.command_port), "--status-port",
         str(ports.status_port), "--power-on-delay", "0", "--status-period", "0.01"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=log_file, stderr=subprocess.STDOUT,
    )
    log_file.close()
    return process, ports


def connect_status(port: int, process: subprocess.Popen[bytes]) -> StatusReader:
    """The status stream, once the fake robot listens (it takes a second to start)."""
    for _ in range(300):
        try:
            reader = StatusReader(port)
            reader.start()
            return reader
        except OSError:
            assert process.poll() is None, "tracecell fake-robot exited"
            threading.Event().wait(0.05)
    raise RuntimeError("tracecell fake-robot did not listen within 15 s")


def sections(robot_file: Path) -> str:
    """The ``[tool]`` and ``[work_plane]`` sections of a robot TOML, as written."""
    keep, lines = False, []
    for line in robot_file.read_text().splitlines():
        if line.startswith("["):
            keep = line.strip() in ("[tool]", "[work_plane]")
        if keep:
            lines.append(line)
    return "\n".join(lines)


def run(folder: Path) -> dict[str, Any]:
    """Both sessions against a fake robot; the figures."""
    process, ports = fake_robot(folder)
    try:
        status = connect_status(ports.status_port, process)
        jog = Jog(ports.command_port, status.at_rest_at)
        try:
            cell, robot = cell_files(folder, ports, [0.0, 0.0, 0.0])
            flange = Kinematics(load_robot(robot))  # tool offset 0: the TCP is the flange
            tool_joints = np.array([flange.ik(pose).q[0] for pose in flange_poses(TOOL_OFFSET, TIP, TILTS_DEG[:5])])
            code_tool, printed_tool = run_calibrate("tool", cell, jog, tool_joints)
            print(f"$ tracecell calibrate tool --config {cell} --points 5\n{printed_tool}")
            written_tool = load_robot(robot).tool_offset_mm[:3, 3]
            code_plane, printed_plane = run_calibrate("plane", cell, jog, plane_joints(TOOL_OFFSET.tolist()))
            print(f"$ tracecell calibrate plane --config {cell} --points 5\n{printed_plane}")
            print(f"written to {robot.name}:\n{sections(robot)}\n")
        finally:
            jog.close()
    finally:
        terminate(process)
    plane = load_robot(robot).default_work_plane
    figures: dict[str, Any] = {
        "tool_exit_code": code_tool,
        "tool_true_mm": TOOL_OFFSET.tolist(),
        "tool_written_mm": np.round(written_tool, 4).tolist(),
        "tool_error_max_mm": float(np.abs(written_tool - TOOL_OFFSET).max()),
        "plane_exit_code": code_plane,
        "plane_points": len(PLANE_XY),
        "plane_origin_true_mm": PLANE.origin_mm.tolist(),
        "plane_origin_written_mm": np.round(plane.origin_mm, 4).tolist(),
        "plane_normal_written": np.round(plane.normal, 6).tolist(),
        "plane_error_200mm_square_max_mm": float(np.abs(plane.to_base(SQUARE_200) - PLANE.to_base(SQUARE_200)).max()),
        "target_error_mm": 0.05,
    }
    figures["met"] = code_tool == code_plane == 0 and max(figures["tool_error_max_mm"], figures["plane_error_200mm_square_max_mm"]) < 0.05
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", default=str(ROOT / "bench" / "results" / "calibration.json"))
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    with tempfile.TemporaryDirectory(prefix="tracecell-bench-calibration-") as tmp:
        figures = run(Path(tmp))
    report(figures, Path(args.json))


if __name__ == "__main__":
    main()
