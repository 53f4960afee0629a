"""Pictures and polylines -> contours on the work plane (planning.picture/placement/contours)."""

from __future__ import annotations

import math
import struct
import zlib

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from config import config_path
from planning.contour import Contour
from planning.contours import (
    ExtractionOptions,
    _raster_order,
    contours_from_picture,
    contours_from_polylines,
    simplify,
)
from planning.errors import (
    EmptyPictureError,
    InvalidContoursError,
    InvalidOptionsError,
    InvalidPlacementError,
    NoContoursError,
    PictureTooLargeError,
    PlanningError,
    TooManyContoursError,
    TooManyPointsError,
    UnreadablePictureError,
)
from planning.picture import ThresholdOptions, binarise, load_grey, picture_size
from planning.placement import Placement


def png(img: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".png", img)
    assert ok
    return data.tobytes()


def page(rows: int = 200, cols: int = 300, value: int = 255) -> np.ndarray:
    return np.full((rows, cols), value, np.uint8)


def square_picture() -> np.ndarray:
    """300 x 200 px page with a black square covering columns 50..149 and rows 40..139."""
    img = page()
    img[40:140, 50:150] = 0
    return img


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0 else min(1.0, max(0.0, float((p - a) @ ab) / denom))
    return float(np.linalg.norm(p - (a + t * ab)))


def distance_to_polyline(p: np.ndarray, poly: np.ndarray, closed: bool) -> float:
    segs = list(zip(poly[:-1], poly[1:]))
    if closed:
        segs.append((poly[-1], poly[0]))
    return min(point_segment_distance(p, a, b) for a, b in segs)


# ---------------------------------------------------------------- placement


def test_square_bounding_box_matches_placement() -> None:
    # 300 px wide at 150 mm -> 0.5 mm/px; centre of picture (150, 100) px at origin (10, 20).
    contours, report = contours_from_picture(
        png(square_picture()), Placement(width_mm=150.0, origin_mm=(10.0, 20.0))
    )
    assert len(contours) == 1 and contours[0].closed
    pts = contours[0].points
    # Square edges in pixel-edge coords: x 50..150, y 40..140 -> mm relative to centre.
    expect_x = (np.array([50, 150]) - 150) * 0.5 + 10.0
    expect_y = -(np.array([140, 40]) - 100) * 0.5 + 20.0  # y up: lower rows -> higher y
    assert pts[:, 0].min() == pytest.approx(expect_x[0], abs=0.5)
    assert pts[:, 0].max() == pytest.approx(expect_x[1], abs=0.5)
    assert pts[:, 1].min() == pytest.approx(expect_y[0], abs=0.5)
    assert pts[:, 1].max() == pytest.approx(expect_y[1], abs=0.5)
    assert report.mm_per_px == pytest.approx(0.5)
    assert report.picture_size_mm == pytest.approx((150.0, 100.0))
    assert report.image_size_px == (300, 200)
    # Boundary pixel centres: 99 px side -> area 99^2 * 0.25 mm^2, perimeter 4 * 99 * 0.5 mm.
    assert cv2.contourArea(pts.astype(np.float32)) == pytest.approx(99**2 * 0.25)
    assert report.total_length_mm == pytest.approx(4 * 99 * 0.5)


def test_y_flip_and_y_down() -> None:
    img = page()
    img[10:40, 130:170] = 0  # top half of the image
    up, _ = contours_from_picture(png(img), Placement(width_mm=300.0))
    down, _ = contours_from_picture(png(img), Placement(width_mm=300.0, y_up=False))
    assert (up[0].points[:, 1] > 0).all()
    assert (down[0].points[:, 1] < 0).all()
    np.testing.assert_allclose(np.sort(up[0].points[:, 1]), np.sort(-down[0].points[:, 1]))


def test_mm_per_px_equals_width() -> None:
    data = png(square_picture())
    by_width, r1 = contours_from_picture(data, Placement(width_mm=60.0))
    by_scale, r2 = contours_from_picture(data, Placement(mm_per_px=0.2))
    np.testing.assert_allclose(by_width[0].points, by_scale[0].points)
    assert r1.picture_size_mm == pytest.approx(r2.picture_size_mm)


