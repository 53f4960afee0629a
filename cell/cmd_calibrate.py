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
import json
import logging
import queue
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from cell.calibration import FitOptions, describe, fit_report, write_report
from cell.cli import add_command
from cell.client import CellClient, CellClientError
from cell.cmd_client import add_connection_options, open_client
from cell.settings import SettingsError, load_settings
from drivers.errors import DriverError
from drivers.jaka.status import StatusChannel
from planning.calibration import (
    CALIBRATION_REFUSALS,
    DEFAULT_MAX_RESIDUAL_MM,
    DEFAULT_MIN_ORIENTATION_SPREAD,
    DEFAULT_MIN_SPREAD_MM,
    CalibrationError,
)
from planning.errors import RobotModelError
from planning.kinematics import load_robot

log = logging.getLogger(__name__)

#: Joint change between two status packets below which the arm counts as at rest, rad (0.02 mm
#: at 1 m: above a controller's encoder jitter, below the calibration's accuracy).
_REST_TOLERANCE_RAD = 2e-5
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


def collect(kind: str, count: int, read: Callable[[], np.ndarray], inp: TextIO, out: TextIO) -> list[np.ndarray]:
    """Joint angles (rad) of ``count`` points, one per line read from ``inp``, each by ``read()``
    (raises DriverError when the arm is not seen at rest)."""
    taken: list[np.ndarray] = []
    for i, what in enumerate(prompts(kind, count), start=1):
        while True:
            print(f"point {i}/{count}: bring the tool tip to {what}, then press Enter (q: abort)", file=out, flush=True)
            line = inp.readline()
            if not line or line.strip().lower() == "q":
                raise Aborted(f"aborted after {len(taken)} of {count} points")
            try:
                q = read()
            except DriverError as exc:
                print(f"point {i}: {exc}; hold the arm still and press Enter again", file=out, flush=True)
                continue
            taken.append(q)
            print(f"point {i}: joints {np.round(np.degrees(q), 4).tolist()} deg", file=out, flush=True)
            break
    return taken


def remote_joints(client: CellClient) -> Callable[[], np.ndarray]:
    """A joint reader over Zenoh: the daemon's ``robot/joints`` publications (rad), at rest as
    :func:`joints_at_rest` decides it."""
    updates: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
    client.subscribe(client.keys.joints, lambda _key, doc: updates.put(doc))

    def read() -> np.ndarray:
        while not updates.empty():
            updates.get_nowait()  # only what is published after Enter counts
        deadline = time.monotonic() + _REST_TIMEOUT_S
        previous = None
        while (left := deadline - time.monotonic()) > 0:
            try:
                q = np.asarray(updates.get(timeout=left)["joints_rad"], dtype=float)
            except queue.Empty:
                break
            if previous is not None and np.max(np.abs(q - previous)) <= _REST_TOLERANCE_RAD:
                return q
            previous = q
        raise DriverError(f"no two equal joint publications from the cell within {_REST_TIMEOUT_S:.0f} s")

    return read


def options_of(args: argparse.Namespace) -> FitOptions:
    """The refusal thresholds given on the command line."""
    return FitOptions(args.max_residual_mm, args.min_spread_mm, args.min_orientation_spread)


def run_local(args: argparse.Namespace, inp: TextIO, out: TextIO) -> int:
    """Read the arm's status stream, fit and write here."""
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
    try:
        status.open()
        joints = collect(args.target, point_count(args), lambda: joints_at_rest(status), inp, out)
    except (DriverError, Aborted) as exc:
        print(f"tracecell calibrate: {exc}", file=sys.stderr)
        return 1
    finally:
        status.close()
    try:
        report = fit_report(model, args.target, np.array(joints), options_of(args))
    except CalibrationError as exc:
        print(f"refused: {exc.code}: {exc}", file=out)
        return 3
    print("\n".join(describe(report)), file=out)
    if args.dry_run:
        print("dry run: nothing written", file=out)
        return 0
    print_written(write_report(report, config, robot_ref, settings.cell.id), out)
    return 0


def run_remote(args: argparse.Namespace, inp: TextIO, out: TextIO) -> int:
    """Read the joints the daemon publishes; the daemon fits and writes (``calibrate/<target>``)."""
    try:
        client = open_client(args)
    except SettingsError as exc:
        print(f"tracecell calibrate: {exc}", file=sys.stderr)
        return 2
    with client:
        try:
            joints = collect(args.target, point_count(args), remote_joints(client), inp, out)
        except (DriverError, Aborted) as exc:
            print(f"tracecell calibrate: {exc}", file=sys.stderr)
            return 1
        request = {"joints_rad": np.array(joints).tolist(), "write": not args.dry_run,
                   **dataclasses.asdict(options_of(args))}
        try:
            reply = client.query(client.keys.calibrate(args.target), json.dumps(request))
        except CellClientError as exc:
            print(f"tracecell calibrate: {exc}", file=sys.stderr)
            return 2
    if "error" in reply:
        print(f"refused: {reply['error']}: {reply.get('details')}", file=out)
        return 3 if reply["error"] in CALIBRATION_REFUSALS else 2
    print("\n".join(describe(reply["report"])), file=out)
    if reply.get("written") is None:
        print("dry run: nothing written", file=out)
    else:
        print_written(reply, out)
    return 0


def print_written(written: dict[str, Any], out: TextIO) -> None:
    """Say which files were written and where their backups are."""
    if written.get("cell_backup"):
        print(f"cell.robot now {written['written']} (cell.toml backup {written['cell_backup']})", file=out)
    print(f"written to {written['written']} (backup {written['backup']})", file=out)


def point_count(args: argparse.Namespace) -> int:
    """Points to touch: ``--points``, else 3 for the plane and 4 for the tool."""
    return args.points or (3 if args.target == "plane" else 4)


def run(args: argparse.Namespace, inp: TextIO = sys.stdin, out: TextIO = sys.stdout) -> int:
    """``calibrate plane|tool [--remote]``; returns the exit code."""
    return (run_remote if args.remote else run_local)(args, inp, out)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``calibrate plane`` and ``calibrate tool``."""
    parser = add_command(subparsers, "calibrate")
    parser.add_argument("target", choices=["plane", "tool"], help="what to calibrate")
    add_connection_options(parser)
    parser.add_argument("--remote", action="store_true",
                        help="through the cell's daemon over Zenoh (operators): read the joints it publishes, "
                             "the daemon fits and writes its robot file")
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
