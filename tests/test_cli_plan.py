"""`tracecell plan` end to end: a real process, the bundled logo, and plan.json's contract."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from config import config_path

LOGO = config_path("samples", "logo.png")


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "cell.cli", *args], capture_output=True, text=True, timeout=120
    )


@pytest.fixture(scope="module")
def plan_doc(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("plan")
    proc = run_cli("plan", str(LOGO), "--out", str(out), "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    assert "free travel" in proc.stdout
    return json.loads((out / "plan.json").read_text())


def test_plan_json_holds_the_ordering_contract(plan_doc: dict) -> None:
    contours = [np.asarray(c["points"]) for c in plan_doc["contours"]]
    order = plan_doc["order"]
    assert sorted(order) == list(range(len(contours)))
    assert 50 <= len(contours) <= 150
    assert plan_doc["method"] == "aco" and plan_doc["seed"] == 3
    # every entry is a point of the contour drawn at that place
    for k, (i, entry) in enumerate(zip(order, plan_doc["entries"])):
        assert np.min(np.linalg.norm(contours[i] - np.asarray(entry), axis=1)) < 1e-9, k


def test_free_travel_recomputed_from_the_file(plan_doc: dict) -> None:
    """All contours of the logo are closed: exit = entry, so the travel joins the entries."""
    assert all(c["closed"] for c in plan_doc["contours"])
    path = [plan_doc["start"], *plan_doc["entries"]]
    if plan_doc["return_to_start"]:
        path.append(plan_doc["start"])
    length = float(np.linalg.norm(np.diff(np.asarray(path), axis=0), axis=1).sum())
    m = plan_doc["metrics"]
    assert m["free_travel_mm"] == pytest.approx(length, rel=1e-12)
    assert m["free_travel_mm"] < m["random_free_travel_mm"]
    draw = sum(
        float(np.linalg.norm(np.diff(np.vstack([p, p[:1]]), axis=0), axis=1).sum())
        for p in (np.asarray(c["points"]) for c in plan_doc["contours"])
    )
    assert m["draw_length_mm"] == pytest.approx(draw, rel=1e-12)
    for key in ("centroid_path_mm", "ordering_time_s"):
        assert m[key] > 0


def test_unreadable_picture_exits_2_with_its_code(tmp_path: Path) -> None:
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"this is not a picture")
    proc = run_cli("plan", str(bad), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "unreadable_picture" in proc.stderr
    assert not (tmp_path / "out" / "plan.json").exists()


def test_polylines_json_is_planned_as_given(tmp_path: Path) -> None:
    square = [[0, 0], [10, 0], [10, 10], [0, 10]]
    line = {"points": [[30, 0], [40, 0]], "closed": False}
    src = tmp_path / "shapes.json"
    src.write_text(json.dumps([square, line]))
    proc = run_cli("plan", str(src), "--out", str(tmp_path), "--method", "greedy")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / "plan.json").read_text())
    assert doc["contours"][0]["points"] == [[float(x), float(y)] for x, y in square]
    assert doc["contours"][1]["closed"] is False
