"""The dashboard's HTTP side (aiohttp): pages, JSON snapshots, Server-Sent Events, operator actions.

Routes (``{cell}`` a cell id, ``{job}`` a job id):

| route | what |
|---|---|
| ``GET /`` | the fleet page (every cell, its state and current job) |
| ``GET /cell/{cell}`` | a cell's page: state, queue, the running job drawn on the work plane |
| ``GET /cell/{cell}/job/{job}`` | a job's page: its record, plan report and plots |
| ``GET /api/session`` | ``{"role", "csrf"}``: what this dashboard may do, the token mutating calls carry |
| ``GET /api/fleet``, ``GET /api/cell/{cell}`` | the live documents (:class:`cell.dashboard.fleet.Fleet`) |
| ``GET /api/events/fleet``, ``GET /api/events/cell/{cell}`` | the same as Server-Sent Events (``data:`` JSON per change, at most every :data:`MIN_PUSH_S`, at least every :data:`TICK_S`) |
| ``GET /api/cell/{cell}/jobs/{job}/plan``, ``.../info`` | the job's plan report (no trajectory), its record |
| ``POST /api/cell/{cell}/submit`` | operator: multipart form, ``picture`` file + placement, speed, method |
| ``POST /api/cell/{cell}/jobs/{job}/cancel`` | operator: cancel the job |
| ``POST /api/cell/{cell}/jobs/{job}/speed`` | operator: JSON ``{"percent": 10-100}``, the running job's speed override |

Mutating calls need the operator role (``--operator``), the ``X-Tracecell-CSRF`` header with the
session's token and, when the browser sends one, an ``Origin`` equal to the page's own: a page of
another site can neither read the token nor send the header without a CORS pre-flight, which this
server never grants. The Zenoh router's access control stays the real gate (docs/security.md).
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
from pathlib import Path
from typing import Any

from aiohttp import web

from cell.dashboard.fleet import Fleet

log = logging.getLogger(__name__)

STATIC = Path(__file__).with_name("static")
MIN_PUSH_S = 0.1
"""Shortest time between two events of one stream, s."""
TICK_S = 1.0
"""Longest time between two events of one stream, s: ages (heartbeat, queue) advance on the page,
and proxies do not drop the idle stream."""
MAX_UPLOAD_BYTES = 32 * 1024 * 1024
"""Largest request body (a picture upload), bytes; the daemon applies its own ``jobs.max_payload_bytes``."""
CSRF_HEADER = "X-Tracecell-CSRF"
FLEET_KEY = web.AppKey("fleet", Fleet)
CHANGES_KEY = web.AppKey("changes", object)
SETTINGS_KEY = web.AppKey("settings", dict)


class Changes:
    """Wakes the event streams when the fleet changes (``notify`` is called on any thread)."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._event = asyncio.Event()
        self._pending = False

    def notify(self) -> None:
        """Schedule a wake-up on the loop (at most one pending)."""
        if not self._pending:
            self._pending = True
            self._loop.call_soon_threadsafe(self._fire)

    def _fire(self) -> None:
        self._pending = False
        event, self._event = self._event, asyncio.Event()
        event.set()

    async def wait(self, timeout_s: float) -> None:
        """Until the next change, or ``timeout_s``."""
        event = self._event
        try:
            await asyncio.wait_for(event.wait(), timeout_s)
        except TimeoutError:
            pass


def _page(name: str) -> web.FileResponse:
    return web.FileResponse(STATIC / name, headers={"Cache-Control": "no-cache"})


async def fleet_page(_request: web.Request) -> web.StreamResponse:
    return _page("fleet.html")


async def cell_page(_request: web.Request) -> web.StreamResponse:
    return _page("cell.html")


async def job_page(_request: web.Request) -> web.StreamResponse:
    return _page("job.html")


async def session_doc(request: web.Request) -> web.Response:
    settings = request.app[SETTINGS_KEY]
    return web.json_response({"role": settings["role"], "csrf": settings["csrf"], "prefix": request.app[FLEET_KEY].prefix})


async def fleet_doc(request: web.Request) -> web.Response:
    return web.json_response(request.app[FLEET_KEY].fleet())


async def cell_doc(request: web.Request) -> web.Response:
    doc = request.app[FLEET_KEY].cell(request.match_info["cell"])
    if doc is None:
        raise web.HTTPNotFound(text=json.dumps({"error": "unknown_cell"}), content_type="application/json")
    return web.json_response(doc)


