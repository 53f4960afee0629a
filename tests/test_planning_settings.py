"""One settings model: the trajectory settings are one pydantic model (TrajectoryParams), passed
straight through from cell.toml's ``[planning.trajectory]``; unknown keys and out-of-range values
are refused naming the key; a cell.toml value reaches the planner (through the real daemon); the
CLI and the cell take their defaults from one place and say where they deliberately differ."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from cell.cmd_plan import add_plan_options, request_from_args, run_plan, trajectory_from_args
from cell.jobs import JobSpec, job_schema
from cell.plan_request import plan_request
from cell.settings import DEFAULT_CONFIG, CellSection, PlanningSection, SettingsError, load_settings
from planning.defaults import CELL_ROBOT, CELL_WIDTH_MM, OFFLINE_ROBOT, OFFLINE_WIDTH_MM
from planning.errors import TrajectoryError
from planning.pipeline import PlanRequest, plan
from planning.placement import Placement
from planning.trajectory.params import TrajectoryParams
from support_daemon import SQUARE, Daemon, wait_state

# two squares 40 mm apart: a drawing with a lift, a travel and a lower between them
TWO_SQUARES = [SQUARE, [[x + 40.0, y] for x, y in SQUARE]]
ROBOT = "jaka-zu7"


def write_config(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


def two_squares_job(**fields: object) -> dict:
    return {"picture": {"contours": TWO_SQUARES}, **fields}


def plan_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser()
    add_plan_options(parser)
    return parser


@pytest.mark.parametrize(
    ("line", "key", "says"),
    [
        ("lift_sped_mm_s = 100.0", "planning.trajectory.lift_sped_mm_s", "Extra inputs are not permitted"),
        ("draw_speed_mm_s = 0.0", "planning.trajectory.draw_speed_mm_s", "greater than 0"),
        ("period_s = -0.008", "planning.trajectory.period_s", "greater than 0"),
        ("limit_margin = 1.5", "planning.trajectory.limit_margin", "less than or equal to 1"),
        ("curve_margin = 1.0", "planning.trajectory.curve_margin", "less than 1"),
        ("workers = 3", "planning.trajectory.workers", "1 or 2"),
        ("max_fit_iterations = 0", "planning.trajectory.max_fit_iterations", "greater than or equal to 1"),
        ("blend_factors = [1.0, 1.5]", "planning.trajectory.blend_factors.1", "less than or equal to 1"),
        ("blend_factors = []", "planning.trajectory.blend_factors", "at least 1 item"),
        ("lift_speed_mm_s = nan", "planning.trajectory.lift_speed_mm_s", "finite number"),
        ("lift_speed_mm_s = inf", "planning.trajectory.lift_speed_mm_s", "finite number"),
        ("clearance_mm = true", "planning.trajectory.clearance_mm", "must be a number"),
        ('draw_height_mm = "low"', "planning.trajectory.draw_height_mm", "valid number"),
        ("draw_height_mm = 6.0", "planning.trajectory", "clearance_mm (5.0) must be above draw_height_mm (6.0)"),
    ],
)
def test_cell_toml_trajectory_table_refuses_bad_keys_and_values(tmp_path: Path, line: str, key: str, says: str) -> None:
    config = write_config(tmp_path, f"[planning.trajectory]\n{line}\n")
    with pytest.raises(SettingsError) as caught:
        load_settings(config)
    message = str(caught.value)
    assert f"{key}:" in message and says in message, message
    assert str(config) in message


def test_keys_moved_out_of_planning_are_named_with_their_new_place(tmp_path: Path) -> None:
    config = write_config(tmp_path, "[planning]\ndrawing_speed_mm_s = 40.0\nperiod_s = 0.008\n")
    with pytest.raises(SettingsError, match=r"moved to the \[planning.trajectory\] table: "
                       r"drawing_speed_mm_s -> draw_speed_mm_s, period_s -> period_s"):
        load_settings(config)


def test_checked_construction_refuses_with_a_planning_error_naming_the_key() -> None:
    with pytest.raises(TrajectoryError, match=r"draw_speed_mm_s: Input should be greater than 0 \(got 0\)"):
        TrajectoryParams.checked(draw_speed_mm_s=0)
    with pytest.raises(TrajectoryError, match="window_m: Extra inputs"):
        TrajectoryParams.checked(window_m=1.0)
    with pytest.raises(ValueError, match="draw_speed_mm_s"):
        TrajectoryParams(draw_speed_mm_s=-1.0)
    with pytest.raises(TrajectoryError, match="clearance_mm"):
        TrajectoryParams().with_(clearance_mm=-1.0)
    with pytest.raises(Exception, match="frozen"):
        TrajectoryParams().draw_speed_mm_s = 10.0  # type: ignore[misc]


def test_every_cell_toml_value_is_passed_through_unchanged(tmp_path: Path) -> None:
    table = {"draw_speed_mm_s": 33.0, "lift_speed_mm_s": 40.0, "window_mm": 2.0, "workers": 1,
             "blend_factors": [1.0, 0.5, 0.0], "draw_height_mm": 1.0, "clearance_mm": 7.5}
    lines = "\n".join(f"{k} = {v}".replace("'", '"') for k, v in table.items())
    settings = load_settings(write_config(tmp_path, f"[planning.trajectory]\n{lines}\n"))
    got = settings.planning.trajectory
    assert got.model_dump() == {**TrajectoryParams().model_dump(), **table, "blend_factors": (1.0, 0.5, 0.0)}
    request = plan_request(JobSpec.model_validate(two_squares_job()), settings.planning, ROBOT)
    assert request.trajectory == got


def test_job_fields_replace_the_cell_values_and_none_means_the_cells(tmp_path: Path) -> None:
    settings = load_settings(write_config(tmp_path, "[planning.trajectory]\ndraw_speed_mm_s = 20.0\nclearance_mm = 8.0\n"))
    default = plan_request(JobSpec.model_validate(two_squares_job()), settings.planning, ROBOT).trajectory
    assert (default.draw_speed_mm_s, default.clearance_mm) == (20.0, 8.0)
    given = plan_request(
        JobSpec.model_validate(two_squares_job(drawing_speed_mm_s=35.0, clearance_mm=3.0)), settings.planning, ROBOT
    ).trajectory
    assert (given.draw_speed_mm_s, given.clearance_mm) == (35.0, 3.0)
    with pytest.raises(ValueError, match="greater than 0"):
        JobSpec.model_validate(two_squares_job(drawing_speed_mm_s=0))


def test_a_job_clearance_not_above_the_cells_draw_height_is_a_trajectory_error(tmp_path: Path) -> None:
    settings = load_settings(write_config(tmp_path, "[planning.trajectory]\ndraw_height_mm = 2.0\n"))
    with pytest.raises(TrajectoryError, match=r"clearance_mm \(1.0\) must be above draw_height_mm \(2.0\)"):
        plan_request(JobSpec.model_validate(two_squares_job(clearance_mm=1.0)), settings.planning, ROBOT)


def test_the_job_schema_shows_the_job_level_fields_and_where_their_defaults_live() -> None:
    props = job_schema()["properties"]
    speed = props["drawing_speed_mm_s"]
    assert speed["anyOf"][0]["exclusiveMinimum"] == 0 and "[planning.trajectory] draw_speed_mm_s" in speed["description"]
    assert "[planning.trajectory] clearance_mm" in props["clearance_mm"]["description"]
    for key in ("method", "seed", "return_to_start"):
        assert f"[planning] {key}" in props[key]["description"]


def test_cli_and_cell_defaults_come_from_one_place() -> None:
    args = plan_parser().parse_args([])
    assert trajectory_from_args(args) == TrajectoryParams()
    assert args.robot == OFFLINE_ROBOT and PlanRequest().robot == OFFLINE_ROBOT
    assert Placement().width_mm == OFFLINE_WIDTH_MM
    assert CellSection().robot == CELL_ROBOT and PlanningSection().width_mm == CELL_WIDTH_MM
    assert PlanningSection().trajectory == TrajectoryParams()
    # the shipped cell.toml repeats the defaults and contradicts none
    shipped = load_settings(DEFAULT_CONFIG)
    assert shipped.planning.trajectory == TrajectoryParams()
    assert shipped.cell.robot == CELL_ROBOT and shipped.planning.width_mm == CELL_WIDTH_MM
    assert (OFFLINE_ROBOT, OFFLINE_WIDTH_MM) != (CELL_ROBOT, CELL_WIDTH_MM)


def test_help_and_cell_toml_say_where_cli_and_cell_differ() -> None:
    help_text = " ".join(plan_parser().format_help().split())
    assert f"default {OFFLINE_ROBOT}" in help_text and f"the cell's default is {CELL_ROBOT}" in help_text
    assert f"default {OFFLINE_WIDTH_MM:g}" in help_text and f"the cell's default is {CELL_WIDTH_MM:g}" in help_text
    assert f"default {TrajectoryParams().draw_speed_mm_s:g}" in help_text
    shipped = DEFAULT_CONFIG.read_text()
    assert f"`tracecell plan`'s default robot ({OFFLINE_ROBOT})" in shipped
    assert f"`tracecell plan`'s {OFFLINE_WIDTH_MM:g} mm" in shipped


def test_cli_set_passes_any_trajectory_setting_and_refuses_unknown_ones(tmp_path: Path, capsys) -> None:
    shapes = tmp_path / "squares.json"
    shapes.write_text(json.dumps(TWO_SQUARES))
    args = plan_parser().parse_args(["--set", "lift_speed_mm_s=20", "--set", "blend_factors=[1, 0]", "--speed", "30"])
    got = request_from_args(str(shapes), args).trajectory
    assert (got.lift_speed_mm_s, got.blend_factors, got.draw_speed_mm_s) == (20.0, (1.0, 0.0), 30.0)
    bad = plan_parser().parse_args(["--set", "lift_sped_mm_s=20", "--out", str(tmp_path / "out")])
    assert run_plan(str(shapes), bad) == 2
    assert "trajectory_error" in (err := capsys.readouterr().err) and "lift_sped_mm_s" in err


def test_a_cell_toml_trajectory_value_changes_the_daemons_plan(tmp_path: Path) -> None:
    """Through the real daemon: ``[planning.trajectory] lift_speed_mm_s = 10`` (slow lifts) makes
    the moves between the squares slower than the default's; the plan says it used 10."""
    doc = two_squares_job(id="slow-lifts", dry_run=True)
    spec = JobSpec.model_validate(doc)
    default_plan = plan(plan_request(spec, PlanningSection(), ROBOT))
    slow = PlanningSection(trajectory=TrajectoryParams(lift_speed_mm_s=10.0))
    slow_plan = plan(plan_request(spec, slow, ROBOT))
    daemon = Daemon(tmp_path, robot=ROBOT, extra="[planning.trajectory]\nlift_speed_mm_s = 10.0\n")
    try:
        daemon.start()
        with daemon.client() as c:
            c.submit(doc)
            info = wait_state(c, doc["id"], {"done", "failed"}, timeout_s=90)
        assert daemon.stop() == 0, daemon.log.read_text()
    finally:
        if daemon.alive():
            daemon.kill()
    assert info["state"] == "done", info
    report = info["plan"]
    assert report["trajectory_params"]["lift_speed_mm_s"] == 10.0
    transit = report["metrics"]["transit_time_s"]
    assert math.isclose(transit, slow_plan.to_dict()["metrics"]["transit_time_s"], rel_tol=1e-9)
    assert transit > default_plan.to_dict()["metrics"]["transit_time_s"] + 0.5
