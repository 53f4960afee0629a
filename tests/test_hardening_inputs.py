"""Hostile and broken input, property-based (hypothesis): every case ends in a specific error or a
valid result, never an unhandled exception or a hang (each test has a timeout).

- the submission path (:class:`cell.intake.Intake` on a real store): random bytes, random
  JSON-ish documents, jobs with random field values (NaN/inf, huge numbers, wrong types);
- the picture decoder: random bytes, every truncation of the sample logo as PNG and JPEG, PNG
  headers claiming extreme sizes;
- the contour stage on self-intersecting, degenerate and duplicate-point polylines;
- the whole planner on small random polylines: a PlanningError, or a plan that the driver's
  independent pre-send check (drivers/guard.py) accepts setpoint by setpoint when it passed
  validation.

The driver's reply/stream parser is covered by tests/test_driver_framing.py (random splits,
garbage, truncated and oversized objects).
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import pydantic
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from cell.board import JobBoard
from cell.robot import load_cell_robot
from cell.intake import Intake, Refusal
from cell.jobs import ErrorCode, JobSpec, JobState
from cell.plan_request import plan_request
from cell.settings import PlanningSection
from cell.store import JobStore
from drivers.guard import SetpointGuard
from planning.contours import ExtractionOptions, contours_from_polylines
from planning.errors import PlanningError
from planning.picture import load_grey
from planning.pipeline import plan
from support_daemon import KEYS, ROBOT

ROOT = Path(__file__).resolve().parents[1]
LOGO_PNG = (ROOT / "config" / "samples" / "logo.png").read_bytes()
LOGO_JPEG = bytes(cv2.imencode(".jpg", cv2.imdecode(np.frombuffer(LOGO_PNG, np.uint8), cv2.IMREAD_COLOR))[1])
MAX_CONTOURS, MAX_POINTS = 20, 200
SUBMISSION_CODES = {ErrorCode.INVALID_JSON.value, ErrorCode.INVALID_JOB.value, ErrorCode.PAYLOAD_TOO_LARGE.value,
                    ErrorCode.TOO_MANY_CONTOURS.value, ErrorCode.TOO_MANY_POINTS.value}
FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

pytestmark = pytest.mark.timeout(120)


class _Quiet:
    def publish(self, key: str, doc: dict[str, Any]) -> None:
        """Nothing is published in these tests."""


@pytest.fixture(scope="module")
def intake(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Intake]:
    """The daemon's intake on a real store, small limits so that the size checks are reached."""
    store = JobStore(tmp_path_factory.mktemp("intake"))
    yield Intake(JobBoard(store, _Quiet(), KEYS), 20_000, 10**9, MAX_CONTOURS, MAX_POINTS)
    store.close()


def _accounted(intake: Intake, payload: bytes) -> None:
    outcome = intake.submit(payload)
    event(outcome.code.value if isinstance(outcome, Refusal) else (outcome.error or {}).get("error", "queued"))
    if isinstance(outcome, Refusal):
        assert outcome.code is ErrorCode.DUPLICATE_ID
        return
    if outcome.state is JobState.QUEUED:
        spec = JobSpec.model_validate(outcome.request)  # what the planner will be given
        assert all(math.isfinite(v) for v in _numbers(outcome.request))
        try:
            plan_request(spec, PlanningSection(), ROBOT)
        except PlanningError:
            pass  # e.g. invalid_placement: the job fails with that code in the planner
        return
    assert outcome.state is JobState.FAILED
    assert outcome.error is not None and outcome.error["error"] in SUBMISSION_CODES, outcome.error
    if outcome.error["error"] == ErrorCode.INVALID_JOB.value:
        assert outcome.error["details"]
        json.dumps(outcome.error, allow_nan=True)  # the details are JSON-ready


def _numbers(doc: Any) -> Iterator[float]:
    if isinstance(doc, bool):
        return
    if isinstance(doc, (int, float)):
        yield float(doc)
    elif isinstance(doc, dict):
        for v in doc.values():
            yield from _numbers(v)
    elif isinstance(doc, list):
        for v in doc:
            yield from _numbers(v)