def test_placement_defaults_and_mapping() -> None:
    assert Placement().width_mm == 200.0
    p = Placement(mm_per_px=2.0, origin_mm=(5.0, -5.0))
    # Pixel (0, 0) centre of a 4 x 2 (cols x rows) image: (0.5 - 2) * 2 + 5, -(0.5 - 1) * 2 - 5.
    np.testing.assert_allclose(p.to_plane(np.array([[0, 0], [3, 1]]), (2, 4)),
                               [[2.0, -4.0], [8.0, -6.0]])
    assert p.size_mm((2, 4)) == (8.0, 4.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"width_mm": 0.0}, "width_mm must be a finite size greater than 0"),
        ({"width_mm": -10.0}, "width_mm must be a finite size greater than 0"),
        ({"width_mm": math.nan}, "width_mm must be a finite size greater than 0"),
        ({"width_mm": None, "mm_per_px": -1.0}, "mm_per_px must be a finite size"),
        ({"width_mm": 100.0, "mm_per_px": 0.1}, "either width_mm .* or mm_per_px"),
        ({"origin_mm": (0.0, math.inf)}, "origin_mm must be two finite numbers"),
    ],
)
def test_invalid_placement(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidPlacementError, match=match):
        Placement(**kwargs)


# ---------------------------------------------------------------- contours and holes


def test_ring_gives_outer_and_hole() -> None:
    img = page(300, 300)
    cv2.circle(img, (150, 150), 100, 0, 30)
    contours, report = contours_from_picture(png(img), Placement(mm_per_px=1.0))
    assert report.found == report.kept == 2
    radii = sorted(float(np.linalg.norm(c.points, axis=1).mean()) for c in contours)
    # Ring of thickness 30 px around r=100: edges near 85 and 115 (boundary pixel centres).
    assert radii[0] == pytest.approx(85.0, abs=1.5)
    assert radii[1] == pytest.approx(115.0, abs=1.5)


def test_dropped_counts_add_up() -> None:
    img = page(200, 400)
    img[20:120, 20:120] = 0  # 100 x 100 px kept
    img[150:152, 200:202] = 0  # 2 x 2 px: area 1 px^2 < min
    img[20:21, 200:300] = 0  # 1 px thin line: zero area
    img[60:62, 200:380] = 0  # 2 x 180 px: area 179 px^2, length ~360 px
    opts = ExtractionOptions(min_area_mm2=5.0, min_length_mm=380.0)
    contours, report = contours_from_picture(png(img), Placement(mm_per_px=1.0), opts)
    assert report.found == 4
    assert report.kept == len(contours) == 1
    assert report.dropped == {"degenerate": 1, "area_below_min": 1, "length_below_min": 1}
    assert report.found == report.kept + sum(report.dropped.values())
    d = report.to_dict()
    assert d["dropped"] == report.dropped and d["image_size_px"] == [400, 200]


def test_collapsed_by_simplification_is_counted() -> None:
    img = page()
    img[20:120, 20:120] = 0
    img[150:153, 100:260] = 0  # 3 px thin bar: Douglas-Peucker at 5 px leaves 2 points
    opts = ExtractionOptions(min_area_mm2=0.0, min_length_mm=0.0, simplify_tol_mm=5.0)
    contours, report = contours_from_picture(png(img), Placement(mm_per_px=1.0), opts)
    assert report.dropped == {"collapsed_by_simplification": 1}
    assert report.kept == len(contours) == 1 and contours[0].n_points == 4


def test_deterministic_raster_order() -> None:
    img = page(200, 300)
    img[120:160, 20:60] = 0
    img[20:60, 200:240] = 0
    img[20:60, 20:60] = 0
    contours, _ = contours_from_picture(png(img), Placement(mm_per_px=1.0))
    tops_lefts = [(-c.points[:, 1].max(), c.points[:, 0].min()) for c in contours]
    assert tops_lefts == sorted(tops_lefts)


def _raster_order_reference(chains: list[np.ndarray]) -> list[int]:
    """The raster order spelled out: Python's stable sort by (top row, left-most x on it, -size)."""
    def key(i: int) -> tuple[int, int, int]:
        chain = chains[i]
        top = int(chain[:, 1].min())
        return top, int(chain[chain[:, 1] == top, 0].min()), -len(chain)
    return sorted(range(len(chains)), key=key)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=6),
                min_size=1, max_size=40))
def test_raster_order_matches_the_sorted_reference(raw: list[list[tuple[int, int]]]) -> None:
    # small coordinates: many chains share a top row, a left-most pixel and a size (ties)
    chains = [np.array(c, dtype=np.int32).reshape(-1, 2) for c in raw]
    assert _raster_order(chains) == _raster_order_reference(chains)