async def _stream(request: web.Request, snapshot: Any) -> web.StreamResponse:
    """An SSE stream of ``snapshot()`` documents, one per change (throttled)."""
    changes: Changes = request.app[CHANGES_KEY]  # type: ignore[assignment]
    response = web.StreamResponse(headers={"Content-Type": "text/event-stream", "Cache-Control": "no-cache",
                                           "X-Accel-Buffering": "no"})
    await response.prepare(request)
    try:
        while True:
            doc = snapshot()
            await response.write(b"data: " + json.dumps(doc, separators=(",", ":")).encode() + b"\n\n")
            await asyncio.sleep(MIN_PUSH_S)
            await changes.wait(TICK_S)
    except ConnectionResetError:  # the page was closed
        pass
    return response


async def fleet_events(request: web.Request) -> web.StreamResponse:
    fleet = request.app[FLEET_KEY]
    return await _stream(request, fleet.fleet)


async def cell_events(request: web.Request) -> web.StreamResponse:
    """The cell's document plus the running job's new joint samples (``trail``: rad; ``trail_reset``
    when they start over for another job)."""
    fleet, cell_id = request.app[FLEET_KEY], request.match_info["cell"]
    sent = {"job": None, "count": 0}

    def snapshot() -> dict[str, Any]:
        doc = fleet.cell(cell_id) or {"cell": cell_id, "unknown": True}
        job, points = fleet.trail(cell_id, 0 if doc.get("trail_job") != sent["job"] else sent["count"])
        if job != sent["job"]:
            sent["job"], sent["count"] = job, 0
            doc["trail_reset"] = True
        sent["count"] += len(points)
        doc["trail"] = points
        return doc

    return await _stream(request, snapshot)


async def _query(request: web.Request, leaf: str, payload: str | None = None) -> dict[str, Any]:
    fleet = request.app[FLEET_KEY]
    key = fleet.key(request.match_info["cell"], leaf)
    return await asyncio.get_running_loop().run_in_executor(None, fleet.query, key, payload)


async def job_plan(request: web.Request) -> web.Response:
    fleet = request.app[FLEET_KEY]
    plan = await asyncio.get_running_loop().run_in_executor(
        None, fleet.plan, request.match_info["cell"], request.match_info["job"])
    return web.json_response({"id": request.match_info["job"], "plan": plan})


async def job_info(request: web.Request) -> web.Response:
    return web.json_response(await _query(request, f"jobs/{request.match_info['job']}/info"))


def _check_mutation(request: web.Request) -> None:
    """Operator role, the CSRF token, a same-origin ``Origin``; else 403 with the reason."""
    settings = request.app[SETTINGS_KEY]

    def refuse(reason: str) -> web.HTTPForbidden:
        log.warning("refused %s %s: %s", request.method, request.path, reason)
        return web.HTTPForbidden(text=json.dumps({"error": "forbidden", "details": reason}), content_type="application/json")

    if settings["role"] != "operator":
        raise refuse("this dashboard runs as a viewer (start it with --operator and operator credentials)")
    if not secrets.compare_digest(request.headers.get(CSRF_HEADER, ""), settings["csrf"]):
        raise refuse(f"missing or wrong {CSRF_HEADER} header")
    origin = request.headers.get("Origin")
    if origin is not None and origin != f"{request.scheme}://{request.host}":
        raise refuse(f"cross-site request from {origin}")


