"""What a demo user program has and what it records: the API, the event stream, the truth.

:class:`DemoContext` runs one phase the way a user's program would
(:meth:`DemoContext.run_phase`: send a request, wait on the event stream for the
supervisor's transition that means it is done, fail with the supervisor's reason
when it goes elsewhere), activates the daemon (:meth:`DemoContext.activate`) and
records the truth for the report (:meth:`DemoContext.snap`). The records
(:class:`PhaseRecord`, :class:`Comparison`, :class:`ProgramResult`) are what the
summary and the plot are made from.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from handctl.daemon.client import ApiError, DaemonClient
from handctl.demo.observe import Event, EventWatcher, TruthSampler
from handctl.errors import HandctlError


class SequenceFailed(HandctlError):
    """A phase of the user program did not succeed (the demo exits 1 with this)."""


@dataclass
class PhaseRecord:
    """One phase as it ran: its request's reply and how it ended."""

    name: str
    ok: bool
    started_s: float
    ended_s: float
    method: str | None = None
    params: dict[str, Any] = field(default_factory=dict)
    reply: Any = None
    ended_by: str = ""
    #: how the program handled refusals on the way (retries)
    notes: list[str] = field(default_factory=list)


@dataclass
class Comparison:
    """Planned vs achieved for one quantity, with its tolerance."""

    what: str
    planned: dict[str, Any]
    achieved: dict[str, Any]
    error: dict[str, float]
    tolerance: dict[str, float]

    @property
    def ok(self) -> bool:
        """Every error within its tolerance (a NaN error fails)."""
        return all(abs(self.error.get(k, math.nan)) <= tol for k, tol in self.tolerance.items())


@dataclass
class ProgramResult:
    """What the user program did."""

    phases: list[PhaseRecord] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    truth: dict[str, dict[str, Any]] = field(default_factory=dict)
    failure: str = ""

    @property
    def ok(self) -> bool:
        return not self.failure and all(p.ok for p in self.phases) and \
            all(c.ok for c in self.comparisons)