def test_raster_order_of_a_noisy_picture_matches_the_reference() -> None:
    rng = np.random.default_rng(7)
    mask = np.where(rng.random((200, 260)) < 0.15, 255, 0).astype(np.uint8)  # thousands of specks
    chains = [c.reshape(-1, 2) for c in cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)[0]]
    assert len(chains) > 1000
    assert _raster_order(chains) == _raster_order_reference(chains)


def test_threshold_otsu_fixed_invert() -> None:
    img = page(100, 100, 200)
    img[30:70, 30:70] = 90  # mid-grey square on light grey
    grey = load_grey(png(img))
    otsu = binarise(grey)
    assert otsu[50, 50] == 255 and otsu[5, 5] == 0
    # Fixed level above both greys: everything dark -> with invert=False the page is foreground.
    fixed = binarise(grey, ThresholdOptions(method="fixed", level=220, invert=False))
    assert (fixed == 255).all()
    fixed_mid = binarise(grey, ThresholdOptions(method="fixed", level=100))
    np.testing.assert_array_equal(fixed_mid, otsu)
    inverted = binarise(grey, ThresholdOptions(invert=True))
    np.testing.assert_array_equal(inverted, 255 - otsu)
    # Light drawing on a dark page: auto polarity still picks the drawing.
    np.testing.assert_array_equal(binarise(255 - grey), otsu)


def test_invalid_threshold_options() -> None:
    with pytest.raises(InvalidOptionsError, match="method: Input should be 'otsu' or 'fixed'"):
        ThresholdOptions.checked(method="mean")
    with pytest.raises(InvalidOptionsError, match=r"level: Input should be less than or equal to 255 \(got 300\)"):
        ThresholdOptions.checked(level=300)
    with pytest.raises(InvalidOptionsError, match=r"min_area_mm2: Input should be greater than or equal to 0 \(got -1.0\)"):
        ExtractionOptions.checked(min_area_mm2=-1.0)
    with pytest.raises(InvalidOptionsError, match=r"threshold.level: Input should be greater than or equal to 0"):
        ExtractionOptions.checked(threshold={"level": -1})
    with pytest.raises(InvalidOptionsError, match="max_points: Value error, must be a number, not True"):
        ExtractionOptions.checked(max_points=True)
    with pytest.raises(ValueError, match="level"):  # direct construction: pydantic's own error
        ThresholdOptions(level=-5)


def test_png_jpeg_path_and_alpha(tmp_path) -> None:
    img = square_picture()
    ref, _ = contours_from_picture(png(img))
    ok, jpg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok and picture_size(jpg.tobytes()) == (300, 200)
    from_jpeg, _ = contours_from_picture(jpg.tobytes())
    assert len(from_jpeg) == 1
    assert np.abs(from_jpeg[0].points.max(0) - ref[0].points.max(0)).max() < 1.0
    path = tmp_path / "square.png"
    path.write_bytes(png(img))
    from_path, _ = contours_from_picture(path)
    from_str, _ = contours_from_picture(str(path))
    np.testing.assert_array_equal(from_path[0].points, ref[0].points)
    np.testing.assert_array_equal(from_str[0].points, ref[0].points)
    # Transparent black page with an opaque black square: composited on white = same picture.
    bgra = np.zeros((200, 300, 4), np.uint8)
    bgra[40:140, 50:150, 3] = 255
    np.testing.assert_array_equal(load_grey(png(bgra)), img)
    # 16-bit PNG: scaled down to the same 8-bit picture.
    np.testing.assert_array_equal(load_grey(png(img.astype(np.uint16) * 257)), img)


def test_sample_logo() -> None:
    contours, report = contours_from_picture(config_path("samples", "logo.png"))
    assert 50 <= report.kept <= 150
    assert all(isinstance(c, Contour) and c.closed and c.n_points >= 3 for c in contours)
    half = np.array(report.picture_size_mm) / 2
    every = np.vstack([c.points for c in contours])
    assert (np.abs(every) <= half).all()
    assert report.total_points == len(every)
    assert report.found == report.kept + sum(report.dropped.values())


def test_sample_badge() -> None:
    _, report = contours_from_picture(config_path("samples", "badge.png"))
    assert 60 <= report.kept <= 150


