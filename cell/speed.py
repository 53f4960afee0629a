"""The live speed override of the running job: ``jobs/<id>/speed`` (docs/zenoh-api.md).

A query carries the speed as a percentage of the planned speed, 10-100, in its payload
(``{"percent": 50}``) or its parameters (``percent=50``). The running job's stream process ramps
to it (drivers/time_scale.py); its progress then reports ``speed`` and an ETA at that speed.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

from cell.jobs import ErrorCode, JobState
from cell.store import JobStore

MIN_PERCENT = 10.0
MAX_PERCENT = 100.0


def requested_percent(payload: bytes, parameters: dict[str, str]) -> float:
    """The percentage asked for; raises ValueError with what is wrong."""
    if payload.strip():
        try:
            doc = json.loads(payload)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"the payload is not JSON: {exc}") from None
        if not isinstance(doc, dict) or "percent" not in doc:
            raise ValueError('the payload must be {"percent": <10-100>}')
        value: Any = doc["percent"]
    elif "percent" in parameters:
        value = parameters["percent"]
    else:
        raise ValueError('give the speed as {"percent": <10-100>} or the parameter percent=<10-100>')
    try:
        percent = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"percent must be a number, got {value!r}") from None
    if isinstance(value, bool) or not MIN_PERCENT <= percent <= MAX_PERCENT:
        raise ValueError(f"percent must be within {MIN_PERCENT:g}-{MAX_PERCENT:g}, got {value!r}")
    return percent


def speed_override(
    store: JobStore, set_speed: Callable[[str, float], bool], job_id: str, payload: bytes, parameters: dict[str, str]
) -> dict[str, Any]:
    """Apply a speed query to job ``job_id`` with ``set_speed(job_id, fraction)``; the reply."""
    record = store.get(job_id)
    if record is None:
        return {"error": ErrorCode.UNKNOWN_JOB.value, "details": f"no job {job_id!r}", "id": job_id}
    try:
        percent = requested_percent(payload, parameters)
    except ValueError as exc:
        return {"error": ErrorCode.INVALID_SPEED.value, "details": str(exc), "id": job_id}
    if record.state is not JobState.RUNNING or not set_speed(job_id, percent / 100.0):
        return {"error": ErrorCode.NOT_RUNNING.value, "details": f"job is {record.state.value}, not streaming its plan",
                "id": job_id, "state": record.state.value}
    return {"id": job_id, "state": JobState.RUNNING.value, "percent": percent}
