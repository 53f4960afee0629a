"""``tracecell plan PICTURE --out DIR``: plan a picture, an SVG/DXF drawing (or a polylines JSON file) offline.

Writes ``DIR/plan.json``, ``DIR/trajectory.csv`` (and, with ``--plots`` and matplotlib, PNG
plots) and prints a short human summary. Exit status: 0 a valid plan; 2 a planning error (your
input: its code and message are printed, nothing is written); 3 a plan that failed validation
(written, for diagnosis, never to be streamed); 4 an internal error (a bug in tracecell:
``internal_error: <what failed, in which stage, on which contour>`` is printed and the
traceback is written to ``DIR/internal_error.log``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from cell.cli import add_command
from cell.drawing_args import add_drawing_options, drawing_options
from planning.errors import InvalidContoursError, PlanningError, UnreadablePictureError
from planning.internal import InternalError, where
from planning.ordering import METHODS
from planning.pipeline import PlanRequest, PlanResult, plan, write_plan
from planning.picture import read_source
from planning.placement import Placement
from planning.readers.dispatch import sniff_format
from planning.defaults import CELL_ROBOT, CELL_WIDTH_MM, OFFLINE_ROBOT, OFFLINE_WIDTH_MM
from planning.trajectory.params import TrajectoryParams

log = logging.getLogger(__name__)

EXIT_INPUT_ERROR = 2
"""A planning error: the picture, the options or the placement (the message says which)."""
EXIT_VALIDATION_FAILED = 3
"""The plan was written but failed validation: it must never be streamed."""
EXIT_INTERNAL_ERROR = 4
"""A bug in tracecell (an exception that is not a planning error)."""
TRACEBACK_FILE = "internal_error.log"
"""Where, in the output folder, an internal error's traceback is written."""


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    """The planning options of ``plan``."""
    parser.add_argument("--out", default="out", help="output folder for plan.json (default: out)")
    parser.add_argument("--method", default="aco", choices=sorted(METHODS), help="ordering method")
    parser.add_argument("--seed", type=int, default=0, help="random seed (plans are reproducible)")
    parser.add_argument(
        "--width-mm", type=float,
        help=f"picture width on the plane, mm (default {OFFLINE_WIDTH_MM:g}, the paper's square; the cell's "
        f"default is {CELL_WIDTH_MM:g}, config/cell.toml [planning] width_mm; a DXF keeps its own size)",
    )
    parser.add_argument("--no-return", action="store_true",
                        help="end lifted to the clearance above the last contour instead of back at the start")
    parser.add_argument("--start-mm", type=float, nargs=2, metavar=("X", "Y"),
                        help="start (and return) at the clearance above this plane point, mm (default: at home)")
    parser.add_argument(
        "--robot", default=OFFLINE_ROBOT,
        help=f"robot preset, robot TOML path, or a TOML pointing to a URDF (default {OFFLINE_ROBOT}, the published "
        f"method's arm; the cell's default is {CELL_ROBOT}, config/cell.toml [cell] robot)",
    )
    parser.add_argument("--speed", type=float, help=f"drawing speed, mm/s (default {_default('draw_speed_mm_s'):g})")
    parser.add_argument(
        "--clearance-mm", type=float, help=f"travel height above the plane, mm (default {_default('clearance_mm'):g})"
    )
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", type=_setting,
        help="any trajectory setting, as in config/cell.toml [planning.trajectory] (e.g. lift_speed_mm_s=100; "
        "repeatable; a JSON value, e.g. blend_factors=[1,0.5,0])",
    )
    parser.add_argument("--preview", action="store_true",
                        help="plan the whole job in the air: lifted by the clearance height along the plane normal")
    add_drawing_options(parser)
    parser.add_argument("--plots", action="store_true",
                        help="also write joints.png, tool_path.png, order.png, convergence.png (needs matplotlib; ~1.5 s)")


def _default(key: str) -> Any:
    """The planner's default of trajectory setting ``key`` (the one place defaults are held)."""
    return TrajectoryParams.model_fields[key].default


