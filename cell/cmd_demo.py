"""``tracecell demo``: the main job on the embedded defaults, with the bundled sample logo."""

from __future__ import annotations

import argparse

from cell.cmd_plan import add_plan_options, run_plan
from config import config_path

SAMPLE_LOGO = config_path("samples", "logo.png")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` sub-command."""
    parser = subparsers.add_parser("demo", help="plan the bundled sample logo and print its report")
    add_plan_options(parser)
    parser.set_defaults(func=lambda args: run_plan(str(SAMPLE_LOGO), args))
