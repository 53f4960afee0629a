"""``tracecell plan PICTURE --out DIR``: plan a picture, an SVG/DXF drawing (or a polylines JSON file) offline.

Writes ``DIR/plan.json``, ``DIR/trajectory.csv`` (and PNG plots with matplotlib) and prints a
short human summary. A planning error prints its code and message and exits with status 2
(nothing is written); a plan that fails validation is written (for diagnosis) and exits 3.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from cell.drawing_args import add_drawing_options, drawing_options
from planning.errors import PlanningError
from planning.ordering import METHODS
from planning.pipeline import PlanRequest, plan, write_plan
from planning.picture import _read_source
from planning.placement import Placement
from planning.readers.dispatch import sniff_format
from planning.trajectory import TrajectoryParams

log = logging.getLogger(__name__)


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    """The planning options shared by ``plan`` and ``demo``."""
    parser.add_argument("--out", default="out", help="output folder for plan.json (default: out)")
    parser.add_argument("--method", default="aco", choices=sorted(METHODS), help="ordering method")
    parser.add_argument("--seed", type=int, default=0, help="random seed (plans are reproducible)")
    parser.add_argument("--width-mm", type=float, help="picture width on the plane, mm (default 200; a DXF keeps its own size)")
    parser.add_argument("--no-return", action="store_true", help="do not travel back to the start at the end")
    parser.add_argument("--robot", default="paper-arm", help="robot preset or robot TOML path (default: paper-arm)")
    parser.add_argument("--speed", type=float, default=TrajectoryParams.draw_speed_mm_s, help="drawing speed, mm/s")
    parser.add_argument("--clearance-mm", type=float, default=TrajectoryParams.clearance_mm, help="travel height above the plane, mm")
    add_drawing_options(parser)


def request_from_args(picture: str, args: argparse.Namespace) -> PlanRequest:
    """A :class:`PlanRequest` from the command line; ``*.json`` files hold polylines in mm."""
    common = dict(
        method=args.method,
        seed=args.seed,
        return_to_start=not args.no_return,
        robot=args.robot,
        trajectory=TrajectoryParams(draw_speed_mm_s=args.speed, clearance_mm=args.clearance_mm),
    )
    if Path(picture).suffix.lower() == ".json":
        return PlanRequest(polylines=json.loads(Path(picture).read_text()), **common)
    data = _read_source(picture)
    kind = sniff_format(data)
    drawing = drawing_options(args, kind if kind != "raster" else None, args.width_mm is not None)
    return PlanRequest(picture=data, placement=Placement(width_mm=args.width_mm), drawing=drawing, **common)


def run_plan(picture: str, args: argparse.Namespace) -> int:
    """Plan ``picture``, write plan.json, print the summary; exit code 0, or 2 on a planning error."""
    try:
        result = plan(request_from_args(picture, args))
    except (PlanningError, OSError, ValueError) as exc:
        code = exc.code if isinstance(exc, PlanningError) else type(exc).__name__
        print(f"tracecell plan: {code}: {exc}", file=sys.stderr)
        return 2
    path = write_plan(result, args.out)
    print(result.summary())
    print(f"wrote {path}")
    if not result.validation.passed:
        print("tracecell plan: validation_failed: this plan must not be streamed", file=sys.stderr)
        return 3
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``plan`` sub-command."""
    parser = subparsers.add_parser("plan", help="plan a picture offline and write plan.json")
    parser.add_argument("picture", help="PNG/JPEG picture, SVG or DXF drawing, or a .json file of polylines in mm")
    add_plan_options(parser)
    parser.set_defaults(func=lambda args: run_plan(args.picture, args))