async def _job_from_form(request: web.Request) -> dict[str, Any]:
    """The job document of the submit form: ``picture`` (file), ``width_mm``, ``origin_x_mm``,
    ``origin_y_mm``, ``drawing_speed_mm_s``, ``clearance_mm``, ``method``, ``mode``, ``id``,
    ``dry_run``; raises HTTPBadRequest."""
    from cell.drawing_args import picture_document

    form = await request.post()
    upload = form.get("picture")
    if not isinstance(upload, web.FileField):
        raise web.HTTPBadRequest(text=json.dumps({"error": "no_picture", "details": "choose a picture or drawing file"}),
                                 content_type="application/json")
    fields = {k: str(form[k]) for k in ("mode",) if form.get(k)}
    try:
        job: dict[str, Any] = {"picture": picture_document(upload.file.read(), fields)}
        placement: dict[str, Any] = {}
        if form.get("width_mm"):
            placement["width_mm"] = float(str(form["width_mm"]))
        if form.get("origin_x_mm") or form.get("origin_y_mm"):
            placement["origin_mm"] = [float(str(form.get("origin_x_mm") or 0)), float(str(form.get("origin_y_mm") or 0))]
        if placement:
            job["placement"] = placement
        for key in ("drawing_speed_mm_s", "clearance_mm"):
            if form.get(key):
                job[key] = float(str(form[key]))
    except ValueError as exc:
        raise web.HTTPBadRequest(text=json.dumps({"error": "invalid_form", "details": str(exc)}),
                                 content_type="application/json") from exc
    for key in ("method", "id"):
        if form.get(key):
            job[key] = str(form[key])
    if form.get("dry_run"):
        job["dry_run"] = True
    return job


async def submit(request: web.Request) -> web.Response:
    _check_mutation(request)
    job = await _job_from_form(request)
    reply = await _query(request, "jobs/submit", json.dumps(job))
    log.info("submitted to %s: %s", request.match_info["cell"], {k: reply.get(k) for k in ("id", "state", "error")})
    return web.json_response(reply, status=200 if reply.get("state") == "queued" else 422)


async def cancel(request: web.Request) -> web.Response:
    _check_mutation(request)
    reply = await _query(request, f"jobs/{request.match_info['job']}/cancel")
    return web.json_response(reply, status=422 if "error" in reply else 200)


async def speed(request: web.Request) -> web.Response:
    """Forward ``{"percent": p}`` to ``jobs/<id>/speed``; the daemon checks the range (10-100 %)
    and that the job is running, and its refusals come back with status 422."""
    _check_mutation(request)
    try:
        doc = await request.json()
    except ValueError:
        doc = None
    percent = doc.get("percent") if isinstance(doc, dict) else None
    if isinstance(percent, bool) or not isinstance(percent, int | float):
        raise web.HTTPBadRequest(text=json.dumps({"error": "invalid_speed", "details": 'the body must be {"percent": <10-100>}'}),
                                 content_type="application/json")
    reply = await _query(request, f"jobs/{request.match_info['job']}/speed", json.dumps({"percent": percent}))
    log.info("speed of %s/%s: %s", request.match_info["cell"], request.match_info["job"], reply)
    return web.json_response(reply, status=422 if "error" in reply else 200)


@web.middleware
async def security_headers(request: web.Request, handler: Any) -> web.StreamResponse:
    """Pages may not be framed by other sites and load nothing from elsewhere."""
    response = await handler(request)
    response.headers.setdefault("Content-Security-Policy",
                                "default-src 'self'; img-src 'self' data:; frame-ancestors 'none'; form-action 'self'")
    response.headers.setdefault("X-Content-Type-Options", "nosniff")
    response.headers.setdefault("Referrer-Policy", "same-origin")
    return response


def make_app(fleet: Fleet, changes: Changes, role: str) -> web.Application:
    """The application serving ``fleet``; ``role`` is ``viewer`` or ``operator``."""
    app = web.Application(middlewares=[security_headers], client_max_size=MAX_UPLOAD_BYTES)
    app[FLEET_KEY] = fleet
    app[CHANGES_KEY] = changes
    app[SETTINGS_KEY] = {"role": role, "csrf": secrets.token_urlsafe(24)}
    app.add_routes([
        web.get("/", fleet_page),
        web.get("/cell/{cell}", cell_page),
        web.get("/cell/{cell}/job/{job}", job_page),
        web.get("/api/session", session_doc),
        web.get("/api/fleet", fleet_doc),
        web.get("/api/cell/{cell}", cell_doc),
        web.get("/api/events/fleet", fleet_events),
        web.get("/api/events/cell/{cell}", cell_events),
        web.get("/api/cell/{cell}/jobs/{job}/plan", job_plan),
        web.get("/api/cell/{cell}/jobs/{job}/info", job_info),
        web.post("/api/cell/{cell}/submit", submit),
        web.post("/api/cell/{cell}/jobs/{job}/cancel", cancel),
        web.post("/api/cell/{cell}/jobs/{job}/speed", speed),
        web.static("/static", STATIC),
    ])
    return app
