"""The cell's Zenoh key expressions, all under ``<prefix>/<cell id>/`` (default ``tracecell/cell1``).

Job-level keys have three chunks after the root (``jobs/<id>/<leaf>``) and cell-level job keys
two (``jobs/submit``), so a wildcard such as ``jobs/*/cancel`` never matches ``jobs/submit``.
See docs/zenoh-api.md for the payloads.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CellKeys:
    """Key expressions of one cell; ``root`` is ``<prefix>/<cell id>``."""

    root: str

    @property
    def submit(self) -> str:
        """Queryable: submit a job, reply ``{"id", "state"}`` or ``{"error", "details"}``."""
        return f"{self.root}/jobs/submit"

    @property
    def enqueue(self) -> str:
        """Subscriber: fire-and-forget submission (outcome on the job's status key)."""
        return f"{self.root}/jobs/enqueue"

    @property
    def rejected(self) -> str:
        """Publication: a fire-and-forget submission refused before it became a job."""
        return f"{self.root}/jobs/rejected"

    @property
    def list(self) -> str:
        """Queryable: recent jobs (parameters ``limit``, ``state``)."""
        return f"{self.root}/jobs/list"

    @property
    def status(self) -> str:
        """Publication: the cell's heartbeat."""
        return f"{self.root}/status"

    @property
    def joints(self) -> str:
        """Publication: the robot's joint angles."""
        return f"{self.root}/robot/joints"

    @property
    def alive(self) -> str:
        """Liveliness token of the daemon serving the cell."""
        return f"{self.root}/alive"

    @property
    def alive_all(self) -> str:
        """Every ``alive`` token: the plain one and ``alive/<identity>``."""
        return f"{self.root}/alive/**"

    def alive_of(self, chunks: str) -> str:
        """Liveliness token naming the serving daemon: ``alive/<host>/<pid>/<started_at>/<id>``."""
        return f"{self.root}/alive/{chunks}"

    @property
    def claims(self) -> str:
        """Every ``claim`` token (daemons starting for this cell)."""
        return f"{self.root}/claim/**"

    def claim_of(self, chunks: str) -> str:
        """Liveliness token of a daemon checking, at start-up, that no other serves the cell."""
        return f"{self.root}/claim/{chunks}"

    def identity_of(self, key: str) -> str | None:
        """The ``<identity>`` chunks of an ``alive/<identity>`` or ``claim/<identity>`` key."""
        for kind in ("alive", "claim"):
            head = f"{self.root}/{kind}/"
            if key.startswith(head):
                return key[len(head):]
        return None

    def job(self, job_id: str, leaf: str) -> str:
        """``<root>/jobs/<job_id>/<leaf>``; ``job_id="*"`` gives the wildcard over every job."""
        return f"{self.root}/jobs/{job_id}/{leaf}"

    def job_status(self, job_id: str) -> str:
        """Publication: the job's state changes and progress."""
        return self.job(job_id, "status")

    def job_metrics(self, job_id: str) -> str:
        """Publication: the finished plan's metrics."""
        return self.job(job_id, "metrics")

    def job_cancel(self, job_id: str) -> str:
        """Queryable: cancel the job."""
        return self.job(job_id, "cancel")

    def job_speed(self, job_id: str) -> str:
        """Queryable: the running job's speed override."""
        return self.job(job_id, "speed")

    def job_info(self, job_id: str) -> str:
        """Queryable: the job's record (request without its picture payload, events, plan
        summary, execution)."""
        return self.job(job_id, "info")

    def job_request(self, job_id: str) -> str:
        """Queryable: the job's whole request (picture payload included)."""
        return self.job(job_id, "request")

    def job_plan(self, job_id: str) -> str:
        """Queryable: the job's whole plan report (contours, trajectory summary, ...)."""
        return self.job(job_id, "plan")

    def calibrate(self, target: str) -> str:
        """Queryable: fit and write the cell's work plane (``plane``) or tool (``tool``)."""
        return f"{self.root}/calibrate/{target}"

    @staticmethod
    def job_id_of(key: str) -> str:
        """The ``<id>`` chunk of a ``.../jobs/<id>/<leaf>`` key."""
        return key.rsplit("/", 2)[-2]
