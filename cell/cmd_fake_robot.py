"""``tracecell fake-robot``: run the simulated JAKA arm standalone on real TCP ports.

Any JAKA TCP client (this project's driver or another) can connect to it. Requests are logged
(servo_j at debug level, with a count every 1000); Ctrl-C or SIGTERM closes it cleanly.
``--record FILE`` keeps every accepted setpoint and its arrival time (benches measure the send
timing where it matters: at the arm). Like a real controller, it holds the last target when
servo_j commands stop arriving. ``--model`` takes what ``cell.robot`` in cell.toml takes (a preset
name, a robot TOML path, a TOML pointing to a URDF); the arm starts at that robot's home pose and
checks the robot's limits (``cell/robot.py``: the same numbers the daemon plans and guards with).
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
from pathlib import Path
from types import FrameType

import numpy as np

from cell.cli import add_command

log = logging.getLogger(__name__)

DEFAULT_MODEL = "jaka-zu7"
"""The arm ``fake-robot`` simulates by default: the cell's default robot (config/cell.toml)."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fake-robot`` sub-command."""
    parser = add_command(subparsers, "fake-robot")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=10001, help="command port (0 = any free port)")
    parser.add_argument("--status-port", type=int, default=10000, help="status port (0 = any free port)")
    parser.add_argument(
        "--model", default=DEFAULT_MODEL,
        help="robot: a preset of config/robots, a robot TOML path, or a TOML pointing to a URDF "
        f"(default {DEFAULT_MODEL})",
    )
    parser.add_argument("--status-period", type=float, default=0.03, help="status stream period, s")
    parser.add_argument("--power-on-delay", type=float, default=1.0, help="time power-on takes, s")
    parser.add_argument(
        "--record", type=Path, default=None,
        help="on exit, write every accepted servo_j to this .npz file: arrival times (monotonic s) "
             "'times_s' and targets (rad) 'joints_rad' (memory grows with the setpoints)",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT/SIGTERM; returns the exit code."""
    from cell.robot import load_cell_robot  # imported here: ``fake-robot --help`` stays light
    from drivers.sim import SimulatedArm
    from planning.errors import RobotModelError

    try:
        robot, limits = load_cell_robot(args.model)
    except RobotModelError as exc:
        log.error("cannot load robot model %r: %s", args.model, exc)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        log.info("signal %d: closing", signum)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    arm = SimulatedArm(
        limits,
        host=args.host,
        command_port=args.port,
        status_port=args.status_port,
        status_period_s=args.status_period,
        power_on_delay_s=args.power_on_delay,
        initial_joints_rad=robot.home_q,
        record=args.record is not None,
    )
    try:
        arm.start()
        log.info("fake-robot %s ready: command port %d, status port %d", robot.name, arm.command_port, arm.status_port)
        while not stop.wait(1.0):
            pass
    except OSError as exc:
        log.error("cannot serve: %s", exc)
        return 1
    finally:
        arm.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if args.record is not None:
        recorded = arm.recorded_setpoints()
        np.savez(args.record, times_s=np.array([r.time_s for r in recorded]), joints_rad=arm.recorded_joints_rad())
    log.info("fake-robot closed after %d accepted setpoints", arm.accepted_setpoints)
    return 0
