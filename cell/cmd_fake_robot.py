"""``tracecell fake-robot``: run the simulated JAKA arm standalone on real TCP ports.

Any JAKA TCP client (this project's driver or another) can connect to it. Requests are logged
(servo_j at debug level, with a count every 1000); Ctrl-C or SIGTERM closes it cleanly.
``--record FILE`` keeps every accepted setpoint and its arrival time (benches measure the send
timing where it matters: at the arm). Like a real controller, it holds the last target when
servo_j commands stop arriving.
"""

from __future__ import annotations

import argparse
import logging
import signal
import threading
import tomllib
from pathlib import Path
from types import FrameType

import numpy as np

from cell.cli import add_command
from config import config_path
from drivers.limits import ArmLimits
from drivers.sim import SimulatedArm

log = logging.getLogger(__name__)


def load_limits(model: str) -> ArmLimits:
    """The ``[limits]`` table of ``config/robots/<model>.toml``, or of the robot TOML file
    ``model`` (a path ending in ``.toml``, e.g. a cell's calibrated copy of a preset)."""
    path = Path(model) if model.endswith(".toml") else config_path("robots", f"{model}.toml")
    with path.open("rb") as f:
        table = tomllib.load(f)
    if "limits" not in table:
        raise ValueError(f"{path} has no [limits] table")
    return ArmLimits.from_table(table["limits"])


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fake-robot`` sub-command."""
    parser = add_command(subparsers, "fake-robot")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=10001, help="command port (0 = any free port)")
    parser.add_argument("--status-port", type=int, default=10000, help="status port (0 = any free port)")
    parser.add_argument("--model", default="jaka-zu7", help="robot model in config/robots (default jaka-zu7)")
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
    try:
        limits = load_limits(args.model)
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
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
        record=args.record is not None,
    )
    try:
        arm.start()
        log.info("fake-robot %s ready: command port %d, status port %d", args.model, arm.command_port, arm.status_port)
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
