"""Retention of finished jobs: prune old records, delete older rows, give the space back.

A background thread of the daemon runs a pass at start and then every
``retention.check_period_s``. A pass (:func:`retention_pass`) works in small steps, each one write
transaction bounded by ``rows_per_step`` jobs and ``bytes_per_step`` bytes (pruning, deleting) or
``pages_per_step`` pages (incremental vacuum), with ``pause_s`` between steps so submissions and
state changes wait at most one step. The settings are read at every pass and every step, so a
SIGHUP applies at once (:meth:`RetentionWorker.wake` starts a pass). Every pass ends with one INFO
line numbered from 1 at start, ``retention pass N: ...`` (what it did, or ``off`` when disabled),
so a pass can be seen to have happened (the tests wait for them).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from cell.settings import RetentionSection
from cell.store import JobStore, RetentionStep, StorageError

log = logging.getLogger(__name__)

DAY_S = 86_400.0


@dataclass
class PassReport:
    """What one retention pass did. ``longest_step_s``: the longest time a step held the store, s;
    ``longest_step_cpu_s``: the largest CPU time a step took, s; both per kind of step in
    ``longest_by_kind`` (kind -> (wall s, CPU s))."""

    pruned: int = 0
    deleted: int = 0
    pages_freed: int = 0
    steps: int = 0
    longest_step_s: float = 0.0
    longest_step_cpu_s: float = 0.0
    longest_by_kind: dict[str, tuple[float, float]] = field(default_factory=dict)
    step_counts: list[tuple[str, int]] = field(default_factory=list)
    """Per step: its kind (``prune``, ``delete``, ``reclaim``) and how many jobs/pages it handled."""

    def add(self, kind: str, step: RetentionStep) -> None:
        """Account for one step."""
        self.steps += 1
        self.longest_step_s = max(self.longest_step_s, step.held_s)
        self.longest_step_cpu_s = max(self.longest_step_cpu_s, step.cpu_s)
        wall, cpu = self.longest_by_kind.get(kind, (0.0, 0.0))
        self.longest_by_kind[kind] = (max(wall, step.held_s), max(cpu, step.cpu_s))
        self.step_counts.append((kind, step.count))


def retention_pass(
    store: JobStore,
    settings: Callable[[], RetentionSection],
    now: float | None = None,
    stop: threading.Event | None = None,
) -> PassReport:
    """One pass: prune records older than ``keep_full_days``, delete rows older than
    ``keep_row_days`` (ages from ``now``, UNIX time s, default the clock), then give free pages
    back. Stops early when ``stop`` is set or retention is disabled meanwhile."""
    report = PassReport()
    now = time.time() if now is None else now
    stop = stop or threading.Event()

    def steps(kind: str, run: Callable[[RetentionSection], RetentionStep]) -> int:
        total = 0
        while not stop.is_set():
            s = settings()
            if not s.enabled:
                break
            step = run(s)
            report.add(kind, step)
            total += step.count
            if step.count == 0:
                break
            stop.wait(s.pause_s)
        return total

    report.pruned = steps(
        "prune", lambda s: store.prune_step(now - s.keep_full_days * DAY_S, s.rows_per_step, s.bytes_per_step)
    )
    report.deleted = steps(
        "delete", lambda s: store.delete_step(now - s.keep_row_days * DAY_S, s.rows_per_step, s.bytes_per_step)
    )
    report.pages_freed = steps("reclaim", lambda s: store.reclaim_step(s.pages_per_step))
    return report


class RetentionWorker:
    """The daemon's retention thread.

    :param store: the job store.
    :param settings: the current ``[retention]`` settings (re-read each pass and step).
    """

    def __init__(self, store: JobStore, settings: Callable[[], RetentionSection]) -> None:
        self.store = store
        self.settings = settings
        self.last: PassReport | None = None
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name="retention", daemon=True)

    def start(self) -> RetentionWorker:
        """Start the thread (a first pass runs at once)."""
        self._thread.start()
        return self

    def wake(self) -> None:
        """Run a pass now (after a SIGHUP)."""
        self._wake.set()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop after the current step."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        passes = 0  # numbers the log lines: the only sign of a pass that found nothing to do
        while not self._stop.is_set():
            passes += 1
            if not self.settings().enabled:
                log.info("retention pass %d: off (retention.enabled = false)", passes)
            else:
                try:
                    self.last = report = retention_pass(self.store, self.settings, stop=self._stop)
                except StorageError as exc:
                    log.error("retention pass %d failed, retried at the next one: %s", passes, exc)
                else:
                    log.info("retention pass %d: %d jobs pruned, %d deleted, %d pages given back in %d steps "
                             "(longest %.1f ms)", passes, report.pruned, report.deleted, report.pages_freed,
                             report.steps, 1e3 * report.longest_step_s)
            self._wake.wait(self.settings().check_period_s)
            self._wake.clear()
