"""bench.speed_override: a real daemon's job halved by ``tracecell speed`` mid-stream; the figures
follow the plan (the ETA per remaining plan fraction doubles) and the stream took longer."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.speed_override import run


def test_halving_the_speed_doubles_the_eta_per_remaining_plan(tmp_path: Path) -> None:
    figures = run(tmp_path)
    assert figures["final_state"] == "done", figures
    assert "exit 0" in figures["speed_command"] and '"percent": 50.0' in figures["speed_command"], figures
    assert (figures["before_speed_pct"], figures["after_speed_pct"]) == (100.0, 50.0), figures
    assert figures["after_eta_s"] > figures["before_eta_s"], figures
    assert figures["eta_per_remaining_fraction_ratio"] == pytest.approx(2.0, rel=1e-5), figures
    remaining = figures["plan_duration_s"] * (1 - figures["after_fraction"])
    assert figures["after_plan_remaining_s"] == pytest.approx(remaining, abs=0.02), figures
    assert figures["stream_s"] > figures["stream_s_at_100pct_would_be"] + 0.9 * remaining, figures  # the rest at half speed
