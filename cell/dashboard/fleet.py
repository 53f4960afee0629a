"""The latest state of every cell a dashboard follows, kept from the cells' Zenoh publications.

One Zenoh session subscribes, for ``<prefix>/<scope>/`` (``scope`` is a cell id, or ``*`` for
every cell on the network), to the heartbeat ``status``, ``robot/joints``, ``jobs/*/status``,
``jobs/*/metrics`` and the ``alive/**`` liveliness tokens, and queries ``jobs/list`` (the queue,
every :data:`LIST_PERIOD_S`), ``jobs/<id>/plan`` (once per job it draws) and ``jobs/<id>/info``
(a job's page). While a job runs it keeps the joint angles the cell publishes (its *trail*): the
pages turn them into tool positions on the work plane with the plan's kinematics
(``static/kinematics.js``). These are the keys a viewer may read (docs/security.md); under access control
the router refuses wildcard declarations, so the cells are named there (``scope`` per cell).

A cell whose every ``alive`` token has gone is *lost* (a killed daemon's token disappears
when its link closes, a hung one's within its Zenoh lease). Times are UNIX time, s; angles rad.

This module imports neither the planner nor the job model (``cell.jobs`` and ``cell.settings``
load the planner, ~60 MB resident): the dashboard is a long-running process that stays small.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import zenoh

log = logging.getLogger(__name__)

LIST_PERIOD_S = 5.0
"""How often each cell's ``jobs/list`` is asked again, s (status publications update it between)."""
LIST_LIMIT = 30
"""Jobs asked per ``jobs/list`` query, and kept per cell."""
TRAIL_POINTS = 36000
"""Most joint samples kept for the running job's trail (an hour at 10 Hz)."""
PLANS_KEPT = 4
"""Plan reports kept per cell (the running job's and the latest few)."""
FINAL_STATES = frozenset({"done", "failed", "cancelled", "interrupted"})
"""The states that end a job (docs/zenoh-api.md; the same as ``cell.jobs.FINAL_STATES``)."""
_PLAN_KEYS = ("contours", "order", "entries", "start", "metrics", "validation", "work_plane", "robot", "tool_offset_mm",
              "draw_height_mm", "clearance_mm", "period_s", "draw_speed_mm_s", "method", "seed", "picture",
              "return_to_start")


@dataclass
class CellView:
    """What a dashboard knows of one cell.

    :param cell: the cell id (the key chunk after the prefix).
    """

    cell: str
    heartbeat: dict[str, Any] = field(default_factory=dict)
    heartbeat_seen: float = 0.0
    tokens: set[str] = field(default_factory=set)
    lost_at: float | None = None
    joints: dict[str, Any] = field(default_factory=dict)
    jobs: dict[str, dict[str, Any]] = field(default_factory=dict)
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)
    plans: dict[str, dict[str, Any] | None] = field(default_factory=dict)
    trail_job: str | None = None
    trail: list[list[float]] = field(default_factory=list)
    listed_at: float = 0.0

    def summary(self, now: float) -> dict[str, Any]:
        """The fleet page's row: state, heartbeat age (s), current job and its progress."""
        hb = self.heartbeat
        current = self.jobs.get(hb.get("current_job") or "")
        return {
            "cell": self.cell,
            "alive": bool(self.tokens),
            "lost_at": self.lost_at,
            "daemon": hb.get("daemon"),
            "robot": hb.get("robot", {}).get("state"),
            "robot_error": hb.get("robot", {}).get("error"),
            "heartbeat_age_s": now - self.heartbeat_seen if self.heartbeat_seen else None,
            "period_s": hb.get("period_s"),
            "queue_depth": hb.get("queue_depth"),
            "instance": hb.get("instance"),
            "current_job": hb.get("current_job"),
            "progress": current.get("progress") if current else None,
            "last_error": self.last_error(),
        }

    def last_error(self) -> dict[str, Any] | None:
        """The newest failed job's error: ``{"job", "at", "error", "message"}``."""
        failed = [j for j in self.jobs.values() if j.get("error") and isinstance(j["error"], dict)]
        if not failed:
            return None
        job = max(failed, key=lambda j: j.get("at") or 0.0)
        return {"job": job["id"], "at": job.get("at"), "error": job["error"].get("error"),
                "message": job["error"].get("message")}

    def detail(self, now: float) -> dict[str, Any]:
        """The cell page's document: the summary, the joints, the queue."""
        jobs = sorted(self.jobs.values(), key=lambda j: (j.get("state") in FINAL_STATES, -(j.get("submitted_at") or 0.0)))
        return {
            **self.summary(now),
            "joints": self.joints,
            "trail_job": self.trail_job,
            "trail_length": len(self.trail),
            "jobs": jobs[:LIST_LIMIT],
            "metrics": self.metrics.get(self.heartbeat.get("current_job") or "") or None,
        }


