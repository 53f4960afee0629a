"""A job's request without its heavy payload: what ``jobs/<id>/info`` shows of it.

The payload of a picture job is its picture: ``picture.data_base64`` (a PNG, JPEG, SVG or DXF,
base64: megabytes) or ``picture.contours`` (every point of every contour). The brief keeps every
other field as it is and puts, in the payload's place, ``picture.omitted``: for each field left
out, ``{"bytes": <size of its compact JSON text>}`` plus ``picture_bytes`` (the decoded picture's
size) for ``data_base64``, or ``contours`` and ``points`` (counts) for ``contours``. The whole
request stays on ``jobs/<id>/request`` (docs/zenoh-api.md).

The brief is made once, when the job is stored (:meth:`cell.store.JobStore.insert`), so a query
never decodes the payload. Submissions refused as invalid keep their document as sent, so any
shape is accepted here.
"""

from __future__ import annotations

import json
from typing import Any

#: The picture fields left out of the brief.
PAYLOAD_FIELDS = ("data_base64", "contours")


def _json_bytes(value: Any) -> int:
    """Size of ``value`` as compact JSON text (as the store writes it), bytes."""
    return len(json.dumps(value, separators=(",", ":")).encode())


def _decoded_bytes(text: str) -> int:
    """Bytes a base64 text decodes to (padding optional, as the job schema accepts)."""
    stripped = text.rstrip("=")
    return len(stripped) * 3 // 4


def _points(contour: Any) -> int:
    """Points of one contour item: a bare point list or ``{"points": [...]}``; 0 for other shapes."""
    points = contour.get("points") if isinstance(contour, dict) else contour
    return len(points) if isinstance(points, list) else 0


def _summary(field: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {"bytes": _json_bytes(value)}
    if field == "data_base64" and isinstance(value, str):
        out["picture_bytes"] = _decoded_bytes(value)
    elif field == "contours" and isinstance(value, list):
        out["contours"] = len(value)
        out["points"] = sum(_points(c) for c in value)
    return out


def request_brief(request: dict[str, Any]) -> dict[str, Any]:
    """``request`` with its picture's :data:`PAYLOAD_FIELDS` replaced by ``picture.omitted``
    (see the module doc); a request without them is returned as it is."""
    picture = request.get("picture")
    if not isinstance(picture, dict) or not any(f in picture for f in PAYLOAD_FIELDS):
        return request
    light = {k: v for k, v in picture.items() if k not in PAYLOAD_FIELDS}
    light["omitted"] = {f: _summary(f, picture[f]) for f in PAYLOAD_FIELDS if f in picture}
    return {**request, "picture": light}
