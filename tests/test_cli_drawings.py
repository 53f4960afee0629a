"""`tracecell plan` on an SVG, a DXF and a raster picture in centerline and fill mode: real
processes, plan.json checked against the drawings."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from support_drawings import dxf, png, stroke_mask, svg


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell.cli", *args], capture_output=True, text=True, timeout=300)


def plan_file(tmp_path: Path, name: str, data: bytes, *options: str) -> dict:
    path = tmp_path / name
    path.write_bytes(data)
    out = tmp_path / f"out-{name}"
    proc = run_cli("plan", str(path), "--out", str(out), *options)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "plan.json").read_text())


def test_plan_svg_with_open_strokes_and_closed_shapes(tmp_path: Path) -> None:
    data = svg(
        '<path d="M 10 80 L 30 20 L 50 80 M 18 56 L 42 56" fill="none" stroke="black"/>'
        '<circle cx="75" cy="50" r="15" fill="none" stroke="black"/>',
        width="60mm", height="60mm",
    )
    doc = plan_file(tmp_path, "letters.svg", data, "--scale", "document", "--tolerance-mm", "0.01")
    assert doc["picture"]["source"] == "svg"
    assert doc["picture"]["picture_size_mm"] == pytest.approx([60.0, 60.0], rel=1e-5)
    closed = [c["closed"] for c in doc["contours"]]
    assert sorted(closed) == [False, False, True]
    assert doc["validation"]["passed"] and doc["validation"]["max_coverage_gap_mm"] < 0.5
    # open strokes enter at one of their ends, in the direction the ordering chose
    for i, entry in zip(doc["order"], doc["entries"]):
        pts = np.asarray(doc["contours"][i]["points"])
        if not doc["contours"][i]["closed"]:
            assert min(np.linalg.norm(pts[[0, -1]] - entry, axis=1)) < 1e-9
    # 0.6 mm per user unit: the circle's radius is 9 mm, centred 15 mm right of the page centre
    circle = np.asarray(doc["contours"][closed.index(True)]["points"])
    assert np.allclose(np.linalg.norm(circle - (15.0, 0.0), axis=1), 9.0, atol=1e-4)


def test_plan_dxf_in_its_own_units(tmp_path: Path) -> None:
    def build(doc, msp):
        msp.add_lwpolyline([(0, 0), (2, 0), (2, 1), (0, 1)], close=True)
        msp.add_arc((1, 0.5), 0.3, 0, 270)

    doc = plan_file(tmp_path, "plate.dxf", dxf(build, units=1))  # inches
    assert doc["picture"]["source"] == "dxf"
    assert doc["picture"]["picture_size_mm"] == pytest.approx([50.8, 25.4], abs=1e-6)
    assert doc["validation"]["passed"]
    assert doc["metrics"]["draw_length_mm"] == pytest.approx(6 * 25.4 + 1.5 * np.pi * 0.3 * 25.4, rel=2e-3)


def test_plan_png_centerline_and_fill(tmp_path: Path) -> None:
    x = np.linspace(40, 260, 400)
    mask = stroke_mask(np.column_stack([x, 100 + 50 * np.sin(x / 35)]), 3, (200, 300))
    data = png(mask)
    outline = plan_file(tmp_path, "line.png", data, "--width-mm", "120")
    centre = plan_file(tmp_path, "line2.png", data, "--width-mm", "120", "--mode", "centerline")
    ratio = centre["metrics"]["draw_length_mm"] / outline["metrics"]["draw_length_mm"]
    assert 0.4 < ratio < 0.55 and len(centre["contours"]) == 1 and not centre["contours"][0]["closed"]
    assert centre["metrics"]["cycle_time_s"] < outline["metrics"]["cycle_time_s"]
    blob = np.zeros((200, 300), np.uint8)
    blob[50:150, 60:240] = 255
    fill = plan_file(tmp_path, "blob.png", png(blob), "--width-mm", "60", "--mode", "fill",
                     "--fill-spacing-mm", "2", "--fill-angle-deg", "0")
    assert len(fill["contours"]) == 1 and fill["validation"]["passed"]  # one zig-zag stroke
    rows = np.unique(np.round(np.asarray(fill["contours"][0]["points"])[:, 1], 6))
    assert np.allclose(np.diff(rows), 2.0)


def test_unreadable_and_hostile_drawings_exit_2_with_their_code(tmp_path: Path) -> None:
    path = tmp_path / "bomb.svg"
    path.write_bytes(b'<?xml version="1.0"?><!DOCTYPE svg [<!ENTITY a "aaaa">]><svg xmlns="http://www.w3.org/2000/svg">&a;</svg>')
    proc = run_cli("plan", str(path), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "forbidden_markup" in proc.stderr


def test_submit_builds_vector_and_moded_jobs_the_daemon_accepts(tmp_path: Path) -> None:
    from cell.cli import build_parser
    from cell.cmd_client import job_from_args
    from cell.jobs import JobSpec, RasterPicture, VectorPicture

    def job_for(name: str, data: bytes, *options: str) -> JobSpec:
        path = tmp_path / name
        path.write_bytes(data)
        args = build_parser().parse_args(["submit", str(path), *options])
        return JobSpec.model_validate(job_from_args(args))

    spec = job_for("a.svg", svg('<path d="M0 0 L 5 5" stroke="black"/>'), "--scale", "document", "--tolerance-mm", "0.01")
    assert isinstance(spec.picture, VectorPicture) and spec.picture.format == "svg"
    assert spec.placement.scale == "document" and spec.picture.tolerance_mm == 0.01
    spec = job_for("b.dxf", dxf(lambda doc, msp: msp.add_line((0, 0), (1, 1))), "--layer", "0", "--layer", "SEAM")
    assert spec.picture.format == "dxf" and spec.picture.layers == ["0", "SEAM"]
    spec = job_for("c.png", png(np.eye(20, dtype=np.uint8) * 255), "--mode", "fill", "--fill-spacing-mm", "2")
    assert isinstance(spec.picture, RasterPicture) and spec.picture.mode == "fill" and spec.picture.fill_spacing_mm == 2
