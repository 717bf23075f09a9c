"""Grasp checks run one test per control cycle.

Each test of a grasp (Edwards's stability LP, the finite-friction cone
program, the force distribution) is one solver call of a few milliseconds —
too long to run several in one 5 ms cycle at 200 Hz. A :class:`StagedCheck`
holds the tests of one grasp; the ``checking`` phase calls :meth:`advance`
once per cycle, and its guards wait for :attr:`done`. A request-time check
(a planned path, the expected grasp) runs them all at once in the caller's
thread with :meth:`run_all`.

Even one test per cycle was too much in the daemon: a test costs 1-2 ms at its
median and up to 14 ms on a busy machine (Edwards's LP through scipy's
``linprog``: 2.2 ms median, 14 ms max over 200 calls; the cone program 1.1 ms)
on top of a 2 ms cycle, and the checking cycles were 11 of 13 deadline misses
in an 8 s ruth benchmark (``tools/bench_hands.py``: ``missed_cycles``). Given a
``worker`` (the daemon's one-thread executor), :meth:`advance` hands the
remaining tests to it and collects their results in a later cycle; the loop
thread only polls a future. Without one (lock-step tests, offline runs) the
tests run one per call as before, so a sequence's cycle count stays
deterministic there.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future
from typing import Any

#: one test: name -> () -> (passed, value shown in the summary and events)
Test = tuple[str, Callable[[], tuple[bool, Any]]]


class StagedCheck:
    """A sequence of named tests, run one per :meth:`advance`; stops at the first failure."""

    def __init__(self, tests: Sequence[Test]) -> None:
        self._tests = list(tests)
        self.results: dict[str, tuple[bool, Any]] = {}
        self.error = ""
        #: the remaining tests running on a worker (their results, the error)
        self._pending: Future[tuple[dict[str, tuple[bool, Any]], str]] | None = None

    @property
    def done(self) -> bool:
        """Every test has run, or one has failed."""
        return len(self.results) == len(self._tests) or not self.passed

    @property
    def passed(self) -> bool:
        """No test has failed so far."""
        return not self.error and all(ok for ok, _ in self.results.values())

    def advance(self, worker: Executor | None = None) -> None:
        """Run the next test (nothing once done); with ``worker``, start the remaining
        tests there, or take their results once they are in.

        The results are merged here, in the caller's thread: the guards that read
        :attr:`done` and :attr:`passed` never see a half-written check.
        """
        if self.done:
            return
        rest = self._tests[len(self.results):]
        if self._pending is not None:
            if not self._pending.done():
                return
            results, error = self._pending.result()
            self._pending = None
        elif worker is not None:
            self._pending = worker.submit(_run, rest)
            return
        else:
            results, error = _run(rest, stop_after=1)
        self.results.update(results)
        self.error = self.error or error

    def run_all(self) -> StagedCheck:
        """Run every remaining test now; returns self."""
        while not self.done:
            if self._pending is not None:
                self._pending.result()  # started on a worker: wait for it
            self.advance()
        return self

    def summary(self) -> str:
        """One line: each test's outcome so far."""
        if not self.results:
            return "not checked yet"
        parts = []
        for name, (ok, value) in self.results.items():
            parts.append(f"{name} {'ok' if ok else 'FAILED'} ({_fmt(value)})")
        if not self.done:
            parts.append("checking")
        return ", ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        """Results as plain data."""
        return {"done": self.done, "passed": self.passed and self.done,
                "tests": {k: {"passed": ok, "value": v} for k, (ok, v) in self.results.items()}}


def _run(tests: Sequence[Test], stop_after: int | None = None
         ) -> tuple[dict[str, tuple[bool, Any]], str]:
    """Run ``tests`` in order (at most ``stop_after``), stopping at the first failure;
    their results and the error of one that raised ("" if none)."""
    results: dict[str, tuple[bool, Any]] = {}
    for name, test in tests[:stop_after]:
        try:
            results[name] = test()
        except Exception as exc:  # a solver failure is a failed check, reported
            results[name] = (False, f"{type(exc).__name__}: {exc}")
            return results, f"{name}: {exc}"
        if not results[name][0]:
            break
    return results, ""


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_fmt(v)}" for k, v in value.items())
    return str(value)
