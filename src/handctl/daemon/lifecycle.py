"""The daemon's lifecycle (ros2_control's hardware lifecycle, with a fault state).

================  ==============================================================
``unconfigured``  no bus open
``inactive``      buses open, devices checked against the profile (``verify``),
                  state read every cycle, **nothing moves**
``active``        the supervisor is stepped and its setpoints are written
``fault``         the hand was put in its safe state for a reason; buses that
                  still work are read; ``recover`` goes back to ``inactive``
                  without restarting the daemon
``finalized``     shut down (SIGTERM, or the end of ``handctl daemon``)
================  ==============================================================

Transitions are a table (state, event) -> state, so what is allowed is data
the docs and tests read. The I/O a transition needs (open, verify, enable,
arm the device watchdog) is done by the service; this class only judges and
records.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from handctl.errors import HandctlError


class State(StrEnum):
    """Lifecycle states (their values are what the API reports)."""

    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FAULT = "fault"
    FINALIZED = "finalized"


#: (state, event) -> next state. ``fault`` and ``shutdown`` are allowed from
#: every live state; ``recover`` only from fault.
TRANSITIONS: dict[tuple[State, str], State] = {
    (State.UNCONFIGURED, "configure"): State.INACTIVE,
    (State.INACTIVE, "activate"): State.ACTIVE,
    (State.ACTIVE, "deactivate"): State.INACTIVE,
    (State.INACTIVE, "cleanup"): State.UNCONFIGURED,
    (State.FAULT, "recover"): State.INACTIVE,
    (State.FAULT, "cleanup"): State.UNCONFIGURED,
}
for _s in (State.UNCONFIGURED, State.INACTIVE, State.ACTIVE, State.FAULT):
    TRANSITIONS[(_s, "fault")] = State.FAULT
    TRANSITIONS[(_s, "shutdown")] = State.FINALIZED


class LifecycleError(HandctlError):
    """An event that is not allowed in the present state."""

    def __init__(self, state: State, event: str) -> None:
        self.state = state
        self.event = event
        allowed = sorted(e for (s, e) in TRANSITIONS if s is state)
        super().__init__(f"cannot {event} while {state.value}; allowed: "
                         f"{', '.join(allowed) or 'nothing'}")


class NotActiveError(HandctlError):
    """A motion request reached the loop while the daemon was not active."""

    def __init__(self, state: State, why: str) -> None:
        self.state = state
        self.why = why
        super().__init__(f"{state.value}: {why}")


@dataclass(frozen=True)
class Transition:
    """One recorded transition and why it happened."""

    t_s: float
    source: State
    target: State
    event: str
    reason: str

    def as_dict(self) -> dict[str, Any]:
        return {"t_s": self.t_s, "from": self.source.value, "to": self.target.value,
                "event": self.event, "reason": self.reason}


class Lifecycle:
    """The present state, its reason and the last transitions (thread-safe)."""

    def __init__(self, history: int = 32) -> None:
        self._lock = threading.Lock()
        self._state = State.UNCONFIGURED
        self._reason = "not configured yet"
        self.history: deque[Transition] = deque(maxlen=history)

    @property
    def state(self) -> State:
        return self._state

    @property
    def reason(self) -> str:
        """Why the daemon is in its present state (one line)."""
        return self._reason

    def allowed(self, event: str) -> bool:
        """Whether ``event`` is allowed now."""
        return (self._state, event) in TRANSITIONS

    def check(self, event: str) -> State:
        """The target of ``event`` from the present state, or :class:`LifecycleError`."""
        target = TRANSITIONS.get((self._state, event))
        if target is None:
            raise LifecycleError(self._state, event)
        return target

    def fire(self, event: str, reason: str, t_s: float | None = None) -> Transition:
        """Take ``event``; returns the transition (LifecycleError if not allowed)."""
        with self._lock:
            target = self.check(event)
            tr = Transition(time.monotonic() if t_s is None else t_s, self._state, target,
                            event, reason)
            self._state = target
            self._reason = reason
            self.history.append(tr)
            return tr

    def as_dict(self) -> dict[str, Any]:
        with self._lock:
            return {"state": self._state.value, "reason": self._reason,
                    "history": [t.as_dict() for t in self.history]}
