"""The fault part's guards and the requests every hand serves, shared by the supervisors.

A mixin of :class:`~handctl.supervisor.sequence.SequenceSupervisor` (split
out to keep one job per module): the guards of the shared fault part
(``healthy``, ``hold_cleared``, ``reboot_due``, ``recovery_done``,
``resume_ok``) and the request handlers of ``grasp``, ``release``, ``stop`` and
``emergency_stop``, whose semantics ``docs/supervisor.md`` gives. A handler
validates in the caller's thread (:meth:`SharedPart.request`) and returns the
``apply`` that the next ``step`` runs; a request that meets a transient hold
waits for it to clear (:meth:`SharedPart._drop`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

from handctl.supervisor.api import SEVERITY_ORDER, Action, Event, Observation
from handctl.supervisor.monitor import Assessment
from handctl.supervisor.params import FaultParams
from handctl.supervisor.phases import guard
from handctl.supervisor.requests import RequestError, check_params


@dataclass
class _Pending:
    method: str
    apply: Callable[[], None]
    #: the request is waiting for a transient hold to clear (told once)
    waiting: bool = False


@dataclass
class _Cycle:
    """What one step collects before it becomes a Decision."""

    actions: list[Action] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)


class SharedPart:
    """Guards of the fault part and the shared requests (see the module docstring)."""

    # provided by SequenceSupervisor
    _guard_cache: dict[str, bool]
    _guard_values: dict[str, dict[str, Any]]
    _events_from: dict[str, set[str]]
    _cycle: _Cycle
    _pending: deque[_Pending]
    _deferred: list[_Pending]
    _applying: _Pending | None
    _clear_since: float | None
    _leaf: str
    _top: str
    assessment: Assessment
    faults: FaultParams
    obs: Observation | None
    t_s: float
    entered_s: dict[str, float]
    hold_cause: Literal["monitor", "sequence"]
    recover_joints: tuple[str, ...]
    recoveries: int
    paused_phase: str
    reason: str
    hand_name: ClassVar[str]

    def fire(self, event: str, values: dict[str, Any] | None = None, message: str = "") -> None:
        raise NotImplementedError

    def plan_grasp(self, values: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        raise NotImplementedError

    def accept_grasp(self, plan: Any) -> None:
        raise NotImplementedError

    def can_resume(self, phase: str) -> tuple[bool, dict[str, Any]]:
        raise NotImplementedError

    def request(self, method: str, params: Mapping[str, Any]) -> dict[str, Any]:
        """Validate a request against the profile and the present state; queue it.

        Raises :class:`RequestError` before anything moves; an accepted request
        takes effect at the next :meth:`step`. Safe to call from another thread.
        """
        values = check_params(method, params, self.hand_name)
        handler = getattr(self, f"_request_{method}", None)
        if handler is None:
            raise RequestError(method, None, f"not served by the {self.hand_name} hand")
        apply, reply = handler(values)
        self._pending.append(_Pending(method, apply))
        return {"accepted": True, "method": method, "state": self._leaf, **reply}

    def _apply(self, pending: _Pending, retried: bool = False) -> None:
        """Run an accepted request's ``apply``; a deferred one only while it can still apply."""
        if retried and self._top not in ("active", "fault_hold"):
            self._cycle.events.append(Event(
                self.t_s, "request", f"{pending.method} dropped: the hand went to {self._top} "
                f"({self.reason}) before it applied; send it again"))
            return
        self._applying = pending
        try:
            pending.apply()
        finally:
            self._applying = None

    # -- shared guards -----------------------------------------------------------------------
    @guard
    def healthy(self) -> tuple[bool, dict[str, Any]]:
        """Start: the monitor reports at most a warning (fresh data from every bus)."""
        return SEVERITY_ORDER[self.assessment.level] <= 1, {"level": self.assessment.level}

    @guard
    def hold_cleared(self) -> tuple[bool, dict[str, Any]]:
        """Thaw: a monitored hold whose cause has been clear for ``resume_after_s``."""
        clear_s = 0.0 if self._clear_since is None else self.t_s - self._clear_since
        ok = self.hold_cause == "monitor" and clear_s >= self.faults.resume_after_s
        return ok, {"clear_s": clear_s, "resume_after_s": self.faults.resume_after_s}

    @guard
    def reboot_due(self) -> tuple[bool, dict[str, Any]]:
        """Reboot: a recoverable hardware fault, retries left, ``recover_delay_s`` passed."""
        waited = self.t_s - self.entered_s.get("safe", self.t_s)
        ok = (bool(self.recover_joints) and self.recoveries < self.faults.max_recoveries
              and waited >= self.faults.recover_delay_s)
        return ok, {"joints": list(self.recover_joints), "recoveries": self.recoveries,
                    "max_recoveries": self.faults.max_recoveries, "waited_s": waited}

    @guard
    def recovery_done(self) -> tuple[bool, dict[str, Any]]:
        """Recovered: fresh data without a hardware fault from every rebooted unit, in a
        cycle after the one that started the recovery (that cycle's data are from before
        the reboot: judged on them, the recovery ended in the step that began it, its
        ``recover`` action lost its joints and the hand resumed unrebooted)."""
        a = self.assessment
        bad = [f.joint for f in self.obs.state.faults if f.kind == "hardware"] if self.obs else []
        started = self.t_s > self.entered_s.get("recovering", self.t_s)
        ok = started and SEVERITY_ORDER[a.level] <= 1 and not bad
        return ok, {"level": a.level, "hardware_faults": bad, "started": started}

    @guard
    def resume_ok(self) -> tuple[bool, dict[str, Any]]:
        """After a reboot: resume the paused phase (True) or abort (see :meth:`can_resume`)."""
        return self.can_resume(self.paused_phase)

    # -- requests shared by every hand --------------------------------------------------------
    def _request_emergency_stop(self, values: dict[str, Any]) -> tuple[Callable[[], None],
                                                                     dict[str, Any]]:
        def apply() -> None:
            self._cancel_deferred("emergency_stop")
            if self._top != "stopped":
                self.reason = "emergency_stop requested"
                self.fire("latch", {}, "emergency_stop: safe state, latched")
        return apply, {"effect": "safe state at the next step, latched until a new grasp "
                                 "or release request"}

    def _request_stop(self, values: dict[str, Any]) -> tuple[Callable[[], None], dict[str, Any]]:
        def apply() -> None:
            self._cancel_deferred("stop")
            if "halt" in self._events_from.get(self._leaf, ()):
                self.fire("halt", {}, f"stop requested in {self._leaf}")
        return apply, {"effect": "motion halted at the next step; a held object stays held"}

    def _rearm_if_needed(self, method: str) -> None:
        if self._top in ("safe", "stopped"):
            self.recoveries = 0
            self.fire("rearm", {}, f"re-armed by {method}")

    def transient_hold(self) -> bool:
        """The monitor froze the hand on late or stale data: it resumes by itself."""
        return self._top == "fault_hold" and self.hold_cause == "monitor"

    @property
    def resting_state(self) -> str:
        """The phase a request is judged against: the present one or, in a transient
        hold, the one the hand resumes (the request then waits, :meth:`_drop`)."""
        return self.paused_phase if self.transient_hold() else self._leaf

    def _can_rearm(self, method: str) -> None:
        if self._top in ("safe", "stopped", "fault_hold", "recovering", "disabled") and \
                SEVERITY_ORDER[self.assessment.level] > 1 and not self.transient_hold():
            raise RequestError(method, None, f"hand is in {self._top}: "
                                             f"{'; '.join(self.assessment.reasons) or self.reason}")
        if self._top in ("recovering", "disabled"):
            raise RequestError(method, None, f"hand is {self._top}; try again when it is ready")

    def _request_grasp(self, values: dict[str, Any]) -> tuple[Callable[[], None],
                                                             dict[str, Any]]:
        self._can_rearm("grasp")
        if (self._top == "fault_hold" and self.resting_state != "idle") or \
                (self._top == "active" and self._leaf != "idle"):
            raise RequestError("grasp", None, f"the hand is busy ({self._leaf}); "
                                              "release or stop first")
        plan, reply = self.plan_grasp(values)

        def apply() -> None:
            self._rearm_if_needed("grasp")
            if self._leaf != "idle":
                self._drop("grasp")
                return
            self.recoveries = 0
            self.accept_grasp(plan)
            self.fire("grasp", {"request": dict(values)}, "grasp requested")
        return apply, reply

    def _request_release(self, values: dict[str, Any]) -> tuple[Callable[[], None],
                                                               dict[str, Any]]:
        self._can_rearm("release")

        def apply() -> None:
            self._rearm_if_needed("release")
            if "release" in self._events_from.get(self._leaf, ()) or (
                    self._top == "fault_hold" and "release" in self._events_from["fault_hold"]):
                self.fire("release", {}, "release requested")
            else:
                self._drop("release")
        return apply, {"effect": "opening at the next step"}

    def _drop(self, method: str) -> None:
        """A request's ``apply`` found the hand elsewhere than where it was accepted.

        In a transient hold (the monitor froze the hand on late or stale data,
        ``hold_cause == "monitor"``) the request waits and is tried again each
        step: the hold resumes where it paused, where the request applies. It is
        dropped, with an event saying so, when the hand has moved on, the hold
        escalates to the safe state, or ``stop``/``emergency_stop`` arrives.
        """
        if self._applying is not None and self.transient_hold():
            self._wait(method, f"the hand holds ({self.reason}); it applies when the hold "
                               "clears")
            return
        self._cycle.events.append(Event(self.t_s, "request", f"{method} dropped: the hand "
                                        f"moved on to {self._leaf} before it applied"))

    def _wait(self, method: str, why: str) -> None:
        """In a request's ``apply``: try it again next step (an event says why, once)."""
        pending = self._applying
        assert pending is not None, "_wait is for a request's apply"
        self._deferred.append(pending)
        if not pending.waiting:
            pending.waiting = True
            self._cycle.events.append(Event(self.t_s, "request", f"{method} waits: {why}"))

    def _cancel_deferred(self, method: str) -> None:
        for pending in self._deferred:
            self._cycle.events.append(Event(self.t_s, "request", f"{pending.method} dropped: "
                                            f"{method} requested before it applied"))
        self._deferred.clear()