json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**70), 2**70), st.text(max_size=8),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -1e308, 5e-324, 2**53 + 1]),
)
json_doc = st.recursive(
    json_leaf,
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=20,
)
number = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-(2**64), 2**64), st.sampled_from([0, -1, 1e300]),
)
anything = st.one_of(number, json_leaf, json_doc)
point = st.one_of(st.tuples(number, number).map(list), st.lists(anything, max_size=3))
contour = st.one_of(st.lists(point, max_size=8), st.fixed_dictionaries({"points": st.lists(point, max_size=8)},
                                                                         optional={"closed": anything}))
picture = st.one_of(
    st.fixed_dictionaries({"contours": st.lists(contour, max_size=4)}),
    st.fixed_dictionaries({"contours": st.lists(st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20)).map(list),
                                                         min_size=3, max_size=80), min_size=1, max_size=30)}),
    st.fixed_dictionaries({"format": st.sampled_from(["png", "jpeg", "gif", 1]), "data_base64": anything}),
    anything,
)
job_fields = {
    "id": st.one_of(st.text(max_size=70), anything),
    "placement": st.one_of(anything, st.fixed_dictionaries({}, optional={
        "width_mm": number, "mm_per_px": number, "origin_mm": point, "y_up": anything})),
    "drawing_speed_mm_s": number, "clearance_mm": number, "method": st.one_of(st.sampled_from(["aco", "ga", "x"]), anything),
    "seed": number, "start_mm": point, "return_to_start": anything, "dry_run": anything, "priority": number,
    "unknown": anything,
}
job_doc = st.fixed_dictionaries({"picture": picture}, optional=job_fields)
plausible = st.one_of(st.floats(-2e3, 2e3), st.integers(-5, 2000))
valid_contours = st.lists(st.lists(st.tuples(plausible, plausible).map(list), min_size=2, max_size=60),
                          min_size=1, max_size=25)
near_valid_job = st.fixed_dictionaries({"picture": st.fixed_dictionaries({"contours": valid_contours})}, optional={
    "drawing_speed_mm_s": plausible, "clearance_mm": plausible, "seed": plausible, "priority": plausible,
    "start_mm": st.tuples(plausible, plausible).map(list), "method": st.sampled_from(["aco", "ga", "greedy", "nope"]),
    "dry_run": st.booleans(), "return_to_start": st.booleans(),
})


@settings(FAST, max_examples=300)
@given(payload=st.binary(max_size=300))
def test_random_bytes_are_accounted_for(intake: Intake, payload: bytes) -> None:
    _accounted(intake, payload)


@settings(FAST, max_examples=300)
@given(doc=st.one_of(json_doc, job_doc, near_valid_job))
def test_random_documents_and_job_fields_are_accounted_for(intake: Intake, doc: Any) -> None:
    _accounted(intake, json.dumps(doc, allow_nan=True).encode())  # NaN / Infinity tokens included


def test_size_limits_of_a_contours_job_have_their_own_codes(intake: Intake) -> None:
    square = [[0, 0], [1, 0], [1, 1], [0, 1]]
    many = json.dumps({"picture": {"contours": [square] * (MAX_CONTOURS + 1)}}).encode()
    long = json.dumps({"picture": {"contours": [[[i * 0.1, (i % 2) * 0.1] for i in range(MAX_POINTS + 1)]]}}).encode()
    big = json.dumps({"picture": {"contours": [square]}, "id": "x" * 30_000}).encode()
    for payload, code in ((many, "too_many_contours"), (long, "too_many_points"), (big, "payload_too_large")):
        record = intake.submit(payload)
        assert not isinstance(record, Refusal) and record.state is JobState.FAILED
        assert record.error["error"] == code and record.request is None


# -- the picture decoder ------------------------------------------------------------------------


