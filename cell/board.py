"""Job state changes: persisted in the store first, then published on the job's status key."""

from __future__ import annotations

import logging
from typing import Any, Protocol

from cell.jobs import JobState
from cell.keys import CellKeys
from cell.store import JobRecord, JobStore

log = logging.getLogger(__name__)


class Publisher(Protocol):
    """Anything that can publish a JSON document on a key (the Zenoh API does)."""

    def publish(self, key: str, doc: dict[str, Any]) -> None:
        """Publish ``doc`` as JSON text on ``key``; never raises."""
        ...


def status_doc(record: JobRecord, progress: dict[str, Any] | None = None) -> dict[str, Any]:
    """A job status publication: ``id``, ``state``, ``at`` (UNIX time, s), error/progress if any."""
    doc: dict[str, Any] = {"id": record.id, "state": record.state.value, "at": record.updated_at}
    if record.error is not None:
        doc["error"] = record.error
    if progress is not None:
        doc["progress"] = progress
    if record.state is JobState.DONE and record.execution is not None:
        doc["execution"] = record.execution
    return doc


class JobBoard:
    """The one way job states change: store (committed) -> publication.

    :param store: the durable queue.
    :param publisher: where status documents go.
    :param keys: the cell's keys.
    """

    def __init__(self, store: JobStore, publisher: Publisher, keys: CellKeys) -> None:
        self.store = store
        self.publisher = publisher
        self.keys = keys

    def announce(self, record: JobRecord) -> None:
        """Publish a job's current state (after it was inserted)."""
        self.publisher.publish(self.keys.job_status(record.id), status_doc(record))

    def transition(
        self,
        job_id: str,
        state: JobState,
        *,
        error: dict[str, Any] | None = None,
        plan: dict[str, Any] | None = None,
        execution: dict[str, Any] | None = None,
    ) -> JobRecord:
        """Persist the change, then publish it; raises the store's errors (nothing published then)."""
        record = self.store.transition(job_id, state, error=error, plan=plan, execution=execution)
        log.info("job %s: %s%s", job_id, state.value, f" ({error['error']}: {error.get('message', '')})" if error else "")
        self.announce(record)
        return record

    def progress(self, record: JobRecord, progress: dict[str, Any]) -> None:
        """Publish a running job's progress (not persisted: it is not a state change)."""
        self.publisher.publish(self.keys.job_status(record.id), status_doc(record, progress))

    def metrics(self, job_id: str, metrics: dict[str, Any]) -> None:
        """Publish a finished plan's metrics."""
        self.publisher.publish(self.keys.job_metrics(job_id), {"id": job_id, "metrics": metrics})