class DemoContext:
    """What a user program has: the API, the event stream, the truth (for reporting)."""

    def __init__(self, hand: str, client: DaemonClient, events: EventWatcher,
                 truth: TruthSampler, progress: Callable[[str], None],
                 timeout_scale: float = 1.0) -> None:
        self.hand = hand
        self.client = client
        self.events = events
        self.truth = truth
        self.progress = progress
        self.timeout_scale = timeout_scale
        self.t0 = time.monotonic()
        self.result = ProgramResult()

    def now(self) -> float:
        """Seconds since the program started."""
        return time.monotonic() - self.t0

    def supervisor(self) -> dict[str, Any]:
        """The supervisor's status detail (state, status line, outcome ...)."""
        status = self.client.call("status", {"sections": ["supervisor", "lifecycle"]})
        detail: dict[str, Any] = dict(status["supervisor"].get("detail") or {})
        detail["lifecycle"] = status["lifecycle"]["state"]
        detail["status_line"] = status["supervisor"].get("status", "")
        return detail

    def estimates(self, *required: str, timeout_s: float = 3.0) -> dict[str, Any]:
        """The hand's own estimates (``status`` state.estimates), once every ``required``
        one is a number (a cycle whose read missed a joint has none: ask again)."""
        deadline = time.monotonic() + timeout_s * self.timeout_scale
        while True:
            est: dict[str, Any] = self.client.call("status", {"sections": ["state"]})[
                "state"].get("estimates") or {}
            if all(isinstance(est.get(k), int | float) for k in required):
                return est
            if time.monotonic() > deadline:
                raise SequenceFailed(f"the hand's estimates {', '.join(required)} are not "
                                     f"available: {est}")
            time.sleep(0.05)

    def run_phase(self, name: str, method: str | None, params: dict[str, Any], *,
                  done_to: str | None, done_from: str | None = None,
                  fail_to: tuple[str, ...] = ("stopped",), timeout_s: float = 15.0,
                  hold_s: float = 0.0) -> PhaseRecord:
        """Send ``method`` (if any), then wait for the transition into ``done_to``
        (from ``done_from``) after the request; a transition into one of ``fail_to``
        first, or no transition within ``timeout_s``, raises :class:`SequenceFailed`."""
        self.progress(name)
        started = self.now()
        after = self.events.last_seq
        record = PhaseRecord(name, False, started, started, method, params)
        self.result.phases.append(record)
        deadline = time.monotonic() + timeout_s * self.timeout_scale
        ev: Event | None = None
        for _ in range(3):
            if method is not None:
                record.reply = self._call_retrying(name, method, params, record)
                seen = self.events.wait_for(
                    lambda e: e.get("kind") == "request" and e.get("method") == method,
                    after_seq=after, timeout_s=5.0)
                if seen is not None:
                    after = int(seen["seq"])
            if done_to is None:
                break
            ev = self._wait_done(method, done_to, done_from, fail_to, after, deadline)
            if ev is None or ev.get("kind") != "request":
                break
            # accepted, then dropped: the hand went into a hold before the request took
            # effect (a late cycle); it is sent again once the hold has cleared
            after = int(ev["seq"])
            record.notes.append(f"{ev.get('message')}; sent again")
        if done_to is not None:
            if ev is not None and ev.get("kind") == "lifecycle":
                raise SequenceFailed(f"{name}: the daemon went to fault: {ev.get('reason')}")
            if ev is None or ev.get("to") != done_to:
                sup = self.supervisor()
                why = (f"went to {ev.get('to')} ({ev.get('message')})" if ev is not None else
                       f"did not reach {done_to} within {timeout_s * self.timeout_scale:g} s")
                outcome = sup.get("outcome") or sup.get("reason") or ""
                raise SequenceFailed(f"{name}: the supervisor {why}; now "
                                     f"{sup.get('status_line')}"
                                     + (f"; {outcome}" if outcome else ""))
            record.ended_by = str(ev.get("message", ""))
        if hold_s > 0:
            time.sleep(hold_s)
            # a monitored hold (a late cycle) thaws back to holding by itself within
            # resume_after_s; anything else (released, stopped) is a failure
            deadline = time.monotonic() + 3.0 * self.timeout_scale
            while True:
                sup = self.supervisor()
                state = sup.get("state")
                if state == "holding":
                    break
                if state not in ("fault_hold",) or time.monotonic() > deadline:
                    raise SequenceFailed(f"{name}: the supervisor left holding: "
                                         f"{sup.get('status_line')}")
                time.sleep(0.05)
            record.ended_by = f"held {hold_s:g} s ({sup.get('status_line')})"
        record.ok = True
        record.ended_s = self.now()
        return record

    def _wait_done(self, method: str | None, done_to: str, done_from: str | None,
                   fail_to: tuple[str, ...], after: int, deadline: float) -> Event | None:
        """The event that ends a phase: the supervisor's transition into ``done_to``
        (from ``done_from``) or into one of ``fail_to``, the daemon's fault, the
        request dropped, or the safe state with no recovery after it; None on timeout."""
        def matches(ev: Event) -> bool:
            if ev.get("kind") == "lifecycle" and ev.get("to") == "fault":
                return True  # the daemon faulted: the supervisor is no longer stepped
            if method is not None and ev.get("kind") == "request" and \
                    str(ev.get("message", "")).startswith(f"{method} dropped"):
                return True
            # a fault event is a transition into a fault state (fault_hold, safe ...)
            if ev.get("kind") not in ("transition", "fault") \
                    or ev.get("origin") != "supervisor":
                return False
            to = ev.get("to")
            if to in fail_to or to == "safe":
                return True
            return to == done_to and (done_from is None or ev.get("from") == done_from)

        while True:
            ev = self.events.wait_for(matches, after_seq=after,
                                      timeout_s=max(0.0, deadline - time.monotonic()))
            if ev is None or ev.get("to") != "safe" or "safe" in fail_to:
                return ev
            # The safe state: a recoverable unit is rebooted and the phase resumed
            # (safe -> recovering -> ...) within recover_delay_s; without that the
            # supervisor waits for a new request and this phase cannot finish.
            after = int(ev["seq"])
            left = self.events.wait_for(lambda e: e.get("from") == "safe",
                                        after_seq=after, timeout_s=3.0 * self.timeout_scale)
            if left is None:
                return ev
            after = int(left["seq"])

    def _call_retrying(self, name: str, method: str, params: dict[str, Any],
                       record: PhaseRecord, patience_s: float = 5.0) -> Any:
        """``method``; a refusal because the hand is in a fault state *right now* (a
        hold while a late cycle clears) is retried for ``patience_s``, as a user's
        program would; any other refusal fails the phase."""
        deadline = time.monotonic() + patience_s * self.timeout_scale
        while True:
            try:
                return self.client.call(method, params)
            except ApiError as exc:
                text = str(exc)
                transient = exc.code == -32602 and any(
                    t in text for t in ("hand is in", "(state fault_hold)", "busy (fault_hold)"))
                if not transient or time.monotonic() > deadline:
                    raise SequenceFailed(f"{name}: {method} refused: {exc}") from None
                note = f"{method} refused while {str(exc).split(': ', 2)[-1][:120]}; retried"
                if note not in record.notes:
                    record.notes.append(note)
                time.sleep(0.2)

    def activate(self, attempts: int = 4) -> None:
        """``activate`` the daemon (inactive -> active), as a user's start-up script
        would: a device that did not answer in time (a loaded bus) is tried again; a
        device that refuses (a servo with a latched overload) is recovered first
        (``recover``: reboot, settings restored; it needs the fault state, so the hand
        is put there with ``emergency_stop``). Up to ``attempts`` rounds."""
        failures: list[str] = []
        for _ in range(attempts):
            try:
                if self._lifecycle() == "fault":
                    self.client.call("recover")
                self.client.call("activate")
                break
            except ApiError as exc:
                if exc.code not in (-32000, -32001):  # not allowed now / device failed
                    raise SequenceFailed(f"activate refused: {exc}") from None
                failures.append(f"{exc.method}: {exc}")
                self.progress(f"{exc.method} failed ({str(exc)[:100]}); trying again")
                if "HardwareError" in str(exc) and self._lifecycle() != "fault":
                    self.client.call("emergency_stop", {"reason": "demo: recover a device "
                                                                  "that refused activation"})
        else:
            raise SequenceFailed(f"activate failed {attempts} times; last: {failures[-1]}")
        for failure in failures:
            self.result.notes.append(f"activation failed ({failure}); tried again")

    def _lifecycle(self) -> str:
        state: str = self.client.call("status", {"sections": ["lifecycle"]})["lifecycle"]["state"]
        return state

    def snap(self, label: str) -> dict[str, Any]:
        """Record the truth now under ``label`` and return it."""
        truth = self.truth.latest()
        self.result.truth[label] = truth
        return truth
