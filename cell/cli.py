"""The ``tracecell`` command line: one sub-command (or a few) per ``cell/cmd_*.py`` module.

Only the module of the command being run is imported (the planner, Zenoh, pydantic and scipy
take about a second to import, ``tracecell --help`` needs none of them): :data:`COMMANDS` names
each command's module and one-line help; the others get a bare sub-parser with that help. Each
module exposes ``register(subparsers)``, which adds its sub-parsers with :func:`add_command` and
sets ``func`` (taking the parsed ``argparse.Namespace``, returning an exit code).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Command:
    """A sub-command: the module that registers it and its one-line help."""

    module: str
    help: str


COMMANDS: dict[str, Command] = {
    "plan": Command("cell.cmd_plan", "plan a picture offline and write plan.json"),
    "fake-robot": Command("cell.cmd_fake_robot", "run the simulated JAKA arm (TCP ports 10001/10000)"),
    "demo": Command("cell.cmd_demo", "run the daemon with the simulated arm and draw the bundled logo"),
    "daemon": Command("cell.cmd_daemon", "run the cell daemon (Zenoh API, queue, planner, executor)"),
    "submit": Command("cell.cmd_client", "submit a picture (PNG/JPEG, SVG, DXF, or JSON contours in mm) to the cell"),
    "jobs": Command("cell.cmd_client", "list the cell's recent jobs"),
    "cancel": Command("cell.cmd_client", "cancel a job (the arm stops in a controlled way)"),
    "speed": Command("cell.cmd_client", "set the running job's speed override (10-100 percent of its planned speed)"),
    "schema": Command("cell.cmd_client", "print the job's JSON Schema"),
    "router": Command("cell.cmd_router", "run a Zenoh router (e.g. config/zenoh-router-secure.json5)"),
    "watch": Command("cell.cmd_watch", "live terminal dashboard of the cell"),
    "calibrate": Command("cell.cmd_calibrate", "calibrate the work plane or the tool by touching points with the arm"),
    "dashboard": Command("cell.cmd_dashboard", "live web dashboard of a cell or a fleet (browser, SSE)"),
}
"""Every sub-command, in the order ``tracecell --help`` lists them."""


def add_command(subparsers: argparse._SubParsersAction, name: str, **kwargs: object) -> argparse.ArgumentParser:
    """The sub-parser of command ``name`` (a key of :data:`COMMANDS`), with its one-line help."""
    return subparsers.add_parser(name, help=COMMANDS[name].help, **kwargs)


def command_in(argv: Sequence[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option), or None."""
    return next((word for word in argv if not word.startswith("-")), None)


def build_parser(full: Iterable[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser: the modules of the commands named in ``full`` register their
    sub-commands fully, every other command is a bare sub-parser with its one-line help (None:
    every module is imported and registers its commands)."""
    parser = argparse.ArgumentParser(
        prog="tracecell",
        description="tracecell robot cell controller: plan drawing/tracing jobs and stream them to a JAKA arm",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    subparsers = parser.add_subparsers(dest="command", required=True)
    names = COMMANDS if full is None else [name for name in full if name in COMMANDS]
    wanted = {COMMANDS[name].module for name in names}
    for name, cmd in COMMANDS.items():
        if name in subparsers.choices:
            continue
        if cmd.module in wanted:
            importlib.import_module(cmd.module).register(subparsers)
        else:
            add_command(subparsers, name, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    command = command_in(argv)
    args = build_parser([command] if command else []).parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        stream=sys.stderr,
        format="%(levelname)s %(name)s: %(message)s",
    )
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
