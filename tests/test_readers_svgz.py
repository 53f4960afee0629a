"""Compressed SVG (.svgz): the same contours as the plain SVG, a gzip bomb stopped while it
inflates, broken or foreign gzip refused with its code, and fuzzed gzip ending only in contours or
a PlanningError."""

from __future__ import annotations

import gzip
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planning.contours import ExtractionOptions
from planning.errors import DecompressedTooLargeError, PlanningError, UnreadablePictureError
from planning.placement import Placement
from planning.readers.dispatch import contours_from_drawing, sniff_format
from planning.readers.options import DrawingOptions
from planning.readers.svgz import MAX_SVGZ_BYTES, inflate_svgz
from support_drawings import png, svg

DOC = DrawingOptions(scale="document")
DRAWING = svg('<path d="M10 10 C 40 0 60 100 90 90" fill="none" stroke="black"/><circle cx="50" cy="50" r="20"/>')


def read(data: bytes):
    return contours_from_drawing(data, Placement(), ExtractionOptions(), DOC)


def test_svgz_draws_exactly_what_the_plain_svg_draws() -> None:
    plain, _ = read(DRAWING)
    packed, _ = read(gzip.compress(DRAWING))
    assert sniff_format(gzip.compress(DRAWING)) == "svg"
    assert len(packed) == len(plain) == 2
    for a, b in zip(plain, packed):
        assert a.closed == b.closed
        np.testing.assert_array_equal(a.points, b.points)


def test_concatenated_gzip_members_inflate_as_one_document() -> None:
    half = len(DRAWING) // 2
    assert inflate_svgz(gzip.compress(DRAWING[:half]) + gzip.compress(DRAWING[half:])) == DRAWING


def _bomb(inflated_bytes: int) -> bytes:
    """An SVG head followed by ``inflated_bytes`` of spaces, compressed (about 1000:1)."""
    packer = zlib.compressobj(9, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
    parts = [packer.compress(b'<svg xmlns="http://www.w3.org/2000/svg">')]
    block = b" " * 1_000_000
    for _ in range(inflated_bytes // len(block)):
        parts.append(packer.compress(block))
    parts.append(packer.compress(b"</svg>") + packer.flush())
    return b"".join(parts)


def test_a_gzip_bomb_is_refused_while_inflating() -> None:
    bomb = _bomb(MAX_SVGZ_BYTES + 2_000_000)
    assert len(bomb) < MAX_SVGZ_BYTES // 100
    with pytest.raises(DecompressedTooLargeError) as info:
        read(bomb)
    assert info.value.code == "decompressed_too_large"


def test_inflation_never_produces_more_than_the_budget() -> None:
    budget = 10_000
    with pytest.raises(DecompressedTooLargeError):
        inflate_svgz(gzip.compress(b"x" * (budget + 1)), max_bytes=budget)
    assert inflate_svgz(gzip.compress(b"x" * budget), max_bytes=budget) == b"x" * budget


@pytest.mark.parametrize(
    "data, words",
    [
        (gzip.compress(DRAWING)[:-9], "truncated"),
        (gzip.compress(DRAWING)[:30] + b"\x00garbage" + gzip.compress(DRAWING)[38:], "corrupt"),
        (gzip.compress(DRAWING) + b"trailing", "trailing garbage"),
        (gzip.compress(png(np.pad(np.ones((8, 8), bool), 4))), "must hold an SVG"),
        (gzip.compress(b""), "must hold an SVG"),
    ],
    ids=["truncated", "corrupt", "trailing", "png-inside", "empty-inside"],
)
def test_broken_or_foreign_gzip_is_unreadable(data: bytes, words: str) -> None:
    with pytest.raises(UnreadablePictureError, match=words) as info:
        read(data)
    assert info.value.code == "unreadable_picture"


def test_zero_padding_after_the_last_member_is_accepted() -> None:
    assert inflate_svgz(gzip.compress(DRAWING) + b"\x00" * 16) == DRAWING


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=400), st.integers(min_value=0, max_value=len(gzip.compress(DRAWING))))
def test_fuzzed_gzip_ends_in_contours_or_a_planning_error(noise: bytes, cut: int) -> None:
    packed = gzip.compress(DRAWING)
    data = packed[:cut] + noise + packed[cut + len(noise):]
    try:
        contours, _ = read(b"\x1f\x8b" + data[2:])
    except PlanningError:
        return
    assert all(np.isfinite(c.points).all() for c in contours)
