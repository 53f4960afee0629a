"""The job model: what is accepted, what is refused, the schema."""

from __future__ import annotations

import base64

import pytest
from pydantic import ValidationError

from cell.jobs import JobSpec, job_schema

SQUARE = [[0, 0], [20, 0], [20, 20], [0, 20]]


def test_minimal_raster_and_contour_jobs():
    png = JobSpec.model_validate({"picture": {"format": "png", "data_base64": base64.b64encode(b"xyz").decode()}})
    assert png.picture.data() == b"xyz" and png.id is None and png.priority == 0 and not png.dry_run
    job = JobSpec.model_validate({"id": "a.b-c_1", "picture": {"contours": [SQUARE, {"points": SQUARE, "closed": False}]}})
    assert job.picture.polylines()[0]["closed"] is True
    assert job.picture.polylines()[1] == {"points": [[float(x), float(y)] for x, y in SQUARE], "closed": False}


@pytest.mark.parametrize(
    "doc",
    [
        {},
        {"picture": {"contours": []}},
        {"picture": {"contours": [SQUARE]}, "speed": 3},
        {"picture": {"format": "gif", "data_base64": "AAAA"}},
        {"picture": {"format": "png", "data_base64": "not base64!"}},
        {"picture": {"contours": [SQUARE]}, "id": "has space"},
        {"picture": {"contours": [SQUARE]}, "id": "x" * 65},
        {"picture": {"contours": [SQUARE]}, "drawing_speed_mm_s": 0},
        {"picture": {"contours": [SQUARE]}, "method": "simulated-annealing"},
        {"picture": {"contours": [SQUARE]}, "placement": {"width_mm": 100, "mm_per_px": 0.1}},
        {"picture": {"contours": [[[0, float("nan")], [1, 1]]]}},
    ],
)
def test_malformed_jobs_are_refused(doc):
    with pytest.raises(ValidationError):
        JobSpec.model_validate(doc)


def test_schema_is_json_schema_of_the_job():
    schema = job_schema()
    assert schema["title"] == "tracecell job"
    assert "picture" in schema["required"]
    assert schema["additionalProperties"] is False
    assert set(schema["properties"]) >= {"id", "picture", "placement", "priority", "dry_run", "method", "seed"}
