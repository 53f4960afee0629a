"""Absolute-time periodic deadlines: the k-th deadline is ``start + k * period`` (no drift)."""

from __future__ import annotations

import time


class PeriodicClock:
    """Sleeps until successive deadlines on the monotonic clock.

    :param period_s: time between deadlines, s.
    :param start_s: first deadline (``time.monotonic()`` seconds); default now.
    """

    def __init__(self, period_s: float, start_s: float | None = None) -> None:
        if period_s <= 0:
            raise ValueError("period_s must be > 0")
        self.period_s = period_s
        self._next = time.monotonic() if start_s is None else start_s

    @property
    def next_deadline(self) -> float:
        """The deadline :meth:`wait` will wait for, monotonic seconds."""
        return self._next

    def wait(self) -> float:
        """Sleep until the next deadline, advance it by one period; return that deadline (monotonic s).

        Returns at once if the deadline has passed; a late caller is not re-anchored: deadlines
        stay on the original grid.
        """
        deadline = self._next
        self._next = deadline + self.period_s
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
        return deadline