# ---------------------------------------------------------------- simplification


def test_simplification_within_tolerance() -> None:
    img = page(400, 400)
    cv2.circle(img, (200, 200), 150, 0, -1, cv2.LINE_AA)
    cv2.circle(img, (200, 200), 60, 255, -1, cv2.LINE_AA)
    placement = Placement(width_mm=100.0)
    full, r_full = contours_from_picture(png(img), placement)
    tol = 0.2
    simple, r_simple = contours_from_picture(
        png(img), placement, ExtractionOptions(simplify_tol_mm=tol)
    )
    assert r_simple.kept == r_full.kept == 2
    assert r_simple.total_points < r_full.total_points / 3
    for original, reduced in zip(full, simple):
        original_rows = {tuple(p) for p in original.points}
        assert all(tuple(p) in original_rows for p in reduced.points)
        worst = max(distance_to_polyline(p, reduced.points, True) for p in original.points)
        assert worst <= tol + 1e-9


def test_simplify_polyline_keeps_original_rows() -> None:
    t = np.linspace(0.0, 2.0 * np.pi, 400, endpoint=False)
    pts = np.column_stack([1000.0 + 30.0 * np.cos(t), -500.0 + 20.0 * np.sin(3 * t)])
    for closed in (True, False):
        out = simplify(pts, closed, 0.05)
        assert 3 <= len(out) < len(pts)
        idx = [int(np.flatnonzero((pts == p).all(1))[0]) for p in out]
        assert len(set(idx)) == len(idx)
        if not closed:
            assert idx[0] == 0 and idx[-1] == len(pts) - 1 and idx == sorted(idx)
        assert max(distance_to_polyline(p, out, closed) for p in pts) <= 0.05 + 1e-6


# ---------------------------------------------------------------- bad pictures


def huge_png_header(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + chunk + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))


def test_empty_bytes() -> None:
    with pytest.raises(EmptyPictureError, match="empty"):
        contours_from_picture(b"")


def test_random_bytes() -> None:
    data = np.random.default_rng(1).integers(0, 256, 500, dtype=np.uint8).tobytes()
    with pytest.raises(UnreadablePictureError, match="not a PNG or JPEG"):
        contours_from_picture(data)