def _png_header(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk + struct.pack(">I", zlib.crc32(chunk))


def _decodes_or_specific_error(data: bytes, max_pixels: int = 40_000_000) -> None:
    try:
        grey = load_grey(data, max_pixels)
    except PlanningError as exc:
        event(exc.code)
        assert exc.code in {"unreadable_picture", "empty_picture", "picture_too_large"}, exc.code
        return
    event("decoded")
    assert grey.dtype == np.uint8 and grey.ndim == 2 and grey.size <= max_pixels


@settings(FAST, max_examples=200)
@given(data=st.one_of(st.binary(max_size=400), st.binary(max_size=64).map(lambda b: b"\x89PNG\r\n\x1a\n" + b),
                      st.binary(max_size=64).map(lambda b: b"\xff\xd8\xff" + b)))
def test_random_bytes_as_a_picture(data: bytes) -> None:
    _decodes_or_specific_error(data)


@settings(FAST, max_examples=150)
@given(source=st.sampled_from([LOGO_PNG, LOGO_JPEG]), cut=st.floats(0, 1), flip=st.integers(0, 2**16))
def test_truncated_or_damaged_sample_logo(source: bytes, cut: float, flip: int) -> None:
    data = bytearray(source[: int(len(source) * cut)])
    if data and flip % 3 == 0:
        data[flip % len(data)] ^= 0xFF  # one damaged byte as well
    _decodes_or_specific_error(bytes(data))


@settings(FAST, max_examples=100)
@given(width=st.integers(0, 2**32 - 1), height=st.integers(0, 2**32 - 1), tail=st.binary(max_size=32))
def test_png_headers_claiming_extreme_sizes(width: int, height: int, tail: bytes) -> None:
    _decodes_or_specific_error(_png_header(width, height) + tail, max_pixels=1_000_000)


# -- the contour stage and the whole planner -------------------------------------------------------

coordinate = st.floats(-30, 30, allow_nan=False).map(lambda v: round(v, 1))
small_point = st.tuples(coordinate, coordinate).map(list)


@st.composite
def awkward_polyline(draw: st.DrawFn) -> list[list[float]]:
    """Self-intersecting (bow ties, stars), degenerate (collinear, one point) or with repeats."""
    kind = draw(st.sampled_from(["random", "bowtie", "collinear", "repeats", "star"]))
    if kind == "bowtie":
        a = draw(st.floats(1, 20))
        return [[-a, -a], [a, a], [a, -a], [-a, a]]
    if kind == "collinear":
        return [[x, 2 * x] for x in draw(st.lists(coordinate, min_size=1, max_size=6))]
    if kind == "repeats":
        p = draw(small_point)
        return [p] * draw(st.integers(1, 5)) + draw(st.lists(small_point, max_size=3)) + [p]
    if kind == "star":
        r = draw(st.floats(2, 20))
        return [[r * math.cos(4 * math.pi * k / 5), r * math.sin(4 * math.pi * k / 5)] for k in range(5)]
    return draw(st.lists(small_point, min_size=0, max_size=8))


@settings(FAST, max_examples=200)
@given(polylines=st.lists(awkward_polyline(), min_size=1, max_size=4), tol=st.sampled_from([0.0, 0.5]))
def test_awkward_contours(polylines: list[list[list[float]]], tol: float) -> None:
    try:
        contours, _ = contours_from_polylines(polylines, ExtractionOptions(simplify_tol_mm=tol))
    except PlanningError as exc:
        assert exc.code in {"invalid_contours", "no_contours", "too_many_contours", "too_many_points"}, exc.code
        return
    for c in contours:
        assert np.isfinite(c.points).all() and c.n_points >= (3 if c.closed else 2)


LIMITS = load_cell_robot(ROBOT)[1]


@settings(FAST, max_examples=25)
@given(polylines=st.lists(awkward_polyline(), min_size=1, max_size=2), offset=st.sampled_from([0.0, 150.0, 5000.0]),
       speed=st.sampled_from([20.0, 200.0, 1000.0]))
def test_whole_planner_on_small_random_polylines(polylines: list[list[list[float]]], offset: float, speed: float) -> None:
    doc = {"picture": {"contours": [[[x + offset, y] for x, y in p] for p in polylines]}, "drawing_speed_mm_s": speed,
           "method": "greedy"}
    try:
        result = plan(plan_request(JobSpec.model_validate(doc), PlanningSection(), ROBOT))
    except PlanningError as exc:
        event(exc.code)
        assert exc.code and exc.code != "planning_error"
        return
    except pydantic.ValidationError:  # the document itself is invalid (e.g. a one-point contour)
        event("document refused")
        return
    # the planner refuses what it cannot draw safely (codes above): what it plans passes the gate
    assert result.validation.passed, dict(result.validation.failure_counts)
    q = np.asarray(result.trajectory.q, dtype=float)
    guard = SetpointGuard(LIMITS, result.trajectory.period_s)
    for i in range(len(q)):
        assert guard.check(i, q[i], q[max(i - 1, 0)]) is None, i
