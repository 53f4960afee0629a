"""The command line imports what a command needs when it needs it (``bench/cli.py`` times it):
``import cell.cli`` and ``tracecell --help`` load none of the planner, Zenoh, pydantic or the
numeric libraries, and a plan loads neither Zenoh nor matplotlib (it does load pydantic: the
trajectory settings are a pydantic model, planning/trajectory/params.py). Checked on
``sys.modules`` in a fresh interpreter: a deterministic property, not a timing."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from support_daemon import ROOT, SQUARE

HEAVY = ("planning", "drivers", "zenoh", "pydantic", "numpy", "scipy", "cv2", "pinocchio", "ruckig", "matplotlib")


def heavy_modules_after(code: str) -> list[str]:
    """Top-level packages of :data:`HEAVY` loaded after running ``code`` in a fresh interpreter."""
    probe = (
        "import json, sys\n"
        f"{code}\n"
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))\n"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_main(argv: list[str]) -> str:
    """Code calling ``cell.cli.main(argv)`` and swallowing argparse's exit."""
    return f"from cell.cli import main\ntry:\n    main({argv!r})\nexcept SystemExit:\n    pass"


def test_importing_the_cli_is_light() -> None:
    assert heavy_modules_after("import cell.cli") == []


@pytest.mark.parametrize("argv", [["--help"], ["-v", "--help"], []])
def test_top_level_help_is_light(argv: list[str]) -> None:
    assert heavy_modules_after(run_main(argv)) == []


def test_a_command_loads_only_its_own_module() -> None:
    loaded = heavy_modules_after(run_main(["fake-robot", "--help"]))
    assert "planning" not in loaded and "zenoh" not in loaded and "pydantic" not in loaded


def test_a_plan_loads_no_zenoh_or_matplotlib(tmp_path) -> None:
    shapes = tmp_path / "square.json"
    shapes.write_text(json.dumps([SQUARE]))
    loaded = heavy_modules_after(run_main(["plan", str(shapes), "--out", str(tmp_path / "out")]))
    assert (tmp_path / "out" / "plan.json").exists()
    assert {"planning", "scipy"} <= set(loaded)
    assert not {"zenoh", "matplotlib"} & set(loaded)


def test_every_command_is_listed_and_parses_its_own_options() -> None:
    """The bare sub-parsers of the other commands do not hide a command's real options."""
    from cell.cli import COMMANDS, build_parser

    full = build_parser()
    assert set(full._subparsers._group_actions[0].choices) == set(COMMANDS)  # type: ignore[union-attr]
    for name in COMMANDS:
        lazy = build_parser([name])
        sub = lazy._subparsers._group_actions[0].choices[name]  # type: ignore[union-attr]
        real = full._subparsers._group_actions[0].choices[name]  # type: ignore[union-attr]
        assert sub.format_help() == real.format_help(), name
