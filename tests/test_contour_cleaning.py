"""Contour cleaning (planning/cleaning.py) and what extraction reports and refuses because of it."""

from __future__ import annotations

import re

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import pytest
from planning.cleaning import MAX_LOOP_STEPS, clean_chain
from planning.contours import contours_from_picture, contours_from_polylines
from planning.errors import FeatureTooSmallError, NoContoursError
from planning.placement import Placement

STEPS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (0, 0)]


def recurrences(points: np.ndarray, closed: bool, limit: int = MAX_LOOP_STEPS) -> list[tuple[int, int]]:
    """Brute force: pairs (i, j), i < j, of equal points at most ``limit`` steps apart along
    the chain (either way round when closed)."""
    n = len(points)
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            gap = j - i if not closed else min(j - i, n - (j - i))
            if gap <= limit and (points[i] == points[j]).all():
                out.append((i, j))
    return out


def is_subsequence(sub: np.ndarray, seq: np.ndarray) -> bool:
    k = 0
    for row in seq:
        if k < len(sub) and (row == sub[k]).all():
            k += 1
    return k == len(sub)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(STEPS), min_size=1, max_size=60), st.booleans(), st.sampled_from([2, MAX_LOOP_STEPS]))
def test_clean_chain_guarantee_on_random_pixel_walks(steps: list[tuple[int, int]], closed: bool, limit: int) -> None:
    """Random 8-connected walks (with repeats, spurs, retraces and loops): the result meets the
    docstring's guarantee, checked by brute force, and is an in-order subsequence."""
    pts = np.cumsum(np.array([(0, 0), *steps], dtype=np.int32), axis=0)
    out, counts = clean_chain(pts, closed, limit)
    removed = counts.repeated_points + counts.retrace_points + counts.loop_points
    assert len(out) == len(pts) - removed
    assert is_subsequence(out, pts)
    if len(out) >= 3 or not closed:
        assert not recurrences(out, closed, limit)
    if len(pts) and not recurrences(pts, closed, limit) and not (closed and len(pts) > 1 and (pts[0] == pts[-1]).all()):
        np.testing.assert_array_equal(out, pts)  # nothing to clean: unchanged, same start


def test_spur_retrace_and_tiny_loop_are_removed_and_counted() -> None:
    square = [(0, 0), (1, 0), (2, 0), (3, 0), (3, 1), (3, 2), (3, 3), (2, 3), (1, 3), (0, 3), (0, 2), (0, 1)]
    spur = square[:2] + [(1, -1)] + square[1:]                       # (1,0) -> (1,-1) -> (1,0)
    hair = square[:5] + [(4, 1), (5, 1), (4, 1)] + square[4:]         # out two, back two
    loop = square[:7] + [(4, 4), (4, 3), (3, 3)] + square[7:]        # a loop of 3 steps at (3,3)
    for chain, field in ((spur, "retrace_points"), (hair, "retrace_points"), (loop, "loop_points")):
        out, counts = clean_chain(np.array(chain), True)
        np.testing.assert_array_equal(out, square)
        assert counts.to_dict()[field] == len(chain) - len(square)
    seam = [(1, 0), (2, 0), (2, 1), (1, 1), (0, 1), (-1, 1), (0, 1), (0, 0)]  # spur across the seam? no: inside
    out, _ = clean_chain(np.array(seam), True)
    assert not recurrences(out, True)
    across = [(0, 0), (1, 0), (1, 1), (0, 1), (-1, 0), (0, 1)]  # (0,1) -> (-1,0) -> ... back round to (0,0)
    out, _ = clean_chain(np.array(across), True)
    assert not recurrences(out, True) or len(out) < 3
    opened, counts = clean_chain(np.array([(0, 0), (1, 0), (2, 0), (3, 0), (2, 0)]), False)
    np.testing.assert_array_equal(opened, [(0, 0), (1, 0), (2, 0)])
    assert counts.retrace_points == 2


def page(rows: int = 120, cols: int = 160) -> np.ndarray:
    return np.full((rows, cols), 255, np.uint8)


def png(img: np.ndarray) -> bytes:
    return cv2.imencode(".png", img)[1].tobytes()


def test_picture_with_hairs_and_spurs_is_cleaned_and_reported() -> None:
    img = page()
    cv2.rectangle(img, (20, 20), (80, 80), 0, -1)
    img[50, 81:100] = 0       # a one-pixel hair sticking out: traced out and back
    img[19, 40] = 0           # a one-pixel bump on the top edge (stays: no retrace)
    contours, report = contours_from_picture(png(img), Placement(mm_per_px=0.5))
    assert report.kept == len(contours) == 1
    assert report.cleaned["retrace_points"] >= 2 * 18  # the hair minus its root pixel
    assert report.to_dict()["cleaned"] == report.cleaned
    pts = np.round(contours[0].points / 0.5, 6)
    assert not recurrences(pts, True)


def test_one_pixel_strokes_only_are_refused_with_advice() -> None:
    img = page()
    cv2.line(img, (10, 10), (150, 100), 0, 1)
    img[100, 20] = 0
    with pytest.raises(NoContoursError, match="one pixel wide.*at least 2 px"):
        contours_from_picture(png(img), Placement(width_mm=100.0))


def test_feature_too_small_names_a_width_that_works() -> None:
    """The refusal is actionable: placing the picture at the width it names keeps a contour."""
    img = page(100, 400)
    cv2.circle(img, (200, 50), 6, 0, -1)
    with pytest.raises(FeatureTooSmallError) as info:
        contours_from_picture(png(img), Placement(width_mm=40.0))
    assert info.value.code == "feature_too_small"
    message = str(info.value)
    width = float(re.search(r"raise width_mm to at least ([0-9.]+) mm", message).group(1))
    assert width > 40.0
    contours, report = contours_from_picture(png(img), Placement(width_mm=width))
    assert report.kept == 1


def test_polyline_loops_are_shapes_and_are_kept() -> None:
    """A figure eight through a shared vertex: its lobes (3 steps each) are real shapes."""
    eight = [[0, 0], [10, 5], [10, -5], [0, 0], [-10, 5], [-10, -5]]
    contours, report = contours_from_polylines([eight])
    np.testing.assert_array_equal(contours[0].points, eight)
    assert report.cleaned == {"repeated_points": 0, "retrace_points": 0, "loop_points": 0}


def test_polylines_that_only_go_out_and_back_are_dropped_or_refused() -> None:
    there_and_back = {"points": [[0, 0], [10, 0], [0, 0]], "closed": False}
    square = [[0, 0], [10, 0], [10, 10], [0, 10]]
    contours, report = contours_from_polylines([there_and_back, square])
    assert report.kept == 1 and report.dropped == {"collapsed_by_cleaning": 1}
    with pytest.raises(NoContoursError, match="out and back"):
        contours_from_polylines([there_and_back])
