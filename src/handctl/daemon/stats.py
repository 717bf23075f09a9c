"""Per-stage loop statistics in constant memory (ros2_control's execution-time and
periodicity statistics).

Every stage of a control cycle (``read``, ``estimate``, ``step``, ``write``, and
the whole ``cycle``) keeps two :class:`RunningStats`: its execution time and its
period (start to start). :class:`RunningStats` is Welford's online algorithm:
count, mean, min, max and standard deviation with O(1) memory, numerically
stable over days of cycles. The loop also keeps its deadline misses, skipped
cycles and start lateness, with a fixed log-spaced :class:`Histogram` of
lateness so ``status`` can give p50/p99 without storing samples.

All times are seconds. Updates come from the loop thread; readers (the API
thread) take :attr:`LoopStats.lock` through :meth:`LoopStats.as_dict`, so a
snapshot is never half of one cycle and half of the next.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from typing import Any

#: the stages of one control cycle, in order
STAGES: tuple[str, ...] = ("read", "estimate", "step", "write")


class RunningStats:
    """Count, mean, min, max and standard deviation of a stream (Welford)."""

    __slots__ = ("_m2", "count", "max", "mean", "min")

    def __init__(self) -> None:
        self.count = 0
        self.mean = 0.0
        self._m2 = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, x: float) -> None:
        """Add one value."""
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self._m2 += delta * (x - self.mean)
        if x < self.min:
            self.min = x
        if x > self.max:
            self.max = x

    @property
    def stdev(self) -> float:
        """Sample standard deviation (0 for fewer than two values)."""
        return math.sqrt(self._m2 / (self.count - 1)) if self.count > 1 else 0.0

    def as_dict(self) -> dict[str, float | int | None]:
        """``{"n", "mean", "min", "max", "stdev"}`` (None where nothing was added)."""
        if not self.count:
            return {"n": 0, "mean": None, "min": None, "max": None, "stdev": None}
        return {"n": self.count, "mean": self.mean, "min": self.min, "max": self.max,
                "stdev": self.stdev}


class Histogram:
    """Fixed log-spaced bins for quantiles of non-negative values in constant memory.

    Bin edges run from ``low`` to ``high`` with ``bins_per_decade`` bins per
    factor of ten (relative bin width 10**(1/n) - 1: 12 % for n = 20); values
    below ``low`` fall in the first bin, above ``high`` in an overflow bin. A
    quantile is reported as the upper edge of the bin that holds it, so it
    never understates.
    """

    def __init__(self, low: float = 1e-5, high: float = 10.0, bins_per_decade: int = 20) -> None:
        self.low = low
        self.high = high
        self._k = bins_per_decade / math.log(10.0)
        self._n = math.ceil(math.log(high / low) * self._k)
        self.counts = [0] * (self._n + 2)  # [0]: below low, [-1]: above high
        self.total = 0

    def add(self, x: float) -> None:
        """Add one value (negative values count as zero)."""
        if x < self.low:
            i = 0
        elif x >= self.high:
            i = self._n + 1
        else:
            i = 1 + min(self._n - 1, int(math.log(x / self.low) * self._k))
        self.counts[i] += 1
        self.total += 1

    def upper_edge(self, i: int) -> float:
        """Upper edge of bin ``i`` (inf for the overflow bin)."""
        if i == 0:
            return self.low
        if i > self._n:
            return math.inf
        return self.low * math.exp(i / self._k)

    def quantile(self, q: float) -> float | None:
        """The ``q`` quantile (0..1) as the upper edge of its bin; None when empty."""
        if not self.total:
            return None
        rank = q * self.total
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank and c:
                return self.upper_edge(i)
        return self.upper_edge(len(self.counts) - 1)


class StageStats:
    """Execution time and period of one stage."""

    __slots__ = ("_last_start", "execution", "period")

    def __init__(self) -> None:
        self.execution = RunningStats()
        self.period = RunningStats()
        self._last_start: float | None = None

    def record(self, start_s: float, end_s: float) -> None:
        """One run of the stage from ``start_s`` to ``end_s``."""
        if self._last_start is not None:
            self.period.add(start_s - self._last_start)
        self._last_start = start_s
        self.execution.add(end_s - start_s)

    def restart(self) -> None:
        """Forget the last start (after a pause, so the gap is not a period)."""
        self._last_start = None

    def as_dict(self) -> dict[str, Any]:
        return {"execution_s": self.execution.as_dict(), "period_s": self.period.as_dict()}


class LoopStats:
    """Everything the loop measures about itself; see the module docstring.

    The last ``window`` cycles are remembered as (missed, skipped) pairs
    (constant memory) for the health judgement of the systemd watchdog.
    """

    def __init__(self, period_s: float, window: int = 64) -> None:
        self.period_s = period_s
        self.lock = threading.Lock()
        self.stages: dict[str, StageStats] = {name: StageStats() for name in STAGES}
        self.cycle = StageStats()
        self.lateness = RunningStats()
        self.lateness_hist = Histogram()
        self.cycles = 0
        #: cycles whose work ended after their deadline (the next start)
        self.misses = 0
        #: scheduled cycles never run because the loop was behind (skip, never burst)
        self.skipped = 0
        #: pauses of the schedule (lifecycle transitions run outside it)
        self.pauses = 0
        self.worst_lateness_s = 0.0
        #: (missed, skipped) of the last ``window`` cycles
        self.recent: deque[tuple[bool, int]] = deque(maxlen=window)
        # running sums over ``recent`` (the health check asks every cycle: O(1), not a
        # pass over the window)
        self._recent_missed = 0
        self._recent_skipped = 0

    def record_cycle(self, scheduled_s: float, start_s: float, end_s: float,
                     stage_times: dict[str, tuple[float, float]], missed: bool,
                     skipped: int) -> None:
        """One finished cycle: its schedule, stage (start, end) times and outcome."""
        late = max(0.0, start_s - scheduled_s)
        with self.lock:
            self.cycles += 1
            self.cycle.record(start_s, end_s)
            for name, (t0, t1) in stage_times.items():
                self.stages[name].record(t0, t1)
            self.lateness.add(late)
            self.lateness_hist.add(late)
            if late > self.worst_lateness_s:
                self.worst_lateness_s = late
            if missed:
                self.misses += 1
            self.skipped += skipped
            recent = self.recent
            if len(recent) == recent.maxlen:
                old_missed, old_skipped = recent[0]
                self._recent_missed -= old_missed
                self._recent_skipped -= old_skipped
            recent.append((missed, skipped))
            self._recent_missed += missed
            self._recent_skipped += skipped

    def pause(self) -> None:
        """The schedule stops (a lifecycle transition); the gap is not a period."""
        with self.lock:
            self.pauses += 1
            self.cycle.restart()
            for stage in self.stages.values():
                stage.restart()

    def recent_miss_fraction(self) -> float:
        """Fraction of the last ``window`` cycles that missed (0 before any cycle)."""
        with self.lock:
            return self._recent_missed / len(self.recent) if self.recent else 0.0

    def recent_run_fraction(self) -> float:
        """Of the slots the last ``window`` cycles span, the fraction that ran (1: none
        skipped; 0.5: the loop ran at half its rate)."""
        with self.lock:
            ran = len(self.recent)
            skipped = self._recent_skipped
        return ran / (ran + skipped) if ran else 1.0

    def as_dict(self) -> dict[str, Any]:
        """A consistent snapshot as plain data (``status`` and telemetry)."""
        with self.lock:
            return {
                "period_s": self.period_s,
                "rate_hz": 1.0 / self.period_s,
                "cycles": self.cycles,
                "misses": self.misses,
                "miss_fraction": self.misses / self.cycles if self.cycles else 0.0,
                "skipped": self.skipped,
                "pauses": self.pauses,
                "lateness_s": {**self.lateness.as_dict(),
                               "worst": self.worst_lateness_s,
                               "p50": self.lateness_hist.quantile(0.5),
                               "p99": self.lateness_hist.quantile(0.99)},
                "cycle": self.cycle.as_dict(),
                "stages": {name: s.as_dict() for name, s in self.stages.items()},
            }
