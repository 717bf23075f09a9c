"""Absolute-deadline scheduling: skip after an overrun, never burst.

Cycle ``k`` is due at ``t0 + k * period`` on the monotonic clock. Sleeping to
absolute instants does not drift (a relative ``sleep(period - work)`` drifts
by the wake-up latency every cycle). When a cycle overruns, the loop does not
run the missed cycles back to back to catch up (a burst would send several
commands within microseconds and read stale buses): it skips to the first
slot still in the future and counts what it skipped. This is pure arithmetic
on times passed in, so it is tested without a clock.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass


@dataclass
class Schedule:
    """Slots ``t0 + k * period_s``; :meth:`advance` picks the next one."""

    period_s: float
    t0_s: float
    #: index of the slot the current cycle belongs to
    k: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ValueError(f"period {self.period_s!r} s must be finite and > 0")

    @property
    def due_s(self) -> float:
        """When the current slot starts."""
        return self.t0_s + self.k * self.period_s

    @property
    def deadline_s(self) -> float:
        """When the current slot ends (the next slot's start)."""
        return self.t0_s + (self.k + 1) * self.period_s

    def advance(self, now_s: float) -> tuple[bool, int]:
        """The current cycle finished at ``now_s``: move to the next slot.

        Returns ``(missed, skipped)``: whether the cycle ended after its
        deadline, and how many slots were passed over because they had
        already begun (the loop resumes at the first slot starting after
        ``now_s``; it never runs two cycles for one slot).
        """
        missed = now_s > self.deadline_s
        nxt = self.k + 1
        if missed:
            # first slot whose start is still ahead of now
            nxt = max(nxt, math.floor((now_s - self.t0_s) / self.period_s) + 1)
        skipped = nxt - self.k - 1
        self.k = nxt
        return missed, skipped

    def restart(self, now_s: float) -> None:
        """Re-phase the slots to start at ``now_s`` (after a pause)."""
        self.t0_s = now_s
        self.k = 0


def sleep_until(deadline_s: float, wake: threading.Event | None = None) -> bool:
    """Sleep until the monotonic instant ``deadline_s``; True if ``wake`` cut it short.

    ``wake`` (an emergency stop, a shutdown) ends the sleep at once; it is
    not cleared here.
    """
    while True:
        remaining = deadline_s - time.monotonic()
        if remaining <= 0:
            return False
        if wake is None:
            time.sleep(remaining)
        elif wake.wait(remaining):
            return True
