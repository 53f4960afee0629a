"""bench.calibration: the scripted session against a real ``tracecell fake-robot`` process (moved
with ``joint_move`` over its command port) recovers the known tool and plane."""

from __future__ import annotations

from pathlib import Path

from bench.calibration import run


def test_the_session_recovers_the_known_tool_and_plane(tmp_path: Path, capsys) -> None:
    figures = run(tmp_path)
    assert (figures["tool_exit_code"], figures["plane_exit_code"]) == (0, 0)
    assert figures["tool_error_max_mm"] < 0.05 and figures["plane_error_200mm_square_max_mm"] < 0.05
    assert figures["met"] is True
    printed = capsys.readouterr().out
    assert printed.count("press Enter") == 10 and "[work_plane]" in printed and "offset_mm" in printed
    assert len(list(tmp_path.glob("zu7.toml.*.bak"))) == 2  # each write kept a backup
