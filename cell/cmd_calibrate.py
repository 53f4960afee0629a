"""``tracecell calibrate plane`` / ``tracecell calibrate tool``: touch points, fit, write the robot file.

The operator jogs the arm (pendant, hand guiding) and presses Enter at each point; the command
reads the joint angles from the arm's status stream (the cell's ``[driver]`` host and status
port, e.g. a real controller or ``tracecell fake-robot``; it sends no command, so the arm stays
free to jog), waits until the arm is at rest, and computes the point by forward kinematics of
the cell's robot:

* ``plane``: the tool tip (TCP, with the robot file's tool offset) at the plane's origin, at a
  point along its +x, then at any points of the plane (``--points``, 3 or more);
* ``tool``: the flange pose with the tip on one fixed point in 4 or more orientations.

The fit (:mod:`planning.calibration`) is printed with its residual; a refusal (collinear points,
too similar orientations, a residual above ``--max-residual-mm``) prints its code and why, and
writes nothing. Otherwise the plane / tool offset is written into the cell's robot file (see
:mod:`cell.robot_file`), keeping a backup; ``--dry-run`` only prints it. Each line read from
standard input is one Enter (so a script or a test can pipe them); ``q`` aborts.

Exit codes: 0 written (or, with ``--dry-run``, fitted), 1 aborted or the arm unavailable, 2 a bad
configuration, 3 the fit refused.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import time
from pathlib import Path
from typing import TextIO

import numpy as np

from cell.cli import add_command
from cell.robot_file import robot_file_for, write_tool_offset, write_work_plane
from cell.settings import DEFAULT_CONFIG, SettingsError, load_settings
from drivers.errors import DriverError
from drivers.jaka.status import StatusChannel
from planning.calibration import (
    DEFAULT_MAX_RESIDUAL_MM,
    DEFAULT_MIN_ORIENTATION_SPREAD,
    DEFAULT_MIN_SPREAD_MM,
    CalibrationError,
    fit_plane,
    fit_tool,
)
from planning.errors import RobotModelError
from planning.kinematics import load_robot
from planning.kinematics.fk import ForwardKinematics
from planning.kinematics.model import RobotModel

log = logging.getLogger(__name__)

#: Joint change between two status packets below which the arm counts as at rest, rad.
_REST_TOLERANCE_RAD = 1e-6
#: Longest wait for the arm to be seen at rest after Enter, s.
_REST_TIMEOUT_S = 5.0
#: TCP connect timeout and socket wake-up interval of the status connection, s.
_CONNECT_TIMEOUT_S = 3.0
_IO_TIMEOUT_S = 0.5


class Aborted(Exception):
    """The operator typed ``q`` or the input ended before every point was taken."""


def joints_at_rest(status: StatusChannel, timeout_s: float = _REST_TIMEOUT_S) -> np.ndarray:
    """Joint angles (rad) of two successive status packets received after the call that agree;
    raises DriverError if the stream is silent, or the arm does not hold still, for ``timeout_s`` (s)."""
    deadline = time.monotonic() + timeout_s
    previous = None
    after = time.monotonic()
    while time.monotonic() < deadline:
        if not status.wait_packet(after, deadline - time.monotonic()):
            break
        state = status.state
        after = state.received_at
        if previous is not None and np.max(np.abs(state.joints_rad - previous)) <= _REST_TOLERANCE_RAD:
            return np.array(state.joints_rad, dtype=float)
        previous = state.joints_rad
    if status.failure is not None:
        raise status.failure
    if previous is None:
        raise DriverError(f"no status packet from the arm for {timeout_s:.0f} s")
    raise DriverError(f"the arm did not hold still within {timeout_s:.0f} s")


def prompts(kind: str, count: int) -> list[str]:
    """What the operator is asked to touch at each point."""
    if kind == "plane":
        named = ["the plane's origin", "a point along the plane's +x (20 mm or more away)"]
        return (named + [f"another point of the plane ({i})" for i in range(3, count + 1)])[:count]
    return [f"the fixed point, orientation {i} (tilt the tool differently each time)" for i in range(1, count + 1)]


def collect(kind: str, count: int, status: StatusChannel, inp: TextIO, out: TextIO) -> list[np.ndarray]:
    """Joint angles (rad) of ``count`` points, one per line read from ``inp``."""
    taken: list[np.ndarray] = []
    for i, what in enumerate(prompts(kind, count), start=1):
        while True:
            print(f"point {i}/{count}: bring the tool tip to {what}, then press Enter (q: abort)", file=out, flush=True)
            line = inp.readline()
            if not line or line.strip().lower() == "q":
                raise Aborted(f"aborted after {len(taken)} of {count} points")
            try:
                q = joints_at_rest(status)
            except DriverError as exc:
                print(f"point {i}: {exc}; hold the arm still and press Enter again", file=out, flush=True)
                continue
            taken.append(q)
            print(f"point {i}: joints {np.round(np.degrees(q), 4).tolist()} deg", file=out, flush=True)
            break
    return taken


def calibrate_plane(model: RobotModel, joints: list[np.ndarray], args: argparse.Namespace, out: TextIO):
    """Fit and print the plane through the TCP positions at ``joints``."""
    tcp = ForwardKinematics(model).fk(np.array(joints))
    for i, pose in enumerate(tcp, start=1):
        print(f"point {i}: tool tip at {np.round(pose[:3, 3], 4).tolist()} mm (base frame)", file=out)
    fit = fit_plane(tcp[:, :3, 3], tcp[0, :3, 2], args.max_residual_mm, args.min_spread_mm)
    print(f"plane fitted: flatness residual max {fit.max_residual_mm:.4f} mm, RMS {fit.rms_residual_mm:.4f} mm", file=out)
    print(f"  origin_mm {np.round(fit.plane.origin_mm, 4).tolist()}", file=out)
    for name, column in (("x_axis", 0), ("y_axis", 1), ("normal", 2)):
        print(f"  {name} {np.round(fit.plane.rotation[:, column], 6).tolist()}", file=out)
    return fit


def calibrate_tool(model: RobotModel, joints: list[np.ndarray], args: argparse.Namespace, out: TextIO):
    """Fit and print the tool offset from the flange poses at ``joints``."""
    flange = ForwardKinematics(dataclasses.replace(model, tool_offset_mm=np.eye(4))).fk(np.array(joints))
    fit = fit_tool(flange, args.max_residual_mm, args.min_orientation_spread)
    print(f"tool fitted: residual max {fit.max_residual_mm:.4f} mm, RMS {fit.rms_residual_mm:.4f} mm", file=out)
    print(f"  offset_mm {np.round(fit.offset_mm, 4).tolist()} (flange frame)", file=out)
    print(f"  touched point {np.round(fit.tip_mm, 4).tolist()} mm (base frame)", file=out)
    return fit


def run(args: argparse.Namespace, inp: TextIO = sys.stdin, out: TextIO = sys.stdout) -> int:
    """``calibrate plane|tool``; returns the exit code."""
    try:
        config = Path(args.config).expanduser().resolve()
        settings = load_settings(config)
        robot_ref = args.robot_file or settings.cell.robot
        model = load_robot(robot_ref)
    except (SettingsError, RobotModelError) as exc:
        print(f"tracecell calibrate: {exc}", file=sys.stderr)
        return 2
    d = settings.driver
    status = StatusChannel(args.host or d.host, args.status_port or d.status_port, _CONNECT_TIMEOUT_S,
                           _IO_TIMEOUT_S, lambda: False, model.limits.q_min.shape[0])
    count = args.points or (3 if args.target == "plane" else 4)
    try:
        status.open()
        joints = collect(args.target, count, status, inp, out)
    except (DriverError, Aborted) as exc:
        print(f"tracecell calibrate: {exc}", file=sys.stderr)
        return 1
    finally:
        status.close()
    try:
        fit = (calibrate_plane if args.target == "plane" else calibrate_tool)(model, joints, args, out)
    except CalibrationError as exc:
        print(f"refused: {exc.code}: {exc}", file=out)
        return 3
    if args.dry_run:
        print("dry run: nothing written", file=out)
        return 0
    if args.robot_file:
        path, cell_backup = Path(args.robot_file).expanduser().resolve(), None
    else:
        path, cell_backup = robot_file_for(config, settings.cell.robot, settings.cell.id)
    if cell_backup is not None:
        print(f"{config}: cell.robot now {path} (backup {cell_backup})", file=out)
    saved, _ = write_work_plane(path, fit.plane) if args.target == "plane" else write_tool_offset(path, fit.offset_mm)
    print(f"written to {path} (backup {saved})", file=out)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``calibrate plane`` and ``calibrate tool``."""
    parser = add_command(subparsers, "calibrate")
    parser.add_argument("target", choices=["plane", "tool"], help="what to calibrate")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="the cell's cell.toml (driver, robot)")
    parser.add_argument("--robot-file", help="robot TOML to read and write (default: the cell's cell.robot)")
    parser.add_argument("--host", help="controller address (default: driver.host)")
    parser.add_argument("--status-port", type=int, help="status port (default: driver.status_port)")
    parser.add_argument("--points", type=int, help="points to touch (plane: 3 or more, default 3; tool: 4 or more, default 4)")
    parser.add_argument("--max-residual-mm", type=float, default=DEFAULT_MAX_RESIDUAL_MM,
                        help=f"refuse a fit with a point farther than this, mm (default {DEFAULT_MAX_RESIDUAL_MM})")
    parser.add_argument("--min-spread-mm", type=float, default=DEFAULT_MIN_SPREAD_MM,
                        help=f"plane: refuse points closer than this to one line (RMS), mm (default {DEFAULT_MIN_SPREAD_MM})")
    parser.add_argument("--min-orientation-spread", type=float, default=DEFAULT_MIN_ORIENTATION_SPREAD,
                        help=f"tool: refuse orientations more alike than this (default {DEFAULT_MIN_ORIENTATION_SPREAD})")
    parser.add_argument("--dry-run", action="store_true", help="fit and print, write nothing")
    parser.set_defaults(func=run)
