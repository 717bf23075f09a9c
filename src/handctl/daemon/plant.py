"""The hand as the loop drives it: a :class:`~handctl.hands.base.Hand` and one owner
thread per bus.

The daemon uses the :class:`Hand` for what is hand-wide (the joint table,
``check``, ``merge``/``estimate``, ``describe``) and reaches the devices only
through each bus's :class:`~handctl.daemon.owners.BusOwner`, calling the
group's :class:`~handctl.actuator.Actuators` methods there. So every bus is
read and commanded in parallel on its own thread, and an emergency stop puts
every group in its safe state at once rather than one after the other.

A bus whose read raised :class:`~handctl.errors.TransportError` (a cable
pulled, a simulator killed, a USB adapter gone) is marked *dead*: it is not
read again until :meth:`Plant.rebuild` reopens it (``recover``).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial

import numpy as np

from handctl.actuator import Actuators, Fault, FaultKind, Sample, Setpoint
from handctl.daemon.owners import BusOwner, Job, run_all
from handctl.errors import TransportError
from handctl.hands.base import Hand

log = logging.getLogger(__name__)


@dataclass
class BusHealth:
    """What the loop knows about one bus."""

    dead: str | None = None
    #: monotonic time of the last read that came back by its deadline
    last_read_s: float | None = None
    late_reads: int = 0
    failed_reads: int = 0
    #: commands queued behind a busy job / merged into one still queued
    queued_commands: int = 0
    merged_commands: int = 0

    def as_dict(self, owner: BusOwner, now_s: float) -> dict[str, object]:
        return {"dead": self.dead, "busy": owner.current, "busy_for_s": owner.stuck_s(now_s),
                "last_read_age_s": None if self.last_read_s is None else now_s - self.last_read_s,
                "late_reads": self.late_reads, "failed_reads": self.failed_reads,
                "queued_commands": self.queued_commands,
                "merged_commands": self.merged_commands}


class Plant:
    """A built hand, its owner threads and the health of each bus."""

    def __init__(self, hand: Hand, rt_priority: int = 0) -> None:
        """``rt_priority``: the bus owner threads' ``SCHED_FIFO`` priority (0: normal;
        ``handctl.daemon.realtime``)."""
        self.hand = hand
        self.owners: dict[str, BusOwner] = {bus: BusOwner(bus, group, rt_priority)
                                            for bus, group in hand.groups.items()}
        self.health: dict[str, BusHealth] = {bus: BusHealth() for bus in self.owners}
        self._joints_of = {bus: [j.name for j in group.joints]
                           for bus, group in hand.groups.items()}
        #: per joint of ``hand.joints``: it has feedback (the guards ask every cycle)
        self.feedback = np.array([j.feedback for j in hand.joints], dtype=bool)
        #: each bus's last sample (what it contributes while it does not answer)
        self._last: dict[str, Sample] = {}
        # commands waiting for a busy bus (see command())
        self._pending_lock = threading.Lock()
        #: set by an emergency stop: no command or action is submitted until cleared
        #: (under ``_pending_lock``, so nothing queues behind the safe stop)
        self.stopped: str | None = None
        self._pending: dict[str, dict[str, Setpoint]] = {}
        self._command_job: dict[str, Job[None] | None] = {}

    # -- the cycle ---------------------------------------------------------------------
    def read(self, deadline_s: float, grace_s: float) -> tuple[dict[str, Sample], list[str]]:
        """Read every live bus by ``deadline_s``; returns a sample per bus (for a bus that
        is dead or late: its last sample with a fault, see :meth:`_empty`) and the buses
        that died in this read (one line each: ``"bus: why"``)."""
        jobs: dict[str, Job[Sample]] = {}
        samples: dict[str, Sample] = {}
        now = time.monotonic()
        for bus, owner in self.owners.items():
            health = self.health[bus]
            if health.dead is not None:
                samples[bus] = self._empty(bus, now, "transport", f"{bus}: {health.dead}")
            elif owner.busy:
                health.late_reads += 1
                samples[bus] = self._empty(bus, now, "timeout",
                                           f"{bus}: still {owner.current} "
                                           f"({owner.stuck_s(now) * 1e3:.0f} ms)")
            else:
                jobs[bus] = owner.submit(partial(_read, deadline_s=deadline_s), "reading")
        died: list[str] = []
        wait_until = deadline_s + grace_s
        for bus, job in jobs.items():
            health = self.health[bus]
            if not job.wait(wait_until):
                health.late_reads += 1
                samples[bus] = self._empty(bus, time.monotonic(), "timeout",
                                           f"{bus}: read not back by its deadline")
                continue
            if job.error is None:
                assert job.result is not None
                samples[bus] = self._last[bus] = job.result
                health.last_read_s = job.finished_s
                continue
            health.failed_reads += 1
            exc = job.error
            if not isinstance(exc, TransportError):
                log.error("bus %s: read raised %s: %s", bus, type(exc).__name__, exc,
                          exc_info=exc)
            why = f"{type(exc).__name__}: {exc}" if not isinstance(exc, TransportError) \
                else str(exc)
            health.dead = why
            died.append(f"{bus}: {why}")
            samples[bus] = self._empty(bus, time.monotonic(), "transport", f"{bus}: {why}")
        return samples, died

    def _empty(self, bus: str, t_s: float, kind: FaultKind, message: str) -> Sample:
        """What a bus that did not answer this cycle contributes: its last sample, values
        and their stamps unchanged (the newest data there is, growing older: freshness
        and the supervisor's degradation judge it by age), with this cycle's fault and the
        hardware faults it reported: a read that did not happen clears none of them (a
        bus busy with a recovery would otherwise read as recovered the next cycle)."""
        fault = Fault(None, kind, message)
        last = self._last.get(bus)
        if last is None:
            return Sample.empty(t_s, self._joints_of[bus], [fault])
        kept = tuple(f for f in last.faults if f.kind == "hardware")
        return dataclasses.replace(last, faults=(fault, *kept))

    def split(self, setpoints: Mapping[str, Setpoint]) -> dict[str, dict[str, Setpoint]]:
        """Setpoints per bus (already checked with ``hand.check``)."""
        parts: dict[str, dict[str, Setpoint]] = {}
        for name, sp in setpoints.items():
            parts.setdefault(self.hand.bus_of(name), {})[name] = sp
        return parts

    def command(self, setpoints: Mapping[str, Setpoint], deadline_s: float) -> list[str]:
        """Send each bus its part in parallel; returns problems (one line each).

        A bus still busy with an earlier job (a read past its deadline) gets the
        command queued behind it, *merged* with any command already waiting there
        (newest setpoint per joint wins): every setpoint reaches the bus, in order,
        and a bus that is slow never accumulates a backlog of stale commands.
        """
        problems: list[str] = []
        wait: dict[str, Job[None]] = {}
        for bus, part in self.split(setpoints).items():
            health = self.health[bus]
            if health.dead is not None:
                problems.append(f"{bus}: dead; {', '.join(part)} not commanded")
                continue
            previous = self._command_job.get(bus)
            if previous is not None and previous.done and previous.error is not None:
                problems.append(f"{bus}: command failed: {previous.error}")
                self._command_job[bus] = None
            owner = self.owners[bus]
            idle = not owner.busy
            with self._pending_lock:
                if self.stopped is not None:
                    problems.append(f"{bus}: emergency stop; {', '.join(part)} not commanded")
                    continue
                pending = self._pending.setdefault(bus, {})
                pending.update(part)
                job = self._command_job.get(bus)
                if job is not None and job.started_s is None:
                    health.merged_commands += 1  # still queued: it will carry this too
                    continue
                job = owner.submit(partial(self._send_pending, bus=bus), "commanding")
                self._command_job[bus] = job
            if idle:
                wait[bus] = job
            else:
                health.queued_commands += 1
        for bus, job in wait.items():
            if not job.wait(deadline_s):
                problems.append(f"{bus}: command not done by the cycle's deadline")
            elif job.error is not None:
                problems.append(f"{bus}: command failed: {job.error}")
                self._command_job[bus] = None
        return problems

    def _send_pending(self, group: Actuators, bus: str) -> None:
        with self._pending_lock:
            part = self._pending.pop(bus, {})
        if part:
            group.command(part)

    # -- whole-hand actions --------------------------------------------------------------
    def each(self, fn: Callable[[Actuators], object], what: str, timeout_s: float,
             *, live_only: bool = True) -> dict[str, str | None]:
        """Run ``fn`` on every (live) bus in parallel; bus -> None (ok) or the problem."""
        owners = {b: o for b, o in self.owners.items()
                  if not (live_only and self.health[b].dead is not None)}
        if self.stopped is not None and what not in _ALLOWED_WHEN_STOPPED:
            return {b: f"{what} refused: emergency stop ({self.stopped})" for b in self.owners}
        jobs = run_all(owners, fn, what, time.monotonic() + timeout_s)
        out: dict[str, str | None] = {}
        for bus, job in jobs.items():
            if not job.done:
                out[bus] = f"{what} not done within {timeout_s:.1f} s"
            elif job.error is not None:
                out[bus] = f"{type(job.error).__name__}: {job.error}"
            else:
                out[bus] = None
        for bus in self.owners:
            if bus not in out:
                out[bus] = f"dead ({self.health[bus].dead})"
        return out

    def results(self, fn: Callable[[Actuators], object], what: str, timeout_s: float
                ) -> tuple[dict[str, object], dict[str, str]]:
        """Like :meth:`each`, returning (results by bus, problems by bus)."""
        owners = {b: o for b, o in self.owners.items() if self.health[b].dead is None}
        jobs = run_all(owners, fn, what, time.monotonic() + timeout_s)
        results: dict[str, object] = {}
        problems: dict[str, str] = {b: f"dead ({h.dead})" for b, h in self.health.items()
                                    if h.dead is not None}
        for bus, job in jobs.items():
            if not job.done:
                problems[bus] = f"{what} not done within {timeout_s:.1f} s"
            elif job.error is not None:
                problems[bus] = f"{type(job.error).__name__}: {job.error}"
            else:
                results[bus] = job.result
        return results, problems

    def emergency_stop(self, reason: str) -> dict[str, Job[None]]:
        """From any thread: refuse every later command and action, and queue each live
        group's safe stop at once (behind only the transaction each bus is in); returns
        the safe-stop jobs. :meth:`clear_stop` lifts the refusal (activation)."""
        with self._pending_lock:
            self.stopped = reason
            self._pending.clear()
            return {bus: owner.submit(_safe_stop, "emergency stop")
                    for bus, owner in self.owners.items() if self.health[bus].dead is None}

    def clear_stop(self) -> None:
        with self._pending_lock:
            self.stopped = None

    def safe_stop(self, timeout_s: float) -> dict[str, str | None]:
        """Every live group to its safe state, all at once (queued behind a busy job)."""
        return self.each(lambda g: g.safe_stop(), "safe stop", timeout_s)

    def submit_recover(self, joint: str) -> Job[str]:
        """Start recovering the unit behind ``joint`` on its bus (may take seconds)."""
        return self.owners[self.hand.bus_of(joint)].submit(lambda g: g.recover(joint),
                                                           f"recovering {joint}")

    def any_dead(self) -> bool:
        return any(h.dead is not None for h in self.health.values())

    def close(self, timeout_s: float = 2.0) -> None:
        """Close every bus on its own thread, then stop the threads."""
        self.each(lambda g: g.close(), "closing", timeout_s, live_only=False)
        for owner in self.owners.values():
            owner.close(timeout_s)


def _read(group: Actuators, deadline_s: float) -> Sample:
    return group.read(deadline_s)


def _command(group: Actuators, setpoints: Mapping[str, Setpoint]) -> None:
    group.command(setpoints)


def _safe_stop(group: Actuators) -> None:
    group.safe_stop()


#: what :meth:`Plant.each` still does after an emergency stop
_ALLOWED_WHEN_STOPPED = frozenset({"safe stop", "closing", "holding"})
