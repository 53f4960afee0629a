"""Submissions: payload bytes -> a stored job (queued, or failed with the reason) or a refusal.

Rules (documented in docs/zenoh-api.md):

- A payload over ``jobs.max_payload_bytes``, one that is not JSON, or a job failing validation
  becomes a stored job in state ``failed`` with error ``payload_too_large`` / ``invalid_json`` /
  ``invalid_job`` (``details``: pydantic's error list). Its id is the client's if the payload
  carried a valid, unused ``id``, else a fresh one. So every submission is accounted for.
- A contours job over ``planning.max_contours`` / ``planning.max_points`` becomes a failed job
  with ``too_many_contours`` / ``too_many_points`` (its request is not stored), before planning.
- Refused without storing (reply / ``jobs/rejected`` publication only): ``duplicate_id`` (the id
  belongs to another job), ``queue_full``, ``shutting_down``, ``storage_error`` (the database
  cannot be written: disk full, read-only).
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from cell.board import JobBoard
from cell.jobs import JOB_ID_PATTERN, ContourPicture, ErrorCode, JobSpec, JobState, new_job_id
from cell.store import DuplicateJobError, JobRecord, StorageError

log = logging.getLogger(__name__)

_ID = re.compile(JOB_ID_PATTERN)


@dataclass(frozen=True)
class Refusal:
    """A submission that did not become a job."""

    code: ErrorCode
    message: str
    job_id: str | None = None

    def to_reply(self) -> dict[str, Any]:
        """``{"error", "details", "id"?}``."""
        out: dict[str, Any] = {"error": self.code.value, "details": self.message}
        if self.job_id is not None:
            out["id"] = self.job_id
        return out


def reply_for(record: JobRecord) -> dict[str, Any]:
    """The submit reply for a stored job: ``{"id", "state"}``, plus ``error``/``details`` if it failed."""
    out: dict[str, Any] = {"id": record.id, "state": record.state.value}
    if record.error is not None:
        out["error"] = record.error["error"]
        out["details"] = record.error.get("details", record.error.get("message"))
    return out


def _claimed_id(payload: bytes) -> str | None:
    """The job id a payload names (a JSON object's ``id`` of the valid form), else None."""
    try:
        return _candidate_id(json.loads(payload))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None


def _candidate_id(doc: Any) -> str | None:
    value = doc.get("id") if isinstance(doc, dict) else None
    return value if isinstance(value, str) and _ID.match(value) else None


class Intake:
    """Validates and stores submissions.

    :param board: where jobs are stored and announced.
    :param max_payload_bytes: larger payloads are refused before parsing, bytes.
    :param max_queued: most jobs waiting (queued) at once.
    :param max_contours: most contours in a contours job (``too_many_contours``).
    :param max_points: most points over all contours of a contours job (``too_many_points``).
    """

    def __init__(
        self, board: JobBoard, max_payload_bytes: int, max_queued: int, max_contours: int, max_points: int
    ) -> None:
        self.board = board
        self.max_payload_bytes = max_payload_bytes
        self.max_queued = max_queued
        self.max_contours = max_contours
        self.max_points = max_points
        self.accepting = True

    def submit(self, payload: bytes) -> JobRecord | Refusal:
        """Store the job (queued or failed) and announce it, or refuse it.

        A store that cannot be written (disk full, read-only) refuses with ``storage_error``; any
        other exception is a bug, refused with ``internal_error`` (its traceback in the log), so
        that a sender always hears of its submission (a put's refusal is published).
        """
        try:
            return self._submit(payload)
        except StorageError as exc:
            log.error("submission refused: %s", exc)
            return Refusal(ErrorCode.STORAGE_ERROR, f"the job database cannot be written: {exc}", _claimed_id(payload))
        except Exception:
            log.exception("a submission failed inside the daemon")
            return Refusal(
                ErrorCode.INTERNAL_ERROR,
                "the daemon failed on this submission (a bug; its log has the traceback); "
                "jobs/<id>/info tells whether it was stored",
                _claimed_id(payload),
            )

    def _submit(self, payload: bytes) -> JobRecord | Refusal:
        if not self.accepting:
            return Refusal(ErrorCode.SHUTTING_DOWN, "the daemon is shutting down; submit again later")
        if len(payload) > self.max_payload_bytes:
            return self._failed(
                new_job_id(), None, ErrorCode.PAYLOAD_TOO_LARGE,
                f"payload is {len(payload)} bytes, the limit is {self.max_payload_bytes}",
            )
        try:
            doc = json.loads(payload)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            return self._failed(new_job_id(), None, ErrorCode.INVALID_JSON, f"payload is not JSON: {exc}")
        job_id = _candidate_id(doc) or new_job_id()
        try:
            spec = JobSpec.model_validate(doc)
        except ValidationError as exc:
            details = exc.errors(include_url=False, include_input=False, include_context=False)
            return self._failed(job_id, doc if isinstance(doc, dict) else None, ErrorCode.INVALID_JOB, "the job is invalid", details)
        if isinstance(spec.picture, ContourPicture):
            too_big = spec.picture.size_error(self.max_contours, self.max_points)
            if too_big is not None:
                return self._failed(job_id, None, *too_big)
        if self.board.store.count(JobState.QUEUED) >= self.max_queued:
            return Refusal(ErrorCode.QUEUE_FULL, f"{self.max_queued} jobs are already queued", spec.id)
        request = spec.model_dump(mode="json", exclude_none=True)
        request["id"] = job_id
        try:
            record = self.board.store.insert(job_id, request, priority=spec.priority, dry_run=spec.dry_run)
        except DuplicateJobError as exc:
            return Refusal(ErrorCode.DUPLICATE_ID, str(exc), job_id)
        self.board.announce(record)
        return record

    def _failed(
        self, job_id: str, request: dict[str, Any] | None, code: ErrorCode, message: str, details: Any = None
    ) -> JobRecord | Refusal:
        error: dict[str, Any] = {"error": code.value, "message": message}
        if details is not None:
            error["details"] = details
        try:
            record = self.board.store.insert(job_id, request, state=JobState.FAILED, error=error)
        except DuplicateJobError as exc:
            return Refusal(ErrorCode.DUPLICATE_ID, str(exc), job_id)
        self.board.announce(record)
        return record
