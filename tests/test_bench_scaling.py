"""bench.scaling: the growth benchmark's job family, its slopes and the per-stage CPU times."""

from __future__ import annotations

import json

import numpy as np

from bench.scaling import STAGES, scattered_shapes, slopes
from bench.scaling import main as scaling_main


def test_a_larger_job_contains_the_smaller_one_and_stays_in_its_field() -> None:
    small, large = scattered_shapes(30), scattered_shapes(120)
    assert small == large[:30]
    pts = np.vstack([s["points"] for s in large])
    assert np.all(np.abs(pts) <= [75.0 + 2.0, 60.0 + 2.0])  # the 150 x 120 mm field, shapes' sizes
    closed = sum(s["closed"] for s in large)
    assert 0.6 * len(large) < closed < 0.95 * len(large)  # about four in five are rings


def test_slopes_recover_known_powers() -> None:
    rows = [{"contours": n, "plan_cpu_s": 1e-3 * n,
             "stage_cpu_s": {s: 1e-4 * n ** (2.0 if s == "ordering" else 1.0) for s in STAGES}}
            for n in (100, 200, 400, 800)]
    got = slopes(rows)
    assert abs(got["ordering"]["fit"] - 2.0) < 1e-9 and abs(got["ordering"]["top"] - 2.0) < 1e-9
    assert abs(got["trajectory"]["fit"] - 1.0) < 1e-9 and abs(got["plan_cpu"]["top"] - 1.0) < 1e-9


def test_a_tiny_run_writes_every_stage_cpu_time(tmp_path) -> None:
    out = tmp_path / "scaling.json"
    assert scaling_main(["--sizes", "3", "6", "--robot", "paper-arm", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [r["contours"] for r in data["runs"]] == [3, 6]
    for r in data["runs"]:
        assert set(r["stage_cpu_s"]) == set(STAGES) and min(r["stage_cpu_s"].values()) >= 0.0
        # the stages are parts of the plan: their CPU adds up to (at most) the whole plan's
        assert sum(r["stage_cpu_s"].values()) <= r["plan_cpu_s"] + 1e-3
        assert r["cycle_s"] > 0 and r["plan_cpu_s"] > 0
    assert set(data["slopes"]) == {*STAGES, "plan_cpu"}