class Fleet:
    """Follows cells over one Zenoh session (context manager: always close it).

    :param config: the session's config (peer or client; a viewer's credentials are enough).
    :param prefix: the key prefix (``[zenoh] prefix``, default ``tracecell``).
    :param cells: the cell ids to follow; empty: every cell seen under ``<prefix>/*/``.
    :param timeout_s: query timeout, s.
    :param on_change: called (on a Zenoh or worker thread) after every change.
    """

    def __init__(
        self,
        config: zenoh.Config,
        prefix: str = "tracecell",
        cells: tuple[str, ...] = (),
        timeout_s: float = 10.0,
        on_change: Callable[[], None] = lambda: None,
    ) -> None:
        self.prefix = prefix
        self.timeout_s = timeout_s
        self.on_change = on_change
        self.lock = threading.Lock()
        self.cells: dict[str, CellView] = {c: CellView(c) for c in cells}
        self._workers = ThreadPoolExecutor(max_workers=2, thread_name_prefix="dashboard-query")
        self._asked: set[tuple[str, str]] = set()
        self._stop = threading.Event()
        self._session = zenoh.open(config)
        self._declared: list[Any] = []
        try:
            for scope in cells or ("*",):
                self._declare(f"{prefix}/{scope}")
        except BaseException:
            self.close()
            raise
        self._lister = threading.Thread(target=self._list_loop, name="dashboard-list", daemon=True)
        self._lister.start()

    def _declare(self, root: str) -> None:
        s = self._session
        self._declared += [
            s.declare_subscriber(f"{root}/status", self._guard(self._on_heartbeat)),
            s.declare_subscriber(f"{root}/robot/joints", self._guard(self._on_joints)),
            s.declare_subscriber(f"{root}/jobs/*/status", self._guard(self._on_status)),
            s.declare_subscriber(f"{root}/jobs/*/metrics", self._guard(self._on_metrics)),
            s.liveliness().declare_subscriber(f"{root}/alive/**", self._guard(self._on_token), history=True),
        ]

    def close(self) -> None:
        """Undeclare everything, stop the workers, close the session."""
        self._stop.set()
        for entity in self._declared:
            entity.undeclare()
        self._declared.clear()
        self._workers.shutdown(wait=True, cancel_futures=True)
        self._session.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- publications (Zenoh threads) ------------------------------------------------------------

    def _guard(self, handle: Callable[[CellView, str, zenoh.Sample], None]) -> Callable[[zenoh.Sample], None]:
        """A sample callback: finds (or adds) the key's cell, calls ``handle`` under the lock,
        then :attr:`on_change`; a malformed publication is logged, never raised into Zenoh."""
        head = f"{self.prefix}/"

        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            cell_id, _, rest = key[len(head):].partition("/")
            try:
                with self.lock:
                    cell = self.cells.setdefault(cell_id, CellView(cell_id))
                    handle(cell, rest, sample)
            except Exception:
                log.exception("cannot use the publication on %s", key)
                return
            self.on_change()

        return on_sample

    def _on_heartbeat(self, cell: CellView, _rest: str, sample: zenoh.Sample) -> None:
        cell.heartbeat, cell.heartbeat_seen = json.loads(sample.payload.to_string()), time.time()

    def _on_joints(self, cell: CellView, _rest: str, sample: zenoh.Sample) -> None:
        doc = json.loads(sample.payload.to_string())
        job_id = cell.heartbeat.get("current_job")
        cell.joints = {**doc, "job": job_id}
        if job_id and cell.jobs.get(job_id, {}).get("state") == "running":
            if cell.trail_job != job_id:
                cell.trail_job, cell.trail = job_id, []
            if len(cell.trail) < TRAIL_POINTS:
                cell.trail.append([float(v) for v in doc["joints_rad"]])

    def _on_status(self, cell: CellView, rest: str, sample: zenoh.Sample) -> None:
        doc = json.loads(sample.payload.to_string())
        job_id = doc["id"]
        job = cell.jobs.setdefault(job_id, {"id": job_id, "submitted_at": doc.get("at")})
        job.update(state=doc["state"], at=doc.get("at"), progress=doc.get("progress"))
        for key in ("error", "execution"):
            if key in doc:
                job[key] = doc[key]
        if doc["state"] in ("ready", "running") and job_id not in cell.plans:
            self._ask_plan(cell.cell, job_id)
        if len(cell.jobs) > 2 * LIST_LIMIT:
            finished = sorted((j for j in cell.jobs.values() if j.get("state") in FINAL_STATES), key=lambda j: j.get("at") or 0.0)
            for old in finished[: len(cell.jobs) - LIST_LIMIT]:
                del cell.jobs[old["id"]]

    def _on_metrics(self, cell: CellView, _rest: str, sample: zenoh.Sample) -> None:
        doc = json.loads(sample.payload.to_string())
        cell.metrics[doc["id"]] = doc["metrics"]
        while len(cell.metrics) > LIST_LIMIT:
            cell.metrics.pop(next(iter(cell.metrics)))

    def _on_token(self, cell: CellView, rest: str, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            cell.tokens.discard(rest)
            if not cell.tokens:
                cell.lost_at = time.time()
                log.warning("cell %s lost: its alive token is gone", cell.cell)
        else:
            cell.tokens.add(rest)
            cell.lost_at = None
            self._ask_list(cell.cell)

    # -- queries (worker threads) ----------------------------------------------------------------

    def query(self, key: str, payload: str | None = None, parameters: str = "") -> dict[str, Any]:
        """The first reply to a get on ``key`` as JSON; ``{"error": "no_reply", ...}`` if none
        (the cell is down, or the router's access control refused the query)."""
        selector = f"{key}?{parameters}" if parameters else key
        for reply in self._session.get(selector, payload=payload, timeout=self.timeout_s):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_string())
            return {"error": "error_reply", "details": reply.err.payload.to_string()}
        return {"error": "no_reply", "details": f"no reply on {key} within {self.timeout_s:.0f} s "
                                                "(the cell is down, or access control refused the query)"}

    def key(self, cell: str, leaf: str) -> str:
        """``<prefix>/<cell>/<leaf>``."""
        return f"{self.prefix}/{cell}/{leaf}"

    def _ask_plan(self, cell_id: str, job_id: str) -> None:
        """Fetch the job's plan report once, in the background (lock held)."""
        if (cell_id, job_id) not in self._asked and not self._stop.is_set():
            self._asked.add((cell_id, job_id))
            self._workers.submit(self._fetch_plan, cell_id, job_id)

    def _fetch_plan(self, cell_id: str, job_id: str) -> None:
        try:
            reply = self.query(self.key(cell_id, f"jobs/{job_id}/plan"))
            plan = reply.get("plan")
            if plan is None:
                with self.lock:
                    self._asked.discard((cell_id, job_id))  # not planned yet: ask again later
                return
            kept = {k: plan.get(k) for k in _PLAN_KEYS}
        except Exception:
            log.exception("cannot read the plan of job %s of cell %s", job_id, cell_id)
            return
        with self.lock:
            cell = self.cells[cell_id]
            cell.plans[job_id] = kept
            while len(cell.plans) > PLANS_KEPT:
                cell.plans.pop(next(iter(cell.plans)))
        self.on_change()

    def _ask_list(self, cell_id: str) -> None:
        if not self._stop.is_set():
            self._workers.submit(self._fetch_list, cell_id)

    def _fetch_list(self, cell_id: str) -> None:
        reply = self.query(self.key(cell_id, "jobs/list"), parameters=f"limit={LIST_LIMIT}")
        if "jobs" not in reply:
            log.warning("cell %s: jobs/list: %s", cell_id, reply)
            return
        with self.lock:
            cell = self.cells[cell_id]
            cell.listed_at = time.time()
            for row in reply["jobs"]:
                job = cell.jobs.setdefault(row["id"], {"id": row["id"]})
                if (job.get("at") or 0.0) <= row.get("updated_at", 0.0):
                    job.update(state=row["state"], at=row.get("updated_at"))
                    if row.get("error"):
                        job["error"] = row["error"]
                job.update(submitted_at=row.get("submitted_at"), priority=row.get("priority"), dry_run=row.get("dry_run"))
                if row["state"] in ("ready", "running") and row["id"] not in cell.plans:
                    self._ask_plan(cell_id, row["id"])
        self.on_change()

    def _list_loop(self) -> None:
        """Ask every live cell's ``jobs/list`` again every :data:`LIST_PERIOD_S`."""
        while not self._stop.wait(LIST_PERIOD_S):
            with self.lock:
                live = [c.cell for c in self.cells.values() if c.tokens]
            for cell_id in live:
                self._ask_list(cell_id)

    # -- what the pages read ---------------------------------------------------------------------

    def fleet(self) -> dict[str, Any]:
        """The fleet page's document: every cell's summary, by cell id."""
        now = time.time()
        with self.lock:
            return {"at": now, "cells": [self.cells[c].summary(now) for c in sorted(self.cells)]}

    def cell(self, cell_id: str) -> dict[str, Any] | None:
        """The cell page's live document, or None for a cell never seen."""
        now = time.time()
        with self.lock:
            cell = self.cells.get(cell_id)
            return None if cell is None else {"at": now, **cell.detail(now)}

    def trail(self, cell_id: str, since: int) -> tuple[str | None, list[list[float]]]:
        """The running job's id and its trail (joint angles, rad) from sample ``since`` on."""
        with self.lock:
            cell = self.cells.get(cell_id)
            return (None, []) if cell is None else (cell.trail_job, cell.trail[since:])

    def plan(self, cell_id: str, job_id: str) -> dict[str, Any] | None:
        """A job's plan report without its trajectory (cached, else asked now)."""
        with self.lock:
            cell = self.cells.get(cell_id)
            if cell is not None and cell.plans.get(job_id) is not None:
                return cell.plans[job_id]
        reply = self.query(self.key(cell_id, f"jobs/{job_id}/plan"))
        plan = reply.get("plan")
        return None if plan is None else {k: plan.get(k) for k in _PLAN_KEYS}