def test_truncated_png() -> None:
    data = png(square_picture())
    with pytest.raises(UnreadablePictureError, match="could not be decoded"):
        load_grey(data[: len(data) // 2])
    with pytest.raises(UnreadablePictureError, match="no IHDR"):
        load_grey(data[:20])


def test_truncated_jpeg_header() -> None:
    ok, jpg = cv2.imencode(".jpg", square_picture())
    with pytest.raises(UnreadablePictureError, match="JPEG"):
        load_grey(jpg.tobytes()[:4])


def test_missing_file(tmp_path) -> None:
    missing = tmp_path / "nope.png"
    with pytest.raises(UnreadablePictureError, match="not found: .*nope.png"):
        contours_from_picture(missing)


def test_over_pixel_budget_from_header() -> None:
    data = huge_png_header(100_000, 100_000)  # 10 gigapixels claimed, 33 bytes given
    with pytest.raises(PictureTooLargeError, match="100000 x 100000 px.*40,000,000"):
        contours_from_picture(data)
    with pytest.raises(PictureTooLargeError, match="over the budget of 10,000"):
        load_grey(png(square_picture()), max_pixels=10_000)


def test_blank_picture() -> None:
    with pytest.raises(NoContoursError, match="no foreground.*blank"):
        contours_from_picture(png(page()))
    noisy = (250 + np.random.default_rng(2).integers(0, 6, (200, 300))).astype(np.uint8)
    with pytest.raises(NoContoursError, match="blank"):
        contours_from_picture(png(noisy))


def test_everything_too_small() -> None:
    img = page()
    img[10:12, 10:12] = 0
    img[50:53, 50:53] = 0
    with pytest.raises(NoContoursError, match=r"all 2 contours .*2 area_below_min"):
        contours_from_picture(png(img), Placement(mm_per_px=0.1))


def test_limits() -> None:
    img = page()
    img[10:50, 10:50] = 0
    img[100:140, 100:140] = 0
    with pytest.raises(TooManyContoursError, match="2 contours exceed the limit of 1"):
        contours_from_picture(png(img), options=ExtractionOptions(max_contours=1))
    with pytest.raises(TooManyPointsError, match="312 contour points exceed the limit of 100"):
        contours_from_picture(png(img), options=ExtractionOptions(max_points=100))


# ---------------------------------------------------------------- polylines


def test_polylines_taken_as_given() -> None:
    square = [[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]]
    contours, report = contours_from_polylines(
        [square, {"points": [[0, 0], [5, 5], [5, 5], [9, 1]], "closed": False}]
    )
    assert contours[0].closed and contours[0].n_points == 4  # closing repeat removed
    np.testing.assert_array_equal(contours[0].points, square[:4])
    assert not contours[1].closed and contours[1].n_points == 3  # consecutive repeat removed
    assert report.source == "polylines" and report.mm_per_px is None
    assert report.picture_size_mm == (10.0, 10.0)
    assert report.total_length_mm == pytest.approx(40.0 + 5 * math.sqrt(2) + 4 * math.sqrt(2))


@pytest.mark.parametrize(
    "polylines, match",
    [
        ([[[0, 0], [1, 0], [1, 1]], [[0, 0], [math.nan, 1], [2, 2]]], "polyline 1: point 1"),
        ([[[0, 0], [1, math.inf], [1, 1]]], "polyline 0: point 1 .* not a finite"),
        ([[[0, 0], [1, 0], [0, 0]]], "polyline 0: a closed polyline needs at least 3"),
        ([{"points": [[1, 1], [1, 1]], "closed": False}], "open polyline needs at least 2"),
        ([[[0, 0, 0], [1, 1, 1], [2, 0, 1]]], "polyline 0: .*shape \\(3, 3\\)"),
        ([[[0, 0], [1, 0], [1]]], "polyline 0: points must be a list of \\[x, y\\]"),
        ([{"pts": [[0, 0]]}], "polyline 0: a mapping needs 'points'"),
        ([{"points": [[0, 0], [1, 0]], "closed": "no"}], "'closed' must be true or false"),
        ([], "no polylines given"),
    ],
)
def test_invalid_polylines(polylines: list, match: str) -> None:
    with pytest.raises(InvalidContoursError, match=match):
        contours_from_polylines(polylines)


def test_polyline_limits_and_simplification() -> None:
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    circle = np.column_stack([50 * np.cos(t), 50 * np.sin(t)]).tolist()
    with pytest.raises(TooManyContoursError, match="2 polylines exceed the limit of 1"):
        contours_from_polylines([circle, circle], ExtractionOptions(max_contours=1))
    with pytest.raises(TooManyPointsError, match="200 contour points"):
        contours_from_polylines([circle], ExtractionOptions(max_points=150))
    simple, report = contours_from_polylines([circle], ExtractionOptions(simplify_tol_mm=0.5))
    assert report.total_points < 50
    assert max(distance_to_polyline(np.array(p), simple[0].points, True) for p in circle) <= 0.5


finite = st.one_of(st.floats(-1e3, 1e3, allow_nan=False), st.integers(-5, 5))
good_point = st.tuples(finite, finite).map(list)
bad_point = st.lists(
    st.one_of(finite, st.sampled_from([math.nan, math.inf, -math.inf, 1e300, "1", None])),
    min_size=0,
    max_size=3,
)
valid_points = st.lists(good_point, min_size=3, max_size=8)
mixed_points = st.lists(st.one_of(good_point, bad_point), max_size=8)
points = st.one_of(valid_points, valid_points, mixed_points)  # about half valid inputs
polyline = st.one_of(
    points,
    st.fixed_dictionaries({"points": points}, optional={"closed": st.booleans()}),
)


@settings(max_examples=200, deadline=None)
@given(st.lists(polyline, min_size=0, max_size=3), st.sampled_from([0.0, 0.3, 5.0]))
def test_polylines_property(polylines: list, tol: float) -> None:
    try:
        contours, report = contours_from_polylines(
            polylines, ExtractionOptions(simplify_tol_mm=tol)
        )
    except PlanningError:
        return
    assert report.found == report.kept + sum(report.dropped.values()) == len(polylines)
    for c in contours:
        assert isinstance(c, Contour)
        assert np.isfinite(c.points).all() and c.points.shape[1] == 2
        assert c.n_points >= (3 if c.closed else 2)
        assert (np.diff(c.points, axis=0) != 0).any(axis=1).all()
        if c.closed:
            assert (c.points[0] != c.points[-1]).any()
