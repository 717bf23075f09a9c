"""One owner thread per bus: the only thread that ever touches that bus.

A half-duplex bus is a sequence of transactions; two threads interleaving
bytes on it corrupt both. Each :class:`BusOwner` owns one actuator group (one
bus) and runs the jobs it is given, in order, on its own thread: the loop's
read and write of every cycle, and the rarer enable / hold / safe stop /
recover / verify. Several buses are therefore read in parallel (the TUM
hand's CAN bus and the load cell, or two Dynamixel chains), and a bus whose
driver hangs delays only itself: the loop waits for each job only until its
deadline, reports the bus as late, and does not queue a new read behind a
job that is still running (:attr:`BusOwner.busy`).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

from handctl.actuator import Actuators
from handctl.daemon.realtime import make_this_thread_realtime

log = logging.getLogger(__name__)

T = TypeVar("T")


class Job(Generic[T]):
    """One piece of work for an owner thread and its outcome."""

    __slots__ = ("_done", "error", "finished_s", "fn", "result", "started_s", "what")

    def __init__(self, fn: Callable[[Actuators], T], what: str) -> None:
        self.fn = fn
        self.what = what
        self.result: T | None = None
        self.error: BaseException | None = None
        self.started_s: float | None = None
        self.finished_s: float | None = None
        self._done = threading.Event()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, deadline_s: float) -> bool:
        """Wait until the job is done or the monotonic ``deadline_s``; True if done."""
        if self._done.is_set():
            return True
        return self._done.wait(max(0.0, deadline_s - time.monotonic()))

    def outcome(self) -> T:
        """The result, or the job's exception re-raised (only once done)."""
        if self.error is not None:
            raise self.error
        return self.result  # type: ignore[return-value]

    def _finish(self) -> None:
        self.finished_s = time.monotonic()
        self._done.set()


_STOP = object()


class BusOwner:
    """The thread owning actuator group ``group`` on bus ``bus``."""

    def __init__(self, bus: str, group: Actuators, rt_priority: int = 0) -> None:
        self.bus = bus
        self.group = group
        self.rt_priority = rt_priority
        #: what the thread runs under (``handctl.daemon.realtime``); set as it starts
        self.scheduling = "starting"
        self._jobs: queue.SimpleQueue[Job[object] | object] = queue.SimpleQueue()
        self._current: Job[object] | None = None
        self._thread = threading.Thread(target=self._run, name=f"bus-{bus}", daemon=True)
        self._thread.start()

    def submit(self, fn: Callable[[Actuators], T], what: str) -> Job[T]:
        """Queue ``fn(group)``; returns its :class:`Job` at once."""
        job: Job[T] = Job(fn, what)
        self._jobs.put(job)
        return job

    @property
    def busy(self) -> bool:
        """A job is running or queued (a new read would wait behind it)."""
        return self._current is not None or not self._jobs.empty()

    def stuck_s(self, now_s: float) -> float:
        """How long the running job has run (0 when idle)."""
        job = self._current
        if job is None or job.started_s is None:
            return 0.0
        return now_s - job.started_s

    @property
    def current(self) -> str | None:
        """What the owner is doing now (None when idle)."""
        job = self._current
        return job.what if job is not None else None

    def _run(self) -> None:
        self.scheduling = make_this_thread_realtime(self.rt_priority)
        while True:
            item = self._jobs.get()
            if item is _STOP:
                return
            assert isinstance(item, Job)
            job: Job[object] = item
            self._current = job
            job.started_s = time.monotonic()
            try:
                job.result = job.fn(self.group)
            except BaseException as exc:  # the loop decides what an error means
                job.error = exc
            finally:
                self._current = None
                job._finish()

    def close(self, timeout_s: float = 2.0) -> bool:
        """Stop the thread after the queued jobs; True if it ended in time."""
        self._jobs.put(_STOP)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("bus %s: owner thread still in %s after %.1f s; abandoned",
                        self.bus, self.current, timeout_s)
            return False
        return True


def run_all(owners: dict[str, BusOwner], fn: Callable[[Actuators], T], what: str,
            deadline_s: float) -> dict[str, Job[T]]:
    """Run ``fn`` on every bus in parallel and wait for all until ``deadline_s``."""
    jobs = {bus: owner.submit(fn, what) for bus, owner in owners.items()}
    for job in jobs.values():
        job.wait(deadline_s)
    return jobs
