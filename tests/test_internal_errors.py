"""Bugs named as such: an exception inside planning that is not a PlanningError reaches the user
as ``internal_error`` with the stage and contour it happened in -- from ``plan()``, from
``tracecell plan`` (exit status 4, the traceback in DIR/internal_error.log) and from the daemon
(the job fails with ``internal_error`` and its details, the daemon carries on).

The bug is provoked for real (:mod:`support_faults`): scipy's ``make_interp_spline`` is handed two
coincident knots on one contour's joint path and raises its own ValueError inside the unmodified
planner, CLI and daemon.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

import support_faults
from cell.cli import main
from planning.errors import PlanningError, UnreachableError
from planning.internal import InternalError, where
from planning.pipeline import PlanRequest, plan
from support_daemon import ROOT, SQUARE, daemons, planned, wait_state  # noqa: F401  (daemons: fixture)

SHAPES = [SQUARE, [[x + 30.0, y + 5.0] for x, y in SQUARE]]
"""Two closed 16 mm squares, mm on the plane."""
EXPECTED_HEAD = "ValueError in the trajectory stage, on contour {contour}, at planning/trajectory/drawing.py:"


def second_contour_drawn(request: PlanRequest) -> int:
    """Index of the contour the tour draws second (what the fault on the 2nd call hits)."""
    return int(plan(request).tour.order[1])


# -- the tagging itself ----------------------------------------------------------------------------


def test_where_wraps_only_what_is_not_a_planning_error() -> None:
    with pytest.raises(UnreachableError):
        with where("trajectory"):
            raise UnreachableError(0, [1.0, 2.0, 3.0], "no IK")
    with pytest.raises(InternalError) as caught:
        with where("trajectory"):
            with where(contour=7):
                {}["missing"]  # noqa: B018  (a genuine KeyError)
    err = caught.value
    assert not isinstance(err, PlanningError)
    assert (err.stage, err.contour, err.exception, err.message) == ("trajectory", 7, "KeyError", "'missing'")
    assert err.raised_at == ""  # no frame of tracecell's packages: raised in this test
    assert str(err) == "KeyError in the trajectory stage, on contour 7: 'missing'"
    assert "Traceback" in err.traceback_text and "KeyError: 'missing'" in err.traceback_text
    assert isinstance(err.__cause__, KeyError)
    assert err.details() == {"stage": "trajectory", "contour": 7, "exception": "KeyError", "raised_at": err.raised_at}


def test_internal_error_crosses_the_forked_worker_whole() -> None:
    """The second half of a tour is drawn in a forked process: its bug comes back with every tag."""
    from planning.forked import Forked

    def fails() -> None:
        with where(contour=4):
            raise ZeroDivisionError("float division by zero")

    with pytest.raises(InternalError) as caught:
        Forked(fails).result()
    err = caught.value
    assert (err.contour, err.exception, err.stage) == (4, "ZeroDivisionError", None)
    assert "ZeroDivisionError: float division by zero" in err.traceback_text
    again = pickle.loads(pickle.dumps(err))
    assert again.details() == err.details() and again.traceback_text == err.traceback_text


def test_a_library_error_inside_planning_names_its_stage_and_contour(monkeypatch: pytest.MonkeyPatch) -> None:
    request = PlanRequest(polylines=SHAPES)
    contour = second_contour_drawn(request)
    support_faults.install(monkeypatch, nth=2)
    with pytest.raises(InternalError) as caught:
        plan(request)
    err = caught.value
    assert (err.stage, err.contour, err.exception) == ("trajectory", contour, "ValueError")
    assert err.message == support_faults.SCIPY_MESSAGE
    assert str(err).startswith(EXPECTED_HEAD.format(contour=contour))
    assert "scipy" in err.traceback_text and "make_interp_spline" in err.traceback_text


# -- tracecell plan -------------------------------------------------------------------------------


def check_cli_internal_error(stderr: str, out: Path, contour: int) -> None:
    lines = stderr.strip().splitlines()
    assert lines[-2].startswith("tracecell plan: internal_error: " + EXPECTED_HEAD.format(contour=contour)), stderr
    assert lines[-2].endswith(support_faults.SCIPY_MESSAGE)
    assert f"the traceback is in {out / 'internal_error.log'}" in lines[-1]
    logged = (out / "internal_error.log").read_text()
    assert "Traceback (most recent call last)" in logged and "make_interp_spline" in logged
    assert f"ValueError: {support_faults.SCIPY_MESSAGE}" in logged
    assert not (out / "plan.json").exists()


def test_cli_main_reports_internal_error_with_status_4(monkeypatch, tmp_path, capsys) -> None:
    shapes = tmp_path / "shapes.json"
    shapes.write_text(json.dumps(SHAPES))
    contour = second_contour_drawn(PlanRequest(polylines=SHAPES))
    support_faults.install(monkeypatch, nth=2)
    out = tmp_path / "out"
    assert main(["plan", str(shapes), "--out", str(out)]) == 4
    check_cli_internal_error(capsys.readouterr().err, out, contour)


def test_cli_process_reports_internal_error_with_status_4(tmp_path: Path) -> None:
    shapes = tmp_path / "shapes.json"
    shapes.write_text(json.dumps(SHAPES))
    contour = second_contour_drawn(PlanRequest(polylines=SHAPES))
    site = support_faults.site_dir(tmp_path / "site", nth=2)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])}
    proc = subprocess.run([sys.executable, "-m", "cell.cli", "plan", str(shapes), "--out", str(out)],
                          capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert proc.returncode == 4, proc.stderr
    check_cli_internal_error(proc.stderr, out, contour)


@pytest.mark.parametrize(("content", "code"), [(None, "unreadable_picture"), ("[[0, 0], [1", "invalid_contours")])
def test_cli_unreadable_polylines_file_is_an_input_error(tmp_path, capsys, content, code) -> None:
    shapes = tmp_path / "shapes.json"
    if content is not None:
        shapes.write_text(content)
    assert main(["plan", str(shapes), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err.startswith(f"tracecell plan: {code}: ")
    assert not (tmp_path / "out").exists()


# -- the daemon -----------------------------------------------------------------------------------


def test_daemon_fails_the_job_with_internal_error_and_carries_on(daemons, tmp_path) -> None:
    doc = {"id": "bug", "picture": {"contours": SHAPES}, "drawing_speed_mm_s": 40.0, "dry_run": True}
    contour = int(planned(doc).tour.order[1])
    d = daemons(site_dir=support_faults.site_dir(tmp_path / "site", nth=2))
    with d.client() as c:
        c.submit(doc)
        c.submit({**doc, "id": "next"})  # queued behind the bug; the same planner process plans it
        info = wait_state(c, "bug", {"failed", "done"}, timeout_s=60)
        after = wait_state(c, "next", {"failed", "done"}, timeout_s=60)
    error = info["error"]
    assert error["error"] == "internal_error", error
    assert error["message"].startswith(EXPECTED_HEAD.format(contour=contour))
    assert error["message"].endswith(support_faults.SCIPY_MESSAGE)
    assert error["details"]["stage"] == "trajectory" and error["details"]["contour"] == contour
    assert error["details"]["exception"] == "ValueError"
    assert error["details"]["raised_at"].startswith("planning/trajectory/drawing.py:")
    assert after["state"] == "done", after
    assert d.alive()
    logged = d.log.read_text()
    assert "job bug: internal_error: ValueError" in logged and "make_interp_spline" in logged