def _setting(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set``: the value parsed as JSON, else kept as text (validated later)."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        return key.strip(), json.loads(value)
    except json.JSONDecodeError:
        return key.strip(), value


def trajectory_from_args(args: argparse.Namespace) -> TrajectoryParams:
    """The trajectory settings of the command line: ``--set`` pairs, then ``--speed`` and
    ``--clearance-mm``; what is not given keeps the planner's default.

    Raises:
        TrajectoryError: an unknown key or an out-of-range value (the message names it).
    """
    fields = dict(args.set)
    named = {"draw_speed_mm_s": args.speed, "clearance_mm": args.clearance_mm}
    fields.update({k: v for k, v in named.items() if v is not None})
    return TrajectoryParams.checked(**fields)


def _read_polylines(path: str) -> object:
    """The JSON document of a polylines file (its shape is checked by the planner)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise UnreadablePictureError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidContoursError(f"{path} is not JSON: {exc}") from None


def request_from_args(picture: str, args: argparse.Namespace) -> PlanRequest:
    """A :class:`PlanRequest` from the command line; ``*.json`` files hold polylines in mm."""
    common = dict(
        method=args.method,
        seed=args.seed,
        return_to_start=not args.no_return,
        start_mm=None if args.start_mm is None else tuple(args.start_mm),
        robot=args.robot,
        preview=args.preview,
        trajectory=trajectory_from_args(args),
    )
    if Path(picture).suffix.lower() == ".json":
        return PlanRequest(polylines=_read_polylines(picture), **common)
    data = read_source(picture)
    kind = sniff_format(data)
    drawing = drawing_options(args, kind if kind != "raster" else None, args.width_mm is not None)
    return PlanRequest(picture=data, placement=Placement(width_mm=args.width_mm), drawing=drawing, **common)


def write_traceback(exc: InternalError, out_dir: str) -> Path | None:
    """Log ``exc``'s traceback to ``out_dir/internal_error.log``; its path, or None when the
    file cannot be written (the traceback then goes to the stderr log)."""
    path = Path(out_dir) / TRACEBACK_FILE
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(path, mode="w")
    except OSError as err:
        log.error("cannot write %s (%s); the internal error's traceback:\n%s", path, err, exc.traceback_text)
        return None
    traceback_log = log.getChild("traceback")
    traceback_log.propagate = False
    traceback_log.addHandler(handler)
    try:
        traceback_log.error("internal_error: %s\n%s", exc, exc.traceback_text)
    finally:
        traceback_log.removeHandler(handler)
        handler.close()
    return path


def _internal_error(exc: InternalError, out_dir: str) -> int:
    print(f"tracecell plan: internal_error: {exc}", file=sys.stderr)
    path = write_traceback(exc, out_dir)
    where_ = f"the traceback is in {path}" if path else "the traceback is in the log above"
    print(f"tracecell plan: this is a bug in tracecell, not a problem with the picture; {where_} "
          "(attach it to a bug report)", file=sys.stderr)
    return EXIT_INTERNAL_ERROR


def _write(result: PlanResult, args: argparse.Namespace) -> int:
    """Write the plan and print its summary; the exit code."""
    try:
        path = write_plan(result, args.out, plots=args.plots)
    except OSError as exc:
        print(f"tracecell plan: cannot write {args.out}: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    print(result.summary())
    print(f"wrote {path}")
    if not result.validation.passed:
        print("tracecell plan: validation_failed: this plan must not be streamed", file=sys.stderr)
        return EXIT_VALIDATION_FAILED
    return 0


def run_plan(picture: str, args: argparse.Namespace) -> int:
    """Plan ``picture``, write plan.json, print the summary; the exit code (see the module)."""
    try:
        with where("request"):
            request = request_from_args(picture, args)
        result = plan(request)
        with where("output"):
            return _write(result, args)
    except PlanningError as exc:
        print(f"tracecell plan: {exc.code}: {exc}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except InternalError as exc:
        return _internal_error(exc, args.out)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` sub-command."""
    parser = add_command(
        subparsers, "plan",
        description="Plan a picture offline and write DIR/plan.json and DIR/trajectory.csv. Exit status: "
        "0 a valid plan, 2 a planning error in the input (its code and message are printed), "
        "3 a plan that failed validation (written for diagnosis, never to be streamed), "
        f"4 an internal error (a bug; the traceback is written to DIR/{TRACEBACK_FILE}).",
    )
    parser.add_argument("picture", help="PNG/JPEG picture, SVG or DXF drawing, or a .json file of polylines in mm")
    add_plan_options(parser)
    parser.set_defaults(func=lambda args: run_plan(args.picture, args))
