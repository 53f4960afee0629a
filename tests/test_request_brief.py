"""The request brief of ``jobs/<id>/info`` (cell/request_brief.py) and how the store keeps it:
the picture payload left out and summarised, checked against independent counts (base64
decoding, the stored text itself) on the shipped sample pictures and generated contours."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cell.jobs import JobState
from cell.request_brief import request_brief
from cell.store import JobStore

SAMPLES = Path(__file__).resolve().parent.parent / "config" / "samples"


def _field_text_bytes(request: dict, field: str) -> int:
    """Bytes the field takes in the compact JSON text: the whole text minus the text without it
    and minus its key (``,"field":``), an independent count of its size."""
    without = {**request, "picture": {k: v for k, v in request["picture"].items() if k != field}}
    compact = {"separators": (",", ":")}
    key = f'"{field}":' + ("," if without["picture"] else "")  # and the comma that parts it from the rest
    return len(json.dumps(request, **compact)) - len(json.dumps(without, **compact)) - len(key)


@pytest.mark.parametrize("sample", sorted(p.name for p in SAMPLES.iterdir() if p.suffix in {".png", ".svg", ".dxf"}))
def test_a_picture_request_keeps_every_small_field_and_sizes_its_payload(sample: str) -> None:
    data = (SAMPLES / sample).read_bytes()
    text = base64.b64encode(data).decode().rstrip("=")  # padding is optional in a job
    request = {"id": "j", "picture": {"mode": "outline", "data_base64": text, "format": sample.rsplit(".", 1)[1]},
               "placement": {"width_mm": 80.0}, "priority": 3}
    brief = request_brief(request)
    assert brief["picture"]["omitted"] == {"data_base64": {
        "bytes": _field_text_bytes(request, "data_base64"), "picture_bytes": len(data)}}
    assert {k: v for k, v in brief["picture"].items() if k != "omitted"} == {"mode": "outline", "format": request["picture"]["format"]}
    assert {k: v for k, v in brief.items() if k != "picture"} == {k: v for k, v in request.items() if k != "picture"}
    assert "data_base64" in request["picture"]  # the request itself is left whole


def test_contours_are_counted_in_both_shapes() -> None:
    rng = np.random.default_rng(17)
    contours: list = []
    points = 0
    for _ in range(40):
        n = int(rng.integers(2, 60))
        points += n
        pts = rng.uniform(-100, 100, (n, 2)).round(3).tolist()
        contours.append(pts if rng.random() < 0.5 else {"points": pts, "closed": bool(rng.random() < 0.5)})
    request = {"id": "c", "picture": {"contours": contours}}
    assert request_brief(request)["picture"] == {"omitted": {"contours": {
        "bytes": _field_text_bytes(request, "contours"), "contours": 40, "points": points}}}


@pytest.mark.parametrize("request_doc", [
    {"picture": "not an object"},
    {"picture": {"format": "png"}},
    {"placement": {"width_mm": 5}},
    {"picture": {"contours": 7, "data_base64": ["x"]}},
    {"picture": {"contours": [1, {"points": "x"}, [[0, 0]]]}},
])
def test_refused_documents_of_any_shape_are_briefed_without_failing(request_doc: dict) -> None:
    brief = request_brief(request_doc)
    picture = request_doc.get("picture")
    if not isinstance(picture, dict) or not {"contours", "data_base64"} & set(picture):
        assert brief is request_doc
    else:
        omitted = brief["picture"]["omitted"]
        assert set(omitted) == {"contours", "data_base64"} & set(picture)
        assert all(set(v) <= {"bytes", "contours", "points"} for v in omitted.values())
        if isinstance(picture["contours"], list):
            assert omitted["contours"]["points"] == 1  # only the last item is a point list


def test_the_store_keeps_the_brief_and_serves_the_whole_request_as_text(tmp_path: Path) -> None:
    logo = base64.b64encode((SAMPLES / "logo.png").read_bytes()).decode()
    request = {"id": "logo", "picture": {"format": "png", "data_base64": logo}}
    refused = {"id": "bad", "picture": {"contours": [[[0, 0], [math.nan, 1.0]]]}, "speed": math.inf}
    store = JobStore(tmp_path)
    try:
        store.insert("logo", request)
        store.insert("bad", refused, state=JobState.FAILED, error={"error": "invalid_job", "message": "m"})
        record, events = store.get_brief_with_events("logo")
        assert record.request == request_brief(request) and [e["state"] for e in events] == ["queued"]
        assert json.loads(store.request_text("logo")) == request
        # a refused document's NaN and infinity are stored as null: the text is standard JSON
        text = store.request_text("bad")
        assert json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard {c}")) == {
            "id": "bad", "picture": {"contours": [[[0, 0], [None, 1.0]]]}, "speed": None}
        assert store.get_brief_with_events("bad")[0].request["picture"]["omitted"]["contours"]["points"] == 2
        assert store.get_brief_with_events("nope") is None and store.request_text("nope") is None
        assert store.exists("logo") and not store.exists("nope")
        store.transition("logo", JobState.CANCELLED)
        assert store.prune_step(finished_before=1e12, max_rows=10, max_bytes=1 << 30).count == 2
        assert store.request_text("logo") is None and store.get_brief_with_events("logo")[0].request is None
    finally:
        store.close()
